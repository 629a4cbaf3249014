"""Read radar recordings: ROS 2 ``sensor_msgs/msg/PointCloud2`` messages in MCAP files.

The MCAP container is read with the ``mcap`` reader (CRCs validated, message count checked
against the file's summary). Each message's CDR payload is decoded by a small fast path
that reads only the PointCloud2 header fields (stamp, height, width, fields, point_step,
row_step, data); its layout is cross-checked with the ``mcap_ros2`` decoder on the first
message of every new layout, and anything the fast path does not recognise is decoded by
``mcap_ros2``. Measured on 72k messages: ``mcap_ros2`` decoding costs ~39 us a message on
top of ~9 us for the container, the fast path ~4 us, which keeps ingest near its I/O floor.

Point bytes of all messages sharing one layout are joined once and viewed through one
numpy structured dtype whose offsets come from ``msg.fields`` and whose itemsize is
``point_step`` (padded layouts are the norm); no Python loop over points.
"""

from __future__ import annotations

import io
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from pipeline.core.schema import RADAR_FIELD_ALIASES, RADAR_FIELDS

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
MCAP_MAGIC = b"\x89MCAP0\r\n"

# The full ros2msg definition of PointCloud2 with its dependencies, as `ros2 bag` writes it
# (used by tests and anything that writes recordings with mcap_ros2.writer).
POINTCLOUD2_MSGDEF = """\
# This message holds a collection of N-dimensional points, which may
# contain additional information such as normals, intensity, etc.
std_msgs/Header header
uint32 height
uint32 width
PointField[] fields
bool    is_bigendian
uint32  point_step
uint32  row_step
uint8[] data
bool is_dense
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: sensor_msgs/PointField
uint8 INT8    = 1
uint8 UINT8   = 2
uint8 INT16   = 3
uint8 UINT16  = 4
uint8 INT32   = 5
uint8 UINT32  = 6
uint8 FLOAT32 = 7
uint8 FLOAT64 = 8
string name
uint32 offset
uint8  datatype
uint32 count
"""

# PointField.datatype -> numpy scalar type.
_POINTFIELD_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_POINTFIELD_NAMES = {
    1: "INT8",
    2: "UINT8",
    3: "INT16",
    4: "UINT16",
    5: "INT32",
    6: "UINT32",
    7: "FLOAT32",
    8: "FLOAT64",
}
# Required fields must be floating point (the contract says FLOAT32; FLOAT64 is accepted).
_FLOAT_TYPES = (7, 8)


class RadarFileError(ValueError):
    """A radar recording that does not follow DATA_FORMATS.md (the message names the file)."""


@dataclass(frozen=True)
class Layout:
    """The point struct of a PointCloud2: its fields, byte order and stride."""

    fields: tuple[tuple[str, int, int, int], ...]  # (name, offset, datatype, count)
    is_bigendian: bool
    point_step: int


@dataclass
class RadarRecording:
    """Every point of one recording, in file message order (not yet sorted)."""

    path: Path
    stamp_ns: np.ndarray  # (M,) int64, one per message
    n_points: np.ndarray  # (M,) int64, width * height per message
    columns: dict[str, np.ndarray]  # RADAR_FIELDS -> (N,) float32, messages concatenated
    field_names: dict[str, str] = field(default_factory=dict)  # contract name -> name found
    layouts: int = 0
    summary_message_count: int | None = None


def _pad4(pos: int) -> int:
    # CDR aligns relative to the end of the 4-byte encapsulation header.
    return pos + (-(pos - 4)) % 4


class _FastDecoder:
    """Decode just enough of a CDR PointCloud2 payload; None when it is not plain CDR."""

    def __init__(self) -> None:
        self._block: bytes | None = None  # raw bytes of the last fields..point_step block
        self._layout: Layout | None = None
        self._endian = "<"

    def decode(self, buf: bytes):
        if len(buf) < 24 or buf[0] != 0 or buf[1] not in (0, 1):
            return None
        e = "<" if buf[1] == 1 else ">"
        sec, nsec, flen = struct.unpack_from(e + "iII", buf, 4)
        pos = _pad4(16 + flen)
        height, width = struct.unpack_from(e + "II", buf, pos)
        pos += 8
        block_start = pos
        block = self._block
        if block is not None and self._endian == e and buf.startswith(block, block_start):
            layout = self._layout
            pos = block_start + len(block)
        else:
            (nfields,) = struct.unpack_from(e + "I", buf, pos)
            pos += 4
            fields = []
            for _ in range(nfields):
                (slen,) = struct.unpack_from(e + "I", buf, pos)
                name = buf[pos + 4 : pos + 4 + slen].rstrip(b"\x00").decode("utf-8")
                pos = _pad4(pos + 4 + slen)
                (offset,) = struct.unpack_from(e + "I", buf, pos)
                datatype = buf[pos + 4]
                pos = _pad4(pos + 5)
                (count,) = struct.unpack_from(e + "I", buf, pos)
                pos += 4
                fields.append((name, int(offset), int(datatype), int(count)))
            is_bigendian = bool(buf[pos])
            pos = _pad4(pos + 1)
            (point_step,) = struct.unpack_from(e + "I", buf, pos)
            pos += 4
            layout = Layout(tuple(fields), is_bigendian, int(point_step))
            self._block = bytes(buf[block_start:pos])
            self._layout = layout
            self._endian = e
        row_step, dlen = struct.unpack_from(e + "II", buf, pos)
        pos += 8
        if pos + dlen > len(buf):
            raise ValueError(
                f"data array of {dlen} bytes runs past the end of the message "
                f"({len(buf) - pos} bytes left)"
            )
        data = buf[pos : pos + dlen]
        return sec * 1_000_000_000 + nsec, int(height), int(width), layout, int(row_step), data


