"""Tracks and detections scored as objects against the truth.

Truth objects per window: in a simulated campaign, the returns of each simulated object
(`truth/<rec>.parquet`'s `object` column) of a hazard class, their ENU centroid (the
object's position as the radar sees it, `truth_objects`); in a real one, each cooperative
target whose GPS gate labelled returns there, at its logged position
(tracking.inputs.gps_truth_objects). A track or detection matches an object within
`match_m` (Euclidean, ENU).

- detection precision / recall per class: per window, the detections whose most probable
  class is c against the objects of class c, matched one to one (linear_sum_assignment);
- CLEAR MOT (MOTA, MOTP in metres), IDF1, identity switches and fragmentations per class:
  motmetrics (py-motmetrics, Heindl) on the confirmed tracks of class c against the objects
  of class c, one frame per window, distances in metres;
- false tracks: confirmed tracks within `match_m` of some hazard object (of any class) in
  fewer than half of their windows, per hour of flight (the recordings' durations);
- first-confirmation range: per object, the host-object range at the first window where a
  confirmed track of its class matches it; beside it the detection recall inside the range
  to which the paper's Fig. 4 saw the class (PAPER_DETECTION_RANGE_M);
- CPA error: per object, the true closest approach (the minimum host-object distance over
  its windows, when that minimum is not at its last window: a genuine approach), and at every
  window between `cpa_min_lead_s` and `cpa_max_lead_s` before it where a confirmed track of
  the object's class matches it, |predicted cpa_m - true CPA|; the median per class.
  A straight-line prediction cannot foresee a turn made after it, so beside it the CPA
  estimate error: |cpa_m - the closest approach of the truth's own motion at that window|
  (its velocity fitted over TRUTH_VELOCITY_HALF_S either side, relative to the host's), which
  measures the tracker alone; their difference is the target's manoeuvre.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
import polars as pl
from scipy.optimize import linear_sum_assignment

from pipeline.core.base.schema import CLASS_IDS, CLASS_NAMES
from pipeline.core.tracking.cpa import closest_approach
from pipeline.core.tracking.detections import Detections, hazard_class
from pipeline.core.tracking.recording import HostTrack

MOT_METRICS = ["mota", "motp", "idf1", "num_switches", "num_fragmentations"]

# The farthest the paper's detection-coverage flights (its Fig. 4) saw each target: the M300
# "up to almost 90 m", the Mini "below 40 m". The airplane was not characterised there.
PAPER_DETECTION_RANGE_M = {"m300": 90.0, "mini": 40.0}

# The truth's velocity at a window: a least-squares fit of its positions this many seconds
# either side (a return centroid jitters by about a metre from one 200 ms window to the next).
TRUTH_VELOCITY_HALF_S = 1.0


def truth_objects(
    window: np.ndarray,
    stamp_ns: np.ndarray,
    enu: np.ndarray,
    obj: np.ndarray,
    truth_label: np.ndarray,
    hazard_classes: list[str] | tuple[str, ...],
) -> pl.DataFrame:
    """One row per (window, object) of a hazard class: `window`, `object`, `class` (the
    most frequent truth label of its returns there), `e n u` centroid, `t_ns`, `returns`."""
    df = pl.DataFrame(
        {
            "window": np.asarray(window, dtype=np.int64),
            "t_ns": np.asarray(stamp_ns, dtype=np.int64),
            "e": enu[:, 0],
            "n": enu[:, 1],
            "u": enu[:, 2],
            "object": np.asarray(obj).astype(str),
            "class": np.array(CLASS_NAMES)[np.asarray(truth_label, dtype=np.int64)],
        }
    ).filter(pl.col("class").is_in(list(hazard_classes)))
    return objects_per_window(df)


def objects_per_window(returns: pl.DataFrame) -> pl.DataFrame:
    """Returns of known objects (`window`, `t_ns`, `object`, `class`, `e n u`) as one row per
    (window, object): the most frequent class, the ENU centroid, the mean time, the number of
    returns; sorted by window and object."""
    return (
        returns.group_by("window", "object")
        .agg(
            pl.col("class").mode().first(),
            pl.col("e", "n", "u").mean(),
            pl.col("t_ns").mean().round().cast(pl.Int64),
            pl.len().alias("returns"),
        )
        .sort("window", "object")
    )


def _dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)


def _match(d: np.ndarray, gate: float) -> tuple[np.ndarray, np.ndarray]:
    if d.size == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    cost = np.where(d <= gate, d, 1e9)
    r, c = linear_sum_assignment(cost)
    ok = cost[r, c] < 1e9
    return r[ok], c[ok]


class _Rows(NamedTuple):
    """Truth objects or track rows of a recording: window, ENU position, class id, and the
    object name or track id."""

    window: np.ndarray
    pos: np.ndarray
    cls: np.ndarray
    id: np.ndarray


@dataclass
class ObjectEvaluation:
    """Accumulates recordings (`add`), then `summary()` (the metrics.json block) and
    `tables()`; motmetrics keeps one accumulator per class over all recordings.

    `hazard_classes`: the tracker's (a detection's class is its most probable of these);
    `scored_classes`: those the truth covers, all of them unless given (a real campaign's
    cooperative targets may log only some). Tracks and detections of an unscored class are
    left out: they count neither as hits nor as false tracks."""

    hazard_classes: list[str]
    match_m: float
    cpa_min_lead_s: float
    cpa_max_lead_s: float
    max_gap_s: float = 2.0  # windows further apart start a new sequence (object ids anew)
    scored_classes: list[str] | None = None
    det_counts: dict = field(default_factory=dict)
    accs: dict = field(default_factory=dict)
    first: list = field(default_factory=list)
    cpa_rows: list = field(default_factory=list)
    tracks_confirmed: int = 0
    false_tracks: int = 0
    duration_s: float = 0.0
    frame_offset: int = 0  # frames and track ids of later recordings follow earlier ones
    track_offset: int = 0
    object_ids: dict = field(default_factory=dict)  # (recording, object) -> int (motmetrics)
    range_rows: list = field(default_factory=list)  # (class id, range, detected) per window

    def __post_init__(self):
        import motmetrics as mm

        self._mm = mm
        if self.scored_classes is None:
            self.scored_classes = list(self.hazard_classes)
        unknown = set(self.scored_classes) - set(self.hazard_classes)
        if unknown:
            raise ValueError(f"scored classes {sorted(unknown)} are not hazard classes")
        for c in self.scored_classes:
            self.det_counts[c] = {"tp": 0, "detections": 0, "objects": 0}
            self.accs[c] = mm.MOTAccumulator(auto_id=False)

    def _object_id(self, recording: str, obj: str) -> int:
        return self.object_ids.setdefault((recording, str(obj)), len(self.object_ids))

    def add(
        self,
        recording: str,
        tracks: pl.DataFrame,
        det: Detections,
        truth: pl.DataFrame,
        host: HostTrack,
    ) -> None:
        self.duration_s += float(host.t_ns[-1] - host.t_ns[0]) / 1e9 if host.t_ns.size else 0.0
        dl = hazard_class(det.proba, self.hazard_classes)[0]
        if len(self.scored_classes) < len(self.hazard_classes):
            keep = np.isin(dl, [CLASS_IDS[c] for c in self.scored_classes])
            det, dl = det.take(np.flatnonzero(keep)), dl[keep]
            tracks = tracks.filter(pl.col("class").is_in(self.scored_classes))
        hpos = {int(w): host.position[i] for i, w in enumerate(host.window)}
        htime = {int(w): int(host.t_ns[i]) for i, w in enumerate(host.window)}
        truth = self._objects_per_sequence(truth, host)
        obj = _Rows(
            truth["window"].to_numpy(),
            truth.select("e", "n", "u").to_numpy(),
            truth["class_id"].to_numpy(),
            truth["object"].to_numpy(),
        )
        trk = _Rows(
            tracks["window"].to_numpy(),
            tracks.select("e", "n", "u").to_numpy(),
            (
                tracks["class"].replace_strict(CLASS_IDS, return_dtype=pl.Int64).to_numpy()
                if tracks.height
                else np.zeros(0, np.int64)
            ),
            tracks["track_id"].to_numpy(),
        )
        near_any = np.zeros(tracks.height, dtype=bool)  # a track row near some hazard object
        matched_track = {}  # (object, window) -> track row matched (same class)
        for w in host.window:
            self._score_window(recording, int(w), obj, trk, det, dl, hpos, near_any, matched_track)
        self.frame_offset += int(host.window.max()) + 1 if host.window.size else 0
        self.track_offset += int(trk.id.max()) + 1 if trk.id.size else 0
        # false tracks
        if tracks.height:
            per = (
                pl.DataFrame({"id": trk.id, "near": near_any})
                .group_by("id")
                .agg(pl.col("near").mean())
            )
            self.tracks_confirmed += per.height
            self.false_tracks += int((per["near"] < 0.5).sum())
        hvel = {int(w): host.velocity[i] for i, w in enumerate(host.window)}
        kcpa = tracks["cpa_m"].to_numpy()
        self._score_objects(recording, obj, matched_track, hpos, hvel, htime, kcpa)

    def _objects_per_sequence(self, truth: pl.DataFrame, host: HostTrack) -> pl.DataFrame:
        """The truth with its class id, each object named per sequence (`object@k`).

        Sequences: stretches of windows without a gap > max_gap_s (validation blocks); an
        object is scored per sequence, so a new track id after a gap is no identity switch."""
        gap = np.diff(host.t_ns) > self.max_gap_s * 1e9
        seq_of = dict(zip(host.window.tolist(), np.r_[0, np.cumsum(gap)].tolist()))
        return truth.with_columns(
            pl.col("class").replace_strict(CLASS_IDS, return_dtype=pl.Int64).alias("class_id"),
            (
                pl.col("object")
                + "@"
                + pl.col("window").replace_strict(seq_of, return_dtype=pl.Int64).cast(pl.String)
            ).alias("object"),
        )

    def _score_window(
        self,
        recording: str,
        w: int,
        obj: _Rows,
        trk: _Rows,
        det: Detections,
        dl: np.ndarray,
        hpos: dict,
        near_any: np.ndarray,
        matched_track: dict,
    ) -> None:
        """One window, per hazard class: the detections and the tracks matched to the objects
        (detection counts, detected ranges, the MOT accumulators); marks the track rows near
        an object and records each object's matched track row."""
        ti = np.flatnonzero(obj.window == w)
        ki = np.flatnonzero(trk.window == w)
        di = np.flatnonzero(det.window == w)
        if ki.size and ti.size:
            near_any[ki] = (_dist(trk.pos[ki], obj.pos[ti]) <= self.match_m).any(axis=1)
        frame = self.frame_offset + w
        for c in self.scored_classes:
            cid = CLASS_IDS[c]
            tic = ti[obj.cls[ti] == cid]
            kic = ki[trk.cls[ki] == cid]
            dic = di[dl[di] == cid]
            cnt = self.det_counts[c]
            cnt["objects"] += tic.size
            cnt["detections"] += dic.size
            r, _ = _match(_dist(obj.pos[tic], det.position[dic]), self.match_m)
            cnt["tp"] += r.size
            if tic.size:
                found = np.zeros(tic.size, dtype=bool)
                found[r] = True
                rng_o = np.linalg.norm(obj.pos[tic] - hpos[w], axis=1)
                self.range_rows.append((np.full(tic.size, cid), rng_o, found))
            d = _dist(obj.pos[tic], trk.pos[kic])
            r, cc = _match(d, self.match_m)
            for a, b in zip(r, cc):
                matched_track[(obj.id[tic[a]], w)] = kic[b]
            dm = np.where(d <= self.match_m, d, np.nan)
            self.accs[c].update(
                [self._object_id(recording, o) for o in obj.id[tic]],
                (self.track_offset + trk.id[kic]).tolist(),
                dm,
                frameid=frame,
            )

    def _score_objects(
        self,
        recording: str,
        obj: _Rows,
        matched_track: dict,
        hpos: dict,
        hvel: dict,
        htime: dict,
        kcpa: np.ndarray,
    ) -> None:
        """Per object: its first-confirmation range, and the CPA errors of its matched tracks
        between cpa_min_lead_s and cpa_max_lead_s before its closest approach."""
        for o in np.unique(obj.id):
            rows = np.flatnonzero(obj.id == o)
            cls = CLASS_NAMES[int(np.bincount(obj.cls[rows]).argmax())]
            ws = obj.window[rows]
            hp = np.stack([hpos[int(w)] for w in ws])
            rng = np.linalg.norm(obj.pos[rows] - hp, axis=1)
            hit = [k for k, w in enumerate(ws) if (o, int(w)) in matched_track]
            self.first.append(
                {
                    "recording": recording,
                    "object": str(o),
                    "class": cls,
                    "windows": int(ws.size),
                    "max_range_m": float(rng.max()),
                    "first_confirmed_range_m": float(rng[hit[0]]) if hit else None,
                }
            )
            k_star = int(rng.argmin())
            if k_star == ws.size - 1 or not hit:
                continue
            t_ns = np.array([htime[int(w)] for w in ws], dtype=np.int64)
            lead, t_s = (t_ns[k_star] - t_ns) / 1e9, (t_ns - t_ns[0]) / 1e9
            scored = [k for k in hit if self.cpa_min_lead_s <= lead[k] <= self.cpa_max_lead_s]
            if not scored:
                continue
            vel = _fitted_velocity(t_s, obj.pos[rows], np.array(scored))
            hv = np.stack([hvel[int(ws[k])] for k in scored])
            motion = closest_approach(obj.pos[rows][scored] - hp[scored], vel - hv).cpa_m
            for k, m in zip(scored, motion):
                predicted = float(kcpa[matched_track[(o, int(ws[k]))]])
                self.cpa_rows.append(
                    {
                        "recording": recording,
                        "object": str(o),
                        "class": cls,
                        "lead_s": float(lead[k]),
                        "true_cpa_m": float(rng[k_star]),
                        "cpa_m": predicted,
                        "error_m": abs(predicted - float(rng[k_star])),
                        "motion_cpa_m": float(m),
                        "estimate_error_m": abs(predicted - float(m)),
                    }
                )

    def mot(self) -> dict[str, dict]:
        mh = self._mm.metrics.create()
        out = {}
        for c, acc in self.accs.items():
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                s = mh.compute(acc, metrics=MOT_METRICS, name=c)
            out[c] = {k: _num(s[k].iloc[0], k.startswith("num_")) for k in MOT_METRICS}
        return out

    def summary(self) -> dict:
        mot = self.mot()
        first = pl.DataFrame(self.first, schema=_FIRST_SCHEMA)
        cpa = pl.DataFrame(self.cpa_rows, schema=_CPA_SCHEMA)
        per_class = {}
        for c in self.scored_classes:
            cnt = self.det_counts[c]
            fc = first.filter(pl.col("class") == c)["first_confirmed_range_m"].drop_nulls()
            ce = cpa.filter(pl.col("class") == c)["error_m"]
            ee = cpa.filter(pl.col("class") == c)["estimate_error_m"]
            per_class[c] = {
                "precision": cnt["tp"] / cnt["detections"] if cnt["detections"] else None,
                "recall": cnt["tp"] / cnt["objects"] if cnt["objects"] else None,
                "mota": mot[c]["mota"],
                "motp": mot[c]["motp"],
                "idf1": mot[c]["idf1"],
                "id_switches": mot[c]["num_switches"],
                "fragmentations": mot[c]["num_fragmentations"],
                "first_confirmed_range_m": float(fc.median()) if fc.len() else None,
                "first_confirmed_max_m": float(fc.max()) if fc.len() else None,
                "cpa_error_m": float(ce.median()) if ce.len() else None,
                "cpa_estimate_error_m": float(ee.median()) if ee.len() else None,
                "object_windows": cnt["objects"],
                "objects": int((first["class"] == c).sum()),
                "objects_confirmed": int(fc.len()),
                "cpa_scored_windows": int(ce.len()),
            }
        for c, v in self._recall_in_paper_range().items():
            per_class[c].update(v)
        hours = self.duration_s / 3600.0
        return {
            "per_class": per_class,
            "false_tracks": self.false_tracks,
            "confirmed_tracks": self.tracks_confirmed,
            "flight_hours": hours,
            "false_tracks_per_hour": self.false_tracks / hours if hours > 0 else None,
            "match_m": self.match_m,
            "cpa_lead_s": [self.cpa_min_lead_s, self.cpa_max_lead_s],
        }

    def _range_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Class id, host-object range and detected flag of every object window."""
        if not self.range_rows:
            return np.zeros(0, np.int64), np.zeros(0), np.zeros(0, bool)
        return (
            np.concatenate([a for a, _, _ in self.range_rows]),
            np.concatenate([b for _, b, _ in self.range_rows]),
            np.concatenate([f for _, _, f in self.range_rows]),
        )

    def _recall_in_paper_range(self) -> dict[str, dict]:
        """Per hazard class: `paper_range_m` and the detection recall of the object windows
        closer than it (`recall_in_paper_range`, `object_windows_in_paper_range`); None for a
        class the paper did not characterise."""
        cid, rng, found = self._range_arrays()
        out = {}
        for c in self.scored_classes:
            ceiling = PAPER_DETECTION_RANGE_M.get(c)
            k = (cid == CLASS_IDS[c]) & (rng < ceiling) if ceiling else np.zeros(0, bool)
            out[c] = {
                "paper_range_m": ceiling,
                "recall_in_paper_range": float(found[k].mean()) if k.any() else None,
                "object_windows_in_paper_range": int(k.sum()),
            }
        return out

    def recall_by_range(self, edges: list[float]) -> pl.DataFrame:
        """Detection recall per class and host-object range bin [lo, hi) (object windows);
        `recall_within` counts every object window closer than the bin's upper edge."""
        rows = []
        cid, rng, found = self._range_arrays()
        for c in self.scored_classes:
            k = cid == CLASS_IDS[c]
            for lo, hi in zip(edges[:-1], edges[1:]):
                b = k & (rng >= lo) & (rng < hi)
                w = k & (rng < hi)
                rows.append(
                    {
                        "class": c,
                        "range_lo_m": float(lo),
                        "range_hi_m": float(hi),
                        "object_windows": int(b.sum()),
                        "recall": float(found[b].mean()) if b.any() else None,
                        "recall_within": float(found[w].mean()) if w.any() else None,
                    }
                )
        return pl.DataFrame(
            rows,
            schema={"class": pl.String, "range_lo_m": pl.Float64, "range_hi_m": pl.Float64,
                    "object_windows": pl.Int64, "recall": pl.Float64,
                    "recall_within": pl.Float64},
        )  # fmt: skip

    def tables(self) -> tuple[pl.DataFrame, pl.DataFrame]:
        return (
            pl.DataFrame(self.first, schema=_FIRST_SCHEMA),
            pl.DataFrame(self.cpa_rows, schema=_CPA_SCHEMA),
        )


