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

from pipeline.core.base.schema import RADAR_FIELDS
from pipeline.core.inputs.radar_layouts import (
    WHY_DOPPLER,
    Mapping,
    effective_power_kind,
    suggest,
    velocity_candidates,
    wanted_names,
)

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
# Frames stamped before this are a driver without a clock (stamp 0, or the 1970 epoch).
MIN_STAMP_NS = 1_262_304_000 * 1_000_000_000  # 2010-01-01T00:00:00Z
DEFAULT_MAX_STAMP_SKEW_S = 5.0


class RadarFileError(ValueError):
    """A radar recording that does not follow DATA_FORMATS.md (the message names the file)."""


# Sane limits on what a PointCloud2 header may claim, checked before anything is
# allocated: a 4D imaging radar gives up to some 10^4-10^5 returns a frame, a 128-beam lidar
# 2.6 x 10^5; the per-recording limit (5 float32 columns: 4 GB) stops a compressed chunk
# that expands without end.
MAX_POINT_STEP = 4096  # bytes of one point struct
MAX_RETURNS_PER_MESSAGE = 1 << 21
MAX_RETURNS_PER_RECORDING = 200_000_000


def cloud_header_problem(
    height: int, width: int, point_step: int, row_step: int, data_len: int
) -> str | None:
    """Why a PointCloud2's header does not describe its data (None: it does): ROS 2 says
    `data` holds `height` rows of `row_step` bytes, each `width` points of `point_step`."""
    shape = (
        f"height {height} x width {width}, point_step {point_step}, row_step {row_step}, "
        f"{data_len} data bytes"
    )
    if point_step > MAX_POINT_STEP:
        return f"point_step {point_step} over the limit of {MAX_POINT_STEP} ({shape})"
    if height > MAX_RETURNS_PER_MESSAGE or height * width > MAX_RETURNS_PER_MESSAGE:
        return (
            f"claims {height * width} returns in {height} rows, over the limit of "
            f"{MAX_RETURNS_PER_MESSAGE} a message ({shape})"
        )
    if height * width and (point_step == 0 or row_step < width * point_step):
        return f"row_step shorter than width x point_step ({shape})"
    if height * row_step != data_len:
        return f"height x row_step = {height * row_step} != the data's length ({shape})"
    return None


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
    log_time_ns: np.ndarray | None = None  # (M,) int64, the recorder's time of each message
    layouts_found: list[dict] = field(default_factory=list)  # point_step, fields, frames
    mapping: dict = field(default_factory=dict)  # Mapping.as_dict() of what was used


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


def layout_description(layout: Layout) -> list[str]:
    """``name:TYPE@offset`` for every field (``xN`` when count > 1), in offset order."""
    out = []
    for name, offset, datatype, count in sorted(layout.fields, key=lambda f: f[1]):
        t = _POINTFIELD_NAMES.get(datatype, f"datatype {datatype}")
        out.append(f"{name}:{t}@{offset}" + (f"x{count}" if count != 1 else ""))
    return out


def _resolve_fields(
    layout: Layout, path: Path, stamp_ns: int, want: dict[str, tuple[str, ...]]
) -> dict[str, tuple[str, int, int]]:
    """Contract field -> (name found, offset, datatype); loud when one is missing or unusable."""
    by_name = {f[0]: f for f in layout.fields}
    present = layout_description(layout)
    if layout.is_bigendian:
        raise RadarFileError(
            f"{path}: PointCloud2 at stamp {stamp_ns} is big-endian (is_bigendian: true); only "
            f"little-endian point data is supported (every ROS 2 radar driver publishes it); "
            f"fields present: {present}"
        )
    out, missing = {}, []
    for want_name in RADAR_FIELDS:
        found = [a for a in want[want_name] if a in by_name]
        if not found:
            missing.append(want_name)
            continue
        name, offset, datatype, count = by_name[found[0]]
        if datatype not in _POINTFIELD_DTYPES:
            raise RadarFileError(
                f"{path}: field {name!r} at stamp {stamp_ns} has datatype {datatype}, not a "
                f"PointField type (1 INT8 .. 8 FLOAT64); fields present: {present}"
            )
        if count != 1:
            raise RadarFileError(
                f"{path}: field {name!r} at stamp {stamp_ns} has count {count}; the "
                f"{want_name!r} field must be one {_POINTFIELD_NAMES[datatype]} per point "
                f"(count 1); fields present: {present}"
            )
        size = np.dtype(_POINTFIELD_DTYPES[datatype]).itemsize
        if offset + size > layout.point_step:
            raise RadarFileError(
                f"{path}: field {name!r} at offset {offset} does not fit point_step "
                f"{layout.point_step} (stamp {stamp_ns})"
            )
        out[want_name] = (name, offset, datatype)
    if missing:
        names = [f[0] for f in layout.fields]
        if "doppler" in missing and not velocity_candidates(names):
            raise RadarFileError(
                f"{path}: PointCloud2 at stamp {stamp_ns} carries no radial velocity "
                f"(fields present: {present}); this layout (e.g. the official TI mmWave "
                f"pcl XYZI) cannot be used: {WHY_DOPPLER}. If a field does hold the radial "
                "velocity, name it in campaign.yaml `radar.fields: {doppler: <name>}`"
            )
        accepted = {m: list(want[m]) for m in missing}
        raise RadarFileError(
            f"{path}: PointCloud2 at stamp {stamp_ns} has no field "
            + ", ".join(repr(m) for m in missing)
            + f" (looked for {accepted}); fields present: {present}; {suggest(names)}"
        )
    return out


