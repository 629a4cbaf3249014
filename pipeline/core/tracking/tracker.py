"""Multi-target tracker in ENU: one constant-velocity extended Kalman filter per track.

State x = (e, n, u, ve, vn, vu) (absolute, m and m/s). Process noise: continuous white
acceleration of spectral density accel_sigma^2 per axis. Measurement z = (e, n, u, vr): the
detection's centroid and its mean radial velocity relative to the moving host,
vr = (v - v_host) . (p - p_host) / |p - p_host| (positive: receding, the radar's Doppler
sign), a nonlinear function of the state linearised at the prediction (EKF). Association:
squared Mahalanobis distance of every track-detection pair in its innovation covariance,
pairs beyond `gate_chi2` forbidden, solved as one assignment problem
(scipy.optimize.linear_sum_assignment). M-of-N confirmation, deletion after misses, track
class from the accumulated class probabilities of its detections.

A hand-written EKF rather than Stone Soup's: the filter is batched over tracks in numpy
(a predict and the gating of all pairs in a few einsum calls), which a 2 ms per window
budget needs; Stone Soup runs one Python object graph per track and update.
tests/unit/tracking/test_tracking.py checks the update against a plain Kalman filter where the
measurement is linear and against a numerical Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linear_sum_assignment

from pipeline.core.base.schema import NUM_CLASSES
from pipeline.core.tracking.detections import Detections

_BIG = 1e12


@dataclass(frozen=True)
class TrackerConfig:
    accel_sigma_mps2: float = 3.0
    pos_sigma_m: float = 1.5
    vr_sigma_mps: float = 0.5
    init_speed_sigma_mps: float = 20.0
    gate_chi2: float = 16.0
    confirm_m: int = 3
    confirm_n: int = 5
    delete_misses: int = 5
    # a gap longer than this between two windows (e.g. between validation blocks) ends
    # every track: nothing is predicted across it
    max_gap_s: float = 2.0


def cv_transition(dt: float, q: float) -> tuple[np.ndarray, np.ndarray]:
    """F and Q (6 x 6) of the constant-velocity model over dt with acceleration PSD q."""
    i3 = np.eye(3)
    f = np.block([[i3, dt * i3], [np.zeros((3, 3)), i3]])
    qm = q * np.block([[dt**3 / 3 * i3, dt**2 / 2 * i3], [dt**2 / 2 * i3, dt * i3]])
    return f, qm


def measure(x: np.ndarray, host_p: np.ndarray, host_v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """h(x) (T, 4) and its Jacobian H (T, 4, 6) for states x (T, 6)."""
    x = np.atleast_2d(x)
    r = x[:, :3] - host_p
    v = x[:, 3:] - host_v
    rng = np.maximum(np.linalg.norm(r, axis=1), 1e-6)
    u = r / rng[:, None]
    vr = np.einsum("ij,ij->i", v, u)
    z = np.column_stack([x[:, :3], vr])
    h = np.zeros((x.shape[0], 4, 6))
    h[:, 0, 0] = h[:, 1, 1] = h[:, 2, 2] = 1.0
    h[:, 3, :3] = (v - vr[:, None] * u) / rng[:, None]
    h[:, 3, 3:] = u
    return z, h


@dataclass
class _Track:
    id: int
    x: np.ndarray
    p: np.ndarray
    hits: list[bool]
    misses: int = 0
    confirmed: bool = False
    first_confirmed_t: float | None = None
    class_sum: np.ndarray = field(default_factory=lambda: np.zeros(NUM_CLASSES))
    n_updates: int = 0

    def add_class(self, proba: np.ndarray) -> None:
        self.class_sum += proba
        self.n_updates += 1


@dataclass(frozen=True)
class TrackStates:
    """The live tracks after one window, columnar (one row per track)."""

    id: np.ndarray  # (T,) int64
    confirmed: np.ndarray  # (T,) bool
    updated: np.ndarray  # (T,) bool: a detection was assigned this window
    x: np.ndarray  # (T, 6)
    p: np.ndarray  # (T, 6, 6)
    proba: np.ndarray  # (T, C): accumulated class probabilities, normalised
    detection: np.ndarray  # (T,) int64 index of the assigned detection in the window, -1

    @property
    def label(self) -> np.ndarray:
        return self.proba.argmax(axis=1)

    def __len__(self) -> int:
        return int(self.id.size)


class Tracker:
    """Feed it one window at a time: `step(t_s, detections, host_p, host_v)`."""

    def __init__(self, cfg: TrackerConfig):
        self.cfg = cfg
        self.tracks: list[_Track] = []
        self.next_id = 0
        self.t: float | None = None
        self.r = np.diag([cfg.pos_sigma_m**2] * 3 + [cfg.vr_sigma_mps**2])

    def _predict(self, dt: float) -> None:
        if not self.tracks or dt <= 0:
            return
        f, q = cv_transition(dt, self.cfg.accel_sigma_mps2**2)
        x = np.stack([t.x for t in self.tracks]) @ f.T
        p = f @ np.stack([t.p for t in self.tracks]) @ f.T + q
        for k, t in enumerate(self.tracks):
            t.x, t.p = x[k], p[k]

    def _new_track(self, z: np.ndarray, host_p: np.ndarray, host_v: np.ndarray) -> _Track:
        """Position from the detection; velocity along the line of sight from its radial
        velocity (the host's motion along it added back), zero across it."""
        r = z[:3] - host_p
        u = r / max(float(np.linalg.norm(r)), 1e-6)
        v = u * (z[3] + float(host_v @ u))
        p = np.zeros((6, 6))
        p[:3, :3] = np.eye(3) * self.cfg.pos_sigma_m**2
        s2 = self.cfg.init_speed_sigma_mps**2
        p[3:, 3:] = s2 * (np.eye(3) - np.outer(u, u)) + self.cfg.vr_sigma_mps**2 * np.outer(u, u)
        t = _Track(self.next_id, np.r_[z[:3], v], p, hits=[True])
        self.next_id += 1
        return t

    def gate_costs(
        self, z: np.ndarray, host_p: np.ndarray, host_v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Squared Mahalanobis distances (T, K), and per track h(x), H, S^-1."""
        x = np.stack([t.x for t in self.tracks])
        p = np.stack([t.p for t in self.tracks])
        zp, h = measure(x, host_p, host_v)
        s = h @ p @ h.transpose(0, 2, 1) + self.r
        s_inv = np.linalg.inv(s)
        nu = z[None, :, :] - zp[:, None, :]  # (T, K, 4)
        d2 = np.einsum("tki,tij,tkj->tk", nu, s_inv, nu)
        return d2, zp, h, s_inv

    def step(
        self, t_s: float, det: Detections, host_p: np.ndarray, host_v: np.ndarray
    ) -> TrackStates:
        cfg = self.cfg
        host_p = np.asarray(host_p, dtype=np.float64)
        host_v = np.asarray(host_v, dtype=np.float64)
        if self.t is not None and t_s - self.t > cfg.max_gap_s:
            self.tracks = []
        elif self.t is not None:
            self._predict(t_s - self.t)
        self.t = t_s
        z = np.column_stack([det.position, det.doppler]) if len(det) else np.zeros((0, 4))
        assigned = np.full(len(self.tracks), -1, dtype=np.int64)
        if self.tracks and len(det):
            d2, zp, h, _ = self.gate_costs(z, host_p, host_v)
            cost = np.where(d2 <= cfg.gate_chi2, d2, _BIG)
            rows, cols = linear_sum_assignment(cost)
            ok = cost[rows, cols] < _BIG
            assigned[rows[ok]] = cols[ok]
            for k in np.flatnonzero(assigned >= 0):
                t = self.tracks[k]
                j = assigned[k]
                hk = h[k]
                s = hk @ t.p @ hk.T + self.r
                gain = np.linalg.solve(s, hk @ t.p).T  # P H^T S^-1 (S symmetric)
                t.x = t.x + gain @ (z[j] - zp[k])
                ikh = np.eye(6) - gain @ hk
                t.p = ikh @ t.p @ ikh.T + gain @ self.r @ gain.T  # Joseph form
                t.add_class(det.proba[j])
        survivors: list[_Track] = []
        kept_assigned: list[int] = []
        for k, t in enumerate(self.tracks):
            hit = bool(assigned[k] >= 0)
            t.hits = (t.hits + [hit])[-cfg.confirm_n :]
            t.misses = 0 if hit else t.misses + 1
            if not t.confirmed and sum(t.hits) >= cfg.confirm_m:
                t.confirmed = True
                t.first_confirmed_t = t_s
            if t.confirmed:
                dead = t.misses >= cfg.delete_misses
            else:  # can no longer reach M hits in its last N windows
                dead = sum(t.hits) + (cfg.confirm_n - len(t.hits)) < cfg.confirm_m or (
                    len(t.hits) == cfg.confirm_n and sum(t.hits) < cfg.confirm_m
                )
            if not dead:
                survivors.append(t)
                kept_assigned.append(int(assigned[k]))
        used = np.zeros(len(det), dtype=bool)
        used[assigned[assigned >= 0]] = True
        for j in np.flatnonzero(~used):
            t = self._new_track(z[j], host_p, host_v)
            t.add_class(det.proba[j])
            if cfg.confirm_m <= 1:
                t.confirmed, t.first_confirmed_t = True, t_s
            survivors.append(t)
            kept_assigned.append(int(j))
        self.tracks = survivors
        return self.states(np.array(kept_assigned, dtype=np.int64))

    def states(self, detection: np.ndarray | None = None) -> TrackStates:
        n = len(self.tracks)
        if detection is None:
            detection = np.full(n, -1, dtype=np.int64)
        if not n:
            return TrackStates(
                np.zeros(0, np.int64),
                np.zeros(0, bool),
                np.zeros(0, bool),
                np.zeros((0, 6)),
                np.zeros((0, 6, 6)),
                np.zeros((0, NUM_CLASSES)),
                np.zeros(0, np.int64),
            )
        cs = np.stack([t.class_sum for t in self.tracks])
        return TrackStates(
            np.array([t.id for t in self.tracks], dtype=np.int64),
            np.array([t.confirmed for t in self.tracks]),
            detection >= 0,
            np.stack([t.x for t in self.tracks]),
            np.stack([t.p for t in self.tracks]),
            cs / np.maximum(cs.sum(axis=1, keepdims=True), 1e-12),
            detection,
        )
