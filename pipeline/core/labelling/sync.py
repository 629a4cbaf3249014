"""Synchronisation (stage `sync`): each radar return at its UTC instant, with drone poses.

- t_utc_ns = stamp_ns + radar.clock_offset_s; a drone's log time t maps to UTC t + its
  clock_offset_s (campaign.yaml), or the estimated offset for targets when
  sync.estimate_offset is true.
- Host pose at t_utc_ns: position linear, yaw circular (geo.interp_angle_deg), pitch and roll
  linear when logged (0 otherwise); the return's e, n, u via geo.radar_to_enu with the radar
  mount. Each role: target drone's interpolated position becomes <drone>_e/_n/_u.
- Never interpolated across a log gap longer than sync.max_gap_s, nor outside a log's span:
  those poses are null and counted in reports/data/sync.json.
- Offset estimation (beyond the paper): for each target, the offset within
  configured +- sync.offset_search_s that maximises a soft count of returns inside the
  labelling gate (pipeline.core.labelling.gate with the `gate` params): each return scores
  max(0, 1 - d^2 / g^2), d its distance to the target's interpolated position, g its gate
  radius. The soft count is continuous in the offset, so a coarse grid (20 ms) followed by
  two finer grids (4 ms, 0.5 ms), each on a regular subsample of the candidate returns,
  localises its peak well below the 20 ms required. A plateau as wide as half the search
  (hovering target) or too few returns in the gate: not observable, the configured offset stays.

    python -m pipeline.stages.sync [--campaign DIR] [--out-root DIR]
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import polars as pl

from pipeline.core.base import geo
from pipeline.core.base.params import GateParams, SyncParams
from pipeline.core.base.progress import progress
from pipeline.core.inputs.campaign import Campaign
from pipeline.core.labelling.gate import gate_radius_m

NS = 1_000_000_000
POINT_INPUT_COLUMNS = ["recording", "stamp_ns", "point", "x", "y", "z", "range_m", "doppler"]
# Offset search: fewer in-gate returns than this and the offset is not observable.
MIN_GATE_RETURNS = 10
COARSE_STEP_S = 0.02
COARSE_MAX_RETURNS = 20_000
REFINE_MAX_RETURNS = 50_000


@dataclass
class Track:
    """One drone's poses, time-sorted, times as int64 ns on the log's clock."""

    t_ns: np.ndarray
    e: np.ndarray
    n: np.ndarray
    u: np.ndarray
    yaw: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    pitch_roll_logged: bool
    # np.unwrap of the whole track's yaw (radians): a slice of a track (`pose_slice`) carries
    # the whole track's values, so that its yaw interpolates to the same bits.
    yaw_unwrapped: np.ndarray | None = None

    @classmethod
    def from_poses(cls, poses: pl.DataFrame) -> Track:
        poses = poses.sort("t_utc_ns")
        pr_logged = poses.height > 0 and poses["pitch_deg"].null_count() < poses.height
        f = {
            c: poses[c].fill_null(0.0).to_numpy().astype(np.float64)
            for c in ("e", "n", "u", "yaw_deg", "pitch_deg", "roll_deg")
        }
        return cls(
            poses["t_utc_ns"].to_numpy().astype(np.int64),
            f["e"],
            f["n"],
            f["u"],
            f["yaw_deg"],
            f["pitch_deg"],
            f["roll_deg"],
            bool(pr_logged),
        )

    def __len__(self) -> int:
        return len(self.t_ns)


def bracket(t_query_ns: np.ndarray, t_track_ns: np.ndarray, max_gap_ns: int):
    """Per query: valid mask and why not (outside the span / inside a gap > max_gap)."""
    m = len(t_track_ns)
    if m == 0:
        return (
            np.zeros(len(t_query_ns), bool),
            np.ones(len(t_query_ns), bool),
            np.zeros(len(t_query_ns), bool),
        )
    inside = (t_query_ns >= t_track_ns[0]) & (t_query_ns <= t_track_ns[-1])
    if m == 1:
        valid = t_query_ns == t_track_ns[0]
        return valid, ~inside, np.zeros(len(t_query_ns), bool)
    i1 = np.clip(np.searchsorted(t_track_ns, t_query_ns, side="right"), 1, m - 1)
    i0 = i1 - 1
    on_sample = (t_query_ns == t_track_ns[i0]) | (t_query_ns == t_track_ns[i1])
    short = (t_track_ns[i1] - t_track_ns[i0]) <= max_gap_ns
    valid = inside & (short | on_sample)
    return valid, ~inside, inside & ~valid


def _interp(tq_s: np.ndarray, tt_s: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.interp(tq_s, tt_s, v)


def interp_position(
    track: Track,
    t_query_ns: np.ndarray,
    offset_ns: int,
    max_gap_ns: int,
    t_ref_ns: int,
    weights: np.ndarray | None = None,
):
    """(e, n, u) of the track at UTC instants t_query_ns (log clock + offset_ns); NaN if invalid.

    The why-not counts weigh each query by ``weights`` (returns per frame) when given.
    """
    tt = track.t_ns + offset_ns
    valid, outside, gap = bracket(t_query_ns, tt, max_gap_ns)
    out = []
    if len(track):
        tq_s = (t_query_ns - t_ref_ns) / 1e9
        tt_s = (tt - t_ref_ns) / 1e9
        for v in (track.e, track.n, track.u):
            a = _interp(tq_s, tt_s, v)
            a[~valid] = np.nan
            out.append(a)
    else:
        out = [np.full(len(t_query_ns), np.nan) for _ in range(3)]
    w = np.ones(len(t_query_ns), np.int64) if weights is None else weights
    return out, valid, {"outside_span": int(w[outside].sum()), "gap": int(w[gap].sum())}


def host_pose(
    track: Track,
    t_query_ns: np.ndarray,
    offset_ns: int,
    max_gap_ns: int,
    t_ref_ns: int,
    weights: np.ndarray | None = None,
):
    (e, n, u), valid, why = interp_position(
        track, t_query_ns, offset_ns, max_gap_ns, t_ref_ns, weights
    )
    if len(track):
        tq_s = (t_query_ns - t_ref_ns) / 1e9
        tt_s = (track.t_ns + offset_ns - t_ref_ns) / 1e9
        if track.yaw_unwrapped is None:
            yaw = geo.interp_angle_deg(tq_s, tt_s, track.yaw)
        else:  # the same as interp_angle_deg on the whole track
            yaw = geo.wrap_deg(np.degrees(np.interp(tq_s, tt_s, track.yaw_unwrapped)))
        pitch = _interp(tq_s, tt_s, track.pitch)
        roll = _interp(tq_s, tt_s, track.roll)
    else:
        yaw, pitch, roll = (np.zeros(len(t_query_ns)) for _ in range(3))
    for a in (yaw, pitch, roll):
        a[~valid] = np.nan
    return (
        {
            "host_e": e,
            "host_n": n,
            "host_u": u,
            "host_yaw_deg": yaw,
            "host_pitch_deg": pitch,
            "host_roll_deg": roll,
        },
        valid,
        why,
    )


def frames_of(stamp_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Distinct stamps (frames), each return's frame index, returns per frame (any stamp order)."""
    if len(stamp_ns) and np.all(stamp_ns[1:] >= stamp_ns[:-1]):
        change = np.concatenate([[True], stamp_ns[1:] != stamp_ns[:-1]])
        idx = np.cumsum(change) - 1
        frames = stamp_ns[change]
    else:
        frames, idx = np.unique(stamp_ns, return_inverse=True)
    return frames, idx, np.bincount(idx, minlength=len(frames)).astype(np.int64)


