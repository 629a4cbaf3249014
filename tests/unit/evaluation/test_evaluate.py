"""evaluate against synthetic windows, synthetic labeled points and a fake model.

The fake model reads the true class back from the power channel, except that it misses the
Mini beyond 30 m (calls it ground): so every expected number is known in closed form.
"""

import gc
import json
import re
import weakref
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from builders.windows import window_meta

from pipeline.core.base import paths
from pipeline.core.base.files import write_manifest
from pipeline.core.base.params import EvaluateParams
from pipeline.core.base.registry import EVALUATED_MODELS
from pipeline.core.base.schema import CLASS_NAMES, NUM_CLASSES
from pipeline.core.dataset.packing import first_occurrence
from pipeline.core.dataset.samples import windows_from_arrays, write_window_meta
from pipeline.core.dataset.shards import write_split
from pipeline.core.evaluation.evaluate import Scored, point_table, thin_counts
from pipeline.stages import evaluate as E

SCALE = np.array([10.0, 10.0, 10.0, 1.0, 1.0])
P = 8
META = window_meta(P, SCALE)


class FakeModel:
    def __init__(self, name, kind="baseline", scale=SCALE):
        self.name, self.kind = name, kind
        self.class_names = list(CLASS_NAMES)
        self.features = ["x", "y", "z", "power", "doppler"]
        self.scale = np.asarray(scale)
        self.window = {"length_ms": 200.0, "points": P, "seed": 0}

    def predict_proba(self, features):
        cls = np.rint(features[..., 3]).astype(int)
        rng = features[..., 0] * SCALE[0]
        cls = np.where((cls == 3) & (rng > 30), 0, cls)
        return np.eye(NUM_CLASSES, dtype=np.float32)[cls]


def make_points():
    """Two recordings; rec_a holds every class, rec_b only ground and m300."""
    rng = np.random.default_rng(0)
    a_labels = np.r_[np.zeros(40), np.ones(10), np.full(6, 2), np.full(20, 3), np.full(8, 4)]
    b_labels = np.r_[np.zeros(30), np.ones(12)]
    labels = np.r_[a_labels, b_labels].astype(np.int8)
    n = labels.size
    recording = np.r_[np.full(a_labels.size, "rec_a"), np.full(b_labels.size, "rec_b")]
    range_m = rng.uniform(1, 59, n)
    range_m[labels == 3] = np.linspace(2, 58, (labels == 3).sum())  # Mini: 2..58 m
    return pl.DataFrame(
        {
            "recording": recording,
            "stamp_ns": np.arange(n, dtype=np.int64) * 1_000_000,
            "point": np.zeros(n, dtype=np.int32),
            "label": labels,
            "range_m": range_m.astype(np.float32),
            "e": (range_m * np.cos(np.arange(n))).astype(np.float32),
            "n": (range_m * np.sin(np.arange(n))).astype(np.float32),
            "u": np.zeros(n, dtype=np.float32),
        }
    )


def pack(points, sampled, seed=0):
    """val_all-style windows (every return once, last window padded by repeats) or sampled."""
    rng = np.random.default_rng(seed)
    rows, recs = [], []
    for rec in ("rec_a", "rec_b"):
        idx = np.flatnonzero(points["recording"].to_numpy() == rec)
        for start in range(0, idx.size, P):
            chunk = idx[start : start + P]
            if sampled:
                chunk = rng.choice(idx, P)  # repeats allowed, as Algorithm 1 cycles
            else:
                chunk = np.resize(chunk, P)  # pad by cycling: repeats only at the end
            rows.append(chunk)
            recs.append(rec)
    pi = np.stack(rows).astype(np.int64)
    lab = points["label"].to_numpy()[pi].astype(np.int8)
    rng_m = points["range_m"].to_numpy()[pi]
    feats = np.zeros(pi.shape + (5,), dtype=np.float32)
    feats[..., 0] = rng_m / SCALE[0]
    feats[..., 3] = lab
    return {
        "features": feats,
        "labels": lab,
        "point_index": pi,
        "recording": np.array(recs),
        "window": np.arange(len(recs)),
        "start_ns": np.zeros(len(recs), dtype=np.int64),
        "n_returns": np.full(len(recs), P, dtype=np.int32),
    }


