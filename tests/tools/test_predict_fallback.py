"""predict on what a user has.

A bare MCAP with --preset / --fields (no campaign.yaml); the default model's pose-free
fallback (stage train_pose_free: `python -m pipeline.stages.train --pose-free`) for a recording
without a flight log, with one line saying so; the out-of-distribution guard (every model's
input_ranges.json, predict's warnings in stderr, the summary and the MCAP's metadata)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import yaml
from builders import REPO
from builders.models import save_pointnet_dir
from builders.radar_layouts import layout_recording
from builders.windows import write_window_subset
from mcap.reader import make_reader

from pipeline.core.base import paths
from pipeline.core.base.files import write_manifest
from pipeline.core.base.schema import CLASS_NAMES, FEATURES
from pipeline.core.dataset.features import FEATURE_SETS, pose_free
from pipeline.core.learning.input_ranges import check_inputs, input_ranges
from pipeline.tools import predict as P

POINTS = 16


def _mcap_metadata(path: Path) -> dict:
    with path.open("rb") as fh:
        for m in make_reader(fh).iter_metadata():
            if m.name == "radar-hazard-seg/predict":
                return dict(m.metadata)
    raise AssertionError("no predict metadata")


# ---------------------------------------------------------------- a bare MCAP


@pytest.fixture
def umrr(tmp_path) -> Path:
    """A lone MCAP in the smartmicro UMRR driver layout (radial_speed, power, rcs, snr)."""
    path = tmp_path / "bare" / "umrr.mcap"
    path.parent.mkdir()
    layout_recording("smartmicro_umrr", path, n_frames=12)
    return path


def test_a_bare_mcap_with_a_preset_or_fields_needs_no_campaign(umrr, tmp_path, capsys):
    model = save_pointnet_dir(tmp_path / "models/m", "no_tnet", (20.0,) * 5, POINTS)
    base = [str(umrr), "--model", str(model), "--no-progress"]
    assert not (umrr.parent / "campaign.yaml").exists()
    assert P.main([*base, "--out", str(tmp_path / "none.mcap")]) == 2
    err = capsys.readouterr().err
    assert "radial_speed" in err and "smartmicro_umrr" in err  # the fix is named
    out = tmp_path / "preset.mcap"
    assert P.main([*base, "--out", str(out), "--preset", "smartmicro_umrr"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["returns_classified"] == summary["returns_in_file"] > 0
    out2 = tmp_path / "fields.mcap"
    assert P.main([*base, "--out", str(out2), "--fields", "doppler=radial_speed"]) == 0
    capsys.readouterr()
    a, b = (pl.read_parquet(p.with_suffix(".parquet")) for p in (out, out2))
    assert a.equals(b)
    assert P.main([*base, "--out", str(out2), "--preset", "no_such_radar"]) == 2
    assert "--preset/--fields/--power-kind" in capsys.readouterr().err
    assert P.main([*base, "--out", str(out2), "--fields", "doppler"]) == 2
    assert "doppler=v,power=RCS" in capsys.readouterr().err


# ---------------------------------------------------------------- the pose-free fallback


def _train(root: Path, tmp_path: Path, pose_free_flag: bool) -> None:
    from pipeline.stages import train as T

    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["train"].update(
        model="no_tnet",
        features="paper+height+revisits",
        max_epochs=1,
        batch_size=16,
        threads=1,
        compile=False,
        precision="fp32",
    )
    p = tmp_path / "params.yaml"
    p.write_text(yaml.safe_dump(params, sort_keys=False))
    T.main(["--params", str(p), "--out-root", str(root), *(["--pose-free"] * pose_free_flag)])


@pytest.fixture(scope="module")
def trained(tiny_windows, tiny_run, tmp_path_factory):
    """The default model's features and its pose-free twin, trained on a few tiny windows."""
    tmp = tmp_path_factory.mktemp("fallback")
    root = tmp / "root"
    write_window_subset(root, tiny_windows, 64, 16)
    _train(root, tmp, False)
    _train(root, tmp, True)
    return root, tiny_run.campaign


