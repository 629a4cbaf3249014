"""GPS auto-labelling (stage `label_gps`): the paper's inequality (1) for every target drone.

A return gets a target's class when its 3D distance to the target's time-synchronised
GPS position is below ``gate_radius_m`` (pipeline/core/labelling/gate.py). Returns without a
synchronised target pose (``<drone>_e`` null) are never labelled here. When a return falls
inside the gates of two targets, the one it is relatively closer to (distance / gate) wins
and the case is counted.

Output: processed/labels/gps.parquet (key + label int8, one row per labelled return),
reports/labels/gps.json (counts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.params import GateParams
from pipeline.core.base.schema import CLASS_IDS, KEY, KEY_DTYPES
from pipeline.core.inputs.campaign import Campaign
from pipeline.core.labelling.gate import gate_radius_m


class LabelGpsError(ValueError):
    """Inputs that do not let label_gps do its job (missing target logs, missing columns)."""


@dataclass(frozen=True)
class Target:
    drone: str
    class_id: int
    dims_lwh_m: tuple[float, float, float]


def targets_from_campaign(campaign: Campaign) -> list[Target]:
    """The campaign's role: target drones, in campaign.yaml order."""
    return [
        Target(name, CLASS_IDS[d.class_], (d.dims_m.l, d.dims_m.w, d.dims_m.h))
        for name, d in campaign.targets.items()
    ]


def check_target_logs(targets: list[Target], pose_drones: set[str], campaign_dir: str = "") -> None:
    """A target declared in campaign.yaml must have flight-log rows in processed/ingest/poses."""
    missing = [t.drone for t in targets if t.drone not in pose_drones]
    if missing:
        where = f"{campaign_dir}/" if campaign_dir else ""
        raise LabelGpsError(
            f"{where}campaign.yaml declares role: target drone(s) {missing} but no flight-log rows "
            f"were ingested for them (expected CSV files in "
            f"{', '.join(f'{where}flightlogs/{m}/' for m in missing)}); add the logs or remove "
            f"the drone from campaign.yaml"
        )


def label_gps(
    points: pl.DataFrame, targets: list[Target], p: GateParams, source: str = paths.SYNC_POINTS
) -> tuple[pl.DataFrame, dict]:
    """Labels of the returns within a target's gate: (key + label int8 sorted by key, stats)."""
    need = [*KEY, "e", "n", "u", "range_m"]
    for t in targets:
        need += [f"{t.drone}_e", f"{t.drone}_n", f"{t.drone}_u"]
    missing = [c for c in need if c not in points.columns]
    if missing:
        raise LabelGpsError(
            f"{source}: missing columns {missing} (expected sync's output with "
            f"<drone>_e/_n/_u for every target drone)"
        )

    n = points.height
    rec = points["recording"]
    e, nn, u, rng = (_f64(points[c]) for c in ("e", "n", "u", "range_m"))
    best_ratio = np.full(n, np.inf)
    best_label = np.full(n, -1, dtype=np.int8)
    n_gated = np.zeros(n, dtype=np.int16)
    stats: dict = {"returns": n, "targets": {}}
    for t in targets:
        te, tn, tu = (_f64(points[f"{t.drone}_{c}"]) for c in "enu")  # null -> nan
        has_pose = np.isfinite(te) & np.isfinite(tn) & np.isfinite(tu) & np.isfinite(e)
        dist = np.sqrt((e - te) ** 2 + (nn - tn) ** 2 + (u - tu) ** 2)
        gate = gate_radius_m(
            rng,
            t.dims_lwh_m,
            p.range_accuracy_m,
            p.azimuth_accuracy_deg,
            p.elevation_accuracy_deg,
            p.epsilon_m,
        )
        with np.errstate(invalid="ignore"):
            inside = has_pose & (dist < gate)
            ratio = np.where(inside, dist / gate, np.inf)
        n_gated += inside
        better = ratio < best_ratio
        best_ratio = np.where(better, ratio, best_ratio)
        best_label = np.where(better, np.int8(t.class_id), best_label)
        stats["targets"][t.drone] = {
            "class_id": t.class_id,
            "returns_with_pose": int(has_pose.sum()),
            "returns_without_pose": int(n - has_pose.sum()),
            "labelled": int(inside.sum()),
            # recordings the target's log covers (returns with its pose) that it labels nothing
            "unlabelled_recordings": _unlabelled(rec, has_pose, inside),
        }
    stats["warnings"] = unlabelled_warnings(stats)
    labelled = best_label >= 0
    stats["labelled"] = int(labelled.sum())
    stats["in_several_gates"] = int((n_gated > 1).sum())
    out = (
        points.select(KEY)
        .with_columns(label=pl.Series(best_label, dtype=pl.Int8))
        .filter(pl.Series(labelled))
        .cast(KEY_DTYPES)
        .sort(list(KEY))
    )
    return out, stats


def _unlabelled(rec: pl.Series, has_pose: np.ndarray, inside: np.ndarray) -> list[str]:
    """Recordings with returns that have the target's pose but none inside its gate."""
    per = (
        pl.DataFrame({"recording": rec, "pose": has_pose, "inside": inside})
        .group_by("recording")
        .agg(pl.col("pose").any(), pl.col("inside").any())
        .filter(pl.col("pose") & ~pl.col("inside"))
    )
    return sorted(str(r) for r in per["recording"].to_list())


def unlabelled_warnings(stats: dict) -> list[str]:
    """One line per declared target and recording its log overlaps in time (returns with the
    target's pose) without one GPS label: a clock offset, a log that is not the target's own
    (the host's copied, `python -m pipeline.tools.doctor` says), or a gate too narrow."""
    out = []
    for drone, t in stats["targets"].items():
        for rec in t.get("unlabelled_recordings", []):
            out.append(
                f"target {drone!r} overlaps recording {rec!r} in time but receives no GPS "
                f"label: check its clock_offset_s and dims_m in campaign.yaml, that "
                f"flightlogs/{drone}/ holds its own log (not the host's: python -m "
                "pipeline.tools.doctor), and the gate params"
            )
    return out


def _f64(s: pl.Series) -> np.ndarray:
    return s.cast(pl.Float64).fill_null(np.nan).to_numpy()


def empty_labels() -> pl.DataFrame:
    return pl.DataFrame(schema={**KEY_DTYPES, "label": pl.Int8})