def _decoded_to_tuple(msg):
    """Same tuple as _FastDecoder.decode, from an mcap_ros2 decoded PointCloud2."""
    layout = Layout(
        tuple((f.name, int(f.offset), int(f.datatype), int(f.count)) for f in msg.fields),
        bool(msg.is_bigendian),
        int(msg.point_step),
    )
    stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return stamp, int(msg.height), int(msg.width), layout, int(msg.row_step), bytes(msg.data)


def _resolve_fields(layout: Layout, path: Path, stamp_ns: int) -> dict[str, tuple[str, int, int]]:
    """Contract field name -> (name found, offset, datatype); loud when one is missing."""
    by_name = {f[0]: f for f in layout.fields}
    present = [f"{f[0]}:{_POINTFIELD_NAMES.get(f[2], f[2])}@{f[1]}" for f in layout.fields]
    out = {}
    for want in RADAR_FIELDS:
        found = [a for a in RADAR_FIELD_ALIASES[want] if a in by_name]
        if not found:
            raise RadarFileError(
                f"{path}: PointCloud2 at stamp {stamp_ns} has no field {want!r} "
                f"(accepted spellings {list(RADAR_FIELD_ALIASES[want])}); fields present: {present}"
            )
        name, offset, datatype, count = by_name[found[0]]
        if datatype not in _FLOAT_TYPES or count != 1:
            raise RadarFileError(
                f"{path}: field {name!r} at stamp {stamp_ns} is "
                f"{_POINTFIELD_NAMES.get(datatype, datatype)}"
                f" x{count}; expected one FLOAT32"
            )
        size = np.dtype(_POINTFIELD_DTYPES[datatype]).itemsize
        if offset + size > layout.point_step:
            raise RadarFileError(
                f"{path}: field {name!r} at offset {offset} does not fit point_step "
                f"{layout.point_step} (stamp {stamp_ns})"
            )
        out[want] = (name, offset, datatype)
    return out


def _struct_dtype(layout: Layout, resolved: dict[str, tuple[str, int, int]]) -> np.dtype:
    order = ">" if layout.is_bigendian else "<"
    return np.dtype(
        {
            "names": list(resolved),
            "formats": [order + _POINTFIELD_DTYPES[dt] for _, _, dt in resolved.values()],
            "offsets": [off for _, off, _ in resolved.values()],
            "itemsize": layout.point_step,
        }
    )


def _check_container(path: Path, buf: bytes) -> None:
    if not buf.startswith(MCAP_MAGIC):
        raise RadarFileError(f"{path}: not an MCAP file (bad magic {buf[:8]!r})")
    if len(buf) < 2 * len(MCAP_MAGIC) + 20 or not buf.endswith(MCAP_MAGIC):
        raise RadarFileError(
            f"{path}: truncated or corrupt MCAP ({len(buf)} bytes, no closing magic/footer); "
            "refusing to ingest a partial recording"
        )


def _scan_channels(path: Path, buf: bytes) -> tuple[dict, dict]:
    from mcap.records import Channel, Schema
    from mcap.stream_reader import StreamReader

    channels, schemas = {}, {}
    try:
        for record in StreamReader(io.BytesIO(buf), skip_magic=False, emit_chunks=False).records:
            if isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Schema):
                schemas[record.id] = record
    except Exception as exc:  # noqa: BLE001 - any parse failure is a corrupt file
        raise RadarFileError(f"{path}: corrupt MCAP: {type(exc).__name__}: {exc}") from None
    return channels, schemas


