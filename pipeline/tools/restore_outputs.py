"""Restore every stage output to the bytes dvc.lock records (after a failed `dvc repro -s`).

DVC deletes a stage's outputs before it runs the stage, so `dvc repro -s train` with a bad
`train.*` value (check_params is skipped by -s) leaves none; git-tracked metrics are not in
DVC's cache. This puts back the cached outputs (`dvc checkout --force`) and the git-tracked
ones (from HEAD, only where the bytes are the lock's), then checks every file against the
lock. Exit status 2 names what could not be restored.

  python -m pipeline.tools.restore_outputs            # every stage
  python -m pipeline.tools.restore_outputs train      # the named stages (DVC target names)
"""

from __future__ import annotations

import sys

from pipeline.core.base.cli import add_debug, debug_enabled, parser, run_guarded
from pipeline.core.base.restore import restore_outputs


def main(argv: list[str] | None = None) -> int:
    ap = parser("pipeline.tools.restore_outputs", __doc__)
    ap.add_argument("stages", nargs="*", help="DVC stage names (default: every stage)")
    ap.add_argument("--repo", default=".", help="the project folder (default: .)")
    add_debug(ap)
    args = ap.parse_args(argv)

    def go() -> int:
        res = restore_outputs(args.repo, args.stages or None)
        print(
            f"restore_outputs: {len(res.from_cache)} from DVC's cache, {len(res.from_git)} "
            f"from git, {res.unchanged} git-tracked unchanged"
        )
        if res.failed:
            raise ValueError(f"{len(res.failed)} not restored: " + "; ".join(res.failed[:5]))
        return 0

    return run_guarded("restore_outputs", go, debug_enabled(args))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
