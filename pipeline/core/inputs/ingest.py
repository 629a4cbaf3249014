"""Ingest: every radar return and every flight-log row of a campaign, as tables.

The library behind the ``ingest`` stage (pipeline/stages/ingest.py; outputs in its docstring and
DATA_FORMATS.md). ``run_ingest`` runs the campaign doctor's checks first
(pipeline.core.inputs.doctor.preflight), reads each recording with pipeline.core.inputs.radar_mcap
(the
campaign's radar field mapping) and each log with pipeline.core.inputs.flightlog, and writes the
points, the poses and reports/data/ingest.json, which records per recording the layout
found and the mapping used, and the campaign's ``power_kind``.

Decisions: a point with a non-finite x/y/z (or doppler/power) is dropped and counted. Two
messages with the same header.stamp in one recording: an exact repeat (same points) is
dropped and counted (recorders replaying a frame); differing contents are an error, since
the key (recording, stamp_ns, point) could not tell them apart.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base import geo, paths
from pipeline.core.base.files import (
    begin_output,
    commit_output,
    file_entry,
    finish_recordings,
    output_dir,
    write_json,
    write_parquet,
)
from pipeline.core.base.progress import progress
from pipeline.core.base.schema import POSE_COLUMNS, RADAR_FIELDS
from pipeline.core.inputs import doctor
from pipeline.core.inputs.campaign import Campaign, load_campaign
from pipeline.core.inputs.flightlog import DROP_REASONS
from pipeline.core.inputs.radar_mcap import (
    DEFAULT_MAX_STAMP_SKEW_S,
    RadarFileError,
    RadarRecording,
    read_radar_mcap,
)

POINT_COLUMNS = (
    "recording",
    "stamp_ns",
    "point",
    *RADAR_FIELDS,
    "range_m",
    "azimuth_deg",
    "elevation_deg",
)
POSE_EXTRA = ("height_m", "speed_mps", "log", "log_row")


def _frames_equal(cols: dict[str, np.ndarray], a: slice, b: slice) -> bool:
    return all(np.array_equal(c[a], c[b], equal_nan=True) for c in cols.values())


def points_table(recording: str, rec: RadarRecording) -> tuple[pl.DataFrame, dict]:
    """Decoded messages of one recording -> the sorted points table and its stats (no I/O)."""
    stamps, counts, cols = rec.stamp_ns, rec.n_points, rec.columns
    n_msgs = len(stamps)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64) if n_msgs else counts
    keep_msg = np.ones(n_msgs, dtype=bool)

    # Duplicate stamps: exact repeats dropped (counted), differing contents an error.
    uniq, n_same = np.unique(stamps, return_counts=True)
    for s in uniq[n_same > 1]:  # loop over duplicated frames only
        idx = np.flatnonzero(stamps == s)
        ref = slice(starts[idx[0]], starts[idx[0]] + counts[idx[0]])
        for j in idx[1:]:
            other = slice(starts[j], starts[j] + counts[j])
            if counts[j] != counts[idx[0]] or not _frames_equal(cols, ref, other):
                raise RadarFileError(
                    f"{rec.path}: messages {idx[0]} and {j} share header.stamp {int(s)} but carry "
                    f"different points; the key (recording, stamp_ns, point) cannot tell them apart"
                )
            keep_msg[j] = False
    dup_points = int(counts[~keep_msg].sum())

    point_msg = np.repeat(np.arange(n_msgs), counts)
    point_idx = (np.arange(int(counts.sum()), dtype=np.int64) - np.repeat(starts, counts)).astype(
        np.int32
    )
    xyz_ok = np.isfinite(cols["x"]) & np.isfinite(cols["y"]) & np.isfinite(cols["z"])
    dp_ok = np.isfinite(cols["doppler"]) & np.isfinite(cols["power"])
    from_kept_msg = keep_msg[point_msg]
    keep = from_kept_msg & xyz_ok & dp_ok

    stamp_pt = np.repeat(stamps, counts)[keep]
    point_idx = point_idx[keep]
    data = {name: cols[name][keep] for name in RADAR_FIELDS}
    if len(stamp_pt) > 1 and not (np.all(np.diff(stamp_pt) >= 0)):
        order = np.lexsort((point_idx, stamp_pt))
        stamp_pt, point_idx = stamp_pt[order], point_idx[order]
        data = {k: v[order] for k, v in data.items()}
    rng, az, el = geo.cartesian_to_polar(data["x"], data["y"], data["z"])
    df = (
        pl.DataFrame(
            {
                "stamp_ns": stamp_pt.astype(np.int64),
                "point": point_idx,
                **data,
                "range_m": rng.astype(np.float32),
                "azimuth_deg": az.astype(np.float32),
                "elevation_deg": el.astype(np.float32),
            }
        )
        .with_columns(recording=pl.lit(recording, pl.String))
        .select(POINT_COLUMNS)
    )
    kept_stamps = stamps[keep_msg]
    stats = {
        "file": rec.path.name,
        "frames": int(n_msgs),
        "frames_empty": int((counts == 0).sum()),
        "frames_duplicate_dropped": int((~keep_msg).sum()),
        "frames_out_of_order_in_file": int((np.diff(stamps) < 0).sum()) if n_msgs > 1 else 0,
        "points_in_file": int(counts.sum()),
        "points": int(df.height),
        "dropped": {
            "duplicate_frame": dup_points,
            "nonfinite_xyz": int((from_kept_msg & ~xyz_ok).sum()),
            "nonfinite_doppler_power": int((from_kept_msg & xyz_ok & ~dp_ok).sum()),
        },
        "stamp_first_ns": int(kept_stamps.min()) if len(kept_stamps) else None,
        "stamp_last_ns": int(kept_stamps.max()) if len(kept_stamps) else None,
        "duration_s": float((kept_stamps.max() - kept_stamps.min()) / 1e9)
        if len(kept_stamps)
        else 0.0,
        "field_names": rec.field_names,
        "layouts": rec.layouts,
    }
    assert stats["points"] + sum(stats["dropped"].values()) == stats["points_in_file"]
    return df, stats


def poses_table(
    drone: str, logs: list[tuple[str, pl.DataFrame]], origin
) -> tuple[pl.DataFrame, dict]:
    """Normalised logs of one drone -> one time-sorted table with local ENU (no I/O)."""
    frames = [t.with_columns(log=pl.lit(name)) for name, t in logs]
    schema = {
        "t_utc_ns": pl.Int64,
        "lat_deg": pl.Float64,
        "lon_deg": pl.Float64,
        "alt_m": pl.Float64,
        "height_m": pl.Float64,
        "yaw_deg": pl.Float64,
        "pitch_deg": pl.Float64,
        "roll_deg": pl.Float64,
        "speed_mps": pl.Float64,
        "log_row": pl.Int32,
        "log": pl.String,
    }
    df = pl.concat([f.cast(schema) for f in frames]) if frames else pl.DataFrame(schema=schema)
    df = df.sort("t_utc_ns", "log", "log_row")
    e, n, u = geo.geodetic_to_enu(
        df["lat_deg"].to_numpy(), df["lon_deg"].to_numpy(), df["alt_m"].to_numpy(), origin
    )
    df = df.with_columns(
        drone=pl.lit(drone),
        e=pl.Series(np.atleast_1d(e)),
        n=pl.Series(np.atleast_1d(n)),
        u=pl.Series(np.atleast_1d(u)),
    )
    # Two logs of one drone covering the same instants would interleave: count such rows.
    overlap = 0
    if len(logs) > 1 and df.height:
        log_change = (df["log"] != df["log"].shift(1)).fill_null(False)
        overlap = int(log_change.sum()) - (len(logs) - 1)
    stats = {
        "rows": df.height,
        "logs": len(logs),
        "log_interleavings_beyond_sequential": max(overlap, 0),
    }
    return df.select(*POSE_COLUMNS, *POSE_EXTRA), stats


def _logs_part(exam, campaign_dir: Path) -> tuple[dict, dict[str, pl.DataFrame]]:
    """The flight-log half of the ingest report, and each drone's poses table."""
    campaign: Campaign = exam.campaign
    part: dict = {"logs": {}, "drones": {}}
    poses = {}
    origin = campaign.ground_station.origin
    logs_root = campaign_dir / "flightlogs"
    for drone, spec in campaign.drones.items():
        logs = [(log.path.name, log.table) for log in exam.logs.get(drone, [])]
        per_log = {log.path.name: log.stats for log in exam.logs.get(drone, [])}
        df, stats = poses_table(drone, logs, origin)
        poses[drone] = df
        stats["role"] = spec.role
        stats["format"] = spec.format
        if not logs:
            stats["warning"] = f"no logs in {logs_root / drone}: this drone gets no poses"
        part["drones"][drone] = stats
        part["logs"][drone] = per_log
    declared = set(campaign.drones)
    part["undeclared_log_folders_ignored"] = (
        sorted(p.name for p in logs_root.glob("*") if p.is_dir() and p.name not in declared)
        if logs_root.is_dir()
        else []
    )
    part["warnings"] = [f.line() for f in exam.warnings]
    return part, poses


