"""The simulated campaign, read back with independent readers (tiny profile)."""

from __future__ import annotations

import datetime as dt
import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import yaml
from builders import REPO
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from pipeline.core.base.params import ParamsError, SimulateParams, parse_params
from pipeline.core.base.schema import CLASS_NAMES
from pipeline.core.inputs.campaign import load_campaign
from pipeline.core.simulator.simulation import simulate

# The Airdata UAV CSV export header (metric units), as Airdata writes it: some names carry a
# leading space. Spelled out here independently of the simulator's writer.
REAL_AIRDATA_HEADER = (
    "time(millisecond),datetime(utc),latitude,longitude,height_above_takeoff(meters),"
    "height_above_ground_at_drone_location(meters),ground_elevation_at_drone_location(meters),"
    "altitude_above_seaLevel(meters),height_sonar(meters),speed(m/s),distance(meters),mileage(meters),"
    "satellites,gpslevel,voltage(v),max_altitude(meters),max_ascent(meters),max_speed(m/s),"
    "max_distance(meters), xSpeed(m/s), ySpeed(m/s), zSpeed(m/s), compass_heading(degrees),"
    " pitch(degrees), roll(degrees),isPhoto,isVideo,rc_elevator,rc_aileron,rc_throttle,rc_rudder,"
    "rc_elevator(percent),rc_aileron(percent),rc_throttle(percent),rc_rudder(percent),"
    "gimbal_heading(degrees),gimbal_pitch(degrees),gimbal_roll(degrees),battery_percent,voltageCell1,"
    "voltageCell2,voltageCell3,voltageCell4,voltageCell5,voltageCell6,current(A),"
    "battery_temperature(c),altitude(meters),ascent(meters),flycStateRaw,flycState,message"
)
ROS_FLOAT32 = 7


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("sim") / "simulated"
    rep = simulate(
        SimulateParams(
            profile="tiny", seed=3, radar_clock_offset_s=0.25, target_clock_offset_s=0.4
        ),
        out,
        progress=False,
    )
    return out, rep


def read_radar(path: Path):
    """Every message decoded by mcap_ros2; points through numpy views built from msg.fields."""
    stamps, points, cols = [], [], {k: [] for k in ("x", "y", "z", "doppler", "power", "range")}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _, msg in reader.iter_decoded_messages():
            assert schema.name == "sensor_msgs/msg/PointCloud2" and schema.encoding == "ros2msg"
            assert channel.message_encoding == "cdr" and channel.topic == "/radar/points"
            fields = {fl.name: fl for fl in msg.fields}
            assert all(fields[k].datatype == ROS_FLOAT32 and fields[k].count == 1 for k in fields)
            assert msg.height == 1 and msg.row_step == msg.point_step * msg.width
            assert msg.point_step > 4 * len(fields)  # padded layout, as real drivers write it
            dtype = np.dtype(
                {
                    "names": list(fields),
                    "formats": ["<f4"] * len(fields),
                    "offsets": [fl.offset for fl in fields.values()],
                    "itemsize": msg.point_step,
                }
            )
            arr = np.frombuffer(bytes(msg.data), dtype=dtype, count=msg.width)
            stamps.append(
                np.full(
                    msg.width,
                    msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec,
                    np.int64,
                )
            )
            points.append(np.arange(msg.width, dtype=np.int32))
            for k in cols:
                cols[k].append(arr[k])
            names = set(fields)
    return (
        np.concatenate(stamps),
        np.concatenate(points),
        {k: np.concatenate(v) for k, v in cols.items()},
        names,
    )


def test_campaign_yaml_loads_and_hides_target_offset(tiny):
    out, _ = tiny
    camp = load_campaign(out)
    assert camp.host == "host" and list(camp.targets) == ["m300"]
    dims = camp.targets["m300"].dims_m
    assert (dims.l, dims.w, dims.h) == (0.81, 0.67, 0.43)
    assert camp.radar.topic == "/radar/points" and camp.radar.clock_offset_s == 0.25
    assert camp.drones["m300"].clock_offset_s == 0.0  # the injected 0.4 s is not written
    gs = camp.ground_station
    assert (
        abs(gs.lat_deg - 55.6806) < 0.01 and abs(gs.lon_deg + 4.104) < 0.01 and 180 < gs.alt_m < 200
    )