def returns_enu(points: pl.DataFrame, host: dict, mount, frame_idx: np.ndarray | None = None):
    """Returns' ENU positions; ``host`` per return, or per frame with ``frame_idx`` per return.

    Per frame, one rotation (geo.radar_to_enu_matrix) is built and gathered to the returns:
    every return of a frame shares its instant, so this does the trigonometry once a frame.
    """
    x = points["x"].to_numpy().astype(np.float64)
    y = points["y"].to_numpy().astype(np.float64)
    z = points["z"].to_numpy().astype(np.float64)
    if frame_idx is None:
        return geo.radar_to_enu(
            x,
            y,
            z,
            host["host_e"],
            host["host_n"],
            host["host_u"],
            np.nan_to_num(host["host_yaw_deg"]),
            np.nan_to_num(host["host_pitch_deg"]),
            np.nan_to_num(host["host_roll_deg"]),
            mount=mount,
        )
    rot = geo.radar_to_enu_matrix(
        np.nan_to_num(host["host_yaw_deg"]),
        np.nan_to_num(host["host_pitch_deg"]),
        np.nan_to_num(host["host_roll_deg"]),
        mount,
    )
    out = []
    for i, origin in enumerate((host["host_e"], host["host_n"], host["host_u"])):
        r0, r1, r2 = (np.ascontiguousarray(rot[:, i, j]) for j in range(3))
        out.append(r0[frame_idx] * x + r1[frame_idx] * y + r2[frame_idx] * z + origin[frame_idx])
    return tuple(out)


