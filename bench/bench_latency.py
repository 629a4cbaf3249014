"""Inference latency and throughput of the PointNet variants on this machine.

    python bench/bench_latency.py [--variants one_tnet ...] [--threads 2] [--json F]

Per variant (pointnet, one_tnet, one_tnet_half, no_tnet; random weights, eval mode, windows of
256 points x 5 features) and per runtime it prints the batch-1 median latency and the
batch-64 throughput, with the matmul peak measured in the same run so the figures can be
read against the machine. Runtimes:

  torch_fp32   the trained module as pipeline.core.learning.model_io runs it, fp32
  torch_bf16   the same under bf16 autocast (model_io's default for bf16-trained models)
  deploy_fp32  pipeline.core.learning.deploy.InferencePointNet (BN folded, pooled biases after the
               max, a few samples at a time so activations stay in cache), fp32 (what
               model_io, predict and evaluate run on a CPU without native bf16)
  deploy_bf16  the same with bf16 weights and activations (model_io's choice on AMX CPUs)
  onnxruntime  the exported ONNX graph (python -m pipeline.tools.export), fp32, CPU provider,
               all graph optimisations, no thread spinning (core.learning.deploy.onnx_session)
  ort_spin     the same with spinning worker threads (lowest latency on an idle machine)
  ort_int8     dynamic int8 quantisation of the same graph (onnxruntime.quantization);
               its argmax agreement with torch fp32 is the accuracy check
 Real-time budget: one window per 200 ms. Targets for one_tnet (set on an AMX machine):
batch-1 <= 1.2 ms, >= 1200 windows/s at batch 64; the
arithmetic floor is FLOPs / peak (printed: the fraction of the peak is what compares
across machines).

The CPU may be shared (other jobs running): medians over many repeats damp that, and the
spread (p10-p90) is printed so a noisy run shows itself. The one-line-per-runtime summary
goes to bench/results/bench_latency.json (docs/BENCHMARKS.md); --json writes every figure.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import tempfile
from pathlib import Path

import _common
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.core.learning.deploy import InferencePointNet, onnx_session, random_windows  # noqa: E402
from pipeline.core.learning.model import VARIANTS, build, count_params  # noqa: E402
from pipeline.tools.export import export_onnx  # noqa: E402

POINTS, CHANNELS = 256, 5
TARGET_MS, TARGET_WPS = 1.2, 1200.0
COMPILED = False


timed = _common.timed


def model_flops(module: torch.nn.Module) -> int:
    """FLOPs of one window (batch 1) as torch's flop counter sees them."""
    from torch.utils.flop_counter import FlopCounterMode

    counter = FlopCounterMode(display=False)
    with counter, torch.inference_mode():
        module(torch.zeros(1, POINTS, CHANNELS))
    return int(counter.get_total_flops())


def runners(module: torch.nn.Module, onnx_path: Path | None, threads: int, chunk: int):
    def plain(mod, bf16_autocast=False):
        def fn(x):
            with (
                torch.inference_mode(),
                torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16_autocast),
            ):
                return mod(torch.from_numpy(x))

        return fn

    out = {
        "torch_fp32": plain(module),
        "torch_bf16": plain(module, True),
        "deploy_fp32": plain(InferencePointNet(module, torch.float32, chunk)),
        "deploy_bf16": plain(InferencePointNet(module, torch.bfloat16, chunk)),
    }
    if COMPILED:  # --compiled: the deployment forward under torch.compile as well
        for dt, name in ((torch.float32, "compiled_fp32"), (torch.bfloat16, "compiled_bf16")):
            out[name] = plain(torch.compile(InferencePointNet(module, dt, None), dynamic=False))
    if onnx_path is not None:
        sess = onnx_session(onnx_path, threads)
        out["onnxruntime"] = lambda x: sess.run(["logits"], {"features": x})
        spin = onnx_session(onnx_path, threads, spinning=True)
        out["ort_spin"] = lambda x: spin.run(["logits"], {"features": x})
        int8 = onnx_path.with_name(onnx_path.stem + ".int8.onnx")
        if not int8.exists():
            import logging

            from onnxruntime.quantization import QuantType, quantize_dynamic

            logging.getLogger().setLevel(logging.ERROR)  # its "run pre-processing" hint
            quantize_dynamic(str(onnx_path), str(int8), weight_type=QuantType.QInt8)
        q = onnx_session(int8, threads)
        out["ort_int8"] = lambda x: q.run(["logits"], {"features": x})
    return out


