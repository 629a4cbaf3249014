"""Model inputs beyond the paper's: derived features (ego-motion compensation, height, range,
time in window), feature sets, the window stage's extra arrays (paper arrays unchanged), model
inputs."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from pipeline.core.base import geo
from pipeline.core.base.params import ParamsError, TrainParams, load_params, train_params_dump
from pipeline.core.base.schema import FEATURES
from pipeline.core.dataset.features import (
    ALL_FEATURES,
    EXTRA_FEATURES,
    FEATURE_SETS,
    derived_features,
    host_velocity,
    input_scale,
    resolve_features,
    select_inputs,
)
from pipeline.core.dataset.window import window_extras
from pipeline.core.simulator.radar import Radar, RadarModel, frame_poses

NS = 1_000_000_000
T0 = 1_781_431_200_000_000_000


def _table(stamp_ns, x, y, z, doppler, host, e, n, u, recording="rec"):
    k = len(x)
    return pl.DataFrame(
        {
            "recording": [recording] * k,
            "stamp_ns": np.asarray(stamp_ns, np.int64),
            "point": np.zeros(k, np.int32),
            "x": np.asarray(x, np.float32),
            "y": np.asarray(y, np.float32),
            "z": np.asarray(z, np.float32),
            "doppler": np.asarray(doppler, np.float32),
            "t_utc_ns": np.asarray(stamp_ns, np.int64),
            "host_e": host[0],
            "host_n": host[1],
            "host_u": host[2],
            "e": e,
            "n": n,
            "u": u,
        }
    )


def simulated_pass(speed=6.0, heading_deg=30.0, seconds=2.0, target_v=(0.0, 0.0, 0.0)):
    """The frozen simulator's radar model on a host flying straight at `speed` m/s (heading
    `heading_deg`, radar looking along it), static scatterers ahead (label 0) and one target
    (label 1) moving with `target_v`; returns the radar's detections as sync would table them."""
    f = int(seconds * 20)
    t = np.arange(f) / 20.0
    h = np.radians(heading_deg)
    ve, vn = speed * np.sin(h), speed * np.cos(h)
    host = {
        "e": ve * t,
        "n": vn * t,
        "u": np.full(f, 30.0),
        "ve": np.full(f, ve),
        "vn": np.full(f, vn),
        "vu": np.zeros(f),
        "yaw": np.full(f, heading_deg),
        "pitch": np.zeros(f),
        "roll": np.zeros(f),
    }
    fp = frame_poses(host, t)
    rng = np.random.default_rng(0)
    # static scatterers 20..80 m ahead, +-20 m aside, near the host's height
    m = 200
    fwd, side = rng.uniform(20, 80, m), rng.uniform(-20, 20, m)
    se = fwd * np.sin(h) + side * np.cos(h)
    sn = fwd * np.cos(h) - side * np.sin(h)
    su = rng.uniform(25, 35, m)
    fi = np.repeat(np.arange(f), m + 1)
    tv = np.asarray(target_v, float)
    te = 50 * np.sin(h) + tv[0] * t
    tn = 50 * np.cos(h) + tv[1] * t
    tu = 30.0 + tv[2] * t
    pe = np.concatenate([np.r_[se, te[i]] for i in range(f)])
    pn = np.concatenate([np.r_[sn, tn[i]] for i in range(f)])
    pu = np.concatenate([np.r_[su, tu[i]] for i in range(f)])
    obj_v = np.tile(np.r_[np.zeros(m), 1.0], f)
    k = pe.size
    radar = Radar(RadarModel(), np.random.default_rng(1))
    ret = radar._measure(
        fp,
        fi,
        pe,
        pn,
        pu,
        obj_v * tv[0],
        obj_v * tv[1],
        obj_v * tv[2],
        np.full(k, 30.0),
        np.tile(np.r_[np.zeros(m, np.int64), 1], f),
        np.zeros(k, np.int64),
    )
    label = np.tile(np.r_[np.zeros(m, np.int64), 1], f)
    # which candidate each detection was: _measure keeps candidate order within `det`
    frame = ret.frame
    stamp = T0 + np.round(t[frame] * NS).astype(np.int64)
    e, n, u = geo.radar_to_enu(
        ret.x, ret.y, ret.z, fp.e[frame], fp.n[frame], fp.u[frame],
        np.full(frame.size, heading_deg), np.zeros(frame.size), np.zeros(frame.size),
    )  # fmt: skip
    tab = _table(
        stamp, ret.x, ret.y, ret.z, ret.doppler,
        (fp.e[frame], fp.n[frame], fp.u[frame]), e, n, u,
    )  # fmt: skip
    return tab, ret, label, fi


