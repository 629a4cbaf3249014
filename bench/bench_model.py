"""The train stage's own step (data loading, forward, loss, backward, Adam), per variant.

    python bench/bench_model.py [--variants one_tnet pointnet] [--precision auto]
                                [--modes eager compiled compiled-distinct]
                                [--distinct-rows 73] [--steps 5] [--threads 2]

Runs exactly what pipeline.core.learning.train.fit runs per step (core.learning.train_step:
EpochBatches
gathering batch 32 x 256 points into reused buffers, TrainStep: forward + cross-entropy +
feature-transform regulariser, compiled or eager, backward, fused Adam) on random windows
packed as Algorithm 1 packs them (``--distinct-rows`` returns a window, cycled to fill its 256
slots; 73 is paper's mean over its training samples), and prints per variant and mode: the
step time (min of --steps after warm-up: the CPU may be shared), the compile time (first
compiled step, counted separately), the step's FLOPs (torch's counter, forward + backward),
the GFLOP/s reached and the fraction of this machine's matmul peak measured in the same run
for the precision used, and the inference throughput of the deployment forward at batch 64.
Modes: ``eager`` and ``compiled`` run every slot; ``eager-distinct`` and ``compiled-distinct``
the per-point layers on each sample's distinct rows only (core.learning.model: what the train stage
runs; the full `pointnet` variant runs every slot either way).

Precision ``auto`` is what the train stage uses: bf16 on AMX/AVX512-BF16 CPUs, else fp32
(where bf16 is emulated and 3-6x slower than fp32; pass --precision bf16 to see it).
Targets (set on an AMX machine): step <= 100 ms (one_tnet), <= 150 ms (pointnet); the
arithmetic floor is FLOPs / peak, printed as "floor ms". The defaults compile twice (about a
minute on a quiet 2-core machine). Figures: bench/results/bench_model.json.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import _common
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere

from pipeline.core.learning.deploy import InferencePointNet  # noqa: E402
from pipeline.core.learning.model import VARIANTS, build, count_params  # noqa: E402
from pipeline.core.learning.runtime import (  # noqa: E402
    autocast,
    native_bf16,
    resolve_precision,
    setup_torch,
)
from pipeline.core.learning.train_step import EpochBatches, TrainStep  # noqa: E402

BATCH, POINTS, CHANNELS, CLASSES = 32, 256, 5, 5
TARGET_MS = {"one_tnet": 100.0, "pointnet": 150.0}


def packed_windows(n: int, distinct: int, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """n windows and their labels, each window 1 to 2 x ``distinct`` - 1 random returns (mean
    ``distinct``; at most POINTS) cycled to fill POINTS slots, as Algorithm 1 fills them."""
    g = torch.Generator().manual_seed(seed)
    counts = torch.randint(1, min(2 * distinct, POINTS + 1), (n, 1), generator=g)
    slots = torch.arange(POINTS) % counts  # (n, POINTS): the return each slot repeats
    rows = torch.randn(n, POINTS, CHANNELS, generator=g)
    labels = torch.randint(0, CLASSES, (n, POINTS), generator=g)
    return rows.gather(1, slots[..., None].expand(-1, -1, CHANNELS)), labels.gather(1, slots)


def step_flops(variant: str, precision: str, distinct: bool, distinct_rows: int) -> int:
    """Forward + backward FLOPs of one training step (torch's counter: matmuls)."""
    from torch.utils.flop_counter import FlopCounterMode

    model = build(variant).train()
    model.distinct_points = distinct
    x, _ = packed_windows(BATCH, distinct_rows)
    counter = FlopCounterMode(display=False)
    with counter:
        with autocast(torch.device("cpu"), precision):
            logits, _ = model.forward_with_transform(x)
        logits.float().sum().backward()
    return int(counter.get_total_flops())


def bench_step(
    variant: str, precision: str, compiled: bool, distinct: bool, distinct_rows: int, steps: int
) -> dict:
    torch.manual_seed(0)
    n = BATCH * (steps + 3)
    x, y = packed_windows(n, distinct_rows)
    model = build(variant).train()
    model.distinct_points = distinct
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, fused=True)
    step = TrainStep(model, opt, torch.nn.CrossEntropyLoss(), precision, BATCH, compile=compiled)
    batches = EpochBatches(x, y, BATCH, torch.Generator().manual_seed(0), torch.device("cpu"))
    times = []
    it = batches.epoch()
    for i in range(steps + 2):
        t0 = time.perf_counter()
        xb, yb = next(it)  # the data loading is part of the step
        float(step(xb, yb))
        if i >= 2:  # after the compiling step and one warm-up step
            times.append(time.perf_counter() - t0)
    model.eval()
    dep = InferencePointNet(model, torch.bfloat16 if precision == "bf16" else torch.float32, 4)
    xi = torch.randn(64, POINTS, CHANNELS)
    with torch.inference_mode():
        dep(xi)
        t_inf = float("inf")
        for _ in range(3):
            t0 = time.perf_counter()
            dep(xi)
            t_inf = min(t_inf, time.perf_counter() - t0)
    return {
        "step_s": min(times),
        "compile_s": step.compile_s,
        "compiled": step.compiled,
        "error": step.error,
        "infer_wps": 64 / t_inf,
    }


