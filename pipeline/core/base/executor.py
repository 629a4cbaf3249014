"""Run independent jobs (per-recording stage commands) on local processes or a Ray cluster.

`dvc repro` runs stages one after another; a campaign of a hundred recordings has a hundred
independent per-recording `ingest` jobs that could run side by side. `run_jobs` runs shell
commands in parallel: `local` (default) on this machine's cores, `ray` on a Ray cluster
(`pip install -e '.[cluster]'`; `ray.init(address)` joins a running cluster, no address starts
a local one). Ray workers must see the same repository path (a shared file system), since
each job reads and writes files there. Each job gets its share of the cores as its thread
count, so N jobs on N cores do not oversubscribe (torch and polars would each take them all).
"""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

EXECUTORS = ("local", "ray")
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "POLARS_MAX_THREADS", "RAYON_NUM_THREADS")


@dataclass(frozen=True)
class Job:
    name: str  # e.g. the DVC stage address, "recordings/rec01/dvc.yaml:ingest"
    cmd: str  # a shell command line
    cwd: str


@dataclass(frozen=True)
class JobResult:
    name: str
    returncode: int
    wall_s: float
    output_tail: str  # the last lines of stdout + stderr, for the error message


def thread_env(threads: int) -> dict[str, str]:
    env = dict(os.environ)
    for var in THREAD_VARS:
        env[var] = str(threads)
    return env


def run_one(job: Job, threads: int) -> JobResult:
    t0 = time.monotonic()
    proc = subprocess.run(
        job.cmd,
        shell=True,
        cwd=job.cwd,
        env=thread_env(threads),
        capture_output=True,
        text=True,
    )
    tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-20:])
    return JobResult(job.name, proc.returncode, time.monotonic() - t0, tail)


def _run_local(jobs, workers, threads, on_done):
    # threads suffice: each job is its own process
    with ThreadPoolExecutor(max_workers=workers) as pool:
        futures = [pool.submit(run_one, j, threads) for j in jobs]
        results = []
        for f in futures:
            results.append(f.result())
            on_done(results[-1])
    return results


def _run_ray(jobs, workers, threads, on_done, address):
    try:
        import ray
    except ImportError as exc:
        raise RuntimeError(
            "executor ray: the ray package is not installed (pip install -e '.[cluster]')"
        ) from exc
    started_here = not ray.is_initialized()
    if started_here:
        kwargs = {"address": address} if address else {"num_cpus": workers * threads}
        ray.init(include_dashboard=False, log_to_driver=False, **kwargs)
    try:
        remote = ray.remote(num_cpus=threads)(run_one)
        pending = [remote.remote(j, threads) for j in jobs]
        results = []
        for ref in pending:  # in submission order: the report lists jobs as given
            results.append(ray.get(ref))
            on_done(results[-1])
        return results
    finally:
        if started_here:
            ray.shutdown()


def run_jobs(
    jobs: list[Job],
    executor: str = "local",
    workers: int | None = None,
    cores: int | None = None,
    address: str | None = None,
    on_done: Callable[[JobResult], None] | None = None,
) -> list[JobResult]:
    """Run every job (they must be independent); results in the order of `jobs`."""
    if executor not in EXECUTORS:
        raise ValueError(f"executor: expected one of {EXECUTORS}, got {executor!r}")
    if not jobs:
        return []
    cores = cores or os.cpu_count() or 1
    workers = max(1, min(workers or cores, len(jobs)))
    threads = max(1, cores // workers)
    for j in jobs:
        if not Path(j.cwd).is_dir():
            raise ValueError(f"job {j.name}: working directory {j.cwd} does not exist")
    on_done = on_done or (lambda r: None)
    if executor == "local":
        return _run_local(jobs, workers, threads, on_done)
    return _run_ray(jobs, workers, threads, on_done, address)
