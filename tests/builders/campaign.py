"""Raw campaigns: campaign.yaml, PointCloud2 frames, flight-log CSVs (airdata, DJI), label
boxes and regions; and the poses ingest_logs makes of the logs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl
import yaml

from builders import REPO
from pipeline.core.base import geo
from pipeline.core.base.files import write_manifest
from pipeline.core.inputs.flightlog import FEET_TO_M, MPH_TO_MPS
from pipeline.core.inputs.radar_mcap import pointcloud2_message, write_pointcloud2_mcap
from pipeline.core.inputs.recordings import campaign_recordings, set_recordings_text

T0 = 1_781_431_200_000_000_000  # 2026-06-14T10:00:00Z

TOPIC = "/radar/points"

CAMPAIGN = {
    "name": "test",
    "ground_station": {"lat_deg": 55.6806, "lon_deg": -4.1040, "alt_m": 190.0},
    "altitude_datum": "msl",
    "radar": {
        "topic": TOPIC,
        "mount": {"yaw_deg": 0.0, "pitch_deg": 0.0, "roll_deg": 0.0},
        "clock_offset_s": 0.0,
    },
    "drones": {
        "host": {"role": "host", "format": "airdata", "clock_offset_s": 0.0},
        "m300": {
            "role": "target",
            "class": "m300",
            "format": "dji-log-parser",
            "clock_offset_s": 0.0,
            "dims_m": {"l": 0.81, "w": 0.67, "h": 0.43},
        },
    },
}


ORIGIN = (55.6806, -4.1040, 190.0)


def airdata_campaign(name: str) -> dict:
    """A campaign.yaml with the defaults but for the radar's topic (TOPIC), the ground station
    at ORIGIN, a host and an M300 target that both fly Airdata logs."""
    return {
        "name": name,
        "ground_station": dict(zip(("lat_deg", "lon_deg", "alt_m"), ORIGIN)),
        "radar": {"topic": TOPIC},
        "drones": {
            "host": {"role": "host", "format": "airdata"},
            "m300": {
                "role": "target",
                "class": "m300",
                "format": "airdata",
                "dims_m": {"l": 0.81, "w": 0.67, "h": 0.43},
            },
        },
    }


def write_circuit_region(camp: Path, e: tuple, n: tuple, heights_m: tuple) -> Path:
    """camp/regions/circuit.geojson: the airplane circuit, an ENU rectangle `e` x `n` (m from
    ORIGIN) between `heights_m`, for returns moving at 5 m/s or more."""
    lat, lon, _ = geo.enu_to_geodetic(
        np.array([e[0], e[1], e[1], e[0], e[0]], float),
        np.array([n[0], n[0], n[1], n[1], n[0]], float),
        np.zeros(5),
        ORIGIN,
    )
    properties = {
        "label": "airplane",
        "min_height_m": heights_m[0],
        "max_height_m": heights_m[1],
        "min_abs_doppler_mps": 5,
    }
    feature = {
        "type": "Feature",
        "geometry": {"type": "Polygon", "coordinates": [list(map(list, zip(lon, lat)))]},
        "properties": properties,
    }
    path = camp / "regions" / "circuit.geojson"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [feature]}))
    return path


def write_ingest_poses(root: Path, poses: pl.DataFrame, stage: str = "ingest_logs") -> Path:
    """processed/ingest/poses under `root` as ingest_logs leaves it, from `poses` (drone,
    t_utc_ns and e, n, u from ORIGIN): geodetic positions added, attitudes level."""
    lat, lon, alt = geo.enu_to_geodetic(poses["e"], poses["n"], poses["u"], ORIGIN)
    out = root / "processed" / "ingest" / "poses"
    out.mkdir(parents=True, exist_ok=True)
    poses.with_columns(
        lat_deg=lat, lon_deg=lon, alt_m=alt, yaw_deg=0.0, pitch_deg=0.0, roll_deg=0.0
    ).write_parquet(out / "poses.parquet")
    write_manifest(out, stage)
    return out


CAMPAIGN_YAML = """\
name: strathaven-sim
ground_station: {lat_deg: 55.6806, lon_deg: -4.1040, alt_m: 190.0}
altitude_datum: msl
radar:
  topic: /radar/points
  mount: {yaw_deg: 0.0, pitch_deg: 0.0, roll_deg: 0.0}
  clock_offset_s: 0.25
drones:
  host:
    role: host
    format: airdata
    clock_offset_s: 0.0
  m300:
    role: target
    class: m300
    format: airdata
    clock_offset_s: 1.5
    dims_m: {l: 0.81, w: 0.67, h: 0.43}
