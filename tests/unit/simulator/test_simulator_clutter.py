"""The simulator's persistent ground clutter (docs/SIMULATOR.md), checked from its outputs."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from pipeline.core.simulator import scenario as sc
from pipeline.core.simulator import site
from pipeline.core.simulator.radar import Radar, RadarModel, Returns, frame_poses

S0 = site.STRATHAVEN


def _hover(e: float, n: float, agl: float, yaw: float, frames: int = 200, hz: float = 20.0):
    t = np.arange(frames) / hz
    z = np.zeros(frames)
    host = {
        "e": np.full(frames, e),
        "n": np.full(frames, n),
        "u": np.full(frames, float(S0.terrain_u(e, n)) + agl),
        "ve": z,
        "vn": z,
        "vu": z,
        "yaw": np.full(frames, yaw),
        "pitch": z,
        "roll": z,
    }
    return frame_poses(host, t)


def _world(fp, ret):
    rot = fp.rot[ret.frame]
    v = np.einsum("nij,nj->ni", rot, np.column_stack([ret.x, ret.y, ret.z]))
    return v + np.column_stack([fp.e[ret.frame], fp.n[ret.frame], fp.u[ret.frame]])


def test_discretes_fixed_in_the_world_with_a_weibull_tail():
    a = site.ground_discretes(S0)
    b = site.ground_discretes.__wrapped__(S0)  # drawn again, not the cached arrays
    for x, y in zip(a[:7], b[:7]):
        assert np.array_equal(x, y)
    e, n, u, w_db, cell, starts, counts, (i0, j0, ni, nj) = a
    (e0, e1), (n0, n1) = site.DISCRETE_EXTENT_M
    area = (e1 - e0) * (n1 - n0)
    lam = site._weibull_unit_mean_scale(site.DISCRETE_WEIBULL_SHAPE)
    p_tail = np.exp(-((site.DISCRETE_TAIL_POWER / lam) ** site.DISCRETE_WEIBULL_SHAPE))
    expect = site.DISCRETE_CELL_DENSITY_M2 * p_tail * area
    assert abs(e.size - expect) < 5 * np.sqrt(expect)
    # every one is from the tail: power >= DISCRETE_TAIL_POWER x the mean, on its cell area
    floor = 10 * np.log10(site.DISCRETE_TAIL_POWER / site.DISCRETE_CELL_DENSITY_M2)
    assert w_db.min() >= floor - 1e-9
    # heavy tailed: the strongest few percent are far above the median
    assert np.percentile(w_db, 99) - np.median(w_db) > 4.0
    # on the terrain (0-0.3 m above it) and sorted by lookup cell
    dz = u - S0.terrain_u(e, n)
    assert dz.min() >= 0.0 and dz.max() <= 0.3
    assert np.all(np.diff(cell) >= 0) and counts.sum() == e.size
    c = site.DISCRETE_CELL_M
    assert np.array_equal(cell, (np.floor(e / c) - i0) * nj + (np.floor(n / c) - j0))


def test_a_low_hover_re_detects_the_same_discretes_with_swerling_fluctuation():
    fp = _hover(-100.0, -20.0, 8.0, 45.0)
    ret = Radar(RadarModel(), np.random.default_rng(1)).ground_discretes(fp, 0)
    assert ret.frame.size > 200 * 5
    e, n, u = site.ground_discretes(S0)[:3]
    d, idx = cKDTree(np.column_stack([e, n, u])).query(_world(fp, ret))
    # every return is one of the fixed scatterers, within the wander (0.1 m) and the angle
    # noise (0.3 deg azimuth, 0.4 deg elevation: ~0.009 x range, 1 sigma)
    assert np.mean(d < 0.3 + 0.025 * ret.range_m) > 0.95
    hits = np.bincount(idx)
    hits = hits[hits > 0]
    # the same few scatterers again and again, not a new draw per frame ...
    assert hits.size < ret.frame.size / 10
    # ... but not every frame: Swerling 1 takes a weak one under the threshold now and then
    assert np.mean(hits < 200) > 0.3
    # power of the strongest re-detected one fluctuates frame to frame (exponential: ~5.6 dB)
    top = np.argmax(np.bincount(idx))
    assert np.std(ret.power[idx == top]) > 3.0


def test_host_at_altitude_sees_little_or_no_ground():
    radar = Radar(RadarModel(), np.random.default_rng(2))
    fp = _hover(-300.0, 100.0, 50.0, 300.0)
    assert radar.ground_discretes(fp, 0).frame.size == 0
    assert radar.ground(fp, 0).frame.size == 0
    low = _hover(-300.0, 100.0, 10.0, 300.0)
    assert radar.ground_discretes(low, 0).frame.size > 100


def _with_past(fp, ret, r_m=0.5, past_s=2.0):
    """Whether each return has a return of an earlier frame within r_m in the past_s before."""
    pairs = cKDTree(_world(fp, ret)).query_pairs(r_m, output_type="ndarray")
    dt = np.abs(fp.t[ret.frame[pairs[:, 0]]] - fp.t[ret.frame[pairs[:, 1]]])
    pairs = pairs[(dt > 1e-3) & (dt <= past_s)]
    later = np.where(ret.frame[pairs[:, 0]] > ret.frame[pairs[:, 1]], pairs[:, 0], pairs[:, 1])
    out = np.zeros(ret.frame.size, bool)
    out[later] = True
    return out


def test_diffuse_ground_changes_from_frame_to_frame():
    fp = _hover(-100.0, -20.0, 8.0, 45.0)
    radar = Radar(RadarModel(), np.random.default_rng(3))
    diffuse = _with_past(fp, radar.ground(fp, 0)).mean()
    discrete = _with_past(fp, radar.ground_discretes(fp, 0)).mean()
    # the persistent part is re-detected where it was; the diffuse part mostly is not
    assert discrete > 0.8 and diffuse < discrete - 0.3


def _straight(e0, n0, u0, ve, vn, vu, seconds=10.0):
    t = np.arange(0.0, seconds + 1e-9, sc.DT)
    pos = np.column_stack([e0 + ve * t, n0 + vn * t, u0 + vu * t])
    vel = np.tile([ve, vn, vu], (t.size, 1))
    yaw = np.full(t.size, np.degrees(np.arctan2(ve, vn)))
    z = np.zeros(t.size)
    return sc.Track(t, pos, vel, yaw, z, z)


def test_multipath_images_mirrored_below_the_ground_with_the_geometry_s_doppler():
    # host low over the runway looking east; an airplane low over the runway, climbing
    fp = _hover(-200.0, S0.runway_across_m, 3.0, 90.0, frames=200)
    g0 = float(S0.terrain_u(-80.0, S0.runway_across_m))
    tg = sc.Target(
        "airplane",
        "airplane",
        _straight(-80.0, S0.runway_across_m, g0 + 6.0, 25, 0, 1.5),
        [(0.0, 10.0)],
    )
    ret = Radar(RadarModel(), np.random.default_rng(4)).target(fp, tg, 5, 6)
    ghost = ret.obj == 6
    assert ghost.sum() > 20 and (ret.obj == 5).sum() > ghost.sum()
    assert np.all(ret.label[ghost] == 0)  # ground: no object of the scene is there
    w = _world(fp, ret)
    below = w[ghost, 2] - S0.terrain_u(w[ghost, 0], w[ghost, 1])
    assert np.median(below) < -3.0  # under the ground plane, as deep as the plane is high
    # the direct path closes at the plane's speed; the image's radial velocity is the
    # mirrored velocity's (climbing plane: image descending), so it differs a little
    direct = ret.obj == 5
    assert np.median(ret.doppler[direct]) > 20.0 and np.median(ret.doppler[ghost]) > 20.0
    # attenuated: two reflections
    assert np.median(ret.power[ghost]) < np.median(ret.power[direct]) - 3.0


def test_sidelobes_beside_strong_returns_same_range_and_doppler():
    m = RadarModel()
    fp = _hover(-100.0, -20.0, 8.0, 45.0, frames=100)
    radar = Radar(m, np.random.default_rng(5))
    # an M300 hovering 6 m in front: strong enough for its sidelobes to clear the threshold
    u = float(S0.terrain_u(-100.0, -20.0)) + 8.0
    tg = sc.Target(
        "m300", "m300", _straight(-100.0 + 4.2, -20.0 + 4.2, u, 0.0, 0.0, 0.0), [(0.0, 10.0)]
    )
    base = Returns.concat([radar.target(fp, tg, 5), radar.ground_discretes(fp, 0)])
    side = radar.sidelobes(base, 99)
    assert side.frame.size > 0 and np.all(side.obj == 99) and np.all(side.label == 0)
    snr = base.power - m.power_comp_db_per_decade * np.log10(base.range_m) - m.power_offset_db
    # each sits at the range and Doppler of a strong return of its frame, 2-5 deg away
    strong = snr > m.sidelobe_level_db - 3 * m.fluct_db
    for f in np.unique(side.frame)[:20]:
        src = np.flatnonzero((base.frame == f) & strong)
        for k in np.flatnonzero(side.frame == f):
            j = src[np.argmin(np.abs(base.range_m[src] - side.range_m[k]))]
            assert base.range_m[j] == side.range_m[k] and base.doppler[j] == side.doppler[k]
            assert 2.0 <= abs(side.az_deg[k] - base.az_deg[j]) <= 5.0
    assert side.frame.size < strong.sum() * 2


def test_vegetation_is_ground_with_a_wind_doppler_spread():
    fp = _hover(150.0, 20.0, 5.0, 350.0, frames=200)  # looking north at tree-7 and tree-8
    ret = Radar(RadarModel(), np.random.default_rng(6)).vegetation(fp, 0)
    assert ret.frame.size > 100 and np.all(ret.label == 0)
    assert 0.05 < np.mean(ret.doppler != 0.0) < 0.9  # mostly small, not all zero


def test_parked_vehicles_change_between_recordings_and_are_infrastructure():
    a = site.parked_vehicles(S0, np.random.default_rng(0))
    b = site.parked_vehicles(S0, np.random.default_rng(1))
    assert {v.name for v in a} != {v.name for v in b}
    assert all(v.name.startswith("vehicle-") and v.kind == "box" for v in a + b)
