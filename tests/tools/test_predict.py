"""pipeline.tools.predict: labelled MCAP + Parquet from a recording, agreement with evaluate."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import yaml
from builders.campaign import TOPIC
from builders.models import LENGTH_MS, POINTS, FakeLoadedModel, save_pointnet_dir
from builders.recordings import FIELDS, POINT_DTYPE, read_messages, write_recording

from pipeline.core.base.schema import CLASS_NAMES, KEY
from pipeline.core.inputs.radar_mcap import POINTCLOUD2_MSGDEF, RadarFileError
from pipeline.core.learning.inference import UNCLASSIFIED_LABEL, pack_recording
from pipeline.tools import predict as P


def make_frames(seed: int = 0, n_frames: int = 30, t0_ns: int = 1_686_744_000_000_000_000):
    """Radar frames every 50 ms: variable counts, one crowded window, an empty frame first."""
    rng = np.random.default_rng(seed)
    frames = []
    for i in range(n_frames):
        n = 0 if i == 0 else int(rng.integers(1, 9))
        if 8 <= i < 12:
            n = 15  # window 1 (frames 8..11 after the empty first frame): 60 > POINTS returns
        pts = np.zeros(n, POINT_DTYPE)
        pts["x"] = rng.uniform(1, 60, n)
        pts["y"] = rng.uniform(-20, 20, n)
        pts["z"] = rng.uniform(-5, 5, n)
        pts["Doppler"] = np.where(rng.random(n) < 0.3, rng.normal(0, 3, n), 0.0)
        pts["Power"] = rng.uniform(0, 40, n)
        pts["flags"] = rng.integers(0, 9, n)
        frames.append((t0_ns + i * 50_000_000, pts))
    return frames


@pytest.fixture
def recording(tmp_path: Path) -> tuple[Path, list]:
    frames = make_frames()
    # one non-finite return (ingest drops it) and an exact duplicate frame (ingest drops it)
    frames[5][1]["x"][0] = np.nan
    frames.insert(7, (frames[6][0], frames[6][1].copy()))
    return write_recording(tmp_path / "rec-01.mcap", frames), frames


def test_predict_writes_labelled_mcap_and_parquet(recording, tmp_path):
    path, frames = recording
    model = FakeLoadedModel()
    summary = P.run(path, model, tmp_path / "out.mcap", progress=False)
    n_in = sum(len(p) for _, p in frames)
    assert summary["returns_in_file"] == n_in
    assert summary["label_points"] == n_in
    assert summary["returns_unclassified_nonfinite"] == 1
    assert summary["returns_in_duplicate_frames"] == len(frames[6][1])
    assert summary["returns_classified"] == n_in - 1 - len(frames[6][1])

    src, out = read_messages(path), read_messages(tmp_path / "out.mcap")
    copied = [m for m in out if m[0] != f"{TOPIC}/labels"]
    # every input record unchanged: topic, schema, times, sequence, bytes, order
    assert [m[:6] for m in copied] == [m[:6] for m in src]
    labelled = [m for m in out if m[0] == f"{TOPIC}/labels"]
    radar = [m for m in src if m[0] == TOPIC]
    assert len(labelled) == len(radar)

    pred = pl.read_parquet(tmp_path / "out.parquet")
    assert pred.columns[:3] == list(KEY)
    assert {f"prob_{c}" for c in CLASS_NAMES} <= set(pred.columns)
    lookup = {
        (s, p): (lab, c)
        for s, p, lab, c in pred.select("stamp_ns", "point", "label", "confidence").iter_rows()
    }
    n_points_out = 0
    for (_, _, lt, pt, seq, _, cloud), (_, _, lt0, pt0, seq0, _, orig) in zip(labelled, radar):
        assert (lt, pt, seq) == (lt0, pt0, seq0)
        assert cloud.header.stamp.sec == orig.header.stamp.sec
        names = [f.name for f in cloud.fields]
        assert names == [f.name for f in orig.fields] + ["confidence", "label"]
        by = {f.name: f for f in cloud.fields}
        assert by["label"].datatype == 2 and by["confidence"].datatype == 7
        n = cloud.width * cloud.height
        n_points_out += n
        assert n == orig.width * orig.height
        raw = np.frombuffer(bytes(cloud.data), np.uint8).reshape(n, cloud.point_step)
        # the original point bytes are carried over untouched
        assert raw[:, : orig.point_step].tobytes() == bytes(orig.data)
        lab = raw[:, by["label"].offset]
        conf = (
            raw[:, by["confidence"].offset : by["confidence"].offset + 4].copy().view("<f4")[:, 0]
        )
        assert lab.max(initial=0) < len(CLASS_NAMES)
        stamp = orig.header.stamp.sec * 10**9 + orig.header.stamp.nanosec
        xs = np.frombuffer(bytes(orig.data), POINT_DTYPE)["x"]
        for j in range(n):
            if np.isfinite(xs[j]):
                exp_lab, exp_conf = lookup[(stamp, j)]
                assert (lab[j], conf[j]) == (exp_lab, np.float32(exp_conf))
            else:
                assert (lab[j], conf[j]) == (UNCLASSIFIED_LABEL, 0.0)
    assert n_points_out == n_in
    # confidence is the winning class probability, probabilities sum to 1
    probs = pred.select([f"prob_{c}" for c in CLASS_NAMES]).to_numpy()
    assert np.allclose(probs.sum(1), 1, atol=1e-5)
    assert np.allclose(probs.max(1), pred["confidence"].to_numpy())
    assert (probs.argmax(1) == pred["label"].to_numpy()).all()


def test_crowded_windows_are_split_and_every_return_scored_once(recording):
    path, _ = recording
    rec = P.read_recording(path)
    stamps = rec.points["stamp_ns"].to_numpy()
    win, rows, valid = pack_recording(
        stamps, rec.points["doppler"].to_numpy(), rec.recording, LENGTH_MS, POINTS, 0
    )
    n_per_window = np.bincount(win)
    assert n_per_window.max() > POINTS  # the fixture does overflow a window
    # every row scored exactly once, and crowded windows use several samples
    assert np.array_equal(np.sort(rows[valid]), np.arange(rec.points.height))
    samples_per_window = np.bincount(win[rows[:, 0]])
    assert (samples_per_window[n_per_window > POINTS] > 1).all()
    # window ids count from the first *return*, not the first (empty) message
    assert win[0] == 0 and stamps[0] > rec.stamps_ns[0]


def _dataset_from_recording(rec: P.Recording, tmp_path: Path):
    """The pipeline's own route for the same recording: labeled points -> split windows
    -> window stage (val_all with `valid`) -> evaluate's labels."""
    from pipeline.core.dataset.shards import write_split
    from pipeline.core.dataset.split import window_table
    from pipeline.core.dataset.window import build_windows

    rng = np.random.default_rng(3)
    pts = rec.points.with_columns(
        pl.Series("label", rng.integers(0, len(CLASS_NAMES), rec.points.height), dtype=pl.Int8)
    )
    windows = window_table(pts, LENGTH_MS)
    windows = windows.with_columns(
        pl.when(pl.col("window") % 3 == 0)
        .then(pl.lit("train"))
        .otherwise(pl.lit("val"))
        .alias("split")
    )
    train = windows.filter(pl.col("split") == "train").select(
        "recording", "window", pl.lit(0, pl.Int32).alias("copy"), "n_returns"
    )
    arrays, scaling, _ = build_windows(pts, windows, train, LENGTH_MS, POINTS, 0, 99.0)
    write_split(tmp_path / "val_all", arrays["val_all"], 5)  # several shards
    (tmp_path / "labeled").mkdir()
    pts.write_parquet(tmp_path / "labeled" / f"{rec.recording}.parquet")
    n_val = int(windows.filter(pl.col("split") == "val")["n_returns"].sum())
    return np.asarray(scaling["scale"], np.float32), n_val


