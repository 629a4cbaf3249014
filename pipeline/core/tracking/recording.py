"""One recording's returns -> detections, obstacle map, tracks with closest approach and
alerts (the core of stage `track` and of `predict --tracks`).

Input: one row per return with `stamp_ns`, ENU `e n u`, `doppler`, the host's synchronised
`host_e host_n host_u`, and either `prob_<class>` per class or `label` + `confidence`;
`window` if the caller has it (else counted from the first return in `window_ms` steps).
The host track per window: the mean host position of the window's returns at their mean
time; its velocity by central differences over the windows (np.gradient) of each stretch
without a gap longer than `tracks.max_gap_s`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from pipeline.core.base.schema import CLASS_IDS, CLASS_NAMES
from pipeline.core.tracking.cpa import ALERT_LEVELS, alert_level, closest_approach
from pipeline.core.tracking.detections import (
    Detections,
    detect,
    hazard_class,
    proba_from_confidence,
)
from pipeline.core.tracking.obstacle_map import ObstacleMap, obstacle_map
from pipeline.core.tracking.tracker import Tracker, TrackerConfig

PROB_COLUMNS = tuple(f"prob_{c}" for c in CLASS_NAMES)
# columns of the tracks table, in order (cov: the 6 x 6 state covariance, row-major)
TRACK_COLUMNS = (
    "track_id",
    "window",
    "t_ns",
    "class",
    "probability",
    "e",
    "n",
    "u",
    "ve",
    "vn",
    "vu",
    "cov",
    "updated",
    "n_returns",
    "range_m",
    "bearing_deg",
    "elevation_deg",
    "closing_mps",
    "cpa_m",
    "tcpa_s",
    "alert",
)


@dataclass(frozen=True)
class HostTrack:
    window: np.ndarray  # (W,) int64
    t_ns: np.ndarray  # (W,) int64
    position: np.ndarray  # (W, 3)
    velocity: np.ndarray  # (W, 3)


@dataclass(frozen=True)
class TrackingResult:
    tracks: pl.DataFrame
    detections: Detections
    obstacles: ObstacleMap
    host: HostTrack
    window_t_ns: np.ndarray  # (W,) mean stamp of each window with returns


def point_proba(points: pl.DataFrame) -> np.ndarray:
    if all(c in points.columns for c in PROB_COLUMNS):
        return points.select(PROB_COLUMNS).to_numpy().astype(np.float64)
    if {"label", "confidence"} <= set(points.columns):
        return proba_from_confidence(points["label"].to_numpy(), points["confidence"].to_numpy())
    raise ValueError(
        f"the returns need {list(PROB_COLUMNS)} or `label` + `confidence`; got {points.columns}"
    )


def window_index(points: pl.DataFrame, window_ms: float) -> np.ndarray:
    if "window" in points.columns:
        return points["window"].to_numpy().astype(np.int64)
    s = points["stamp_ns"].to_numpy()
    return (s - s.min()) // int(round(window_ms * 1e6))


def host_track(
    window: np.ndarray, stamp_ns: np.ndarray, host: np.ndarray, max_gap_s: float = 2.0
) -> HostTrack:
    w, inv = np.unique(window, return_inverse=True)
    n = np.bincount(inv)
    t = np.bincount(inv, weights=(stamp_ns - stamp_ns.min()).astype(np.float64)) / n
    ok = np.isfinite(host).all(axis=1)
    nk = np.bincount(inv[ok], minlength=w.size)
    pos = (
        np.column_stack(
            [np.bincount(inv[ok], weights=host[ok, k], minlength=w.size) for k in range(3)]
        )
        / np.maximum(nk, 1)[:, None]
    )
    vel = np.zeros_like(pos)
    # central differences within each stretch without a gap (validation blocks are apart)
    cut = np.flatnonzero(np.diff(t) > max_gap_s * 1e9) + 1
    for a, b in zip(np.r_[0, cut], np.r_[cut, w.size]):
        if b - a >= 2:
            vel[a:b] = np.gradient(pos[a:b], t[a:b] / 1e9, axis=0)
    return HostTrack(w, stamp_ns.min() + np.round(t).astype(np.int64), pos, vel)


def track_recording(points: pl.DataFrame, p, window_ms: float = 200.0) -> TrackingResult:
    """`p`: params.TracksParams (the `tracks:` section)."""
    if points.height == 0:
        raise ValueError("no returns to track")
    points = points.sort("stamp_ns")
    window = window_index(points, window_ms)
    stamp = points["stamp_ns"].to_numpy().astype(np.int64)
    enu = points.select("e", "n", "u").to_numpy().astype(np.float64)
    host_enu = points.select("host_e", "host_n", "host_u").to_numpy().astype(np.float64)
    doppler = points["doppler"].to_numpy().astype(np.float64)
    proba = point_proba(points)
    host = host_track(window, stamp, host_enu, p.max_gap_s)
    t_s = (stamp - stamp.min()) / 1e9
    det = detect(
        window,
        t_s,
        enu,
        doppler,
        proba,
        hazard_classes=p.hazard_classes,
        eps_m=p.eps_m,
        doppler_scale_s=p.doppler_scale_s,
        min_returns=p.min_returns,
        min_returns_by_class=p.min_returns_by_class,
    )
    infra = proba.argmax(axis=1) == CLASS_IDS["infrastructure"]
    obstacles = obstacle_map(enu[infra], p.obstacle_voxel_m, p.obstacle_min_returns)
    tracks = run_tracker(det, host, p)
    return TrackingResult(tracks, det, obstacles, host, host.t_ns)


def tracker_config(p) -> TrackerConfig:
    return TrackerConfig(
        accel_sigma_mps2=p.accel_sigma_mps2,
        pos_sigma_m=p.pos_sigma_m,
        vr_sigma_mps=p.vr_sigma_mps,
        init_speed_sigma_mps=p.init_speed_sigma_mps,
        gate_chi2=p.gate_chi2,
        confirm_m=p.confirm_m,
        confirm_n=p.confirm_n,
        delete_misses=p.delete_misses,
        max_gap_s=p.max_gap_s,
    )


def run_tracker(det: Detections, host: HostTrack, p) -> pl.DataFrame:
    """Step the tracker through every window of the host track (windows without detections
    too: tracks coast and miss); one row per confirmed track and window."""
    tracker = Tracker(tracker_config(p))
    starts = np.searchsorted(det.window, host.window, side="left")
    ends = np.searchsorted(det.window, host.window, side="right")
    t0 = int(host.t_ns[0])
    rows: list[dict[str, np.ndarray]] = []
    for k in range(host.window.size):
        d = det.take(np.arange(starts[k], ends[k]))
        st = tracker.step((host.t_ns[k] - t0) / 1e9, d, host.position[k], host.velocity[k])
        c = st.confirmed
        if not c.any():
            continue
        rows.append(window_rows(st, c, d, host, k, p))
    if not rows:
        return empty_tracks()
    cols = {name: np.concatenate([r[name] for r in rows]) for name in rows[0]}
    return tracks_frame(cols)


def window_rows(st, sel: np.ndarray, d: Detections, host: HostTrack, k: int, p) -> dict:
    x = st.x[sel]
    ap = closest_approach(x[:, :3] - host.position[k], x[:, 3:] - host.velocity[k])
    a = p.alert
    level = alert_level(
        ap.cpa_m,
        ap.tcpa_s,
        ap.range_m,
        warning_cpa_m=a.warning_cpa_m,
        warning_tcpa_s=a.warning_tcpa_s,
        caution_cpa_m=a.caution_cpa_m,
        caution_tcpa_s=a.caution_tcpa_s,
        advisory_range_m=a.advisory_range_m,
    )
    n = int(sel.sum())
    det_idx = st.detection[sel]
    n_ret = np.where(det_idx >= 0, d.n_returns[np.maximum(det_idx, 0)] if len(d) else 0, 0)
    cls, share = hazard_class(st.proba[sel], p.hazard_classes)
    return {
        "track_id": st.id[sel],
        "window": np.full(n, host.window[k]),
        "t_ns": np.full(n, host.t_ns[k]),
        "class_id": cls,
        "probability": share,
        "x": x,
        "cov": st.p[sel].reshape(n, 36),
        "updated": st.updated[sel],
        "n_returns": n_ret.astype(np.int64),
        "range_m": ap.range_m,
        "bearing_deg": ap.bearing_deg,
        "elevation_deg": ap.elevation_deg,
        "closing_mps": ap.closing_mps,
        "cpa_m": ap.cpa_m,
        "tcpa_s": ap.tcpa_s,
        "alert_level": level,
    }


def tracks_frame(c: dict[str, np.ndarray]) -> pl.DataFrame:
    names = np.array(CLASS_NAMES)
    x = c["x"]
    return pl.DataFrame(
        {
            "track_id": pl.Series(c["track_id"], dtype=pl.Int64),
            "window": pl.Series(c["window"], dtype=pl.Int64),
            "t_ns": pl.Series(c["t_ns"], dtype=pl.Int64),
            "class": pl.Series(names[c["class_id"]], dtype=pl.String),
            "probability": c["probability"],
            "e": x[:, 0],
            "n": x[:, 1],
            "u": x[:, 2],
            "ve": x[:, 3],
            "vn": x[:, 4],
            "vu": x[:, 5],
            "cov": pl.Series(c["cov"], dtype=pl.Array(pl.Float64, 36)),
            "updated": c["updated"],
            "n_returns": c["n_returns"],
            "range_m": c["range_m"],
            "bearing_deg": c["bearing_deg"],
            "elevation_deg": c["elevation_deg"],
            "closing_mps": c["closing_mps"],
            "cpa_m": c["cpa_m"],
            "tcpa_s": c["tcpa_s"],
            "alert": pl.Series(np.array(ALERT_LEVELS)[c["alert_level"]], dtype=pl.String),
        }
    ).sort("t_ns", "track_id")


def empty_tracks() -> pl.DataFrame:
    c = {
        "track_id": np.zeros(0, np.int64),
        "window": np.zeros(0, np.int64),
        "t_ns": np.zeros(0, np.int64),
        "class_id": np.zeros(0, np.int64),
        "probability": np.zeros(0),
        "x": np.zeros((0, 6)),
        "cov": np.zeros((0, 36)),
        "updated": np.zeros(0, bool),
        "n_returns": np.zeros(0, np.int64),
        "range_m": np.zeros(0),
        "bearing_deg": np.zeros(0),
        "elevation_deg": np.zeros(0),
        "closing_mps": np.zeros(0),
        "cpa_m": np.zeros(0),
        "tcpa_s": np.zeros(0),
        "alert_level": np.zeros(0, np.int8),
    }
    return tracks_frame(c)
