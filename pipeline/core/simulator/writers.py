"""Writers for the simulated campaign, each in the real-world format DATA_FORMATS.md names.

- radar: MCAP (``mcap`` writer), ROS 2 ``sensor_msgs/msg/PointCloud2`` in CDR with a ros2msg
  schema, a padded point layout (PCL ``EIGEN_ALIGN16`` style). The CDR bytes are assembled here
  with numpy (one message per radar frame in a tight loop); tests decode them independently
  with ``mcap_ros2``.
- flight logs: the Airdata UAV CSV export (metric header, leading spaces included).
- labels CSV, GeoJSON regions, truth Parquet, campaign.yaml.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import polars as pl
import yaml
from mcap.writer import CompressionType, Writer

from pipeline.core.base.files import atomic_file, write_parquet, write_text
from pipeline.core.inputs.radar_mcap import POINTCLOUD2_MSGDEF

FLOAT32 = 7
# Padded point struct: xyz in a 16-byte block (as PCL's PointXYZ + EIGEN_ALIGN16), then the
# radar fields, the whole struct padded to a multiple of 16 bytes.
POINT_FIELDS: tuple[tuple[str, int], ...] = (
    ("x", 0),
    ("y", 4),
    ("z", 8),
    ("doppler", 16),
    ("power", 20),
    ("range", 24),
    ("alpha", 28),
    ("beta", 32),
)
POINT_STEP = 48
POINT_DTYPE = np.dtype(
    {
        "names": [n for n, _ in POINT_FIELDS],
        "formats": ["<f4"] * len(POINT_FIELDS),
        "offsets": [o for _, o in POINT_FIELDS],
        "itemsize": POINT_STEP,
    }
)
FRAME_ID = "radar"


def _cdr_string(s: str, pos: int) -> tuple[bytes, int]:
    """CDR string at stream position ``pos`` (after the 4-byte encapsulation header)."""
    pad = (-pos) % 4
    raw = s.encode() + b"\0"
    out = b"\0" * pad + struct.pack("<I", len(raw)) + raw
    return out, pos + len(out)


def _pointcloud_parts() -> tuple[bytes, bytes]:
    """CDR bytes of a PointCloud2 between the header stamp and the data length (fixed here).

    Returns (after_stamp, fields_block) where after_stamp starts at stream offset 8.
    """
    pos = 8  # sec + nanosec
    frame, pos = _cdr_string(FRAME_ID, pos)
    body = frame
    # height (uint32) is 1; width is per message, so it is written by the caller.
    pad = (-pos) % 4
    body += b"\0" * pad
    pos += pad
    return body, pos


class PointCloudMcapWriter:
    """Writes one PointCloud2 message per radar frame; deterministic bytes for equal input."""

    def __init__(self, path: Path, topic: str):
        self._f = open(path, "wb")
        self._w = Writer(self._f, compression=CompressionType.ZSTD, chunk_size=4 * 1024 * 1024)
        self._w.start(profile="ros2", library="pipeline.simulate")
        sid = self._w.register_schema(
            "sensor_msgs/msg/PointCloud2", "ros2msg", POINTCLOUD2_MSGDEF.encode()
        )
        self._ch = self._w.register_channel(topic, "cdr", sid)
        self._head, pos = _pointcloud_parts()
        # Stream position of `height` is `pos`; height, width, then the fields sequence.
        self._pos_height = pos
        fields = struct.pack("<I", len(POINT_FIELDS))
        p = pos + 8 + 4
        for name, off in POINT_FIELDS:
            s, p = _cdr_string(name, p)
            fields += s
            pad = (-p) % 4
            fields += b"\0" * pad
            p += pad
            fields += struct.pack("<I", off) + struct.pack("<B", FLOAT32)
            p += 5
            pad = (-p) % 4
            fields += b"\0" * pad + struct.pack("<I", 1)
            p += pad + 4
        # is_bigendian (bool), then point_step (aligned 4), row_step, data length.
        fields += b"\0"
        p += 1
        pad = (-p) % 4
        fields += b"\0" * pad
        p += pad
        self._fields = fields
        self._seq = 0

    def write(self, stamp_ns: int, points: np.ndarray) -> None:
        """``points``: a structured array of POINT_DTYPE (one radar frame)."""
        n = len(points)
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        data = points.tobytes()
        msg = b"".join(
            (
                b"\x00\x01\x00\x00",
                struct.pack("<iI", sec, nsec),
                self._head,
                struct.pack("<II", 1, n),
                self._fields,
                struct.pack("<III", POINT_STEP, POINT_STEP * n, len(data)),
                data,
                b"\x01",  # is_dense
            )
        )
        self._w.add_message(
            self._ch,
            log_time=int(stamp_ns),
            data=msg,
            publish_time=int(stamp_ns),
            sequence=self._seq,
        )
        self._seq += 1

    def close(self) -> None:
        self._w.finish()
        self._f.close()


def write_radar_mcap(
    path: Path,
    topic: str,
    frame_stamps_ns: np.ndarray,
    frame_of_point: np.ndarray,
    cols: dict[str, np.ndarray],
) -> None:
    """Write every frame (empty ones too) of one recording; points sorted by frame already."""
    pts = np.zeros(len(frame_of_point), dtype=POINT_DTYPE)
    for name, _ in POINT_FIELDS:
        pts[name] = cols[name]
    bounds = np.searchsorted(frame_of_point, np.arange(len(frame_stamps_ns) + 1))
    w = PointCloudMcapWriter(path, topic)
    try:
        for k, stamp in enumerate(frame_stamps_ns.tolist()):
            w.write(stamp, pts[bounds[k] : bounds[k + 1]])
    finally:
        w.close()


# The Airdata CSV export header (metric), as real exports spell it, leading spaces included.
AIRDATA_HEADER: tuple[str, ...] = (
    "time(millisecond)",
    "datetime(utc)",
    "latitude",
    "longitude",
    "height_above_takeoff(meters)",
    "height_above_ground_at_drone_location(meters)",
    "ground_elevation_at_drone_location(meters)",
    "altitude_above_seaLevel(meters)",
    "height_sonar(meters)",
    "speed(m/s)",
    "distance(meters)",
    "mileage(meters)",
    "satellites",
    "gpslevel",
    "voltage(v)",
    "max_altitude(meters)",
    "max_ascent(meters)",
    "max_speed(m/s)",
    "max_distance(meters)",
    " xSpeed(m/s)",
    " ySpeed(m/s)",
    " zSpeed(m/s)",
    " compass_heading(degrees)",
    " pitch(degrees)",
    " roll(degrees)",
    "isPhoto",
    "isVideo",
    "rc_elevator",
    "rc_aileron",
    "rc_throttle",
    "rc_rudder",
    "rc_elevator(percent)",
    "rc_aileron(percent)",
    "rc_throttle(percent)",
    "rc_rudder(percent)",
    "gimbal_heading(degrees)",
    "gimbal_pitch(degrees)",
    "gimbal_roll(degrees)",
    "battery_percent",
    "voltageCell1",
    "voltageCell2",
    "voltageCell3",
    "voltageCell4",
    "voltageCell5",
    "voltageCell6",
    "current(A)",
    "battery_temperature(c)",
    "altitude(meters)",
    "ascent(meters)",
    "flycStateRaw",
    "flycState",
    "message",
)


def write_airdata_csv(path: Path, cols: dict[str, np.ndarray | list]) -> None:
    """Write an Airdata CSV; ``cols`` maps header names to columns (missing ones are blank)."""
    n = len(cols["time(millisecond)"])
    data = {}
    for name in AIRDATA_HEADER:
        v = cols.get(name)
        if v is None:
            data[name] = pl.Series(name, [None] * n, dtype=pl.String)
        elif isinstance(v, np.ndarray) and v.dtype.kind == "f":
            data[name] = pl.Series(name, v + 0.0)  # no "-0.0" in the export
        else:
            data[name] = pl.Series(name, v)
    df = pl.DataFrame(data)
    with atomic_file(path) as tmp:
        df.write_csv(tmp, null_value="", line_terminator="\n")


def write_labels_csv(
    path: Path, stamp_ns: np.ndarray, point: np.ndarray, label: np.ndarray
) -> None:
    df = pl.DataFrame(
        {
            "stamp_ns": pl.Series(stamp_ns.astype(np.int64), dtype=pl.Int64),
            "point": pl.Series(point.astype(np.int32), dtype=pl.Int32),
            "label": pl.Series(list(label), dtype=pl.String),
        }
    )
    with atomic_file(path) as tmp:
        df.write_csv(tmp, line_terminator="\n")


def write_truth(path: Path, stamp_ns, point, label, obj) -> None:
    df = pl.DataFrame(
        {
            "stamp_ns": pl.Series(np.asarray(stamp_ns, np.int64), dtype=pl.Int64),
            "point": pl.Series(np.asarray(point, np.int32), dtype=pl.Int32),
            "label": pl.Series(label, dtype=pl.String),
            "object": pl.Series(obj, dtype=pl.String),
        }
    )
    write_parquet(df, path)


def write_geojson(path: Path, features: list[dict]) -> None:
    fc = {"type": "FeatureCollection", "features": features}
    write_text(json.dumps(fc, indent=2) + "\n", path)


def write_campaign_yaml(path: Path, campaign: dict) -> None:
    write_text(yaml.safe_dump(campaign, sort_keys=False), path)
