"""The tiny simulated campaign run through the stages (conftest's session fixtures build it)."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from builders import REPO

LABEL_STAGES = ("ingest", "sync", "label_gps", "label_region", "merge_labels")

WINDOW_STAGES = ("split", "pack", "window")

TINY_REC = "tiny01_mixed"


@dataclass
class TinyRun:
    campaign: Path  # raw campaign (simulate tiny profile)
    root: Path  # --out-root of the stages: processed/, reports/

    def stage(self, name: str, campaign: Path | None = None, root: Path | None = None) -> None:
        import importlib

        mod = importlib.import_module(f"pipeline.stages.{name}")
        args = ["--out-root", str(root or self.root), "--params", str(REPO / "params.yaml")]
        if name != "extra_inputs":  # it reads processed/ only
            args += ["--campaign", str(campaign or self.campaign)]
        mod.main(args)

    def copy(self, dst: Path) -> TinyRun:
        """A private copy (campaign and outputs) a test may modify."""
        shutil.copytree(self.campaign, dst / "campaign")
        shutil.copytree(self.root, dst / "out")
        return TinyRun(dst / "campaign", dst / "out")


def labelled_tiny(campaign: Path, root: Path, site: int = 0) -> TinyRun:
    """The tiny profile simulated at airfield ``site`` into ``campaign`` and run through
    LABEL_STAGES with --out-root ``root`` (a site campaign, as generalise_site_* label it)."""
    from pipeline.core.base.params import SimulateParams
    from pipeline.core.simulator.simulation import simulate

    simulate(SimulateParams(profile="tiny", site=site, out=str(campaign)), campaign, progress=False)
    run = TinyRun(campaign, root)
    for s in LABEL_STAGES:
        run.stage(s)
    return run
