"""Geodesy and frames: WGS84 <-> local ENU, radar FLU frame <-> ENU.

Conventions (DATA_FORMATS.md, DESIGN.md):
- Local frame: East-North-Up about the campaign's ground station, metres, through
  pyproj's topocentric pipeline (cartesian ECEF then topocentric). Every altitude of a
  campaign shares one datum (``altitude_datum``), so heights go into the pipeline as they
  are; a constant geoid undulation over a few km shifts all positions alike.
- Radar frame: x forward, y left, z up (ROS REP-103 FLU), metres.
- Attitude: yaw is the compass heading (0 = north, clockwise positive), pitch positive
  nose up, roll positive right side down (the aerospace convention DJI logs use).
  The radar mount (yaw, pitch, roll) rotates radar axes into host body axes with the same
  convention.
- Angles are stored in degrees; trigonometry converts here, once.

The paper's printed transform (Section "Labeling") writes sin(alpha + psi) for both the
x and z components and uses the elevation for y; that is a typesetting slip. We implement
the geometrically correct rotation: body FLU -> FRD, then the yaw-pitch-roll rotation of
the aerospace convention into NED, then NED -> ENU.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from pyproj import Transformer

# FLU <-> FRD: flip y and z.
_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])
# NED -> ENU: (n, e, d) -> (e, n, -d).
_NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


@lru_cache(maxsize=16)
def _topocentric(lat0_deg: float, lon0_deg: float, h0_m: float) -> Transformer:
    pipeline = (
        "+proj=pipeline "
        "+step +proj=cart +ellps=WGS84 "
        f"+step +proj=topocentric +ellps=WGS84 +lat_0={lat0_deg!r} +lon_0={lon0_deg!r} "
        f"+h_0={h0_m!r}"
    )
    return Transformer.from_pipeline(pipeline)


def geodetic_to_enu(lat_deg, lon_deg, alt_m, origin: tuple[float, float, float]):
    """WGS84 latitude, longitude (degrees), height (m) -> local (e, n, u) in metres.

    ``origin`` is (lat_deg, lon_deg, alt_m) of the ground station.
    """
    t = _topocentric(float(origin[0]), float(origin[1]), float(origin[2]))
    e, n, u = t.transform(
        np.asarray(lon_deg, dtype=np.float64),
        np.asarray(lat_deg, dtype=np.float64),
        np.asarray(alt_m, dtype=np.float64),
    )
    return np.asarray(e), np.asarray(n), np.asarray(u)


def enu_to_geodetic(e, n, u, origin: tuple[float, float, float]):
    """Local (e, n, u) in metres -> WGS84 (lat_deg, lon_deg, alt_m)."""
    t = _topocentric(float(origin[0]), float(origin[1]), float(origin[2]))
    lon, lat, alt = t.transform(
        np.asarray(e, dtype=np.float64),
        np.asarray(n, dtype=np.float64),
        np.asarray(u, dtype=np.float64),
        direction="INVERSE",
    )
    return np.asarray(lat), np.asarray(lon), np.asarray(alt)


def ypr_matrix(yaw_deg, pitch_deg, roll_deg) -> np.ndarray:
    """Aerospace rotation Rz(yaw) Ry(pitch) Rx(roll), FRD body -> NED; shape (..., 3, 3)."""
    y = np.radians(np.asarray(yaw_deg, dtype=np.float64))
    p = np.radians(np.asarray(pitch_deg, dtype=np.float64))
    r = np.radians(np.asarray(roll_deg, dtype=np.float64))
    y, p, r = np.broadcast_arrays(y, p, r)
    cy, sy, cp, sp, cr, sr = np.cos(y), np.sin(y), np.cos(p), np.sin(p), np.cos(r), np.sin(r)
    m = np.empty(y.shape + (3, 3))
    m[..., 0, 0] = cy * cp
    m[..., 0, 1] = cy * sp * sr - sy * cr
    m[..., 0, 2] = cy * sp * cr + sy * sr
    m[..., 1, 0] = sy * cp
    m[..., 1, 1] = sy * sp * sr + cy * cr
    m[..., 1, 2] = sy * sp * cr - cy * sr
    m[..., 2, 0] = -sp
    m[..., 2, 1] = cp * sr
    m[..., 2, 2] = cp * cr
    return m


def radar_to_enu_matrix(yaw_deg, pitch_deg=0.0, roll_deg=0.0, mount=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Rotation taking radar-frame (FLU) vectors to ENU vectors; shape (..., 3, 3).

    ``mount`` is the radar's (yaw, pitch, roll) in degrees relative to the host body.
    """
    host = ypr_matrix(yaw_deg, pitch_deg, roll_deg)
    mnt = ypr_matrix(*mount)
    return _NED_TO_ENU @ host @ mnt @ _FLU_TO_FRD


