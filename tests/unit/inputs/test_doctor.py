"""The campaign doctor, its scaffold, and the same checks at the start of ingest."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import yaml
from builders.campaign import CAMPAIGN, T0, random_frames, write_campaign
from builders.radar_layouts import layout_recording
from builders.tools import run_doctor, run_ingest_stage

from pipeline.core.base.params import Params
from pipeline.core.inputs.campaign import CampaignError
from pipeline.core.inputs.doctor import PLACEHOLDER, examine, scaffold
from pipeline.core.inputs.ingest import run_ingest
from pipeline.core.inputs.radar_layouts import power_kind_mismatch, power_kind_of
from pipeline.core.labelling.doctor_offsets import estimate_offsets


def _levels(ex):
    return [(f.level, f.where.rsplit("/", 1)[-1]) for f in ex.findings if f.level != "ok"]


def test_good_campaign_prints_one_page_and_exits_0(tmp_path):
    camp = write_campaign(tmp_path)
    proc = run_doctor(camp)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    for want in (
        "rec_a:",
        "frames",
        "returns, topic /radar/points",
        "layout point_step 20",
        "host/host.csv: airdata, metric",
        "m300/m300.csv: dji-log-parser",
        "Hz, dropped {'no_gps_fix': 2}",
        "overlap of each recording",
        "0 error(s)",
    ):
        assert want in out, want
    js = json.loads(run_doctor(camp, "--json").stdout)
    assert js["status"] in ("ok", "warning") and js["counts"]["error"] == 0
    assert js["recordings"]["rec_a"]["frames"] == 6
    assert js["recordings"]["rec_a"]["mapping"]["power_kind"] == "power_db"
    assert js["logs"]["host"]["host.csv"]["dropped"]["no_gps_fix"] == 2
    assert js["overlap_s"]["rec_a"]["host"] > 0


def test_errors_exit_1_and_ingest_fails_with_the_doctors_message(tmp_path):
    camp = write_campaign(tmp_path)
    (camp / "flightlogs/host/host.csv").write_text(
        "time(millisecond),datetime(utc),latitude,longitude,altitude_above_seaLevel(feet),"
        "compass_heading(degrees)\n"
    )
    proc = run_doctor(camp)
    assert proc.returncode == 1
    assert "[ERROR  ]" in proc.stdout and "host.csv: header-only log" in proc.stdout
    with pytest.raises(CampaignError, match=r"(?s)campaign doctor found 1 error.*header-only log"):
        run_ingest(camp, tmp_path / "out")
    assert not (tmp_path / "out/processed").exists()  # nothing written


def test_header_only_target_log_is_a_warning_printed_by_ingest(tmp_path):
    camp = write_campaign(tmp_path)
    (camp / "flightlogs/m300/extra.csv").write_text(
        "CUSTOM.dateTime,OSD.latitude,OSD.longitude,OSD.altitude\n"
    )
    ex = examine(camp)
    assert ("warning", "extra.csv") in _levels(ex) and not ex.errors
    proc = run_ingest_stage(camp, tmp_path / "o")
    assert proc.returncode == 0, proc.stderr
    assert "ingest: warnings:" in proc.stderr and "extra.csv: header-only log" in proc.stderr
    report = json.loads((tmp_path / "o/reports/data/ingest.json").read_text())
    assert any("extra.csv" in w for w in report["warnings"])


def test_declared_drone_without_logs_warning_printed(tmp_path):
    camp = write_campaign(tmp_path)
    shutil.rmtree(camp / "flightlogs/m300")
    proc = run_doctor(camp)
    assert proc.returncode == 0
    assert (
        "[WARNING] " in proc.stdout
        and "declared drone 'm300' (target) has no *.csv logs" in proc.stdout
    )
    report = run_ingest(camp, tmp_path / "out")
    assert any("'m300' (target) has no *.csv logs" in w for w in report["warnings"])
    shutil.rmtree(camp / "flightlogs/host")
    assert run_doctor(camp).returncode == 1  # the host: an error


def test_binary_log_and_bad_label_and_region_files_are_errors(tmp_path):
    camp = write_campaign(tmp_path)
    (camp / "flightlogs/m300/photo.csv").write_bytes(b"\xff\xd8\xff\xe0\x00\x10JFIF")
    (camp / "labels").mkdir()
    (camp / "labels/rec_a.csv").write_text("stamp_ns,point,label\n1,0,drone\n")
    (camp / "labels/nope.csv").write_text("stamp_ns,point,label\n1,0,mini\n")
    (camp / "regions").mkdir()
    (camp / "regions/r.geojson").write_text('{"type": "Feature", "geometry": null}')
    ex = examine(camp)
    errors = {f.where.rsplit("/", 1)[-1]: f.message for f in ex.errors}
    assert "binary" in errors["photo.csv"]
    assert "unknown class" in errors["rec_a.csv"]
    assert "no recording radar/nope.mcap" in errors["nope.csv"]
    assert "Polygon" in errors["r.geojson"]
    assert run_doctor(camp).returncode == 1


def test_bad_recording_is_an_error_naming_it(tmp_path):
    camp = write_campaign(tmp_path)
    msgs, _ = random_frames(2, names=("x", "y", "z", "v", "RCS"))
    from pipeline.core.inputs.radar_mcap import write_pointcloud2_mcap

    write_pointcloud2_mcap(camp / "radar/rec_b.mcap", msgs)
    ex = examine(camp)
    (err,) = ex.errors
    assert err.where.endswith("rec_b.mcap") and "no field 'doppler', 'power'" in err.message
    assert "rec_a" in ex.recording_info


def test_no_overlap_with_the_host_is_an_error(tmp_path):
    camp = write_campaign(tmp_path)
    cfg = yaml.safe_load((camp / "campaign.yaml").read_text())
    cfg["drones"]["host"]["clock_offset_s"] = 3600.0
    (camp / "campaign.yaml").write_text(yaml.safe_dump(cfg))
    ex = examine(camp)
    assert any("no overlap with the host" in f.message for f in ex.errors)


def test_estimate_offsets_reports_what_sync_would_estimate(tmp_path):
    camp = write_campaign(tmp_path)
    ex = examine(camp)
    estimate_offsets(ex, Params())
    assert set(ex.offsets) == {"m300"} and "estimate" in ex.offsets["m300"]
    proc = run_doctor(camp, "--estimate-offsets")
    assert "clock offsets the sync stage would estimate" in proc.stdout


def test_init_scaffold_detects_topic_preset_and_formats(tmp_path):
    camp = tmp_path / "newcamp"
    (camp / "radar").mkdir(parents=True)
    layout_recording("continental_ars548_upo", camp / "radar/flight1.mcap")
    src = write_campaign(tmp_path)
    shutil.copytree(src / "flightlogs", camp / "flightlogs")
    proc = run_doctor("--init", camp)
    assert proc.returncode == 0, proc.stderr
    assert "preset continental_ars548" in proc.stdout
    text = (camp / "campaign.yaml").read_text()
    cfg = yaml.safe_load(text)
    assert cfg["radar"]["topic"] == "/radar/points"
    assert cfg["radar"]["preset"] == "continental_ars548"
    assert cfg["drones"]["host"]["format"] == "airdata"
    assert cfg["drones"]["m300"]["format"] == "dji-log-parser"
    assert cfg["ground_station"]["lat_deg"] == PLACEHOLDER
    # The doctor refuses the placeholders, naming the keys.
    proc = run_doctor(camp)
    assert proc.returncode == 1 and "still hold the scaffold's placeholder FILL_ME" in proc.stdout
    assert "ground_station.lat_deg" in proc.stdout and "drones.host.role" in proc.stdout
    # Not overwritten without --force.
    assert run_doctor("--init", camp).returncode == 2
    # Filled in, the campaign is valid and ingests.
    cfg["ground_station"] = CAMPAIGN["ground_station"]
    cfg["drones"]["host"] = {"role": "host", "format": "airdata"}
    cfg["drones"]["m300"].update(
        role="target", **{"class": "m300"}, dims_m={"l": 1, "w": 1, "h": 1}
    )
    (camp / "campaign.yaml").write_text(yaml.safe_dump(cfg))
    assert run_doctor(camp).returncode == 0
    report = run_ingest(camp, tmp_path / "out")
    assert report["power_kind"] == "rcs_dbsm"


def test_scaffold_without_a_fitting_preset_asks_for_fields(tmp_path):
    camp = tmp_path / "c"
    (camp / "radar").mkdir(parents=True)
    msgs, _ = random_frames(2, names=("x", "y", "z", "vel", "amp"))
    from pipeline.core.inputs.radar_mcap import write_pointcloud2_mcap

    write_pointcloud2_mcap(camp / "radar/a.mcap", msgs)
    out, notes = scaffold(camp)
    cfg = yaml.safe_load(out.read_text())
    assert cfg["radar"]["fields"] == {"doppler": PLACEHOLDER, "power": PLACEHOLDER}
    assert any("no preset fits" in n for n in notes)


def test_power_kind_hook_for_model_meta(tmp_path):
    camp = write_campaign(tmp_path)
    run_ingest(camp, tmp_path / "out")
    kind = power_kind_of(tmp_path / "out/reports/data/ingest.json")
    assert kind == "power_db"
    assert power_kind_mismatch(kind, "power_db") is None
    msg = power_kind_mismatch("power_db", "rcs_dbsm")
    assert "trained on power_kind 'power_db'" in msg and "'rcs_dbsm'" in msg


def test_simulated_style_campaign_has_no_findings_but_ok(tmp_path):
    camp = write_campaign(tmp_path)
    ex = examine(camp)
    assert not ex.errors
    assert np.isclose(ex.recording_info["rec_a"]["duration_s"], 0.25, atol=0.01)
    assert ex.log_info["m300"]["m300.csv"]["rate_hz"] == pytest.approx(10.0, rel=0.01)
    assert T0 // 10**9 > 0