def bench_variant(
    variant: str,
    threads: int,
    repeats1: int,
    repeats64: int,
    tmp: Path,
    with_onnx: bool,
    chunk: int,
) -> dict:
    torch.manual_seed(0)
    module = build(variant, CHANNELS, 5).eval()
    onnx_path = (
        export_onnx(InferencePointNet(module, torch.float32, None), tmp / f"{variant}.onnx", POINTS)
        if with_onnx
        else None
    )
    x1 = random_windows(1, POINTS, seed=1)
    x64 = random_windows(64, POINTS, seed=2)
    res = {"params": count_params(module), "flops_per_window": model_flops(module), "runtimes": {}}
    ref = runners(module, None, threads, chunk)["torch_fp32"](x64).numpy()
    for name, fn in runners(module, onnx_path, threads, chunk).items():
        t1 = timed(lambda fn=fn: fn(x1), repeats1, 20)
        t64 = timed(lambda fn=fn: fn(x64), repeats64, 3)
        med64 = statistics.median(t64)
        out = fn(x64)
        out = out[0] if isinstance(out, list) else out.float().numpy()
        res["runtimes"][name] = {
            "argmax_vs_torch_fp32": float((out.argmax(-1) == ref.argmax(-1)).mean()),
            "b1_best_ms": 1e3 * min(t1),
            "b64_best_windows_per_s": 64 / min(t64),
            "b1_median_ms": 1e3 * statistics.median(t1),
            "b1_p10_ms": 1e3 * float(np.percentile(t1, 10)),
            "b1_p90_ms": 1e3 * float(np.percentile(t1, 90)),
            "b64_windows_per_s": 64 / med64,
            "b64_p10_p90_windows_per_s": [
                64 / float(np.percentile(t64, 90)),
                64 / float(np.percentile(t64, 10)),
            ],
            "b64_gflops": res["flops_per_window"] * 64 / med64 / 1e9,
        }
    return res