def test_train_pose_free_writes_the_fallback_and_each_model_says_what_it_needs(trained):
    root, _ = trained
    meta = json.loads((root / paths.POINTNET_DIR / "meta.json").read_text())
    free = json.loads((root / paths.POINTNET_POSE_FREE_DIR / "meta.json").read_text())
    want = list(FEATURE_SETS["paper+height+revisits"])
    assert meta["features"] == want and meta["name"] == "pointnet"
    assert meta["needs"] == {
        "inputs": want,
        "pose_inputs": ["height", "revisits"],
        "flight_log": "host",
        "campaign": True,
    }
    assert meta["fallback"] == "pointnet_pose_free"
    assert free["features"] == list(pose_free(want)) == list(FEATURES)
    assert free["name"] == "pointnet_pose_free" and free["kind"] == meta["kind"]
    assert free["needs"]["flight_log"] is None and "fallback" not in free
    assert (root / paths.TRAIN_POSE_FREE_METRICS).is_file()
    assert (root / paths.TRAIN_POSE_FREE_LOG).is_file()
    for d, feats in ((paths.POINTNET_DIR, want), (paths.POINTNET_POSE_FREE_DIR, FEATURES)):
        ranges = json.loads((root / d / paths.INPUT_RANGES_FILE).read_text())
        assert ranges["features"] == list(feats) and ranges["returns"] == 64 * 256
        assert set(ranges["per_feature"]) == set(feats)
        assert set(ranges["per_class"]) == set(CLASS_NAMES)
        ground = ranges["per_class"]["ground"]
        assert ground["returns"] > 0 and ground["power"]["min"] <= ground["power"]["max"]
        q = ranges["per_feature"]["power"]
        assert q == sorted(q)


def test_a_recording_without_a_flight_log_falls_back_with_one_line(trained, tmp_path, capsys):
    root, campaign = trained
    rec = sorted((campaign / "radar").glob("*.mcap"))[0]
    bare = tmp_path / "bare"
    bare.mkdir()
    shutil.copyfile(rec, bare / rec.name)  # a lone MCAP: no campaign, no flight log
    out = tmp_path / "o.mcap"
    model = root / paths.POINTNET_DIR
    args = [str(bare / rec.name), "--model", str(model), "--out", str(out), "--no-progress"]
    assert P.main(args) == 0
    cap = capsys.readouterr()
    summary = json.loads(cap.out)
    lines = [x for x in cap.err.splitlines() if "labelling with" in x]
    assert len(lines) == 1
    assert "pointnet needs the host's flight log for its inputs ['height', 'revisits']" in lines[0]
    assert str(root / paths.POINTNET_POSE_FREE_DIR) in lines[0]
    assert summary["model"] == "pointnet_pose_free"
    assert summary["fallback_from"]["model"] == "pointnet"
    assert summary["model_features"] == list(FEATURES)
    meta = _mcap_metadata(out)
    assert json.loads(meta["fallback_from"])["pose_inputs"] == ["height", "revisits"]
    # with the campaign (its host log covers the recording): the model itself, no fallback
    assert P.main([*args, "--campaign", str(campaign)]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["model"] == "pointnet" and "labelling with" not in cap.err
    # --follow reads no flight log: the fallback too
    follow = [str(bare / rec.name), "--model", str(model), "--follow", "--idle-s", "0.1"]
    assert P.main(follow) == 0
    cap = capsys.readouterr()
    assert "labelling with" in cap.err and '"windows"' in cap.out
    # no fallback model: the refusal names what the model needs and the missing fallback
    moved = tmp_path / "elsewhere"
    shutil.move(root / paths.POINTNET_POSE_FREE_DIR, moved)
    try:
        assert P.main(args) == 2
        err = capsys.readouterr().err
        assert "--campaign" in err and "pointnet_pose_free is missing" in err
        assert P.main([*args, "--fallback-model", str(moved)]) == 0
        assert json.loads(capsys.readouterr().out)["model"] == "pointnet_pose_free"
    finally:
        shutil.move(moved, root / paths.POINTNET_POSE_FREE_DIR)


# ---------------------------------------------------------------- the guard


def test_check_inputs_names_the_feature_and_the_likely_cause():
    g = np.random.default_rng(0)
    n, p = 200, 32
    x = np.stack(
        [
            g.uniform(1, 60, (n, p)),
            g.uniform(-20, 20, (n, p)),
            g.uniform(-5, 5, (n, p)),
            g.uniform(-26, -12, (n, p)),
            g.normal(0, 2, (n, p)),
        ],
        -1,
    ).astype(np.float32)
    y = (g.random((n, p)) < 0.1).astype(np.int64)  # m300 one return in ten
    scale = (50.0, 50.0, 10.0, 30.0, 20.0)
    ranges = input_ranges(x / np.asarray(scale, np.float32), y, FEATURES, scale, CLASS_NAMES)
    assert ranges["per_class"]["airplane"] is None  # absent from the training data
    flat = x.reshape(-1, 5).astype(np.float64)
    assert check_inputs(flat, FEATURES, ranges, y.reshape(-1), CLASS_NAMES) == []
    # another radar: power 45-75 dB against -26..-12 in training
    other = flat.copy()
    other[:, 3] = g.uniform(45, 75, other.shape[0])
    (w,) = check_inputs(other, FEATURES, ranges, None, CLASS_NAMES, ("power_db", "snr_db"))
    assert w["feature"] == "power" and w["outside"] == 1.0
    assert "another radar, or another power_kind" in w["message"]
    assert "trained on power_kind power_db, this is snr_db" in w["message"]
    # in range overall, but the returns predicted m300 have the ground's Doppler spread
    wide = flat.copy()
    pred = np.zeros(wide.shape[0], np.int64)
    pred[:200] = 1
    wide[:200, 4] = g.uniform(-30, 30, 200)
    found = check_inputs(wide, FEATURES, ranges, pred, CLASS_NAMES)
    (w,) = [f for f in found if f["class"] == "m300"]
    assert w["feature"] == "doppler" and "200 returns predicted m300" in w["message"]


def test_predict_warns_and_records_inputs_outside_the_training_ranges(
    umrr, tmp_path, capsys, monkeypatch
):
    monkeypatch.setenv("RADAR_PROGRESS_S", "0")  # a progress line at every step
    model = save_pointnet_dir(tmp_path / "models/m", "no_tnet", (20.0,) * 5, POINTS)
    points = P.read_recording(umrr, radar=P.radar_mapping(None, "smartmicro_umrr")).points
    x = points.select(FEATURES).to_numpy()
    scale = np.asarray((20.0,) * 5)
    # ranges as if trained on this recording: in distribution
    ranges = input_ranges(
        x[None] / scale, np.zeros((1, x.shape[0]), int), FEATURES, scale, CLASS_NAMES
    )
    (model / paths.INPUT_RANGES_FILE).write_text(json.dumps(ranges))
    write_manifest(model, "train")  # as train leaves it
    out = tmp_path / "o.mcap"
    base = [str(umrr), "--model", str(model), "--out", str(out), "--preset", "smartmicro_umrr"]
    assert P.main(base) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out)["input_warnings"] == [] and "warning" not in cap.err
    # trained on a power 1000 dB lower: the recording's power is outside
    ranges["per_feature"]["power"] = [v - 1000.0 for v in ranges["per_feature"]["power"]]
    (model / paths.INPUT_RANGES_FILE).write_text(json.dumps(ranges))
    write_manifest(model, "train")  # as train leaves it
    assert P.main(base) == 0
    cap = capsys.readouterr()
    summary = json.loads(cap.out)
    (w,) = summary["input_warnings"]
    assert w.startswith("input 'power': 100% of the recording's returns lie outside")
    assert f"predict: warning: {w}" in cap.err
    assert json.loads(_mcap_metadata(out)["input_warnings"]) == [w]
    # progress: a line after reading with the elapsed time, lines with the ETA while it
    # writes, one when written
    assert "predict: read umrr:" in cap.err and "predict: wrote" in cap.err
    assert any(x.startswith("write o.mcap: 1/") and ", ETA " in x for x in cap.err.splitlines())


