"""Manual labels by box and interval: ``<campaign>/labels/<recording>.boxes.yaml``.

A YAML list of boxes (DATA_FORMATS.md, "Manual labels by box"); each box labels every return
inside it during its interval:

    - class: mini                       # a contract class name
      t_start: "2026-06-14T10:00:03.5Z"  # RFC 3339, UTC (or an explicit offset)
      t_end: "2026-06-14T10:00:09Z"
      frame: enu                        # enu (about the ground station) | radar (FLU)
      center: [12.0, 40.5, 18.0]        # metres
      size: [4.0, 3.0, 2.0]             # length, width, height (metres)
      yaw_deg: 30.0                     # heading of the length axis (compass in enu,
                                        #   from x towards y in radar)
      min_abs_doppler_mps: 0.2          # optional
      max_abs_doppler_mps: 15.0         # optional

Times are compared with each return's UTC instant (``t_utc_ns`` of processed/sync/points:
the radar stamp plus the campaign's radar clock offset); ``enu`` boxes test the return's
synchronised ENU position (returns without a host pose are never inside one and are counted),
``radar`` boxes its radar-frame x, y, z. Where boxes overlap, the later box in the file wins
(counted as ``overridden``). Parsing errors name the file, the box index (0-based) and the key.
"""

from __future__ import annotations

import datetime as dt
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import yaml

from pipeline.core.base.schema import CLASS_IDS, CLASS_NAMES, KEY, KEY_DTYPES
from pipeline.core.base.yaml_safe import YamlError, load_yaml

BOX_SUFFIX = ".boxes.yaml"
FRAMES = ("enu", "radar")
REQUIRED = ("class", "t_start", "t_end", "frame", "center", "size", "yaw_deg")
OPTIONAL = ("min_abs_doppler_mps", "max_abs_doppler_mps", "name")
_RFC3339 = re.compile(
    r"^(\d{4}-\d{2}-\d{2})[Tt ](\d{2}:\d{2}:\d{2})(\.\d+)?([Zz]|[+-]\d{2}:\d{2})$"
)


class BoxFileError(ValueError):
    """A labels/*.boxes.yaml file that does not follow the contract."""


@dataclass(frozen=True)
class Box:
    index: int  # position in the file, 0-based
    label: str  # class name
    t_start_ns: int
    t_end_ns: int
    frame: str  # enu | radar
    center: tuple[float, float, float]
    size: tuple[float, float, float]  # length, width, height
    yaw_deg: float
    min_abs_doppler_mps: float | None = None
    max_abs_doppler_mps: float | None = None
    name: str | None = None

    @property
    def class_id(self) -> int:
        return CLASS_IDS[self.label]


def parse_utc_ns(value: Any, where: str) -> int:
    """An RFC 3339 time (string, or the datetime YAML makes of an unquoted one) -> UTC ns."""
    if isinstance(value, dt.datetime):
        if value.tzinfo is None:
            raise BoxFileError(f"{where}: {value!r} has no time zone; write it as RFC 3339 UTC")
        base = value.replace(microsecond=0)
        return int(base.timestamp()) * 1_000_000_000 + value.microsecond * 1000
    if not isinstance(value, str):
        raise BoxFileError(
            f"{where}: expected an RFC 3339 UTC string such as '2026-06-14T10:00:03.5Z', "
            f"got {value!r}"
        )
    m = _RFC3339.match(value.strip())
    if not m:
        raise BoxFileError(
            f"{where}: {value!r} is not an RFC 3339 time with a zone "
            f"(e.g. '2026-06-14T10:00:03.5Z')"
        )
    day, hms, frac, zone = m.groups()
    try:
        whole = dt.datetime.fromisoformat(f"{day}T{hms}{'+00:00' if zone in 'Zz' else zone}")
    except ValueError as exc:
        raise BoxFileError(f"{where}: {value!r}: {exc}") from None
    ns = int(((frac or ".")[1:] + "000000000")[:9])
    return int(whole.timestamp()) * 1_000_000_000 + ns


def _vec3(value: Any, where: str, positive: bool = False) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise BoxFileError(f"{where}: expected a list of 3 numbers, got {value!r}")
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise BoxFileError(f"{where}: expected 3 numbers, got {value!r}") from None
    if not all(np.isfinite(out)) or (positive and min(out) <= 0):
        raise BoxFileError(
            f"{where}: expected 3 finite numbers{' > 0' if positive else ''}, got {value!r}"
        )
    return out  # type: ignore[return-value]


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise BoxFileError(f"{where}: expected a finite number, got {value!r}")
    return float(value)


