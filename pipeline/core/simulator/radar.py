"""An EAGLE-like 4D imaging radar on the host drone: what it detects, frame by frame.

Every candidate scatterer (diffuse ground cell, persistent ground discrete, infrastructure
scatterer, target scatterer, false alarm) goes through the same radar equation:

    SNR_dB = P0 + RCS_dB + G(az, el) - 40 log10(R) + F,     detected when SNR_dB > 0,

with a beam pattern G strongest coplanar with the radar and falling off towards the field of
view's edges (about 120 deg horizontal, 30 deg vertical), and a log-normal fluctuation F.
Reported values carry range/angle noise; Doppler is the radial velocity relative to the
(moving) host, positive when the range increases, quantised; power is the return strength in
dB (SNR with part of the range loss compensated, as the sensor reports it).

The ground has two parts (docs/SIMULATOR.md): a diffuse continuum redrawn every frame and
discrete scatterers fixed in the world (site.ground_discretes), re-detected frame after
frame with a Swerling 1 fluctuation.

All of it is vectorised over the frames of one recording; frame poses come from the host
track and pipeline.core.base.geo's radar <-> ENU rotation (yaw, pitch and roll as the logs say).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core.base.geo import radar_to_enu_matrix
from pipeline.core.base.schema import CLASS_IDS
from pipeline.core.simulator.scenario import Target
from pipeline.core.simulator.site import (
    DISCRETE_CELL_M,
    STRATHAVEN,
    InfraObject,
    Site,
    ground_discretes,
    infra_scatterers,
    vegetation_scatterers,
)


@dataclass(frozen=True)
class RadarModel:
    frame_hz: float = 20.0
    az_half_deg: float = 60.0  # hard field-of-view limits
    el_half_deg: float = 15.0
    az_3db_deg: float = 42.0  # gain -3 dB at these angles (quadratic in dB)
    el_3db_deg: float = 8.0
    p0_db: float = 92.0
    fluct_db: float = 2.5
    range_sigma_m: float = 0.06
    az_sigma_deg: float = 0.30
    el_sigma_deg: float = 0.40
    doppler_step_mps: float = 0.1
    doppler_sigma_mps: float = 0.008
    power_comp_db_per_decade: float = 20.0  # part of the 40 dB/decade loss the sensor removes
    power_offset_db: float = -60.0
    # Ground, diffuse part: the clutter continuum that changes from frame to frame (rays at
    # random angles through the footprint, constant-gamma with a grazing-angle law and the
    # spatial texture). docs/SIMULATOR.md.
    ground_gamma_db: float = -43.0
    ground_rays_per_deg2: float = 0.1
    ground_range_max_m: float = 160.0
    # Ground, persistent part: discrete scatterers fixed in the world (site.
    # ground_discretes: density, Weibull tail amplitude), constant-gamma sigma0 = gamma sin(psi)
    # times each one's cell area, re-detected frame after frame through the same threshold
    # with a Swerling 1 fluctuation (exponential power per frame) and a scattering centre that
    # wanders a little with aspect.
    ground_discrete_gamma_db: float = -21.0
    ground_discrete_jitter_m: float = 0.10
    # Vegetation (trees, hedges): scattering-centre wander (m) and wind speed of the leaves
    # (m/s, each horizontal axis; half that vertically).
    vegetation_jitter_m: float = 0.30
    vegetation_wind_mps: float = 0.12
    # Multipath (ground-bounce images of targets): W-band wavelength, the specular Fresnel
    # magnitude at low grazing and the rms height of each surface (Ament roughness factor).
    wavelength_m: float = 0.0039
    multipath_gamma_tarmac: float = 0.7
    multipath_gamma_grass: float = 0.35
    multipath_rough_tarmac_m: float = 0.0015
    multipath_rough_grass_m: float = 0.003
    # Azimuth sidelobes of the MIMO array beside strong returns: level (dB below the main
    # lobe) and the offset range (deg) of the first sidelobes.
    sidelobe_level_db: float = 32.0
    sidelobe_offset_deg: tuple[float, float] = (2.0, 5.0)
    # False alarms, mostly at long range.
    false_alarms_per_frame: float = 0.005


# Target classes: scatterers per frame, RCS per scatterer (dBsm), scatterer extent (l, w, h):
# the airframe with its propellers (the M300's 21-inch props reach past the 810 x 670 mm frame).
TARGET_MODELS: dict[str, tuple[int, float, tuple[float, float, float]]] = {
    "m300": (12, -18.5, (1.35, 1.25, 0.43)),
    "mini": (4, -30.0, (0.33, 0.36, 0.056)),
    "airplane": (5, 2.0, (6.2, 9.45, 2.34)),
}
# Detection FoV is target dependent (the paper's characterisation): the sensor's processing
# keeps small, weak targets only near boresight. Half-widths in degrees (azimuth, elevation);
# the edge is soft (a few degrees of spread).
TARGET_FOV_DEG: dict[str, tuple[float, float]] = {
    "m300": (60.0, 15.0),
    "mini": (30.0, 8.0),
    "airplane": (60.0, 15.0),
}


@dataclass
class FramePoses:
    t: np.ndarray  # recording seconds of each frame
    e: np.ndarray
    n: np.ndarray
    u: np.ndarray
    ve: np.ndarray
    vn: np.ndarray
    vu: np.ndarray
    rot: np.ndarray  # (F, 3, 3) radar -> ENU

    def __post_init__(self):
        # contiguous copies of the matrix entries: per-point gathers are the hot loop
        self.rc = [[np.ascontiguousarray(self.rot[:, i, j]) for j in range(3)] for i in range(3)]


def frame_poses(host_at: dict[str, np.ndarray], t: np.ndarray, mount=(0.0, 0.0, 0.0)) -> FramePoses:
    rot = radar_to_enu_matrix(host_at["yaw"], host_at["pitch"], host_at["roll"], mount)
    return FramePoses(
        t,
        host_at["e"],
        host_at["n"],
        host_at["u"],
        host_at["ve"],
        host_at["vn"],
        host_at["vu"],
        rot,
    )


@dataclass
class Returns:
    frame: np.ndarray  # frame index
    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    doppler: np.ndarray
    power: np.ndarray
    range_m: np.ndarray
    az_deg: np.ndarray
    el_deg: np.ndarray
    label: np.ndarray  # class id
    obj: np.ndarray  # index into the recording's object names

    @staticmethod
    def concat(parts: list[Returns]) -> Returns:
        return Returns(
            *[np.concatenate([getattr(p, f) for p in parts]) for f in Returns.__dataclass_fields__]
        )

    def take(self, idx) -> Returns:
        return Returns(*[getattr(self, f)[idx] for f in Returns.__dataclass_fields__])


def _to_radar(fp: FramePoses, fi, pe, pn, pu):
    de, dn, du = pe - fp.e[fi], pn - fp.n[fi], pu - fp.u[fi]
    r = fp.rc
    x = r[0][0][fi] * de + r[1][0][fi] * dn + r[2][0][fi] * du
    y = r[0][1][fi] * de + r[1][1][fi] * dn + r[2][1][fi] * du
    z = r[0][2][fi] * de + r[1][2][fi] * dn + r[2][2][fi] * du
    return x, y, z


class Radar:
    def __init__(self, model: RadarModel, rng: np.random.Generator, site: Site = STRATHAVEN):
        self.m = model
        self.rng = rng
        self.site = site

    def gain_db(self, az, el):
        m = self.m
        return -3.0 * (az / m.az_3db_deg) ** 2 - 3.0 * (el / m.el_3db_deg) ** 2

    def _measure(
        self,
        fp: FramePoses,
        fi,
        pe,
        pn,
        pu,
        ve,
        vn,
        vu,
        rcs_db,
        label,
        obj,
        fov_deg: tuple[float, float] | None = None,
    ) -> Returns:
        """Radar equation, detection, measurement noise for candidate scatterers."""
        m, rng = self.m, self.rng
        x, y, z = _to_radar(fp, fi, pe, pn, pu)
        rng_m = np.sqrt(x * x + y * y + z * z)
        az = np.degrees(np.arctan2(y, x))
        el = np.degrees(np.arctan2(z, np.hypot(x, y)))
        inside = (np.abs(az) <= m.az_half_deg) & (np.abs(el) <= m.el_half_deg) & (rng_m > 0.5)
        if fov_deg is not None:
            soft = rng.standard_normal((2, rng_m.size))
            inside &= (np.abs(az) <= fov_deg[0] + 3.0 * soft[0]) & (
                np.abs(el) <= fov_deg[1] + 1.0 * soft[1]
            )
        snr = (
            m.p0_db
            + rcs_db
            + self.gain_db(az, el)
            - 40.0 * np.log10(np.maximum(rng_m, 0.5))
            + m.fluct_db * rng.standard_normal(rng_m.size)
        )
        det = np.flatnonzero(inside & (snr > 0.0))
        fi, rng_m, az, el, snr = fi[det], rng_m[det], az[det], el[det], snr[det]
        # radial velocity relative to the host, positive when the range grows
        de, dn, du = pe[det] - fp.e[fi], pn[det] - fp.n[fi], pu[det] - fp.u[fi]
        dist = np.sqrt(de * de + dn * dn + du * du)
        vr = (
            (ve[det] - fp.ve[fi]) * de + (vn[det] - fp.vn[fi]) * dn + (vu[det] - fp.vu[fi]) * du
        ) / dist
        k = det.size
        r_meas = rng_m + m.range_sigma_m * rng.standard_normal(k)
        a_meas = az + m.az_sigma_deg * rng.standard_normal(k)
        e_meas = el + m.el_sigma_deg * rng.standard_normal(k)
        vr_meas = vr + (m.doppler_sigma_mps + 0.01 * np.abs(vr)) * rng.standard_normal(k)
        dop = np.round(vr_meas / m.doppler_step_mps) * m.doppler_step_mps
        dop = dop + 0.0  # no negative zeros
        power = snr + m.power_comp_db_per_decade * np.log10(rng_m) + m.power_offset_db
        a, b = np.radians(a_meas), np.radians(e_meas)
        return Returns(
            fi.astype(np.int64),
            r_meas * np.cos(b) * np.cos(a),
            r_meas * np.cos(b) * np.sin(a),
            r_meas * np.sin(b),
            dop,
            power,
            r_meas,
            a_meas,
            e_meas,
            np.asarray(label[det] if np.ndim(label) else np.full(k, label), np.int8),
            np.asarray(obj[det] if np.ndim(obj) else np.full(k, obj), np.int32),
        )

    # -- sources --------------------------------------------------------------------------

    def ground(self, fp: FramePoses, obj_ground: int) -> Returns:
        """Ground cells hit by the beam: rays through the part of the FoV that meets the terrain."""
        m, rng = self.m, self.rng
        nf = fp.t.size
        agl = fp.u - self.site.terrain_u(fp.e, fp.n)
        # radar elevations that can reach the ground within range: below -asin(h/Rmax) + tilt
        tilt = np.degrees(np.arccos(np.clip(fp.rot[:, 2, 2], -1, 1)))
        el_hi = np.minimum(
            m.el_half_deg,
            -np.degrees(np.arcsin(np.clip(agl / m.ground_range_max_m, 0, 1))) + tilt + 0.5,
        )
        el_lo = -m.el_half_deg
        span = np.maximum(el_hi - el_lo, 0.0)
        lam = m.ground_rays_per_deg2 * span * 2 * m.az_half_deg
        counts = rng.poisson(lam)
        fi = np.repeat(np.arange(nf), counts)
        n = fi.size
        az = rng.uniform(-m.az_half_deg, m.az_half_deg, n)
        el = el_lo + rng.random(n) * span[fi]
        a, b = np.radians(az), np.radians(el)
        vx, vy, vz = np.cos(b) * np.cos(a), np.cos(b) * np.sin(a), np.sin(b)
        r = fp.rc
        de = r[0][0][fi] * vx + r[0][1][fi] * vy + r[0][2][fi] * vz
        dn = r[1][0][fi] * vx + r[1][1][fi] * vy + r[1][2][fi] * vz
        du = r[2][0][fi] * vx + r[2][1][fi] * vy + r[2][2][fi] * vz
        down = du < -1e-3
        fi, de, dn, du = fi[down], de[down], dn[down], du[down]
        he, hn, hu = fp.e[fi], fp.n[fi], fp.u[fi]
        tr = (self.site.terrain_u(he, hn) - hu) / du
        for _ in range(2):  # refine the hit on the undulating terrain
            tr = (self.site.terrain_u(he + tr * de, hn + tr * dn) - hu) / du
        ok = (tr > 0.5) & (tr < m.ground_range_max_m)
        fi, tr, de, dn, du = fi[ok], tr[ok], de[ok], dn[ok], du[ok]
        pe, pn = fp.e[fi] + tr * de, fp.n[fi] + tr * dn
        pu = self.site.terrain_u(pe, pn)
        graz = np.maximum(-du, 0.02)
        rcs = (
            m.ground_gamma_db
            + self.site.ground_texture_db(pe, pn)
            + 15.0 * np.log10(graz)
            + 20.0 * np.log10(tr)
        )
        zeros = np.zeros(fi.size)
        return self._measure(
            fp, fi, pe, pn, pu, zeros, zeros, zeros, rcs, CLASS_IDS["ground"], obj_ground
        )

    def _ground_el_hi(self, fp: FramePoses) -> np.ndarray:
        """Per frame, the highest radar elevation (deg) whose ray meets the terrain in range."""
        m = self.m
        agl = fp.u - self.site.terrain_u(fp.e, fp.n)
        tilt = np.degrees(np.arccos(np.clip(fp.rot[:, 2, 2], -1, 1)))
        return np.minimum(
            m.el_half_deg,
            -np.degrees(np.arcsin(np.clip(agl / m.ground_range_max_m, 0, 1))) + tilt + 0.5,
        )

    def ground_discretes(self, fp: FramePoses, obj_ground: int) -> Returns:
        """The persistent ground: fixed discrete scatterers (site.ground_discretes) in view.

        Candidates are the (frame, cell) pairs of the DISCRETE_CELL_M grid around the host
        whose cell centre can be in the field of view and in range, expanded to the cells'
        scatterers; each goes through the radar equation with its own Weibull amplitude, the
        constant-gamma grazing law and a per-frame Swerling 1 draw."""
        m, rng = self.m, self.rng
        ge, gn, gu, gw, cell_of, starts, counts, (i0, j0, ni, nj) = ground_discretes(self.site)
        el_hi = self._ground_el_hi(fp)
        frames = np.flatnonzero(el_hi > -m.el_half_deg)
        if frames.size == 0 or ge.size == 0:
            none = np.zeros(0)
            return self._measure(
                fp, np.zeros(0, np.int64), *(none,) * 7, CLASS_IDS["ground"], obj_ground
            )
        c = DISCRETE_CELL_M
        reach = int(np.ceil(m.ground_range_max_m / c)) + 1
        off = np.arange(-reach, reach + 1)
        di, dj = (a.ravel() for a in np.meshgrid(off, off, indexing="ij"))
        hi = np.floor(fp.e[frames] / c).astype(np.int64) - i0
        hj = np.floor(fp.n[frames] / c).astype(np.int64) - j0
        ff = np.repeat(frames, di.size)
        ci = np.repeat(hi, di.size) + np.tile(di, frames.size)
        cj = np.repeat(hj, di.size) + np.tile(dj, frames.size)
        ok = (ci >= 0) & (ci < ni) & (cj >= 0) & (cj < nj)
        ff, ci, cj = ff[ok], ci[ok], cj[ok]
        ce = (ci + i0 + 0.5) * c
        cn = (cj + j0 + 0.5) * c
        x, y, z = _to_radar(fp, ff, ce, cn, self.site.terrain_u(ce, cn))
        rr = np.sqrt(x * x + y * y + z * z)
        half_diag = c / np.sqrt(2.0)
        half = np.degrees(np.arctan2(half_diag, np.maximum(rr - half_diag, 1.0)))
        az = np.degrees(np.arctan2(y, x))
        el = np.degrees(np.arctan2(z, np.hypot(x, y)))
        keep = (
            (rr < m.ground_range_max_m + half_diag)
            & (np.abs(az) < m.az_half_deg + half + 1.0)
            & (el < el_hi[ff] + half + 1.0)
            & (el > -m.el_half_deg - half - 1.0)
        )
        ff, cell = ff[keep], (ci * nj + cj)[keep]
        cnt = counts[cell]
        fi = np.repeat(ff, cnt)
        pair_start = np.repeat(np.cumsum(cnt) - cnt, cnt)
        si = np.repeat(starts[cell], cnt) + (np.arange(fi.size) - pair_start)
        jit = m.ground_discrete_jitter_m
        k = si.size
        pe = ge[si] + jit * rng.standard_normal(k)
        pn = gn[si] + jit * rng.standard_normal(k)
        pu = gu[si] + 0.5 * jit * rng.standard_normal(k)
        de, dn, du = fp.e[fi] - pe, fp.n[fi] - pn, fp.u[fi] - pu
        dist = np.sqrt(de * de + dn * dn + du * du)
        sin_graz = du / np.maximum(dist, 1e-6)
        seen = (sin_graz > 0.0) & (dist < m.ground_range_max_m)
        fi, pe, pn, pu, si, sin_graz = (
            fi[seen],
            pe[seen],
            pn[seen],
            pu[seen],
            si[seen],
            sin_graz[seen],
        )
        swerling = 10.0 * np.log10(np.maximum(rng.exponential(1.0, fi.size), 1e-12))
        rcs = (
            m.ground_discrete_gamma_db
            + self.site.ground_texture_db(pe, pn)
            + 10.0 * np.log10(sin_graz)
            + gw[si]
            + swerling
        )
        zeros = np.zeros(fi.size)
        return self._measure(
            fp, fi, pe, pn, pu, zeros, zeros, zeros, rcs, CLASS_IDS["ground"], obj_ground
        )

    def infrastructure(
        self, fp: FramePoses, obj_offset: int, objects: tuple[InfraObject, ...] | None = None
    ) -> Returns:
        """The man-made static objects (buildings, furniture, fences, parked vehicles): the
        site's airfield unless ``objects`` names them."""
        return self._static(
            fp,
            infra_scatterers(self.site, objects),
            CLASS_IDS["infrastructure"],
            obj_offset,
            0.15,
            0.0,
        )

    def vegetation(self, fp: FramePoses, obj_offset: int) -> Returns:
        """Trees and hedges: fixed scatterers through their crowns, labelled ground (natural
        clutter, not man-made: docs/SIMULATOR.md), whose leaves and twigs move in the wind: a
        scattering centre that wanders more than a wall's and a small Doppler spread."""
        m = self.m
        return self._static(
            fp,
            vegetation_scatterers(self.site),
            CLASS_IDS["ground"],
            obj_offset,
            m.vegetation_jitter_m,
            m.vegetation_wind_mps,
        )

    def _static(self, fp: FramePoses, scatterers, label: int, obj_offset: int, jit, wind):
        """Fixed scatterers (object index, e, n, u, normal e, normal n, rcs dB) through the
        radar equation in every frame that can see them, with a position wander of ``jit``
        (m, each axis) and a velocity of ``wind`` (m/s, each axis) per return."""
        m, rng = self.m, self.rng
        oi, se, sn, su, ne, nn, srcs = scatterers
        # coarse culling on 25 m clusters of scatterers (long fences are many clusters):
        # (frame, cluster) pairs whose centre is plausibly in view
        cell = np.stack([oi, np.floor(se / 25.0), np.floor(sn / 25.0)], axis=1)
        _, cl = np.unique(cell, axis=0, return_inverse=True)
        cl = cl.ravel()
        n_cl = int(cl.max()) + 1
        sizes = np.bincount(cl, minlength=n_cl)
        ce = np.bincount(cl, se, n_cl) / sizes
        cn = np.bincount(cl, sn, n_cl) / sizes
        cu = np.bincount(cl, su, n_cl) / sizes
        ext = np.zeros(n_cl)
        np.maximum.at(
            ext, cl, np.sqrt((se - ce[cl]) ** 2 + (sn - cn[cl]) ** 2 + (su - cu[cl]) ** 2)
        )
        nf = fp.t.size
        ff, kk = np.meshgrid(np.arange(nf), np.arange(n_cl), indexing="ij")
        ff, kk = ff.ravel(), kk.ravel()
        x, y, z = _to_radar(fp, ff, ce[kk], cn[kk], cu[kk])
        rr = np.sqrt(x * x + y * y + z * z)
        half = np.degrees(np.arctan2(ext[kk], np.maximum(rr - ext[kk], 1.0)))
        az = np.degrees(np.arctan2(y, x))
        el = np.degrees(np.arctan2(z, np.hypot(x, y)))
        keep = (
            (rr < 220.0 + ext[kk])
            & (np.abs(az) < m.az_half_deg + half + 1)
            & (np.abs(el) < m.el_half_deg + half + 1)
        )
        ff, kk = ff[keep], kk[keep]
        order = np.argsort(cl, kind="stable")
        starts = np.searchsorted(cl[order], np.arange(n_cl))
        cnt = sizes[kk]
        fi = np.repeat(ff, cnt)
        pair_start = np.repeat(np.cumsum(cnt) - cnt, cnt)
        within = np.arange(fi.size) - pair_start
        si = order[np.repeat(starts[kk], cnt) + within]
        pe = se[si] + jit * rng.standard_normal(si.size)
        pn = sn[si] + jit * rng.standard_normal(si.size)
        pu = su[si] + jit * rng.standard_normal(si.size)
        # walls face one way: no return from the back, weaker at oblique incidence
        he, hn = fp.e[fi] - pe, fp.n[fi] - pn
        hd = np.maximum(np.hypot(he, hn), 1e-6)
        cos_inc = (ne[si] * he + nn[si] * hn) / hd
        iso = (ne[si] == 0) & (nn[si] == 0)
        vis = iso | (cos_inc > 0.05)
        rcs = srcs[si] + np.where(iso, 0.0, 10.0 * np.log10(np.clip(cos_inc, 0.05, 1.0)))
        fi, pe, pn, pu, rcs, si = fi[vis], pe[vis], pn[vis], pu[vis], rcs[vis], si[vis]
        if wind > 0:
            v = wind * rng.standard_normal((3, fi.size))
            v[2] *= 0.5  # leaves sway more than they bob
        else:
            v = np.zeros((3, fi.size))
        return self._measure(fp, fi, pe, pn, pu, v[0], v[1], v[2], rcs, label, obj_offset + oi[si])

    def target(
        self, fp: FramePoses, tg: Target, obj_index: int, obj_ghost: int | None = None
    ) -> Returns:
        """A target's scatterers; with ``obj_ghost``, also their ground-bounce images
        (label ground, object ``obj_ghost``: docs/SIMULATOR.md)."""
        m, rng = self.m, self.rng
        k_sc, rcs_db, (l, w, h) = TARGET_MODELS[tg.cls]
        active = np.zeros(fp.t.size, bool)
        for a, b in tg.intervals:
            active |= (fp.t >= a) & (fp.t <= b)
        f_act = np.flatnonzero(active)
        st = tg.track.at(fp.t[f_act])
        x, y, z = _to_radar(fp, f_act, st["e"], st["n"], st["u"])
        rr = np.sqrt(x * x + y * y + z * z)
        az = np.degrees(np.arctan2(y, x))
        el = np.degrees(np.arctan2(z, np.hypot(x, y)))
        near = (np.abs(az) < m.az_half_deg + 10) & (np.abs(el) < m.el_half_deg + 10) & (rr < 400)
        f_act = f_act[near]
        st = {k: v[near] for k, v in st.items()}
        fi = np.repeat(f_act, k_sc)
        rep = lambda v: np.repeat(v, k_sc)  # noqa: E731
        yaw = np.radians(rep(st["yaw"]))
        n = fi.size
        ol = (rng.random(n) - 0.5) * l
        ow = (rng.random(n) - 0.5) * w
        oh = (rng.random(n) - 0.5) * h
        pe = rep(st["e"]) + ol * np.sin(yaw) - ow * np.cos(yaw)
        pn = rep(st["n"]) + ol * np.cos(yaw) + ow * np.sin(yaw)
        pu = rep(st["u"]) + oh
        rcs = rcs_db + 1.5 * rng.standard_normal(n)
        ve, vn, vu = rep(st["ve"]), rep(st["vn"]), rep(st["vu"])
        fov = TARGET_FOV_DEG[tg.cls]
        direct = self._measure(
            fp, fi, pe, pn, pu, ve, vn, vu, rcs, CLASS_IDS[tg.cls], obj_index, fov_deg=fov
        )
        if obj_ghost is None:
            return direct
        # Ground-bounce image (the host -> ground -> target -> ground -> host path): the
        # scatterer mirrored in the ground plane under it, its vertical velocity reversed, two
        # specular reflections at the point between host and target where the path meets
        # the ground (Fresnel magnitude x the Ament roughness factor of that surface).
        g = self.site.terrain_u(pe, pn)
        h_t = np.maximum(pu - g, 0.0)
        h_h = np.maximum(fp.u[fi] - self.site.terrain_u(fp.e[fi], fp.n[fi]), 0.0)
        frac = h_h / np.maximum(h_h + h_t, 1e-6)
        se_, sn_ = fp.e[fi] + frac * (pe - fp.e[fi]), fp.n[fi] + frac * (pn - fp.n[fi])
        iu = g - h_t
        d = np.sqrt((pe - fp.e[fi]) ** 2 + (pn - fp.n[fi]) ** 2 + (fp.u[fi] - iu) ** 2)
        sin_graz = (h_h + h_t) / np.maximum(d, 1e-6)
        tarmac = self.site.on_runway(se_, sn_)
        gamma0 = np.where(tarmac, m.multipath_gamma_tarmac, m.multipath_gamma_grass)
        sigma_h = np.where(tarmac, m.multipath_rough_tarmac_m, m.multipath_rough_grass_m)
        k = 2.0 * np.pi * sigma_h * sin_graz / m.wavelength_m
        refl = gamma0 * np.exp(-2.0 * k * k)
        loss_db = 40.0 * np.log10(np.maximum(refl, 1e-6))
        cand = loss_db > -40.0  # weaker than that never clears the threshold
        ci = np.flatnonzero(cand)
        ghost = self._measure(
            fp,
            fi[ci],
            pe[ci],
            pn[ci],
            iu[ci],
            ve[ci],
            vn[ci],
            -vu[ci],
            rcs[ci] + loss_db[ci],
            CLASS_IDS["ground"],
            obj_ghost,
            fov_deg=fov,
        )
        return Returns.concat([direct, ghost])

    def sidelobes(self, ret: Returns, obj_ghost: int) -> Returns:
        """Azimuth sidelobe detections beside strong returns: the same range and Doppler
        cell, an azimuth offset of a sidelobe of the array (docs/SIMULATOR.md), the return's
        SNR less the sidelobe level; kept where that still clears the threshold. Label
        ground, object ``obj_ghost``."""
        m, rng = self.m, self.rng
        snr = ret.power - m.power_comp_db_per_decade * np.log10(ret.range_m) - m.power_offset_db
        src = np.flatnonzero(snr > m.sidelobe_level_db - 3.0 * m.fluct_db)
        src = np.repeat(src, 2)
        side = np.tile([-1.0, 1.0], src.size // 2)
        k = src.size
        off = side * rng.uniform(*m.sidelobe_offset_deg, k)
        s_snr = snr[src] - m.sidelobe_level_db + m.fluct_db * rng.standard_normal(k)
        az = ret.az_deg[src] + off
        ok = (s_snr > 0.0) & (np.abs(az) <= m.az_half_deg)
        src, az, s_snr = src[ok], az[ok], s_snr[ok]
        r, el = ret.range_m[src], ret.el_deg[src]
        a, b = np.radians(az), np.radians(el)
        return Returns(
            ret.frame[src],
            r * np.cos(b) * np.cos(a),
            r * np.cos(b) * np.sin(a),
            r * np.sin(b),
            ret.doppler[src],
            s_snr + m.power_comp_db_per_decade * np.log10(r) + m.power_offset_db,
            r,
            az,
            el,
            np.full(src.size, CLASS_IDS["ground"], np.int8),
            np.full(src.size, obj_ghost, np.int32),
        )

    def false_alarms(self, fp: FramePoses, obj_clutter: int) -> Returns:
        """Scattered clutter: sidelobe and multipath detections, mostly at long range."""
        m, rng = self.m, self.rng
        nf = fp.t.size
        counts = rng.poisson(m.false_alarms_per_frame, nf)
        fi = np.repeat(np.arange(nf), counts).astype(np.int64)
        k = fi.size
        r = rng.uniform(50.0, 180.0, k)
        az = rng.uniform(-m.az_half_deg, m.az_half_deg, k)
        el = rng.uniform(-m.el_half_deg, m.el_half_deg, k)
        a, b = np.radians(az), np.radians(el)
        x, y, z = r * np.cos(b) * np.cos(a), r * np.cos(b) * np.sin(a), r * np.sin(b)
        # static-like (a far reflector seen through the host's motion) or a ghost with random speed
        ux, uy, uz = x / r, y / r, z / r
        rot = fp.rot[fi]
        ue = rot[:, 0, 0] * ux + rot[:, 0, 1] * uy + rot[:, 0, 2] * uz
        un = rot[:, 1, 0] * ux + rot[:, 1, 1] * uy + rot[:, 1, 2] * uz
        uu = rot[:, 2, 0] * ux + rot[:, 2, 1] * uy + rot[:, 2, 2] * uz
        vr = -(fp.ve[fi] * ue + fp.vn[fi] * un + fp.vu[fi] * uu)
        ghost = rng.random(k) < 0.3
        vr = np.where(ghost, rng.uniform(-6.0, 6.0, k), vr)
        dop = np.round(vr / m.doppler_step_mps) * m.doppler_step_mps + 0.0
        power = (
            rng.exponential(2.0, k) + m.power_comp_db_per_decade * np.log10(r) + m.power_offset_db
        )
        return Returns(
            fi,
            x,
            y,
            z,
            dop,
            power,
            r,
            az,
            el,
            np.full(k, CLASS_IDS["ground"], np.int8),
            np.full(k, obj_clutter, np.int32),
        )
