"""What every bench script shares: the machine, the matmul peak, timing and the results file.

A benchmark figure means little without the machine it ran on and how busy that machine was,
so every script measures the matmul peak in the same run (a shared or throttled CPU shows up
as a low peak, and the fraction of the peak compares across machines) and writes its figures
with both to ``bench/results/<name>.json``; ``python bench/report.py`` turns those files into
the tables of docs/BENCHMARKS.md.

Importing it also puts the repository and tests/ on sys.path: the scripts import the project
as ``pipeline`` and the synthetic inputs they share with the tests (campaigns, recordings,
command lines) as ``builders``, from tests/builders/, the one home of that code (its
docstring says why there).
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import os
import platform
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"
# the scripts run as `python bench/<name>.py` from anywhere
for _path in (REPO / "tests", REPO):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

# the CPU features that decide which kernels run: AVX2 and AVX-512 for numpy and fp32 torch,
# AVX512-BF16 and AMX for native bf16 (train.precision: auto trains in bf16 only with them)
FLAGS = {
    "avx2": "AVX2",
    "avx512f": "AVX-512",
    "avx512_bf16": "AVX512-BF16",
    "amx_tile": "AMX",
}


def cpu() -> dict[str, Any]:
    """The CPU model, its flags that matter here and the number of CPUs this process sees."""
    model, flags = platform.processor() or platform.machine(), set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and model in ("", platform.machine(), "x86_64"):
                model = value.strip()
            elif key.strip() == "flags" and not flags:
                flags = set(value.split())
    except OSError:
        pass
    return {
        "model": model,
        "flags": [name for flag, name in FLAGS.items() if flag in flags],
        "cpus": len(os.sched_getaffinity(0))
        if hasattr(os, "sched_getaffinity")
        else os.cpu_count(),
    }


def machine_label(c: dict[str, Any]) -> str:
    """One cell: `AMD EPYC, 2 CPUs (AVX2, AVX-512, AVX512-BF16; no AMX)`."""
    have = [n for n in FLAGS.values() if n in c["flags"]]
    lack = [n for n in FLAGS.values() if n not in c["flags"]]
    flags = ", ".join(have) + (f"; no {', '.join(lack)}" if lack else "")
    return f"{c['model']}, {c['cpus']} CPUs ({flags})"


def timed(fn: Callable[[], Any], repeats: int, warmup: int = 1) -> list[float]:
    """Seconds of each of ``repeats`` calls after ``warmup`` untimed ones."""
    for _ in range(warmup):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def best_of(fn: Callable[[], Any], repeats: int = 3) -> tuple[float, Any]:
    """The fastest of ``repeats`` calls (a shared CPU only ever slows a run) and its result."""
    best, out = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def matmul_peak(dtype: str = "fp32", n: int = 2048, repeats: int = 5) -> float:
    """Best-of GFLOP/s of an n x n x n matmul: this machine's usable peak for ``dtype`` now.

    torch's matmul where torch is installed (the kernels the model runs), numpy's otherwise.
    """
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a project dependency
        import numpy as np

        a = np.random.default_rng(0).standard_normal((n, n), dtype=np.float32)
        return 2 * n**3 / min(timed(lambda: a @ a, repeats, 1)) / 1e9
    dt = {"fp32": torch.float32, "bf16": torch.bfloat16}[dtype]
    a, b = torch.randn(n, n, dtype=dt), torch.randn(n, n, dtype=dt)
    with torch.inference_mode():
        return 2 * n**3 / min(timed(lambda: torch.mm(a, b), repeats, 1)) / 1e9


def parser(name: str, doc: str | None) -> argparse.ArgumentParser:
    """The script's parser (``--help`` prints its docstring) with the results-file flags."""
    ap = argparse.ArgumentParser(
        prog=f"bench/{name}.py",
        description=doc,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument(
        "--results",
        type=Path,
        default=RESULTS / f"{name}.json",
        help=f"write the figures here (default: bench/results/{name}.json)",
    )
    ap.add_argument("--no-results", action="store_true", help="print only; write no file")
    return ap


class Run:
    """One benchmark run: the machine and its peak at the start, rows, then the results file.

    ``peaks`` are measured at the start and again at the end; the table quotes the lower of
    the two, so a run that shared its CPU with other work says so.
    """

    def __init__(self, name: str, args: argparse.Namespace, peaks: Sequence[str] = ("fp32",)):
        self.name, self.args, self.rows = name, args, []
        self.load = [os.getloadavg()[0]]
        self.dtypes = tuple(peaks)
        self.peaks = {d: [matmul_peak(d)] for d in self.dtypes}
        self.t0 = time.perf_counter()
        c = cpu()
        print(
            f"{name}: {machine_label(c)}; matmul peak "
            + ", ".join(f"{d} {v[0]:.0f} GFLOP/s" for d, v in self.peaks.items())
            + f"; load average {self.load[0]:.1f}",
            flush=True,
        )

    def peak(self, dtype: str = "fp32") -> float:
        return min(self.peaks[dtype])

    def row(self, **figures: Any) -> dict[str, Any]:
        self.rows.append(figures)
        return figures

    def finish(self, columns: dict[str, str], note: str = "") -> Path | None:
        """Write bench/results/<name>.json; ``columns`` maps row keys to table headers."""
        for d in self.dtypes:
            self.peaks[d].append(matmul_peak(d))
        self.load.append(os.getloadavg()[0])
        c = cpu()
        shared = max(self.load) > 1.5 * c["cpus"] or any(
            min(v) < 0.7 * max(v) for v in self.peaks.values()
        )
        record = {
            "bench": self.name,
            "command": "python bench/"
            + self.name
            + ".py "
            + " ".join(a for a in sys.argv[1:] if not a.startswith("--results")),
            "date": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
            "machine": {**c, "label": machine_label(c)},
            "versions": _versions(),
            "load_average": self.load,
            "shared": shared,
            "matmul_peak_gflops": {d: min(v) for d, v in self.peaks.items()},
            "matmul_peak_start_end": self.peaks,
            "wall_s": time.perf_counter() - self.t0,
            "columns": columns,
            "rows": self.rows,
            "note": note,
        }
        if self.args.no_results:
            return None
        path = Path(self.args.results)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(record, indent=2, sort_keys=False) + "\n")
        print(f"wrote {path}")
        return path


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for mod in ("numpy", "torch", "polars", "pyarrow"):
        try:
            out[mod] = __import__(mod).__version__
        except ImportError:
            pass
    return out


