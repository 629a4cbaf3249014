"""The doctor's plausibility checks, one test per check, on campaigns built in
tmp dirs (the builders of tests/unit/inputs/test_ingest.py), one from ../shared/realdata files."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import yaml
from builders.campaign import CAMPAIGN, T0, box, dji_csv, write_campaign

from pipeline.core.inputs.campaign import CampaignError
from pipeline.core.inputs.doctor import examine, preflight
from pipeline.core.inputs.radar_mcap import pointcloud2_message, write_pointcloud2_mcap

GS = CAMPAIGN["ground_station"]


def _airdata(path, lat, lon, alt, height, t0_ns=T0 - 2 * 10**9, unit="meters"):
    """An Airdata CSV, one row per 100 ms, from arrays (altitude and height as written)."""
    lines = [
        f"time(millisecond),datetime(utc),latitude,longitude,height_above_takeoff({unit}),"
        f"altitude_above_seaLevel({unit}),compass_heading(degrees),pitch(degrees),roll(degrees)"
    ]
    for i in range(len(lat)):
        t = t0_ns + i * 100_000_000
        dt = np.datetime64(t // 10**9, "s").item().strftime("%Y-%m-%d %H:%M:%S")
        lines.append(
            f"{i * 100},{dt},{lat[i]:.8f},{lon[i]:.8f},{height[i]:.3f},{alt[i]:.3f},90,0,0"
        )
    path.write_text("\n".join(lines) + "\n")


def _host(camp, n=60, **kw):
    """The builders' host flight (55.6806 N, -4.104 E, 40 m above the station), as arrays."""
    i = np.arange(n)
    track = {
        "lat": 55.6806 + i * 1e-6,
        "lon": -4.104 + i * 2e-6,
        "height": 40.0 + i * 0.1,
    }
    track["alt"] = GS["alt_m"] + track["height"]
    track.update(kw)
    return track


def _write_host(camp, track, unit="meters"):
    _airdata(
        camp / "flightlogs/host/host.csv",
        track["lat"],
        track["lon"],
        track["alt"],
        track["height"],
        unit=unit,
    )


def _set_campaign(camp, **changes):
    doc = yaml.safe_load((camp / "campaign.yaml").read_text())
    for key, value in changes.items():
        node = doc
        *head, last = key.split(".")
        for k in head:
            node = node[k]
        node[last] = value
    (camp / "campaign.yaml").write_text(yaml.safe_dump(doc))


def _found(ex, level, text):
    return [f for f in ex.findings if f.level == level and text in f.message]


PLAUSIBILITY = ("feet", "swapped", "km from the nearest", "jump", "follows the host", "identical")


def _plausibility(ex):
    return [f for f in ex.findings if f.level != "ok" and any(w in f.message for w in PLAUSIBILITY)]


def test_the_builders_campaign_is_plausible(tmp_path):
    camp = write_campaign(tmp_path)
    _write_host(camp, _host(camp))
    ex = examine(camp)
    assert not ex.errors and not _plausibility(ex), [f.line() for f in ex.findings]


def test_ground_station_altitude_in_feet_is_an_error_and_stops_ingest(tmp_path):
    camp = write_campaign(tmp_path)
    _set_campaign(camp, **{"ground_station.alt_m": round(GS["alt_m"] / 0.3048, 1)})
    ex = examine(camp)
    (f,) = _found(ex, "error", "looks like feet")
    assert f.where.endswith("campaign.yaml ground_station.alt_m")
    assert "take-off altitude is 190.0 m" in f.message and "metres" in f.message
    with pytest.raises(CampaignError, match="looks like feet"):
        preflight(camp)


def test_log_altitude_in_feet_labelled_metres_is_an_error_naming_the_row(tmp_path):
    camp = write_campaign(tmp_path)
    i = np.arange(80)
    height = i * 0.8  # a climb of 64 m
    track = _host(camp, n=80, height=height, alt=(GS["alt_m"] + height) / 0.3048)
    _write_host(camp, track)
    (f,) = _found(ex := examine(camp), "error", "the altitude looks like feet")
    assert f.where.endswith("host/host.csv") and "data row 0 (line 2)" in f.message
    assert not _found(ex, "error", "below") and not _found(ex, "warning", "above the ground")


def test_log_altitude_and_height_both_in_feet_is_an_error(tmp_path):
    camp = write_campaign(tmp_path)
    track = _host(camp)
    _write_host(camp, {**track, "alt": track["alt"] / 0.3048, "height": track["height"] / 0.3048})
    ex = examine(camp)
    (f,) = _found(ex, "error", "the altitudes look like feet read as metres")
    assert f.where.endswith("host/host.csv") and "ground level is 623.4" in f.message


def test_ground_station_far_from_every_flight_is_a_warning(tmp_path):
    camp = write_campaign(tmp_path)
    _set_campaign(camp, **{"ground_station.lat_deg": GS["lat_deg"] + 0.05})  # 5.5 km north
    ex = examine(camp)
    (f,) = _found(ex, "warning", "km from the nearest flight-log position")
    assert f.where.endswith("campaign.yaml ground_station") and f.message.startswith("5.5 km")
    assert "data row" in f.message and not ex.errors