def assemble_report(campaign: Campaign, recordings: dict[str, dict], logs_part: dict) -> dict:
    """reports/data/ingest.json from the per-recording stats and the flight-log half."""
    report: dict = {
        "campaign": campaign.name,
        "topic": campaign.radar.topic,
        # What the power field measures: carried into the models' meta.json (power_kind_of).
        "power_kind": campaign.radar.effective_power_kind,
        "radar_mapping": {
            "preset": campaign.radar.preset,
            "fields": campaign.radar.fields,
            "doppler_sign": campaign.radar.doppler_sign,
            "stamp": campaign.radar.stamp,
        },
        "recordings": dict(recordings),
        "logs": logs_part["logs"],
        "drones": logs_part["drones"],
        "undeclared_log_folders_ignored": logs_part["undeclared_log_folders_ignored"],
    }
    recs = report["recordings"].values()
    report["totals"] = {
        "recordings": len(report["recordings"]),
        "frames": sum(r["frames"] for r in recs),
        "points_in_files": sum(r["points_in_file"] for r in recs),
        "points": sum(r["points"] for r in recs),
        "points_dropped": {
            k: sum(r["dropped"][k] for r in recs)
            for k in ("duplicate_frame", "nonfinite_xyz", "nonfinite_doppler_power")
        },
        "log_rows": sum(s["rows"] for d in report["logs"].values() for s in d.values()),
        "log_rows_kept": sum(s["rows_kept"] for d in report["logs"].values() for s in d.values()),
        "log_rows_dropped": {
            k: sum(s["dropped"][k] for d in report["logs"].values() for s in d.values())
            for k in DROP_REASONS
        },
        "log_rows_non_monotonic": sum(
            s["non_monotonic_rows"] for d in report["logs"].values() for s in d.values()
        ),
    }
    report["warnings"] = list(logs_part["warnings"])
    return report