def test_ego_doppler_is_about_zero_for_static_returns_of_the_simulated_radar():
    tab, ret, _, _ = simulated_pass(speed=6.0)
    cols, report = derived_features(tab, 200.0)
    static = np.abs(tab["doppler"].to_numpy()) > 0  # every detection here is static but one
    assert report["without_pose"] == 0
    # raw Doppler of static returns: about -6 m/s (host closing in); compensated: ~0
    assert np.median(tab["doppler"].to_numpy()) < -4.0
    ego = cols["ego_doppler"]
    assert np.percentile(np.abs(ego[static]), 95) < 0.15  # quantisation 0.1 + noise
    assert np.abs(ego).mean() < 0.1


def test_ego_doppler_keeps_a_moving_targets_own_radial_velocity():
    h = np.radians(30.0)
    # the target flies towards the host at 4 m/s while the host closes in at 5 m/s
    tab, ret, _, _ = simulated_pass(speed=5.0, target_v=(-4 * np.sin(h), -4 * np.cos(h), 0.0))
    cols, _ = derived_features(tab, 200.0)
    target = np.asarray(ret.label) == 1
    assert target.sum() >= 10
    d, ego = tab["doppler"].to_numpy(), cols["ego_doppler"]
    assert np.median(d[target]) == pytest.approx(-9.0, abs=0.3)
    assert np.median(ego[target]) == pytest.approx(-4.0, abs=0.3)
    assert np.median(np.abs(ego[~target])) < 0.1


def test_host_velocity_constant_motion_and_recording_boundaries():
    t = T0 + np.arange(5) * 50_000_000
    rec = np.array(["a", "a", "a", "b", "b"])
    e = np.array([0.0, 0.5, 1.0, 100.0, 99.0])
    v = host_velocity(rec, np.r_[t[:3], t[:2]], e, np.zeros(5), np.zeros(5))
    np.testing.assert_allclose(v[:3, 0], 10.0)
    np.testing.assert_allclose(v[3:, 0], -20.0)  # its own recording only, one-sided
    np.testing.assert_allclose(v[:, 1:], 0.0)


def test_synthetic_host_motion_compensation_exact():
    # host at 8 m/s north; static points: doppler = -v . r_hat (DATA_FORMATS sign)
    f = 10
    t = T0 + np.arange(f) * 50_000_000
    hn = 8.0 * np.arange(f) * 0.05
    pts_e, pts_n, pts_u = np.array([10.0, 0.0, -5.0]), np.array([40.0, 60.0, 30.0]), np.zeros(3)
    rows = []
    for i in range(f):
        d = np.column_stack([pts_e, pts_n - hn[i], pts_u - 20.0])
        r_hat = d / np.linalg.norm(d, axis=1, keepdims=True)
        dop = -(r_hat @ np.array([0.0, 8.0, 0.0]))
        rows.append((np.full(3, t[i]), d, dop, np.full(3, hn[i])))
    stamp = np.concatenate([r[0] for r in rows])
    d = np.concatenate([r[1] for r in rows])
    dop = np.concatenate([r[2] for r in rows])
    hn_r = np.concatenate([r[3] for r in rows])
    k = stamp.size
    tab = _table(
        stamp, d[:, 0], d[:, 1], d[:, 2], dop,
        (np.zeros(k), hn_r, np.full(k, 20.0)), d[:, 0], d[:, 1] + hn_r, d[:, 2] + 20.0,
    )  # fmt: skip
    cols, _ = derived_features(tab, 200.0)
    np.testing.assert_allclose(cols["ego_doppler"], 0.0, atol=1e-5)
    np.testing.assert_allclose(cols["height"], 0.0, atol=1e-5)  # u of the points
    np.testing.assert_allclose(cols["range"], np.linalg.norm(d, axis=1), rtol=1e-6)