def test_ground_station_on_another_continent_is_an_error(tmp_path):
    camp = write_campaign(tmp_path)
    _set_campaign(camp, **{"ground_station.lon_deg": 10.0})
    assert _found(examine(camp), "error", "km from the nearest flight-log position")


def test_swapped_latitude_and_longitude_is_an_error(tmp_path):
    camp = write_campaign(tmp_path)
    track = _host(camp)
    _write_host(camp, {**track, "lat": track["lon"], "lon": track["lat"]})
    ex = examine(camp)
    (f,) = _found(ex, "error", "latitude and longitude look swapped")
    assert f.where.endswith("host/host.csv") and "swap the two columns" in f.message
    # the swapped log is not also reported as far away
    assert not _found(ex, "error", "km from the nearest")


def test_position_jump_of_1000_km_is_an_error_naming_the_row(tmp_path):
    camp = write_campaign(tmp_path)
    track = _host(camp)
    track["lat"] = track["lat"].copy()
    track["lat"][20:30] += 9.0  # 1 000 km north for ten rows
    _write_host(camp, track)
    ex = examine(camp)
    (f,) = _found(ex, "error", "position jump(s) faster than")
    assert "data row 20 (line 22)" in f.message and "2 position jump(s)" in f.message
    with pytest.raises(CampaignError, match="position jump"):
        preflight(camp)


def test_a_short_gps_glitch_is_a_warning(tmp_path):
    camp = write_campaign(tmp_path)
    track = _host(camp)
    track["lon"] = track["lon"].copy()
    track["lon"][30] += 0.0015  # ~95 m east for one row
    _write_host(camp, track)
    ex = examine(camp)
    (f,) = _found(ex, "warning", "position jump(s) faster than")
    assert "data row 30" in f.message and not _found(ex, "error", "position jump")


def test_altitude_below_any_land_is_an_error(tmp_path):
    camp = write_campaign(tmp_path)
    track = _host(camp)
    track["alt"] = track["alt"].copy()
    track["alt"][40:] = -1000.0
    _write_host(camp, track)
    ex = examine(camp)
    (f,) = _found(ex, "error", "lower than any land")
    assert "the first -1000.0 m at data row 40" in f.message


def test_altitude_far_below_the_station_is_a_warning(tmp_path):
    camp = write_campaign(tmp_path)
    track = _host(camp)
    _write_host(camp, {**track, "alt": track["alt"] - 200.0})
    ex = examine(camp)
    assert _found(ex, "warning", "more than 100 m below the ground station")


def test_altitude_above_the_ceiling_is_an_error(tmp_path):
    camp = write_campaign(tmp_path)
    track = _host(camp)
    track["alt"] = track["alt"].copy()
    track["alt"][-5:] = 9000.0
    _write_host(camp, track)
    ex = examine(camp)
    assert _found(ex, "error", "above the drone's 7000 m ceiling")
    assert _found(ex, "warning", "altitude jump(s)")


def test_target_log_identical_to_the_host_is_an_error(tmp_path):
    camp = write_campaign(tmp_path)
    _set_campaign(camp, **{"drones.m300.format": "airdata"})
    (camp / "flightlogs/m300/m300.csv").unlink()
    shutil.copyfile(camp / "flightlogs/host/host.csv", camp / "flightlogs/m300/copy.csv")
    ex = examine(camp)
    (f,) = _found(ex, "error", "identical to the host's log")
    assert f.where.endswith("m300/copy.csv")


def test_target_log_following_the_host_track_is_an_error(tmp_path):
    camp = write_campaign(tmp_path)
    track = _host(camp)
    rows = [
        (T0 - 2 * 10**9 + i * 100_000_000, track["lat"][i], track["lon"][i], track["alt"][i], 0.0)
        for i in range(60)
    ]
    dji_csv(camp / "flightlogs/m300/m300.csv", rows)
    ex = examine(camp)
    (f,) = _found(ex, "error", "follows the host's track")
    assert "median distance 0.1" in f.message and "s of overlap from data row" in f.message


def test_target_log_partly_on_the_host_track_is_a_warning(tmp_path):
    camp = write_campaign(tmp_path)
    track = _host(camp)
    rows = [
        (
            T0 - 2 * 10**9 + i * 100_000_000,
            track["lat"][i] + (0.0 if 30 <= i < 45 else 5e-4),  # 55 m north but for 1.5 s
            track["lon"][i],
            track["alt"][i],
            0.0,
        )
        for i in range(60)
    ]
    dji_csv(camp / "flightlogs/m300/m300.csv", rows)
    ex = examine(camp)
    (f,) = _found(ex, "warning", "m of the host (host.csv) for")
    assert "data row 30 (line 32)" in f.message and "15 of" in f.message
    assert not _found(ex, "error", "follows the host")


def _box(t_start="2026-06-14T10:00:00Z", t_end="2026-06-14T10:00:01Z", **kw):
    kw = {"frame": "radar", "center": [1.0, 2.0, 3.0], "size": [1.0, 1.0, 1.0], **kw}
    return box(t_start, t_end, **kw)