def read_radar_mcap(path: str | Path, topic: str) -> RadarRecording:
    """Every PointCloud2 on ``topic`` in one MCAP file, as concatenated float32 columns.

    Loud on: a missing topic (lists the topics present), a wrong message type, a missing or
    non-float field (lists the fields present), data shorter than width*height*point_step,
    and a truncated or corrupt file (never a silently shorter table).
    """
    path = Path(path)
    buf = path.read_bytes()
    _check_container(path, buf)
    try:
        reader = make_reader(
            io.BytesIO(buf), validate_crcs=True, decoder_factories=[DecoderFactory()]
        )
        summary = reader.get_summary()
    except (McapError, struct.error, ValueError, EOFError) as exc:
        raise RadarFileError(f"{path}: corrupt MCAP summary: {exc}") from None
    if summary is not None:
        channels, schemas = summary.channels, summary.schemas
    else:  # legal but rare: no summary section, so scan the records for channels and schemas
        channels, schemas = _scan_channels(path, buf)
    topics = {ch.topic: ch for ch in channels.values()}
    if topic not in topics:
        raise RadarFileError(
            f"{path}: no topic {topic!r} (campaign.yaml radar.topic); "
            f"topics present: {sorted(topics)}"
        )
    channel = topics[topic]
    schema = schemas.get(channel.schema_id)
    if (
        schema is None
        or schema.name not in (POINTCLOUD2, "sensor_msgs/PointCloud2")
        or channel.message_encoding != "cdr"
    ):
        raise RadarFileError(
            f"{path}: topic {topic!r} carries {schema.name if schema else None!r} "
            f"({channel.message_encoding}); expected {POINTCLOUD2} (cdr)"
        )
    expected_count = None
    if summary is not None and summary.statistics is not None:
        expected_count = summary.statistics.channel_message_counts.get(channel.id)
    ros2_decode = DecoderFactory().decoder_for("cdr", schema)

    fast = _FastDecoder()
    last_layout, last_lid = None, None
    stamps: list[int] = []
    counts: list[int] = []
    layout_ids: list[int] = []
    chunks: list[bytes] = []
    layouts: dict[Layout, int] = {}
    resolved: list[dict] = []
    try:
        for _, _, message in reader.iter_messages(topics=[topic], log_time_order=False):
            raw = message.data
            try:
                dec = fast.decode(raw)
            except (struct.error, ValueError, UnicodeDecodeError):
                dec = None
            if dec is None:  # not plain CDR, or malformed for the fast path: the reference decoder
                try:
                    dec = _decoded_to_tuple(ros2_decode(raw))
                except Exception as exc:  # noqa: BLE001 - any decoder failure is a corrupt message
                    raise RadarFileError(
                        f"{path}: message {len(stamps)} (log_time {message.log_time}) "
                        f"is not a decodable PointCloud2: {exc}"
                    ) from None
            stamp, height, width, layout, row_step, data = dec
            # The fast decoder hands back the same Layout object while the layout repeats.
            lid = last_lid if layout is last_layout else layouts.get(layout)
            if lid is None:
                ref = _decoded_to_tuple(ros2_decode(raw))
                if ref[:5] != dec[:5] or ref[5] != bytes(data):
                    raise RadarFileError(
                        f"{path}: fast CDR decode disagrees with mcap_ros2 at stamp {stamp}"
                    )
                resolved.append(_resolve_fields(layout, path, stamp))
                lid = layouts[layout] = len(layouts)
            last_layout, last_lid = layout, lid
            n = height * width
            need = (height - 1) * row_step + width * layout.point_step if n else 0
            if len(data) < need or (n and row_step < width * layout.point_step):
                raise RadarFileError(
                    f"{path}: PointCloud2 at stamp {stamp} has {len(data)} data bytes, expected "
                    f"{need} (height {height} x width {width}, point_step {layout.point_step}, "
                    f"row_step {row_step}): corrupt message"
                )
            if height > 1 and row_step != width * layout.point_step:
                # Rows padded beyond width * point_step: keep each row's points only.
                row_bytes = width * layout.point_step
                data = b"".join(
                    [data[r * row_step : r * row_step + row_bytes] for r in range(height)]
                )
            elif len(data) != n * layout.point_step:
                data = data[: n * layout.point_step]
            stamps.append(stamp)
            counts.append(n)
            layout_ids.append(lid)
            chunks.append(data)
    except RadarFileError:
        raise
    except (McapError, struct.error, ValueError, EOFError, KeyError) as exc:
        raise RadarFileError(
            f"{path}: corrupt MCAP after {len(stamps)} messages: {type(exc).__name__}: {exc}"
        ) from None
    except Exception as exc:  # zstd/lz4 decompression errors have library-specific types
        raise RadarFileError(
            f"{path}: corrupt MCAP after {len(stamps)} messages: {type(exc).__name__}: {exc}"
        ) from None
    if expected_count is not None and expected_count != len(stamps):
        raise RadarFileError(
            f"{path}: read {len(stamps)} messages on {topic!r} but the summary "
            f"says {expected_count}: corrupt or truncated recording"
        )

    stamp_arr = np.asarray(stamps, dtype=np.int64)
    count_arr = np.asarray(counts, dtype=np.int64)
    lid_arr = np.asarray(layout_ids, dtype=np.int64)
    total = int(count_arr.sum())
    columns = {name: np.empty(total, dtype=np.float32) for name in RADAR_FIELDS}
    starts = np.concatenate([[0], np.cumsum(count_arr)[:-1]]) if len(count_arr) else count_arr
    for layout, lid in layouts.items():
        members = np.flatnonzero(lid_arr == lid)
        blob = b"".join([chunks[i] for i in members])
        view = np.frombuffer(blob, dtype=_struct_dtype(layout, resolved[lid]))
        # Destination rows of this layout's points, in message order.
        if len(layouts) == 1:
            dest = slice(None)
        else:
            c = count_arr[members]
            dest = np.repeat(
                starts[members] - np.concatenate([[0], np.cumsum(c)[:-1]]), c
            ) + np.arange(int(c.sum()))
        for name in RADAR_FIELDS:
            columns[name][dest] = view[name]
    field_names = {}
    for r in resolved:
        for want, (found, _, _) in r.items():
            field_names.setdefault(want, found)
    return RadarRecording(
        path=path,
        stamp_ns=stamp_arr,
        n_points=count_arr,
        columns=columns,
        field_names=field_names,
        layouts=len(layouts),
        summary_message_count=expected_count,
    )