_FIRST_SCHEMA = {
    "recording": pl.String,
    "object": pl.String,
    "class": pl.String,
    "windows": pl.Int64,
    "max_range_m": pl.Float64,
    "first_confirmed_range_m": pl.Float64,
}
_CPA_SCHEMA = {
    "recording": pl.String,
    "object": pl.String,
    "class": pl.String,
    "lead_s": pl.Float64,
    "true_cpa_m": pl.Float64,
    "cpa_m": pl.Float64,
    "error_m": pl.Float64,
    "motion_cpa_m": pl.Float64,
    "estimate_error_m": pl.Float64,
}


def _fitted_velocity(t_s: np.ndarray, pos: np.ndarray, at: np.ndarray) -> np.ndarray:
    """(len(at), 3): at each row `at` of one object's windows (times `t_s`, positions `pos`),
    the least-squares velocity of the positions within TRUTH_VELOCITY_HALF_S of it."""
    out = np.zeros((at.size, 3))
    for i, k in enumerate(at):
        m = np.abs(t_s - t_s[k]) <= TRUTH_VELOCITY_HALF_S
        dt = t_s[m] - t_s[m].mean()
        den = float(dt @ dt)
        if den > 0:
            out[i] = dt @ (pos[m] - pos[m].mean(axis=0)) / den
    return out


def _num(v, integer: bool = False):
    v = float(v)
    if not np.isfinite(v):
        return None
    return int(v) if integer else v
