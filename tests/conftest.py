"""Shared test helpers: where the real-world samples are (../shared/realdata)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "tests" / "fixtures"


def realdata_dir() -> Path | None:
    """RADAR_REALDATA if set (only it), else <repo>/../shared/realdata or /work/shared/realdata."""
    if os.environ.get("RADAR_REALDATA"):
        candidates = [Path(os.environ["RADAR_REALDATA"])]
    else:
        candidates = [REPO.parent / "shared" / "realdata", Path("/work/shared/realdata")]
    for c in candidates:
        if c.is_dir():
            return c
    return None


@pytest.fixture
def realdata() -> Path:
    """The real-world samples folder; the test is skipped cleanly when it is absent."""
    d = realdata_dir()
    if d is None:
        pytest.skip("../shared/realdata is absent (set RADAR_REALDATA to point at it)")
    return d
