"""The one place class ids, class names and column names are spelled.

See ../shared/DATA_FORMATS.md (the data contract).
"""

from __future__ import annotations

import polars as pl

# Class id -> name, in id order. Reports use the names, tensors the ids.
CLASS_NAMES: tuple[str, ...] = ("ground", "m300", "airplane", "mini", "infrastructure")
CLASS_IDS: dict[str, int] = {name: i for i, name in enumerate(CLASS_NAMES)}
NUM_CLASSES = len(CLASS_NAMES)
DEFAULT_CLASS = "ground"
# Human-readable names as the paper's tables print them.
CLASS_DISPLAY: dict[str, str] = {
    "ground": "Ground",
    "m300": "DJI M300 RTK",
    "airplane": "Airplane",
    "mini": "DJI Mini",
    "infrastructure": "Infrastructure",
}

# Fixed class colours (hex sRGB) for every figure, table and review export: a class looks the
# same everywhere (ground grey, infrastructure brown).
CLASS_COLOURS: dict[str, str] = {
    "ground": "#9e9e9e",
    "m300": "#1f77b4",
    "airplane": "#d62728",
    "mini": "#ff7f0e",
    "infrastructure": "#8c564b",
}


def class_rgb(name: str) -> tuple[int, int, int]:
    """A class colour as 8-bit (r, g, b)."""
    h = CLASS_COLOURS[name].lstrip("#")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)


# Label sources, in the order they are reported.
# `manual_box`: labels/<recording>.boxes.yaml (pipeline/core/inputs/boxes.py).
LABEL_SOURCES: tuple[str, ...] = ("default", "auto_gps", "region", "manual", "manual_box")

# The key that identifies every point from ingest to report.
# The simulator's ghost returns, by kind: truth `object` `ghost-<kind>[-<target>]`
# (docs/SIMULATOR.md); labelling treats them as real data, the label-quality report counts them.
GHOST_KINDS: tuple[str, ...] = ("multipath", "sidelobe")
KEY: tuple[str, ...] = ("recording", "stamp_ns", "point")
KEY_DTYPES: dict[str, pl.DataType] = {
    "recording": pl.String,
    "stamp_ns": pl.Int64,
    "point": pl.Int32,
}

# Radar return fields as stored after ingest (float32).
RADAR_FIELDS: tuple[str, ...] = ("x", "y", "z", "doppler", "power")
# Accepted spellings in PointCloud2 messages (published Oculii drivers capitalise some).
RADAR_FIELD_ALIASES: dict[str, tuple[str, ...]] = {
    "x": ("x",),
    "y": ("y",),
    "z": ("z",),
    "doppler": ("doppler", "Doppler"),
    "power": ("power", "Power"),
}

# Model input features, in the contract's order (x, y, z, power, doppler).
FEATURES: tuple[str, ...] = ("x", "y", "z", "power", "doppler")

# processed/ingest/poses columns.
POSE_COLUMNS: tuple[str, ...] = (
    "drone",
    "t_utc_ns",
    "lat_deg",
    "lon_deg",
    "alt_m",
    "yaw_deg",
    "pitch_deg",
    "roll_deg",
    "e",
    "n",
    "u",
)


def class_id(name: str) -> int:
    """Class id of a class name; a clear error for a name that is not a class."""
    try:
        return CLASS_IDS[name]
    except KeyError:
        raise ValueError(f"unknown class {name!r}; expected one of {list(CLASS_NAMES)}") from None