def read_recording(campaign: Campaign, path: Path, max_stamp_skew_s: float):
    """One MCAP -> (points table, its stats for ingest.json)."""
    rec = read_radar_mcap(
        path, campaign.radar.topic, campaign.radar, max_stamp_skew_s=max_stamp_skew_s
    )
    df, stats = points_table(path.stem, rec)
    stats["layouts_found"] = rec.layouts_found
    stats["mapping"] = rec.mapping
    return df, stats


def run_ingest(
    campaign_dir: Path,
    out_root: Path,
    max_stamp_skew_s: float = DEFAULT_MAX_STAMP_SKEW_S,
) -> dict:
    """Ingest one campaign into ``out_root`` in one go (the per-recording stages of dvc.yaml
    give the same bytes); the campaign doctor's checks run first."""
    campaign_dir = Path(campaign_dir)
    exam = doctor.preflight(campaign_dir)  # a bad campaign fails here, with the doctor's message
    campaign: Campaign = exam.campaign
    mcaps = sorted((campaign_dir / "radar").glob("*.mcap"))
    # Written beside their final names, renamed into place once complete (core.base.files).
    points_dir = begin_output(out_root / paths.INGEST_POINTS)
    poses_dir = begin_output(out_root / paths.INGEST_POSES)
    recordings = {}
    for path in progress(mcaps, desc="ingest radar", unit="file"):
        df, stats = read_recording(campaign, path, max_stamp_skew_s)
        write_parquet(df, points_dir / f"{path.stem}.parquet")
        recordings[path.stem] = stats
    logs_part, poses = _logs_part(exam, campaign_dir)
    for drone, df in poses.items():
        write_parquet(df, poses_dir / f"{drone}.parquet")
    commit_output(out_root / paths.INGEST_POINTS, "ingest")
    commit_output(out_root / paths.INGEST_POSES, "ingest")
    report = assemble_report(campaign, recordings, logs_part)
    write_json(report, out_root / paths.INGEST_REPORT)
    return report