def test_bare_recordings_in_every_real_driver_layout(realdata, tmp_path, capsys):
    """A lone MCAP in each layout of ../shared/realdata/radar_layouts.json (the drivers'
    own field names and offsets) is labelled with --preset and no campaign.yaml; the power
    kind of the preset reaches the guard (a model trained on power in dB warns on the others)."""
    from builders.radar_layouts import NP, POWER_KIND, PRESET_OF

    from pipeline.core.inputs.radar_mcap import pointcloud2_from_layout, write_pointcloud2_mcap

    layouts = json.loads((realdata / "radar_layouts.json").read_text())
    model = save_pointnet_dir(tmp_path / "models/m", "no_tnet", (20.0,) * 5, POINTS)
    g = np.random.default_rng(1)
    for key, preset in PRESET_OF.items():
        lay = layouts[key]
        fields = [(f["name"], f["offset"], f["datatype"]) for f in lay["fields"]]
        msgs = []
        for i in range(8):
            n = int(g.integers(1, 9))
            vals = {}
            for name, _, dt in fields:
                if dt in NP:
                    info = np.iinfo(NP[dt])
                    vals[name] = g.integers(max(info.min, -100), min(info.max, 100), n)
                    vals[name] = vals[name].astype(NP[dt])
                else:
                    vals[name] = (g.normal(size=n) * 30).astype(np.float32 if dt == 7 else float)
            msgs.append(
                pointcloud2_from_layout(
                    1_781_431_200_000_000_000 + i * 50_000_000, fields, lay["point_step"], vals
                )
            )
        rec = tmp_path / key / f"{key}.mcap"
        rec.parent.mkdir()
        write_pointcloud2_mcap(rec, msgs)
        out = tmp_path / f"{key}.labels.mcap"
        argv = [str(rec), "--model", str(model), "--out", str(out), "--no-progress"]
        assert P.main([*argv, "--preset", preset]) == 0, (key, capsys.readouterr().err)
        cap = capsys.readouterr()
        summary = json.loads(cap.out)
        assert summary["returns_classified"] == summary["returns_in_file"] > 0, key
        other_kind = POWER_KIND[preset] != "power_db"
        assert ("power_kind" in cap.err) == other_kind, (key, cap.err)
