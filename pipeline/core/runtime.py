"""Where and how torch runs: device, autocast precision, threads, allocator, determinism."""

from __future__ import annotations

from contextlib import nullcontext

import torch


def select_device() -> torch.device:
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def autocast(device: torch.device, precision: str):
    if precision == "bf16":
        return torch.autocast(device.type, dtype=torch.bfloat16)
    if precision == "fp32":
        return nullcontext()
    raise ValueError(f"train.precision: expected bf16 or fp32, got {precision!r}")


def keep_freed_memory() -> None:
    """Stop glibc from handing big freed blocks back to the OS (Linux/glibc only; else no-op).

    By default every activation over the mmap threshold (e.g. 8192 x 2048 bf16 = 32 MB) is
    unmapped when freed and page-faulted in again on the next step: measured ~78k minor faults
    per one_tnet training step, ~80 % of them gone with this. Process-wide, harmless elsewhere.
    """
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return
    m_trim_threshold, m_mmap_threshold = -1, -3
    libc.mallopt(m_mmap_threshold, 1 << 30)
    libc.mallopt(m_trim_threshold, 1 << 30)


def setup_torch(threads: int, seed: int) -> None:
    keep_freed_memory()
    torch.set_num_threads(threads)
    # Tiny gradients make Adam's second moment denormal, and denormals are slow on x86.
    torch.set_flush_denormal(True)
    torch.manual_seed(seed)
    torch.use_deterministic_algorithms(True, warn_only=True)