def test_radar_mcap_matches_truth(tiny):
    out, _ = tiny
    for mcap_path in sorted((out / "radar").glob("*.mcap")):
        stamp, point, c, names = read_radar(mcap_path)
        assert {"x", "y", "z", "doppler", "power", "range", "alpha", "beta"} <= names
        truth = pl.read_parquet(out / "truth" / f"{mcap_path.stem}.parquet")
        assert truth.schema == {
            "stamp_ns": pl.Int64,
            "point": pl.Int32,
            "label": pl.String,
            "object": pl.String,
        }
        assert np.array_equal(truth["stamp_ns"].to_numpy(), stamp)
        assert np.array_equal(truth["point"].to_numpy(), point)
        assert set(truth["label"].unique()) <= set(CLASS_NAMES)
        rng = np.sqrt(c["x"] ** 2 + c["y"] ** 2 + c["z"] ** 2)
        assert np.allclose(rng, c["range"], atol=1e-3)
        az = np.degrees(np.arctan2(c["y"], c["x"]))
        el = np.degrees(np.arctan2(c["z"], np.hypot(c["x"], c["y"])))
        assert np.all(np.abs(az) <= 62.0) and np.all(np.abs(el) <= 17.0)  # ~120 x 30 deg FoV
        # Doppler quantised to the sensor's step
        step = 0.1
        assert np.allclose(c["doppler"] / step, np.round(c["doppler"] / step), atol=1e-3)
        assert np.all(np.diff(np.unique(stamp)) > 0)


def test_frame_rate_and_static_doppler_zero_in_hover(tiny):
    out, _ = tiny
    with open(out / "radar" / "tiny02_circuit.mcap", "rb") as f:
        stamps = np.array([m.log_time for _, _, m in make_reader(f).iter_messages()])
    hz = 1e9 / np.median(np.diff(stamps))
    assert 10.0 <= hz <= 20.0
    # the host hovers through the circuit scene: static ground reads exactly 0
    stamp, _, c, _ = read_radar(out / "radar" / "tiny02_circuit.mcap")
    truth = pl.read_parquet(out / "truth" / "tiny02_circuit.parquet")
    ground = truth["label"].to_numpy() == "ground"
    static = ground & (truth["object"].to_numpy() == "ground")
    assert static.sum() > 50 and np.mean(c["doppler"][static] == 0.0) > 0.99
    plane = truth["label"].to_numpy() == "airplane"
    assert np.median(np.abs(c["doppler"][plane])) > 5.0


def test_airdata_logs_real_format(tiny):
    out, _ = tiny
    for drone in ("host", "m300"):
        files = sorted((out / "flightlogs" / drone).glob("*.csv"))
        assert files, drone
        for path in files:
            header = path.read_text().splitlines()[0]
            assert header == REAL_AIRDATA_HEADER, path
            df = pl.read_csv(path, infer_schema_length=0)
            ms = df["time(millisecond)"].cast(pl.Int64).to_numpy()
            assert 80 <= np.median(np.diff(ms)) <= 120  # ~10 Hz
            when = df["datetime(utc)"].to_list()
            parsed = [dt.datetime.strptime(w, "%Y-%m-%d %H:%M:%S") for w in when]  # whole seconds
            assert parsed == sorted(parsed)
            lat = df["latitude"].cast(pl.Float64, strict=False)
            assert lat[0] is None  # before GPS lock
            good = lat.drop_nulls().filter(lat.drop_nulls() != 0.0)
            assert good.len() > 0.8 * df.height and abs(good.mean() - 55.6806) < 0.01
            heading = df[" compass_heading(degrees)"].cast(pl.Float64)
            assert heading.min() >= 0.0 and heading.max() < 360.0


def test_labels_regions_and_tiny_statistics(tiny):
    out, rep = tiny
    truth = pl.concat(
        [
            pl.read_parquet(p).with_columns(recording=pl.lit(p.stem))
            for p in sorted((out / "truth").glob("*.parquet"))
        ]
    )
    counts = truth.group_by("label").len()
    assert set(counts["label"]) == set(CLASS_NAMES)  # every class present
    assert rep["flight_s"] <= 60.0
    # manual labels: a subset of the Mini/infrastructure truth, with the right names
    labels = pl.concat(
        [
            pl.read_csv(
                p, schema={"stamp_ns": pl.Int64, "point": pl.Int32, "label": pl.String}
            ).with_columns(recording=pl.lit(p.stem))
            for p in sorted((out / "labels").glob("*.csv"))
        ]
    )
    j = labels.join(truth, on=["recording", "stamp_ns", "point"], how="left", suffix="_truth")
    assert j["label_truth"].null_count() == 0 and (j["label"] == j["label_truth"]).all()
    manual_truth = truth.filter(pl.col("label").is_in(["mini", "infrastructure"])).height
    assert 0.9 * manual_truth <= labels.height <= manual_truth
    # regions: RFC 7946 polygon in lon/lat around the runway, for airplanes
    fc = json.loads(next((out / "regions").glob("*.geojson")).read_text())
    assert fc["type"] == "FeatureCollection"
    feat = fc["features"][0]
    ring = feat["geometry"]["coordinates"][0]
    assert feat["geometry"]["type"] == "Polygon" and ring[0] == ring[-1]
    lon, lat = np.array(ring).T
    assert np.all(np.abs(lon + 4.104) < 0.05) and np.all(np.abs(lat - 55.68) < 0.01)
    props = feat["properties"]
    assert props["label"] == "airplane" and props["min_height_m"] < props["max_height_m"]
    # power per class: the M300 stronger than the Mini, the airplane strongest
    pw = rep["median_power_db"]
    assert pw["m300"] > pw["mini"]
    per = {r["recording"]: r for r in rep["recordings"]}
    assert per["tiny02_circuit"]["median_power_db"]["airplane"] > pw["m300"]


