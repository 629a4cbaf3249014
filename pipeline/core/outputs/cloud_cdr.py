"""Labelled PointCloud2 messages written straight as CDR bytes (predict's output topic).

``labelled_cloud_cdr(raw, label, confidence, layout_fn)`` turns a plain little-endian CDR
PointCloud2 payload (as radar_mcap's fast reader accepts it) into the payload of the same
cloud with the ``confidence`` (float32) and ``label`` (uint8) fields appended per point:
byte for byte what mcap_ros2's ``serialize_dynamic`` writes for that cloud (tests check), in
a few numpy copies instead of a Python-level decode and encode of every message (about 0.5
ms a message, most of predict's writing time). Returns None for anything else (big-endian
CDR, an organised cloud with row padding, a malformed message): the caller then takes the
reference path.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

import numpy as np

from pipeline.core.inputs.radar_mcap import Layout, _FastDecoder, _pad4, cloud_header_problem


def _cdr_fields(fields: list[dict]) -> bytes:
    """CDR of a PointField sequence starting at a 4-aligned stream position."""
    out = bytearray(struct.pack("<I", len(fields)))
    for f in fields:
        name = f["name"].encode() + b"\0"
        out += struct.pack("<I", len(name)) + name
        out += b"\0" * ((-len(out)) % 4)
        out += struct.pack("<IB", f["offset"], f["datatype"])
        out += b"\0" * ((-len(out)) % 4)
        out += struct.pack("<I", f["count"])
    return bytes(out)


class LabelledCloudEncoder:
    """Reusable encoder: caches the fields block per input layout."""

    def __init__(self, layout_fn: Callable[[list, int], tuple[list[dict], int, int, int]]):
        # layout_fn(fields, point_step) -> (new fields, new point_step, conf offset, label off)
        self._layout_fn = layout_fn
        self._dec = _FastDecoder()
        self._cache: dict[Layout, tuple[bytes, int, int, int]] = {}

    def _block(self, layout: Layout) -> tuple[bytes, int, int, int]:
        hit = self._cache.get(layout)
        if hit is None:

            class _F:  # the attribute interface labelled_layout reads
                def __init__(self, name, offset, datatype, count):
                    self.name, self.offset, self.datatype, self.count = (
                        name,
                        offset,
                        datatype,
                        count,
                    )

            fields = [_F(*f) for f in layout.fields]
            new_fields, step, conf_off, label_off = self._layout_fn(fields, layout.point_step)
            hit = (_cdr_fields(new_fields), step, conf_off, label_off)
            self._cache[layout] = hit
        return hit

    def encode(self, raw: bytes, label: np.ndarray, confidence: np.ndarray) -> bytes | None:
        try:
            dec = self._dec.decode(raw)
        except (struct.error, ValueError, UnicodeDecodeError):
            return None
        if dec is None or raw[1] != 1:
            return None
        _, height, width, layout, row_step, data = dec
        if cloud_header_problem(height, width, layout.point_step, row_step, len(data)):
            return None
        n = height * width
        step = layout.point_step
        if len(label) != n or len(confidence) != n or len(data) < n * step:
            return None
        if height > 1 and row_step != width * step:
            return None
        fields_block, new_step, conf_off, label_off = self._block(layout)
        # Everything before the fields sequence: encapsulation, stamp, frame_id, height, width
        (flen,) = struct.unpack_from("<I", raw, 12)
        head_end = _pad4(16 + flen) + 8
        pts = np.zeros((n, new_step), np.uint8)
        if n:
            pts[:, :step] = np.frombuffer(data, np.uint8, n * step).reshape(n, step)
            conf = np.asarray(confidence, ">f4" if layout.is_bigendian else "<f4")
            pts[:, conf_off : conf_off + 4] = conf.view(np.uint8).reshape(n, 4)
            pts[:, label_off] = np.asarray(label, np.uint8)
        tail_pos = head_end + len(fields_block)  # stream position of is_bigendian
        dense_at = head_end + len(self._dec._block or b"") + 8 + len(data)
        is_dense = raw[dense_at : dense_at + 1]
        if len(is_dense) != 1:
            return None
        pos = _pad4(tail_pos + 1)
        return b"".join(
            (
                raw[:head_end],
                fields_block,
                b"\x01" if layout.is_bigendian else b"\x00",
                b"\0" * (pos - tail_pos - 1),
                struct.pack("<III", new_step, width * new_step, n * new_step),
                pts.tobytes(),
                is_dense,
            )
        )


__all__ = ["LabelledCloudEncoder"]
