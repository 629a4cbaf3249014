"""PointCloud2 MCAP recordings as a driver writes them, and MCAP files read back."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer

from builders.campaign import TOPIC
from pipeline.core.inputs.radar_mcap import POINTCLOUD2_MSGDEF

# A padded driver layout (PCL EIGEN_ALIGN16 style) with the Oculii spellings Doppler/Power.
POINT_DTYPE = np.dtype(
    {
        "names": ["x", "y", "z", "Doppler", "Power", "flags"],
        "formats": ["<f4", "<f4", "<f4", "<f4", "<f4", "<u2"],
        "offsets": [0, 4, 8, 16, 20, 24],
        "itemsize": 32,
    }
)


FIELDS = [
    {"name": "x", "offset": 0, "datatype": 7, "count": 1},
    {"name": "y", "offset": 4, "datatype": 7, "count": 1},
    {"name": "z", "offset": 8, "datatype": 7, "count": 1},
    {"name": "Doppler", "offset": 16, "datatype": 7, "count": 1},
    {"name": "Power", "offset": 20, "datatype": 7, "count": 1},
    {"name": "flags", "offset": 24, "datatype": 4, "count": 1},
]


def cloud_message(stamp: int, pts: np.ndarray, fields=FIELDS) -> dict:
    """The PointCloud2 message (a dict for mcap_ros2's encoder) of `pts`, a structured array
    in the driver's layout that `fields` declares, stamped `stamp` (ns)."""
    return {
        "header": {
            "stamp": {"sec": stamp // 10**9, "nanosec": stamp % 10**9},
            "frame_id": "radar",
        },
        "height": 1,
        "width": len(pts),
        "fields": fields,
        "is_bigendian": False,
        "point_step": pts.dtype.itemsize,
        "row_step": pts.dtype.itemsize * len(pts),
        "data": pts.tobytes(),
        "is_dense": True,
    }


def write_recording(path: Path, frames, fields=FIELDS, topic=TOPIC, other_topic=True) -> Path:
    """A ROS 2 MCAP recording of PointCloud2 `frames` ((stamp, points)), a /status topic
    beside it."""
    with path.open("wb") as fh:
        w = Ros2Writer(fh)
        schema = w.register_msgdef("sensor_msgs/msg/PointCloud2", POINTCLOUD2_MSGDEF)
        other = w.register_msgdef("std_msgs/msg/String", "string data") if other_topic else None
        for i, (stamp, pts) in enumerate(frames):
            msg = cloud_message(stamp, pts, fields)
            # log time a little after the stamp, publish time a little before: both kept
            w.write_message(
                topic, schema, msg, log_time=stamp + 1000 + i, publish_time=stamp - 7, sequence=i
            )
            if other is not None and i % 10 == 0:
                w.write_message("/status", other, {"data": f"frame {i}"}, log_time=stamp + 5)
        w.finish()
    return path


def read_messages(path: Path):
    """(topic, schema name, log_time, publish_time, sequence, data, decoded) in file order."""
    dec = DecoderFactory()
    out = []
    with path.open("rb") as fh:
        r = make_reader(fh)
        for schema, ch, m in r.iter_messages(log_time_order=False):
            d = dec.decoder_for(ch.message_encoding, schema)(m.data)
            out.append((ch.topic, schema.name, m.log_time, m.publish_time, m.sequence, m.data, d))
    return out


def read_decoded(path: Path):
    """Every message decoded, per topic in file order; channels and schemas."""
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        header = reader.get_header()
        msgs = defaultdict(list)
        for _schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            msgs[channel.topic].append((message.log_time, decoded))
    return header, summary, msgs