def test_height_range_and_time_in_window():
    stamp = T0 + np.array([0, 50, 199, 200, 450]) * 1_000_000
    tab = _table(
        stamp, [3, 0, 1, 0, 2], [4, 0, 2, 0, 3], [0, 5, 2, 1, 6], [0, 1, 0, 0, 0],
        (np.zeros(5), np.zeros(5), np.full(5, 30.0)),
        np.ones(5), np.ones(5), np.array([12.5, -3.0, 0.0, 7.0, np.nan]),
    )  # fmt: skip
    cols, report = derived_features(tab, 200.0)
    np.testing.assert_allclose(cols["range"], [5, 5, 3, 1, 7], rtol=1e-6)
    np.testing.assert_allclose(cols["time_in_window"], [0, 0.05, 0.199, 0.0, 0.05], atol=1e-6)
    # no pose for the last return: height 0, ego_doppler = doppler, counted
    np.testing.assert_allclose(cols["height"], [12.5, -3.0, 0.0, 7.0, 0.0])
    assert report["without_pose"] == 1
    # windows count from the recording's first stamp, or an explicit origin (follow mode)
    cols2, _ = derived_features(tab, 200.0, origin_ns={"rec": int(T0 - 100_000_000)})
    np.testing.assert_allclose(cols2["time_in_window"], [0.1, 0.15, 0.099, 0.1, 0.15], atol=1e-6)


def test_feature_sets_and_params():
    assert resolve_features("paper") == FEATURES
    assert resolve_features("all") == ALL_FEATURES
    assert resolve_features(["x", "y", "z", "ego_doppler"]) == ("x", "y", "z", "ego_doppler")
    for name in FEATURE_SETS:
        assert TrainParams(features=name).features == name
    with pytest.raises(ValueError, match="unknown feature set"):
        TrainParams(features="paper+speed")
    with pytest.raises(ValueError, match="twice"):
        TrainParams(features=["x", "x"])
    with pytest.raises(ValueError, match="must include both"):
        TrainParams(features=["z", "power", "doppler"], aug_rotate_deg=10.0)
    # the default model meta keeps its train_params (the new keys are left out at defaults)
    assert set(train_params_dump(TrainParams())) == {
        "model", "lr", "batch_size", "max_epochs", "patience", "class_weights", "seed",
        "precision", "threads", "compile",
    }  # fmt: skip
    assert train_params_dump(TrainParams(features="all"))["features"] == "all"
    from pipeline.core.base.params import BaselinesParams, baseline_features

    # unset, the baselines follow the PointNet's inputs (the paper's five by default)
    assert BaselinesParams().features is None
    assert baseline_features(BaselinesParams(), TrainParams()) == "paper"
    assert baseline_features(BaselinesParams(), TrainParams(features="all")) == "all"
    with pytest.raises(ValueError, match="unknown feature set"):
        BaselinesParams(features="bogus")


def test_params_yaml_rejects_a_bad_feature_set(tmp_path):
    import yaml

    p = yaml.safe_load(open("params.yaml"))
    p["train"]["features"] = "paper+nothing"
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(p))
    with pytest.raises(ParamsError, match="train.*features"):
        load_params(tmp_path / "params.yaml")


def test_select_inputs_and_scales():
    paper = np.arange(2 * 3 * 5, dtype=np.float32).reshape(2, 3, 5)
    extra = -np.arange(2 * 3 * 4, dtype=np.float32).reshape(2, 3, 4)
    assert select_inputs(paper, None, FEATURES) is paper
    x = select_inputs(paper, extra, ("x", "ego_doppler", "doppler"))
    np.testing.assert_array_equal(x[..., 0], paper[..., 0])
    np.testing.assert_array_equal(x[..., 1], extra[..., 1])
    np.testing.assert_array_equal(x[..., 2], paper[..., 4])
    with pytest.raises(ValueError, match="extra inputs"):
        select_inputs(paper, None, ("x", "range"))
    assert input_scale([1, 2, 3, 4, 5], [6, 7, 8, 9], ("range", "x")) == [8.0, 1.0]


