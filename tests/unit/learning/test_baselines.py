import json

import numpy as np
import pytest
import yaml
from builders import REPO
from builders.windows import toy_windows, window_meta

from pipeline.core.base import paths
from pipeline.core.base.files import write_manifest
from pipeline.core.base.params import RandomForestParams, XGBoostParams
from pipeline.core.dataset.samples import write_window_meta
from pipeline.core.dataset.shards import write_split
from pipeline.core.learning.model_io import load_model, save_baseline
from pipeline.core.learning.train_baselines import (
    baseline_meta,
    fit_random_forest,
    fit_xgboost,
    sample_unique_mask,
    training_points,
)
from pipeline.stages import train_baselines as B


def test_sample_unique_mask_marks_first_occurrence_per_sample():
    pi = np.array([[5, 3, 5, 5, 3, 9], [3, 3, 3, 3, 3, 3]])
    m = sample_unique_mask(pi)
    assert m.tolist() == [[True, True, False, False, False, True], [True] + [False] * 5]


def test_training_points_counts_padding_once_and_copies_per_copy():
    # sample 0: returns 0,1 padded cyclically to 4; sample 1: an oversampled copy of it
    f = np.arange(2 * 4 * 5, dtype=np.float32).reshape(2, 4, 5)
    lab = np.array([[2, 0, 2, 0], [2, 0, 2, 0]], np.int8)
    pi = np.array([[0, 1, 0, 1], [0, 1, 0, 1]])
    x, y, counts = training_points(f, lab, pi, max_points=100, seed=0)
    assert x.shape == (4, 5) and sorted(y.tolist()) == [0, 0, 2, 2]
    assert counts["packed_points"] == 8 and counts["rows_unique_per_sample"] == 4
    x, y, counts = training_points(f, lab, pi, max_points=3, seed=0)
    assert y.size == 3 and counts["rows_used"] == 3
    x2, y2, _ = training_points(f, lab, pi, max_points=3, seed=0)
    assert np.array_equal(x, x2)  # seeded


@pytest.mark.parametrize("kind", ["random_forest", "xgboost"])
def test_fit_save_load_predict(tmp_path, kind):
    f, lab, pi = toy_windows(40)
    x, y, counts = training_points(f, lab, pi, 10_000, 0)
    if kind == "random_forest":
        model = fit_random_forest(x, y, RandomForestParams(n_estimators=20, max_depth=10))
    else:
        model = fit_xgboost(x, y, XGBoostParams(n_estimators=30, max_depth=4))
    save_baseline(kind, model, baseline_meta(kind, window_meta(32), {}, counts), tmp_path / "m")
    assert not list((tmp_path / "m").glob("*.joblib"))  # nothing that unpickles
    m = load_model(tmp_path / "m")
    assert m.kind == kind and m.name == kind
    ft, lt, _ = toy_windows(10, 32, 1)
    proba = m.predict_proba(ft)
    assert proba.shape == (10, 32, 5) and proba.dtype == np.float32
    assert np.allclose(proba.sum(-1), 1.0, atol=1e-5)
    assert (proba.argmax(-1) == lt).mean() > 0.7


def test_absent_training_class_keeps_its_column(tmp_path):
    f, lab, pi = toy_windows(40)
    keep = lab.ravel() != 3
    x = f.reshape(-1, 5)[keep]
    y = lab.ravel()[keep].astype(np.int64)
    rf = fit_random_forest(x, y, RandomForestParams(n_estimators=5, max_depth=5))
    save_baseline(
        "random_forest", rf, baseline_meta("random_forest", window_meta(32), {}, {}), tmp_path / "m"
    )
    proba = load_model(tmp_path / "m").predict_proba(f[:2])
    assert proba.shape == (2, 32, 5) and np.all(proba[..., 3] == 0)
    xb = fit_xgboost(x, y, XGBoostParams(n_estimators=3, max_depth=2))
    assert xb.inplace_predict(x[:4]).shape == (4, 5)


def test_stage_main(tmp_path, monkeypatch):
    d = tmp_path / "processed" / "windows"
    d.mkdir(parents=True)
    f, lab, pi = toy_windows(30, 16)
    write_split(d / "train", {"features": f, "labels": lab, "point_index": pi}, 7)
    write_window_meta(window_meta(16, (2.0,) * 5), tmp_path / paths.WINDOWS_META)
    write_manifest(d, "window")  # what the window stage leaves: a complete folder output
    (tmp_path / "params.yaml").write_text(
        yaml.safe_dump(
            {
                "window": {"points": 16},
                "baselines": {
                    "random_forest": {"n_estimators": 5, "max_train_points": 200},
                    "xgboost": {"n_estimators": 5},
                },
            }
        )
    )
    monkeypatch.chdir(tmp_path)
    B.main([])
    for kind in ("random_forest", "xgboost"):
        meta = json.loads((tmp_path / "models" / kind / "meta.json").read_text())
        assert meta["kind"] == kind and meta["scale"] == [2.0] * 5
        assert meta["window"]["points"] == 16
    rf_meta = json.loads((tmp_path / "models/random_forest/meta.json").read_text())
    assert rf_meta["training_rows"]["rows_used"] == 200
    assert load_model(tmp_path / "models/xgboost").predict_proba(f[:1]).shape == (1, 16, 5)


def test_default_baselines_see_the_default_pointnet_s_inputs():
    """params.yaml: the baselines train on what the PointNet trains on, whatever the preset;
    a set baselines.features wins."""
    from pipeline.core.base.params import baseline_features, load_params
    from pipeline.core.dataset.features import resolve_features

    p = load_params(REPO / "params.yaml")
    assert p.baselines.features is None
    assert resolve_features(baseline_features(p.baselines, p.train)) == resolve_features(
        p.train.features
    )
    paper = p.train.model_copy(update={"features": "paper"})
    assert baseline_features(p.baselines, paper) == "paper"
    mine = p.baselines.model_copy(update={"features": "paper+height"})
    assert baseline_features(mine, p.train) == "paper+height"


def test_fit_baselines_refuses_unresolved_inputs_with_a_clear_error():
    """`baselines.features: null` means the PointNet's inputs, which only the caller knows
    (its train section): fit_baselines says so instead of failing inside feature lookup."""
    from pipeline.core.base.params import BaselinesParams
    from pipeline.core.learning.train_baselines import fit_baselines

    with pytest.raises(ValueError, match="baselines.features is unset.*baseline_features"):
        next(fit_baselines(None, None, BaselinesParams(), None, "train"))


def test_train_baselines_reruns_when_the_pointnet_s_inputs_change():
    """dvc.yaml: the stage depends on the train keys that decide the PointNet's inputs."""
    import yaml

    st = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]["train_baselines"]
    assert {"baselines", "train.preset", "train.features"} <= set(st["params"])
