"""Stage ingest: PointCloud2-in-MCAP and flight-log CSV reading, accounting and bad input."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest
import yaml
from builders.campaign import (
    CAMPAIGN,
    T0,
    TOPIC,
    airdata_csv,
    dji_csv,
    random_frames,
    write_campaign,
)

from pipeline.core.base.files import read_table
from pipeline.core.inputs.campaign import CampaignError
from pipeline.core.inputs.flightlog import (
    FlightLogError,
    fit_subsecond_offset,
    read_flightlog,
)
from pipeline.core.inputs.ingest import POINT_COLUMNS, run_ingest
from pipeline.core.inputs.radar_mcap import (
    RadarFileError,
    _decoded_to_tuple,
    _FastDecoder,
    pointcloud2_message,
    read_radar_mcap,
    write_pointcloud2_mcap,
)


def _truth_frame(truth, alias=None):
    alias = alias or {}
    rows = []
    for stamp, pts in truth:
        k = len(next(iter(pts.values())))
        rows.append(
            pl.DataFrame(
                {
                    "stamp_ns": [stamp] * k,
                    "point": np.arange(k, dtype=np.int32),
                    **{c: pts[alias.get(c, c)] for c in ("x", "y", "z", "doppler", "power")},
                },
                schema_overrides={"stamp_ns": pl.Int64},
            )
        )
    return pl.concat(rows).sort("stamp_ns", "point")


# ---------------------------------------------------------------- radar MCAP


def test_padded_layout_with_alias_spellings_is_read_exactly(tmp_path):
    # Oculii-style: capitalised Doppler/Power, extra fields, EIGEN_ALIGN16-like padding (step 48).
    names = ("x", "y", "z", "Doppler", "Power")
    offsets = {"x": 0, "y": 4, "z": 8, "Doppler": 20, "Power": 28}
    msgs, truth = random_frames(
        8,
        names=names,
        offsets=offsets,
        point_step=48,
        extra_fields=(("range", 16, 7), ("alpha", 32, 7), ("flags", 40, 4)),
    )
    write_pointcloud2_mcap(tmp_path / "r.mcap", msgs)
    rec = read_radar_mcap(tmp_path / "r.mcap", TOPIC)
    assert rec.field_names == {"x": "x", "y": "y", "z": "z", "doppler": "Doppler", "power": "Power"}
    got = pl.DataFrame(
        {
            "stamp_ns": np.repeat(rec.stamp_ns, rec.n_points),
            "point": np.concatenate([np.arange(k) for k in rec.n_points]).astype(np.int32),
            **rec.columns,
        }
    ).sort("stamp_ns", "point")
    want = _truth_frame(truth, alias={"doppler": "Doppler", "power": "Power"})
    assert got.equals(want)


def test_layout_change_mid_recording(tmp_path):
    a, ta = random_frames(4, seed=1)
    b, tb = random_frames(
        4, seed=2, offsets={"x": 8, "y": 0, "z": 4, "doppler": 12, "power": 16}, point_step=24
    )
    for m in b:  # later in time than a
        st = m["header"]["stamp"]
        total = st["sec"] * 10**9 + st["nanosec"] + 10**9
        m["header"]["stamp"] = {"sec": total // 10**9, "nanosec": total % 10**9}
    tb = [(s + 10**9, p) for s, p in tb]
    mixed = [a[0], b[0], a[1], b[1], a[2], b[2], a[3], b[3]]
    write_pointcloud2_mcap(tmp_path / "r.mcap", mixed)
    rec = read_radar_mcap(tmp_path / "r.mcap", TOPIC)
    assert rec.layouts == 2
    got = pl.DataFrame(
        {
            "stamp_ns": np.repeat(rec.stamp_ns, rec.n_points),
            "point": np.concatenate([np.arange(k) for k in rec.n_points]).astype(np.int32),
            **rec.columns,
        }
    ).sort("stamp_ns", "point")
    assert got.equals(_truth_frame(ta + tb))


def test_row_padded_organised_clouds_read_big_endian_refused(tmp_path):
    rng = np.random.default_rng(4)
    names = ("x", "y", "z", "doppler", "power")
    pts = {nm: rng.normal(size=6).astype(np.float32) for nm in names}
    big = pointcloud2_message(T0, pts, point_step=24)
    rec = np.zeros(
        6,
        dtype=np.dtype(
            {
                "names": list(names),
                "formats": [">f4"] * 5,
                "offsets": [0, 4, 8, 12, 16],
                "itemsize": 24,
            }
        ),
    )
    for nm in names:
        rec[nm] = pts[nm]
    big.update(is_bigendian=True, data=rec.tobytes())
    # An organised 2 x 3 cloud whose rows are padded to 80 bytes (row_step > width * point_step).
    org = pointcloud2_message(T0 + 10**8, pts, point_step=24)
    rows = np.frombuffer(org["data"], np.uint8).reshape(2, 72)
    org.update(
        height=2,
        width=3,
        row_step=80,
        data=np.concatenate([rows, np.full((2, 8), 0xFF, np.uint8)], axis=1).tobytes(),
    )
    write_pointcloud2_mcap(tmp_path / "r.mcap", [org])
    got = read_radar_mcap(tmp_path / "r.mcap", TOPIC)
    assert got.n_points.tolist() == [6]
    for nm in names:
        assert np.array_equal(got.columns[nm], pts[nm])
    # Big-endian point data is refused with a clear message (no driver writes it).
    write_pointcloud2_mcap(tmp_path / "big.mcap", [big, org])
    with pytest.raises(RadarFileError, match=r"big\.mcap.*big-endian.*only little-endian"):
        read_radar_mcap(tmp_path / "big.mcap", TOPIC)


def test_mcap_without_summary_section_is_read(tmp_path):
    from mcap.writer import IndexType, Writer
    from mcap_ros2._dynamic import serialize_dynamic

    from pipeline.core.inputs.radar_mcap import POINTCLOUD2, POINTCLOUD2_MSGDEF

    enc = serialize_dynamic(POINTCLOUD2, POINTCLOUD2_MSGDEF)[POINTCLOUD2]
    msgs, truth = random_frames(5, seed=7)
    with open(tmp_path / "r.mcap", "wb") as fh:
        w = Writer(
            fh,
            index_types=IndexType.NONE,
            repeat_channels=False,
            repeat_schemas=False,
            use_chunking=False,
            use_statistics=False,
            use_summary_offsets=False,
        )
        w.start(profile="ros2")
        sid = w.register_schema(POINTCLOUD2, "ros2msg", POINTCLOUD2_MSGDEF.encode())
        ch = w.register_channel(TOPIC, "cdr", sid)
        w.register_channel("/other", "cdr", sid)
        for m, (stamp, _) in zip(msgs, truth):
            w.add_message(ch, log_time=stamp, data=enc(m), publish_time=stamp)
        w.finish()
    rec = read_radar_mcap(tmp_path / "r.mcap", TOPIC)
    assert rec.summary_message_count is None and rec.stamp_ns.tolist() == [t[0] for t in truth]
    with pytest.raises(RadarFileError, match=r"topics present: \['/other', '/radar/points'\]"):
        read_radar_mcap(tmp_path / "r.mcap", "/nope")


def test_fast_decoder_agrees_with_mcap_ros2():
    from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

    from pipeline.core.inputs.radar_mcap import POINTCLOUD2, POINTCLOUD2_MSGDEF

    enc = serialize_dynamic(POINTCLOUD2, POINTCLOUD2_MSGDEF)[POINTCLOUD2]
    dec = generate_dynamic(POINTCLOUD2, POINTCLOUD2_MSGDEF)[POINTCLOUD2]
    fast = _FastDecoder()
    rng = np.random.default_rng(3)
    for frame_id in ("", "r", "ra", "rad", "radar_link"):  # every string-length alignment
        for k in (0, 1, 5):
            pts = {
                nm: rng.normal(size=k).astype(np.float32)
                for nm in ("x", "y", "z", "power", "doppler")
            }
            msg = pointcloud2_message(
                T0 + k, pts, frame_id=frame_id, extra_fields=(("flags", 20, 4),), point_step=32
            )
            buf = enc(msg)
            assert fast.decode(buf) == _decoded_to_tuple(dec(buf))


def test_accounting_rows_equal_points_in_files(tmp_path):
    camp = write_campaign(tmp_path)
    report = run_ingest(camp, tmp_path / "out")
    pts = read_table(tmp_path / "out/processed/ingest/points")
    total = 0
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    for f in sorted((camp / "radar").glob("*.mcap")):
        with open(f, "rb") as fh:
            for *_, m in make_reader(
                fh, decoder_factories=[DecoderFactory()]
            ).iter_decoded_messages():
                total += m.width * m.height
    assert pts.height == total == report["totals"]["points_in_files"] == report["totals"]["points"]
    assert tuple(pts.columns) == POINT_COLUMNS
    assert pts.schema["stamp_ns"] == pl.Int64 and pts.schema["point"] == pl.Int32
    assert all(pts.schema[c] == pl.Float32 for c in POINT_COLUMNS[3:])
    for _, part in pts.group_by("recording"):
        assert part.equals(part.sort("stamp_ns", "point"))
    r = np.sqrt(
        pts["x"].to_numpy().astype(float) ** 2 + pts["y"].to_numpy() ** 2 + pts["z"].to_numpy() ** 2
    )
    assert np.allclose(pts["range_m"].to_numpy(), r, rtol=1e-5)
    assert set(report["recordings"]) == {"rec_a", "rec_b"}
    assert report["recordings"]["rec_a"]["frames"] == 6
    poses = read_table(tmp_path / "out/processed/ingest/poses")
    assert set(poses["drone"]) == {"host", "m300"}
    assert report["logs"]["host"]["host.csv"]["dropped"]["no_gps_fix"] == 2
    on_disk = json.loads((tmp_path / "out/reports/data/ingest.json").read_text())
    assert on_disk["totals"]["points"] == pts.height
    # Deterministic: the same inputs give byte-identical outputs.
    first = (tmp_path / "out/processed/ingest/points/rec_a.parquet").read_bytes()
    run_ingest(camp, tmp_path / "out")
    assert (tmp_path / "out/processed/ingest/points/rec_a.parquet").read_bytes() == first


def test_missing_campaign_yaml(tmp_path):
    (tmp_path / "radar").mkdir()
    with pytest.raises(CampaignError, match="campaign.yaml: missing"):
        run_ingest(tmp_path, tmp_path / "out")


def test_campaign_missing_key(tmp_path):
    bad = {k: v for k, v in CAMPAIGN.items() if k != "radar"}
    (tmp_path / "campaign.yaml").write_text(yaml.safe_dump(bad))
    with pytest.raises(CampaignError, match="radar"):
        run_ingest(tmp_path, tmp_path / "out")


def test_missing_topic_lists_topics_present(tmp_path):
    msgs, _ = random_frames(2)
    write_pointcloud2_mcap(
        tmp_path / "r.mcap", msgs, topic="/oculii/points", extra_topics=("/other",)
    )
    with pytest.raises(
        RadarFileError, match=r"r\.mcap.*no topic '/radar/points'.*\['/oculii/points', '/other'\]"
    ):
        read_radar_mcap(tmp_path / "r.mcap", TOPIC)


def test_missing_field_lists_fields_present(tmp_path):
    msgs, _ = random_frames(2, names=("x", "y", "z", "power", "velocity"))
    write_pointcloud2_mcap(tmp_path / "r.mcap", msgs)
    with pytest.raises(RadarFileError, match=r"no field 'doppler'.*fields present.*velocity"):
        read_radar_mcap(tmp_path / "r.mcap", TOPIC)


def test_truncated_mcap_is_an_error_naming_the_file(tmp_path):
    msgs, _ = random_frames(40)
    write_pointcloud2_mcap(tmp_path / "r.mcap", msgs)
    data = (tmp_path / "r.mcap").read_bytes()
    for cut in (len(data) // 2, len(data) - 3):
        (tmp_path / "cut.mcap").write_bytes(data[:cut])
        with pytest.raises(RadarFileError, match=r"cut\.mcap.*truncated"):
            read_radar_mcap(tmp_path / "cut.mcap", TOPIC)


def test_corrupt_mcap_is_an_error_naming_the_file(tmp_path):
    msgs, _ = random_frames(40)
    write_pointcloud2_mcap(tmp_path / "r.mcap", msgs)
    data = bytearray((tmp_path / "r.mcap").read_bytes())
    mid = len(data) // 3
    data[mid : mid + 16] = bytes(16)  # zero a stretch inside the compressed chunk
    (tmp_path / "bad.mcap").write_bytes(bytes(data))
    with pytest.raises(RadarFileError, match=r"bad\.mcap.*corrupt"):
        read_radar_mcap(tmp_path / "bad.mcap", TOPIC)


def test_nonfinite_coordinates_dropped_and_counted(tmp_path):
    pts = {nm: np.arange(6, dtype=np.float32) + 1 for nm in ("x", "y", "z", "doppler", "power")}
    pts["x"][1] = np.nan
    pts["z"][3] = np.inf
    pts["power"][5] = np.nan
    camp = write_campaign(tmp_path, radar={"rec": [pointcloud2_message(T0, pts)]})
    report = run_ingest(camp, tmp_path / "out")
    out = read_table(tmp_path / "out/processed/ingest/points")
    assert out["point"].to_list() == [0, 2, 4]  # keys keep the message index
    stats = report["recordings"]["rec"]
    assert stats["dropped"] == {
        "duplicate_frame": 0,
        "nonfinite_xyz": 2,
        "nonfinite_doppler_power": 1,
    }
    assert stats["points"] + 3 == stats["points_in_file"] == 6


def test_duplicate_stamps_exact_repeat_dropped_differing_is_error(tmp_path):
    # Decision: an exact repeat of a frame is dropped and counted; different points under one
    # stamp are an error (the key could not tell them apart).
    msgs, _ = random_frames(3, seed=5)
    camp = write_campaign(tmp_path, radar={"rec": [msgs[0], msgs[1], msgs[1], msgs[2]]})
    report = run_ingest(camp, tmp_path / "out")
    stats = report["recordings"]["rec"]
    assert stats["frames"] == 4 and stats["frames_duplicate_dropped"] == 1
    assert stats["dropped"]["duplicate_frame"] == msgs[1]["width"]
    out = read_table(tmp_path / "out/processed/ingest/points")
    assert out.select("stamp_ns", "point").is_duplicated().sum() == 0

    other = dict(msgs[2])
    other["header"] = msgs[1]["header"]
    write_pointcloud2_mcap(camp / "radar/rec.mcap", [msgs[0], msgs[1], other])
    with pytest.raises(RadarFileError, match=r"rec\.mcap.*share header.stamp"):
        run_ingest(camp, tmp_path / "out")


# ---------------------------------------------------------------- flight logs


@pytest.mark.parametrize("imperial", [False, True])
def test_airdata_metric_and_imperial(tmp_path, imperial):
    t0 = T0 + 437_000_000
    truth = airdata_csv(
        tmp_path / "a.csv", t0, n=40, imperial=imperial, jitter_ms=7, seed=1, leading_rows_no_fix=4
    )
    log = read_flightlog(tmp_path / "a.csv", "airdata")
    tab = log.table
    assert log.stats["units"] == ("imperial" if imperial else "metric")
    assert log.stats["dropped"]["no_gps_fix"] == 4 and log.stats["rows_kept"] == 36
    want = np.array([r[3] for r in truth])
    assert np.allclose(tab["alt_m"].to_numpy(), want, atol=1e-3)  # feet -> m
    assert np.allclose(tab["height_m"].to_numpy(), [r[4] for r in truth], atol=1e-3)
    assert np.allclose(tab["speed_mps"].to_numpy(), 5.0, atol=1e-3)  # mph -> m/s
    assert np.allclose(tab["yaw_deg"].to_numpy(), [r[6] for r in truth])
    assert tab["pitch_deg"].to_list()[0] == 1.5 and tab["roll_deg"].to_list()[0] == -2.0
    err_ms = np.abs(tab["t_utc_ns"].to_numpy() - np.array([r[0] for r in truth])) / 1e6
    assert err_ms.max() <= log.stats["subsecond_fit"]["uncertainty_ms"] / 2 + 1e-6
    assert log.stats["subsecond_fit"]["rows_inconsistent_with_datetime"] == 0


def test_subsecond_fit_is_robust_and_narrows_with_jitter():
    rng = np.random.default_rng(0)
    true_t0 = 1_000_000_000_000 + 123_456_789
    tms = np.cumsum(rng.integers(95, 106, 600)).astype(np.int64) * 1_000_000
    dt = (true_t0 + tms) // 10**9 * 10**9
    dt[[10, 200, 350]] += 10**9  # three rows whose datetime column is off by a second
    t0, fit = fit_subsecond_offset(dt, tms)
    assert abs(t0 - true_t0) < 5_000_000 and fit["uncertainty_ms"] < 10
    assert fit["rows_inconsistent_with_datetime"] == 3


def test_dji_log_parser_and_legacy_header(tmp_path):
    rows = [
        (T0 + i * 100_000_000 + 7_000_000, 55.68 + i * 1e-6, -4.1, 230.0 + i, -170.0 + i)
        for i in range(20)
    ]
    for legacy in (False, True):
        dji_csv(tmp_path / "d.csv", rows, legacy=legacy)
        log = read_flightlog(tmp_path / "d.csv", "dji-log-parser")
        assert log.table["t_utc_ns"].to_list() == [r[0] for r in rows]  # ms precision kept
        assert np.allclose(log.table["lat_deg"].to_numpy(), [r[1] for r in rows])
        assert np.allclose(
            log.table["yaw_deg"].to_numpy(), [(r[4]) % 360 for r in rows]
        )  # -170 -> 190
        assert log.table["height_m"][0] == pytest.approx(40.0)


def test_csv_in_neither_format_lists_expected_headers(tmp_path):
    (tmp_path / "x.csv").write_text("timestamp,lat,lon,alt\n1,2,3,4\n")
    with pytest.raises(
        FlightLogError, match=r"x\.csv.*not a 'airdata'.*time\(millisecond\).*Headers present"
    ):
        read_flightlog(tmp_path / "x.csv", "airdata")
    with pytest.raises(FlightLogError, match=r"custom\.datetime"):
        read_flightlog(tmp_path / "x.csv", "dji-log-parser")
    dji_csv(tmp_path / "d.csv", [(T0, 55.68, -4.1, 230.0, 10.0)])
    with pytest.raises(FlightLogError, match="looks like a 'dji-log-parser' export"):
        read_flightlog(tmp_path / "d.csv", "airdata")


def test_unknown_format_and_empty_log_are_errors(tmp_path):
    (tmp_path / "e.csv").write_text("")
    with pytest.raises(FlightLogError, match=r"e\.csv.*empty"):
        read_flightlog(tmp_path / "e.csv", "airdata")
    with pytest.raises(FlightLogError, match="unknown flight-log format"):
        read_flightlog(tmp_path / "e.csv", "litchi")


def test_non_monotonic_log_times_sorted_and_reported(tmp_path):
    rows = [(T0 + i * 100_000_000, 55.68 + i * 1e-6, -4.1, 230.0, 0.0) for i in range(10)]
    shuffled = rows[:3] + [rows[5], rows[3], rows[4]] + rows[6:] + [rows[9]]  # plus one duplicate
    dji_csv(tmp_path / "d.csv", shuffled)
    log = read_flightlog(tmp_path / "d.csv", "dji-log-parser")
    assert log.stats["non_monotonic_rows"] == 1  # one backward step (5 -> 3)
    assert log.stats["dropped"]["duplicate_time"] == 1
    assert log.table["t_utc_ns"].to_list() == [r[0] for r in rows]


def test_log_rows_without_fix_or_nonfinite_dropped_by_reason(tmp_path):
    rows = [(T0 + i * 100_000_000, 55.68, -4.1, 230.0, 0.0) for i in range(6)]
    dji_csv(tmp_path / "d.csv", rows)
    text = (tmp_path / "d.csv").read_text().splitlines()
    text[1] = text[1].replace("55.68,-4.1", "0,0")
    text[2] = text[2].replace("55.68,-4.1", ",")
    text[3] = text[3].replace("55.68", "nan")
    text[4] = text[4].replace("55.68", "95.0")
    (tmp_path / "d.csv").write_text("\n".join(text) + "\n")
    log = read_flightlog(tmp_path / "d.csv", "dji-log-parser")
    d = log.stats["dropped"]
    assert (d["no_gps_fix"], d["nonfinite"], d["out_of_range"]) == (2, 1, 1)
    assert log.stats["rows_kept"] == 2 and log.table["log_row"].to_list() == [4, 5]
    text[5] = text[5].replace("55.68", "abc")
    (tmp_path / "d.csv").write_text("\n".join(text) + "\n")
    with pytest.raises(FlightLogError, match=r"d\.csv.*OSD\.latitude.*line 6.*'abc'"):
        read_flightlog(tmp_path / "d.csv", "dji-log-parser")


# ---------------------------------------------------------------- helpers
