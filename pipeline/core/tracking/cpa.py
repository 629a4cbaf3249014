"""Closest approach and alerts of tracks relative to the host's own track, columnar.

With relative position r = p_track - p_host and relative velocity v = v_track - v_host, both
held constant: TCPA = -r.v / |v|^2 (0 when the two are separating or not moving relative to
each other), CPA = |r + v TCPA|, closing speed = -r.v / |r| (positive: closing), bearing the
true bearing of r from north, clockwise, in degrees [0, 360), elevation above the horizontal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

ALERT_LEVELS: tuple[str, ...] = ("none", "advisory", "caution", "warning")


@dataclass(frozen=True)
class Approach:
    range_m: np.ndarray
    bearing_deg: np.ndarray
    elevation_deg: np.ndarray
    closing_mps: np.ndarray
    cpa_m: np.ndarray
    tcpa_s: np.ndarray


def closest_approach(rel_pos: np.ndarray, rel_vel: np.ndarray) -> Approach:
    r = np.atleast_2d(np.asarray(rel_pos, dtype=np.float64))
    v = np.atleast_2d(np.asarray(rel_vel, dtype=np.float64))
    rng = np.linalg.norm(r, axis=1)
    rv = np.einsum("ij,ij->i", r, v)
    vv = np.einsum("ij,ij->i", v, v)
    with np.errstate(invalid="ignore", divide="ignore"):
        tcpa = np.where(vv > 1e-12, -rv / vv, 0.0)
        closing = np.where(rng > 0, -rv / rng, 0.0)
    tcpa = np.maximum(tcpa, 0.0)
    cpa = np.linalg.norm(r + v * tcpa[:, None], axis=1)
    bearing = np.mod(np.degrees(np.arctan2(r[:, 0], r[:, 1])), 360.0)
    elev = np.degrees(np.arctan2(r[:, 2], np.hypot(r[:, 0], r[:, 1])))
    return Approach(rng, bearing, elev, closing, cpa, tcpa)


def alert_level(
    cpa_m: np.ndarray,
    tcpa_s: np.ndarray,
    range_m: np.ndarray,
    *,
    warning_cpa_m: float,
    warning_tcpa_s: float,
    caution_cpa_m: float,
    caution_tcpa_s: float,
    advisory_range_m: float,
) -> np.ndarray:
    """int8 level per track, an index of ALERT_LEVELS: warning when the CPA is within
    warning_cpa_m in at most warning_tcpa_s (or the track is already that close), caution
    likewise with the caution thresholds, advisory inside advisory_range_m."""
    cpa_m, tcpa_s, range_m = (np.asarray(a, dtype=np.float64) for a in (cpa_m, tcpa_s, range_m))
    level = np.zeros(cpa_m.shape, dtype=np.int8)
    level[range_m <= advisory_range_m] = 1
    caution = ((cpa_m <= caution_cpa_m) & (tcpa_s <= caution_tcpa_s)) | (range_m <= caution_cpa_m)
    level[caution] = 2
    warning = ((cpa_m <= warning_cpa_m) & (tcpa_s <= warning_tcpa_s)) | (range_m <= warning_cpa_m)
    level[warning] = 3
    return level


def alert_text(class_name: str, level: int, cpa_m: float, tcpa_s: float, range_m: float) -> str:
    """e.g. 'warning: airplane, CPA 40 m in 6 s (range 120 m)'."""
    return (
        f"{ALERT_LEVELS[level]}: {class_name}, CPA {cpa_m:.0f} m in {tcpa_s:.0f} s "
        f"(range {range_m:.0f} m)"
    )
