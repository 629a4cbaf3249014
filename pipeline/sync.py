"""Stage `sync`: each radar return at its own UTC instant, with host and target poses.

t_utc_ns = stamp_ns + radar.clock_offset_s; a drone's log time maps to UTC through its
clock_offset_s (campaign.yaml) or, with sync.estimate_offset, the offset estimated from the
returns inside the GPS gate. Host pose interpolated at each frame; each return's ENU position;
each target's position. No interpolation across log gaps longer than sync.max_gap_s: those
poses are null and counted. The work is pipeline.core.synchronise.

Outputs: processed/sync/points/<recording>.parquet, reports/data/sync.json.
"""

from __future__ import annotations

from pathlib import Path

import polars as pl

from pipeline.core import paths
from pipeline.core.campaign import load_campaign
from pipeline.core.cli import StageContext, stage_main
from pipeline.core.io import (
    begin_output,
    check_complete,
    commit_output,
    read_table,
    write_json,
    write_parquet,
)
from pipeline.core.params import GateParams, SyncParams
from pipeline.core.synchronise import POINT_INPUT_COLUMNS, Track, synchronise


def run_sync(campaign_dir: Path, root: Path, p: SyncParams, gate_p: GateParams) -> dict:
    """Read the ingested campaign under `root`, synchronise it, write its outputs there."""
    campaign = load_campaign(campaign_dir)
    points_dir = root / paths.INGEST_POINTS
    poses_dir = root / paths.INGEST_POSES
    check_complete(points_dir, "ingest")
    check_complete(poses_dir, "ingest")
    files = sorted(points_dir.glob("*.parquet"))
    if not files:
        raise FileNotFoundError(
            f"{points_dir}: no ingested recordings (run the ingest stage first)"
        )
    tracks = {}
    for drone in campaign.drones:
        f = poses_dir / f"{drone}.parquet"
        if not f.is_file():
            raise FileNotFoundError(
                f"{f}: no poses for drone {drone!r} (run the ingest stage first)"
            )
        tracks[drone] = Track.from_poses(read_table(f))
    recordings = {f.stem: pl.read_parquet(f, columns=POINT_INPUT_COLUMNS) for f in files}
    out_dir = begin_output(root / paths.SYNC_POINTS)  # renamed into place once complete

    def emit(recording: str, table) -> None:
        write_parquet(table, out_dir / f"{recording}.parquet")

    report = synchronise(campaign, tracks, recordings, p, gate_p, emit)
    commit_output(root / paths.SYNC_POINTS, "sync")
    write_json(report, root / paths.SYNC_REPORT)
    return report


def run(ctx: StageContext) -> None:
    report = run_sync(ctx.campaign, ctx.root, ctx.params.sync, ctx.params.gate)
    t = report["totals"]
    print(
        f"sync: {t['returns']} returns, {t['without_host_pose']} without host pose; offsets "
        + ", ".join(f"{d}={o['applied_s']:+.4f}s" for d, o in report["offsets"].items())
    )


def main(argv: list[str] | None = None) -> None:
    stage_main("sync", __doc__, run, argv, uses_campaign=True)


if __name__ == "__main__":
    main()
