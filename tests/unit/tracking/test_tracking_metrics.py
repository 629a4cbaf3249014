"""Tracks as objects: motmetrics reproduces its published example (and the CLEAR MOT
definitions by hand), and the object metrics on a synthetic recording."""

from __future__ import annotations

import warnings

import numpy as np
import polars as pl
import pytest
from builders.tracking import synthetic_points

from pipeline.core.base.params import TracksParams
from pipeline.core.base.schema import CLASS_IDS
from pipeline.core.tracking.metrics import ObjectEvaluation, truth_objects
from pipeline.core.tracking.recording import track_recording, window_index

mm = pytest.importorskip("motmetrics")


def test_motmetrics_readme_example_on_numpy_2():
    """py-motmetrics README: 3 frames, 2 objects; MOTA 0.5, MOTP 0.34 (its printed table).
    By definition: MOTA = 1 - (FN + FP + IDSW) / GT = 1 - (1 + 1 + 1) / 6; MOTP = sum of
    matched distances / matches = (0.1 + 0.2 + 0.2 + 0.6 + 0.6) / 5."""
    acc = mm.MOTAccumulator(auto_id=True)
    acc.update([1, 2], [1, 2, 3], [[0.1, np.nan, 0.3], [0.5, 0.2, 0.3]])
    acc.update([1, 2], [1], [[0.2], [0.4]])
    acc.update([1, 2], [1, 3], [[0.6, 0.2], [0.1, 0.6]])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = mm.metrics.create().compute(
            acc, metrics=["num_frames", "mota", "motp", "num_switches", "idf1"], name="acc"
        )
    assert int(s["num_frames"].iloc[0]) == 3
    assert s["mota"].iloc[0] == pytest.approx(1 - 3 / 6)
    assert s["motp"].iloc[0] == pytest.approx((0.1 + 0.2 + 0.2 + 0.6 + 0.6) / 5)
    assert int(s["num_switches"].iloc[0]) == 1
    # IDF1 = 2 IDTP / (GT + predictions): the best identity map o1-h1 (3), o2-h2 (1) of 6 + 6
    assert s["idf1"].iloc[0] == pytest.approx(2 * 5 / (6 + 6))
    d = mm.distances.norm2squared_matrix(np.array([[0, 0], [1, 1]]), np.array([[0, 0.5]]), 1.0)
    assert d[0, 0] == pytest.approx(0.25) and np.isnan(d[1, 0])


def _evaluate(pts, p=None, scored=None):
    """Track `pts` and score the tracks against the truth of the `scored` classes (all the
    hazard classes unless given)."""
    p = p or TracksParams()
    res = track_recording(pts, p)
    pts = pts.sort("stamp_ns")
    truth = truth_objects(
        window_index(pts, 200.0),
        pts["stamp_ns"].to_numpy(),
        pts.select("e", "n", "u").to_numpy(),
        pts["object"].to_numpy(),
        pts["label"].to_numpy(),
        scored or p.hazard_classes,
    )
    ev = ObjectEvaluation(
        list(p.hazard_classes), p.match_m, p.cpa_min_lead_s, p.cpa_max_lead_s,
        scored_classes=scored,
    )  # fmt: skip
    ev.add("rec", res.tracks, res.detections, truth, res.host)
    return ev, res


def test_object_metrics_on_a_synthetic_recording():
    ev, res = _evaluate(synthetic_points())
    s = ev.summary()
    for c in ("mini", "airplane"):
        pc = s["per_class"][c]
        assert pc["recall"] > 0.95 and pc["precision"] > 0.95
        assert pc["idf1"] > 0.9 and pc["id_switches"] == 0 and pc["mota"] > 0.85
        assert pc["motp"] < 2.0
        assert pc["first_confirmed_range_m"] is not None
    assert s["per_class"]["m300"]["recall"] is None  # no m300 in the scene
    assert s["false_tracks"] == 0 and s["false_tracks_per_hour"] == 0
    # the mini flies head-on: true CPA ~2 m ahead of the last window; scored 3-10 s before
    mini = s["per_class"]["mini"]
    assert mini["cpa_scored_windows"] > 0 and mini["cpa_error_m"] < 5.0
    rr = ev.recall_by_range([0, 50, 100, 200])
    assert rr.height == 9 and rr.filter(pl.col("class") == "mini")["object_windows"].sum() == 50
    assert rr.filter((pl.col("class") == "mini") & (pl.col("range_hi_m") == 200))["recall_within"][
        0
    ] == pytest.approx(s["per_class"]["mini"]["recall"])
    first, cpa = ev.tables()
    assert set(first["object"]) == {"mini@0", "airplane@0"}  # object @ sequence


def test_false_tracks_counted():
    pts = synthetic_points(n_windows=30)
    # relabel the building as 'm300' predictions: a static false hazard, confirmed and false
    prob = [f"prob_{c}" for c in ("ground", "m300", "airplane", "mini", "infrastructure")]
    b = pl.col("object") == "hangar-1"
    pts = pts.with_columns(
        [pl.when(b).then(1.0 if c == "prob_m300" else 0.0).otherwise(pl.col(c)).alias(c)
         for c in prob]
    )  # fmt: skip
    ev, _ = _evaluate(pts)
    s = ev.summary()
    assert s["false_tracks"] == 1 and s["false_tracks_per_hour"] > 0
    assert s["per_class"]["m300"]["precision"] == 0.0
    assert CLASS_IDS["m300"] == 1