# ------------------------------------------------------------- per recording (dvc.yaml)


def _sha256(path: Path) -> str:
    return file_entry(path)["sha256"]


def label_inputs(campaign_dir: Path, recording: str) -> dict:
    """What a recording's labelling stages read from the campaign besides its MCAP, as
    hashes: label_region@ and merge_labels@ depend on this digest (a file that may not exist
    cannot be a DVC dependency), so a new or changed label file reruns only its recording."""
    from pipeline.core.inputs.boxes import box_files

    def h(p: Path) -> str | None:
        return _sha256(p) if p.is_file() else None

    boxes = box_files(campaign_dir).get(recording)
    return {
        "recording": recording,
        "campaign.yaml": h(campaign_dir / "campaign.yaml"),
        "labels_csv": h(campaign_dir / "labels" / f"{recording}.csv"),
        "labels_boxes": h(Path(boxes)) if boxes is not None else None,
        "truth": h(campaign_dir / "truth" / f"{recording}.parquet"),
        "regions": {
            p.name: _sha256(p) for p in sorted((campaign_dir / "regions").glob("*.geojson"))
        },
    }


def run_ingest_logs(campaign_dir: Path, out_root: Path, recordings: list[str]) -> dict:
    """Stage ingest_logs: the doctor's checks, every drone's poses (processed/ingest/poses),
    the flight-log half of ingest.json and each recording's label-input digest."""
    campaign_dir = Path(campaign_dir)
    exam = doctor.preflight(campaign_dir)
    logs_part, poses = _logs_part(exam, campaign_dir)
    with output_dir(out_root / paths.INGEST_POSES, "ingest") as poses_dir:
        for drone, df in poses.items():
            write_parquet(df, poses_dir / f"{drone}.parquet")
    with output_dir(out_root / paths.CAMPAIGN_INPUTS, "ingest_logs", manifest=False) as d:
        for rec in recordings:
            write_json(label_inputs(campaign_dir, rec), d / f"{rec}.json")
    write_json(logs_part, out_root / paths.INGEST_LOGS_REPORT)
    return logs_part


def ingest_one(campaign_dir: Path, out_root: Path, recording: str, max_stamp_skew_s: float) -> dict:
    """A recording's ingest stage: its points file and its stats (with the file's manifest
    entry, for ingest_report)."""
    campaign_dir = Path(campaign_dir)
    campaign = load_campaign(campaign_dir)
    path = campaign_dir / "radar" / f"{recording}.mcap"
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: no such recording (params.yaml `data.recordings` lists {recording!r}; "
            "`python -m pipeline.tools.recordings --write` sets the list from the campaign)"
        )
    df, stats = read_recording(campaign, path, max_stamp_skew_s)
    out = out_root / paths.per_recording(paths.INGEST_POINTS_FILE, recording)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_parquet(df, out)
    write_json(
        {"stats": stats, "file": file_entry(out)},
        out_root / paths.per_recording(paths.INGEST_STATS_FILE, recording),
    )
    return stats


def run_ingest_report(campaign_dir: Path, out_root: Path, recordings: list[str]) -> dict:
    """Stage ingest_report: reports/data/ingest.json and the points folder's manifest."""
    campaign = load_campaign(campaign_dir)
    per = finish_recordings(
        out_root,
        paths.INGEST_POINTS,
        paths.INGEST_STATS,
        paths.INGEST_STATS_FILE,
        recordings,
        "ingest",
    )
    logs_part = json.loads((out_root / paths.INGEST_LOGS_REPORT).read_text())
    report = assemble_report(campaign, {r: s["stats"] for r, s in per.items()}, logs_part)
    write_json(report, out_root / paths.INGEST_REPORT)
    return report
