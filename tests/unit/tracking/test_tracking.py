"""Tracking core: DBSCAN detections, obstacle map, EKF tracker, CPA and alerts on synthetic
scenes (two targets crossing, a target with misses, clutter). Each test runs in well under a
second."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest
from builders import REPO
from builders.tracking import synthetic_points

from pipeline.core.base.params import TracksParams
from pipeline.core.base.schema import CLASS_IDS, CLASS_NAMES, NUM_CLASSES
from pipeline.core.tracking.cpa import ALERT_LEVELS, alert_level, alert_text, closest_approach
from pipeline.core.tracking.detections import dbscan, detect, proba_from_confidence
from pipeline.core.tracking.obstacle_map import obstacle_map
from pipeline.core.tracking.recording import track_recording
from pipeline.core.tracking.tracker import Tracker, TrackerConfig, cv_transition, measure


def test_dbscan_matches_scikit_learn():
    sklearn_cluster = pytest.importorskip("sklearn.cluster")
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(c, 0.7, (40, 3)) for c in ([0, 0, 0], [6, 0, 0], [30, 5, 2])])
    x = np.concatenate([x, rng.uniform(-20, 50, (30, 3))])
    ours = dbscan(x, 1.5, 4)
    ref = sklearn_cluster.DBSCAN(eps=1.5, min_samples=4).fit(x).labels_
    # the same partition (labels may be numbered differently)
    assert ((ours == -1) == (ref == -1)).all()
    pairs = set(zip(ours[ours >= 0], ref[ref >= 0]))
    assert len(pairs) == len(set(ours[ours >= 0])) == len(set(ref[ref >= 0]))


def test_dbscan_never_joins_groups():
    x = np.zeros((6, 3))
    lab = dbscan(x, 1.0, 2, group=np.array([0, 0, 0, 1, 1, 1]))
    assert lab.tolist() == [0, 0, 0, 1, 1, 1]


def _proba(label: np.ndarray, conf: float = 0.9) -> np.ndarray:
    return proba_from_confidence(label, np.full(label.size, conf))


def test_detect_centroid_extent_proba_and_counts():
    # window 0: a 'mini' blob of 5 returns and a lone clutter return; window 1: an m300 blob
    pos = np.array(
        [[10, 0, 5], [10.5, 0, 5], [10, 0.5, 5], [9.5, 0, 5], [10, -0.5, 5], [40, 40, 5]]
        + [[0, 20, 10], [0.4, 20, 10], [0, 20.4, 10]],
        dtype=float,
    )
    window = np.array([0] * 6 + [1] * 3)
    label = np.array([CLASS_IDS["mini"]] * 6 + [CLASS_IDS["m300"]] * 3)
    dop = np.array([2.0] * 5 + [0.0] + [-1.0] * 3)
    d = detect(
        window, window * 0.2, pos, dop, _proba(label),
        hazard_classes=["m300", "airplane", "mini"], eps_m=2.0, doppler_scale_s=0.5,
        min_returns=2,
    )  # fmt: skip
    assert len(d) == 2
    assert d.window.tolist() == [0, 1]
    np.testing.assert_allclose(d.position[0], [10, 0, 5])
    np.testing.assert_allclose(d.extent[0], [1.0, 1.0, 0.0])
    assert d.n_returns.tolist() == [5, 3]
    assert d.label.tolist() == [CLASS_IDS["mini"], CLASS_IDS["m300"]]
    np.testing.assert_allclose(d.proba.sum(axis=1), 1.0)
    np.testing.assert_allclose(d.doppler, [2.0, -1.0])


def test_detect_min_returns_per_class():
    """A lone Mini return is a detection, a lone airplane return is not (airplane: 2)."""
    pos = np.array([[10, 0, 5], [80, 0, 5], [0, 30, 5], [0.5, 30, 5]], dtype=float)
    label = np.array([CLASS_IDS["mini"], CLASS_IDS["airplane"]] + [CLASS_IDS["airplane"]] * 2)
    kw = dict(hazard_classes=["m300", "airplane", "mini"], eps_m=2.0, doppler_scale_s=0.5)
    d = detect(np.zeros(4, int), np.zeros(4), pos, np.zeros(4), _proba(label), min_returns=1,
               min_returns_by_class={"airplane": 2}, **kw)  # fmt: skip
    assert sorted(zip(d.label.tolist(), d.n_returns.tolist())) == sorted(
        [(CLASS_IDS["mini"], 1), (CLASS_IDS["airplane"], 2)]
    )
    d1 = detect(np.zeros(4, int), np.zeros(4), pos, np.zeros(4), _proba(label), min_returns=1,
                **kw)  # fmt: skip
    assert len(d1) == 3
    d2 = detect(np.zeros(4, int), np.zeros(4), pos, np.zeros(4), _proba(label), min_returns=2,
                **kw)  # fmt: skip
    assert d2.n_returns.tolist() == [2]


def test_detect_ignores_ground_and_infrastructure_and_splits_by_doppler():
    pos = np.zeros((6, 3))
    label = np.array([CLASS_IDS["ground"]] * 2 + [CLASS_IDS["mini"]] * 4)
    dop = np.array([0, 0, 5.0, 5.0, -5.0, -5.0])  # two targets at one place, opposite Doppler
    d = detect(
        np.zeros(6, int), np.zeros(6), pos, dop, _proba(label),
        hazard_classes=["mini"], eps_m=2.0, doppler_scale_s=0.5, min_returns=2,
    )  # fmt: skip
    assert len(d) == 2 and sorted(d.doppler.tolist()) == [-5.0, 5.0]


def test_obstacle_map_voxels():
    pts = np.array([[0.1, 0.1, 0.1], [0.2, 0.3, 0.4], [0.9, 0.9, 0.9], [7, 7, 7], [-0.1, 0, 0]])
    m = obstacle_map(pts, 1.0, 2)
    assert m.index.tolist() == [[0, 0, 0]] and m.count.tolist() == [3]
    np.testing.assert_allclose(m.centres, [[0.5, 0.5, 0.5]])
    assert m.occupied(np.array([[0.5, 0.5, 0.5], [7, 7, 7], [-0.5, 0, 0]])).tolist() == [
        True,
        False,
        False,
    ]


def test_measurement_jacobian_is_numerical():
    rng = np.random.default_rng(1)
    x = rng.normal(0, 30, (4, 6))
    hp, hv = rng.normal(0, 5, 3), rng.normal(0, 3, 3)
    _, h = measure(x, hp, hv)
    eps = 1e-6
    for k in range(6):
        dx = np.zeros(6)
        dx[k] = eps
        num = (measure(x + dx, hp, hv)[0] - measure(x - dx, hp, hv)[0]) / (2 * eps)
        np.testing.assert_allclose(h[:, :, k], num, atol=1e-6)


def test_cv_transition_and_kalman_position_only_limit():
    f, q = cv_transition(0.5, 4.0)
    assert f[0, 3] == 0.5 and np.allclose(q, q.T)
    # with an enormous radial-velocity noise the EKF update is the plain position-only KF
    cfg = TrackerConfig(vr_sigma_mps=1e6, confirm_m=1)
    tr = Tracker(cfg)
    det0 = _det([[50.0, 0, 10]], [0.0])
    tr.step(0.0, det0, np.zeros(3), np.zeros(3))
    t = tr.tracks[0]
    x0, p0 = t.x.copy(), t.p.copy()
    f, q = cv_transition(0.2, cfg.accel_sigma_mps2**2)
    xp, pp = f @ x0, f @ p0 @ f.T + q
    z = np.array([51.0, 0.5, 10])
    tr.step(0.2, _det([z], [0.0]), np.zeros(3), np.zeros(3))
    hh = np.hstack([np.eye(3), np.zeros((3, 3))])
    s = hh @ pp @ hh.T + np.eye(3) * cfg.pos_sigma_m**2
    k = pp @ hh.T @ np.linalg.inv(s)
    np.testing.assert_allclose(tr.tracks[0].x, xp + k @ (z - hh @ xp), rtol=1e-5, atol=1e-5)


def _det(pos, dop, label="mini"):
    from pipeline.core.tracking.detections import Detections

    pos = np.asarray(pos, dtype=float)
    n = pos.shape[0]
    proba = _proba(np.full(n, CLASS_IDS[label]))
    return Detections(
        np.zeros(n, np.int64), np.zeros(n), pos, np.zeros((n, 3)), np.asarray(dop, float),
        proba, np.full(n, 5, np.int64),
    )  # fmt: skip


def _radial(p, v, hp, hv):
    r = p - hp
    return float((v - hv) @ r / np.linalg.norm(r))


def test_two_targets_crossing_keep_their_identities():
    """Two targets cross at one point (0.3 m apart) seen end-on: one recedes, the other
    approaches along the line of sight, so their Doppler keeps the identities apart."""
    tr = Tracker(TrackerConfig())
    hp, hv = np.array([-150.0, 80, 20]), np.zeros(3)
    va, vb = np.array([10.0, 0, 0]), np.array([-10.0, 0, 0])
    ids_a, ids_b = set(), set()
    rng = np.random.default_rng(2)
    for k in range(60):
        t = 0.2 * k
        pa = np.array([-60.0, 80, 20]) + va * t
        pb = np.array([60.0, 80, 20.3]) + vb * t
        pos = np.array([pa, pb]) + rng.normal(0, 0.5, (2, 3))
        dop = [_radial(pa, va, hp, hv), _radial(pb, vb, hp, hv)]
        order = rng.permutation(2)  # detection order carries no identity
        st = tr.step(t, _det(pos[order], np.array(dop)[order]), hp, hv)
        if k > 5:
            assert st.confirmed.sum() == 2
            for i, j in zip(st.id, st.detection):
                (ids_a if order[j] == 0 else ids_b).add(int(i))
    assert len(ids_a) == 1 and len(ids_b) == 1 and ids_a != ids_b
    x = {t.id: t.x for t in tr.tracks}
    np.testing.assert_allclose(x[ids_a.pop()][3:], va, atol=1.0)


def test_target_with_misses_coasts_and_clutter_is_not_confirmed():
    cfg = TrackerConfig(confirm_m=3, confirm_n=5, delete_misses=5)
    tr = Tracker(cfg)
    hp, hv = np.zeros(3), np.array([0.0, 5.0, 0])
    v = np.array([0.0, -8.0, 0])
    rng = np.random.default_rng(3)
    confirmed_ids = []
    for k in range(50):
        t = 0.2 * k
        p = np.array([5.0, 100, 15]) + v * t
        pos, dop = [], []
        if k % 4 != 3 and not 20 <= k < 22:  # misses: every 4th window, 19-21 in a row
            pos.append(p + rng.normal(0, 0.5, 3))
            dop.append(_radial(p, v, hp + hv * t, hv))
        pos.append(rng.uniform(-200, 200, 3))  # one clutter return a window, never twice near
        dop.append(rng.normal(0, 3))
        st = tr.step(t, _det(pos, dop), hp + hv * t, hv)
        confirmed_ids += st.id[st.confirmed].tolist()
    assert len(set(confirmed_ids)) == 1  # one confirmed track, never the clutter, no break


def test_tracker_deletes_after_misses():
    tr = Tracker(TrackerConfig(confirm_m=2, confirm_n=3, delete_misses=3))
    for k in range(4):
        tr.step(0.2 * k, _det([[50.0, 0, 0]], [0.0]), np.zeros(3), np.zeros(3))
    assert len(tr.tracks) == 1 and tr.tracks[0].confirmed
    empty = _det(np.zeros((0, 3)), [])
    for k in range(4, 7):
        tr.step(0.2 * k, empty, np.zeros(3), np.zeros(3))
    assert tr.tracks == []


def test_track_class_from_accumulated_probabilities():
    tr = Tracker(TrackerConfig(confirm_m=1))
    labels = ["airplane", "airplane", "mini", "airplane"]
    for k, lab in enumerate(labels):
        st = tr.step(0.2 * k, _det([[80.0, 0, 30]], [0.0], lab), np.zeros(3), np.zeros(3))
    assert CLASS_NAMES[int(st.label[0])] == "airplane"
    assert 0.5 < st.proba[0].max() < 1.0


def test_closest_approach_head_on_and_crossing():
    # head-on at 20 m/s from 100 m: CPA 0 in 5 s; offset by 30 m laterally: CPA 30 m
    ap = closest_approach(
        np.array([[0, 100.0, 0], [30, 100, 0], [0, 100, 0]]),
        np.array([[0, -20.0, 0], [0, -20, 0], [0, 20, 0]]),
    )
    np.testing.assert_allclose(ap.tcpa_s, [5, 5, 0])
    np.testing.assert_allclose(ap.cpa_m, [0, 30, 100], atol=1e-9)
    np.testing.assert_allclose(ap.closing_mps[[0, 2]], [20, -20])
    np.testing.assert_allclose(ap.bearing_deg, [0, np.degrees(np.arctan2(30, 100)), 0])
    lv = alert_level(
        ap.cpa_m, ap.tcpa_s, ap.range_m, warning_cpa_m=20, warning_tcpa_s=10,
        caution_cpa_m=50, caution_tcpa_s=20, advisory_range_m=150,
    )  # fmt: skip
    assert [ALERT_LEVELS[i] for i in lv] == ["warning", "caution", "advisory"]
    assert alert_text("airplane", 3, 40.2, 6.1, 120) == (
        "warning: airplane, CPA 40 m in 6 s (range 120 m)"
    )


def test_track_recording_end_to_end_cpa():
    pts = synthetic_points()
    res = track_recording(pts, TracksParams())
    tr = res.tracks
    assert len(res.obstacles) >= 1
    assert set(tr["class"].unique()) == {"mini", "airplane"}
    assert tr.group_by("class").agg(pl.col("track_id").n_unique())["track_id"].to_list() == [1, 1]
    last = tr.filter(pl.col("class") == "mini").sort("t_ns").row(10, named=True)
    # mini at closing 15 m/s, 2 m off the host's line: CPA ~2 m
    assert last["cpa_m"] < 5 and abs(last["closing_mps"] - 15) < 2
    assert last["alert"] in ("caution", "warning")
    assert tr["cov"].dtype == pl.Array(pl.Float64, 36)
    assert NUM_CLASSES == 5


@pytest.mark.parametrize(
    "tracks, message",
    [
        ({"eps_mm": 1.0}, "`tracks.eps_mm`: Extra inputs are not permitted"),
        ({"hazard_classes": ["ground"]}, "`tracks.hazard_classes`: expected distinct moving"),
        ({"confirm_m": 6, "confirm_n": 5}, "`confirm_m` (6) must be <= `confirm_n` (5)"),
        ({"alert": {"warning_cpa_m": 80.0}}, "`warning_cpa_m` (80.0) must be <= `caution_cpa_m`"),
        ({"model": "svm"}, "`tracks.model`: expected one of"),
        ({"gate_chi2": -1}, "`tracks.gate_chi2`: Input should be greater than 0"),
        ({"min_returns_by_class": {"ground": 2}}, "`min_returns_by_class`: expected hazard"),
    ],
)
def test_tracks_params_one_clear_error_per_bad_key(tracks, message):

    import yaml

    from pipeline.core.base.params import ParamsError, parse_params

    raw = yaml.safe_load((REPO / "params.yaml").read_text())
    assert parse_params(raw).tracks == TracksParams()  # params.yaml holds the defaults
    raw["tracks"] = {**raw["tracks"], **tracks}
    with pytest.raises(ParamsError) as e:
        parse_params(raw)
    assert message in str(e.value)


def test_host_velocity_is_differenced_within_each_stretch():
    from pipeline.core.tracking.recording import host_track

    t = np.r_[np.arange(5) * 0.2, 10 + np.arange(5) * 0.2]  # two blocks 9 s apart
    stamp = (t * 1e9).astype(np.int64)
    host = np.column_stack([3.0 * t, np.where(t < 5, 0.0, 100.0), np.zeros(10)])
    h = host_track(np.arange(10), stamp, host, max_gap_s=2.0)
    np.testing.assert_allclose(h.velocity, np.tile([3.0, 0, 0], (10, 1)), atol=1e-9)
