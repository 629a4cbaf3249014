"""The review MCAP with a tracks table: /tracks/scene, /tracks/gps and
/tracks/obstacles, on UTC like every other topic of the review export."""

from __future__ import annotations

import numpy as np
import polars as pl
from builders.recordings import read_decoded
from builders.tiny import TINY_REC

from pipeline.core.tracking.recording import tracks_frame
from pipeline.tools import review as R


def test_review_mcap_holds_the_tracks_and_obstacles(tiny_run, tmp_path):
    lab = pl.read_parquet(tiny_run.root / "processed/labeled/points" / f"{TINY_REC}.parquet")
    stamps = np.unique(lab["stamp_ns"].to_numpy())[[10, 20]]
    n = 2
    tracks = tracks_frame(
        {
            "track_id": np.array([3, 3]),
            "window": np.array([0, 1]),
            "t_ns": stamps,
            "class_id": np.array([3, 3]),
            "probability": np.full(n, 0.9),
            "x": np.array([[10.0, 20, 30, 1, 0, 0], [10.2, 20, 30, 1, 0, 0]]),
            "cov": np.tile(np.eye(6).ravel(), (n, 1)),
            "updated": np.ones(n, bool),
            "n_returns": np.full(n, 4),
            "range_m": np.full(n, 40.0),
            "bearing_deg": np.zeros(n),
            "elevation_deg": np.zeros(n),
            "closing_mps": np.full(n, 3.0),
            "cpa_m": np.full(n, 15.0),
            "tcpa_s": np.full(n, 5.0),
            "alert_level": np.array([3, 3], np.int8),
        }
    )
    f = tmp_path / "t.parquet"
    tracks.write_parquet(f)
    pl.DataFrame({"e": [5.0], "n": [5.0], "u": [5.0], "returns": [7]}).write_parquet(
        tmp_path / "t.obstacles.parquet"
    )
    out = tmp_path / "r.mcap"
    R.run(tiny_run.campaign / "radar" / f"{TINY_REC}.mcap", out, tiny_run.campaign, tiny_run.root,
          queue_dir=tmp_path / "q", tracks=f)  # fmt: skip
    _, summary, msgs = read_decoded(out)
    types = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
    assert types["/tracks/scene"] == "foxglove_msgs/msg/SceneUpdate"
    assert types["/tracks/gps"] == "foxglove_msgs/msg/LocationFix"
    assert types["/tracks/obstacles"] == "foxglove_msgs/msg/SceneUpdate"
    scene = msgs["/tracks/scene"]
    assert len(scene) == 2 and scene[0][1].entities[0].id == "track/3"
    assert "WARNING" in scene[0][1].entities[0].texts[0].text
    # on UTC: the same offset as the radar frames of those stamps
    radar_times = [t for t, _ in msgs["/radar/points"]]
    assert min(radar_times) <= scene[0][0] <= max(radar_times)
    assert len(msgs["/tracks/gps"]) == 2
    assert len(msgs["/tracks/obstacles"][0][1].entities[0].cubes) == 1
