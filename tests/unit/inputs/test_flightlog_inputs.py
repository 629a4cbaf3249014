"""Real DJI exports and bad flight-log files.

Tests over ../shared/realdata skip cleanly when it is absent; the fixtures in
tests/fixtures/realdata copy the real files' exact header sets and first rows.
"""

from __future__ import annotations

import csv

import numpy as np
import polars as pl
import pytest
from builders import FIXTURES

from pipeline.core.inputs.flightlog import FEET_TO_M, MPH_TO_MPS, FlightLogError, read_flightlog

FIX = FIXTURES / "realdata"
AIRDATA_REAL = {
    # file: (rows, imperial, has heading)
    "robbrennan_air2s_2021-09-05.csv": (11614, True, True),
    "isens_2023-09-22_0234PM.csv": (1460, True, True),
    "gdoper_test_data_full_2019-07-04_metric_trimmed.csv": (1615, False, False),
}


def _raw(path):
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.reader(fh))
    head = [h.strip().lower() for h in rows[0]]
    return head, rows[1:]


def _check_airdata_against_raw(path, log, imperial):
    head, rows = _raw(path)
    col = {h: i for i, h in enumerate(head)}
    t = log.table
    unit = "feet" if imperial else "meters"
    k = FEET_TO_M if imperial else 1.0
    raw_rows = [rows[i] for i in t["log_row"].to_list()]
    lat = np.array([float(r[col["latitude"]]) for r in raw_rows])
    alt = np.array([float(r[col[f"altitude_above_sealevel({unit})"]]) for r in raw_rows]) * k
    assert np.allclose(t["lat_deg"].to_numpy(), lat) and np.allclose(t["alt_m"].to_numpy(), alt)
    assert (t["lat_deg"] != 0).all()
    if "speed(mph)" in col:
        spd = np.array([float(r[col["speed(mph)"]]) for r in raw_rows]) * MPH_TO_MPS
        assert np.allclose(t["speed_mps"].to_numpy(), spd)
    # The sub-second fit agrees with datetime(utc) on nearly every row (0.4-2.8 % of rows off).
    dt = np.array(
        [np.datetime64(r[col["datetime(utc)"]].replace(" ", "T"), "s") for r in raw_rows]
    ).astype("datetime64[s]")
    sec = (t["t_utc_ns"].to_numpy() // 10**9).astype("datetime64[s]")
    assert np.mean(sec == dt) > 0.95
    assert t["t_utc_ns"].is_sorted()


@pytest.mark.parametrize("name", sorted(AIRDATA_REAL))
def test_real_airdata_exports_read_correctly(realdata, name):
    rows, imperial, heading = AIRDATA_REAL[name]
    path = realdata / "airdata" / name
    log = read_flightlog(path, "airdata", "target")
    assert log.stats["rows"] == rows
    assert log.stats["units"] == ("imperial" if imperial else "metric")
    assert log.stats["rows_kept"] + log.stats["rows_dropped"] == rows
    _check_airdata_against_raw(path, log, imperial)
    if heading:
        host = read_flightlog(path, "airdata", "host")
        assert host.table.equals(log.table)
    else:  # a trimmed export: fine for a target, refused for the host, saying why
        with pytest.raises(FlightLogError, match=r"host's log needs its heading.*only time and"):
            read_flightlog(path, "airdata", "host")


def test_every_real_airdata_file_is_covered(realdata):
    assert {p.name for p in (realdata / "airdata").glob("*.csv")} <= set(AIRDATA_REAL)


@pytest.mark.parametrize(
    ("name", "imperial"),
    [
        ("airdata_2021_imperial_head.csv", True),
        ("airdata_2023_imperial_head.csv", True),
        ("airdata_2019_metric_trimmed_head.csv", False),
    ],
)
def test_airdata_fixtures_with_real_header_sets(name, imperial):
    log = read_flightlog(FIX / name, "airdata", "target")
    assert log.stats["units"] == ("imperial" if imperial else "metric")
    assert log.stats["rows_kept"] > 0
    _check_airdata_against_raw(FIX / name, log, imperial)


def _check_djilp(path, n_rows, n_1970):
    log = read_flightlog(path, "dji-log-parser", "host")
    s = log.stats
    assert s["rows"] == n_rows and s["dropped"]["no_time"] == n_1970
    assert s["dropped"]["duplicate_time"] == 0  # 1970 rows are no longer "duplicates"
    assert s["t_first_utc_ns"] >= np.datetime64("2023-09-22T19:00", "ns").astype(np.int64)
    _, rows = _raw(path)
    assert [r[0] for r in rows[:n_1970]] == ["1970-01-01T00:00:00Z"] * n_1970
    assert log.table["log_row"][0] == n_1970
    return log


def test_real_dji_log_parser_header_drops_1970_rows(realdata):
    path = next((realdata / "dji-log-parser").glob("*.csv"))
    log = _check_djilp(path, 300, 2)
    assert log.table.height == 298  # the reconstruction leaves OSD.xSpeed empty: speed null
    assert log.table["speed_mps"].null_count() == 298


def test_dji_log_parser_fixture_drops_1970_rows_and_reads_speed(tmp_path):
    log = _check_djilp(FIX / "djilp_head.csv", 12, 2)
    assert log.table.height == 10
    # OSD.xSpeed / ySpeed (m/s) give the horizontal speed where the export has them.
    text = (FIX / "djilp_head.csv").read_text().splitlines()
    head = text[0].split(",")
    ix, iy = head.index("OSD.xSpeed"), head.index("OSD.ySpeed")
    row = text[5].split(",")
    row[ix], row[iy] = "3.0", "-4.0"
    text[5] = ",".join(row)
    (tmp_path / "l.csv").write_text("\n".join(text) + "\n")
    t = read_flightlog(tmp_path / "l.csv", "dji-log-parser", "host").table
    assert t.filter(pl.col("log_row") == 4)["speed_mps"].to_list() == [5.0]


# ---------------------------------------------------------------- Airdata dates


def _airdata(path, dates, heading=True):
    head = "time(millisecond),datetime(utc),latitude,longitude,altitude_above_seaLevel(feet)"
    head += ",compass_heading(degrees)" if heading else ""
    lines = [head]
    for i, d in enumerate(dates):
        lines.append(f"{i * 100},{d},55.68,-4.10,700" + (",90" if heading else ""))
    path.write_text("\n".join(lines) + "\n")
    return path


def test_airdata_twelve_hour_dates_are_read(tmp_path):
    iso = _airdata(tmp_path / "iso.csv", ["2023-09-22 19:34:19"] * 5 + ["2023-09-22 19:34:20"] * 5)
    us = _airdata(
        tmp_path / "us.csv", ["09/22/2023 07:34:19 PM"] * 5 + ["09/22/2023 07:34:20 PM"] * 5
    )
    a = read_flightlog(iso, "airdata").table
    b = read_flightlog(us, "airdata").table
    assert a.equals(b) and a.height == 10
    am = _airdata(tmp_path / "am.csv", ["01/02/2024 12:00:01 AM"])
    t = read_flightlog(am, "airdata").table["t_utc_ns"][0]
    assert t // 10**9 == np.datetime64("2024-01-02T00:00:01", "s").astype(np.int64)


def test_airdata_unknown_date_format_names_row_and_formats(tmp_path):
    p = _airdata(tmp_path / "x.csv", ["2023-09-22 19:34:19", "22.09.2023 19:34:20"])
    with pytest.raises(
        FlightLogError,
        match=r"x\.csv: column 'datetime\(utc\)' line 3: '22\.09\.2023 19:34:20' is not.*"
        r"YYYY-MM-DD HH:MM:SS.*MM/DD/YYYY hh:mm:ss AM/PM",
    ):
        read_flightlog(p, "airdata")


def test_target_needs_no_heading_host_does(tmp_path):
    p = _airdata(tmp_path / "t.csv", ["2023-09-22 19:34:19"] * 3, heading=False)
    assert read_flightlog(p, "airdata", "target").table.height == 3
    with pytest.raises(FlightLogError, match=r"t\.csv: the host's log needs its heading"):
        read_flightlog(p, "airdata", "host")


# ---------------------------------------------------------------- broken files


def test_binary_file_in_log_folder_is_a_domain_error_naming_it(tmp_path):
    (tmp_path / "DJIFlightRecord.csv").write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    with pytest.raises(FlightLogError, match=r"DJIFlightRecord\.csv: holds NUL bytes: a binary"):
        read_flightlog(tmp_path / "DJIFlightRecord.csv", "airdata")
    p = _airdata(tmp_path / "latin1.csv", ["2023-09-22 19:34:19"] * 3)
    p.write_bytes(p.read_bytes().replace(b"55.68", b"55.68\xe9", 1))
    with pytest.raises(FlightLogError, match=r"latin1\.csv: line 2: byte 0xe9.*is not UTF-8"):
        read_flightlog(p, "airdata")


def test_log_cut_mid_row_drops_and_counts_the_last_row(tmp_path):
    p = _airdata(tmp_path / "cut.csv", ["2023-09-22 19:34:19"] * 6)
    data = p.read_bytes().rstrip(b"\n")
    p.write_bytes(data[: data.rfind(b",")])  # cut inside the last row
    log = read_flightlog(p, "airdata")
    assert log.stats["rows"] == 6 and log.table.height == 5
    assert log.stats["dropped"]["truncated_last_row"] == 1
    assert log.stats["rows_kept"] + log.stats["rows_dropped"] == log.stats["rows"]
    whole = _airdata(tmp_path / "whole.csv", ["2023-09-22 19:34:19"] * 6)
    whole.write_bytes(whole.read_bytes().rstrip(b"\n"))  # no final newline, complete row: kept
    assert read_flightlog(whole, "airdata").table.height == 6


def test_header_only_log_reads_as_empty(tmp_path):
    p = _airdata(tmp_path / "h.csv", [])
    log = read_flightlog(p, "airdata")
    assert log.stats["rows"] == 0 and log.table.height == 0