def test_predict_agrees_with_evaluate_on_validation_returns(recording, tmp_path):
    path, _ = recording
    rec = P.read_recording(path)
    scale, n_val = _dataset_from_recording(rec, tmp_path)
    model = FakeLoadedModel(scale=scale)
    pred = P.predict_returns(rec.points, rec.recording, model, batch_samples=3, progress=False)
    ref = P.evaluate_labels(model, tmp_path / "val_all", tmp_path / "labeled", rec.recording)
    assert ref.height == n_val
    result = P.agreement(pred, ref)
    assert result == {
        "reference_returns": n_val,
        "missing_in_prediction": 0,
        "agreeing": n_val,
        "agreement": 1.0,
    }


def test_agreement_counts_disagreements_and_missing_keys():
    keys = {"recording": ["r"] * 4, "stamp_ns": [1, 1, 2, 3], "point": [0, 1, 0, 0]}
    ref = pl.DataFrame({**keys, "label": [0, 1, 2, 3]}, schema_overrides={"label": pl.Int8})
    pred = pl.DataFrame(
        {"recording": ["r"] * 3, "stamp_ns": [1, 1, 2], "point": [0, 1, 0], "label": [0, 4, 2]},
        schema_overrides={"label": pl.Int8},
    )
    got = P.agreement(pred, ref)
    assert got == {
        "reference_returns": 4,
        "missing_in_prediction": 1,
        "agreeing": 2,
        "agreement": 0.5,
    }


