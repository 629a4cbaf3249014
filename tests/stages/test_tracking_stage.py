"""Stage `track` on a tiny synthetic run laid out as the stages leave it."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest
import yaml
from builders.tracking import synthetic_points
from builders.windows import window_meta

from pipeline.core.base import paths
from pipeline.core.base.files import write_manifest
from pipeline.core.base.schema import CLASS_IDS, CLASS_NAMES, NUM_CLASSES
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


def write_campaign_yaml(campaign, targets: dict[str, str] | None = None) -> None:
    """campaign.yaml with a host and `targets` (drone -> class) as cooperative targets."""
    drones = {"host": {"role": "host", "format": "airdata"}}
    for d, c in (targets or {}).items():
        drones[d] = {"role": "target", "format": "dji-log-parser", "class": c,
                     "dims_m": {"l": 0.3, "w": 0.3, "h": 0.1}}  # fmt: skip
    campaign.mkdir(parents=True, exist_ok=True)
    (campaign / "campaign.yaml").write_text(
        yaml.safe_dump(
            {
                "name": "t",
                "ground_station": {"lat_deg": 55.0, "lon_deg": -4.0, "alt_m": 100.0},
                "radar": {"topic": "/radar"},
                "drones": drones,
            }
        )
    )


def build_run(root, campaign, gps: bool = False):
    """A run under `root`. gps: no simulator truth; the mini flies with a GPS log instead
    (sync's `minilog_e/_n/_u`, its window centroid) and label_gps labelled its returns."""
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
    sync = pts.select("recording", "stamp_ns", "point", "host_e", "host_n", "host_u")
    if gps:
        write_campaign_yaml(campaign, {"minilog": "mini"})
        win = ((pl.col("stamp_ns") - pl.col("stamp_ns").min()) // 200_000_000).alias("w")
        centroid = (
            pts.with_columns(win)
            .filter(pl.col("object") == "mini")
            .group_by("w")
            .agg(pl.col("e", "n", "u").mean().name.prefix("minilog_"))
        )
        log = pts.with_columns(win).join(centroid, on="w", how="left")
        sync = sync.with_columns(log.select("minilog_e", "minilog_n", "minilog_u"))
        gl = root / paths.GPS_LABELS_DIR
        gl.mkdir(parents=True)
        pts.filter(pl.col("object") == "mini").select(
            "recording", "stamp_ns", "point", pl.lit(CLASS_IDS["mini"], pl.Int8).alias("label")
        ).write_parquet(gl / "rec_a.parquet")
    else:
        write_campaign_yaml(campaign)
        (campaign / "truth").mkdir(parents=True)
        pts.select(
            "stamp_ns", "point",
            pl.col("label").replace_strict(dict(enumerate(CLASS_NAMES)), return_dtype=pl.String),
            "object",
        ).write_parquet(campaign / "truth" / "rec_a.parquet")  # fmt: skip
    sync.write_parquet(sp / "rec_a.parquet")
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


def run_track_stage(tmp_path, monkeypatch, gps: bool = False):
    """The stage's main() on build_run's run under tmp_path/run, FakeModel its model."""
    root, campaign = tmp_path / "run", tmp_path / "campaign"
    root.mkdir()
    build_run(root, campaign, gps)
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


def test_a_campaign_without_truth_is_scored_against_its_targets_gps_logs(tmp_path, monkeypatch):
    root = run_track_stage(tmp_path, monkeypatch, gps=True)
    tracks = pl.read_parquet(root / paths.TRACKS_DIR / "rec_a.parquet")
    assert set(tracks["class"]) == {"mini", "airplane"}  # tracked whether logged or not
    m = json.loads((root / paths.TRACKS_METRICS).read_text())
    assert m["truth"] == "gps" and m["gps_targets"] == {"minilog": "mini"}
    assert list(m["per_class"]) == ["mini"]
    assert m["unscored_classes"] == ["m300", "airplane"]
    mini = m["per_class"]["mini"]
    assert mini["recall"] > 0.9 and mini["idf1"] > 0.9 and mini["id_switches"] == 0
    assert mini["objects"] == 1 and mini["first_confirmed_range_m"] is not None
    # the airplane's track, with no log to match, is not counted as a false track
    assert m["confirmed_tracks"] == 1 and m["false_tracks_per_hour"] == 0
    md = (root / paths.TRACKS_REPORTS / "tracks.md").read_text()
    assert "GPS logs" in md and "Not scored" in md and "airplane" in md


def test_the_paper_s_detection_ranges_are_the_ceiling_beside_first_confirmation(
    tmp_path, monkeypatch
):
    root = run_track_stage(tmp_path, monkeypatch)
    m = json.loads((root / paths.TRACKS_METRICS).read_text())
    mini, air = m["per_class"]["mini"], m["per_class"]["airplane"]
    assert mini["paper_range_m"] == 40.0 and air["paper_range_m"] is None
    assert air["recall_in_paper_range"] is None
    # the synthetic mini starts 120 m out and closes at 10 m/s: inside 40 m for its last windows
    assert mini["object_windows_in_paper_range"] > 0 and mini["recall_in_paper_range"] > 0.9
    assert mini["first_confirmed_max_m"] >= mini["first_confirmed_range_m"]
    md = (root / paths.TRACKS_REPORTS / "tracks.md").read_text()
    assert "First confirmation against the paper's Fig. 4" in md
    csv = pl.read_csv(root / paths.TRACKS_REPORTS / "per_class.csv")
    assert {"paper_range_m", "recall_in_paper_range", "first_confirmed_max_m"} <= set(csv.columns)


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
