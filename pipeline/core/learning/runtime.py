"""Where and how torch runs: device, autocast precision, threads, allocator, determinism.

Precision ``auto`` (the default of ``train.precision``) is bf16 where the CPU multiplies bf16
natively (AMX or AVX512-BF16; on CUDA always) and fp32 elsewhere: on an AVX-512 CPU without
those units (e.g. Skylake-SP) oneDNN emulates bf16 and a bf16 matmul runs 3-6x *slower* than
fp32 (measured: 20-36 vs 120-190 GFLOP/s on 2 such cores), so bf16 there only costs time.
"""

from __future__ import annotations

import functools
import os
import sys
from contextlib import nullcontext
from pathlib import Path

import torch

PRECISIONS = ("auto", "bf16", "fp32")


def select_device() -> torch.device:
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


@functools.lru_cache(maxsize=1)
def cpu_flags() -> frozenset[str]:
    """The CPU feature flags of /proc/cpuinfo (empty where there is none, e.g. macOS)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        if line.startswith("flags"):
            return frozenset(line.split(":", 1)[1].split())
    return frozenset()


def native_bf16(device: torch.device | None = None) -> bool:
    """True where bf16 matmuls run on bf16 hardware: CUDA, or a CPU with AMX-BF16 or
    AVX512-BF16 (env RADAR_NATIVE_BF16=0/1 overrides, e.g. for tests)."""
    env = os.environ.get("RADAR_NATIVE_BF16")
    if env in ("0", "1"):
        return env == "1"
    if device is not None and device.type == "cuda":
        return True
    return bool({"amx_bf16", "avx512_bf16"} & cpu_flags())


def resolve_precision(precision: str, device: torch.device | None = None) -> str:
    """bf16 | fp32 for a requested precision (auto -> bf16 only on native-bf16 hardware)."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision: expected one of {list(PRECISIONS)}, got {precision!r}")
    if precision == "auto":
        return "bf16" if native_bf16(device) else "fp32"
    return precision


def autocast(device: torch.device, precision: str):
    precision = resolve_precision(precision, device)
    if precision == "bf16":
        return torch.autocast(device.type, dtype=torch.bfloat16)
    return nullcontext()


def keep_freed_memory() -> None:
    """Stop glibc from handing big freed blocks back to the OS (Linux/glibc only; else no-op).

    By default every activation over the mmap threshold (e.g. 8192 x 2048 bf16 = 32 MB) is
    unmapped when freed and page-faulted in again on the next step: measured ~78k minor faults
    per one_tnet training step, ~80 % of them gone with this. Process-wide, harmless elsewhere.
    """
    import ctypes

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return
    m_trim_threshold, m_mmap_threshold = -1, -3
    libc.mallopt(m_mmap_threshold, 1 << 30)
    libc.mallopt(m_trim_threshold, 1 << 30)


_THREADS_SET: int | None = None


def set_threads(threads: int | None) -> None:
    """Set torch's intra-op thread count once per process (a no-op when already that
    number: calling torch.set_num_threads per batch rebuilds the OpenMP pool's state)."""
    global _THREADS_SET
    if not threads or threads == _THREADS_SET:
        return
    if torch.get_num_threads() != threads:
        torch.set_num_threads(threads)
    _THREADS_SET = threads


def setup_torch(threads: int, seed: int) -> None:
    keep_freed_memory()
    set_threads(threads)
    # Tiny gradients make Adam's second moment denormal, and denormals are slow on x86.
    torch.set_flush_denormal(True)
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True, warn_only=True)


__all__ = [
    "PRECISIONS",
    "autocast",
    "cpu_flags",
    "keep_freed_memory",
    "native_bf16",
    "resolve_precision",
    "select_device",
    "set_threads",
    "setup_torch",
]
