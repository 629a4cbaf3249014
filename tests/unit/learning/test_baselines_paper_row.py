"""The baselines' second row: Random Forest and XGBoost on the paper's five inputs, trained by
the train_baselines stage beside the row on `baselines.features` and scored by evaluate."""

import json

import numpy as np
import polars as pl
import pytest
import xgboost as xgb
import yaml
from builders.models import save_pointnet_dir
from builders.windows import window_meta

from pipeline.core.base import paths
from pipeline.core.base.feature_names import EXTRA_FEATURES
from pipeline.core.base.files import write_json, write_manifest
from pipeline.core.base.registry import (
    BASELINE_KIND,
    BASELINES,
    EVALUATED_MODELS,
    MODEL_DISPLAY,
    PAPER_BASELINES,
    WEIGHTS_FILE,
)
from pipeline.core.base.schema import FEATURES, NUM_CLASSES
from pipeline.core.dataset.features import resolve_features
from pipeline.core.dataset.samples import write_window_meta
from pipeline.core.dataset.shards import write_split
from pipeline.core.learning.model_io import load_model, load_random_forest
from pipeline.stages import evaluate as E
from pipeline.stages import train_baselines as B

P = 8
SCALE = (10.0, 10.0, 10.0, 1.0, 1.0)
DEFAULT_ROW = "paper+revisits"


def _split(labels: np.ndarray, recording: str, seed: int) -> dict:
    """Windows of P returns of one recording, every return once; the class readable from
    `power`, the extra inputs noise."""
    rng = np.random.default_rng(seed)
    n = labels.size // P
    pi = np.arange(n * P, dtype=np.int64).reshape(n, P)
    lab = labels[pi].astype(np.int8)
    feats = rng.normal(size=(n, P, 5)).astype(np.float32)
    feats[..., 3] = lab
    return {
        "features": feats,
        "extra": rng.normal(size=(n, P, len(EXTRA_FEATURES))).astype(np.float32),
        "labels": lab,
        "point_index": pi,
        "recording": np.full(n, recording),
        "window": np.arange(n),
        "start_ns": np.zeros(n, dtype=np.int64),
        "n_returns": np.full(n, P, dtype=np.int32),
    }


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """processed/windows (train, val, val_all with extra inputs) and the labelled points,
    then the train_baselines stage with the default row on paper+revisits."""
    root = tmp_path_factory.mktemp("paper_row")
    labels = np.arange(40 * P) % NUM_CLASSES
    d = root / paths.WINDOWS_DIR
    d.mkdir(parents=True)
    write_split(d / "train", _split(labels, "rec_a", 0), 16)
    val = _split(labels, "rec_a", 1)
    write_split(d / "val_all", val, 16)
    write_split(d / "val", val, 16)
    extra_scale = [1.0 + i for i in range(len(EXTRA_FEATURES))]
    write_json({"features": list(EXTRA_FEATURES), "scale": extra_scale}, d / "extra_meta.json")
    write_window_meta(window_meta(P, SCALE), root / paths.WINDOWS_META)
    write_manifest(d, "window")
    lp = root / paths.LABELED_POINTS
    lp.mkdir(parents=True)
    n = labels.size
    pl.DataFrame(
        {
            "recording": np.full(n, "rec_a"),
            "stamp_ns": np.arange(n, dtype=np.int64) * 1_000_000,
            "point": np.zeros(n, dtype=np.int32),
            "label": labels.astype(np.int8),
            "range_m": np.linspace(1, 59, n).astype(np.float32),
            "e": np.zeros(n, dtype=np.float32),
            "n": np.zeros(n, dtype=np.float32),
            "u": np.zeros(n, dtype=np.float32),
        }
    ).write_parquet(lp / "rec_a.parquet")
    write_manifest(lp, "merge_labels")
    params = {
        "window": {"points": P},
        "baselines": {
            "features": DEFAULT_ROW,
            "random_forest": {"n_estimators": 5},
            "xgboost": {"n_estimators": 5},
        },
        "evaluate": {"range_bins_m": [0, 20, 40, 60]},
    }
    (root / "params.yaml").write_text(yaml.safe_dump(params))
    mp = pytest.MonkeyPatch()
    mp.chdir(root)
    try:
        B.main([])
    finally:
        mp.undo()
    return root


def test_registry_names_the_paper_row_with_its_kind_and_inputs():
    assert set(PAPER_BASELINES) <= set(EVALUATED_MODELS)
    for kind in BASELINES:
        assert BASELINE_KIND[kind] == BASELINE_KIND[f"{kind}_paper"] == kind
        assert "paper's five inputs" in MODEL_DISPLAY[f"{kind}_paper"]


def test_paper_row_is_trained_on_exactly_the_paper_s_five_inputs(trained):
    default = list(resolve_features(DEFAULT_ROW))
    for kind in BASELINES:
        row = json.loads((trained / paths.model_dir(kind) / "meta.json").read_text())
        paper = json.loads((trained / paths.model_dir(f"{kind}_paper") / "meta.json").read_text())
        assert row["features"] == default and row["kind"] == kind
        assert paper["features"] == list(FEATURES)
        assert paper["name"] == f"{kind}_paper" and paper["kind"] == kind
        assert paper["scale"] == list(SCALE)
        # the same training rows, other columns
        assert paper["training_rows"] == row["training_rows"]
        ranges = json.loads(
            (trained / paths.model_dir(f"{kind}_paper") / "input_ranges.json").read_text()
        )
        assert list(ranges["features"]) == list(FEATURES)
        model = load_model(trained / paths.model_dir(f"{kind}_paper"))
        assert model.kind == kind and model.features == list(FEATURES)
    # the weights themselves take five columns
    d = trained / paths.model_dir("random_forest_paper")
    assert load_random_forest(d / WEIGHTS_FILE["random_forest"]).n_features_in_ == 5
    booster = xgb.Booster()
    booster.load_model(trained / paths.model_dir("xgboost_paper") / WEIGHTS_FILE["xgboost"])
    assert booster.num_features() == 5
    x = np.zeros((1, P, 5), np.float32)
    assert load_model(d).predict_proba(x).shape == (1, P, NUM_CLASSES)


def test_evaluate_scores_the_paper_row(trained, monkeypatch):
    save_pointnet_dir(trained / paths.POINTNET_DIR, "one_tnet", SCALE, P)
    write_manifest(trained / paths.POINTNET_DIR, "train")
    save_pointnet_dir(trained / paths.POINTNET_POSE_FREE_DIR, "one_tnet", SCALE, P, seed=1)
    write_manifest(trained / paths.POINTNET_POSE_FREE_DIR, "train_pose_free")
    monkeypatch.chdir(trained)
    E.main([])
    mj = json.loads((trained / "reports/metrics.json").read_text())
    assert set(EVALUATED_MODELS) <= set(mj)
    comparison = (trained / "reports/comparison.md").read_text()
    report = (trained / "reports/report.md").read_text()
    for name in PAPER_BASELINES:
        # the class is in `power`: the paper's five are enough
        assert mj[name]["accuracy"] > 0.9
        assert (trained / paths.model_report_dir(name)).is_dir()
        assert f"| {MODEL_DISPLAY[name]} |" in comparison
        assert MODEL_DISPLAY[name] in report
        assert f"({BASELINE_KIND[name]})" not in comparison
