"""The paper's sensor characterisation (its Figures 4 and 5), measured from the labelled
returns: the computations of stage `characterise` (its figures are in core.figures).

For every labelled class (not the default ``ground``) with at least
``characterise.min_returns`` returns:
- detection areas in the azimuth plane (range against azimuth) and the elevation plane
  (range against elevation), with the coverage boundary = the largest range seen per
  ``angle_bin_deg`` angle bin; the numbers go to ``coverage.json``;
- power (RCS proxy) rose plots by azimuth and by elevation.
Per recording: the bird's-eye view of the returns coloured by label with the targets' GPS
tracks and the host's positions, and the timeline of returns per second by class with each
GPS target's range (the paper's Figure 5).

Angles are the radar-frame azimuth (positive left) and elevation (positive up) of ingest.
Outputs: reports/characterisation/{*.png, coverage.json, README.md}.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline.core.base.params import CharacteriseParams
from pipeline.core.base.schema import (
    CLASS_DISPLAY,
    CLASS_NAMES,
    DEFAULT_CLASS,
)

# Returns closer than this fraction of the class's max range count as "short range".
SHORT_RANGE_FRACTION = 0.5
N_POWER_BANDS = 4
MAX_TRACK_GAP_S = 1.0
DPI = 90


# ---------------------------------------------------------------- pure computations


def boundary(
    angle_deg: np.ndarray, range_m: np.ndarray, bin_deg: float, lim_deg: float = 90.0
) -> dict:
    """Coverage boundary: the largest range per angle bin (bins of ``bin_deg`` over +-lim).

    Returns bin centres, max range (nan where a bin is empty) and return counts per bin.
    """
    edges = np.arange(-lim_deg, lim_deg + bin_deg / 2, bin_deg)
    idx = np.digitize(angle_deg, edges) - 1
    ok = (idx >= 0) & (idx < edges.size - 1)
    nb = edges.size - 1
    max_r = np.full(nb, -np.inf)
    np.maximum.at(max_r, idx[ok], range_m[ok])
    counts = np.bincount(idx[ok], minlength=nb)
    max_r[counts == 0] = np.nan
    # 99th percentile per bin: the boundary without the strongest-fluctuation tail
    q99 = np.full(nb, np.nan)
    order = np.argsort(idx[ok], kind="stable")
    groups = np.split(range_m[ok][order], np.cumsum(counts)[:-1])
    for k, g in enumerate(groups):  # a loop over angle bins, not points
        if g.size:
            q99[k] = np.quantile(g, 0.99)
    return {
        "centre_deg": (edges[:-1] + edges[1:]) / 2,
        "max_range_m": max_r,
        "q99_range_m": q99,
        "returns": counts,
    }


def extent_by_range(range_m: np.ndarray, angle_deg: np.ndarray, bin_m: float) -> dict:
    """Largest |angle| per range bin: how wide the target is seen at each distance."""
    if range_m.size == 0:
        return {
            "range_lo_m": np.zeros(0),
            "max_abs_angle_deg": np.zeros(0),
            "returns": np.zeros(0, int),
        }
    nb = int(np.floor(range_m.max() / bin_m)) + 1
    idx = np.clip((range_m // bin_m).astype(np.int64), 0, nb - 1)
    ext = np.full(nb, -np.inf)
    np.maximum.at(ext, idx, np.abs(angle_deg))
    counts = np.bincount(idx, minlength=nb)
    ext[counts == 0] = np.nan
    return {"range_lo_m": np.arange(nb) * bin_m, "max_abs_angle_deg": ext, "returns": counts}


def _r(v, nd=2):
    return None if v is None or not np.isfinite(v) else round(float(v), nd)


def coverage(range_m, azimuth_deg, elevation_deg, power, p: CharacteriseParams) -> dict:
    """The coverage numbers of one class (all angles in degrees, ranges in metres)."""
    r = np.asarray(range_m, np.float64)
    az = np.asarray(azimuth_deg, np.float64)
    el = np.asarray(elevation_deg, np.float64)
    pw = np.asarray(power, np.float64)
    out: dict = {"returns": int(r.size)}
    if r.size == 0:
        return out
    max_r = float(r.max())
    short = r <= SHORT_RANGE_FRACTION * max_r
    out.update(
        {
            "max_range_m": _r(max_r),
            "range_q99_m": _r(np.quantile(r, 0.99)),
            "range_q999_m": _r(np.quantile(r, 0.999)),
            "min_range_m": _r(r.min()),
            "azimuth_min_deg": _r(az.min()),
            "azimuth_max_deg": _r(az.max()),
            "azimuth_extent_deg": _r(np.abs(az).max()),
            "azimuth_extent_q99_deg": _r(np.quantile(np.abs(az), 0.99)),
            "azimuth_extent_short_range_deg": _r(np.abs(az[short]).max()) if short.any() else None,
            "elevation_min_deg": _r(el.min()),
            "elevation_max_deg": _r(el.max()),
            "elevation_extent_deg": _r(np.abs(el).max()),
            "elevation_extent_q99_deg": _r(np.quantile(np.abs(el), 0.99)),
            "elevation_extent_short_range_deg": _r(np.abs(el[short]).max())
            if short.any()
            else None,
            "short_range_m": _r(SHORT_RANGE_FRACTION * max_r),
            "power_db": {
                "q10": _r(np.quantile(pw, 0.1)),
                "median": _r(np.median(pw)),
                "q90": _r(np.quantile(pw, 0.9)),
            },
        }
    )
    for plane, ang in (("azimuth", az), ("elevation", el)):
        b = boundary(ang, r, p.angle_bin_deg)
        keep = b["returns"] > 0
        out[f"{plane}_boundary"] = [
            {"angle_deg": _r(c), "max_range_m": _r(m), "q99_range_m": _r(q), "returns": int(k)}
            for c, m, q, k in zip(
                b["centre_deg"][keep],
                b["max_range_m"][keep],
                b["q99_range_m"][keep],
                b["returns"][keep],
            )
        ]
        x = extent_by_range(r, ang, p.range_bin_m)
        keep = x["returns"] > 0
        out[f"{plane}_extent_by_range"] = [
            {"range_lo_m": _r(lo), "max_abs_angle_deg": _r(m), "returns": int(k)}
            for lo, m, k in zip(
                x["range_lo_m"][keep], x["max_abs_angle_deg"][keep], x["returns"][keep]
            )
        ]
    return out


def classes_to_characterise(labels: np.ndarray, min_returns: int) -> list[str]:
    counts = np.bincount(labels.astype(np.int64), minlength=len(CLASS_NAMES))
    return [c for i, c in enumerate(CLASS_NAMES) if c != DEFAULT_CLASS and counts[i] >= min_returns]


def track_range(t_ns: np.ndarray, host: pl.DataFrame, target: pl.DataFrame) -> np.ndarray:
    """Host-target distance at ``t_ns`` (nan where either log has a gap > MAX_TRACK_GAP_S)."""
    out = []
    for df in (host, target):
        tt = df["t_utc_ns"].to_numpy()
        if tt.size < 2:
            return np.full(t_ns.shape, np.nan)
        pos = np.stack([np.interp(t_ns, tt, df[c].to_numpy()) for c in ("e", "n", "u")], axis=1)
        j = np.clip(np.searchsorted(tt, t_ns), 1, tt.size - 1)
        gap = (tt[j] - tt[j - 1]) > MAX_TRACK_GAP_S * 1e9
        outside = (t_ns < tt[0]) | (t_ns > tt[-1])
        pos[gap | outside] = np.nan
        out.append(pos)
    return np.linalg.norm(out[0] - out[1], axis=1)


def readme(cov: dict, figures: dict) -> str:
    lines = [
        "# Sensor characterisation",
        "",
        "Measured from the labelled returns (the paper's Figures 4 and 5). Angles are the radar",
        "frame's azimuth (positive left) and elevation (positive up); the coverage boundary is",
        "the largest range seen per angle bin. Short range = within "
        f"{SHORT_RANGE_FRACTION:.0%} of the class's max range.",
        "",
        "| class | returns | max range (m) | range q99.9 (m) | range q99 (m) "
        "| azimuth extent (deg) | "
        "azimuth at short range (deg) | elevation extent (deg) | elevation at short range (deg) | "
        "median power (dB) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for c, v in cov["classes"].items():
        lines.append(
            f"| {CLASS_DISPLAY[c]} | {v['returns']} | {v['max_range_m']} | {v['range_q999_m']} | "
            f"{v['range_q99_m']} | "
            f"{v['azimuth_extent_deg']} | {v['azimuth_extent_short_range_deg']} | "
            f"{v['elevation_extent_deg']} | {v['elevation_extent_short_range_deg']} | "
            f"{v['power_db']['median']} |"
        )
    if cov["skipped_classes"]:
        lines += [
            "",
            "Not characterised (fewer than min_returns returns): "
            + ", ".join(f"{k} ({v})" for k, v in cov["skipped_classes"].items()),
        ]
    lines += [
        "",
        "## Detection areas",
        "",
        f"![detection areas]({figures['detection_areas']})",
        "",
        "## Power (RCS proxy) by angle",
        "",
    ]
    for c, f in figures["power_rose"].items():
        lines += [f"### {CLASS_DISPLAY[c]}", "", f"![power rose {c}]({f})", ""]
    lines += [
        "## Recordings: bird's-eye view and returns over time",
        "",
        "Look for returns coloured as a target far from its GPS track, or target returns",
        "left as ground near it (the paper's manual check).",
        "",
    ]
    for rec, f in figures["recordings"].items():
        lines += [f"### {rec}", "", f"![{rec}]({f})", ""]
    return "\n".join(lines)
