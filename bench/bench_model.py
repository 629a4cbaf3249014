"""Print PointNet training-step time and inference throughput per variant and precision.

    .venv/bin/python bench/bench_model.py [--variants one_tnet ...] [--threads 2] [--compile]

Also measures this machine's bf16/fp32 matmul peak in the same run, so the figures can be
judged against it (the CPU is shared with other jobs: compare figures from one run only).
Targets: one_tnet training step (batch 32, 256 points) <= 200 ms in bf16; inference
>= 500 windows/s at batch 64 in bf16.
"""

from __future__ import annotations

import argparse
import sys
import time
from contextlib import nullcontext
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere

from pipeline.core.model import ORTHO_WEIGHT, VARIANTS, build, count_params, orthogonality_loss  # noqa: E402
from pipeline.core.runtime import keep_freed_memory  # noqa: E402


def _autocast(precision: str):
    return torch.autocast("cpu", dtype=torch.bfloat16) if precision == "bf16" else nullcontext()


def _best_of(fn, repeats: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    times.sort()
    return times[len(times) // 2]  # median: robust to other jobs on the shared cores


def matmul_peak(dtype: torch.dtype, n: int = 2048, repeats: int = 5) -> float:
    a = torch.randn(n, n, dtype=dtype)
    b = torch.randn(n, n, dtype=dtype)
    t = _best_of(lambda: torch.mm(a, b), repeats)
    return 2 * n**3 / t / 1e9


def bench_variant(variant: str, precision: str, compile_: bool, steps: int) -> tuple[float, float]:
    torch.manual_seed(0)
    model = build(variant)
    fwd = torch.compile(model.forward_with_transform) if compile_ else model.forward_with_transform
    opt = torch.optim.Adam(model.parameters(), lr=1e-3, fused=True)
    x = torch.randn(32, 256, 5)
    y = torch.randint(0, 5, (32, 256))
    loss_fn = torch.nn.CrossEntropyLoss()

    def train_step():
        opt.zero_grad(set_to_none=True)
        with _autocast(precision):
            logits, t_feat = fwd(x)
        loss = loss_fn(logits.float().reshape(-1, 5), y.reshape(-1))
        loss = loss + ORTHO_WEIGHT * orthogonality_loss(t_feat)
        loss.backward()
        opt.step()

    model.train()
    step_s = _best_of(train_step, steps)

    model.eval()
    xi = torch.randn(64, 256, 5)

    def infer():
        with torch.inference_mode(), _autocast(precision):
            fwd(xi)

    infer_s = _best_of(infer, steps)
    return step_s, 64 / infer_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=VARIANTS)
    ap.add_argument("--precisions", nargs="+", default=["bf16", "fp32"], choices=["bf16", "fp32"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=7)
    ap.add_argument("--compile", action="store_true")
    ap.add_argument(
        "--no-malloc-tuning",
        action="store_true",
        help="leave glibc's mmap threshold alone (train.keep_freed_memory off)",
    )
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)  # as pipeline.train.setup_torch
    if not args.no_malloc_tuning:
        keep_freed_memory()
    import os

    print(
        f"torch {torch.__version__}, threads {torch.get_num_threads()}, compile {args.compile}, "
        f"load average {os.getloadavg()[0]:.1f} (other jobs share these cores)"
    )
    for name, dt in (("bf16", torch.bfloat16), ("fp32", torch.float32)):
        print(f"matmul peak {name}: {matmul_peak(dt):8.1f} GFLOP/s (2048^3 mm, median)")
    print(
        f"{'variant':15s} {'params':>9s} {'prec':>5s} {'train step ms':>14s} {'infer win/s':>12s}"
    )
    for v in args.variants:
        n = count_params(build(v))
        for prec in args.precisions:
            step_s, wps = bench_variant(v, prec, args.compile, args.steps)
            print(f"{v:15s} {n:9d} {prec:>5s} {step_s * 1e3:14.1f} {wps:12.0f}", flush=True)
    print(f"load average at the end {os.getloadavg()[0]:.1f}")
    print(
        "targets: one_tnet bf16 train step <= 200 ms (batch 32 x 256); inference >= 500 win/s "
        "(batch 64, bf16)"
    )


if __name__ == "__main__":
    main()
