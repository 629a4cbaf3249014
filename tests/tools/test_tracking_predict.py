"""`python -m pipeline.tools.predict ... --tracks FILE.parquet`: the tracks table and
the Foxglove topics in the labelled MCAP (SceneUpdate per track, LocationFix, obstacles)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import polars as pl
import pytest
from builders.recordings import POINT_DTYPE, read_messages, write_recording

from pipeline.core.base.schema import CLASS_IDS, CLASS_NAMES, FEATURES, NUM_CLASSES
from pipeline.core.dataset import pose_features
from pipeline.tools import predict as P


class BlobModel:
    """Returns near x = 30 m are a 'mini', the rest 'ground' (confidence 0.9)."""

    name, kind = "blob", "one_tnet"
    class_names = list(CLASS_NAMES)
    features = list(FEATURES)
    scale = np.ones(5, np.float32)
    window = {"length_ms": 200.0, "points": 32, "seed": 0}

    def predict_proba(self, x):
        cls = np.where(np.abs(x[..., 0] - 30) < 3, CLASS_IDS["mini"], CLASS_IDS["ground"])
        return (np.eye(NUM_CLASSES)[cls] * 0.875 + 0.025).astype(np.float32)


def frames(n_frames=60, t0=1_686_744_000_000_000_000):
    rng = np.random.default_rng(0)
    out = []
    for i in range(n_frames):
        pts = np.zeros(9, POINT_DTYPE)
        pts["x"][:5] = 30 + 0.05 * i + rng.normal(0, 0.3, 5)  # a target creeping away
        pts["x"][5:] = rng.uniform(50, 80, 4)
        pts["y"] = rng.normal(0, 0.3, 9)
        pts["Doppler"][:5] = 1.0  # 0.05 m per 50 ms
        pts["Power"] = 20
        out.append((t0 + i * 50_000_000, pts))
    return out


def test_predict_tracks_writes_the_table_and_foxglove_topics(tmp_path, monkeypatch):
    rec = write_recording(tmp_path / "rec-01.mcap", frames())

    def posed(points, campaign_dir, recording):  # the host at the origin, radar = ENU
        n = points.height
        return points.with_columns(
            e=pl.col("x").cast(pl.Float64),
            n=pl.col("y").cast(pl.Float64),
            u=pl.col("z").cast(pl.Float64),
            host_e=pl.lit(0.0),
            host_n=pl.lit(0.0),
            host_u=pl.lit(0.0),
        ).with_columns(t_utc_ns=pl.Series(np.zeros(n, np.int64)))

    monkeypatch.setattr(pose_features, "host_pose_columns", posed)
    camp = SimpleNamespace(ground_station=SimpleNamespace(origin=(52.0, 4.0, 0.0)))
    monkeypatch.setattr(P, "load_campaign", lambda d: camp)
    out = tmp_path / "out.mcap"
    s = P.run(rec, BlobModel(), out, progress=False, campaign_dir=tmp_path,
              tracks=tmp_path / "tracks.parquet")  # fmt: skip
    t = pl.read_parquet(tmp_path / "tracks.parquet")
    assert s["tracks"]["confirmed_tracks"] == 1 and t["track_id"].n_unique() == 1
    assert set(t["class"]) == {"mini"}
    last = t.sort("t_ns").row(-1, named=True)
    assert abs(last["ve"] - 1.0) < 0.5 and abs(last["e"] - 30 - 0.05 * 59) < 1.5
    msgs = read_messages(out)
    by_topic = {}
    for topic, schema, log_time, *_, d in msgs:
        by_topic.setdefault(topic, []).append((schema, log_time, d))
    scene = by_topic["/tracks/scene"]
    assert scene[0][0] == "foxglove_msgs/msg/SceneUpdate"
    ent = scene[-1][2].entities[0]
    assert ent.id.startswith("track/") and len(ent.cubes) == len(ent.arrows) == 1
    assert ent.texts[0].text.startswith("mini 0.9") and "CPA" in ent.texts[0].text
    gps = by_topic["/tracks/gps"]
    assert gps[0][0] == "foxglove_msgs/msg/LocationFix" and len(gps) == t.height
    assert gps[0][2].latitude == pytest.approx(52.0, abs=0.01)
    assert by_topic["/tracks/obstacles"][0][0] == "foxglove_msgs/msg/SceneUpdate"
    assert len(by_topic["/radar/points/labels"]) == 60  # the labelled clouds as before


def test_predict_follow_serve_tracks_and_publishes_every_window(tmp_path, capsys):
    import socket

    rec = write_recording(tmp_path / "rec-01.mcap", frames())
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    summary = P.follow(rec, BlobModel(), idle_s=0.2, serve=port)
    out = capsys.readouterr().out
    assert f"serving on ws://127.0.0.1:{port}" in out
    assert summary["windows"] == 15 and summary["served"]["port"] == port
    assert "tracks=1" in out.splitlines()[-1]  # the creeping target, confirmed
    assert summary["latency_ms"]["p99"] < 1000


class LoneAirplaneModel(BlobModel):
    """Returns near x = 30 m are an 'airplane', the rest 'ground'."""

    def predict_proba(self, x):
        cls = np.where(np.abs(x[..., 0] - 30) < 3, CLASS_IDS["airplane"], CLASS_IDS["ground"])
        return (np.eye(NUM_CLASSES)[cls] * 0.875 + 0.025).astype(np.float32)


@pytest.mark.parametrize("by_class, confirmed", [({"airplane": 2}, 0), ({}, 1)])
def test_follow_serve_applies_the_per_class_detection_threshold(tmp_path, capsys, by_class,
                                                                 confirmed):  # fmt: skip
    """One airplane return per window (in the first of its four scans): the default
    `min_returns_by_class: {airplane: 2}` keeps it from becoming a track on the live path as
    in the batch one; without the override (min_returns 1) it is confirmed."""
    import socket

    from pipeline.core.base.params import TracksParams

    lone = []
    for i, (t, pts) in enumerate(frames()):
        if i % 4:
            pts["x"][:5] = 60 + pts["x"][:5]  # ground, beyond the blob
        else:
            pts["x"][1:5] = 60 + pts["x"][1:5]
        lone.append((t, pts))
    rec = write_recording(tmp_path / "rec-01.mcap", lone)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    p = TracksParams(min_returns=1, min_returns_by_class=by_class)
    summary = P.follow(rec, LoneAirplaneModel(), idle_s=0.2, serve=port, tracks_params=p)
    assert summary["windows"] == 15
    assert f"tracks={confirmed}" in capsys.readouterr().out.splitlines()[-1]
