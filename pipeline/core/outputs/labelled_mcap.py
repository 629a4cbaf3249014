"""Writing labelled radar recordings: the input MCAP unchanged plus a labelled PointCloud2 topic.

Per radar frame, a PointCloud2 on ``<topic>/labels`` with the same points and two extra fields
``label`` (uint8 class id) and ``confidence`` (float32).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from pipeline.core.base.files import atomic_file
from pipeline.core.base.progress import progress as show_progress
from pipeline.core.inputs.radar_mcap import _scan_channels
from pipeline.core.learning.inference import UNCLASSIFIED_LABEL, PredictInputError, Recording
from pipeline.core.outputs.cloud_cdr import LabelledCloudEncoder

# sensor_msgs/PointField datatypes.
PF_UINT8, PF_FLOAT32 = 2, 7


LABEL_FIELDS = ("label", "confidence")


def labels_in_message_order(
    stamps_ns: np.ndarray, counts: np.ndarray, pred: pl.DataFrame
) -> tuple[np.ndarray, np.ndarray, int]:
    """(label uint8, confidence float32) for every return of the file in message order.

    Exact duplicate frames share their key, so they share the labels; returns ingest drops
    (non-finite) get UNCLASSIFIED_LABEL with confidence 0 and are counted."""
    total = int(counts.sum())
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    msg_keys = pl.DataFrame(
        {
            "stamp_ns": np.repeat(stamps_ns, counts).astype(np.int64),
            "point": (np.arange(total, dtype=np.int64) - starts).astype(np.int32),
        }
    ).with_row_index("row")
    back = msg_keys.join(
        pred.select("stamp_ns", "point", "label", "confidence"),
        on=["stamp_ns", "point"],
        how="left",
    ).sort("row")
    unclassified = int(back["label"].null_count())
    label = back["label"].fill_null(UNCLASSIFIED_LABEL).to_numpy().astype(np.uint8)
    conf = back["confidence"].fill_null(0.0).to_numpy().astype(np.float32)
    return label, conf, unclassified


def labelled_layout(fields: list[Any], point_step: int) -> tuple[list[dict], int, int, int]:
    """Fields of the labelled cloud: the input's fields unchanged, then confidence (float32,
    4-byte aligned) and label (uint8). Returns (fields, new point_step, conf off, label off)."""
    names = {f.name for f in fields}
    clash = [n for n in LABEL_FIELDS if n in names]
    if clash:
        raise PredictInputError(f"input cloud already has field(s) {clash}; predict adds them")
    conf_off = (point_step + 3) // 4 * 4
    label_off = conf_off + 4
    new_step = (label_off + 1 + 3) // 4 * 4
    out = [
        {
            "name": f.name,
            "offset": int(f.offset),
            "datatype": int(f.datatype),
            "count": int(f.count),
        }
        for f in fields
    ]
    out += [
        {"name": "confidence", "offset": conf_off, "datatype": PF_FLOAT32, "count": 1},
        {"name": "label", "offset": label_off, "datatype": PF_UINT8, "count": 1},
    ]
    return out, new_step, conf_off, label_off


def labelled_cloud(msg: Any, label: np.ndarray, confidence: np.ndarray) -> dict:
    """A PointCloud2 (a dict for the CDR encoder) with the same points as ``msg`` and the
    label/confidence fields appended to every point (row padding of organised clouds dropped)."""
    n = int(msg.width) * int(msg.height)
    step = int(msg.point_step)
    fields, new_step, conf_off, label_off = labelled_layout(list(msg.fields), step)
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    row_bytes = int(msg.width) * step
    out = np.zeros((n, new_step), np.uint8)
    if n:
        rows = np.lib.stride_tricks.as_strided(
            data,
            shape=(int(msg.height), row_bytes),
            strides=(int(msg.row_step) or row_bytes, 1),
            writeable=False,
        )
        out[:, :step] = np.ascontiguousarray(rows).reshape(n, step)
        conf = np.asarray(confidence, np.dtype(">f4" if msg.is_bigendian else "<f4"))
        out[:, conf_off : conf_off + 4] = conf.view(np.uint8).reshape(n, 4)
        out[:, label_off] = np.asarray(label, np.uint8)
    return {
        "header": {
            "stamp": {"sec": int(msg.header.stamp.sec), "nanosec": int(msg.header.stamp.nanosec)},
            "frame_id": msg.header.frame_id,
        },
        "height": int(msg.height),
        "width": int(msg.width),
        "fields": fields,
        "is_bigendian": bool(msg.is_bigendian),
        "point_step": new_step,
        "row_step": int(msg.width) * new_step,
        "data": out.tobytes(),
        "is_dense": bool(msg.is_dense),
    }


def _register(
    writer,
    schemas: dict,
    channels: dict,
    rec: Recording,
    label_topic: str,
    metadata: dict[str, str],
) -> tuple[dict[int, int], int | None]:
    """Every schema and channel of the source on ``writer`` (same ids order, same metadata),
    and the label channel beside the radar topic's; returns the channel map (source id ->
    written id) and the label channel's id."""
    schema_map: dict[int, int] = {}
    for sid, sc in sorted(schemas.items()):
        schema_map[sid] = writer.register_schema(sc.name, sc.encoding, sc.data)
    chan_map: dict[int, int] = {}
    label_channel = None
    for cid, ch in sorted(channels.items()):
        chan_map[cid] = writer.register_channel(
            ch.topic,
            ch.message_encoding,
            schema_map.get(ch.schema_id, 0),
            dict(ch.metadata),
        )
        if ch.topic == rec.topic:
            label_channel = writer.register_channel(
                label_topic,
                "cdr",
                schema_map[ch.schema_id],
                {
                    "source_topic": rec.topic,
                    "added_fields": "label,confidence",
                    "label_names": metadata.get("class_names", ""),
                },
            )
    return chan_map, label_channel