def test_window_extras_follow_point_index_and_scale_on_train():
    from builders.windows import labeled_points

    from pipeline.core.base.params import OversampleParams, SplitParams
    from pipeline.core.dataset.extra_inputs import extra_raw
    from pipeline.core.dataset.oversample import oversample
    from pipeline.core.dataset.split import split_windows, window_table
    from pipeline.core.dataset.window import build_windows

    pts = labeled_points(seconds=20.0)
    wins, _ = split_windows(window_table(pts, 200.0), SplitParams(block_s=4.0, seed=0), 200.0)
    samples, _ = oversample(wins, OversampleParams(airplane_fraction=0.03, seed=0))
    arrays, _, _ = build_windows(pts, wins, samples, 200.0, 32, 0, 99.0)
    k = pts.height
    rng = np.random.default_rng(0)
    with_pose = pts.with_columns(
        t_utc_ns=pl.col("stamp_ns"),
        host_e=pl.lit(0.0),
        host_n=pl.lit(0.0),
        host_u=pl.lit(40.0),
        e=pl.Series(rng.normal(0, 20, k)),
        n=pl.Series(rng.normal(30, 10, k)),
        u=pl.Series(rng.normal(0, 5, k)),
    )
    raw, rep = extra_raw(with_pose, 200.0)
    extras, meta = window_extras(raw, rep, wins, arrays, 99.0)
    assert meta["features"] == list(EXTRA_FEATURES) and meta["without_pose"] == 0
    cols, _ = derived_features(with_pose, 200.0)
    scale = np.asarray(meta["scale"], np.float32)
    for name, a in arrays.items():
        ex = extras[name]["extra"]
        assert ex.shape == a["features"].shape[:2] + (len(EXTRA_FEATURES),)
        assert ex.dtype == np.float32
        pi = a["point_index"]
        np.testing.assert_allclose(ex[..., 2] * scale[2], cols["range"][pi], rtol=1e-5)
        np.testing.assert_allclose(ex[..., 0] * scale[0], cols["height"][pi], rtol=1e-5)
    # the paper's arrays are not touched (build_windows is the same call as before)
    again, _, _ = build_windows(pts, wins, samples, 200.0, 32, 0, 99.0)
    for name in arrays:
        for key in arrays[name]:
            np.testing.assert_array_equal(arrays[name][key], again[name][key])


# ---------------------------------------------------------------- predict with extra features


def _campaign_with_host_log(tmp_path):
    import yaml
    from builders.campaign import ORIGIN, dji_csv_from_state, host_state

    from pipeline.core.inputs.radar_mcap import pointcloud2_message, write_pointcloud2_mcap

    camp = tmp_path / "camp"
    for d in ("radar", "flightlogs/host"):
        (camp / d).mkdir(parents=True)
    (camp / "campaign.yaml").write_text(
        yaml.safe_dump(
            {
                "name": "features-test",
                "ground_station": dict(zip(("lat_deg", "lon_deg", "alt_m"), ORIGIN)),
                "radar": {"topic": "/radar/points", "mount": {}, "clock_offset_s": 0.0},
                "drones": {"host": {"role": "host", "format": "dji-log-parser"}},
            }
        )
    )
    dji_csv_from_state(
        camp / "flightlogs/host/h.csv", np.round(np.arange(0, 20, 0.1), 3), host_state
    )
    g = np.random.default_rng(0)
    msgs = []
    for i in range(40):
        k = int(g.integers(3, 12))
        msgs.append(
            pointcloud2_message(
                T0 + NS + i * 50_000_000,
                {
                    "x": g.uniform(5, 60, k),
                    "y": g.uniform(-20, 20, k),
                    "z": g.uniform(-5, 5, k),
                    "doppler": np.where(g.random(k) < 0.3, g.normal(0, 3, k), 0.0),
                    "power": g.uniform(0, 40, k),
                },
            )
        )
    write_pointcloud2_mcap(camp / "radar/rec1.mcap", msgs)
    return camp


def _trained_model_dir(tmp_path, features):
    from pipeline.core.dataset.samples import Samples, WindowMeta
    from pipeline.core.learning.model_io import save_pointnet
    from pipeline.core.learning.train import fit

    g = np.random.default_rng(0)
    c = len(features)
    tr = Samples(g.normal(0, 1, (16, 16, c)).astype(np.float32), g.integers(0, 5, (16, 16)))
    va = Samples(g.normal(0, 1, (8, 16, c)).astype(np.float32), g.integers(0, 5, (8, 16)))
    p = TrainParams(
        model="no_tnet", max_epochs=1, batch_size=8, threads=1, compile=False, precision="fp32",
        features=list(features),
    )  # fmt: skip
    tr.names, tr.scale = tuple(features), tuple([10.0] * c)
    result = fit(tr, va, p, progress=False)
    meta = WindowMeta(200.0, 16, 0, FEATURES, (20.0, 20.0, 10.0, 40.0, 5.0), 99.0, 100)
    scale = input_scale(meta.scale, [30.0, 5.0, 60.0, 0.2, 3.0, 50.0], features)
    out = tmp_path / "models" / "pointnet"
    save_pointnet(result.model, p, meta, out, {}, features=tuple(features), scale=scale)
    return out