def parse_boxes(doc: Any, file: str) -> list[Box]:
    """Validate a parsed boxes file (a YAML list of mappings)."""
    if doc is None:
        return []
    if not isinstance(doc, list):
        raise BoxFileError(f"{file}: expected a YAML list of boxes, got {type(doc).__name__}")
    boxes = []
    for i, item in enumerate(doc):
        where = f"{file}: box {i}"
        if not isinstance(item, dict):
            raise BoxFileError(f"{where}: expected a mapping, got {item!r}")
        missing = [k for k in REQUIRED if k not in item]
        if missing:
            raise BoxFileError(f"{where}: missing key(s) {missing}; a box needs {list(REQUIRED)}")
        unknown = sorted(set(item) - set(REQUIRED) - set(OPTIONAL))
        if unknown:
            raise BoxFileError(
                f"{where}: unknown key(s) {unknown}; allowed {list(REQUIRED + OPTIONAL)}"
            )
        label = item["class"]
        if label not in CLASS_NAMES:
            raise BoxFileError(
                f"{where}: key `class`: unknown class {label!r}; expected one of "
                f"{list(CLASS_NAMES)}"
            )
        frame = item["frame"]
        if frame not in FRAMES:
            raise BoxFileError(f"{where}: key `frame`: {frame!r}; expected one of {list(FRAMES)}")
        t0 = parse_utc_ns(item["t_start"], f"{where}: key `t_start`")
        t1 = parse_utc_ns(item["t_end"], f"{where}: key `t_end`")
        if t1 < t0:
            raise BoxFileError(f"{where}: t_end {item['t_end']!r} is before t_start")
        lo = item.get("min_abs_doppler_mps")
        hi = item.get("max_abs_doppler_mps")
        lo = None if lo is None else _number(lo, f"{where}: key `min_abs_doppler_mps`")
        hi = None if hi is None else _number(hi, f"{where}: key `max_abs_doppler_mps`")
        if lo is not None and hi is not None and hi < lo:
            raise BoxFileError(f"{where}: max_abs_doppler_mps {hi} < min_abs_doppler_mps {lo}")
        name = item.get("name")
        boxes.append(
            Box(
                index=i,
                label=label,
                t_start_ns=t0,
                t_end_ns=t1,
                frame=frame,
                center=_vec3(item["center"], f"{where}: key `center`"),
                size=_vec3(item["size"], f"{where}: key `size`", positive=True),
                yaw_deg=_number(item["yaw_deg"], f"{where}: key `yaw_deg`"),
                min_abs_doppler_mps=lo,
                max_abs_doppler_mps=hi,
                name=None if name is None else str(name),
            )
        )
    return boxes


def load_boxes(path: str | Path) -> list[Box]:
    path = Path(path)
    try:
        doc = load_yaml(path)
    except YamlError as exc:
        raise BoxFileError(str(exc)) from None
    return parse_boxes(doc, str(path))


def box_files(campaign_dir: str | Path) -> dict[str, Path]:
    """recording -> its labels/<recording>.boxes.yaml."""
    folder = Path(campaign_dir, "labels")
    files = sorted(folder.glob(f"*{BOX_SUFFIX}")) if folder.is_dir() else []
    return {p.name[: -len(BOX_SUFFIX)]: p for p in files}


def inside(box: Box, cols: dict[str, np.ndarray]) -> np.ndarray:
    """Mask of the returns inside ``box`` during its interval.

    ``cols``: ``t_utc_ns`` (int64), ``doppler`` and, per the box's frame, ``e, n, u`` (NaN
    where unknown) or ``x, y, z``."""
    t = cols["t_utc_ns"]
    m = (t >= box.t_start_ns) & (t <= box.t_end_ns)
    a = np.radians(box.yaw_deg)
    if box.frame == "enu":
        d0 = cols["e"] - box.center[0]
        d1 = cols["n"] - box.center[1]
        d2 = cols["u"] - box.center[2]
        # Compass heading: the length axis points (sin a, cos a) in (east, north).
        along = d0 * np.sin(a) + d1 * np.cos(a)
        across = d0 * np.cos(a) - d1 * np.sin(a)
    else:
        d0 = cols["x"] - box.center[0]
        d1 = cols["y"] - box.center[1]
        d2 = cols["z"] - box.center[2]
        along = d0 * np.cos(a) + d1 * np.sin(a)
        across = -d0 * np.sin(a) + d1 * np.cos(a)
    half = np.asarray(box.size) / 2.0
    with np.errstate(invalid="ignore"):
        m &= (np.abs(along) <= half[0]) & (np.abs(across) <= half[1]) & (np.abs(d2) <= half[2])
        speed = np.abs(cols["doppler"])
        if box.min_abs_doppler_mps is not None:
            m &= speed >= box.min_abs_doppler_mps
        if box.max_abs_doppler_mps is not None:
            m &= speed <= box.max_abs_doppler_mps
    return m