def simulated_campaign(out: Path, profile: str = "tiny", seed: int = 0, **params: Any) -> dict:
    """A campaign in the real formats from the project's simulator (what `simulate` writes)."""
    from pipeline.core.base.params import SimulateParams
    from pipeline.core.simulator.simulation import simulate

    return simulate(SimulateParams(profile=profile, seed=seed, **params), out, progress=False)


def paced_mcap(
    dst: Path,
    schema: tuple[str, str, bytes],
    channel: tuple[str, str],
    messages: Iterable[tuple[int, bytes]],
    speed: float = 1.0,
    library: str = "bench",
    on_write: Callable[[int], None] | None = None,
) -> dict[str, float]:
    """Write ``messages`` ((log time ns, data), in order) into a new MCAP at ``dst`` as a
    sensor would: each at its log time relative to the first (``speed`` times real time),
    unchunked and flushed, so that a reader tailing the file sees it at once (predict
    --follow's input). ``schema``: (name, encoding, data); ``channel``: (topic, message
    encoding); ``on_write(log_time)`` after each message. Returns frames and wall seconds."""
    from mcap.writer import Writer

    n, t_first, t0 = 0, None, time.perf_counter()
    with dst.open("wb") as fh:
        w = Writer(fh, use_chunking=False)
        w.start(profile="ros2", library=library)
        ch = w.register_channel(channel[0], channel[1], w.register_schema(*schema))
        for log_time, data in messages:
            if t_first is None:
                t_first = log_time
            delay = t0 + (log_time - t_first) / 1e9 / speed - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            w.add_message(ch, log_time=log_time, data=data, publish_time=log_time)
            fh.flush()
            if on_write is not None:
                on_write(log_time)
            n += 1
        w.finish()
    return {"frames": n, "wall_s": time.perf_counter() - t0}
