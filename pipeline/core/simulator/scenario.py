"""The simulated world: Strathaven airfield, flight tracks, and scenes like the paper's campaign.

Positions are local ENU metres about the ground station (pipeline.core.base.geo); times are seconds
from
the start of a recording. A scene is a host track plus target tracks (M300, Mini, airplane)
with the intervals in which each target flies.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.signal import fftconvolve

G = 9.81
DT = 0.01  # internal track resolution (100 Hz)

GROUND_STATION = (55.6806, -4.1040, 190.0)

# Main runway 09/27, centreline n = RUNWAY_N, from e = -RUNWAY_HALF to +RUNWAY_HALF.
RUNWAY_N = -140.0
RUNWAY_HALF = 330.0


def terrain_u(e, n):
    """Terrain height (m, ENU up) - gently undulating, 0 at the ground station."""
    e = np.asarray(e, np.float64)
    n = np.asarray(n, np.float64)
    return 0.6 * np.sin(e / 90.0) + 0.5 * (np.cos(n / 70.0) - 1.0) + 0.003 * e - 0.002 * n


def ground_texture_db(e, n):
    """Spatial reflectivity pattern of the ground (grass, tracks, tarmac patches), dB."""
    e = np.asarray(e, np.float64)
    n = np.asarray(n, np.float64)
    t = (
        3.0 * np.sin(e / 13.0 + 0.7) * np.cos(n / 11.0 - 0.3)
        + 2.5 * np.sin((e + 1.7 * n) / 29.0)
        + 1.5 * np.cos((e - n) / 7.3)
    )
    runway = np.abs(n - RUNWAY_N) < 12.0
    return t - 4.0 * runway  # the mown runway strip reflects less


# Persistent ground clutter (docs/SIMULATOR.md): the terrain is a field of clutter cells, one
# per 1 / DISCRETE_CELL_DENSITY_M2 square metres, each with a Weibull-distributed power
# (shape DISCRETE_WEIBULL_SHAPE on power, i.e. 2x that on amplitude, unit mean). The cells of
# the distribution's tail (power above DISCRETE_TAIL_POWER times the mean: tussocks, stones,
# drain covers, ruts, runway lights) are the discrete scatterers the radar re-detects frame
# after frame; the rest of the distribution is the diffuse clutter (radar.Radar.ground).
DISCRETE_CELL_DENSITY_M2 = 0.25
DISCRETE_WEIBULL_SHAPE = 0.6
DISCRETE_TAIL_POWER = 4.0
DISCRETE_CELL_M = 40.0  # the lookup grid the radar culls by (not a physical scale)
DISCRETE_EXTENT_M = ((-720.0, 720.0), (-600.0, 600.0))  # e, n: where the ground is modelled
DISCRETE_SEED = 20240615


def _weibull_unit_mean_scale(k: float) -> float:
    from math import gamma

    return 1.0 / gamma(1.0 + 1.0 / k)


@lru_cache(maxsize=2)
def ground_discretes(
    density_m2: float = DISCRETE_CELL_DENSITY_M2,
    shape: float = DISCRETE_WEIBULL_SHAPE,
    tail: float = DISCRETE_TAIL_POWER,
    seed: int = DISCRETE_SEED,
):
    """The fixed discrete ground scatterers, sorted by lookup cell.

    Returns (e, n, u, area_weight_db, cell_of, starts, counts, (i0, j0, ni, nj)):
    area_weight_db is 10 log10(cell area x Weibull power) of each scatterer (the RCS is
    sigma0 = gamma sin(psi) times that); cell_of the lookup cell (i * nj + j) of each,
    starts/counts the slice of each lookup cell in the sorted arrays.
    """
    rng = np.random.default_rng(seed)
    (e0, e1), (n0, n1) = DISCRETE_EXTENT_M
    c = DISCRETE_CELL_M
    i0, j0 = int(np.floor(e0 / c)), int(np.floor(n0 / c))
    ni, nj = int(np.ceil(e1 / c)) - i0, int(np.ceil(n1 / c)) - j0
    lam = _weibull_unit_mean_scale(shape)
    p_tail = float(np.exp(-((tail / lam) ** shape)))
    counts = rng.poisson(density_m2 * p_tail * c * c, ni * nj)
    cell = np.repeat(np.arange(ni * nj), counts)
    k = cell.size
    e = (cell // nj + i0 + rng.random(k)) * c
    n = (cell % nj + j0 + rng.random(k)) * c
    # the tail of the Weibull: P(w > x | w > tail) = exp(-((x/lam)^k - (tail/lam)^k))
    w = lam * ((tail / lam) ** shape + rng.exponential(1.0, k)) ** (1.0 / shape)
    weight_db = 10.0 * np.log10(w / density_m2)
    u = terrain_u(e, n) + rng.uniform(0.0, 0.3, k)  # grass tussocks to stones and kerbs
    starts = np.cumsum(counts) - counts
    return e, n, u, weight_db, cell, starts, counts, (i0, j0, ni, nj)


@dataclass(frozen=True)
class InfraObject:
    name: str
    kind: str  # box | pole | line
    e: float
    n: float
    size: tuple[
        float, float, float
    ]  # box: (l along heading, w, h); pole: (radius, 0, h); line: (length, 0, h)
    heading_deg: float = 0.0  # box/line orientation, compass
    rcs_db: float = -12.0  # per scatterer
    spacing_m: float = 3.0


AIRFIELD: tuple[InfraObject, ...] = (
    InfraObject("hangar-1", "box", 60.0, 95.0, (30.0, 20.0, 7.0), 90.0, -25.0, 3.0),
    InfraObject("hangar-2", "box", 112.0, 78.0, (24.0, 16.0, 6.0), 95.0, -25.0, 3.0),
    InfraObject("clubhouse", "box", -45.0, 72.0, (18.0, 10.0, 4.5), 80.0, -29.0, 3.0),
    InfraObject("control-hut", "box", 5.0, 28.0, (5.0, 4.0, 3.0), 0.0, -27.0, 1.5),
    InfraObject("fuel-tank", "pole", 85.0, 42.0, (1.5, 0.0, 3.2), 0.0, -30.0, 0.8),
    InfraObject("mast-1", "pole", -12.0, 118.0, (0.15, 0.0, 18.0), 0.0, -28.0, 1.0),
    InfraObject("mast-2", "pole", 150.0, 22.0, (0.12, 0.0, 12.0), 0.0, -28.0, 1.0),
    InfraObject("weather-station", "pole", 18.0, 6.0, (0.3, 0.0, 3.0), 0.0, -26.0, 0.5),
    InfraObject("windsock", "pole", -190.0, -108.0, (0.1, 0.0, 6.0), 0.0, -27.0, 0.7),
    InfraObject("fence-1", "line", 10.0, 48.0, (260.0, 0.0, 1.4), 90.0, -26.0, 3.0),
    InfraObject("fence-2", "line", 0.0, -108.0, (520.0, 0.0, 1.2), 90.0, -27.0, 5.0),
    InfraObject("fence-3", "line", -240.0, 60.0, (200.0, 0.0, 1.3), 0.0, -27.0, 4.0),
)


@lru_cache(maxsize=2)
def infra_scatterers(objects=AIRFIELD):
    """Fixed scatterer positions of every infrastructure object.

    Returns (object index, e, n, u, normal_e, normal_n, rcs_db); normals are zero where a
    scatterer is isotropic (poles, posts, roof edges).
    """
    out = []
    for k, ob in enumerate(objects):
        base = float(terrain_u(ob.e, ob.n))
        if ob.kind == "box":
            l, w, h = ob.size
            hd = np.radians(ob.heading_deg)
            fwd = np.array([np.sin(hd), np.cos(hd)])
            left = np.array([-np.cos(hd), np.sin(hd)])
            heights = np.arange(0.5, h + 1e-9, ob.spacing_m)
            for sign, axis, half_len, other, half_other in (
                (1, fwd, l / 2, left, w / 2),
                (-1, fwd, l / 2, left, w / 2),
                (1, left, w / 2, fwd, l / 2),
                (-1, left, w / 2, fwd, l / 2),
            ):
                # wall perpendicular to `axis`, at +-half_len along it, spanning `other`
                s = np.arange(-half_other, half_other + 1e-9, ob.spacing_m)
                ss, hh = np.meshgrid(s, heights, indexing="ij")
                c = np.array([ob.e, ob.n]) + sign * half_len * axis
                pe = c[0] + ss.ravel() * other[0]
                pn = c[1] + ss.ravel() * other[1]
                m = pe.size
                out.append(
                    (
                        np.full(m, k),
                        pe,
                        pn,
                        base + hh.ravel(),
                        np.full(m, sign * axis[0]),
                        np.full(m, sign * axis[1]),
                        np.full(m, ob.rcs_db),
                    )
                )
            # roof edges and corners: strong, isotropic
            corners = [(sx * l / 2, sy * w / 2) for sx in (-1, 1) for sy in (-1, 1)]
            ce = np.array([ob.e + a * fwd[0] + b * left[0] for a, b in corners])
            cn = np.array([ob.n + a * fwd[1] + b * left[1] for a, b in corners])
            for z in (h, h * 0.5, 0.3):
                out.append(
                    (
                        np.full(4, k),
                        ce,
                        cn,
                        np.full(4, base + z),
                        np.zeros(4),
                        np.zeros(4),
                        np.full(4, ob.rcs_db + 6.0),
                    )
                )
        elif ob.kind == "pole":
            r, _, h = ob.size
            z = np.arange(0.3, h + 1e-9, ob.spacing_m)
            m = z.size
            out.append(
                (
                    np.full(m, k),
                    np.full(m, ob.e),
                    np.full(m, ob.n),
                    base + z,
                    np.zeros(m),
                    np.zeros(m),
                    np.full(m, ob.rcs_db),
                )
            )
        elif ob.kind == "line":
            length, _, h = ob.size
            hd = np.radians(ob.heading_deg)
            s = np.arange(-length / 2, length / 2 + 1e-9, ob.spacing_m)
            pe = ob.e + s * np.sin(hd)
            pn = ob.n + s * np.cos(hd)
            for z in (0.6 * h, h):  # posts and top rail
                m = s.size
                out.append(
                    (
                        np.full(m, k),
                        pe,
                        pn,
                        terrain_u(pe, pn) + z,
                        np.zeros(m),
                        np.zeros(m),
                        np.full(m, ob.rcs_db),
                    )
                )
    cat = [np.concatenate([o[i] for o in out]) for i in range(7)]
    # each scatterer's own reflectivity (material, edges, clutter on walls): fixed, not per run
    cat[6] = cat[6] + 2.0 + np.random.default_rng(20240614).normal(0.0, 3.0, cat[6].size)
    return (cat[0].astype(np.int32), *[c.astype(np.float64) for c in cat[1:]])


# Vegetation: natural static clutter, labelled ground (docs/SIMULATOR.md). tree: a crown of
# radius r on a trunk (e, n, (r, 0, crown-centre height)); hedge: a line (e, n, (length,
# width, height), heading).
@dataclass(frozen=True)
class Vegetation:
    name: str
    kind: str  # tree | hedge
    e: float
    n: float
    size: tuple[float, float, float]
    heading_deg: float = 0.0
    rcs_db: float = -21.0  # per scatterer
    density_m2: float = 0.3  # scatterers per m2 of crown / hedge face


VEGETATION: tuple[Vegetation, ...] = (
    Vegetation("hedge-north", "hedge", 0.0, 128.0, (300.0, 1.5, 2.2), 90.0),
    Vegetation("hedge-west", "hedge", -178.0, 140.0, (120.0, 1.5, 2.5), 0.0),
    Vegetation("hedge-south", "hedge", 40.0, -175.0, (420.0, 1.2, 1.8), 90.0),
    Vegetation("tree-1", "tree", -75.0, 95.0, (3.5, 0.0, 6.0)),
    Vegetation("tree-2", "tree", -88.0, 88.0, (4.0, 0.0, 7.0)),
    Vegetation("tree-3", "tree", 25.0, 120.0, (3.0, 0.0, 5.5)),
    Vegetation("tree-4", "tree", 105.0, 122.0, (4.5, 0.0, 8.0)),
    Vegetation("tree-5", "tree", -130.0, 150.0, (5.0, 0.0, 9.0)),
    Vegetation("tree-6", "tree", -150.0, 118.0, (4.0, 0.0, 7.5)),
    Vegetation("tree-7", "tree", 175.0, 48.0, (3.5, 0.0, 6.5)),
    Vegetation("tree-8", "tree", 190.0, 75.0, (4.0, 0.0, 7.0)),
    Vegetation("tree-9", "tree", -140.0, -60.0, (3.0, 0.0, 5.0)),
)


@lru_cache(maxsize=2)
def vegetation_scatterers(objects=VEGETATION, seed: int = 20240616):
    """Fixed scatterers of the vegetation, in infra_scatterers' layout (object index, e, n,
    u, normal e, normal n = 0: isotropic, rcs dB): points on each crown's surface and on
    both faces and the top of each hedge, at the object's density, each with its own
    reflectivity (log-normal, 4 dB)."""
    rng = np.random.default_rng(seed)
    parts = []
    for k, ob in enumerate(objects):
        if ob.kind == "tree":
            r, _, hc = ob.size
            m = max(int(round(4.0 * np.pi * r * r * ob.density_m2)), 1)
            v = rng.standard_normal((m, 3))
            v /= np.linalg.norm(v, axis=1, keepdims=True)
            depth = r * (1.0 - 0.3 * rng.random(m))  # leaves a little inside the envelope
            pe, pn = ob.e + depth * v[:, 0], ob.n + depth * v[:, 1]
            pu = float(terrain_u(ob.e, ob.n)) + hc + depth * v[:, 2]
        else:
            length, width, h = ob.size
            m = max(int(round(length * (2.0 * h + width) * ob.density_m2)), 1)
            hd = np.radians(ob.heading_deg)
            s = (rng.random(m) - 0.5) * length
            face = rng.random(m) * (2.0 * h + width)
            top = face > 2.0 * h
            across = np.where(
                top, (face - 2.0 * h) - width / 2, np.where(face < h, -width / 2, width / 2)
            )
            z = np.where(top, h, np.mod(face, h))
            pe = ob.e + s * np.sin(hd) - across * np.cos(hd)
            pn = ob.n + s * np.cos(hd) + across * np.sin(hd)
            pu = terrain_u(pe, pn) + z
        parts.append((np.full(m, k), pe, pn, pu, np.full(m, ob.rcs_db)))
    oi, pe, pn, pu, rcs = (np.concatenate([p[i] for p in parts]) for i in range(5))
    rcs = rcs + 4.0 * rng.standard_normal(rcs.size)
    z = np.zeros(oi.size)
    return oi.astype(np.int32), pe, pn, pu, z, z.copy(), rcs


# Parked vehicles: man-made, static while the radar sees them, so infrastructure (the paper's
# man-made airfield objects, docs/SIMULATOR.md); which bays are taken changes from recording
# to recording. Bays: (e, n, heading) of the car park by the clubhouse and of the apron.
PARKING_BAYS: tuple[tuple[float, float, float], ...] = tuple(
    [(-30.0 + 3.0 * i, 58.0, 0.0) for i in range(8)]
    + [(80.0 + 3.2 * i, 66.0, 0.0) for i in range(5)]
    + [(-135.0, 50.0 - 5.5 * i, 90.0) for i in range(4)]
)
PARKING_OCCUPANCY = 0.6


def parked_vehicles(rng: np.random.Generator) -> tuple[InfraObject, ...]:
    """The vehicles of one recording: each bay taken with PARKING_OCCUPANCY, a car or a van."""
    taken = rng.random(len(PARKING_BAYS)) < PARKING_OCCUPANCY
    van = rng.random(len(PARKING_BAYS)) < 0.25
    turn = rng.normal(0.0, 4.0, len(PARKING_BAYS))
    out = []
    for i, (e, n, hd) in enumerate(PARKING_BAYS):
        if taken[i]:
            size = (5.2, 2.0, 2.3) if van[i] else (4.5, 1.8, 1.5)
            out.append(InfraObject(f"vehicle-{i + 1}", "box", e, n, size, hd + turn[i], -34.0, 1.5))
    return tuple(out)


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


def host_hover_track(rng, duration, spots, pre_s, post_s, pad=(-300.0, 30.0), smooth_s=1.2):
    """Host flying between spots [(t, e, n, height_agl, yaw)], hovering where spots repeat.

    The track starts on the take-off pad ``pre_s`` before the recording (the log's start).
    """
    wps = [(t, e, n, float(terrain_u(e, n)) + agl, yaw) for t, e, n, agl, yaw in spots]
    pu = float(terrain_u(*pad))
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
            (float(e), float(n), max(float(u), float(terrain_u(e, n)) + min_agl)) for e, n, u in enu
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
    pu = float(terrain_u(*pad))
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


def mini_flight(rng, host_pose, t0, t1, r_lo=5.0, r_hi=44.0):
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
        u2 = max(float(u2), float(terrain_u(e2, n2)) + 2.0)
        d = float(np.linalg.norm([e2 - e, n2 - n, u2 - u]))
        t = t + d / float(rng.uniform(2.0, 7.0)) + float(rng.uniform(0.0, 3.0))
        wps.append((t, float(e2), float(n2), u2, 0.0))
        e, n, u = e2, n2, u2
    return wps


def airplane_pass(rng, t_start: float, direction: int):
    """One circuit pass of the Ikarus C42: approach leg, touch-and-go or low pass, climb-out.

    ``direction`` +1 lands towards the west (runway 27), -1 towards the east (runway 09).
    """
    lat = float(rng.uniform(-12.0, 12.0))
    v_app = float(rng.uniform(25.0, 32.0))
    v_roll = float(rng.uniform(24.0, 28.0))
    v_climb = float(rng.uniform(30.0, 45.0))
    td = float(rng.uniform(-60.0, 120.0))  # touchdown point along the runway (m past threshold)
    touch = rng.random() < 0.7  # else a low pass at a few metres
    glide = np.radians(float(rng.uniform(3.5, 6.5)))
    e_thr = direction * RUNWAY_HALF
    e_td = e_thr - direction * (td + 80.0)
    e_lo = e_td - direction * float(rng.uniform(150.0, 300.0))  # end of the ground roll / low pass
    e_app = e_td + direction * 1100.0
    h_td = 0.0 if touch else float(rng.uniform(3.0, 8.0))
    pts = [
        (e_app, RUNWAY_N + lat + direction * 20, 1100.0 * np.tan(glide) + h_td, v_app),
        (e_td, RUNWAY_N + lat * 0.3, h_td + 0.9, v_roll),
        (e_lo, RUNWAY_N + lat * 0.2, h_td + 0.9, v_climb),
    ]
    e_out = e_lo - direction * 1100.0
    climb = np.radians(float(rng.uniform(5.0, 9.0)))
    pts.append(
        (
            e_out,
            RUNWAY_N + lat * 0.5 - direction * float(rng.uniform(0, 60)),
            1100.0 * np.tan(climb),
            v_climb,
        )
    )
    wps = []
    t = t_start
    for i, (e, n, h, v) in enumerate(pts):
        if i:
            pe, pn, ph, pv = pts[i - 1]
            t += np.hypot(e - pe, n - pn) / (0.5 * (v + pv))
        wps.append((t, e, n, float(terrain_u(e, n)) + h, 270.0 if direction > 0 else 90.0))
    return wps, t
