"""Run the stale per-recording stages side by side, then hand the rest to `dvc repro`.

`dvc repro` runs one stage at a time. After adding many recordings (or on a fresh clone),
most of the work is per recording (`recordings/<rec>/dvc.yaml:ingest`, `...:label`,
`...:pack`) and independent:

    python -m pipeline.tools.backfill                    # local processes, one per core
    python -m pipeline.tools.backfill -j 8               # 8 at once (each gets cores/8 threads)
    python -m pipeline.tools.backfill --executor ray --ray-address auto   # a running Ray cluster
    python -m pipeline.tools.backfill window             # window and what it needs, nothing after
    dvc repro                                      # the campaign-wide rest

Round after round it runs every stale stage in scope whose upstream is up to date (they are
independent), through pipeline.core.base.executor, then records each with `dvc commit` (its deps
and outputs into dvc.lock, as `dvc repro` would). The scope is the given stages and what they
depend on, by default every per-recording stage and what it depends on. The outputs are those
of `dvc repro` (each stage's command is the same); `dvc status` afterwards names only what is
left. A failed job stops the run after its round, naming the stage and its output's last lines.
With Ray every worker must see this repository at the same path (a shared file system).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from pipeline.core.base.cli import add_debug, debug_enabled, parser, run_guarded
from pipeline.core.base.dvc_plan import in_scope, ready_stages
from pipeline.core.base.executor import EXECUTORS, Job, run_jobs


def main(argv: list[str] | None = None) -> None:
    ap = parser("pipeline.tools.backfill", __doc__)
    ap.add_argument(
        "targets", nargs="*", help="stages to bring up to date (`sync`: every recording's)"
    )
    ap.add_argument("--executor", choices=EXECUTORS, default="local")
    ap.add_argument("-j", "--jobs", type=int, default=None, help="jobs at once (default: cores)")
    ap.add_argument("--cores", type=int, default=None, help="cores to share (default: all)")
    ap.add_argument("--ray-address", default=None, help="Ray cluster address (default: local)")
    ap.add_argument("--dry", action="store_true", help="print the first round and stop")
    ap.add_argument("--root", type=Path, default=Path("."), help="the repository (default: .)")
    add_debug(ap)
    args = ap.parse_args(argv)

    def go() -> int:
        from dvc.repo import Repo

        root = args.root.resolve()
        os.chdir(root)  # DVC's stage addresses are relative to the working directory
        with Repo(str(root)) as repo:
            scope = in_scope(repo, args.targets)
        rounds = ran = 0
        t0 = time.monotonic()
        while True:
            with Repo(str(root)) as repo:  # a fresh index: the last round changed dvc.lock
                ready, stale = ready_stages(repo, scope)
                if not ready:
                    break
                print(
                    f"backfill: round {rounds + 1}: {len(ready)} stage(s) at once of "
                    f"{len(stale)} stale in scope"
                )
                if args.dry:
                    for p in ready:
                        print(f"  {p.address}: {p.cmd}")
                    return 0
                jobs = [Job(p.address, p.cmd, p.wdir) for p in ready]

                def done(r):
                    state = "ok" if r.returncode == 0 else f"FAILED (exit {r.returncode})"
                    print(f"  {r.name}: {state} in {r.wall_s:.1f} s", flush=True)

                results = run_jobs(
                    jobs, args.executor, args.jobs, args.cores, args.ray_address, done
                )
                failed = [r for r in results if r.returncode != 0]
                for r in results:
                    if r.returncode == 0:
                        repo.commit(r.name, force=True)
                if failed:
                    f = failed[0]
                    raise ValueError(
                        f"{len(failed)} stage(s) failed, first {f.name}:\n{f.output_tail}"
                    )
            rounds += 1
            ran += len(ready)
        with Repo(str(root)) as repo:
            left = sorted(repo.status())
        print(
            f"backfill: {ran} stage(s) in {rounds} round(s), {time.monotonic() - t0:.1f} s; "
            + (f"still stale: {', '.join(left)} (run dvc repro)" if left else "all up to date")
        )
        return 0

    sys.exit(run_guarded("backfill", go, debug_enabled(args)))


if __name__ == "__main__":
    main()