class _Labeller:
    """The labelled PointCloud2 of each radar message, in the reader's message order."""

    def __init__(self, rec: Recording, label: np.ndarray, confidence: np.ndarray) -> None:
        self.rec, self.label, self.confidence = rec, label, confidence
        self.fast = LabelledCloudEncoder(labelled_layout)
        self.offsets = np.r_[0, np.cumsum(rec.counts)]
        self.decode: dict[int, Any] = {}
        self.encode: dict[int, Any] = {}

    def __call__(self, schema, channel, message, k: int) -> tuple[bytes, int]:
        """Message ``k``'s labelled CDR payload and its number of returns."""
        from mcap_ros2._dynamic import serialize_dynamic
        from mcap_ros2.decoder import DecoderFactory

        if schema.id not in self.decode:
            self.decode[schema.id] = DecoderFactory().decoder_for(channel.message_encoding, schema)
            self.encode[schema.id] = serialize_dynamic(schema.name, schema.data.decode())[
                schema.name
            ]
        a, b = int(self.offsets[k]), int(self.offsets[k + 1])
        label, confidence = self.label[a:b], self.confidence[a:b]
        # Fast path: the labelled CDR written directly (same bytes); else decode,
        # build the cloud and encode it with mcap_ros2 (the reference path).
        payload = self.fast.encode(message.data, label, confidence)
        if payload is not None:
            (sec, nsec) = struct.unpack_from("<iI", message.data, 4)
            stamp, count = sec * 1_000_000_000 + nsec, b - a
        else:
            msg = self.decode[schema.id](message.data)
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            count = int(msg.width) * int(msg.height)
            if count == b - a:
                payload = self.encode[schema.id](labelled_cloud(msg, label, confidence))
        if stamp != self.rec.stamps_ns[k] or b - a != count:
            raise RuntimeError(
                f"{self.rec.path}: radar message {k} differs between the read and "
                f"the write pass (file changed?)"
            )
        return payload, b - a