def test_a_different_seed_changes_the_packing(recording):
    """The agreement above is not trivial: the packing depends on the per-window seed."""
    path, _ = recording
    rec = P.read_recording(path)
    args = (
        rec.points["stamp_ns"].to_numpy(),
        rec.points["doppler"].to_numpy(),
        rec.recording,
        LENGTH_MS,
        POINTS,
    )
    _, rows0, _ = pack_recording(*args, 0)
    _, rows1, _ = pack_recording(*args, 1)
    assert not np.array_equal(rows0, rows1)


def test_clear_errors_for_bad_recordings(tmp_path):
    model = FakeLoadedModel()
    txt = tmp_path / "notes.mcap"
    txt.write_text("not a recording\n")
    with pytest.raises(RadarFileError, match="not an MCAP file"):
        P.run(txt, model, tmp_path / "o.mcap", progress=False)
    good = write_recording(tmp_path / "r.mcap", make_frames(n_frames=4))
    with pytest.raises(RadarFileError, match=r"no topic '/radar/other'.*topics present"):
        P.run(good, model, tmp_path / "o.mcap", topic="/radar/other", progress=False)
    no_doppler = [f for f in FIELDS if f["name"] != "Doppler"]
    bad = write_recording(tmp_path / "b.mcap", make_frames(n_frames=4), fields=no_doppler)
    with pytest.raises(RadarFileError, match="carries no radial velocity"):
        P.run(bad, model, tmp_path / "o.mcap", progress=False)
    with pytest.raises(RadarFileError, match="no such recording"):
        P.run(tmp_path / "missing.mcap", model, tmp_path / "o.mcap", progress=False)
    assert not (tmp_path / "o.mcap").exists()