@pytest.fixture()
def inputs():
    points = make_points()
    windows = {
        "all_returns": windows_from_arrays(pack(points, False), "all_returns", "val_all.npz"),
        "sampled": windows_from_arrays(pack(points, True), "sampled", "val.npz"),
    }
    models = {
        "pointnet": FakeModel("pointnet", "one_tnet"),
        "random_forest": FakeModel("random_forest"),
        "xgboost": FakeModel("xgboost"),
    }
    return points, windows, models


PARAMS = EvaluateParams(range_bins_m=[0, 10, 20, 30, 40, 60], range_min_support=2)


def test_first_occurrence_scores_each_return_once():
    pi = np.array([[3, 1, 3], [1, 2, 0]])
    assert first_occurrence(pi).tolist() == [[True, True, False], [False, True, True]]


def test_all_returns_scores_every_return_once_and_metrics_are_exact(inputs):
    points, windows, models = inputs
    res = E.evaluate(models, windows, points, PARAMS, META)
    head = res.models["pointnet"].protocols["all_returns"]
    assert head.metrics.total == points.height
    assert np.unique(head.point_index).size == points.height
    labels = points["label"].to_numpy()
    mini_seen = ((labels == 3) & (points["range_m"].to_numpy() <= 30)).sum() / (labels == 3).sum()
    assert head.metrics.recall[3] == pytest.approx(mini_seen)
    assert head.metrics.precision[3] == 1.0
    assert head.metrics.recall[0] == 1.0 and head.metrics.precision[0] < 1.0
    # sampled counts every packed slot, repeats included
    sampled = res.models["pointnet"].protocols["sampled"].metrics
    assert sampled.total == windows["sampled"].labels.size
    c = res.counts["protocols"]["all_returns"]
    assert c["scored"] == points.height and c["repeats_not_scored"] == c["slots"] - points.height
    # range bins: the Mini is fully seen out to 30 m, never beyond
    assert E.mini_reach_m(res.models["pointnet"].range_table, 2) == 30.0
    # BEV default: the recording with most classes
    assert res.bev_recording == "rec_a"
    assert res.bev_points.height == (points["recording"] == "rec_a").sum()
    bev = res.bev_points
    assert (bev["label"].to_numpy() == labels[bev["point_index"].to_numpy()]).all()


class OneAtATime(Mapping):
    """Models made on access, as model_io.LazyModels loads them; records whether an earlier
    model was still alive when the next one was asked for."""

    def __init__(self, names):
        self.names, self.alive_at_load, self.loaded = list(names), [], []
        self._refs = []

    def __getitem__(self, name):
        self.loaded.append(name)
        gc.collect()
        self.alive_at_load.append(sum(r() is not None for r in self._refs))
        m = FakeModel(name, "one_tnet" if name == "pointnet" else "baseline")
        self._refs.append(weakref.ref(m))
        return m

    def __iter__(self):
        return iter(self.names)

    def __len__(self):
        return len(self.names)


def test_models_scored_one_at_a_time_share_the_protocols_truth(inputs):
    points, windows, models = inputs
    lazy = OneAtATime(models)
    res = E.evaluate(lazy, windows, points, PARAMS, META)
    assert lazy.alive_at_load == [0, 0, 0]  # no model held while the next one loads
    # the baselines first (their memory is handed back), the PointNet last; reports in order
    assert lazy.loaded == ["random_forest", "xgboost", "pointnet"]
    assert list(res.models) == list(models)
    ref = E.evaluate(models, windows, points, PARAMS, META)
    for name in models:
        for proto in ("all_returns", "sampled"):
            s, r = res.models[name].protocols[proto], ref.models[name].protocols[proto]
            assert np.array_equal(s.cm, r.cm) and s.y_pred.dtype == np.int8
            # one array of labels and point indices per protocol, whatever the model count
            first = res.models["pointnet"].protocols[proto]
            assert s.y_true is first.y_true and s.point_index is first.point_index
    assert res.bev_points.equals(ref.bev_points)


def test_point_table_keeps_what_scoring_needs(inputs):
    points, windows, models = inputs
    table = point_table(points, windows)
    assert table.n_points == points.height and table.bev_recording == "rec_a"  # every class
    assert np.array_equal(table.labels, points["label"].to_numpy())
    assert np.array_equal(table.range_m, points["range_m"].to_numpy())
    assert set(table.bev.columns) == {"e", "n", "u", "label", "point_index"}
    assert table.bev.height == points.filter(pl.col("recording") == "rec_a").height
    from_table = E.evaluate(models, windows, table, PARAMS, META)
    from_frame = E.evaluate(models, windows, points, PARAMS, META)
    assert from_table.counts == from_frame.counts
    assert from_table.bev_points.equals(from_frame.bev_points)
    for name in models:
        assert from_table.models[name].range_table.equals(from_frame.models[name].range_table)
    with pytest.raises(ValueError, match="point_index values outside"):
        point_table(points.head(50), windows)
    without_range = point_table(points.drop("range_m"), windows)
    assert np.isnan(without_range.range_m).all()