def test_boxes_files_are_checked_like_the_other_label_files(tmp_path):
    camp = write_campaign(tmp_path)
    labels = camp / "labels"
    labels.mkdir()
    (labels / "rec_a.boxes.yaml").write_text(yaml.safe_dump([_box()]))
    (labels / "rec_b.boxes.yaml").write_text(yaml.safe_dump([_box(size=[1.0, -1.0, 1.0])]))
    (labels / "rec_z.boxes.yaml").write_text(yaml.safe_dump([_box()]))
    ex = examine(camp)
    assert [f.where.rsplit("/", 1)[-1] for f in ex.errors] == [
        "rec_b.boxes.yaml",
        "rec_z.boxes.yaml",
    ]
    assert (
        "size" in ex.errors[0].message and "no recording radar/rec_z.mcap" in ex.errors[1].message
    )
    assert _found(ex, "ok", "1 box(es)")
    (labels / "rec_a.boxes.yaml").write_text(
        yaml.safe_dump([_box(t_start="2026-06-14T11:00:00Z", t_end="2026-06-14T11:00:01Z")])
    )
    (f,) = _found(examine(camp), "warning", "lies outside the recording")
    assert f.where.endswith("rec_a.boxes.yaml") and "box 0" in f.message


# ---------------------------------------------------------------- real files


def _realdata_campaign(tmp_path, realdata, host_file, target=None):
    """A campaign of real flight logs: host `host_file` (Airdata), optional dji-log-parser
    target, the ground station at the host's take-off, one MCAP inside the host's span."""
    from pipeline.core.inputs.flightlog import read_flightlog

    camp = tmp_path / "real"
    (camp / "flightlogs/host").mkdir(parents=True)
    shutil.copyfile(realdata / "airdata" / host_file, camp / "flightlogs/host/host.csv")
    log = read_flightlog(camp / "flightlogs/host/host.csv", "airdata", "host")
    first = log.table.row(0, named=True)
    doc = yaml.safe_load(yaml.safe_dump(CAMPAIGN))
    doc["ground_station"] = {
        "lat_deg": first["lat_deg"],
        "lon_deg": first["lon_deg"],
        "alt_m": round(first["alt_m"] - first["height_m"], 2),
    }
    doc["drones"]["host"]["format"] = "airdata"
    if target is None:
        del doc["drones"]["m300"]
    else:
        (camp / "flightlogs/m300").mkdir()
        shutil.copyfile(realdata / "dji-log-parser" / target, camp / "flightlogs/m300/m300.csv")
    (camp / "campaign.yaml").write_text(yaml.safe_dump(doc))
    (camp / "radar").mkdir()
    t = int(log.table["t_utc_ns"][log.table.height // 2])
    rng = np.random.default_rng(0)
    msgs = [
        pointcloud2_message(
            t + k * 50_000_000,
            {c: rng.normal(size=4).astype(np.float32) for c in ("x", "y", "z", "doppler", "power")},
        )
        for k in range(5)
    ]
    write_pointcloud2_mcap(camp / "radar/rec.mcap", msgs)
    return camp


@pytest.mark.parametrize(
    "host_file",
    [
        "isens_2023-09-22_0234PM.csv",
        "robbrennan_air2s_2021-09-05.csv",
    ],
)
def test_real_flight_logs_pass_the_plausibility_checks(tmp_path, realdata, host_file):
    camp = _realdata_campaign(tmp_path, realdata, host_file)
    ex = examine(camp)
    assert not ex.errors and not _plausibility(ex), [f.line() for f in ex.findings]


def test_real_campaign_mistakes_are_found(tmp_path, realdata):
    """The issue's campaign: a real Airdata export as host and the dji-log-parser reconstruction
    of the same flight as the M300's log; then the station's altitude typed in feet."""
    camp = _realdata_campaign(
        tmp_path,
        realdata,
        "isens_2023-09-22_0234PM.csv",
        target="djilp_HEAD_headers_from_isens_flight.csv",
    )
    ex = examine(camp)
    (f,) = _found(ex, "error", "follows the host's track")
    assert f.where.endswith("m300/m300.csv") and "the radar cannot see target 'm300'" in f.message
    gs = yaml.safe_load((camp / "campaign.yaml").read_text())["ground_station"]
    _set_campaign(camp, **{"ground_station.alt_m": round(gs["alt_m"] / 0.3048, 1)})
    assert _found(examine(camp), "error", "looks like feet")


def test_the_doctor_prints_the_finding_and_exits_1(tmp_path):
    from builders.tools import run_doctor

    camp = write_campaign(tmp_path)
    _set_campaign(
        camp,
        **{
            "ground_station.lat_deg": GS["lon_deg"],
            "ground_station.lon_deg": GS["lat_deg"],
        },
    )
    proc = run_doctor(camp)
    assert proc.returncode == 1
    out = proc.stdout
    assert "[ERROR  ]" in out and "campaign.yaml ground_station: latitude and longitude" in out
    assert "every flight log" in out and "swap ground_station lat_deg and lon_deg" in out
    assert out.count("look swapped") == 1