def _soft_count(
    tau_s: float, t_s, e, n, u, g2, tt_s, track: Track, max_gap_s: float
) -> tuple[float, int]:
    """Soft count of returns inside the gate when the target log runs tau_s late (UTC = log+tau)."""
    q = t_s - tau_s
    m = len(tt_s)
    i1 = np.clip(np.searchsorted(tt_s, q, side="right"), 1, m - 1)
    i0 = i1 - 1
    ok = (q >= tt_s[0]) & (q <= tt_s[-1]) & ((tt_s[i1] - tt_s[i0]) <= max_gap_s)
    d2 = (
        (np.interp(q, tt_s, track.e) - e) ** 2
        + (np.interp(q, tt_s, track.n) - n) ** 2
        + (np.interp(q, tt_s, track.u) - u) ** 2
    )
    w = np.where(ok, np.maximum(0.0, 1.0 - d2 / g2), 0.0)
    return float(w.sum()), int((ok & (d2 <= g2)).sum())


def _near_track(t_s, e, n, u, g, tt_s, track: Track, centre_s: float, search_s: float):
    """The returns that can fall in the gate at some offset of the search window, and the
    track's top speed: within any offset of the window the target stays within
    v_max * (search_s + step) of where it is at the centre offset (clamped at the log ends)."""
    dt = np.diff(tt_s)
    seg = np.sqrt(np.diff(track.e) ** 2 + np.diff(track.n) ** 2 + np.diff(track.u) ** 2)
    v_max = float(np.max(seg / np.maximum(dt, 1e-6))) if len(dt) else 0.0
    q = t_s - centre_s
    d0 = np.sqrt(
        (np.interp(q, tt_s, track.e) - e) ** 2
        + (np.interp(q, tt_s, track.n) - n) ** 2
        + (np.interp(q, tt_s, track.u) - u) ** 2
    )
    return d0 <= g + v_max * (search_s + COARSE_STEP_S), v_max


def _scores_on(grid: np.ndarray, args: tuple) -> np.ndarray:
    return np.array([_soft_count(float(tau), *args)[0] for tau in grid])


def _coarse_peak(args: tuple, centre_s: float, search_s: float) -> tuple[float, float, float]:
    """The best offset on the 20 ms grid, the width of its peak (s) and its contrast.

    The width is the contiguous stretch around the best offset scoring >= 90 % of it: a
    hovering or slow target gives a plateau as wide as the search, no information."""
    coarse = centre_s + np.arange(-search_s, search_s + COARSE_STEP_S / 2, COARSE_STEP_S)
    sc = _scores_on(coarse, args)
    k = int(np.argmax(sc))
    high = sc >= 0.9 * sc[k]
    lo_k = k - int(np.argmin(high[k::-1])) + 1 if not high[: k + 1].all() else 0
    hi_k = k + int(np.argmin(high[k:])) if not high[k:].all() else len(sc)
    width = (hi_k - lo_k) * COARSE_STEP_S
    contrast = float((sc[k] - sc.min()) / sc[k]) if sc[k] > 0 else 0.0
    return float(coarse[k]), width, contrast


def _refine(best: float, args: tuple, centre_s: float, search_s: float) -> float:
    """+-2 coarse steps at 4 ms, then +-4 ms at 0.5 ms, within the search window."""
    for half, step in ((2 * COARSE_STEP_S, 0.004), (0.004, 0.0005)):
        lo = max(centre_s - search_s, best - half)
        hi = min(centre_s + search_s, best + half)
        grid = np.arange(lo, hi + step / 2, step)
        best = float(grid[int(np.argmax(_scores_on(grid, args)))])
    return best


