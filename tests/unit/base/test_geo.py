"""Geodesy and frame transforms of pipeline/core/base/geo.py against independent computations."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.core.base import geo

ORIGIN = (55.6806, -4.1040, 190.0)
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563


def _ecef(lat_deg, lon_deg, h_m):
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    e2 = WGS84_F * (2 - WGS84_F)
    n = WGS84_A / np.sqrt(1 - e2 * np.sin(lat) ** 2)
    return np.stack(
        [
            (n + h_m) * np.cos(lat) * np.cos(lon),
            (n + h_m) * np.cos(lat) * np.sin(lon),
            (n * (1 - e2) + h_m) * np.sin(lat),
        ],
        axis=-1,
    )


def _enu_independent(lat_deg, lon_deg, h_m, origin):
    lat0, lon0 = np.radians(origin[0]), np.radians(origin[1])
    d = _ecef(lat_deg, lon_deg, h_m) - _ecef(*origin)
    r = np.array(
        [
            [-np.sin(lon0), np.cos(lon0), 0.0],
            [-np.sin(lat0) * np.cos(lon0), -np.sin(lat0) * np.sin(lon0), np.cos(lat0)],
            [np.cos(lat0) * np.cos(lon0), np.cos(lat0) * np.sin(lon0), np.sin(lat0)],
        ]
    )
    return d @ r.T


def test_enu_matches_independent_ecef_within_1cm_up_to_5km():
    rng = np.random.default_rng(0)
    n = 2000
    dist = rng.uniform(0, 5000, n)
    bearing = rng.uniform(0, 2 * np.pi, n)
    # Offsets in degrees for ~dist metres (approximate is fine: the comparison is exact geometry).
    lat = ORIGIN[0] + dist * np.cos(bearing) / 111_200.0
    lon = ORIGIN[1] + dist * np.sin(bearing) / (111_200.0 * np.cos(np.radians(ORIGIN[0])))
    h = ORIGIN[2] + rng.uniform(-50, 500, n)
    e, nn, u = geo.geodetic_to_enu(lat, lon, h, ORIGIN)
    ref = _enu_independent(lat, lon, h, ORIGIN)
    assert np.hypot(ref[:, 0], ref[:, 1]).max() > 4900  # the test really reaches 5 km
    err = np.sqrt((e - ref[:, 0]) ** 2 + (nn - ref[:, 1]) ** 2 + (u - ref[:, 2]) ** 2)
    assert err.max() < 0.01


def test_enu_known_directions_and_inverse():
    e, n, u = geo.geodetic_to_enu(ORIGIN[0], ORIGIN[1], ORIGIN[2], ORIGIN)
    assert abs(e) < 1e-6 and abs(n) < 1e-6 and abs(u) < 1e-6
    e, n, u = geo.geodetic_to_enu(ORIGIN[0] + 0.01, ORIGIN[1], ORIGIN[2], ORIGIN)
    assert abs(e) < 1e-3 and 1110 < n < 1115 and u < 0  # north, and the Earth curves away
    e, n, u = geo.geodetic_to_enu(ORIGIN[0], ORIGIN[1] + 0.01, ORIGIN[2], ORIGIN)
    assert 620 < e < 630 and abs(n) < 0.1
    lat, lon, alt = geo.enu_to_geodetic(1234.5, -2345.6, 78.9, ORIGIN)
    back = geo.geodetic_to_enu(lat, lon, alt, ORIGIN)
    assert np.allclose(back, (1234.5, -2345.6, 78.9), atol=1e-6)


S2 = np.sqrt(0.5)


@pytest.mark.parametrize(
    "yaw,pitch,roll,mount,xyz,expected",
    [
        # host yaw 0: forward is north, left is west, up is up
        (0, 0, 0, (0, 0, 0), (10, 0, 0), (0, 10, 0)),
        (0, 0, 0, (0, 0, 0), (0, 5, 0), (-5, 0, 0)),
        (0, 0, 0, (0, 0, 0), (0, 0, 3), (0, 0, 3)),
        # yaw 90: forward east, left north
        (90, 0, 0, (0, 0, 0), (10, 0, 0), (10, 0, 0)),
        (90, 0, 0, (0, 0, 0), (0, 5, 0), (0, 5, 0)),
        # yaw 225 (south-west): forward SW, left SE
        (225, 0, 0, (0, 0, 0), (10, 0, 0), (-10 * S2, -10 * S2, 0)),
        (225, 0, 0, (0, 0, 0), (0, 10, 0), (10 * S2, -10 * S2, 0)),
        # mount yaw 30 (radar turned right of the nose) on a host heading 90: boresight heading 120
        (
            90,
            0,
            0,
            (30, 0, 0),
            (10, 0, 0),
            (10 * np.sin(np.radians(120)), 10 * np.cos(np.radians(120)), 0),
        ),
        # host pitch +10 (nose up), heading 0: boresight climbs, body up tilts back (south)
        (
            0,
            10,
            0,
            (0, 0, 0),
            (10, 0, 0),
            (0, 10 * np.cos(np.radians(10)), 10 * np.sin(np.radians(10))),
        ),
        (0, 10, 0, (0, 0, 0), (0, 0, 1), (0, -np.sin(np.radians(10)), np.cos(np.radians(10)))),
        # radar mounted pitched 20 deg down on a level host heading 90: boresight east and down
        (
            90,
            0,
            0,
            (0, -20, 0),
            (10, 0, 0),
            (10 * np.cos(np.radians(20)), 0, -10 * np.sin(np.radians(20))),
        ),
        # roll +30 (right side down), heading 0: the left side (west) rises
        (0, 0, 30, (0, 0, 0), (0, 1, 0), (-np.cos(np.radians(30)), 0, np.sin(np.radians(30)))),
    ],
)
def test_radar_to_enu_hand_worked(yaw, pitch, roll, mount, xyz, expected):
    host = (100.0, -50.0, 30.0)
    e, n, u = geo.radar_to_enu(*xyz, *host, yaw, pitch, roll, mount=mount)
    assert np.allclose([e - host[0], n - host[1], u - host[2]], expected, atol=1e-9)
    back = geo.enu_to_radar(e, n, u, *host, yaw, pitch, roll, mount=mount)
    assert np.allclose(back, xyz, atol=1e-9)


def test_radar_to_enu_vectorised_and_range_preserved():
    rng = np.random.default_rng(1)
    n = 500
    xyz = rng.normal(size=(n, 3)) * 40
    yaw, pitch, roll = rng.uniform(0, 360, n), rng.uniform(-20, 20, n), rng.uniform(-20, 20, n)
    e, nn, u = geo.radar_to_enu(
        xyz[:, 0], xyz[:, 1], xyz[:, 2], 0.0, 0.0, 0.0, yaw, pitch, roll, mount=(12.0, -5.0, 3.0)
    )
    assert np.allclose(np.sqrt(e**2 + nn**2 + u**2), np.linalg.norm(xyz, axis=1))
    one = geo.radar_to_enu(
        *xyz[7], 0.0, 0.0, 0.0, yaw[7], pitch[7], roll[7], mount=(12.0, -5.0, 3.0)
    )
    assert np.allclose(one, (e[7], nn[7], u[7]))


def test_polar_conventions():
    r, az, el = geo.cartesian_to_polar(
        np.array([1.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    )
    assert np.allclose(r, [1, 1, np.sqrt(2)])
    assert np.allclose(az, [0, 90, 0])  # positive to the left
    assert np.allclose(el, [0, 0, 45])
    x, y, z = geo.polar_to_cartesian(r, az, el)
    assert np.allclose([x, y, z], [[1, 0, 1], [0, 1, 0], [0, 0, 1]])


def test_interp_angle_is_circular():
    out = geo.interp_angle_deg(
        np.array([0.5, 1.5]), np.array([0.0, 1.0, 2.0]), np.array([359.0, 1.0, 3.0])
    )
    assert np.allclose(out, [0.0, 2.0])
    out = geo.interp_angle_deg(np.array([0.25]), np.array([0.0, 1.0]), np.array([10.0, 350.0]))
    assert np.allclose(out, [5.0])