def apply_boxes(cols: dict[str, np.ndarray], boxes: list[Box]) -> tuple[np.ndarray, list[dict]]:
    """Label per return (int8, -1 where no box holds it) and per-box counts.

    Boxes apply in file order; a later box overrides an earlier one on the returns both hold.
    ``returns`` counts what a box finally labels, ``inside`` what it holds, ``overridden``
    what a later box took over; ``in_interval_without_position`` the returns of an ``enu``
    box's interval that have no synchronised position."""
    n = len(cols["t_utc_ns"])
    label = np.full(n, -1, np.int8)
    owner = np.full(n, -1, np.int64)
    masks = []
    for k, box in enumerate(boxes):
        m = inside(box, cols)
        masks.append(m)
        label[m] = box.class_id
        owner[m] = k
    stats = []
    for k, (box, m) in enumerate(zip(boxes, masks)):
        s = {
            "box": box.index,
            "class": box.label,
            "frame": box.frame,
            "inside": int(m.sum()),
            "returns": int((owner == k).sum()),
            "overridden": int((m & (owner != k)).sum()),
        }
        if box.name is not None:
            s["name"] = box.name
        if box.frame == "enu":
            t = cols["t_utc_ns"]
            during = (t >= box.t_start_ns) & (t <= box.t_end_ns)
            s["in_interval_without_position"] = int((during & np.isnan(cols["e"])).sum())
        stats.append(s)
    return label, stats


def _f64(df: pl.DataFrame, c: str) -> np.ndarray:
    return df[c].cast(pl.Float64).fill_null(np.nan).to_numpy()


def box_labels(
    points: pl.DataFrame, boxes: dict[str, list[Box]], files: dict[str, Path] | None = None
) -> tuple[pl.DataFrame, dict, list[str]]:
    """Labels of every boxes file over the returns of ``points``.

    ``points``: key, ``t_utc_ns``, ``x, y, z, doppler``, ``e, n, u`` (null without a pose).
    Returns (key + label int8 of every boxed return, stats per recording, warnings: one per
    box that labels nothing). A boxes file for a recording with no returns is an error."""
    files = files or {}
    frames, stats, warnings = [], {}, []
    recs = set(points["recording"].unique().to_list()) if points.height else set()
    for rec, bx in sorted(boxes.items()):
        where = str(files.get(rec, f"labels/{rec}{BOX_SUFFIX}"))
        if rec not in recs:
            if bx:
                raise BoxFileError(
                    f"{where}: no ingested recording named {rec!r} (the file name must be "
                    f"<MCAP stem>{BOX_SUFFIX}); recordings: {sorted(recs)}"
                )
            continue
        part = points.filter(pl.col("recording") == rec)
        cols = {c: _f64(part, c) for c in ("x", "y", "z", "doppler", "e", "n", "u")}
        cols["t_utc_ns"] = part["t_utc_ns"].cast(pl.Int64).to_numpy()
        label, per_box = apply_boxes(cols, bx)
        for s in per_box:
            if s["returns"] == 0:
                warnings.append(
                    f"{where}: box {s['box']} ({s['class']}) labels no return"
                    + (f" ({s['overridden']} taken over by later boxes)" if s["overridden"] else "")
                )
        hit = label >= 0
        frames.append(
            part.filter(pl.Series(hit))
            .select(*KEY)
            .with_columns(pl.Series("label", label[hit], dtype=pl.Int8))
        )
        stats[rec] = {"file": where, "boxes": per_box, "labelled": int(hit.sum())}
    if not frames:
        return pl.DataFrame(schema={**KEY_DTYPES, "label": pl.Int8}), stats, warnings
    return pl.concat(frames).cast(KEY_DTYPES), stats, warnings


def load_campaign_boxes(campaign_dir: str | Path) -> tuple[dict[str, list[Box]], dict[str, Path]]:
    files = box_files(campaign_dir)
    return {rec: load_boxes(p) for rec, p in files.items()}, files


def dump_boxes(boxes: list[dict], path: str | Path) -> None:
    """Write boxes (mappings with the contract's keys) as a boxes file, times as strings."""
    from pipeline.core.base.files import write_text

    write_text(yaml.safe_dump(boxes, sort_keys=False, default_flow_style=None), Path(path))


def utc_string(t_ns: int) -> str:
    """UTC ns -> RFC 3339 with nanoseconds trimmed of trailing zeros, e.g. ...T10:00:03.5Z."""
    sec, ns = divmod(int(t_ns), 1_000_000_000)
    base = dt.datetime.fromtimestamp(sec, dt.UTC).strftime("%Y-%m-%dT%H:%M:%S")
    frac = f"{ns:09d}".rstrip("0")
    return f"{base}.{frac}Z" if frac else f"{base}Z"
