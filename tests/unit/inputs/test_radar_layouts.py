"""Every real radar driver's PointCloud2 layout goes through ingest.

The layouts are those of ../shared/realdata/radar_layouts.json (copied verbatim into
tests/fixtures/realdata/ so that a clone without the samples still runs these tests). Each
recording is built with exactly that layout (names, offsets, datatypes, point_step), its bytes
written with the mcap writer, and ingested twice: with the driver's preset and with an
explicit `fields` mapping. Every return's x, y, z, Doppler and power must come out right.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml
from builders import REPO, repo_files
from builders.campaign import CAMPAIGN, T0, TOPIC, write_campaign
from builders.radar_layouts import LAYOUTS, NP, POWER_KIND, PRESET_OF, layout_recording
from builders.tools import run_ingest_stage

from pipeline.core.base.files import read_table
from pipeline.core.inputs.campaign import CampaignError
from pipeline.core.inputs.ingest import run_ingest
from pipeline.core.inputs.radar_layouts import PRESETS
from pipeline.core.inputs.radar_mcap import (
    RadarFileError,
    pointcloud2_from_layout,
    read_radar_mcap,
    write_pointcloud2_mcap,
)
from pipeline.core.inputs.recordings import write_recording_stages


def _campaign(tmp_path, key, radar_extra):
    camp = write_campaign(tmp_path, radar={})
    frames = layout_recording(key, camp / "radar/rec.mcap")
    cfg = json.loads(json.dumps(CAMPAIGN))
    cfg["radar"].update(radar_extra)
    (camp / "campaign.yaml").write_text(yaml.safe_dump(cfg))
    return camp, frames


def _check(out_root, frames, mapping, sign=1):
    pts = read_table(out_root / "processed/ingest/points").sort("stamp_ns", "point")
    for contract, name in mapping.items():
        want = np.concatenate([v[name] for _, v in frames]).astype(np.float32)
        if contract == "doppler":
            want = want * sign
        assert np.array_equal(pts[contract].to_numpy(), want), contract
    assert pts["stamp_ns"].to_list() == [s for s, v in frames for _ in range(len(v["x"]))]


def test_fixture_is_the_real_layout_file(realdata):
    assert json.loads((realdata / "radar_layouts.json").read_text()) == LAYOUTS


@pytest.mark.parametrize("key", sorted(PRESET_OF))
def test_driver_layout_with_its_preset(tmp_path, key):
    preset = PRESET_OF[key]
    camp, frames = _campaign(tmp_path, key, {"preset": preset})
    report = run_ingest(camp, tmp_path / "out")
    _check(tmp_path / "out", frames, PRESETS[preset].fields)
    rec = report["recordings"]["rec"]
    assert rec["mapping"]["preset"] == preset
    assert rec["mapping"]["fields"] == PRESETS[preset].fields
    assert rec["mapping"]["power_kind"] == report["power_kind"] == POWER_KIND[preset]
    assert rec["layouts_found"][0]["point_step"] == LAYOUTS[key]["point_step"]
    assert len(rec["layouts_found"][0]["fields"]) == len(LAYOUTS[key]["fields"])


@pytest.mark.parametrize("key", sorted(PRESET_OF))
def test_driver_layout_with_an_explicit_fields_mapping(tmp_path, key):
    mapping = dict(PRESETS[PRESET_OF[key]].fields)
    explicit = {k: v for k, v in mapping.items() if k in ("doppler", "power")}
    camp, frames = _campaign(
        tmp_path, key, {"fields": explicit, "power_kind": "snr_db", "doppler_sign": -1}
    )
    report = run_ingest(camp, tmp_path / "out")
    _check(tmp_path / "out", frames, mapping, sign=-1)
    assert report["recordings"]["rec"]["mapping"]["fields"] == mapping
    assert report["power_kind"] == "snr_db"


def test_ars548_int8_rcs_is_read_as_float32(tmp_path):
    frames = layout_recording("continental_ars548_upo", tmp_path / "r.mcap")
    cfg = yaml.safe_load(yaml.safe_dump(CAMPAIGN["radar"]))
    from pipeline.core.inputs.campaign import Radar

    rec = read_radar_mcap(tmp_path / "r.mcap", TOPIC, Radar(**cfg, preset="continental_ars548"))
    want = np.concatenate([v["RCS"] for _, v in frames])
    assert want.dtype == np.int8 and (want < 0).any()
    assert rec.columns["power"].dtype == np.float32
    assert np.array_equal(rec.columns["power"], want.astype(np.float32))
    assert "RCS:INT8@20" in rec.layouts_found[0]["fields"]


def test_every_pointfield_datatype_is_cast_to_float32(tmp_path):
    rng = np.random.default_rng(1)
    for dt in range(1, 9):
        fields = [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("doppler", 12, 7), ("power", 16, dt)]
        vals = {n: (rng.normal(size=5) * 10).astype(np.float32) for n in ("x", "y", "z", "doppler")}
        vals["power"] = np.arange(5).astype(NP.get(dt, np.float32 if dt == 7 else np.float64)) + 1
        write_pointcloud2_mcap(
            tmp_path / f"{dt}.mcap", [pointcloud2_from_layout(T0, fields, 24, vals)]
        )
        rec = read_radar_mcap(tmp_path / f"{dt}.mcap", TOPIC)
        assert np.array_equal(rec.columns["power"], vals["power"].astype(np.float32)), dt


def test_official_ti_layout_refused_saying_why(tmp_path):
    camp, _ = _campaign(tmp_path, "ti_mmwave_official_xyzi", {})
    with pytest.raises(RadarFileError, match=r"rec\.mcap.*carries no radial velocity.*intensity"):
        run_ingest(camp, tmp_path / "out")
    with pytest.raises(
        RadarFileError, match=r"tells a flying drone or airplane from ground clutter"
    ):
        run_ingest(camp, tmp_path / "out")


@pytest.mark.parametrize("key", ["continental_ars548_upo", "provizio", "smartmicro_umrr"])
def test_missing_field_error_suggests_the_fitting_preset(tmp_path, key):
    layout_recording(key, tmp_path / "r.mcap")
    with pytest.raises(RadarFileError) as err:
        read_radar_mcap(tmp_path / "r.mcap", TOPIC)
    msg = str(err.value)
    assert "fields present" in msg and f"radar.preset: {PRESET_OF[key]}" in msg
    for f in LAYOUTS[key]["fields"]:
        assert f["name"] in msg


def test_missing_field_without_preset_suggests_a_fields_mapping(tmp_path):
    fields = [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("vel_r", 12, 7), ("snr", 16, 7)]
    vals = {n: np.ones(3, np.float32) for n, _, _ in fields}
    write_pointcloud2_mcap(tmp_path / "r.mcap", [pointcloud2_from_layout(T0, fields, 20, vals)])
    with pytest.raises(RadarFileError, match=r"radar\.fields: \{doppler: vel_r, power: snr\}"):
        read_radar_mcap(tmp_path / "r.mcap", TOPIC)


def test_preset_that_does_not_fit_names_the_fields(tmp_path):
    camp, _ = _campaign(tmp_path, "smartmicro_umrr", {"preset": "provizio"})
    with pytest.raises(
        RadarFileError, match=r"no field 'doppler', 'power'.*radial_speed.*preset: smartmicro_umrr"
    ):
        run_ingest(camp, tmp_path / "out")


def test_count_above_one_is_refused(tmp_path):
    msg = pointcloud2_from_layout(
        T0,
        [("x", 0, 7), ("y", 4, 7), ("z", 8, 7), ("doppler", 12, 7), ("power", 16, 7)],
        20,
        {n: np.ones(2, np.float32) for n in ("x", "y", "z", "doppler", "power")},
    )
    msg["fields"][4]["count"] = 2
    write_pointcloud2_mcap(tmp_path / "r.mcap", [msg])
    with pytest.raises(RadarFileError, match=r"r\.mcap: field 'power'.*count 2.*count 1"):
        read_radar_mcap(tmp_path / "r.mcap", TOPIC)


@pytest.mark.parametrize(
    ("bad", "why"),
    [
        ({"preset": "velodyne"}, r"preset 'velodyne' is not a known driver layout.*oculii_eagle"),
        ({"fields": {"velocity": "v"}}, r"\['velocity'\] are not contract fields"),
        ({"power_kind": "dbm"}, r"radar.power_kind"),
        ({"doppler_sign": 2}, r"radar.doppler_sign"),
        ({"stamp": "receive"}, r"radar.stamp"),
    ],
)
def test_bad_radar_mapping_keys(tmp_path, bad, why):
    camp, _ = _campaign(tmp_path, "oculii_eagle_pcl", bad)
    with pytest.raises(CampaignError, match=why):
        run_ingest(camp, tmp_path / "out")


# ---------------------------------------------------------------- timestamps


def _stamped(tmp_path, stamps, log_times):
    names = ("x", "y", "z", "doppler", "power")
    fields = [(n, 4 * i, 7) for i, n in enumerate(names)]
    from mcap_ros2.writer import Writer

    from pipeline.core.inputs.radar_mcap import POINTCLOUD2, POINTCLOUD2_MSGDEF

    with open(tmp_path / "r.mcap", "wb") as fh:
        w = Writer(fh)
        schema = w.register_msgdef(POINTCLOUD2, POINTCLOUD2_MSGDEF)
        for s, lt in zip(stamps, log_times):
            m = pointcloud2_from_layout(s, fields, 20, {n: np.ones(2, np.float32) for n in names})
            w.write_message(TOPIC, schema, m, log_time=lt, publish_time=lt)
        w.finish()
    return tmp_path / "r.mcap"


@pytest.mark.parametrize(
    ("stamp", "why"),
    [
        (0, r"header\.stamp is 0"),
        (1_000_000_000_000_000_000, r"header\.stamp is before 2010"),  # 2001
        (
            T0 + 50_000_000 + 6 * 10**9,
            r"header\.stamp is \+6\.000 s from the MCAP log_time.*max_stamp_skew_s = 5",
        ),
    ],
)
def test_bad_stamps_name_recording_frame_and_both_times(tmp_path, stamp, why):
    logs = [T0, T0 + 50_000_000, T0 + 100_000_000]
    path = _stamped(tmp_path, [T0, stamp, T0 + 100_000_000], logs)
    with pytest.raises(RadarFileError, match=rf"recording 'r' frame 1: {why}") as err:
        read_radar_mcap(path, TOPIC)
    assert f"log_time {T0 + 50_000_000} (2026-06-14T10:00:00.050000000Z)" in str(err.value)
    assert f"header.stamp {stamp}" in str(err.value)
    assert "radar.stamp: log_time" in str(err.value)


def test_stamp_log_time_uses_the_recorder_time(tmp_path):
    from pipeline.core.inputs.campaign import Radar

    logs = [T0, T0 + 50_000_000, T0 + 100_000_000]
    path = _stamped(tmp_path, [0, 0, 0], logs)
    rec = read_radar_mcap(path, TOPIC, Radar(topic=TOPIC, stamp="log_time"))
    assert rec.stamp_ns.tolist() == logs and rec.mapping["stamp"] == "log_time"


def test_stamp_skew_within_limit_is_kept_and_limit_is_a_param(tmp_path):
    path = _stamped(tmp_path, [T0 + 4 * 10**9], [T0])
    assert read_radar_mcap(path, TOPIC).stamp_ns.tolist() == [T0 + 4 * 10**9]
    with pytest.raises(RadarFileError, match="max_stamp_skew_s = 1"):
        read_radar_mcap(path, TOPIC, max_stamp_skew_s=1.0)


# ---------------------------------------------------------------- through the CLI and DVC


def _env():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    env["PATH"] = str(os.path.dirname(sys.executable)) + os.pathsep + env.get("PATH", "")
    env["DVC_NO_ANALYTICS"] = "1"
    return env


def test_ingest_command_line_on_an_ars548_campaign(tmp_path):
    camp, frames = _campaign(tmp_path, "continental_ars548_upo", {"preset": "continental_ars548"})
    proc = run_ingest_stage(camp, tmp_path / "o")
    assert proc.returncode == 0, proc.stderr
    assert "power_kind rcs_dbsm" in proc.stdout
    _check(tmp_path / "o", frames, PRESETS["continental_ars548"].fields)


def test_dvc_repro_ingest_on_a_smartmicro_campaign(tmp_path):
    """`dvc repro ingest_report` in a temporary copy of the repository (git-tracked files only)."""
    pytest.importorskip("dvc")
    repo = tmp_path / "repo"
    for f in repo_files():
        if f.startswith(
            ("pipeline/", "dvc.yaml", "raw/dvc.yaml", "params.yaml", "pyproject", "recordings/")
        ):
            (repo / f).parent.mkdir(parents=True, exist_ok=True)
            (repo / f).write_bytes((REPO / f).read_bytes())
    camp, frames = _campaign(repo, "smartmicro_umrr", {"preset": "smartmicro_umrr"})
    params = yaml.safe_load((repo / "params.yaml").read_text())
    params["data"]["campaign"] = "camp"
    params["data"]["recordings"] = ["rec"]  # what `radar-hazard recordings --write` sets
    # and these, for a campaign the simulator did not write
    params["generalise"]["seeds"], params["generalise"]["sites"] = [], []  # no YAML alias
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    write_recording_stages(repo, ["rec"], "camp")  # and recordings/rec/dvc.yaml (the paper's go)
    env = _env()
    env["PYTHONPATH"] = str(repo)
    for cmd in (["git", "init", "-q"], [sys.executable, "-m", "dvc", "init", "-q"]):
        subprocess.run(cmd, cwd=repo, check=True, env=env, capture_output=True)
    proc = subprocess.run(
        [sys.executable, "-m", "dvc", "repro", "ingest_report"],  # rec's ingest, then the report
        cwd=repo,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    _check(repo, frames, PRESETS["smartmicro_umrr"].fields)
    report = json.loads((repo / "reports/data/ingest.json").read_text())
    assert report["recordings"]["rec"]["mapping"]["preset"] == "smartmicro_umrr"