def test_metrics_json_holds_every_model_and_class(inputs):
    points, windows, models = inputs
    mj = E.metrics_json(E.evaluate(models, windows, points, PARAMS, META))
    assert set(mj) == {"pointnet", "random_forest", "xgboost"}
    for block in mj.values():
        for key in ("accuracy", "macro_precision", "macro_recall", "macro_f1", "miou"):
            assert 0 <= block[key] <= 1
            assert 0 <= block["sampled"][key] <= 1
        assert set(block["per_class"]) == set(CLASS_NAMES)
        for v in block["per_class"].values():
            assert set(v) == {"precision", "recall", "f1", "iou"}


def test_loud_on_labels_that_disagree_with_labeled_points(inputs):
    points, windows, models = inputs
    bad = points.with_columns(
        pl.when(pl.int_range(pl.len()) == 5)
        .then(4)
        .otherwise(pl.col("label"))
        .cast(pl.Int8)
        .alias("label")
    )
    with pytest.raises(ValueError, match="labels disagree"):
        E.evaluate(models, windows, bad, PARAMS, META)
    with pytest.raises(ValueError, match="point_index values outside"):
        E.evaluate(models, windows, points.head(50), PARAMS, META)


def test_loud_on_scale_mismatch_and_double_scoring(inputs):
    points, windows, models = inputs
    with pytest.raises(ValueError, match="meta.json scale"):
        E.evaluate(
            {"pointnet": FakeModel("pointnet", scale=SCALE * 2)}, windows, points, PARAMS, META
        )
    arrays = pack(points, False)
    arrays["valid"] = np.ones(arrays["labels"].shape, dtype=bool)  # repeats marked valid
    with pytest.raises(ValueError, match="more than once"):
        windows_from_arrays(arrays, "all_returns", "val_all.npz")
    with pytest.raises(ValueError, match="missing arrays"):
        windows_from_arrays({"features": arrays["features"]}, "sampled", "val.npz")
    with pytest.raises(ValueError, match="bev_recording"):
        E.evaluate(models, windows, points, EvaluateParams(bev_recording="nope"), META)


def test_outputs_files_links_and_determinism(inputs, tmp_path):
    points, windows, models = inputs
    res = E.evaluate(models, windows, points, PARAMS, META)
    labels_dir = tmp_path / "labels"
    labels_dir.mkdir(parents=True)
    (labels_dir / "dataset.md").write_text("# Dataset\n\n| class | returns |\n|---|---|\n")
    E.write_outputs(res, PARAMS, tmp_path)

    for m in ("pointnet", "random_forest", "xgboost"):
        pc = pl.read_csv(tmp_path / m / "per_class.csv")
        assert pc["protocol"].unique().sort().to_list() == ["all_returns", "sampled"]
        assert pc.filter(pl.col("protocol") == "all_returns")["class"].to_list() == [
            *CLASS_NAMES,
            "combined",
        ]
        md = (tmp_path / m / "per_class.md").read_text()
        for name in (
            "Ground",
            "DJI M300 RTK",
            "Airplane",
            "DJI Mini",
            "Infrastructure",
            "Combined",
            "`sampled`",
            "`all_returns`",
        ):
            assert name in md
        conf = pl.read_csv(tmp_path / "plots" / f"confusion_{m}.csv")
        assert conf.columns == ["actual", "predicted"] and conf.height == points.height
        assert set(conf["actual"]) <= set(CLASS_NAMES)
        for fig in (f"confusion_{m}", f"range_recall_{m}", f"bev_{m}"):
            assert (tmp_path / "figures" / f"{fig}.png").read_bytes()[:4] == b"\x89PNG"
    mj = json.loads((tmp_path / "metrics.json").read_text())
    assert mj["pointnet"]["per_class"]["mini"]["precision"] == 1.0

    report = (tmp_path / "report.md").read_text()
    assert "| Class | Precision" in report and "### Dataset" in report
    assert "quality.md not present" in report
    for target in re.findall(r"\]\(([^)#]+)\)", report):
        if target.startswith(("characterisation/", "studies/", "data/", "labels/quality")):
            continue  # written by other stages / the study tools
        assert (tmp_path / target).exists(), target
    counts = json.loads((tmp_path / "data" / "evaluate.json").read_text())
    assert counts["mini_reach_m"]["pointnet"] == 30.0

    first = {p: p.read_bytes() for p in sorted(tmp_path.rglob("*")) if p.is_file()}
    E.write_outputs(res, PARAMS, tmp_path)
    second = {p: p.read_bytes() for p in sorted(tmp_path.rglob("*")) if p.is_file()}
    assert first.keys() == second.keys()
    changed = [str(p) for p in first if first[p] != second[p]]
    assert not changed