def main() -> None:
    ap = _common.parser("bench_model", __doc__)
    ap.add_argument("--variants", nargs="+", default=["one_tnet", "pointnet"], choices=VARIANTS)
    ap.add_argument("--precision", default="auto", choices=["auto", "bf16", "fp32"])
    ap.add_argument(
        "--modes",
        nargs="+",
        default=["eager", "compiled", "compiled-distinct"],
        choices=["eager", "compiled", "eager-distinct", "compiled-distinct"],
    )
    ap.add_argument("--distinct-rows", type=int, default=73, help="distinct returns a window")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=5)
    args = ap.parse_args()
    setup_torch(args.threads, 0)  # threads once, flush denormals, malloc tuning: as train
    prec = resolve_precision(args.precision)
    run = _common.Run("bench_model", args, peaks=("fp32", "bf16"))
    peak = {d: run.peak(d) for d in ("fp32", "bf16")}
    print(
        f"torch {torch.__version__}, threads {torch.get_num_threads()}, native bf16 "
        f"{native_bf16()}, precision {args.precision} -> {prec}; load average "
        f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs (figures noisy when > threads)"
    )
    print(
        f"matmul peak (2048^3, best of 5): bf16 {peak['bf16']:.0f} GFLOP/s, "
        f"fp32 {peak['fp32']:.0f} GFLOP/s"
    )
    hdr = (
        f"{'variant':<9} {'params':>9} {'mode':<17} {'step ms':>8} {'floor ms':>8} "
        f"{'GFLOP/s':>8} {'%peak':>6} {'compile s':>9} {'infer b64 w/s':>13}"
    )
    print(hdr)
    print("-" * len(hdr))
    for v in args.variants:
        for mode in args.modes:
            compiled, distinct = mode.startswith("compiled"), mode.endswith("distinct")
            flops = step_flops(v, prec, distinct, args.distinct_rows)
            r = bench_step(v, prec, compiled, distinct, args.distinct_rows, args.steps)
            gf = flops / r["step_s"] / 1e9
            note = "" if not compiled or r["compiled"] else f"  (fell back: {r['error']})"
            print(
                f"{v:<9} {count_params(build(v)):>9d} {mode:<17} {r['step_s'] * 1e3:>8.1f} "
                f"{flops / peak[prec] / 1e6:>8.1f} {gf:>8.0f} {100 * gf / peak[prec]:>5.0f}% "
                f"{r['compile_s']:>9.1f} {r['infer_wps']:>13.0f}{note}",
                flush=True,
            )
            run.row(
                variant=v,
                precision=prec,
                mode=mode,
                step_ms=round(r["step_s"] * 1e3, 1),
                floor_ms=round(flops / peak[prec] / 1e6, 1),
                gflops=round(gf, 1),
                pct_peak=round(100 * gf / peak[prec], 1),
                compile_s=round(r["compile_s"], 1),
                infer_wps=round(r["infer_wps"]),
            )
    run.finish(
        {
            "variant": "variant",
            "precision": "precision",
            "mode": "mode",
            "step_ms": "step ms",
            "floor_ms": "floor ms",
            "gflops": "GFLOP/s",
            "pct_peak": "% of peak",
            "compile_s": "compile s",
            "infer_wps": "inference b64 windows/s",
        },
        note=f"Batch {BATCH} x {POINTS} points, {args.distinct_rows} distinct a window, "
        f"{args.threads} threads, min of {args.steps} steps. Targets: "
        + ", ".join(f"{k} <= {t:.0f} ms" for k, t in TARGET_MS.items())
        + ".",
    )
    print(
        f"step = batch {BATCH} x {POINTS} points ({args.distinct_rows} distinct a window): "
        f"gather + forward + loss + backward + Adam; "
        f"floor = step FLOPs / {prec} peak; targets (AMX machine, bf16): "
        + ", ".join(f"{k} <= {t:.0f} ms" for k, t in TARGET_MS.items())
    )
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
