"""Recordings in every real radar driver's PointCloud2 layout (tests/fixtures/realdata)."""

from __future__ import annotations

import json

import numpy as np

from builders import FIXTURES
from builders.campaign import T0
from pipeline.core.inputs.radar_mcap import pointcloud2_from_layout, write_pointcloud2_mcap

LAYOUTS = json.loads((FIXTURES / "realdata/radar_layouts.json").read_text())

# radar_layouts.json key -> preset (the official TI layout has none: it is refused).
PRESET_OF = {
    "oculii_eagle_pcl": "oculii_eagle",
    "continental_ars548_upo": "continental_ars548",
    "smartmicro_umrr": "smartmicro_umrr",
    "provizio": "provizio",
    "ti_mmwave_ibcn_radarpoint": "ti_mmwave_radarpoint",
}


POWER_KIND = {
    "oculii_eagle": "power_db",
    "continental_ars548": "rcs_dbsm",
    "smartmicro_umrr": "power_db",
    "provizio": "snr_db",
    "ti_mmwave_radarpoint": "snr_db",
}


NP = {1: np.int8, 2: np.uint8, 3: np.int16, 4: np.uint16, 5: np.int32, 6: np.uint32}


def _fields(key):
    return [(f["name"], f["offset"], f["datatype"]) for f in LAYOUTS[key]["fields"]]


def _values(key, n, rng):
    """Random values for every field of a layout, exactly representable in its datatype."""
    out = {}
    for name, _, dt in _fields(key):
        if dt in NP:
            info = np.iinfo(NP[dt])
            out[name] = rng.integers(max(info.min, -100), min(info.max, 100), n).astype(NP[dt])
        else:
            out[name] = (rng.normal(size=n) * 30).astype(np.float32 if dt == 7 else np.float64)
    return out


def layout_recording(key, path, n_frames=6, seed=0):
    """A recording at `path` in the layout LAYOUTS[key]; the values of each frame."""
    rng = np.random.default_rng(seed)
    msgs, frames = [], []
    for i in range(n_frames):
        vals = _values(key, int(rng.integers(1, 9)), rng)
        stamp = T0 + i * 50_000_000
        msgs.append(pointcloud2_from_layout(stamp, _fields(key), LAYOUTS[key]["point_step"], vals))
        frames.append((stamp, vals))
    write_pointcloud2_mcap(path, msgs)
    return frames
