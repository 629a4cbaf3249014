"""Stage `track` on a tiny synthetic run laid out as the stages leave it."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest
from builders.tracking import synthetic_points
from builders.windows import window_meta

from pipeline.core.base import paths
from pipeline.core.base.files import write_manifest
from pipeline.core.base.schema import CLASS_NAMES, NUM_CLASSES
from pipeline.core.dataset.shards import write_split
from pipeline.core.tracking.recording import PROB_COLUMNS
from pipeline.stages import track as T

P = 32


class FakeModel:
    """Predicts the class stored in input channel 3 with confidence 0.9."""

    kind = "one_tnet"
    class_names = list(CLASS_NAMES)
    features = ["x", "y", "z", "power", "doppler"]
    scale = np.ones(5)
    window = {"length_ms": 200.0, "points": P, "seed": 0}

    def predict_proba(self, x):
        cls = np.rint(np.asarray(x)[..., 3]).astype(int)
        return (np.eye(NUM_CLASSES)[cls] * 0.875 + 0.025).astype(np.float32)


def build_run(root, campaign):
    pts = (
        synthetic_points(n_windows=40)
        .sort("stamp_ns", maintain_order=True)
        .with_columns(
            recording=pl.lit("rec_a"),
            point=pl.int_range(pl.len()).over("stamp_ns").cast(pl.Int32),
        )
    )
    pred = pts.select(PROB_COLUMNS).to_numpy().argmax(axis=1)
    lp = root / paths.LABELED_POINTS
    lp.mkdir(parents=True)
    pts.select(
        "recording", "stamp_ns", "point", pl.col("label").cast(pl.Int8),
        *(pl.col(c).cast(pl.Float32) for c in ("e", "n", "u", "doppler")),
    ).write_parquet(lp / "rec_a.parquet")  # fmt: skip
    write_manifest(lp, "merge_labels")
    sp = root / paths.SYNC_POINTS
    sp.mkdir(parents=True)
    pts.select("recording", "stamp_ns", "point", "host_e", "host_n", "host_u").write_parquet(
        sp / "rec_a.parquet"
    )
    (campaign / "truth").mkdir(parents=True)
    pts.select(
        "stamp_ns", "point",
        pl.col("label").replace_strict(dict(enumerate(CLASS_NAMES)), return_dtype=pl.String),
        "object",
    ).write_parquet(campaign / "truth" / "rec_a.parquet")  # fmt: skip
    # val_all: one sample per 200 ms window, its returns cycled to fill P slots
    s = pts["stamp_ns"].to_numpy()
    win = (s - s.min()) // 200_000_000
    rows, wins = [], []
    for w in np.unique(win):
        rows.append(np.resize(np.flatnonzero(win == w), P))
        wins.append(w)
    pi = np.stack(rows)
    feats = np.zeros(pi.shape + (5,), np.float32)
    feats[..., 3] = pred[pi]
    wdir = root / paths.WINDOWS_DIR
    wdir.mkdir(parents=True)
    arrays = {
        "features": feats,
        "labels": pts["label"].to_numpy()[pi].astype(np.int8),
        "point_index": pi.astype(np.int64),
        "recording": np.full(len(wins), "rec_a"),
        "window": np.array(wins),
        "start_ns": np.zeros(len(wins), np.int64),
        "n_returns": np.full(len(wins), P, np.int32),
    }
    write_split(wdir / "val_all", arrays, 16)
    from pipeline.core.dataset.samples import write_window_meta

    write_window_meta(window_meta(points=P), root / paths.WINDOWS_META)
    write_manifest(wdir, "window")
    m = root / paths.model_dir("pointnet")
    m.mkdir(parents=True)
    (m / "meta.json").write_text("{}")
    write_manifest(m, "train")
    (root / "params.yaml").write_text("tracks:\n  match_m: 10.0\n")
    return pts


def run_track_stage(tmp_path, monkeypatch):
    """The stage's main() on build_run's run under tmp_path/run, FakeModel its model."""
    root, campaign = tmp_path / "run", tmp_path / "campaign"
    root.mkdir()
    build_run(root, campaign)
    monkeypatch.setattr(T, "load_model", lambda d: FakeModel())
    monkeypatch.chdir(root)
    try:
        T.main(["--campaign", str(campaign)])
    except SystemExit as e:
        assert e.code in (0, None)
    return root


def test_track_stage_writes_tracks_reports_and_metrics(tmp_path, monkeypatch):
    root = run_track_stage(tmp_path, monkeypatch)
    tracks = pl.read_parquet(root / paths.TRACKS_DIR / "rec_a.parquet")
    assert set(tracks["class"]) == {"mini", "airplane"}
    assert {"track_id", "t_ns", "probability", "cov", "cpa_m", "tcpa_s", "alert"} <= set(
        tracks.columns
    )
    obs = pl.read_parquet(root / paths.TRACKS_DIR / "rec_a.obstacles.parquet")
    assert obs.height >= 1
    m = json.loads((root / paths.TRACKS_METRICS).read_text())
    for c in ("mini", "airplane"):
        pc = m["per_class"][c]
        assert pc["recall"] > 0.9 and pc["idf1"] > 0.9 and pc["id_switches"] == 0
    assert m["false_tracks_per_hour"] == 0
    rep = root / paths.TRACKS_REPORTS
    for f in ("per_class.csv", "tracks.md", "first_confirmation.png", "bev_rec_a.png",
              "recall_by_range.csv", "cpa_error.csv", "first_confirmation.csv"):  # fmt: skip
        assert (rep / f).is_file(), f
    assert (rep / "_manifest.json").is_file()


def test_evaluate_copies_the_tracks_block_and_links_it(tmp_path, monkeypatch):
    from pipeline.core.evaluation.evaluate import TRACKS_CLASS_KEYS, tracks_block
    from pipeline.core.evaluation.report_tables import tracks_markdown_link

    assert tracks_block(tmp_path / "absent.json") is None
    root = run_track_stage(tmp_path, monkeypatch)
    block = tracks_block(root / paths.TRACKS_METRICS)
    assert set(block) == {"per_class", "false_tracks_per_hour", "model"}
    assert set(block["per_class"]["mini"]) == set(TRACKS_CLASS_KEYS)
    md = tracks_markdown_link(block)
    assert "[tracks/tracks.md](tracks/tracks.md)" in md and "| mini |" in md


def test_returns_without_a_host_pose_are_counted_not_tracked():
    from pipeline.core.tracking.inputs import recording_returns

    pred = pl.DataFrame(
        {"stamp_ns": [1, 2, 3], "point": [0, 0, 0], "e": [1.0, 2.0, None], "n": [0.0] * 3,
         "u": [0.0] * 3, "doppler": [0.0] * 3}
    )  # fmt: skip
    sync = pl.DataFrame(
        {"stamp_ns": [1, 2, 3], "point": [0, 0, 0], "host_e": [0.0, None, 0.0],
         "host_n": [0.0] * 3, "host_u": [0.0] * 3}
    )  # fmt: skip
    df, without = recording_returns(pred, sync, None)
    assert df["stamp_ns"].to_list() == [1] and without == 2
    with pytest.raises(ValueError, match="no row in processed/sync/points"):
        recording_returns(pred, sync.head(2), None)