def _struct_dtype(layout: Layout, resolved: dict[str, tuple[str, int, int]]) -> np.dtype:
    return np.dtype(
        {
            "names": list(resolved),
            "formats": ["<" + _POINTFIELD_DTYPES[dt] for _, _, dt in resolved.values()],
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


def _iso(ns: int) -> str:
    return str(np.datetime64(int(ns), "ns")) + "Z"


def check_stamps(path: Path, stamps: np.ndarray, log_times: np.ndarray, max_skew_s: float) -> None:
    """Header stamps that are 0, before 2010 or more than ``max_skew_s`` from log_time: error."""
    if not len(stamps):
        return
    skew = np.abs(stamps - log_times)
    early = stamps < MIN_STAMP_NS
    far = skew > int(round(max_skew_s * 1e9))
    bad = np.flatnonzero(early | far)
    if not bad.size:
        return
    i = int(bad[0])
    st, lt = int(stamps[i]), int(log_times[i])
    if st == 0:
        why = "header.stamp is 0 (the driver set no time)"
    elif early[i]:
        why = "header.stamp is before 2010 (the driver's clock was not set)"
    else:
        why = (
            f"header.stamp is {(st - lt) / 1e9:+.3f} s from the MCAP log_time, more than "
            f"ingest.max_stamp_skew_s = {max_skew_s:g} s"
        )
    raise RadarFileError(
        f"{path}: recording {path.stem!r} frame {i}: {why}: header.stamp {st} ({_iso(st)}), "
        f"log_time {lt} ({_iso(lt)}); {bad.size} of {len(stamps)} frames are so. If the "
        "recorder's time is right, set `radar.stamp: log_time` in campaign.yaml"
    )


def read_radar_mcap(
    path: str | Path,
    topic: str,
    radar=None,
    *,
    max_stamp_skew_s: float = DEFAULT_MAX_STAMP_SKEW_S,
) -> RadarRecording:
    """Every PointCloud2 on ``topic`` in one MCAP file, as concatenated float32 columns.

    ``radar`` is campaign.yaml's ``radar`` section (campaign.Radar; None: the defaults): its
    ``preset`` / ``fields`` name the recording's fields, ``doppler_sign`` flips the Doppler,
    ``stamp`` says whether frames are timed by header.stamp (checked against log_time) or by
    the MCAP log_time. Any numeric PointField type is cast to float32.

    Loud on: a missing topic (lists the topics present), a wrong message type, a missing
    field (lists the fields present and the preset or mapping that fits), a layout without a
    radial velocity, count > 1, big-endian data, a bad stamp, data shorter than
    width*height*point_step, and a truncated or corrupt file (never a silently shorter table).
    """
    path = Path(path)
    preset = getattr(radar, "preset", None)
    fields_map = getattr(radar, "fields", None)
    doppler_sign = int(getattr(radar, "doppler_sign", 1))
    stamp_mode = getattr(radar, "stamp", "header")
    buf = path.read_bytes()
    _check_container(path, buf)
    reader, expected_count, ros2_decode = _open_topic(path, buf, topic)
    msgs = _read_messages(path, reader, topic, ros2_decode, wanted_names(preset, fields_map))
    if expected_count is not None and expected_count != len(msgs.stamps):
        raise RadarFileError(
            f"{path}: read {len(msgs.stamps)} messages on {topic!r} but the summary "
            f"says {expected_count}: corrupt or truncated recording"
        )

    stamp_arr = np.asarray(msgs.stamps, dtype=np.int64)
    log_arr = np.asarray(msgs.log_times, dtype=np.int64)
    if stamp_mode == "log_time":
        check_stamps(path, log_arr, log_arr, max_stamp_skew_s)  # 0 / pre-2010 recorder times
        stamp_arr = log_arr.copy()
    else:
        check_stamps(path, stamp_arr, log_arr, max_stamp_skew_s)
    count_arr = np.asarray(msgs.counts, dtype=np.int64)
    lid_arr = np.asarray(msgs.layout_ids, dtype=np.int64)
    columns = _assemble_columns(msgs, count_arr, lid_arr)
    if doppler_sign == -1:
        np.negative(columns["doppler"], out=columns["doppler"])
    field_names = {}
    for r in msgs.resolved:
        for want, (found, _, _) in r.items():
            field_names.setdefault(want, found)
    found = [
        {
            "point_step": layout.point_step,
            "fields": layout_description(layout),
            "frames": int((lid_arr == lid).sum()),
        }
        for layout, lid in msgs.layouts.items()
    ]
    mapping = Mapping(
        fields=field_names,
        preset=preset,
        power_kind=effective_power_kind(preset, fields_map, getattr(radar, "power_kind", None)),
        doppler_sign=doppler_sign,
        stamp=stamp_mode,
    )
    return RadarRecording(
        path=path,
        stamp_ns=stamp_arr,
        n_points=count_arr,
        columns=columns,
        field_names=field_names,
        layouts=len(msgs.layouts),
        summary_message_count=expected_count,
        log_time_ns=log_arr,
        layouts_found=found,
        mapping=mapping.as_dict(),
    )


def _open_topic(path: Path, buf: bytes, topic: str):
    """The reader, the message count the summary claims for the topic (None without one)
    and the ROS 2 decoder of its schema; loud on a corrupt summary, a missing topic, a
    message type other than PointCloud2 in CDR or a schema that does not parse."""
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
    try:
        ros2_decode = DecoderFactory().decoder_for("cdr", schema)
    except Exception as exc:  # noqa: BLE001 - mcap_ros2's msgdef parser has many error types
        raise RadarFileError(
            f"{path}: the schema of topic {topic!r} is not a valid ROS 2 message definition "
            f"(corrupt file?): {type(exc).__name__}: {exc}"
        ) from None
    return reader, expected_count, ros2_decode


@dataclass
class _Messages:
    """The topic's messages as read: per message its stamp, log time, point count, layout id
    and packed point bytes; the distinct layouts and each one's resolved fields."""

    stamps: list[int] = field(default_factory=list)
    log_times: list[int] = field(default_factory=list)
    counts: list[int] = field(default_factory=list)
    layout_ids: list[int] = field(default_factory=list)
    chunks: list[bytes] = field(default_factory=list)
    layouts: dict[Layout, int] = field(default_factory=dict)
    resolved: list[dict] = field(default_factory=list)


def _decode(fast: _FastDecoder, ros2_decode, raw: bytes, path: Path, index: int, log_time: int):
    """One message as (stamp, height, width, layout, row_step, data): the fast CDR path, or
    the reference decoder where the fast one does not apply."""
    try:
        dec = fast.decode(raw)
    except (struct.error, ValueError, UnicodeDecodeError):
        dec = None
    if dec is None:  # not plain CDR, or malformed for the fast path: the reference decoder
        try:
            dec = _decoded_to_tuple(ros2_decode(raw))
        except Exception as exc:  # noqa: BLE001 - any decoder failure is a corrupt message
            raise RadarFileError(
                f"{path}: message {index} (log_time {log_time}) "
                f"is not a decodable PointCloud2: {exc}"
            ) from None
    return dec


def _read_messages(path: Path, reader, topic: str, ros2_decode, want) -> _Messages:
    """Every message on ``topic``, each checked against its header's claims; a new layout is
    checked once against the reference decoder and its fields resolved."""
    fast = _FastDecoder()
    last_layout, last_lid = None, None
    m = _Messages()
    total = 0
    try:
        for _, _, message in reader.iter_messages(topics=[topic], log_time_order=False):
            raw = message.data
            dec = _decode(fast, ros2_decode, raw, path, len(m.stamps), message.log_time)
            stamp, height, width, layout, row_step, data = dec
            # The fast decoder hands back the same Layout object while the layout repeats.
            lid = last_lid if layout is last_layout else m.layouts.get(layout)
            if lid is None:
                ref = _decoded_to_tuple(ros2_decode(raw))
                if ref[:5] != dec[:5] or ref[5] != bytes(data):
                    raise RadarFileError(
                        f"{path}: fast CDR decode disagrees with mcap_ros2 at stamp {stamp}"
                    )
                m.resolved.append(_resolve_fields(layout, path, stamp, want))
                lid = m.layouts[layout] = len(m.layouts)
            last_layout, last_lid = layout, lid
            n = height * width
            problem = cloud_header_problem(height, width, layout.point_step, row_step, len(data))
            if problem:
                raise RadarFileError(
                    f"{path}: PointCloud2 {len(m.stamps)} at stamp {stamp}: {problem}: "
                    "corrupt message"
                )
            total += n
            if total > MAX_RETURNS_PER_RECORDING:
                raise RadarFileError(
                    f"{path}: more than {MAX_RETURNS_PER_RECORDING} returns by message "
                    f"{len(m.stamps)} (the per-recording limit): split the recording"
                )
            if n and row_step != width * layout.point_step:
                # Rows padded beyond width * point_step: keep each row's points only.
                row_bytes = width * layout.point_step
                rows = np.frombuffer(data, np.uint8).reshape(height, row_step)
                data = rows[:, :row_bytes].tobytes()
            elif not n:
                data = b""
            m.stamps.append(stamp)
            m.log_times.append(message.log_time)
            m.counts.append(n)
            m.layout_ids.append(lid)
            m.chunks.append(data)
    except RadarFileError:
        raise
    except (McapError, struct.error, ValueError, EOFError, KeyError) as exc:
        raise RadarFileError(
            f"{path}: corrupt MCAP after {len(m.stamps)} messages: {type(exc).__name__}: {exc}"
        ) from None
    except Exception as exc:  # zstd/lz4 decompression errors have library-specific types
        raise RadarFileError(
            f"{path}: corrupt MCAP after {len(m.stamps)} messages: {type(exc).__name__}: {exc}"
        ) from None
    return m


def _assemble_columns(
    m: _Messages, count_arr: np.ndarray, lid_arr: np.ndarray
) -> dict[str, np.ndarray]:
    """The float32 columns of every message's points, in message order, one view per layout."""
    total = int(count_arr.sum())
    columns = {name: np.empty(total, dtype=np.float32) for name in RADAR_FIELDS}
    starts = np.concatenate([[0], np.cumsum(count_arr)[:-1]]) if len(count_arr) else count_arr
    for layout, lid in m.layouts.items():
        members = np.flatnonzero(lid_arr == lid)
        blob = b"".join([m.chunks[i] for i in members])
        view = np.frombuffer(blob, dtype=_struct_dtype(layout, m.resolved[lid]))
        # Destination rows of this layout's points, in message order.
        if len(m.layouts) == 1:
            dest = slice(None)
        else:
            c = count_arr[members]
            dest = np.repeat(
                starts[members] - np.concatenate([[0], np.cumsum(c)[:-1]]), c
            ) + np.arange(int(c.sum()))
        for name in RADAR_FIELDS:
            columns[name][dest] = view[name]  # any numeric PointField type -> float32
    return columns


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
    return _pointcloud2_dict(stamp_ns, frame_id, fields, step, rec)


def _pointcloud2_dict(
    stamp_ns: int, frame_id: str, fields: list[dict], step: int, rec: np.ndarray
) -> dict:
    """The PointCloud2 message dict of the packed records ``rec`` (one row, dense)."""
    n = len(rec)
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


def pointcloud2_from_layout(
    stamp_ns: int,
    fields: list[tuple[str, int, int]],
    point_step: int,
    values: dict[str, np.ndarray],
    *,
    frame_id: str = "radar",
) -> dict:
    """A PointCloud2 message dict with exactly the layout given: (name, offset, datatype) per
    field, any PointField datatype, packed or padded; fields absent from ``values`` stay zero.
    """
    n = len(next(iter(values.values()))) if values else 0
    dt = np.dtype(
        {
            "names": [f[0] for f in fields],
            "formats": ["<" + _POINTFIELD_DTYPES[f[2]] for f in fields],
            "offsets": [f[1] for f in fields],
            "itemsize": point_step,
        }
    )
    rec = np.zeros(n, dtype=dt)
    for name, v in values.items():
        rec[name] = v
    declared = [{"name": f[0], "offset": f[1], "datatype": f[2], "count": 1} for f in fields]
    return _pointcloud2_dict(stamp_ns, frame_id, declared, point_step, rec)