def main(argv: list[str] | None = None) -> int:
    ap = _common.parser("bench_latency", __doc__)
    ap.add_argument("--variants", nargs="+", default=["one_tnet"], choices=list(VARIANTS))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats1", type=int, default=50, help="batch-1 repeats")
    ap.add_argument("--repeats64", type=int, default=5, help="batch-64 repeats")
    ap.add_argument("--chunk", type=int, default=4, help="deploy_*: samples per pass")
    ap.add_argument("--no-onnx", action="store_true")
    ap.add_argument(
        "--compiled",
        action="store_true",
        help="also time torch.compile of the deployment forward (compiles per batch size; "
        "measured no faster than eager on an AVX-512 CPU without AMX)",
    )
    ap.add_argument("--json", default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    global COMPILED
    COMPILED = args.compiled
    from pipeline.core.learning.runtime import keep_freed_memory, set_threads

    keep_freed_memory()  # as model_io
    set_threads(args.threads)

    run = _common.Run("bench_latency", args, peaks=("fp32", "bf16"))
    peak = {d: run.peak(d) for d in ("fp32", "bf16")}
    print(
        f"machine: {platform.processor() or platform.machine()}, torch {torch.__version__}, "
        f"{args.threads} threads"
    )
    print(
        f"matmul peak (2048^3, best of 5): fp32 {peak['fp32']:.0f} GFLOP/s, "
        f"bf16 {peak['bf16']:.0f} GFLOP/s"
    )
    load_before = os.getloadavg()[0]
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for v in args.variants:
            results[v] = bench_variant(
                v,
                args.threads,
                args.repeats1,
                args.repeats64,
                Path(tmp),
                not args.no_onnx,
                args.chunk,
            )
    load_after = os.getloadavg()[0]
    noisy = max(load_before, load_after) > 1.5 * args.threads
    print(
        f"load average (1 min) before/after: {load_before:.1f}/{load_after:.1f} on "
        f"{os.cpu_count()} CPUs"
        f"{'  <- shared CPU: figures are noisy' if noisy else ''}"
    )
    hdr = (
        f"{'variant':<14} {'params':>7} {'MFLOP/w':>8} {'runtime':<12} {'b1 ms':>7} "
        f"{'(p10-p90)':>13} {'best':>6} {'b64 win/s':>10} {'(p10-p90)':>13} {'best':>6} "
        f"{'GFLOP/s':>8} {'%peak':>6} {'b1 %peak':>8} {'argmax=':>7}"
    )
    print(hdr)
    print("-" * len(hdr))
    for v, r in results.items():
        for name, t in r["runtimes"].items():
            pk = peak["bf16" if name.endswith("bf16") else "fp32"]  # int8: vs fp32 too
            print(
                f"{v:<14} {r['params'] / 1e6:>6.2f}M {r['flops_per_window'] / 1e6:>8.0f} "
                f"{name:<12} {t['b1_median_ms']:>7.2f} "
                f"{t['b1_p10_ms']:>6.2f}-{t['b1_p90_ms']:<6.2f} {t['b1_best_ms']:>6.2f} "
                f"{t['b64_windows_per_s']:>10.0f} "
                f"{t['b64_p10_p90_windows_per_s'][0]:>6.0f}-"
                f"{t['b64_p10_p90_windows_per_s'][1]:<6.0f} "
                f"{t['b64_best_windows_per_s']:>6.0f} "
                f"{t['b64_gflops']:>8.0f} {100 * t['b64_gflops'] / pk:>5.0f}% "
                f"{100 * r['flops_per_window'] / (t['b1_best_ms'] * 1e6) / pk:>7.0f}% "
                f"{t['argmax_vs_torch_fp32']:>7.4f}"
            )
            run.row(
                variant=v,
                runtime=name,
                b1_ms=round(t["b1_median_ms"], 3),
                b64_wps=round(t["b64_windows_per_s"]),
                gflops=round(t["b64_gflops"], 1),
                pct_peak=round(100 * t["b64_gflops"] / pk, 1),
                argmax=round(t["argmax_vs_torch_fp32"], 4),
            )
    if "one_tnet" in results:
        rt = results["one_tnet"]["runtimes"]
        n1 = min(rt, key=lambda k: rt[k]["b1_median_ms"])
        n64 = max(rt, key=lambda k: rt[k]["b64_windows_per_s"])
        best1, best64 = rt[n1]["b1_median_ms"], rt[n64]["b64_windows_per_s"]
        print(
            f"one_tnet targets (medians): batch-1 {best1:.2f} ms with {n1} (target <= "
            f"{TARGET_MS} ms: {'met' if best1 <= TARGET_MS else 'NOT met'}), batch-64 "
            f"{best64:.0f} windows/s with {n64} (target >= {TARGET_WPS:.0f}: "
            f"{'met' if best64 >= TARGET_WPS else 'NOT met'}); real-time budget 200 ms/window"
        )
        fl = results["one_tnet"]["flops_per_window"]
        print(
            f"one_tnet arithmetic floor at this machine's peak: batch-1 "
            f"{fl / peak['fp32'] / 1e6:.2f} ms fp32 / {fl / peak['bf16'] / 1e6:.2f} ms bf16; "
            f"batch-64 {peak['fp32'] * 1e9 / fl:.0f} / {peak['bf16'] * 1e9 / fl:.0f} windows/s"
        )
    run.finish(
        {
            "variant": "variant",
            "runtime": "runtime",
            "b1_ms": "batch-1 ms (median)",
            "b64_wps": "batch-64 windows/s",
            "gflops": "GFLOP/s",
            "pct_peak": "% of peak",
            "argmax": "argmax = torch fp32",
        },
        note=f"{args.threads} threads; % of peak: batch-64 GFLOP/s against the run's matmul "
        "peak of the runtime's dtype (int8 and onnxruntime against fp32). Targets (one_tnet): "
        f"batch-1 <= {TARGET_MS} ms, batch-64 >= {TARGET_WPS:.0f} windows/s.",
    )
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(
            json.dumps(
                {"matmul_peak_gflops": peak, "threads": args.threads, "results": results},
                indent=2,
                sort_keys=True,
            )
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
