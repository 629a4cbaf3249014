"""Shared test builders: what several test modules build (campaigns, recordings, window files,
model directories) in one place, so that no test module imports another.

    builders.campaign       raw campaigns: campaign.yaml, radar frames, flight-log CSVs,
                            boxes, regions; the poses ingested from the logs
    builders.radar_layouts  recordings in every real driver's PointCloud2 layout
    builders.recordings     PointCloud2 MCAP recordings written and read back
    builders.windows        processed/windows and labeled points as the stages write them,
                            toy samples
    builders.models         model directories and a model stand-in
    builders.tracking       a synthetic scene of tracked returns
    builders.tiny           the tiny simulated campaign run through the stages (conftest's fixtures)
    builders.tools          the user tools' and the stages' command lines and outputs
    builders.e2e            the tiny-profile dvc repro in a git copy, shared by tests/e2e/

tests/ is on sys.path (pyproject's pytest pythonpath), so tests import `from builders.x import y`.

The bench scripts (bench/) import them the same way: bench/_common.py puts tests/ on sys.path.
This is the one home of what tests and benches both build, because it only works this way
round: pytest's path holds tests/ but not bench/, which is a folder of scripts, not a package.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

FIXTURES = REPO / "tests" / "fixtures"  # small copies of real files (tests/fixtures/realdata)


def realdata_dir() -> Path | None:
    """../shared/realdata (real files made by other people), or None where it is absent."""
    candidates = [os.environ.get("RADAR_REALDATA"), REPO.parent / "shared" / "realdata"]
    candidates.append(Path("/work/shared/realdata"))
    for c in candidates:
        if c and Path(c).is_dir():
            return Path(c)
    return None


def repo_files(root: Path = REPO) -> list[str]:
    """The files of the git checkout at `root` that a copy of it needs, sorted and relative to
    it: those git tracks and those it does not ignore (new modules not committed yet count),
    less those deleted in the work tree."""
    out = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=root,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return sorted(f for f in set(out.split("\0")) - {""} if (root / f).is_file())
