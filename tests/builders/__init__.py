"""Shared test builders: what several test modules build (campaigns, recordings, window files,
model directories) in one place, so that no test module imports another.

    builders.campaign       raw campaigns: campaign.yaml, radar frames, flight-log CSVs
    builders.radar_layouts  recordings in every real driver's PointCloud2 layout
    builders.recordings     PointCloud2 MCAP recordings written and read back
    builders.windows        processed/windows and labeled points as the stages write them
    builders.models         model directories and a model stand-in
    builders.tracking       a synthetic scene of tracked returns
    builders.tiny           the tiny simulated campaign run through the stages (conftest's fixtures)
    builders.tools          the user tools' command lines and outputs
    builders.e2e            the tiny-profile dvc repro in a git copy, shared by tests/e2e/

tests/ is on sys.path (pyproject's pytest pythonpath), so tests import `from builders.x import y`.
"""

from __future__ import annotations

import os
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
