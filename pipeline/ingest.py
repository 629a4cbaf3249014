"""Stage `ingest`: every radar return and every flight-log row of a campaign, in Parquet.

Outputs (INTERFACES.md):
- processed/ingest/points/<recording>.parquet: key (recording, stamp_ns, point), x y z doppler
  power, range_m azimuth_deg elevation_deg (float32), sorted by key.
- processed/ingest/poses/<drone>.parquet: drone, t_utc_ns (the log's own clock: sync applies
  clock_offset_s), lat_deg lon_deg alt_m yaw_deg pitch_deg roll_deg, e n u (m, pyproj
  topocentric about the ground station), plus height_m, speed_mps, log, log_row.
- reports/data/ingest.json: per recording frames, points, time span, drops; per log rows kept
  and dropped by reason.

Decisions: a point with a non-finite x/y/z (or doppler/power) is dropped and counted. Two
messages with the same header.stamp in one recording: an exact repeat (same points) is
dropped and counted (recorders replaying a frame); differing contents are an error, since
the key (recording, stamp_ns, point) could not tell them apart.

    python -m pipeline.ingest [--campaign DIR] [--out-root DIR]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
from tqdm import tqdm

from pipeline.core import geo
from pipeline.core.campaign import Campaign, load_campaign
from pipeline.core.cli import StageContext, stage_main
from pipeline.core.flightlog import DROP_REASONS, read_flightlog
from pipeline.core.io import reset_dir, write_json, write_parquet
from pipeline.core.radar_mcap import RadarFileError, RadarRecording, read_radar_mcap
from pipeline.core.schema import POSE_COLUMNS, RADAR_FIELDS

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


def run_ingest(campaign_dir: Path, out_root: Path) -> dict:
    campaign: Campaign = load_campaign(campaign_dir)
    radar_dir = campaign_dir / "radar"
    mcaps = sorted(radar_dir.glob("*.mcap"))
    if not mcaps:
        raise RadarFileError(
            f"{radar_dir}: no *.mcap recordings (DATA_FORMATS.md: radar/<recording>.mcap)"
        )
    points_dir = reset_dir(out_root / "processed/ingest/points")
    poses_dir = reset_dir(out_root / "processed/ingest/poses")

    report: dict = {
        "campaign": campaign.name,
        "topic": campaign.radar.topic,
        "recordings": {},
        "logs": {},
        "drones": {},
    }
    for path in tqdm(mcaps, desc="ingest radar", unit="file"):
        rec = read_radar_mcap(path, campaign.radar.topic)
        df, stats = points_table(path.stem, rec)
        write_parquet(df, points_dir / f"{path.stem}.parquet")
        report["recordings"][path.stem] = stats

    origin = campaign.ground_station.origin
    logs_root = campaign_dir / "flightlogs"
    for drone, spec in campaign.drones.items():
        files = sorted((logs_root / drone).glob("*.csv"))
        logs, per_log = [], {}
        for f in tqdm(files, desc=f"ingest logs {drone}", unit="file", leave=False):
            log = read_flightlog(f, spec.format)
            logs.append((f.name, log.table))
            per_log[f.name] = log.stats
        df, stats = poses_table(drone, logs, origin)
        write_parquet(df, poses_dir / f"{drone}.parquet")
        stats["role"] = spec.role
        stats["format"] = spec.format
        if not files:
            stats["warning"] = f"no logs in {logs_root / drone}: this drone gets no poses"
        report["drones"][drone] = stats
        report["logs"][drone] = per_log
    declared = set(campaign.drones)
    undeclared = (
        sorted(p.name for p in logs_root.glob("*") if p.is_dir() and p.name not in declared)
        if logs_root.is_dir()
        else []
    )
    report["undeclared_log_folders_ignored"] = undeclared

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
    write_json(report, out_root / "reports/data/ingest.json")
    return report


def run(ctx: StageContext) -> None:
    report = run_ingest(ctx.campaign, ctx.root)
    t = report["totals"]
    print(
        f"ingest: {t['recordings']} recordings, {t['frames']} frames, {t['points']} points "
        f"({t['points_in_files'] - t['points']} dropped), {t['log_rows_kept']} log rows kept"
    )


def main(argv: list[str] | None = None) -> None:
    stage_main("ingest", __doc__, run, argv, uses_campaign=True)


if __name__ == "__main__":
    main()
