"""Region labelling (stage `label_region`) (the paper's airplane circuit areas).

Each Feature of ``<campaign>/regions/*.geojson`` labels the returns inside its Polygon,
between ``min_height_m`` and ``max_height_m`` above the ground station altitude, with
``|doppler| >= min_abs_doppler_mps`` if given, and ``start_utc <= t <= end_utc`` if given.

Where the test happens: the returns' ENU positions are converted to WGS84 lat/lon/alt
(``geo.enu_to_geodetic``) and tested against the polygon as written. RFC 7946 defines
polygon edges as straight lines in lon/lat, so this is exact for any region size, and
the height band is then the true altitude difference to the ground station (the ENU ``u``
drops below it with distance through Earth curvature). Only returns that pass a cheap,
conservative ENU prefilter (time, doppler, the polygon's ENU bounding box plus a margin)
are converted, which keeps the stage fast on a million returns.

Features are applied in file-name order, then feature order; a return inside several
features keeps the first and is counted in ``reports/labels/region.json``.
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

from pipeline.core.geo import enu_to_geodetic, geodetic_to_enu
from pipeline.core.schema import CLASS_IDS, CLASS_NAMES, KEY, KEY_DTYPES

EARTH_RADIUS_M = 6_371_000.0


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
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise RegionError(f"{where}: property `{key}` must be a finite number, got {v!r}")
    return float(v)


def parse_regions(doc: dict, file: str) -> list[Region]:
    """Validate one GeoJSON FeatureCollection; errors name the file and the feature index."""
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        raise RegionError(f"{file}: expected a GeoJSON FeatureCollection")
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
        label = props.get("label")
        if label not in CLASS_IDS:
            raise RegionError(f"{where}: `label` {label!r} is not one of {list(CLASS_NAMES)}")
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
            doc = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise RegionError(f"{path}: not valid JSON: {exc}") from None
        regions += parse_regions(doc, str(path))
    return regions


def label_region(
    points: pl.DataFrame, regions: list[Region], origin: tuple[float, float, float]
) -> tuple[pl.DataFrame, dict]:
    """Key + label (int8, sorted by key) of the returns inside a region; and counts."""
    n = points.height
    e, nn, u, dop = (
        points[c].cast(pl.Float64).fill_null(np.nan).to_numpy() for c in ("e", "n", "u", "doppler")
    )
    t = points["t_utc_ns"].cast(pl.Int64).to_numpy()
    label = np.full(n, -1, dtype=np.int8)
    stats: dict = {
        "returns": n,
        "returns_without_position": int((~np.isfinite(e)).sum()),
        "regions": {},
        "in_several_regions": 0,
    }
    for r in regions:
        cand = np.isfinite(e) & np.isfinite(nn) & np.isfinite(u)
        if r.min_abs_doppler_mps is not None:
            cand &= np.abs(dop) >= r.min_abs_doppler_mps
        if r.start_utc_ns is not None:
            cand &= t >= r.start_utc_ns
        if r.end_utc_ns is not None:
            cand &= t <= r.end_utc_ns
        # Conservative ENU prefilter: the polygon's vertex box plus a margin for edge
        # curvature between lon/lat and ENU, and the height band plus the curvature drop.
        lon_v, lat_v = shapely.get_coordinates(r.polygon).T
        ve, vn, _ = geodetic_to_enu(lat_v, lon_v, np.full(lat_v.shape, origin[2]), origin)
        span = max(np.ptp(ve), np.ptp(vn))
        reach = float(np.max(np.hypot(ve, vn)))
        margin = 10.0 + 0.01 * span
        drop = (reach + margin) ** 2 / (2 * EARTH_RADIUS_M) + 10.0
        with np.errstate(invalid="ignore"):
            cand &= (
                (e >= ve.min() - margin)
                & (e <= ve.max() + margin)
                & (nn >= vn.min() - margin)
                & (nn <= vn.max() + margin)
                & (u >= r.min_height_m - drop)
                & (u <= r.max_height_m + drop)
            )
        idx = np.flatnonzero(cand)
        lat, lon, alt = enu_to_geodetic(e[idx], nn[idx], u[idx], origin)
        height = alt - origin[2]
        ok = (
            (height >= r.min_height_m)
            & (height <= r.max_height_m)
            & shapely.contains_xy(r.polygon, lon, lat)
        )
        hit = idx[ok]
        already = label[hit] >= 0
        stats["in_several_regions"] += int(already.sum())
        label[hit[~already]] = r.label
        stats["regions"][r.source] = {
            "label": CLASS_NAMES[r.label],
            "inside": int(hit.size),
            "prefilter_candidates": int(idx.size),
        }
    labelled = label >= 0
    stats["labelled"] = int(labelled.sum())
    out = (
        points.select(KEY)
        .with_columns(label=pl.Series(label, dtype=pl.Int8))
        .filter(pl.Series(labelled))
        .cast(KEY_DTYPES)
        .sort(list(KEY))
    )
    return out, stats