def test_a_model_with_extra_features_predicts_with_a_flight_log_and_refuses_without(
    tmp_path, capsys
):
    import json

    from pipeline.core.learning.model_io import load_model
    from pipeline.tools import predict as P

    camp = _campaign_with_host_log(tmp_path)
    model_dir = _trained_model_dir(tmp_path, ALL_FEATURES)
    m = load_model(model_dir)
    assert m.features == list(ALL_FEATURES) and m.scale.size == len(ALL_FEATURES)
    rec, out = camp / "radar/rec1.mcap", tmp_path / "out" / "rec1.labels.mcap"
    args = [str(rec), "--model", str(model_dir), "--out", str(out), "--no-progress"]
    rc = P.main(args)
    err = capsys.readouterr().err
    assert rc == 2 and "pose features" in err and "--campaign" in err and not out.exists()
    rc = P.main([*args, "--campaign", str(camp)])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0 and summary["returns_classified"] == summary["returns_in_file"] > 0
    pred = pl.read_parquet(out.with_suffix(".parquet"))
    assert pred.height == summary["returns_classified"]
    # the derived inputs equal the sync stage's ENU, computed from the same flight log
    from pipeline.core.dataset.pose_features import add_model_inputs

    points = P.read_recording(rec).points
    inputs = add_model_inputs(points, "rec1", m, camp)
    assert inputs["u"].null_count() == 0
    np.testing.assert_allclose(inputs["height"].to_numpy(), inputs["u"].to_numpy(), atol=1e-4)
    # a model on range and time only (no pose) needs no campaign
    model2 = _trained_model_dir(tmp_path / "b", FEATURES + ("range", "time_in_window"))
    out2 = tmp_path / "out2" / "rec1.labels.mcap"
    rc = P.main([str(rec), "--model", str(model2), "--out", str(out2), "--no-progress"])
    assert rc == 0, capsys.readouterr().err


def test_a_campaign_whose_host_log_misses_the_recording_is_refused(tmp_path):
    from pipeline.core.dataset.pose_features import PoseNeededError, add_model_inputs
    from pipeline.tools import predict as P

    camp = _campaign_with_host_log(tmp_path)
    model_dir = _trained_model_dir(tmp_path, FEATURES + ("height",))
    from pipeline.core.learning.model_io import load_model

    points = P.read_recording(camp / "radar/rec1.mcap").points
    shifted = points.with_columns(pl.col("stamp_ns") + 3600 * NS)
    with pytest.raises(PoseNeededError, match="do not cover"):
        add_model_inputs(shifted, "rec1", load_model(model_dir), camp)


def test_export_follows_the_models_feature_list(tmp_path):
    from pipeline.tools import export as E

    model_dir = _trained_model_dir(tmp_path, ALL_FEATURES)
    info = E.run(model_dir, out=tmp_path / "exports" / "pointnet.onnx")
    assert info["input"]["shape"] == ["batch", 16, len(ALL_FEATURES)]
    assert info["features"] == list(ALL_FEATURES) and len(info["scale"]) == len(ALL_FEATURES)
    assert info["check_random_windows"]["samples"] == 16


