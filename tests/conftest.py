"""Shared fixtures: the real-data folder and the tiny simulated campaign, built once per
session. The builders they use, and that tests import, are in tests/builders/.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from builders import REPO, realdata_dir
from builders.tiny import WINDOW_STAGES, TinyRun, labelled_tiny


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