def test_clear_error_for_a_directory_that_is_not_a_model(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    from pipeline.core.learning.model_io import ModelDirError

    with pytest.raises(ModelDirError, match="not a model directory"):
        P.load_model_checked(tmp_path / "empty")
    rec = write_recording(tmp_path / "r.mcap", make_frames(n_frames=4))
    rc = P.main(
        [
            str(rec),
            "--model",
            str(tmp_path / "empty"),
            "--out",
            str(tmp_path / "o.mcap"),
            "--no-progress",
        ]
    )
    assert rc == 2
    assert "not a model directory" in capsys.readouterr().err


def test_cli_with_a_saved_pointnet(recording, tmp_path, capsys):
    path, frames = recording
    model_dir = save_pointnet_dir(
        tmp_path / "models" / "tiny", "no_tnet", FakeLoadedModel().scale, POINTS
    )
    out = tmp_path / "labelled" / "rec-01.labels.mcap"
    rc = P.main([str(path), "--model", str(model_dir), "--out", str(out), "--no-progress"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["label_points"] == sum(len(p) for _, p in frames)
    assert summary["label_topic"] == "/radar/points/labels"
    assert pl.read_parquet(out.with_suffix(".parquet")).height == summary["returns_classified"]


def test_follow_labels_equal_batch_labels(recording, tmp_path):
    """Window by window as the file is read (the growing-file path): the same returns, the
    same windows and the same labels as the batch run (cleaning, origin, per-window seed)."""
    from pipeline.core.inputs.ingest import points_table
    from pipeline.core.outputs.follow import follow_recording

    path, _ = recording
    model = FakeLoadedModel()
    batch = P.run(path, model, tmp_path / "out.mcap", progress=False)
    ref = pl.read_parquet(batch["parquet"]).sort(*KEY)
    wins = list(follow_recording(path, model, points_table, idle_s=0.2))
    assert [w.window for w in wins] == sorted({w.window for w in wins})  # in order, once each
    got = pl.concat([w.labels for w in wins if w.returns]).sort(*KEY)
    cols = [*KEY, "window", "label", "confidence"]
    assert got.select(cols).equals(ref.select(cols))
    assert all(w.latency_ms >= 0 for w in wins)


def test_cli_follow_prints_a_line_per_window(recording, tmp_path, capsys):
    path, _ = recording
    model_dir = save_pointnet_dir(
        tmp_path / "models" / "tiny", "no_tnet", FakeLoadedModel().scale, POINTS
    )
    rc = P.main([str(path), "--model", str(model_dir), "--follow", "--idle-s", "0.2"])
    assert rc == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.startswith("window ")]
    summary = json.loads(out[out.index("{") :])
    assert len(lines) == summary["windows"] > 0
    assert summary["latency_ms"]["max"] >= summary["latency_ms"]["p50"] >= 0


def test_follow_labels_a_growing_file_before_it_is_finished(tmp_path):
    """A recorder thread appends frames (unchunked MCAP, flushed per frame); the follower
    labels windows while the file is still growing, and all of them by the end."""
    import threading
    import time

    from mcap.writer import Writer
    from mcap_ros2._dynamic import serialize_dynamic

    from pipeline.core.inputs.ingest import points_table
    from pipeline.core.outputs.follow import follow_recording

    frames = make_frames(n_frames=30)
    path = tmp_path / "growing.mcap"
    done = {}
    name = "sensor_msgs/msg/PointCloud2"
    encode = serialize_dynamic(name, POINTCLOUD2_MSGDEF)[name]

    def record():
        with path.open("wb") as fh:
            w = Writer(fh, use_chunking=False)
            w.start(profile="ros2", library="test")
            ch = w.register_channel(TOPIC, "cdr", w.register_schema(name, "ros2msg", b"x"))
            for stamp, pts in frames:
                msg = {
                    "header": {"stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9}},
                    "height": 1,
                    "width": len(pts),
                    "fields": FIELDS,
                    "is_bigendian": False,
                    "point_step": pts.dtype.itemsize,
                    "row_step": pts.dtype.itemsize * len(pts),
                    "data": pts.tobytes(),
                    "is_dense": True,
                }
                w.add_message(ch, log_time=stamp, data=encode(msg), publish_time=stamp)
                fh.flush()
                time.sleep(0.05)  # the radar's 20 Hz
            done["at"] = time.perf_counter()
            w.finish()

    th = threading.Thread(target=record)
    th.start()
    seen = []
    for w in follow_recording(path, FakeLoadedModel(), points_table, idle_s=1.0):
        seen.append((w.window, time.perf_counter()))
    th.join()
    # windows were labelled while the file grew (not all at the end)
    assert sum(t < done["at"] for _, t in seen) >= 2
    windows = [w for w, _ in seen]
    assert windows == sorted(set(windows)) and len(windows) >= 5


def test_cli_warns_when_the_campaign_power_kind_differs_from_the_model(recording, tmp_path, capsys):
    """The model was trained on power in dB (meta.json power_kind); a campaign whose radar
    reports an SNR must say that the power feature means something else."""
    from pipeline.core.base.params import SimulateParams
    from pipeline.core.simulator.simulation import campaign_dict
    from pipeline.core.simulator.site import STRATHAVEN

    path, frames = recording
    model_dir = save_pointnet_dir(
        tmp_path / "models" / "m", "no_tnet", FakeLoadedModel().scale, POINTS
    )
    camp = campaign_dict(SimulateParams(), STRATHAVEN)
    camp["radar"]["topic"] = TOPIC
    camp["radar"]["power_kind"] = "snr_db"
    (tmp_path / "camp").mkdir()
    (tmp_path / "camp" / "campaign.yaml").write_text(yaml.safe_dump(camp))
    out = tmp_path / "o.mcap"
    argv = [str(path), "--model", str(model_dir), "--out", str(out), "--no-progress"]
    assert P.main([*argv, "--campaign", str(tmp_path / "camp")]) == 0
    err = capsys.readouterr().err
    assert "predict: warning:" in err and "'power_db'" in err and "'snr_db'" in err
    assert P.main(argv) == 0  # the contract's default layout: power in dB, no warning
    assert "warning" not in capsys.readouterr().err
