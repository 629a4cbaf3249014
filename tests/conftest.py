"""Shared fixtures: the real-data folder and the tiny simulated campaign, built once per
session. The builders they use, and that tests import, are in tests/builders/.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from builders import REPO, realdata_dir
from builders.tiny import WINDOW_STAGES, TinyRun, labelled_tiny

# Modules whose tests wait for the shared tiny `dvc repro` (builders.e2e.e2e_repo).
WAIT_FOR_THE_BUILD = ("test_incremental.py", "test_reliability_dvc.py", "test_sweep.py",
                      "test_unseen_campaigns.py")  # fmt: skip


def pytest_collection_modifyitems(items):
    """Run order, longest first and no worker waiting: test_e2e.py (whose worker builds the
    shared repro), the other modules with slow tests that do not need it (they keep the
    second worker busy meanwhile), the modules that need it, then the rest as collected. A
    stable sort of whole modules, so module-scoped fixtures are built once per worker. xdist
    hands out test_e2e.py's group first and the rest in this order."""
    slow = {item.path for item in items if item.get_closest_marker("slow")}

    def rank(item) -> int:
        name = item.path.name
        if name == "test_e2e.py":
            return 0
        if name in WAIT_FOR_THE_BUILD:
            return 2
        return 1 if item.path in slow else 3

    items.sort(key=rank)


@pytest.fixture
def realdata() -> Path:
    """The real-data folder; the test is skipped cleanly where it is absent."""
    d = realdata_dir()
    if d is None:
        pytest.skip("../shared/realdata is absent (real files are not part of a clone)")
    return d


# --------------------------------------------------------------------------------------
# A tiny simulated campaign run through the label stages (built once per session)
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> TinyRun:
    """simulate(profile=tiny), then ingest, sync, label_gps, label_region, merge_labels,
    extra_inputs."""
    base = tmp_path_factory.mktemp("tiny_run")
    run = labelled_tiny(base / "campaign", base / "out")
    run.stage("extra_inputs")  # the pose-based inputs the window stage packs
    return run


@pytest.fixture(scope="session")
def tiny_windows(tiny_run, tmp_path_factory) -> Path:
    """A --out-root holding the tiny campaign's processed/windows (split, oversample, window
    run on a private copy of `tiny_run`)."""
    import importlib

    run = tiny_run.copy(tmp_path_factory.mktemp("tiny_windows"))
    for s in WINDOW_STAGES:
        mod = importlib.import_module(f"pipeline.stages.{s}")
        mod.main(["--out-root", str(run.root), "--params", str(REPO / "params.yaml")])
    return run.root
