"""Shared fixtures: a tiny simulated campaign run through the label stages (built once)."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LABEL_STAGES = ("ingest", "sync", "label_gps", "label_region", "merge_labels")


@dataclass
class TinyRun:
    campaign: Path  # raw campaign (simulate tiny profile)
    root: Path  # --out-root of the stages: processed/, reports/

    def stage(self, name: str, campaign: Path | None = None, root: Path | None = None) -> None:
        import importlib

        mod = importlib.import_module(f"pipeline.{name}")
        mod.main(
            [
                "--campaign",
                str(campaign or self.campaign),
                "--out-root",
                str(root or self.root),
                "--params",
                str(REPO / "params.yaml"),
            ]
        )

    def copy(self, dst: Path) -> TinyRun:
        """A private copy (campaign and outputs) a test may modify."""
        shutil.copytree(self.campaign, dst / "campaign")
        shutil.copytree(self.root, dst / "out")
        return TinyRun(dst / "campaign", dst / "out")


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> TinyRun:
    """simulate(profile=tiny), then ingest, sync, label_gps, label_region, merge_labels."""
    from pipeline.core.params import SimulateParams
    from pipeline.core.simulator.simulation import simulate

    base = tmp_path_factory.mktemp("tiny_run")
    campaign = base / "campaign"
    simulate(SimulateParams(profile="tiny", out=str(campaign)), campaign, progress=False)
    run = TinyRun(campaign, base / "out")
    for s in LABEL_STAGES:
        run.stage(s)
    return run