"""


BOXES_YAML = """\
- class: mini
  t_start: "2026-06-14T10:00:03.5Z"
  t_end: "2026-06-14T10:00:09Z"
  frame: enu
  center: [12.0, 40.5, 18.0]
  size: [4.0, 3.0, 2.0]
  yaw_deg: 30.0
  min_abs_doppler_mps: 0.3
  name: mini-pass-1
- class: airplane
  t_start: "2026-06-14T10:01:00Z"
  t_end: "2026-06-14T10:01:30.25Z"
  frame: radar
  center: [150.0, -3.5, 20.0]
  size: [30.0, 30.0, 10.0]
  yaw_deg: 0.0
"""


def box(t_start: str, t_end: str, **kw) -> dict:
    """One box of a labels/<recording>.boxes.yaml from `t_start` to `t_end` (RFC 3339): a
    mini, 4 x 2 x 2 m at the ENU origin and unrotated, but for what `kw` changes."""
    return {
        "class": "mini",
        "t_start": t_start,
        "t_end": t_end,
        "frame": "enu",
        "center": [0.0, 0.0, 0.0],
        "size": [4.0, 2.0, 2.0],
        "yaw_deg": 0.0,
        **kw,
    }


def random_frames(n_frames=5, seed=0, names=("x", "y", "z", "doppler", "power"), **kw):
    """Random PointCloud2 messages 50 ms apart from T0 (0 to 6 returns each), and the
    (stamp, {field: values}) of each."""
    rng = np.random.default_rng(seed)
    msgs, truth = [], []
    for i in range(n_frames):
        k = int(rng.integers(0, 7))
        pts = {nm: rng.normal(size=k).astype(np.float32) * 20 for nm in names}
        stamp = T0 + i * 50_000_000 + int(rng.integers(0, 1000))
        msgs.append(pointcloud2_message(stamp, pts, **kw))
        truth.append((stamp, pts))
    return msgs, truth


def airdata_csv(path, t0_ns, n=50, imperial=False, jitter_ms=0, seed=0, leading_rows_no_fix=0):
    """An Airdata flight-log CSV at `path` (metric or imperial units); the fixes it holds."""
    rng = np.random.default_rng(seed)
    unit = "feet" if imperial else "meters"
    spd = "mph" if imperial else "m/s"
    lines = [
        f"time(millisecond),datetime(utc), latitude, longitude,height_above_takeoff({unit}),"
        f"altitude_above_seaLevel({unit}), speed({spd}), compass_heading(degrees), pitch(degrees),"
        f" roll(degrees),isPhoto"
    ]
    tms = np.arange(n) * 100 + (rng.integers(-jitter_ms, jitter_ms + 1, n) if jitter_ms else 0)
    tms = np.maximum.accumulate(np.maximum(tms, 0))
    truth = []
    for i, ms in enumerate(tms):
        t = t0_ns + int(ms) * 1_000_000
        dt = (
            np.datetime64(t // 10**9 * 10**9, "ns")
            .astype("datetime64[s]")
            .item()
            .strftime("%Y-%m-%d %H:%M:%S")
        )
        lat, lon, alt, hgt, v = (
            55.6806 + i * 1e-6,
            -4.104 + i * 2e-6,
            230.0 + i * 0.1,
            40.0 + i * 0.1,
            5.0,
        )
        if i < leading_rows_no_fix:
            lines.append(f"{ms},{dt},{'' if i % 2 else 0},{'' if i % 2 else 0},0,,0,0,0,0,0")
            continue
        k = (1 / FEET_TO_M) if imperial else 1.0
        kv = (1 / MPH_TO_MPS) if imperial else 1.0
        lines.append(
            f"{ms},{dt},{lat:.8f},{lon:.8f},{hgt * k:.4f},{alt * k:.4f},{v * kv:.4f},"
            f"{(350 + i) % 360},1.5,-2.0,0"
        )
        truth.append((t, lat, lon, alt, hgt, v, (350 + i) % 360))
    path.write_text("\n".join(lines) + "\n")
    return truth


def dji_csv(path, rows, legacy=False):
    """A dji-log-parser CSV at `path` of (t_ns, lat, lon, alt, yaw) rows."""
    lat_name = "OSD.lalitude" if legacy else "OSD.latitude"
    lines = [
        f"CUSTOM.dateTime,{lat_name},OSD.longitude,OSD.height,OSD.altitude,OSD.yaw,OSD.pitch,OSD.roll"
    ]
    for t, lat, lon, alt, yaw in rows:
        iso = (
            np.datetime64(t, "ns")
            .astype("datetime64[ms]")
            .item()
            .strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3]
            + "Z"
        )
        lines.append(f"{iso},{lat},{lon},{alt - 190:.3f},{alt:.3f},{yaw},0.5,0.25")
    path.write_text("\n".join(lines) + "\n")


def write_campaign(tmp_path, radar=None):
    """A raw campaign in tmp_path/camp: CAMPAIGN, two recordings (or `radar`: name ->
    messages), a host and an M300 flight log."""
    camp = tmp_path / "camp"
    (camp / "radar").mkdir(parents=True, exist_ok=True)
    (camp / "campaign.yaml").write_text(yaml.safe_dump(CAMPAIGN))
    if radar is None:
        radar = {"rec_a": random_frames(6, seed=10)[0], "rec_b": random_frames(4, seed=11)[0]}
    for name, msgs in radar.items():
        write_pointcloud2_mcap(camp / "radar" / f"{name}.mcap", msgs)
    for drone in ("host", "m300"):
        (camp / "flightlogs" / drone).mkdir(parents=True, exist_ok=True)
    airdata_csv(camp / "flightlogs/host/host.csv", T0 - 2 * 10**9, n=60, leading_rows_no_fix=2)
    dji_csv(
        camp / "flightlogs/m300/m300.csv",
        [(T0 + i * 100_000_000, 55.681 + i * 1e-6, -4.103, 220.0, 90.0) for i in range(30)],
    )
    return camp


def minimal_campaign(tmp_path: Path) -> Path:
    """The smallest campaign folder the parameter checks accept (one empty recording)."""
    c = tmp_path / "camp"
    (c / "radar").mkdir(parents=True)
    (c / "radar" / "rec_a.mcap").write_bytes(b"")
    (c / "campaign.yaml").write_text(
        yaml.safe_dump(
            {
                "name": "t",
                "ground_station": {"lat_deg": 55.0, "lon_deg": -4.0, "alt_m": 100.0},
                "radar": {"topic": "/radar"},
                "drones": {"h": {"role": "host", "format": "airdata"}},
            }
        )
    )
    return c


def campaign_params(tmp_path: Path, campaign: Path, **sync) -> Path:
    """The repository's params.yaml for `campaign` (its recordings listed), sync changed."""
    text = (REPO / "params.yaml").read_text()
    text = set_recordings_text(text, campaign_recordings(campaign))
    params = yaml.safe_load(text)
    params["data"]["campaign"] = str(campaign)
    params["sync"].update(sync)
    out = tmp_path / "params.yaml"
    out.write_text(yaml.safe_dump(params, sort_keys=False))
    return out


