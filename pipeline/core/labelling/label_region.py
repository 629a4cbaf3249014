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

import numpy as np
import polars as pl
import shapely

from pipeline.core.base.geo import enu_to_geodetic, geodetic_to_enu
from pipeline.core.base.schema import CLASS_NAMES, KEY, KEY_DTYPES
from pipeline.core.inputs.label_files import (  # noqa: F401 - the GeoJSON reader lives there
    Region,
    RegionError,
    load_regions,
    parse_regions,
)

EARTH_RADIUS_M = 6_371_000.0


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
