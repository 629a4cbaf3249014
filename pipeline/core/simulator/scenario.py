"""Flight tracks and scenes like the paper's campaign, over an airfield (site.Site).

Positions are local ENU metres about the site's ground station (pipeline.core.base.geo);
times are seconds from the start of a recording. A scene is a host track plus target tracks
(M300, Mini, airplane) with the intervals in which each target flies.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import fftconvolve

from pipeline.core.simulator.site import Site

G = 9.81
DT = 0.01  # internal track resolution (100 Hz)

# ---------------------------------------------------------------------------------------------
# Tracks


@dataclass
class Track:
    """A trajectory sampled at 100 Hz: times (s), ENU positions, velocities and attitude."""

    t: np.ndarray
    pos: np.ndarray  # (T, 3)
    vel: np.ndarray  # (T, 3)
    yaw: np.ndarray  # degrees, unwrapped
    pitch: np.ndarray
    roll: np.ndarray

    def at(self, tq: np.ndarray) -> dict[str, np.ndarray]:
        tq = np.asarray(tq, np.float64)
        f = {}
        for i, c in enumerate("enu"):
            f[c] = np.interp(tq, self.t, self.pos[:, i])
            f["v" + c] = np.interp(tq, self.t, self.vel[:, i])
        f["yaw"] = np.mod(np.interp(tq, self.t, self.yaw), 360.0)
        f["pitch"] = np.interp(tq, self.t, self.pitch)
        f["roll"] = np.interp(tq, self.t, self.roll)
        return f


def _smooth(x: np.ndarray, sigma_s: float) -> np.ndarray:
    """Gaussian smoothing along time (edges held), by FFT: tracks are long, kernels wide."""
    if sigma_s <= 0:
        return x
    half = int(4 * sigma_s / DT)
    k = np.exp(-0.5 * (np.arange(-half, half + 1) * DT / sigma_s) ** 2)
    k /= k.sum()
    pad = np.concatenate([np.repeat(x[:1], half, 0), x, np.repeat(x[-1:], half, 0)])
    if x.ndim == 1:
        return fftconvolve(pad, k, mode="valid")
    return fftconvolve(pad, k[:, None], mode="valid", axes=0)


def _noise_series(rng: np.random.Generator, n: int, sigma: float, corr_s: float) -> np.ndarray:
    """Smooth random series with standard deviation ~sigma and correlation time corr_s."""
    w = rng.standard_normal(n)
    s = _smooth(w, corr_s)
    sd = s.std()
    return s * (sigma / sd) if sd > 0 else s


def track_from_waypoints(
    t0: float,
    t1: float,
    wps: list[tuple[float, float, float, float, float]],
    rng: np.random.Generator,
    smooth_s: float = 0.8,
    tilt_per_mps: float = 1.0,
    wind_tilt_deg: float = 0.15,
    wander_m: float = 0.02,
    aircraft: bool = False,
) -> Track:
    """Track through (t, e, n, u, yaw_deg) waypoints, linear between them, smoothed.

    Multirotor attitude follows from the motion: pitch nose-down to accelerate forward and to
    hold speed against drag, roll right-side-down to go right. ``aircraft`` instead pitches with
    the climb angle and banks with the turn rate.
    """
    t = np.arange(np.floor(t0 / DT) * DT, t1 + DT, DT)
    wt = np.array([w[0] for w in wps])
    wp = np.array([w[1:4] for w in wps], np.float64)
    wy = np.degrees(np.unwrap(np.radians([w[4] for w in wps])))
    pos = np.stack([np.interp(t, wt, wp[:, i]) for i in range(3)], axis=1)
    yaw = np.interp(t, wt, wy)
    pos = _smooth(pos, smooth_s)
    yaw = _smooth(yaw, smooth_s)
    if wander_m > 0:
        pos = pos + np.stack([_noise_series(rng, t.size, wander_m, 2.0) for _ in range(3)], axis=1)
    vel = np.gradient(pos, DT, axis=0)
    acc = _smooth(np.gradient(vel, DT, axis=0), 0.3)
    ps = np.radians(yaw)
    fwd = np.stack([np.sin(ps), np.cos(ps)], axis=1)
    right = np.stack([np.cos(ps), -np.sin(ps)], axis=1)
    if aircraft:
        vh = np.hypot(vel[:, 0], vel[:, 1])
        pitch = np.degrees(np.arctan2(vel[:, 2], np.maximum(vh, 1.0))) + 2.0
        yaw_rate = np.radians(np.gradient(yaw, DT))
        roll = np.degrees(np.arctan(vh * yaw_rate / G))
    else:
        a_f = np.sum(acc[:, :2] * fwd, axis=1)
        a_r = np.sum(acc[:, :2] * right, axis=1)
        v_f = np.sum(vel[:, :2] * fwd, axis=1)
        v_r = np.sum(vel[:, :2] * right, axis=1)
        pitch = -(np.degrees(np.arctan(a_f / G)) + tilt_per_mps * v_f)
        roll = np.degrees(np.arctan(a_r / G)) + tilt_per_mps * v_r
        pitch = pitch + _noise_series(rng, t.size, wind_tilt_deg, 1.5)
        roll = roll + _noise_series(rng, t.size, wind_tilt_deg, 1.5)
        yaw = yaw + _noise_series(rng, t.size, 0.1, 2.0)
    return Track(t, pos, vel, yaw, pitch, roll)


def polar_offset(host_e, host_n, host_u, yaw_deg, r, az_deg, dz):
    """Point at range r (horizontal), azimuth az (left positive) and height dz from a host pose."""
    ps = np.radians(yaw_deg)
    a = np.radians(az_deg)
    fe, fn = np.sin(ps), np.cos(ps)
    le, ln = -np.cos(ps), np.sin(ps)
    return (
        host_e + r * np.cos(a) * fe + r * np.sin(a) * le,
        host_n + r * np.cos(a) * fn + r * np.sin(a) * ln,
        host_u + dz,
    )


# ---------------------------------------------------------------------------------------------
# Scenes


@dataclass
class Target:
    cls: str  # schema class name
    obj: str  # truth object id
    track: Track
    intervals: list[tuple[float, float]]  # when it flies (seconds of the recording)
    logged: bool = False  # writes a GPS flight log (the M300)


@dataclass
class Scene:
    name: str
    kind: str
    duration_s: float
    host: Track
    targets: list[Target] = field(default_factory=list)
    log_pre_s: float = 30.0
    log_post_s: float = 10.0


def _path_times(
    points: list[tuple[float, float, float]], speed: float, t_start: float, pause_s: float = 0.0
) -> tuple[list[float], float]:
    times = [t_start]
    for a, b in zip(points[:-1], points[1:]):
        d = float(np.linalg.norm(np.subtract(b, a)))
        times.append(times[-1] + max(d / speed, 0.5) + pause_s)
    return times, times[-1]


def host_hover_track(site: Site, rng, duration, spots, pre_s, post_s, pad, smooth_s=1.2):
    """Host flying between spots [(t, e, n, height_agl, yaw)], hovering where spots repeat.

    The track starts on the take-off pad ``pre_s`` before the recording (the log's start).
    """
    wps = [(t, e, n, float(site.terrain_u(e, n)) + agl, yaw) for t, e, n, agl, yaw in spots]
    pu = float(site.terrain_u(*pad))
    first = wps[0]
    lead = [
        (-pre_s - 5.0, pad[0], pad[1], pu, first[4]),
        (-pre_s + 3.0, pad[0], pad[1], pu, first[4]),
        (min(-pre_s + 22.0, first[0] - 1.0), *first[1:]),
    ]
    wps = lead + wps + [(duration + post_s + 1.0, *wps[-1][1:])]
    return track_from_waypoints(-pre_s - 5.0, duration + post_s + 1.0, wps, rng, smooth_s=smooth_s)


def _pattern_points(rng, pattern, r_max):
    """Host-relative (horizontal range, azimuth left+, height offset) points of one pattern."""
    pts = []
    if pattern == "zigzag":
        dr = float(rng.choice([4.0, 5.0, 6.0]))
        r = float(rng.uniform(8.0, 14.0))
        side = 1
        dz0 = float(rng.uniform(-3.0, 3.0))
        while r < r_max:
            lat = min(r * np.tan(np.radians(76.0)), 130.0)
            dz = dz0 + float(rng.uniform(-2.0, 2.0))
            for s in (-side, side):
                y = s * lat
                pts.append((float(np.hypot(r, y)), float(np.degrees(np.arctan2(y, r))), dz))
            side = -side
            r += dr
        if rng.random() < 0.5:
            pts.reverse()
    elif pattern == "radial":
        for az in rng.permutation(np.arange(-55.0, 56.0, 11.0)):
            dz = float(rng.uniform(-10.0, 10.0))
            pts += [
                (8.0, float(az), dz * 0.2),
                (r_max, float(az), dz),
                (10.0, float(az + rng.uniform(-5, 5)), dz * 0.5),
            ]
            if rng.random() < 0.6:  # exit the volume sideways, come back in
                pts.append(
                    (
                        float(rng.uniform(30, 90)),
                        float(np.sign(az + 1e-9) * rng.uniform(70, 100)),
                        dz,
                    )
                )
    elif pattern == "vertical":
        dr = float(rng.choice([4.0, 5.0]))
        r = float(rng.uniform(8.0, 12.0))
        az = float(rng.uniform(-20.0, 20.0))
        side = 1
        while r < r_max * 0.9:
            h = min(r * np.tan(np.radians(34.0)), 50.0)
            for s in (-side, side):
                pts.append((r, az + float(rng.uniform(-3, 3)), s * h))
            side = -side
            r += dr
    else:
        raise ValueError(f"unknown M300 mission pattern {pattern!r}")
    return pts


def m300_mission(
    site: Site,
    rng,
    host_pose,
    t0,
    t1,
    pattern,
    pre_s,
    speed=None,
    r_max=118.0,
    min_agl=8.0,
    lead_s=10.0,
    run_s=(150.0, 300.0),
    hold_s=(250.0, 450.0),
):
    """M300 waypoint mission in the host's frame ('zigzag' | 'radial' | 'vertical'), repeated
    with new parameters until the interval [t0, t1] is filled. Returns (t, e, n, u, yaw) waypoints,
    starting on the take-off pad ``pre_s`` before the recording."""
    he, hn, hu, hyaw = host_pose
    speed = speed or float(rng.uniform(5.0, 8.0))
    wps = []
    t = t0 + lead_s
    hold = polar_offset(he, hn, hu, hyaw, 25.0, 180.0, 8.0)  # behind the host: out of view
    hold = (float(hold[0]), float(hold[1]), float(hold[2]))
    while t <= t1:
        pts = _pattern_points(rng, pattern, r_max)
        enu = [polar_offset(he, hn, hu, hyaw, r, az, dz) for r, az, dz in pts]
        enu = [
            (float(e), float(n), max(float(u), float(site.terrain_u(e, n)) + min_agl))
            for e, n, u in enu
        ]
        if hold_s is not None:
            # one run of the mission: a contiguous part of the pattern, then back to the hold
            seg = np.linalg.norm(np.diff(np.array(enu), axis=0), axis=1)
            budget = speed * float(rng.uniform(*run_s))
            i0 = int(rng.integers(0, max(len(enu) - 2, 1)))
            i1 = i0 + 1 + int(np.searchsorted(np.cumsum(seg[i0:]), budget))
            enu = enu[i0 : i1 + 1]
        if wps:
            d = float(np.linalg.norm(np.subtract(enu[0], wps[-1][1:4])))
            t = wps[-1][0] + d / speed + 1.0
        times, t = _path_times(enu, speed, t, pause_s=1.0)
        wps += [(tt, e, n, u) for tt, (e, n, u) in zip(times, enu)]
        if hold_s is not None:
            d = float(np.linalg.norm(np.subtract(hold, enu[-1])))
            t = t + d / speed + 1.0
            wps.append((t, *hold))
            t = t + float(rng.uniform(*hold_s))
            wps.append((t, *hold))
    pad = polar_offset(he, hn, 0.0, hyaw, 6.0, 120.0, 0.0)
    pad = (float(pad[0]), float(pad[1]))
    pu = float(site.terrain_u(*pad))
    start = [
        (-pre_s - 5.0, pad[0], pad[1], pu),
        (-pre_s + 2.0, pad[0], pad[1], pu),
        (-pre_s + 12.0, pad[0], pad[1], hu),
    ]
    if wps[0][0] - 1.0 > -pre_s + 12.0:
        start.append((wps[0][0] - 1.0 - min(8.0, wps[0][0] + pre_s - 13.0), pad[0], pad[1], hu))
    wps = start + wps
    # the M300 turns its nose along its path
    out = []
    for i, w in enumerate(wps):
        j = min(i + 1, len(wps) - 1)
        de, dn = wps[j][1] - w[1], wps[j][2] - w[2]
        yaw = (
            float(np.degrees(np.arctan2(de, dn))) % 360.0
            if np.hypot(de, dn) > 1
            else (out[-1][4] if out else 0.0)
        )
        out.append((w[0], w[1], w[2], w[3], yaw))
    return out


def mini_flight(site: Site, rng, host_pose, t0, t1, r_lo=5.0, r_hi=44.0):
    """A manual DJI Mini flight in front of the host: random legs, pauses, no pattern."""
    he, hn, hu, hyaw = host_pose
    t = t0
    wps = []
    e, n, u = polar_offset(he, hn, hu, hyaw, 20.0, 70.0, -3.0)
    wps.append((t, float(e), float(n), float(u), 0.0))
    while t < t1:
        r = float(rng.uniform(r_lo, r_hi))
        az = float(rng.uniform(-50.0, 50.0))
        dz = float(rng.uniform(-5.0, 5.0))
        e2, n2, u2 = polar_offset(he, hn, hu, hyaw, r, az, dz)
        u2 = max(float(u2), float(site.terrain_u(e2, n2)) + 2.0)
        d = float(np.linalg.norm([e2 - e, n2 - n, u2 - u]))
        t = t + d / float(rng.uniform(2.0, 7.0)) + float(rng.uniform(0.0, 3.0))
        wps.append((t, float(e2), float(n2), u2, 0.0))
        e, n, u = e2, n2, u2
    return wps


def airplane_pass(site: Site, rng, t_start: float, direction: int):
    """One circuit pass of the Ikarus C42: approach leg, touch-and-go or low pass, climb-out.

    ``direction`` +1 lands against the runway's heading (runway 27 at Strathaven, landing
    west), -1 along it (runway 09). Drawn in the runway frame (site.Site), returned in ENU.
    """
    lat = float(rng.uniform(-12.0, 12.0))
    v_app = float(rng.uniform(25.0, 32.0))
    v_roll = float(rng.uniform(24.0, 28.0))
    v_climb = float(rng.uniform(30.0, 45.0))
    td = float(rng.uniform(-60.0, 120.0))  # touchdown point along the runway (m past threshold)
    touch = rng.random() < 0.7  # else a low pass at a few metres
    glide = np.radians(float(rng.uniform(3.5, 6.5)))
    a_thr = direction * site.runway_half_m
    a_td = a_thr - direction * (td + 80.0)
    a_lo = a_td - direction * float(rng.uniform(150.0, 300.0))  # end of the ground roll / low pass
    a_app = a_td + direction * 1100.0
    h_td = 0.0 if touch else float(rng.uniform(3.0, 8.0))
    c = site.runway_across_m
    pts = [
        (a_app, c + lat + direction * 20, 1100.0 * np.tan(glide) + h_td, v_app),
        (a_td, c + lat * 0.3, h_td + 0.9, v_roll),
        (a_lo, c + lat * 0.2, h_td + 0.9, v_climb),
    ]
    a_out = a_lo - direction * 1100.0
    climb = np.radians(float(rng.uniform(5.0, 9.0)))
    pts.append(
        (
            a_out,
            c + lat * 0.5 - direction * float(rng.uniform(0, 60)),
            1100.0 * np.tan(climb),
            v_climb,
        )
    )
    yaw = (site.runway_heading_deg + (180.0 if direction > 0 else 0.0)) % 360.0
    wps = []
    t = t_start
    for i, (a, cc, h, v) in enumerate(pts):
        if i:
            pa, pc, ph, pv = pts[i - 1]
            t += np.hypot(a - pa, cc - pc) / (0.5 * (v + pv))
        e, n = (float(x) for x in site.to_enu(a, cc))
        wps.append((t, e, n, float(site.terrain_u(e, n)) + h, yaw))
    return wps, t