def test_main_reads_the_stage_layout(inputs, tmp_path, monkeypatch):
    points, _, _ = inputs
    root = tmp_path
    wdir = root / "processed" / "windows"
    wdir.mkdir(parents=True)
    write_split(wdir / "val_all", pack(points, False), 3)  # several shards per recording
    write_split(wdir / "val", pack(points, True), 3)
    write_window_meta(META, root / paths.WINDOWS_META)
    lp = root / "processed" / "labeled" / "points"
    lp.mkdir(parents=True)
    for rec in ("rec_a", "rec_b"):
        points.filter(pl.col("recording") == rec).write_parquet(lp / f"{rec}.parquet")
    for m in EVALUATED_MODELS:
        (root / "models" / m).mkdir(parents=True)
        write_manifest(root / "models" / m, "train")
    write_manifest(wdir, "window")  # complete folder outputs, as the stages leave them
    write_manifest(lp, "merge_labels")
    (root / "params.yaml").write_text("evaluate:\n  range_bins_m: [0, 20, 40, 60]\n")
    monkeypatch.setattr(
        E, "LazyModels", lambda dirs: {n: FakeModel(Path(d).name) for n, d in dirs.items()}
    )
    monkeypatch.chdir(root)
    E.main([])
    mj = json.loads((root / "reports" / "metrics.json").read_text())
    assert set(mj) == set(EVALUATED_MODELS)
    assert (root / "reports" / "report.md").is_file()
    assert (root / "reports" / "figures" / "model_comparison.png").is_file()


def test_confusion_plot_rows_one_per_return_or_thinned_in_proportion():
    cm = np.zeros((NUM_CLASSES, NUM_CLASSES), dtype=np.int64)
    cm[0, 0], cm[0, 4], cm[3, 3], cm[3, 0], cm[2, 2] = 9000, 600, 300, 97, 3
    y_true = np.repeat(np.arange(25) // 5, cm.ravel())
    y_pred = np.repeat(np.arange(25) % 5, cm.ravel())
    s = Scored(cm, None, y_true, y_pred, np.arange(y_true.size))
    full = E.confusion_plot_frame(s)
    assert full.height == cm.sum()
    back = full.group_by("actual", "predicted").len()
    mini_as_ground = back.filter((pl.col("actual") == "mini") & (pl.col("predicted") == "ground"))
    assert mini_as_ground["len"][0] == 97
    thin = thin_counts(cm, 1000)
    assert thin.sum() == 1000 and (thin[cm > 0] >= 1).all() and (thin[cm == 0] == 0).all()
    np.testing.assert_allclose(thin[0] / thin[0].sum(), cm[0] / cm[0].sum(), atol=2e-3)
    assert E.confusion_plot_frame(s, 1000).height == 1000
    assert (thin_counts(cm, 10**6) == cm).all()


def test_headline_is_a_short_set_with_names_no_other_metrics_file_uses():
    """reports/headline.json, the few numbers `dvc exp show` fits in 120 columns."""
    from pipeline.core.evaluation.evaluate import headline_json

    full = {
        "pointnet": {
            "accuracy": 0.9,
            "macro_f1": 0.8,
            "miou": 0.7,
            "generalisation": {"macro_f1": 0.5},
        },
        "xgboost": {"accuracy": 0.85, "macro_f1": 0.75, "miou": 0.65},
    }
    h = headline_json(full)
    assert h == {
        "acc": {"pointnet": 0.9, "xgboost": 0.85},
        "f1": {"pointnet": 0.8, "xgboost": 0.75},
        "miou": {"pointnet": 0.7, "xgboost": 0.65},
        "unseen_f1": {"pointnet": 0.5},
    }
    assert not set(h) & set(full)  # no name shared with metrics.json: shown unqualified