def radar_to_enu(
    x, y, z, host_e, host_n, host_u, yaw_deg, pitch_deg=0.0, roll_deg=0.0, mount=(0.0, 0.0, 0.0)
):
    """Radar-frame point(s) (x fwd, y left, z up) -> ENU positions, given the host pose."""
    # Same rotation as radar_to_enu_matrix, applied component-wise: building (N, 3, 3)
    # matrices and chaining matmuls costs ~7x more for the ~1e6 returns of a campaign.
    fixed = ypr_matrix(*mount) @ _FLU_TO_FRD  # radar FLU -> body FRD, one 3x3
    x, y, z = (np.asarray(a, np.float64) for a in (x, y, z))
    bx = fixed[0, 0] * x + fixed[0, 1] * y + fixed[0, 2] * z
    by = fixed[1, 0] * x + fixed[1, 1] * y + fixed[1, 2] * z
    bz = fixed[2, 0] * x + fixed[2, 1] * y + fixed[2, 2] * z
    yr, pr, rr = (np.radians(np.asarray(a, np.float64)) for a in (yaw_deg, pitch_deg, roll_deg))
    cy, sy, cp, sp, cr, sr = np.cos(yr), np.sin(yr), np.cos(pr), np.sin(pr), np.cos(rr), np.sin(rr)
    # Rows of ypr_matrix (FRD body -> NED) times (bx, by, bz).
    sp_by_cr_bz = sp * (sr * by + cr * bz)
    north = cy * (cp * bx + sp_by_cr_bz) - sy * (cr * by - sr * bz)
    east = sy * (cp * bx + sp_by_cr_bz) + cy * (cr * by - sr * bz)
    down = -sp * bx + cp * (sr * by + cr * bz)
    return (east + np.asarray(host_e), north + np.asarray(host_n), -down + np.asarray(host_u))


def enu_to_radar(
    e, n, u, host_e, host_n, host_u, yaw_deg, pitch_deg=0.0, roll_deg=0.0, mount=(0.0, 0.0, 0.0)
):
    """ENU position(s) -> radar frame (x fwd, y left, z up), the inverse of radar_to_enu."""
    rot = radar_to_enu_matrix(yaw_deg, pitch_deg, roll_deg, mount)
    d = np.stack(
        np.broadcast_arrays(
            np.asarray(e, np.float64) - host_e,
            np.asarray(n, np.float64) - host_n,
            np.asarray(u, np.float64) - host_u,
        ),
        axis=-1,
    )
    v = np.einsum("...ji,...j->...i", rot, d)  # transpose: rotations are orthonormal
    return v[..., 0], v[..., 1], v[..., 2]


def cartesian_to_polar(x, y, z):
    """Radar FLU xyz -> (range_m, azimuth_deg, elevation_deg).

    Azimuth is positive to the left (counter-clockwise seen from above, atan2(y, x)),
    elevation positive up.
    """
    x, y, z = (np.asarray(a, dtype=np.float64) for a in (x, y, z))
    rng = np.sqrt(x * x + y * y + z * z)
    az = np.degrees(np.arctan2(y, x))
    el = np.degrees(np.arctan2(z, np.hypot(x, y)))
    return rng, az, el


def polar_to_cartesian(range_m, azimuth_deg, elevation_deg):
    """(range, azimuth, elevation) -> radar FLU xyz; the inverse of cartesian_to_polar."""
    r = np.asarray(range_m, dtype=np.float64)
    a = np.radians(np.asarray(azimuth_deg, dtype=np.float64))
    b = np.radians(np.asarray(elevation_deg, dtype=np.float64))
    return r * np.cos(b) * np.cos(a), r * np.cos(b) * np.sin(a), r * np.sin(b)


def wrap_deg(a):
    """Wrap angles to [0, 360)."""
    return np.mod(np.asarray(a, dtype=np.float64), 360.0)


def interp_angle_deg(t_new, t, angle_deg):
    """Circular linear interpolation of angles (degrees): 359 -> 1 passes through 0."""
    rad = np.radians(np.asarray(angle_deg, dtype=np.float64))
    unwrapped = np.unwrap(rad)
    return wrap_deg(np.degrees(np.interp(t_new, t, unwrapped)))