def estimate_offset(
    t_ns: np.ndarray,
    e: np.ndarray,
    n: np.ndarray,
    u: np.ndarray,
    range_m: np.ndarray,
    track: Track,
    dims_lwh_m: tuple[float, float, float],
    gate_p: GateParams,
    centre_s: float,
    search_s: float,
    max_gap_s: float,
) -> dict:
    """The target clock offset (s; UTC = log time + offset) best explaining the returns.

    Inputs are the returns with a valid host pose: UTC times (ns), ENU positions, ranges.
    Returns a dict with ``offset_s`` (None when unobservable) and diagnostics.
    """
    out = {"centre_s": centre_s, "search_s": search_s, "offset_s": None}
    if len(track) < 2 or len(t_ns) == 0:
        out["reason"] = "no track or no returns"
        return out
    t_ref = int(track.t_ns[0])
    t_s = (t_ns - t_ref) / 1e9
    tt_s = (track.t_ns - t_ref) / 1e9
    g = gate_radius_m(
        range_m,
        dims_lwh_m,
        gate_p.range_accuracy_m,
        gate_p.azimuth_accuracy_deg,
        gate_p.elevation_accuracy_deg,
        gate_p.epsilon_m,
    )
    near, v_max = _near_track(t_s, e, n, u, g, tt_s, track, centre_s, search_s)
    out["candidate_returns"] = int(near.sum())
    out["track_speed_max_mps"] = v_max
    if not near.any():
        out["reason"] = "no returns near the target track"
        return out
    args = (t_s[near], e[near], n[near], u[near], g[near] ** 2, tt_s, track, max_gap_s)

    # Regular subsamples: the coarse scan only has to find the peak, and the refinement's
    # statistical error with 5e4 returns is far below a millisecond.
    def subsample(limit: int) -> tuple:
        stride = max(1, int(near.sum()) // limit)
        return tuple(a[::stride] for a in args[:5]) + args[5:]

    best, width, contrast = _coarse_peak(subsample(COARSE_MAX_RETURNS), centre_s, search_s)
    out["peak_width_s"] = round(width, 4)
    out["coarse_contrast"] = contrast
    best = _refine(best, subsample(REFINE_MAX_RETURNS), centre_s, search_s)
    score, in_gate = _soft_count(best, *args)
    score_centre, in_gate_centre = _soft_count(centre_s, *args)
    out.update(
        soft_count=score,
        returns_in_gate=in_gate,
        soft_count_at_centre=score_centre,
        returns_in_gate_at_centre=in_gate_centre,
    )
    if in_gate < MIN_GATE_RETURNS:
        out["reason"] = f"fewer than {MIN_GATE_RETURNS} returns in the gate: offset not observable"
        return out
    if width >= search_s or out["coarse_contrast"] < 0.2:
        out["reason"] = (
            f"score peak {width:.2f} s wide (contrast {out['coarse_contrast']:.2f}): the target "
            "moves too little near the radar; offset not observable"
        )
        return out
    at_edge = abs(abs(best - centre_s) - search_s) < COARSE_STEP_S / 100
    out["offset_s"] = round(best, 4)
    out["at_search_edge"] = bool(at_edge)
    return out


class _HostPass(NamedTuple):
    """One recording after the first pass: its points, frame times and host pose, and each
    return's frame and ENU position (kept in memory for the offset search)."""

    pts: pl.DataFrame
    t_frame: np.ndarray  # UTC, per frame
    fidx: np.ndarray  # each return's frame
    per_frame: np.ndarray  # returns per frame
    hp_f: dict[str, np.ndarray]  # host pose per frame
    valid: np.ndarray  # per return: a host pose
    enu: tuple[np.ndarray, np.ndarray, np.ndarray]


# The sync table's columns, in order; each target's <drone>_e/_n/_u follow.
SYNC_COLUMNS = (
    "recording",
    "stamp_ns",
    "point",
    "t_utc_ns",
    "host_e",
    "host_n",
    "host_u",
    "host_yaw_deg",
    "host_pitch_deg",
    "host_roll_deg",
    "e",
    "n",
    "u",
    "range_m",
    "doppler",
)


def _host_pass(
    pts: pl.DataFrame,
    host: Track,
    radar_off_ns: int,
    host_off_ns: int,
    max_gap_ns: int,
    t_ref: int,
    mount,
) -> tuple[_HostPass, dict]:
    """A recording's host pose and return positions, and its report entry so far."""
    # Every return of a frame shares its instant: interpolate once per frame, then gather.
    frames, fidx, per_frame = frames_of(pts["stamp_ns"].to_numpy())
    t_frame = frames + radar_off_ns
    hp_f, valid_f, why = host_pose(host, t_frame, host_off_ns, max_gap_ns, t_ref, per_frame)
    e, n, u = returns_enu(pts, hp_f, mount, fidx)
    valid = valid_f[fidx]
    entry = {
        "returns": pts.height,
        "with_host_pose": int(valid.sum()),
        "host_coverage": round(float(valid.mean()), 6) if pts.height else 0.0,
        "without_host_pose": why,
        "targets": {},
    }
    return _HostPass(pts, t_frame, fidx, per_frame, hp_f, valid, (e, n, u)), entry


def _target_offsets(
    campaign: Campaign,
    tracks: dict[str, Track],
    per_rec: dict[str, _HostPass],
    p: SyncParams,
    gate_p: GateParams,
    offsets: dict[str, dict] | None,
) -> tuple[dict[str, dict], dict[str, int]]:
    """Each target's offset report and the offset applied (ns): given, configured, or
    estimated over all recordings."""
    report, applied = {}, {}
    for drone, spec in campaign.targets.items():
        if offsets is not None:
            report[drone] = offsets[drone]
            applied[drone] = int(round(offsets[drone]["applied_s"] * NS))
            continue
        info: dict = {"configured_s": spec.clock_offset_s, "estimate_enabled": p.estimate_offset}
        offset_s = spec.clock_offset_s
        if p.estimate_offset:
            sel = [
                (
                    r.t_frame[r.fidx][r.valid],
                    r.enu[0][r.valid],
                    r.enu[1][r.valid],
                    r.enu[2][r.valid],
                    r.pts["range_m"].to_numpy()[r.valid],
                )
                for r in per_rec.values()
            ]
            cat = [np.concatenate([s[i] for s in sel]) for i in range(5)]
            est = estimate_offset(
                *cat,
                track=tracks[drone],
                dims_lwh_m=(spec.dims_m.l, spec.dims_m.w, spec.dims_m.h),
                gate_p=gate_p,
                centre_s=spec.clock_offset_s,
                search_s=p.offset_search_s,
                max_gap_s=p.max_gap_s,
            )
            info["estimate"] = est
            if est["offset_s"] is not None:
                offset_s = est["offset_s"]
        info["applied_s"] = offset_s
        applied[drone] = int(round(offset_s * NS))
        report[drone] = info
    return report, applied


def _sync_table(
    r: _HostPass,
    tracks: dict[str, Track],
    targets: list[str],
    applied: dict[str, int],
    max_gap_ns: int,
    t_ref: int,
) -> tuple[pl.DataFrame, dict[str, dict]]:
    """A recording's sync table, in ingest row order, and its per-target report."""
    pts, fidx, per_frame = r.pts, r.fidx, r.per_frame
    cols = {"t_utc_ns": r.t_frame[fidx]}
    cols.update({k: v[fidx] for k, v in r.hp_f.items()})
    e, n, u = r.enu
    cols.update(e=e, n=n, u=u)
    for name in ("e", "n", "u"):
        cols[name] = np.where(r.valid, cols[name], np.nan)
    report = {}
    for drone in targets:
        (te, tn, tu), tvalid, why = interp_position(
            tracks[drone], r.t_frame, applied[drone], max_gap_ns, t_ref, per_frame
        )
        cols.update({f"{drone}_e": te[fidx], f"{drone}_n": tn[fidx], f"{drone}_u": tu[fidx]})
        n_with = int(per_frame[tvalid].sum())
        report[drone] = {
            "with_pose": n_with,
            "without_pose": why,
            "coverage": round(n_with / pts.height, 6) if pts.height else 0.0,
        }
    df = (
        pts.select("recording", "stamp_ns", "point")
        .with_columns(
            [
                pl.Series(k, v, nan_to_null=True) if v.dtype.kind == "f" else pl.Series(k, v)
                for k, v in cols.items()
            ]
        )
        .with_columns(pts["range_m"], pts["doppler"])
    )
    order = [*SYNC_COLUMNS, *(f"{d}_{c}" for d in targets for c in ("e", "n", "u"))]
    return df.select(order), report


def synchronise(
    campaign: Campaign,
    tracks: dict[str, Track],
    recordings: dict[str, pl.DataFrame],
    p: SyncParams,
    gate_p: GateParams,
    emit: Callable[[str, pl.DataFrame], None],
    offsets: dict[str, dict] | None = None,
    t_ref_ns: int | None = None,
) -> dict:
    """Synchronise every recording (ingested points, POINT_INPUT_COLUMNS) with the drones' tracks.

    Calls emit(recording, table) once per recording, in name order, with its sync table;
    returns the report. ``offsets`` (the report's ``offsets``, from a campaign-wide
    `sync_offsets` run) replaces the estimation: each recording's sync stage syncs one
    recording with the offsets estimated over the whole campaign, on `pose_slice` tracks
    whose ``t_ref_ns`` (the whole host track's first instant) is given.
    """
    host, targets = campaign.host, campaign.targets
    max_gap_ns = int(round(p.max_gap_s * NS))
    radar_off_ns = int(round(campaign.radar.clock_offset_s * NS))
    host_off_ns = int(round(campaign.drones[host].clock_offset_s * NS))
    t_ref = int(tracks[host].t_ns[0]) if len(tracks[host]) else 0
    if t_ref_ns is not None:
        t_ref = t_ref_ns

    report: dict = {
        "recordings": {},
        "offsets": {},
        "host": host,
        "host_pitch_roll_logged": tracks[host].pitch_roll_logged,
        "max_gap_s": p.max_gap_s,
        "radar_clock_offset_s": campaign.radar.clock_offset_s,
    }
    # Pass 1: host pose and return ENU per recording.
    per_rec = {}
    for name in progress(sorted(recordings), desc="sync host", unit="rec"):
        per_rec[name], report["recordings"][name] = _host_pass(
            recordings[name],
            tracks[host],
            radar_off_ns,
            host_off_ns,
            max_gap_ns,
            t_ref,
            campaign.radar.mount.ypr,
        )
    report["offsets"], applied = _target_offsets(campaign, tracks, per_rec, p, gate_p, offsets)
    # Pass 2: target positions and the output tables.
    for rec, r in progress(per_rec.items(), desc="sync targets", unit="rec"):
        table, report["recordings"][rec]["targets"] = _sync_table(
            r, tracks, list(targets), applied, max_gap_ns, t_ref
        )
        emit(rec, table)

    report["totals"] = sync_totals(report["recordings"], list(targets))
    return report


def sync_totals(recordings: dict[str, dict], targets: list[str]) -> dict:
    """The report's totals from its per-recording entries."""
    recs = recordings.values()
    return {
        "returns": sum(r["returns"] for r in recs),
        "with_host_pose": sum(r["with_host_pose"] for r in recs),
        "without_host_pose": sum(r["returns"] - r["with_host_pose"] for r in recs),
        "targets": {
            d: {
                "with_pose": sum(r["targets"][d]["with_pose"] for r in recs),
                "without_pose": sum(r["returns"] - r["targets"][d]["with_pose"] for r in recs),
            }
            for d in targets
        },
    }


def configured_offsets(campaign: Campaign, p: SyncParams) -> dict[str, dict]:
    """The report's ``offsets`` without estimation (each target's configured offset)."""
    return {
        drone: {
            "configured_s": spec.clock_offset_s,
            "estimate_enabled": p.estimate_offset,
            "applied_s": spec.clock_offset_s,
        }
        for drone, spec in campaign.targets.items()
    }


SLICE_COLUMNS = ("drone", "t_ns", "e", "n", "u", "yaw", "pitch", "roll", "yaw_unwrapped")


def slice_bounds(t_ns: np.ndarray, q_min: int, q_max: int) -> tuple[int, int]:
    """Rows [a, b) of a time-sorted track that bracket every instant in [q_min, q_max]: the
    last row at or before q_min to the first at or after q_max (clipped to the track). The
    interpolation (`bracket`, np.interp) of any instant in the span is then the same on the
    slice as on the whole track, to the bit; so is the reason an instant has no pose."""
    m = len(t_ns)
    if m == 0:
        return 0, 0
    a = int(np.clip(np.searchsorted(t_ns, q_min, side="right") - 1, 0, m - 1))
    b = int(np.clip(np.searchsorted(t_ns, q_max, side="left"), 0, m - 1)) + 1
    return a, max(b, a + 1)


class PoseSlicer:
    """Each recording's slice of the host's and the targets' poses (`pose_slice`), for many
    recordings: what depends only on the whole tracks (the offset times, the unwrapped yaw)
    is computed once, so a slice costs two binary searches and its own rows, not a pass over
    every track (sync_offsets slices every recording of the campaign)."""

    def __init__(self, campaign: Campaign, tracks: dict[str, Track], offsets: dict[str, dict]):
        self.radar_off = int(round(campaign.radar.clock_offset_s * NS))
        host = campaign.host
        off = {host: int(round(campaign.drones[host].clock_offset_s * NS))}
        off.update({d: int(round(o["applied_s"] * NS)) for d, o in offsets.items()})
        self.t_ref = int(tracks[host].t_ns[0]) if len(tracks[host]) else 0
        self.drones = [host, *campaign.targets]
        self.tracks = tracks
        self.t_utc = {d: tracks[d].t_ns + off[d] for d in self.drones}
        self.unwrapped = {
            d: np.unwrap(np.radians(tracks[d].yaw)) if len(tracks[d]) else tracks[d].yaw
            for d in self.drones
        }

    def __call__(self, stamp_first_ns: int | None, stamp_last_ns: int | None) -> pl.DataFrame:
        frames = []
        for drone in self.drones:
            tr = self.tracks[drone]
            if stamp_first_ns is None or not len(tr):
                a, b = 0, 0
            else:
                a, b = slice_bounds(
                    self.t_utc[drone],
                    stamp_first_ns + self.radar_off,
                    stamp_last_ns + self.radar_off,
                )
            cols = {
                "t_ns": tr.t_ns[a:b],
                "e": tr.e[a:b],
                "n": tr.n[a:b],
                "u": tr.u[a:b],
                "yaw": tr.yaw[a:b],
                "pitch": tr.pitch[a:b],
                "roll": tr.roll[a:b],
                "yaw_unwrapped": self.unwrapped[drone][a:b],
            }
            frames.append(
                pl.DataFrame(cols).with_columns(drone=pl.lit(drone), t_ref_ns=pl.lit(self.t_ref))
            )
        return pl.concat(frames).select(*SLICE_COLUMNS, "t_ref_ns")


def pose_slice(
    campaign: Campaign,
    tracks: dict[str, Track],
    offsets: dict[str, dict],
    stamp_first_ns: int | None,
    stamp_last_ns: int | None,
) -> pl.DataFrame:
    """The host's and the targets' poses that one recording's sync reads (its frames' span,
    each drone's offset applied): a new flight log elsewhere in time leaves it unchanged.
    Carries the whole track's unwrapped yaw and the host track's first instant (t_ref_ns)."""
    return PoseSlicer(campaign, tracks, offsets)(stamp_first_ns, stamp_last_ns)


def tracks_from_slice(table: pl.DataFrame, drones: list[str]) -> tuple[dict[str, Track], int]:
    """`pose_slice`'s table -> each drone's Track (with its unwrapped yaw) and t_ref_ns."""
    tracks = {}
    for d in drones:
        part = table.filter(pl.col("drone") == d)
        f = {c: part[c].to_numpy().astype(np.float64) for c in SLICE_COLUMNS[2:]}
        tracks[d] = Track(
            part["t_ns"].to_numpy().astype(np.int64),
            f["e"],
            f["n"],
            f["u"],
            f["yaw"],
            f["pitch"],
            f["roll"],
            False,  # the campaign's value is in sync_offsets' header
            f["yaw_unwrapped"],
        )
    t_ref = int(table["t_ref_ns"][0]) if table.height else 0
    return tracks, t_ref
