"""Inference latency and throughput of the PointNet variants on this machine.

    .venv/bin/python bench/bench_latency.py [--variants one_tnet ...] [--threads 2] [--json F]

Per variant (pointnet, one_tnet, one_tnet_half, no_tnet; random weights, eval mode, windows of
256 points x 5 features) and per runtime (PyTorch fp32, PyTorch bf16 autocast, onnxruntime
fp32 of the exported graph) it prints the batch-1 median latency and the batch-64 throughput,
with the matmul peak measured in the same run so the figures can be read against the
machine. Real-time budget: one window per 200 ms. Targets for one_tnet on the 2-core
development machine: batch-1 <= 3 ms, >= 500 windows/s at batch 64.

The CPU may be shared (other jobs running): medians over many repeats damp that, and the
spread (p10-p90) is printed so a noisy run shows itself.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.export import export_onnx, onnx_session, random_windows  # noqa: E402
from pipeline.model import VARIANTS, build, count_params  # noqa: E402

POINTS, CHANNELS = 256, 5
TARGET_MS, TARGET_WPS = 3.0, 500.0


def timed(fn, repeats: int, warmup: int) -> list[float]:
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def matmul_peak(dtype: torch.dtype, n: int = 2048, repeats: int = 10) -> float:
    """Best-of GFLOP/s of an n x n x n matmul (the machine's usable peak for this dtype)."""
    a, b = torch.randn(n, n).to(dtype), torch.randn(n, n).to(dtype)
    with torch.inference_mode():
        ts = timed(lambda: torch.mm(a, b), repeats, 2)
    return 2 * n**3 / min(ts) / 1e9


def model_flops(module: torch.nn.Module) -> int:
    """FLOPs of one window (batch 1) as torch's flop counter sees them."""
    from torch.utils.flop_counter import FlopCounterMode

    counter = FlopCounterMode(display=False)
    with counter, torch.inference_mode():
        module(torch.zeros(1, POINTS, CHANNELS))
    return int(counter.get_total_flops())


def runners(module: torch.nn.Module, onnx_path: Path | None, threads: int):
    def torch_fp32(x):
        with torch.inference_mode():
            return module(x)

    def torch_bf16(x):
        with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16):
            return module(x)

    out = {"torch_fp32": lambda x: torch_fp32(torch.from_numpy(x)),
           "torch_bf16": lambda x: torch_bf16(torch.from_numpy(x))}
    if onnx_path is not None:
        sess = onnx_session(onnx_path, threads)
        out["onnxruntime"] = lambda x: sess.run(["logits"], {"features": x})
    return out


def bench_variant(variant: str, threads: int, repeats1: int, repeats64: int,
                  tmp: Path, with_onnx: bool) -> dict:
    torch.manual_seed(0)
    module = build(variant, CHANNELS, 5).eval()
    onnx_path = export_onnx(module, tmp / f"{variant}.onnx", POINTS) if with_onnx else None
    x1 = random_windows(1, POINTS, seed=1)
    x64 = random_windows(64, POINTS, seed=2)
    res = {"params": count_params(module), "flops_per_window": model_flops(module),
           "runtimes": {}}
    for name, fn in runners(module, onnx_path, threads).items():
        t1 = timed(lambda: fn(x1), repeats1, 20)
        t64 = timed(lambda: fn(x64), repeats64, 3)
        med64 = statistics.median(t64)
        res["runtimes"][name] = {
            "b1_median_ms": 1e3 * statistics.median(t1),
            "b1_p10_ms": 1e3 * float(np.percentile(t1, 10)),
            "b1_p90_ms": 1e3 * float(np.percentile(t1, 90)),
            "b64_windows_per_s": 64 / med64,
            "b64_p10_p90_windows_per_s": [64 / float(np.percentile(t64, 90)),
                                          64 / float(np.percentile(t64, 10))],
            "b64_gflops": res["flops_per_window"] * 64 / med64 / 1e9,
        }
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--repeats1", type=int, default=200, help="batch-1 repeats")
    ap.add_argument("--repeats64", type=int, default=20, help="batch-64 repeats")
    ap.add_argument("--no-onnx", action="store_true")
    ap.add_argument("--json", default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)

    peak = {"fp32": matmul_peak(torch.float32), "bf16": matmul_peak(torch.bfloat16)}
    print(f"machine: {platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"{args.threads} threads")
    print(f"matmul peak (2048^3, best of 10): fp32 {peak['fp32']:.0f} GFLOP/s, "
          f"bf16 {peak['bf16']:.0f} GFLOP/s")
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for v in args.variants:
            results[v] = bench_variant(v, args.threads, args.repeats1, args.repeats64,
                                       Path(tmp), not args.no_onnx)
    hdr = (f"{'variant':<14} {'params':>7} {'MFLOP/w':>8} {'runtime':<12} {'b1 ms':>7} "
           f"{'(p10-p90)':>13} {'b64 win/s':>10} {'(p10-p90)':>13} {'b64 GFLOP/s':>11} "
           f"{'%peak':>6}")
    print(hdr)
    print("-" * len(hdr))
    for v, r in results.items():
        for name, t in r["runtimes"].items():
            pk = peak["bf16" if name == "torch_bf16" else "fp32"]
            print(f"{v:<14} {r['params'] / 1e6:>6.2f}M {r['flops_per_window'] / 1e6:>8.0f} "
                  f"{name:<12} {t['b1_median_ms']:>7.2f} "
                  f"{t['b1_p10_ms']:>6.2f}-{t['b1_p90_ms']:<6.2f} "
                  f"{t['b64_windows_per_s']:>10.0f} "
                  f"{t['b64_p10_p90_windows_per_s'][0]:>6.0f}-"
                  f"{t['b64_p10_p90_windows_per_s'][1]:<6.0f} "
                  f"{t['b64_gflops']:>11.0f} {100 * t['b64_gflops'] / pk:>5.0f}%")
    if "one_tnet" in results:
        best1 = min(t["b1_median_ms"] for t in results["one_tnet"]["runtimes"].values())
        best64 = max(t["b64_windows_per_s"] for t in results["one_tnet"]["runtimes"].values())
        print(f"one_tnet targets: batch-1 {best1:.2f} ms (target <= {TARGET_MS} ms: "
              f"{'met' if best1 <= TARGET_MS else 'NOT met'}), batch-64 {best64:.0f} windows/s "
              f"(target >= {TARGET_WPS:.0f}: {'met' if best64 >= TARGET_WPS else 'NOT met'}); "
              f"real-time budget 200 ms/window")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({"matmul_peak_gflops": peak, "threads": args.threads,
                                               "results": results}, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
