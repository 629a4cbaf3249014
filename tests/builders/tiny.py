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