def host_state(t):
    """The host drone on a circle at time t (s): ENU position and attitude."""
    return {
        "e": 10 * np.cos(0.05 * t),
        "n": 10 * np.sin(0.05 * t),
        "u": 40 + np.sin(0.2 * t),
        "yaw": np.mod(350 + 3 * t, 360),
        "pitch": 3 * np.sin(0.3 * t),
        "roll": 2 * np.cos(0.2 * t),
    }


def dji_csv_from_state(path, t_log_s, state, yaw=None):
    """A dji-log-parser CSV at `path` of a drone's `state` at log times t_log_s."""
    s = state(t_log_s)
    lat, lon, alt = geo.enu_to_geodetic(s["e"], s["n"], s["u"], ORIGIN)
    iso = [
        np.datetime64(T0 + int(round(t * 1000)) * 1_000_000, "ns")
        .astype("datetime64[ms]")
        .item()
        .strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3]
        + "Z"
        for t in t_log_s
    ]
    df = pl.DataFrame(
        {
            "CUSTOM.dateTime": iso,
            "OSD.latitude": lat,
            "OSD.longitude": lon,
            "OSD.altitude": alt,
            "OSD.yaw": s.get("yaw", np.zeros_like(t_log_s)),
            "OSD.pitch": s.get("pitch", np.zeros_like(t_log_s)),
            "OSD.roll": s.get("roll", np.zeros_like(t_log_s)),
        }
    )
    df.write_csv(path, float_precision=10)


def yaml_bomb(is_list: bool) -> bytes:
    """A YAML alias bomb (10**9 nodes once expanded), as a list item or under a key."""
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 9)]
    if is_list:
        return b"\n- " + "\n  ".join(lines).encode() + b"\n"
    return b"\nbomb:\n  " + "\n  ".join(lines).encode() + b"\n"