def test_same_seed_same_bytes(tiny, tmp_path):
    out, _ = tiny
    again = tmp_path / "again"
    simulate(
        SimulateParams(
            profile="tiny", seed=3, radar_clock_offset_s=0.25, target_clock_offset_s=0.4
        ),
        again,
        progress=False,
    )

    def digests(root: Path) -> dict[str, str]:
        return {
            str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*"))
            if p.is_file()
        }

    assert digests(out) == digests(again)
    other = tmp_path / "other"
    simulate(SimulateParams(profile="tiny", seed=4), other, progress=False)
    assert digests(other)["radar/tiny01_mixed.mcap"] != digests(out)["radar/tiny01_mixed.mcap"]


def test_same_bytes_whatever_blas_kernel_the_cpu_gets(tmp_path):
    """OpenBLAS picks its kernel by CPU; the float64 ranges and powers then differ in their
    last bits, and the campaign's bytes must not (the committed dvc.lock holds its hash).
    Two OpenBLAS kernels on this machine stand in for two CPUs (a quarter of the paper
    campaign: the tiny one happens to give the same last bits). The two are kernels this CPU
    can run: OpenBLAS forced onto an AVX-512 kernel dies of SIGILL on a CPU without AVX-512."""
    import os
    import subprocess
    import sys

    flags = set()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        line = next((x for x in cpuinfo.read_text().splitlines() if x.startswith("flags")), "")
        flags = set(line.split(":", 1)[-1].split())
    if "avx512f" in flags:
        kernels = ("HASWELL", "SKYLAKEX")
    elif {"avx2", "fma"} <= flags:
        kernels = ("SANDYBRIDGE", "HASWELL")  # AVX without FMA against AVX2 with it
    else:
        pytest.skip("this CPU runs neither pair of OpenBLAS kernels (no AVX2)")

    code = (
        "import sys; from pathlib import Path; "
        "from pipeline.core.base.params import SimulateParams; "
        "from pipeline.core.simulator.simulation import simulate; "
        "simulate(SimulateParams(profile='paper', duration_scale=0.25), Path(sys.argv[1]), "
        "progress=False)"
    )
    outs = {}
    for kernel in kernels:
        env = {**os.environ, "OPENBLAS_CORETYPE": kernel}
        subprocess.run([sys.executable, "-c", code, str(tmp_path / kernel)], env=env, check=True)
        outs[kernel] = {
            str(f.relative_to(tmp_path / kernel)): f.read_bytes()
            for f in sorted((tmp_path / kernel).rglob("*"))
            if f.is_file()
        }
    a, b = (outs[k] for k in kernels)
    assert a.keys() == b.keys()
    differ = [k for k in a if a[k] != b[k]]
    assert differ == []


@pytest.mark.parametrize(
    "bad, key",
    [
        ({"profile": "huge"}, "simulate.profile"),
        ({"duration_scale": -1.0}, "simulate.duration_scale"),
    ],
)
def test_bad_params_fail_before_writing(tmp_path, bad, key):
    with pytest.raises(ParamsError, match=key):
        parse_params({"simulate": bad})
    out = tmp_path / "never"
    (tmp_path / "params.yaml").write_text(yaml.safe_dump({"simulate": {**bad, "out": str(out)}}))
    res = subprocess.run(
        [sys.executable, "-m", "pipeline.stages.simulate"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
    )
    assert res.returncode != 0 and key in res.stderr
    assert not out.exists()


def test_x10_profile_is_ten_sorties_of_the_paper_campaign():
    from collections import Counter

    from pipeline.core.simulator.profiles import PAPER, PROFILES

    x10 = PROFILES["x10"]
    assert len({p.name for p in x10}) == len(x10) == 10 * len(PAPER)
    assert Counter(p.kind for p in x10) == Counter(
        {k: 10 * n for k, n in Counter(p.kind for p in PAPER).items()}
    )
    assert sum(p.duration_s for p in x10) == 10 * sum(p.duration_s for p in PAPER)