def test_gps_truth_objects_place_each_logged_target_where_its_log_says():
    """Two logged M300s and a logged Mini; a window's GPS-labelled M300 returns go to the
    nearer M300, and each object sits at its log's position, not at its returns."""
    from pipeline.core.tracking.inputs import gps_truth_objects

    df = pl.DataFrame(
        {
            "stamp_ns": [1, 2, 3, 4, 5, 6],
            "point": [0] * 6,
            "window": [0, 0, 0, 0, 1, 1],
            "e": [0.5, 99.5, 10.0, 55.0, 1.0, 40.0],
            "n": [0.0] * 6,
            "u": [0.0] * 6,
            "a_e": [0.0] * 6, "a_n": [0.0] * 6, "a_u": [0.0] * 6,
            "b_e": [100.0] * 6, "b_n": [0.0] * 6, "b_u": [0.0] * 6,
            "c_e": [None, None, None, None, None, 41.0], "c_n": [0.0] * 6, "c_u": [0.0] * 6,
        }
    )  # fmt: skip
    m300, mini = CLASS_IDS["m300"], CLASS_IDS["mini"]
    gps = pl.DataFrame(
        {"stamp_ns": [1, 2, 5, 6], "point": [0] * 4, "label": [m300, m300, m300, mini]},
        schema={"stamp_ns": pl.Int64, "point": pl.Int32, "label": pl.Int8},
    )
    t = gps_truth_objects(df, gps, {"a": "m300", "b": "m300", "c": "mini"}, ["m300", "mini"])
    rows = {(r["window"], r["object"]): r for r in t.iter_rows(named=True)}
    assert set(rows) == {(0, "a"), (0, "b"), (1, "a"), (1, "c")}
    assert rows[(0, "a")]["e"] == 0.0 and rows[(0, "b")]["e"] == 100.0
    assert rows[(1, "c")]["class"] == "mini" and rows[(1, "c")]["e"] == 41.0
    assert all(r["returns"] == 1 for r in rows.values())
    # a class that is not scored (no hazard) gives no objects
    assert gps_truth_objects(df, gps, {"c": "mini"}, ["m300"]).height == 0


def test_tracks_of_an_unscored_class_are_neither_hits_nor_false():
    """Truth for the Mini only (a campaign whose one cooperative target is a Mini): the
    airplane's confirmed track and its detections are left out, not counted as false."""
    ev, res = _evaluate(synthetic_points(), scored=["mini"])
    assert "airplane" in set(res.tracks["class"])
    s = ev.summary()
    assert set(s["per_class"]) == {"mini"}
    assert s["per_class"]["mini"]["precision"] > 0.95 and s["per_class"]["mini"]["idf1"] > 0.9
    assert s["false_tracks"] == 0
    assert (
        s["confirmed_tracks"] == res.tracks.filter(pl.col("class") == "mini")["track_id"].n_unique()
    )
    with pytest.raises(ValueError, match="not hazard classes"):
        ObjectEvaluation(["mini"], 5.0, 3.0, 10.0, scored_classes=["ground"])


def _turning_mini(seed: int = 0) -> pl.DataFrame:
    """A hovering host at (0, 0, 30); a Mini flying south at 10 m/s straight at it (2 m
    abeam) that turns east 20 m short of it at t = 8 s: the closest approach is the turn."""
    from pipeline.core.tracking.detections import proba_from_confidence
    from pipeline.core.tracking.recording import PROB_COLUMNS

    rng = np.random.default_rng(seed)
    frames = []
    for k in range(60):
        t = 0.2 * k
        if t <= 8.0:
            p, v = np.array([2.0, 100 - 10 * t, 30]), np.array([0.0, -10, 0])
        else:
            p, v = np.array([2.0 + 10 * (t - 8), 20, 30]), np.array([10.0, 0, 0])
        pts = p + rng.normal(0, 0.4, (6, 3))
        r = pts - [0, 0, 30]
        lab = np.full(6, CLASS_IDS["mini"])
        proba = proba_from_confidence(lab, np.full(6, 0.9))
        frames.append(
            pl.DataFrame(
                {
                    "stamp_ns": np.int64(1e18 + t * 1e9) + np.arange(6, dtype=np.int64),
                    "e": pts[:, 0],
                    "n": pts[:, 1],
                    "u": pts[:, 2],
                    "doppler": (r @ v) / np.linalg.norm(r, axis=1),
                    "host_e": np.zeros(6),
                    "host_n": np.zeros(6),
                    "host_u": np.full(6, 30.0),
                    "label": lab.astype(np.int8),
                    "object": ["mini"] * 6,
                    **{c: proba[:, i] for i, c in enumerate(PROB_COLUMNS)},
                }
            )  # fmt: skip
        )
    return pl.concat(frames)


def test_cpa_estimate_error_separates_the_tracker_from_the_target_s_turn():
    """Straight at the host until it turns 20 m short: every prediction 3-10 s before says
    about 2 m, 18 m off what happened (cpa_error_m), yet right about the motion flown then
    (cpa_estimate_error_m)."""
    ev, _ = _evaluate(_turning_mini())
    mini = ev.summary()["per_class"]["mini"]
    assert mini["cpa_scored_windows"] > 10
    assert mini["cpa_error_m"] > 15.0
    assert mini["cpa_estimate_error_m"] < 2.0
    _, cpa = ev.tables()
    assert cpa["true_cpa_m"].to_list() == pytest.approx([20.1] * cpa.height, abs=1.0)
    assert cpa["motion_cpa_m"].max() < 4.0 and cpa["lead_s"].min() >= 3.0
