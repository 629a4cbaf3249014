"""Readers of the campaign's hand-made label files (DATA_FORMATS.md): ``labels/<recording>.csv``
(manual point labels) and ``regions/*.geojson`` (region labels).

Both are forgiving where users' tools differ and strict where a value would be misread:
CSV header names are stripped of spaces and a UTF-8 BOM is accepted; class names match
case-insensitively; a bare GeoJSON ``Feature`` is a one-feature collection; numbers written
as strings are refused with a hint. Every error names the file and the line or feature.
Used by the merge_labels and label_region stages and by the campaign doctor.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import polars as pl
import shapely
from shapely.geometry import shape

from pipeline.core.base.schema import CLASS_IDS, CLASS_NAMES, KEY, KEY_DTYPES

MAX_ROWS_SHOWN = 5
LABEL_COLUMNS = ("stamp_ns", "point", "label")


class LabelFileError(ValueError):
    """A labels/*.csv, truth/*.parquet or label table that does not follow the contract."""


def _rows(lines: np.ndarray) -> str:
    shown = ", ".join(str(int(v)) for v in lines[:MAX_ROWS_SHOWN])
    more = f" (and {lines.size - MAX_ROWS_SHOWN} more)" if lines.size > MAX_ROWS_SHOWN else ""
    return f"{shown}{more}"


def parse_manual_labels(raw: pl.DataFrame, recording: str, file: str) -> tuple[pl.DataFrame, dict]:
    """Validate one manual label file read as strings: key + label (int8) + CSV line, and counts.

    Errors name the file and the first offending CSV lines (line 1 is the header). Whether
    the keys match returns is checked against the ingested returns by ``load_manual_labels``.
    """
    raw = raw.rename({c: c.lstrip("\ufeff").strip() for c in raw.columns})
    missing = [c for c in LABEL_COLUMNS if c not in raw.columns]
    if missing:
        raise LabelFileError(
            f"{file}: missing column(s) {missing}; expected header `stamp_ns,point,label`; "
            f"header found: {raw.columns}"
        )
    df = raw.select("stamp_ns", "point", "label").with_row_index("line", offset=2)
    typed = df.with_columns(
        pl.col("stamp_ns").str.strip_chars().cast(pl.Int64, strict=False).alias("stamp_ns_i"),
        pl.col("point").str.strip_chars().cast(pl.Int32, strict=False).alias("point_i"),
        pl.col("label").str.strip_chars().str.to_lowercase().alias("label_s"),
    )
    bad_int = typed.filter(pl.col("stamp_ns_i").is_null() | pl.col("point_i").is_null())
    if bad_int.height:
        first = bad_int.select("stamp_ns", "point", "label").row(0, named=True)
        raise LabelFileError(
            f"{file}: line(s) {_rows(bad_int['line'].to_numpy())}: stamp_ns and "
            f"point must be integers (first: {first})"
        )
    unknown = typed.filter(
        ~pl.col("label_s").is_in(list(CLASS_NAMES)) | pl.col("label_s").is_null()
    )
    if unknown.height:
        names = unknown["label"].unique(maintain_order=True).to_list()[:MAX_ROWS_SHOWN]
        ids = [n for n in names if n is not None and n.strip().isdigit()]
        hint = f" (labels are class names, not ids: {dict(enumerate(CLASS_NAMES))})" if ids else ""
        raise LabelFileError(
            f"{file}: line(s) {_rows(unknown['line'].to_numpy())}: unknown class "
            f"name(s) {names}; expected one of {list(CLASS_NAMES)} (any case){hint}"
        )
    typed = typed.select(
        "line",
        pl.lit(recording).alias("recording"),
        pl.col("stamp_ns_i").alias("stamp_ns"),
        pl.col("point_i").alias("point"),
        pl.col("label_s").replace_strict(CLASS_IDS, return_dtype=pl.Int8).alias("label"),
    )
    per_key = typed.group_by("stamp_ns", "point").agg(
        pl.col("label").n_unique().alias("n_classes"), pl.col("line")
    )
    clash = per_key.filter(pl.col("n_classes") > 1)
    if clash.height:
        lines = np.sort(clash.explode("line")["line"].to_numpy())
        raise LabelFileError(
            f"{file}: line(s) {_rows(lines)}: the same point is labelled with different classes"
        )
    out = (
        typed.unique(["stamp_ns", "point"], keep="first", maintain_order=True)
        .cast(KEY_DTYPES)
        .sort(list(KEY))
    )
    return out, {
        "rows": raw.height,
        "labelled": out.height,
        "duplicate_rows_same_class": raw.height - out.height,
    }


def read_label_csv(path: str | Path) -> pl.DataFrame:
    """One labels/*.csv as string columns, header names stripped of spaces and a BOM."""
    path = Path(path)
    try:
        raw = pl.read_csv(path, infer_schema=False, encoding="utf8")
    except Exception as exc:  # polars raises ComputeError/NoDataError for broken CSV
        raise LabelFileError(f"{path}: not a readable CSV: {exc}") from None
    names = [c.lstrip("\ufeff").strip() for c in raw.columns]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise LabelFileError(f"{path}: header names {dup} appear more than once")
    return raw.rename(dict(zip(raw.columns, names)))


class RegionError(ValueError):
    """A regions/*.geojson file that does not follow the contract."""


@dataclass(frozen=True)
class Region:
    source: str  # "<file>#<feature index>"
    label: int
    polygon: shapely.Geometry  # lon/lat
    min_height_m: float
    max_height_m: float
    min_abs_doppler_mps: float | None = None
    start_utc_ns: int | None = None
    end_utc_ns: int | None = None


def _parse_utc_ns(value, where: str, key: str) -> int | None:
    if value is None:
        return None
    try:
        dt = datetime.fromisoformat(str(value).replace("Z", "+00:00"))
    except ValueError:
        raise RegionError(f"{where}: `{key}` {value!r} is not an ISO 8601 time") from None
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=UTC)
    delta = dt - datetime(1970, 1, 1, tzinfo=UTC)
    return (delta.days * 86_400 + delta.seconds) * 1_000_000_000 + delta.microseconds * 1000


def _number(props: dict, key: str, where: str, required: bool) -> float | None:
    v = props.get(key)
    if v is None:
        if required:
            raise RegionError(f"{where}: property `{key}` is required (a number)")
        return None
    if isinstance(v, str):
        try:
            float(v)
        except ValueError:
            pass
        else:
            raise RegionError(
                f"{where}: property `{key}` is the string {v!r}; write it as a JSON number, "
                f"without quotes ({key}: {v.strip()})"
            )
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise RegionError(f"{where}: property `{key}` must be a finite number, got {v!r}")
    return float(v)


def parse_regions(doc: dict, file: str) -> list[Region]:
    """Validate one GeoJSON FeatureCollection (or a single Feature, read as a collection of
    one); errors name the file and the feature index."""
    if isinstance(doc, dict) and doc.get("type") == "Feature":
        doc = {"type": "FeatureCollection", "features": [doc]}
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        got = doc.get("type") if isinstance(doc, dict) else type(doc).__name__
        raise RegionError(
            f"{file}: expected a GeoJSON FeatureCollection (or one Feature), got {got!r}"
        )
    feats = doc.get("features")
    if not isinstance(feats, list):
        raise RegionError(f"{file}: `features` must be a list")
    regions = []
    for i, feat in enumerate(feats):
        where = f"{file}: feature {i}"
        if not isinstance(feat, dict) or feat.get("type") != "Feature":
            raise RegionError(f"{where}: expected a GeoJSON Feature")
        props = feat.get("properties") or {}
        geom = feat.get("geometry")
        if not isinstance(geom, dict) or geom.get("type") not in ("Polygon", "MultiPolygon"):
            got = geom.get("type") if isinstance(geom, dict) else geom
            raise RegionError(f"{where}: geometry must be a Polygon (or MultiPolygon), got {got!r}")
        try:
            poly = shape(geom)
        except Exception as exc:  # shapely raises several types for malformed rings
            raise RegionError(f"{where}: malformed polygon coordinates ({exc})") from None
        if poly.is_empty or not poly.is_valid or poly.area <= 0:
            reason = shapely.is_valid_reason(poly) if not poly.is_empty else "empty"
            raise RegionError(
                f"{where}: invalid polygon ({reason}); rings must be closed, "
                f"non-self-intersecting, in (lon, lat) order"
            )
        minx, miny, maxx, maxy = poly.bounds
        if minx < -180 or maxx > 180 or miny < -90 or maxy > 90:
            raise RegionError(
                f"{where}: coordinates outside lon [-180, 180] / lat [-90, 90]; "
                f"GeoJSON positions are (lon, lat)"
            )
        raw_label = props.get("label")
        label = raw_label.strip().lower() if isinstance(raw_label, str) else raw_label
        if label not in CLASS_IDS:
            hint = (
                f" (labels are class names, not ids: {dict(enumerate(CLASS_NAMES))})"
                if isinstance(raw_label, int) or (isinstance(label, str) and label.isdigit())
                else ""
            )
            raise RegionError(
                f"{where}: `label` {raw_label!r} is not one of {list(CLASS_NAMES)} (any case){hint}"
            )
        lo = _number(props, "min_height_m", where, required=True)
        hi = _number(props, "max_height_m", where, required=True)
        if lo > hi:
            raise RegionError(f"{where}: min_height_m ({lo}) > max_height_m ({hi})")
        dop = _number(props, "min_abs_doppler_mps", where, required=False)
        if dop is not None and dop < 0:
            raise RegionError(f"{where}: min_abs_doppler_mps must be >= 0, got {dop}")
        t0 = _parse_utc_ns(props.get("start_utc"), where, "start_utc")
        t1 = _parse_utc_ns(props.get("end_utc"), where, "end_utc")
        if t0 is not None and t1 is not None and t0 > t1:
            raise RegionError(f"{where}: start_utc is after end_utc")
        shapely.prepare(poly)
        regions.append(Region(f"{file}#{i}", CLASS_IDS[label], poly, lo, hi, dop, t0, t1))
    return regions


def load_regions(campaign_dir: str | Path) -> list[Region]:
    regions = []
    for path in sorted(Path(campaign_dir, "regions").glob("*.geojson")):
        try:
            doc = json.loads(path.read_text(encoding="utf-8-sig"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise RegionError(f"{path}: not valid JSON: {exc}") from None
        regions += parse_regions(doc, str(path))
    return regions