def test_height_above_terrain_follows_a_sloping_ground_and_keeps_objects_above_it():
    """A ground sloping 2 m per 100 m (so `height` drifts with it), a 6 m box on one cell, a
    drone above: height_above_terrain reads ~0 on the ground everywhere, the box's and the
    drone's height above the ground around them; a lone return far out is counted."""
    from pipeline.core.dataset.features import TERRAIN_CELL_M, TERRAIN_MIN_RETURNS

    rng = np.random.default_rng(0)
    k = 20_000
    e, n = rng.uniform(-200, 200, k), rng.uniform(-200, 200, k)
    ground = 0.02 * e + 0.1 * rng.normal(size=k)  # noise of the radar's elevation
    box = (np.abs(e - 50) < 8) & (np.abs(n - 50) < 8)
    u = np.where(box, ground + 6.0, ground)
    drone = np.arange(k) % 50 == 0
    u = np.where(drone, ground + 40.0, u)
    e, n, u = np.r_[e, 5000.0], np.r_[n, 5000.0], np.r_[u, 100.0]  # the lone one
    k += 1
    host = (np.zeros(k), np.zeros(k), np.full(k, 30.0))
    stamp = T0 + np.arange(k) * 1000
    tab = _table(stamp, e, n, u, np.zeros(k), host, e, n, u)
    cols, report = derived_features(tab, 200.0)
    hat = cols["height_above_terrain"]
    g = ~box[: k - 1] & ~drone[: k - 1]
    assert np.abs(np.median(hat[:-1][g])) < 0.15  # the ground: ~0 whatever its slope
    assert np.percentile(np.abs(hat[:-1][g]), 95) < 1.0
    assert np.ptp(cols["height"][:-1][g]) > 7.0  # while the station's height drifts 8 m
    assert abs(np.median(hat[:-1][box[: k - 1] & ~drone[: k - 1]]) - 6.0) < 0.5
    assert abs(np.median(hat[:-1][drone[: k - 1]]) - 40.0) < 0.5
    assert hat[-1] == 0.0 and report["without_terrain"] == 1
    assert TERRAIN_CELL_M > 0 and TERRAIN_MIN_RETURNS > 1
    # per recording: a second recording on a ground 10 m higher gets its own terrain
    tab2 = pl.concat([tab, _table(stamp, e, n, u + 10, np.zeros(k), host, e, n, u + 10, "r2")])
    cols2, _ = derived_features(tab2, 200.0)
    assert np.array_equal(cols2["height_above_terrain"][:k], hat)
    assert np.allclose(cols2["height_above_terrain"][k:], hat, atol=1e-4)


def test_revisits_counts_returns_near_it_in_the_frames_before_only():
    """A wall spot hit every 100 ms, ground clutter at new places each frame, a drone
    crossing at 6 m/s: the spot's n-th hit counts the hits of the 2 s before it (its own
    frame and the future left out), the clutter and the drone count none; per recording."""
    from pipeline.core.dataset.features import REVISIT_BOX_M, REVISIT_PAST_S

    frames = 40  # 4 s at 10 Hz
    t = np.arange(frames) * 100_000_000
    rng = np.random.default_rng(1)
    spot = np.column_stack([np.full(frames, 10.0), np.full(frames, 20.0), np.full(frames, 0.5)])
    spot += rng.uniform(-0.2, 0.2, spot.shape)  # within the box of every other hit
    clutter = np.column_stack([rng.uniform(-100, 100, (frames, 2)), np.zeros(frames)])
    drone = np.column_stack([6.0 * t / 1e9, np.full(frames, -30.0), np.full(frames, 15.0)])
    same_frame = spot + [0.1, 0.0, 0.0]  # a second return of the spot in each frame
    enu = np.concatenate([spot, clutter, drone, same_frame])
    stamp = T0 + np.tile(t, 4)
    k = enu.shape[0]
    host = (np.zeros(k), np.zeros(k), np.full(k, 30.0))
    e, n, u = enu.T
    cols, report = derived_features(_table(stamp, e, n, u, np.zeros(k), host, e, n, u), 200.0)
    r = cols["revisits"]
    per_s = 2  # the spot's two returns per frame
    past = int(REVISIT_PAST_S * 10)
    expected = per_s * np.minimum(np.arange(frames), past)
    assert np.array_equal(r[:frames], expected)  # the first hit sees nothing before it
    assert np.array_equal(r[3 * frames :], expected)
    assert not r[frames : 3 * frames].any()  # clutter, and a drone moving 0.6 m a frame
    assert REVISIT_BOX_M == 0.5 and report["without_pose"] == 0
    # no pose: 0; another recording does not see this one's returns
    tab = _table(stamp, e, n, u, np.zeros(k), host, e, n, u)
    two = pl.concat([tab, tab.with_columns(pl.lit("r2").alias("recording"))])
    cols2, _ = derived_features(two, 200.0)
    assert np.array_equal(cols2["revisits"][:k], r) and np.array_equal(cols2["revisits"][k:], r)
    blind = tab.with_columns(
        pl.when(pl.int_range(pl.len()) == 5).then(None).otherwise("u").alias("u")
    )
    cols3, rep3 = derived_features(blind, 200.0)
    assert cols3["revisits"][5] == 0 and rep3["without_pose"] == 1
    fewer = expected.copy()
    fewer[6 : 6 + past] -= 1  # the hits of the 2 s after it see one fewer
    assert np.array_equal(cols3["revisits"][6:frames], fewer[6:])
