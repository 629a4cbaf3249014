"""Shared test builders: window files, model directories, the real-data folder.

Tests build what they need with these instead of copying the layout the stages write.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

from pipeline.core.base import paths
from pipeline.core.base.files import write_json, write_manifest
from pipeline.core.base.schema import CLASS_NAMES, FEATURES
from pipeline.core.dataset.samples import WindowMeta, write_window_meta

REPO = Path(__file__).resolve().parents[1]
FIXTURES = REPO / "tests" / "fixtures"  # small copies of real files (tests/fixtures/realdata)


def window_meta(points: int = 32, scale=(1.0,) * 5, length_ms: float = 200.0) -> WindowMeta:
    """The meta.json the window stage writes, for samples cut with these settings."""
    return WindowMeta(
        length_ms=length_ms,
        points=points,
        seed=0,
        features=tuple(FEATURES),
        scale=tuple(float(s) for s in scale),
        scale_percentile=99.0,
        fitted_on_returns=0,
    )


def write_windows_dir(
    root: Path, arrays: dict[str, dict], meta: WindowMeta, shard_samples: int = 2048
) -> Path:
    """processed/windows under `root`: one split (shards, core.dataset.shards) per entry of `arrays`
    plus meta.json."""
    from pipeline.core.dataset.shards import write_split

    d = root / paths.WINDOWS_DIR
    d.mkdir(parents=True, exist_ok=True)
    for name, arr in arrays.items():
        write_split(d / name, arr, shard_samples)
    write_window_meta(meta, root / paths.WINDOWS_META)
    write_manifest(d, "window")  # complete, as the window stage leaves it
    return d


def save_pointnet_dir(
    path: Path,
    variant: str,
    scale,
    points: int,
    seed: int = 0,
    precision: str = "fp32",
    length_ms: float = 200.0,
    tnet_head_std: float | None = None,
    features: tuple[str, ...] = FEATURES,
) -> Path:
    """A model directory as the train stage writes it (model.pt, meta.json and the manifest
    every reader checks them against; a test that edits a file rewrites it): random weights
    with non-trivial BatchNorm statistics (and TNet heads moved off the identity if asked),
    taking `features` (one scale each)."""
    import torch

    from pipeline.core.learning.model import build

    torch.manual_seed(seed)
    net = build(variant, in_channels=len(features))
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.normal_(0, 0.1)
            m.running_var.uniform_(0.5, 2.0)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.normal_(0, 0.1)
        if (
            tnet_head_std is not None
            and isinstance(m, torch.nn.Linear)
            and m.out_features in (25, 128 * 128)
        ):
            m.weight.data.normal_(0, tnet_head_std)
    path.mkdir(parents=True)
    torch.save(
        {
            "variant": variant,
            "in_channels": len(features),
            "num_classes": 5,
            "state_dict": net.state_dict(),
        },
        path / "model.pt",
    )
    write_json(
        {
            "name": path.name,
            "kind": variant,
            "class_names": list(CLASS_NAMES),
            "features": list(features),
            "scale": [float(s) for s in scale],
            "window": {"length_ms": length_ms, "points": points, "seed": 0},
            "precision": precision,
        },
        path / "meta.json",
    )
    write_manifest(path, "train")
    return path


def realdata_dir() -> Path | None:
    """../shared/realdata (real files made by other people), or None where it is absent."""
    candidates = [os.environ.get("RADAR_REALDATA"), REPO.parent / "shared" / "realdata"]
    candidates.append(Path("/work/shared/realdata"))
    for c in candidates:
        if c and Path(c).is_dir():
            return Path(c)
    return None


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

LABEL_STAGES = ("ingest", "sync", "label_gps", "label_region", "merge_labels")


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


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory) -> TinyRun:
    """simulate(profile=tiny), then ingest, sync, label_gps, label_region, merge_labels,
    extra_inputs."""
    from pipeline.core.base.params import SimulateParams
    from pipeline.core.simulator.simulation import simulate

    base = tmp_path_factory.mktemp("tiny_run")
    campaign = base / "campaign"
    simulate(SimulateParams(profile="tiny", out=str(campaign)), campaign, progress=False)
    run = TinyRun(campaign, base / "out")
    for s in LABEL_STAGES:
        run.stage(s)
    run.stage("extra_inputs")  # the pose-based inputs the window stage packs
    return run


WINDOW_STAGES = ("split", "pack", "window")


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


def write_window_subset(root: Path, src_root: Path, n_train: int, n_val: int) -> Path:
    """processed/windows under `root`: the first n_train / n_val samples of `src_root`'s."""
    from pipeline.core.dataset.samples import load_window_meta
    from pipeline.core.dataset.shards import SplitShards

    arrays = {}
    for name, n in (("train", n_train), ("val", n_val)):
        s = SplitShards(src_root / paths.WINDOWS_DIR / name)
        arrays[name] = {k: s.column(k)[:n] for k in s.arrays}
    d = write_windows_dir(root, arrays, load_window_meta(src_root / paths.WINDOWS_META))
    # the derived inputs' names and scale (train.features beyond the paper's, the default)
    extra_meta = src_root / paths.WINDOWS_EXTRA_META
    if extra_meta.is_file():
        shutil.copyfile(extra_meta, root / paths.WINDOWS_EXTRA_META)
        write_manifest(d, "window")  # the manifest covers every file of the folder
    return d
