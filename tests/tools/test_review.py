"""pipeline.tools.review: the Foxglove review MCAP read back with the mcap reader + mcap_ros2."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from builders.models import save_pointnet_dir
from builders.recordings import read_decoded
from builders.tiny import TINY_REC

from pipeline.core.base.schema import CLASS_IDS, CLASS_NAMES, class_rgb
from pipeline.core.outputs import foxglove as fx
from pipeline.core.outputs import review as CR
from pipeline.tools import review as R


def fake_predictions(run) -> pl.DataFrame:
    """Predictions = the final labels with every 7th return flipped, and low confidence on
    every 11th: a known set of disagreements."""
    lab = pl.read_parquet(run.root / "processed/labeled/points" / f"{TINY_REC}.parquet").sort(
        "recording", "stamp_ns", "point"
    )
    i = np.arange(lab.height)
    label = lab["label"].to_numpy().astype(np.int8)
    pred = np.where(i % 7 == 0, (label + 1) % len(CLASS_NAMES), label).astype(np.int8)
    conf = np.where(i % 11 == 0, 0.3, 0.9).astype(np.float32)
    return lab.select("recording", "stamp_ns", "point").with_columns(
        pl.Series("label", pred), pl.Series("confidence", conf)
    )


def cloud(msg) -> dict[str, np.ndarray]:
    types = {2: "u1", 4: "u2", 6: "u4", 7: "f4"}
    dtype = np.dtype(
        {
            "names": [f.name for f in msg.fields],
            "formats": ["<" + types[f.datatype] for f in msg.fields],
            "offsets": [f.offset for f in msg.fields],
            "itemsize": msg.point_step,
        }
    )
    arr = np.frombuffer(bytes(msg.data), dtype=dtype)
    return {n: arr[n] for n in dtype.names}


def quat_matrix(q) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()


@pytest.fixture(scope="module")
def written(tiny_run, tmp_path_factory):
    out_dir = tmp_path_factory.mktemp("review")
    pred = fake_predictions(tiny_run)
    pred_file = out_dir / "pred.parquet"
    pred.write_parquet(pred_file)
    out = out_dir / f"{TINY_REC}.review.mcap"
    summary = R.run(
        tiny_run.campaign / "radar" / f"{TINY_REC}.mcap",
        out,
        tiny_run.campaign,
        tiny_run.root,
        predictions=pred_file,
        queue_dir=out_dir / "queue",
    )
    return out, summary, pred


def test_round_trip_tf_colours_counts(tiny_run, written):
    out, summary, pred = written
    header, info, msgs = read_decoded(out)
    assert header.profile == "ros2"
    assert all(s.encoding == "ros2msg" for s in info.schemas.values())
    for ch in info.channels.values():
        assert ch.message_encoding == "cdr"
        assert "offered_qos_profiles" in ch.metadata, ch.topic
        assert "reliability: 1" in ch.metadata["offered_qos_profiles"]
    topics = {ch.topic: info.schemas[ch.schema_id].name for ch in info.channels.values()}
    assert topics["/tf"] == topics["/tf_static"] == "tf2_msgs/msg/TFMessage"
    assert topics["/gps/host"] == "foxglove_msgs/msg/LocationFix"
    assert topics["/pose/m300"] == "geometry_msgs/msg/PoseStamped"
    assert topics["/review/regions"] == "foxglove_msgs/msg/SceneUpdate"
    for t in ("/radar/points", "/review/labels", "/review/predictions", "/review/truth"):
        assert topics[t] == "sensor_msgs/msg/PointCloud2"

    lab = pl.read_parquet(tiny_run.root / "processed/labeled/points" / f"{TINY_REC}.parquet").sort(
        "stamp_ns", "point"
    )
    frames = lab["stamp_ns"].unique(maintain_order=True)
    assert len(msgs["/review/labels"]) == len(frames) == summary["frames"]
    assert summary["frames_in_file"] >= summary["frames"]  # empty frames carry no returns

    # TF tree map -> body -> radar resolves; it puts each return where sync put it.
    ((_, static),) = msgs["/tf_static"]
    (st,) = static.transforms
    assert (st.header.frame_id, st.child_frame_id) == ("body", "radar")
    r_body_radar = quat_matrix(st.transform.rotation)
    tf_at = {}
    for t, m in msgs["/tf"]:
        (tr,) = m.transforms
        assert (tr.header.frame_id, tr.child_frame_id) == ("map", "body")
        tf_at[t] = tr.transform
    enu = lab.select("e", "n", "u").to_numpy()
    offsets = np.r_[0, np.cumsum(lab.group_by("stamp_ns", maintain_order=True).len()["len"])]
    worst = 0.0
    for k, (t, m) in enumerate(msgs["/review/labels"]):
        assert m.header.frame_id == "radar"
        tr = tf_at[t]
        rot = quat_matrix(tr.rotation) @ r_body_radar
        origin = np.array([tr.translation.x, tr.translation.y, tr.translation.z])
        c = cloud(m)
        p = np.stack([c["x"], c["y"], c["z"]], 1).astype(np.float64) @ rot.T + origin
        worst = max(worst, float(np.abs(p - enu[offsets[k] : offsets[k + 1]]).max()))
    assert worst < 1e-3

    # Colours fixed per class in every frame, on every class topic; counts equal the labels.
    for topic in ("/review/labels", "/review/predictions", "/review/truth"):
        counts = np.zeros(len(CLASS_NAMES), np.int64)
        for _, m in msgs[topic]:
            c = cloud(m)
            rgb = fx.unpack_rgb(c["rgb"])
            expect = np.array([class_rgb(n) for n in CLASS_NAMES], np.uint8)[c["label"]]
            assert (rgb == expect).all(), topic
            counts += np.bincount(c["label"], minlength=len(CLASS_NAMES))
        if topic == "/review/labels":
            want = np.bincount(lab["label"].to_numpy(), minlength=len(CLASS_NAMES))
        elif topic == "/review/predictions":
            want = np.bincount(pred["label"].to_numpy(), minlength=len(CLASS_NAMES))
        else:
            truth = pl.read_parquet(tiny_run.campaign / "truth" / f"{TINY_REC}.parquet")
            want = np.bincount(
                truth.join(lab, on=["stamp_ns", "point"])["label"]
                .replace_strict(CLASS_IDS)
                .to_numpy(),
                minlength=len(CLASS_NAMES),
            )
        assert counts.tolist() == want.tolist(), topic

    # Disagreements: the flipped and the low-confidence returns, nothing else.
    i = np.arange(lab.height)
    n_dis = sum(len(cloud(m)["x"]) for _, m in msgs["/review/disagreement"])
    assert n_dis == int(((i % 7 == 0) | (i % 11 == 0)).sum()) == summary["disagreements"]

    # GPS tracks, poses, regions, rates.
    assert len(msgs["/gps/host"]) == len(msgs["/pose/host"]) > 100
    fix = msgs["/gps/host"][0][1]
    assert abs(fix.latitude - 55.68) < 0.01 and fix.frame_id == "host"
    ((_, regions),) = msgs["/review/regions"]
    assert regions.entities and regions.entities[0].lines[0].type == 1  # LINE_LOOP
    assert json.loads(msgs["/review/regions_geojson"][0][1].geojson)["features"]
    total = sum(sum(getattr(m, c) for c in CLASS_NAMES) for _, m in msgs["/review/rates/labels"])
    assert total == lab.height


def test_layout(written):
    out, summary, _ = written
    lay = json.loads(out.with_suffix(".layout.json").read_text())
    assert Path(summary["layout"]) == out.with_suffix(".layout.json")
    cfg = lay["configById"]
    three_d = cfg["3D!review"]
    assert three_d["followTf"] == "body"
    for t in ("/review/labels", "/review/predictions", "/review/truth", "/review/disagreement"):
        s = three_d["topics"][t]
        assert (s["colorMode"], s["colorField"], s["decayTime"]) == ("rgb", "rgb", 1.0)
        assert s["pointSize"] >= 4
    assert three_d["topics"]["/review/labels"]["visible"]
    assert "/gps/host" in cfg["map!review"]["topicConfig"]
    paths = [p["value"] for p in cfg["Plot!review"]["paths"]]
    assert "/review/rates/labels.mini" in paths
    assert set(lay["layout"].keys()) >= {"first", "second", "direction"}


def test_review_queue_files(written):
    out, summary, _ = written
    md, csv = (Path(p) for p in summary["queue"])
    q = pl.read_csv(csv)
    assert q.height == summary["queue_intervals"] > 0
    assert q["score"].to_list() == sorted(q["score"].to_list(), reverse=True)
    assert q["rank"].to_list() == list(range(1, q.height + 1))
    assert {"label_vs_model", "gps_vs_model", "low_confidence", "label_vs_truth"} <= set(q.columns)
    assert q["score"][0] == q["label_vs_model"][0] + q["gps_vs_model"][0] + q["low_confidence"][0]
    assert "label/model" in q["classes"][0]
    assert md.read_text().startswith(f"# Review queue: {TINY_REC}")


def test_review_queue_ranks_intervals():
    t = (np.arange(40) * 100_000_000).astype(np.int64)  # 4 s, 10 returns per second
    label = np.zeros(40, np.int8)
    pred = label.copy()
    pred[25:30] = CLASS_IDS["mini"]  # 5 disagreements in [2, 3) s
    pred[5] = CLASS_IDS["m300"]  # 1 in [0, 1) s, also GPS-class
    conf = np.full(40, 0.9, np.float32)
    conf[35] = 0.1
    gps = np.full(40, -1, np.int8)
    r = {"label": label, "pred": pred, "conf": conf, "truth": None, "gps": gps}
    r["reason"] = np.where(pred != label, 1, 0).astype(np.uint8) | np.where(conf < 0.6, 2, 0)
    q = CR.review_queue(t, r, 1.0, gps_classes=(CLASS_IDS["m300"],))
    assert q["t_start_s"].to_list() == [2.0, 0.0, 3.0]
    assert q["label_vs_model"].to_list() == [5, 1, 0]
    assert q["gps_vs_model"].to_list() == [0, 1, 0]
    assert q["low_confidence"].to_list() == [0, 0, 1]
    assert q["classes"][0] == "label/model ground->mini 5"


def test_same_inputs_same_bytes(tiny_run, written, tmp_path):
    out, _, _ = written
    again = tmp_path / "again.mcap"
    R.run(
        tiny_run.campaign / "radar" / f"{TINY_REC}.mcap",
        again,
        tiny_run.campaign,
        tiny_run.root,
        predictions=out.parent / "pred.parquet",
        queue_dir=tmp_path / "queue",
    )
    assert again.read_bytes() == out.read_bytes()
    assert (
        again.with_suffix(".layout.json").read_text() == out.with_suffix(".layout.json").read_text()
    )


def test_cli_with_a_model_and_clear_errors(tiny_run, tmp_path, capsys):
    from pipeline.core.base.schema import FEATURES

    model = save_pointnet_dir(tmp_path / "models" / "m", "no_tnet", [20, 20, 10, 40, 5], 64)
    meta = json.loads((model / "meta.json").read_text())
    assert meta["features"] == list(FEATURES)
    out = tmp_path / "cli.mcap"
    args = [str(tiny_run.campaign / "radar" / "tiny02_circuit.mcap"), "--out", str(out)]
    common = ["--campaign", str(tiny_run.campaign), "--root", str(tiny_run.root)]
    rc = R.main([*args, *common, "--model", str(model), "--queue-dir", str(tmp_path / "q")])
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    assert s["messages"]["/review/predictions"] == s["frames"]
    assert s["messages"]["/review/rates/predictions"] > 0
    # --model classifies exactly as pipeline.tools.predict does: same labels as its Parquet.
    import pipeline.tools.predict as P

    pq = tmp_path / "pred.parquet"
    assert (
        P.main(
            [
                args[0],
                "--model",
                str(model),
                "--out",
                str(tmp_path / "p.mcap"),
                "--parquet",
                str(pq),
                "--no-progress",
            ]
        )
        == 0
    )
    capsys.readouterr()
    via_parquet = tmp_path / "via_parquet.mcap"
    rc = R.main(
        [
            args[0],
            "--out",
            str(via_parquet),
            *common,
            "--predictions",
            str(pq),
            "--queue-dir",
            str(tmp_path / "q2"),
        ]
    )
    assert rc == 0
    capsys.readouterr()
    a = [bytes(m.data) for _, m in read_decoded(out)[2]["/review/predictions"]]
    b = [bytes(m.data) for _, m in read_decoded(via_parquet)[2]["/review/predictions"]]
    assert a == b
    # No pipeline outputs under --root: one line naming the missing table.
    rc = R.main([*args, "--campaign", str(tiny_run.campaign), "--root", str(tmp_path / "none")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "processed/labeled/points/tiny02_circuit.parquet: missing" in err
    bad = tmp_path / "tiny02_circuit.mcap"
    bad.write_bytes(b"not an mcap")
    rc = R.main([str(bad), "--out", str(out), *common])
    assert rc == 2 and f"{bad}: not a readable MCAP" in capsys.readouterr().err
    rc = R.main([*args, *common, "--model", str(tmp_path)])
    assert rc == 2 and "not a model directory" in capsys.readouterr().err