def write_labelled_mcap(
    rec: Recording,
    dst: Path,
    label_topic: str,
    label: np.ndarray,
    confidence: np.ndarray,
    metadata: dict[str, str],
    progress: bool = True,
    extra: dict[str, tuple[str, str, list[tuple[int, dict]]]] | None = None,
) -> dict[str, int]:
    """Copy every record of the recording unchanged into ``dst`` (file order, same schemas,
    channels, bytes, log/publish times and sequence numbers; metadata and attachments too)
    and add ``label_topic``: one labelled PointCloud2 per radar message, same times.

    ``label``/``confidence``: per return in the reader's message order. ``extra``: more
    ROS 2 topics to add, topic -> (type name, ros2msg definition, [(log time ns, message
    dict)]), e.g. the tracks of `predict --tracks` (core.outputs.track_scene)."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    src = rec.path
    labelled = _Labeller(rec, label, confidence)
    n_in = n_labelled = points_out = 0
    with atomic_file(dst) as tmp:
        with src.open("rb") as fin, tmp.open("wb") as fout:
            reader = make_reader(fin)
            summary = reader.get_summary()
            if summary is not None:
                channels, schemas = summary.channels, summary.schemas
            else:  # legal: no summary section (an unindexed recording), as read_radar_mcap
                channels, schemas = _scan_channels(src, src.read_bytes())
            if any(ch.topic == label_topic for ch in channels.values()):
                raise PredictInputError(
                    f"{src}: already has a topic {label_topic!r} "
                    f"(choose another with --label-topic)"
                )
            writer = Writer(fout)
            writer.start(
                profile=reader.get_header().profile,
                library="radar-hazard-seg pipeline.tools.predict",
            )
            chan_map, label_channel = _register(
                writer, schemas, channels, rec, label_topic, metadata
            )
            stats = summary.statistics if summary is not None else None
            total = stats.message_count if stats else None
            k = 0  # radar message counter: same order as read_radar_mcap (file order)
            for schema, channel, message in show_progress(
                reader.iter_messages(log_time_order=False),
                total=total,
                desc=f"write {dst.name}",
                unit="msg",
                enabled=progress,
            ):
                writer.add_message(
                    chan_map[channel.id],
                    message.log_time,
                    message.data,
                    message.publish_time,
                    message.sequence,
                )
                n_in += 1
                if channel.topic != rec.topic:
                    continue
                payload, count = labelled(schema, channel, message, k)
                writer.add_message(
                    label_channel,
                    message.log_time,
                    payload,
                    message.publish_time,
                    message.sequence,
                )
                n_labelled += 1
                points_out += count
                k += 1
            for topic, (type_name, msgdef, msgs) in (extra or {}).items():
                write_ros2_topic(writer, topic, type_name, msgdef, msgs)
            for m in reader.iter_metadata():
                writer.add_metadata(m.name, dict(m.metadata))
            for att in reader.iter_attachments():
                writer.add_attachment(
                    att.create_time, att.log_time, att.name, att.media_type, att.data
                )
            writer.add_metadata("radar-hazard-seg/predict", metadata)
            writer.finish()
    return {"messages_copied": n_in, "label_messages": n_labelled, "label_points": points_out}


def write_ros2_topic(writer, topic: str, type_name: str, msgdef: str, msgs) -> None:
    """Register a ROS 2 (CDR) topic on an mcap Writer and write its messages."""
    from mcap_ros2._dynamic import serialize_dynamic

    from pipeline.core.outputs.foxglove import qos_profiles

    sid = writer.register_schema(type_name, "ros2msg", msgdef.encode())
    cid = writer.register_channel(topic, "cdr", sid, {"offered_qos_profiles": qos_profiles()})
    enc = serialize_dynamic(type_name, msgdef)[type_name]
    for seq, (t_ns, msg) in enumerate(msgs):
        writer.add_message(cid, int(t_ns), enc(msg), int(t_ns), seq)