def pointcloud2_message(
    stamp_ns: int,
    points: dict[str, np.ndarray],
    *,
    point_step: int | None = None,
    offsets: dict[str, int] | None = None,
    frame_id: str = "radar",
    extra_fields: tuple[tuple[str, int, int], ...] = (),
) -> dict:
    """A PointCloud2 message dict for the CDR encoder (mcap_ros2) from columns.

    Floating-point columns are written as FLOAT32; integer columns (uint8, uint32, ...) keep
    their type. ``offsets`` defaults to the columns packed in the order given, each aligned to
    its size; ``point_step`` defaults to that size rounded up to 4 bytes. ``extra_fields`` are
    (name, offset, datatype) declared but left zero.
    """
    names = list(points)
    n = len(next(iter(points.values()))) if points else 0
    fmt = {}
    for nm in names:
        kind = np.asarray(points[nm]).dtype
        fmt[nm] = "<f4" if kind.kind == "f" else "<" + kind.str[1:]
    if offsets is None:
        offsets, pos = {}, 0
        for nm in names:
            size = np.dtype(fmt[nm]).itemsize
            pos += -pos % size
            offsets[nm] = pos
            pos += size
    ends = [offsets[nm] + np.dtype(fmt[nm]).itemsize for nm in names]
    size = max(ends + [o + 8 for _, o, _ in extra_fields] + [0])
    step = point_step or size + (-size % 4)
    rec = np.zeros(
        n,
        dtype=np.dtype(
            {
                "names": names,
                "formats": [fmt[nm] for nm in names],
                "offsets": [offsets[nm] for nm in names],
                "itemsize": step,
            }
        ),
    )
    for nm in names:
        rec[nm] = points[nm]
    datatype = {v: k for k, v in _POINTFIELD_DTYPES.items()}
    fields = [
        {"name": nm, "offset": offsets[nm], "datatype": datatype[fmt[nm][1:]], "count": 1}
        for nm in names
    ]
    fields += [{"name": nm, "offset": o, "datatype": dt, "count": 1} for nm, o, dt in extra_fields]
    fields.sort(key=lambda f: f["offset"])
    return {
        "header": {
            "stamp": {
                "sec": int(stamp_ns // 1_000_000_000),
                "nanosec": int(stamp_ns % 1_000_000_000),
            },
            "frame_id": frame_id,
        },
        "height": 1,
        "width": int(n),
        "fields": fields,
        "is_bigendian": False,
        "point_step": int(step),
        "row_step": int(step * n),
        "data": rec.tobytes(),
        "is_dense": True,
    }


def write_pointcloud2_mcap(
    path: str | Path,
    messages: list[dict],
    topic: str = "/radar/points",
    extra_topics: tuple[str, ...] = (),
) -> None:
    """Write PointCloud2 message dicts (see pointcloud2_message) to an MCAP file with mcap_ros2."""
    from mcap_ros2.writer import Writer

    with open(path, "wb") as fh:
        writer = Writer(fh)
        schema = writer.register_msgdef(POINTCLOUD2, POINTCLOUD2_MSGDEF)
        for msg in messages:
            stamp = (
                msg["header"]["stamp"]["sec"] * 1_000_000_000 + msg["header"]["stamp"]["nanosec"]
            )
            writer.write_message(topic, schema, msg, log_time=stamp, publish_time=stamp)
            for other in extra_topics:
                writer.write_message(other, schema, msg, log_time=stamp, publish_time=stamp)
        writer.finish()
