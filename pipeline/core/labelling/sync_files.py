"""The sync stage over files: the ingested campaign read, its synchronised points, offsets,
pose slices, statistics and report (reports/data/sync.json) written, in the stage's parts
(pipeline/stages/sync.py: --offsets, --recording, --report, or all at once); the work is
pipeline.core.labelling.sync's.
"""

from __future__ import annotations

import json
from pathlib import Path

import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.files import (
    begin_output,
    check_complete,
    commit_output,
    file_entry,
    finish_recordings,
    output_dir,
    read_table,
    write_json,
    write_parquet,
)
from pipeline.core.base.params import GateParams, SyncParams
from pipeline.core.inputs.campaign import load_campaign
from pipeline.core.labelling.sync import (
    POINT_INPUT_COLUMNS,
    PoseSlicer,
    Track,
    configured_offsets,
    sync_totals,
    synchronise,
    tracks_from_slice,
)


def _tracks(campaign, root: Path) -> dict[str, Track]:
    poses_dir = root / paths.INGEST_POSES
    check_complete(poses_dir, "ingest")
    tracks = {}
    for drone in campaign.drones:
        f = poses_dir / f"{drone}.parquet"
        if not f.is_file():
            raise FileNotFoundError(
                f"{f}: no poses for drone {drone!r} (run the ingest stage first)"
            )
        tracks[drone] = Track.from_poses(read_table(f))
    return tracks


def _ingested(root: Path) -> list[Path]:
    points_dir = root / paths.INGEST_POINTS
    check_complete(points_dir, "ingest")
    files = sorted(points_dir.glob("*.parquet"))
    if not files:
        raise FileNotFoundError(
            f"{points_dir}: no ingested recordings (run the ingest stage first)"
        )
    return files


def run_sync(campaign_dir: Path, root: Path, p: SyncParams, gate_p: GateParams) -> dict:
    """Read the ingested campaign under `root`, synchronise it, write its outputs there."""
    campaign = load_campaign(campaign_dir)
    files = _ingested(root)
    tracks = _tracks(campaign, root)
    recordings = {f.stem: pl.read_parquet(f, columns=POINT_INPUT_COLUMNS) for f in files}
    out_dir = begin_output(root / paths.SYNC_POINTS)  # renamed into place once complete

    def emit(recording: str, table) -> None:
        write_parquet(table, out_dir / f"{recording}.parquet")

    report = synchronise(campaign, tracks, recordings, p, gate_p, emit)
    commit_output(root / paths.SYNC_POINTS, "sync")
    write_json(report, root / paths.SYNC_REPORT)
    return report


def _header(report: dict) -> dict:
    keys = ("offsets", "host", "host_pitch_roll_logged", "max_gap_s", "radar_clock_offset_s")
    return {k: report[k] for k in keys}


def run_sync_offsets(
    campaign_dir: Path, root: Path, p: SyncParams, gate_p: GateParams, recordings: list[str]
) -> dict:
    """Stage sync_offsets: the offsets every recording's sync applies (SYNC_OFFSETS) and
    each recording's slice of the poses (SYNC_POSES)."""
    campaign = load_campaign(campaign_dir)
    tracks = _tracks(campaign, root)
    if p.estimate_offset:  # estimated over every recording, as run_sync does
        recordings = {
            f.stem: pl.read_parquet(f, columns=POINT_INPUT_COLUMNS) for f in _ingested(root)
        }
        head = _header(synchronise(campaign, tracks, recordings, p, gate_p, lambda *_: None))
    else:
        head = _header(
            synchronise(
                campaign, tracks, {}, p, gate_p, lambda *_: None, configured_offsets(campaign, p)
            )
        )
    write_json(head, root / paths.SYNC_OFFSETS)
    # Each recording's slice of the poses (its span, the offsets applied): the recording's sync
    # depends on it, so a flight log that no recording's span touches reruns none of them.
    slicer = PoseSlicer(campaign, tracks, head["offsets"])
    with output_dir(root / paths.SYNC_POSES, "sync_offsets", manifest=False) as d:
        for rec in recordings:
            s = json.loads((root / paths.per_recording(paths.INGEST_STATS_FILE, rec)).read_text())
            first, last = s["stats"]["stamp_first_ns"], s["stats"]["stamp_last_ns"]
            table = slicer(first, last)
            write_parquet(table, d / f"{rec}.parquet")
    return head


def sync_one(
    campaign_dir: Path, root: Path, recording: str, p: SyncParams, gate_p: GateParams
) -> dict:
    """A recording's sync stage (recordings/<rec>/dvc.yaml), with the campaign's offsets."""
    campaign = load_campaign(campaign_dir)
    head = json.loads((root / paths.SYNC_OFFSETS).read_text())
    poses = root / paths.per_recording(paths.SYNC_POSES_FILE, recording)
    if not poses.is_file():
        raise FileNotFoundError(f"{poses}: missing; rerun `dvc repro sync_offsets`")
    tracks, t_ref = tracks_from_slice(pl.read_parquet(poses), [campaign.host, *campaign.targets])
    src = root / paths.per_recording(paths.INGEST_POINTS_FILE, recording)
    if not src.is_file():
        raise FileNotFoundError(
            f"{src}: missing; rerun `dvc repro {paths.recording_stage('ingest', recording)}`"
        )
    pts = pl.read_parquet(src, columns=POINT_INPUT_COLUMNS)
    out = root / paths.per_recording(paths.SYNC_POINTS_FILE, recording)
    out.parent.mkdir(parents=True, exist_ok=True)
    report = synchronise(
        campaign,
        tracks,
        {recording: pts},
        p,
        gate_p,
        lambda _rec, table: write_parquet(table, out),
        head["offsets"],
        t_ref,
    )
    stats = report["recordings"][recording]
    write_json(
        {"stats": stats, "file": file_entry(out)},
        root / paths.per_recording(paths.SYNC_STATS_FILE, recording),
    )
    return stats


def run_sync_report(campaign_dir: Path, root: Path, recordings: list[str]) -> dict:
    """Stage sync_report: reports/data/sync.json and the points folder's manifest."""
    campaign = load_campaign(campaign_dir)
    per = finish_recordings(
        root, paths.SYNC_POINTS, paths.SYNC_STATS, paths.SYNC_STATS_FILE, recordings, "sync"
    )
    report = json.loads((root / paths.SYNC_OFFSETS).read_text())
    report["recordings"] = {r: s["stats"] for r, s in per.items()}
    report["totals"] = sync_totals(report["recordings"], list(campaign.targets))
    write_json(report, root / paths.SYNC_REPORT)
    return report


# The stage's one-line summaries, beside the reports they read.
def offsets_line(head: dict) -> str:
    """sync_offsets' line: each drone's applied clock offset."""
    return "sync_offsets: " + _offsets(head)


def recording_line(rec: str, stats: dict) -> str:
    """sync@<rec>'s line: its returns and how many have a host pose."""
    return f"sync@{rec}: {stats['returns']} returns, {stats['with_host_pose']} with host pose"


def report_line(report: dict) -> str:
    """sync's (or sync_report's) line: the campaign's returns, those without a host pose, the
    offsets."""
    t = report["totals"]
    return (
        f"sync: {t['returns']} returns, {t['without_host_pose']} without host pose; offsets "
        + _offsets(report)
    )


def _offsets(report: dict) -> str:
    return ", ".join(f"{d}={o['applied_s']:+.4f}s" for d, o in report["offsets"].items())
