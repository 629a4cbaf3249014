"""Stage sync: pose interpolation rules, return ENU, clock-offset estimation, end to end."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest
import yaml
from builders.campaign import ORIGIN, dji_csv_from_state, host_state

from pipeline.core.base import geo
from pipeline.core.base.files import read_table
from pipeline.core.base.params import GateParams, SyncParams
from pipeline.core.inputs.radar_mcap import pointcloud2_message, write_pointcloud2_mcap
from pipeline.core.labelling.sync import (
    Track,
    bracket,
    estimate_offset,
    host_pose,
    interp_position,
    returns_enu,
)
from pipeline.core.labelling.sync_files import run_sync
from pipeline.stages.ingest import run_ingest

T0 = 1_781_431_200_000_000_000
NS = 1_000_000_000
DIMS = (0.81, 0.67, 0.43)
MOUNT = (10.0, -5.0, 0.0)


def target_state(t):
    return {
        "e": 20 + 40 * np.cos(0.3 * t),
        "n": 35 + 30 * np.sin(0.21 * t),
        "u": 45 + 5 * np.sin(0.4 * t),
    }


def _track(state, t_log_s, t_true_s, with_attitude=True):
    s = state(t_true_s)
    return Track(
        t_ns=T0 + np.round(t_log_s * NS).astype(np.int64),
        e=s["e"],
        n=s["n"],
        u=s["u"],
        yaw=s.get("yaw", np.zeros_like(t_log_s)),
        pitch=s.get("pitch", np.zeros_like(t_log_s)),
        roll=s.get("roll", np.zeros_like(t_log_s)),
        pitch_roll_logged=with_attitude,
    )


def scene(duration_s=60.0, rate_hz=20.0, seed=0, clutter=15):
    """Radar frames (radar coords) with target returns around the target and random clutter."""
    rng = np.random.default_rng(seed)
    frames = []
    for t in np.arange(0, duration_s, 1 / rate_hz):
        h, tg = host_state(t), target_state(t)
        k = 4
        body = rng.uniform(-0.5, 0.5, (k, 3)) * np.array(DIMS) + rng.normal(0, 0.15, (k, 3))
        pe, pn, pu = tg["e"] + body[:, 0], tg["n"] + body[:, 1], tg["u"] + body[:, 2]
        x, y, z = geo.enu_to_radar(
            pe, pn, pu, h["e"], h["n"], h["u"], h["yaw"], h["pitch"], h["roll"], MOUNT
        )
        cx, cy, cz = (
            rng.uniform(5, 100, clutter),
            rng.uniform(-60, 60, clutter),
            rng.uniform(-20, 5, clutter),
        )
        frames.append(
            (t, np.concatenate([x, cx]), np.concatenate([y, cy]), np.concatenate([z, cz]), k)
        )
    return frames


def _returns(frames, host_track):
    t = np.concatenate([np.full(len(f[1]), f[0]) for f in frames])
    t_ns = T0 + np.round(t * NS).astype(np.int64)
    pts = pl.DataFrame(
        {
            "x": np.concatenate([f[1] for f in frames]),
            "y": np.concatenate([f[2] for f in frames]),
            "z": np.concatenate([f[3] for f in frames]),
        }
    )
    hp, valid, _ = host_pose(host_track, t_ns, 0, NS, T0)
    e, n, u = returns_enu(pts, hp, MOUNT)
    rng_m = np.sqrt(pts["x"] ** 2 + pts["y"] ** 2 + pts["z"] ** 2).to_numpy()
    return t_ns[valid], e[valid], n[valid], u[valid], rng_m[valid]


def test_bracket_no_interpolation_across_gaps_or_outside_span():
    tt = np.array([0, 100, 200, 1500, 1600], dtype=np.int64)
    q = np.array([-1, 0, 50, 200, 700, 1500, 1550, 1600, 1601], dtype=np.int64)
    valid, outside, gap = bracket(q, tt, max_gap_ns=1000)
    assert valid.tolist() == [False, True, True, True, False, True, True, True, False]
    assert outside.tolist() == [True, False, False, False, False, False, False, False, True]
    assert gap.tolist() == [False, False, False, False, True, False, False, False, False]


def test_interp_position_linear_with_offset_and_nulls():
    tr = Track(
        t_ns=np.array([0, NS, 2 * NS, 10 * NS], dtype=np.int64),
        e=np.array([0.0, 10.0, 20.0, 0.0]),
        n=np.zeros(4),
        u=np.ones(4),
        yaw=np.zeros(4),
        pitch=np.zeros(4),
        roll=np.zeros(4),
        pitch_roll_logged=False,
    )
    q = np.array([NS // 2, 3 * NS, -NS // 2], dtype=np.int64)
    (e, n, u), valid, why = interp_position(tr, q, offset_ns=NS // 2, max_gap_ns=NS, t_ref_ns=0)
    # log time = UTC - 0.5 s: UTC 0.5 s -> log 0 s -> e 0; UTC 3 s is in the 2..10 s gap;
    # -0.5 s before the span
    assert e[0] == pytest.approx(0.0) and np.isnan(e[1]) and np.isnan(e[2])
    assert valid.tolist() == [True, False, False] and why == {"outside_span": 1, "gap": 1}


def test_host_yaw_interpolated_circularly():
    tr = Track(
        t_ns=np.array([0, NS], dtype=np.int64),
        e=np.zeros(2),
        n=np.zeros(2),
        u=np.zeros(2),
        yaw=np.array([350.0, 10.0]),
        pitch=np.array([0.0, 4.0]),
        roll=np.zeros(2),
        pitch_roll_logged=True,
    )
    hp, valid, _ = host_pose(tr, np.array([NS // 2, NS // 4], dtype=np.int64), 0, 2 * NS, 0)
    assert np.allclose(hp["host_yaw_deg"], [0.0, 355.0]) and np.allclose(
        hp["host_pitch_deg"], [2.0, 1.0]
    )


def test_returns_enu_recovers_target_position():
    t_log = np.arange(0, 60, 0.1)
    host = _track(host_state, t_log, t_log)
    frames = scene(duration_s=10, clutter=0)
    t_ns, e, n, u, _ = _returns(frames, host)
    tg = target_state((t_ns - T0) / NS)
    err = np.sqrt((e - tg["e"]) ** 2 + (n - tg["n"]) ** 2 + (u - tg["u"]) ** 2)
    assert np.median(err) < 0.6 and err.max() < 1.5  # body size + noise + 10 Hz interpolation


@pytest.mark.parametrize("injected_s", [-0.97, -0.41, 0.0, 0.23, 0.66, 0.99])
def test_estimate_offset_recovers_injected_offset_within_20ms(injected_s):
    t_true = np.arange(-2, 62, 0.1)
    host = _track(host_state, t_true, t_true)
    # The target's log clock runs behind UTC by injected_s: UTC = log + injected_s.
    target = _track(target_state, t_true - injected_s, t_true, with_attitude=False)
    t_ns, e, n, u, rng_m = _returns(scene(seed=1), host)
    est = estimate_offset(
        t_ns,
        e,
        n,
        u,
        rng_m,
        target,
        DIMS,
        GateParams(),
        centre_s=0.0,
        search_s=1.0,
        max_gap_s=1.0,
    )
    assert est["offset_s"] is not None
    assert abs(est["offset_s"] - injected_s) < 0.02, est


def test_estimate_offset_hovering_target_is_not_observable():
    t_true = np.arange(-2, 62, 0.1)
    host = _track(host_state, t_true, t_true)
    still = _track(
        lambda t: {
            k: np.full_like(t, v[0] if np.ndim(v) else v)
            for k, v in target_state(np.zeros(1)).items()
        },
        t_true,
        t_true,
    )
    frames = []
    rng = np.random.default_rng(2)
    for t in np.arange(0, 30, 0.05):  # returns around the hovering target
        h = host_state(t)
        p = np.array([still.e[0], still.n[0], still.u[0]]) + rng.normal(0, 0.2, (3, 3))
        x, y, z = geo.enu_to_radar(
            p[:, 0],
            p[:, 1],
            p[:, 2],
            h["e"],
            h["n"],
            h["u"],
            h["yaw"],
            h["pitch"],
            h["roll"],
            MOUNT,
        )
        frames.append((t, x, y, z, 3))
    est = estimate_offset(
        *_returns(frames, host),
        still,
        DIMS,
        GateParams(),
        centre_s=0.1,
        search_s=1.0,
        max_gap_s=1.0,
    )
    assert est["offset_s"] is None and "not observable" in est["reason"]


# ---------------------------------------------------------------- end to end (ingest + sync)


def _campaign(tmp_path, injected_s):
    camp = tmp_path / "camp"
    for d in ("radar", "flightlogs/host", "flightlogs/m300"):
        (camp / d).mkdir(parents=True)
    (camp / "campaign.yaml").write_text(
        yaml.safe_dump(
            {
                "name": "sync-test",
                "ground_station": dict(zip(("lat_deg", "lon_deg", "alt_m"), ORIGIN)),
                "radar": {
                    "topic": "/radar/points",
                    "mount": dict(zip(("yaw_deg", "pitch_deg", "roll_deg"), MOUNT)),
                    "clock_offset_s": 0.25,
                },
                "drones": {
                    "host": {"role": "host", "format": "dji-log-parser", "clock_offset_s": 0.0},
                    "m300": {
                        "role": "target",
                        "class": "m300",
                        "format": "dji-log-parser",
                        "clock_offset_s": 0.0,
                        "dims_m": dict(zip("lwh", DIMS)),
                    },
                },
            }
        )
    )
    # Host log with a 3 s hole (20..23 s); the radar runs 2 s past the end of the host log.
    t_host = np.round(np.arange(0, 40, 0.1), 3)
    t_host = t_host[(t_host < 20) | (t_host >= 23)]
    dji_csv_from_state(camp / "flightlogs/host/h.csv", t_host, host_state)
    t_tg = np.round(np.arange(0, 42, 0.1), 3)
    dji_csv_from_state(camp / "flightlogs/m300/t.csv", t_tg, lambda t: target_state(t + injected_s))
    frames = scene(duration_s=42, seed=3)
    # radar stamps: UTC = stamp + 0.25 s
    msgs = [
        pointcloud2_message(
            T0 + int(round(t * NS)) - NS // 4,
            {"x": x, "y": y, "z": z, "doppler": np.zeros_like(x), "power": np.ones_like(x)},
        )
        for t, x, y, z, _ in frames
    ]
    write_pointcloud2_mcap(camp / "radar/rec1.mcap", msgs[: len(msgs) // 2])
    write_pointcloud2_mcap(camp / "radar/rec2.mcap", msgs[len(msgs) // 2 :])
    return camp, frames


def test_sync_end_to_end_with_offset_estimation(tmp_path):
    injected = 0.37
    camp, frames = _campaign(tmp_path, injected)
    out = tmp_path / "out"
    run_ingest(camp, out)
    report = run_sync(
        camp,
        out,
        SyncParams(max_gap_s=1.0, estimate_offset=True, offset_search_s=1.0),
        GateParams(),
    )
    est = report["offsets"]["m300"]
    assert abs(est["applied_s"] - injected) < 0.02, est

    ing = read_table(out / "processed/ingest/points")
    syn = read_table(out / "processed/sync/points")
    assert syn.select("recording", "stamp_ns", "point").equals(
        ing.select("recording", "stamp_ns", "point")
    )
    assert (syn["t_utc_ns"] - syn["stamp_ns"] == NS // 4).all()
    for c in ("m300_e", "m300_n", "m300_u", "host_yaw_deg", "e"):
        assert c in syn.columns
    t = (syn["t_utc_ns"].to_numpy() - T0) / NS
    no_host = syn["host_e"].is_null().to_numpy()
    # nulls exactly in the host log hole (>= 1 s gap) and past its end
    assert no_host[(t > 19.95) & (t < 23.0)].all() and no_host[t > 39.9].all()
    assert not no_host[(t > 0.1) & (t < 19.8)].any()
    assert syn.filter(pl.col("host_e").is_null())["e"].null_count() == int(no_host.sum())
    tot = report["totals"]
    assert (
        tot["without_host_pose"]
        == int(no_host.sum())
        == sum(sum(r["without_host_pose"].values()) for r in report["recordings"].values())
    )
    # the target's returns (first 4 of each frame) land near its interpolated position
    first4 = syn.filter(pl.col("point") < 4).drop_nulls(["e", "m300_e"])
    d = np.sqrt(sum((first4[c].to_numpy() - first4[f"m300_{c}"].to_numpy()) ** 2 for c in "enu"))
    assert np.median(d) < 0.6
    on_disk = json.loads((out / "reports/data/sync.json").read_text())
    assert on_disk["offsets"]["m300"]["estimate"]["offset_s"] == pytest.approx(injected, abs=0.02)

    # Same inputs and params: byte-identical outputs.
    first = (out / "processed/sync/points/rec1.parquet").read_bytes()
    run_sync(
        camp,
        out,
        SyncParams(max_gap_s=1.0, estimate_offset=True, offset_search_s=1.0),
        GateParams(),
    )
    assert (out / "processed/sync/points/rec1.parquet").read_bytes() == first

    # Without estimation the configured offset (0) is applied.
    report0 = run_sync(camp, out, SyncParams(max_gap_s=1.0, estimate_offset=False), GateParams())
    assert (
        report0["offsets"]["m300"]["applied_s"] == 0.0
        and "estimate" not in report0["offsets"]["m300"]
    )


def test_host_without_pitch_roll_is_taken_level_and_frames_share_a_pose():
    poses = pl.DataFrame(
        {
            "t_utc_ns": [0, NS],
            "e": [0.0, 10.0],
            "n": [0.0, 0.0],
            "u": [5.0, 5.0],
            "yaw_deg": [90.0, 90.0],
            "pitch_deg": [None, None],
            "roll_deg": [None, None],
        },
        schema_overrides={"pitch_deg": pl.Float64, "roll_deg": pl.Float64},
    )
    tr = Track.from_poses(poses)
    assert not tr.pitch_roll_logged and np.all(tr.pitch == 0)
    from pipeline.core.labelling.sync import frames_of

    stamps = np.array([NS // 2, NS // 2, NS // 4, NS // 2], dtype=np.int64)  # unsorted on purpose
    frames, idx, per_frame = frames_of(stamps)
    assert (
        frames.tolist() == [NS // 4, NS // 2]
        and idx.tolist() == [1, 1, 0, 1]
        and per_frame.tolist() == [1, 3]
    )
    hp, valid, why = host_pose(tr, frames, 0, NS, 0, per_frame)
    pts = pl.DataFrame(
        {"x": [1.0, 0.0, 2.0, 0.0], "y": [0.0, 1.0, 0.0, 0.0], "z": [0.0, 0.0, 0.0, 1.0]}
    )
    e, n, u = returns_enu(pts, hp, (0.0, 0.0, 0.0), idx)
    # heading east at e = 5 (t = 0.5 s) / 2.5 (t = 0.25 s): forward -> +e, left -> +n, up -> +u
    assert (
        np.allclose(e, [6.0, 5.0, 4.5, 5.0])
        and np.allclose(n, [0, 1, 0, 0])
        and np.allclose(u, [5, 5, 5, 6])
    )


# --- end to end on the simulator: the clock-offset estimate recovers an injected offset ----

import pytest  # noqa: E402


@pytest.mark.parametrize("injected_s,latency_s", [(0.6, 0.0), (-0.95, 0.0), (0.6, 0.2)])
def test_estimate_offset_recovers_injected_offset_on_simulated_campaign(
    tmp_path, injected_s, latency_s
):
    """The M300 log carries an injected clock offset (not written to campaign.yaml) and a
    per-flight fix latency; a constant latency is indistinguishable from a clock offset, so the
    estimate must find (offset - latency) within 20 ms."""
    from pipeline.core.base.params import parse_params
    from pipeline.core.labelling.sync_files import run_sync
    from pipeline.core.simulator.simulation import simulate
    from pipeline.stages.ingest import run_ingest

    p = parse_params(
        {
            "simulate": {
                "profile": "tiny",
                "target_clock_offset_s": injected_s,
                "target_log_latency_s": [latency_s, latency_s],
            },
            "sync": {"estimate_offset": True, "offset_search_s": 1.5},
        }
    )
    campaign = tmp_path / "simulated"
    simulate(p.simulate, campaign, progress=False)
    run_ingest(campaign, tmp_path)
    report = run_sync(campaign, tmp_path, p.sync, p.gate)
    applied = report["offsets"]["m300"]["applied_s"]
    assert abs(applied - (injected_s - latency_s)) < 0.020, report["offsets"]["m300"]
