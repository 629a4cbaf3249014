"""Stage `label_gps`: the paper's GPS auto-labelling (inequality (1)) for every target drone.

A return gets a target's class when its 3D distance to the target's time-synchronised GPS
position is below the gate radius (pipeline.core.labelling.gate, params `gate`);
pipeline.core.labelling.label_gps
does the work.

Outputs: processed/labels/gps.parquet (key + label int8, one row per labelled return),
reports/labels/gps.json (counts). dvc.yaml runs it per recording (`--recording NAME`:
label_gps@NAME, processed/labels/gps/NAME.parquet and its counts) and then once (`--report`:
label_gps_report concatenates them into the two outputs above, the same bytes as a run
without a flag over the whole campaign).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, add_part_arguments, stage_main
from pipeline.core.base.files import prune_folder, read_stats, read_table, write_json, write_parquet
from pipeline.core.base.schema import KEY
from pipeline.core.inputs.campaign import load_campaign
from pipeline.core.labelling.label_gps import (
    check_target_logs,
    empty_labels,
    label_gps,
    targets_from_campaign,
    unlabelled_warnings,
)


def _label(ctx: StageContext, points_path: Path, check: bool = True):
    campaign_dir = str(ctx.campaign)
    targets = targets_from_campaign(load_campaign(campaign_dir))
    if check:  # per recording, label_gps_report checks (its poses may be a slice)
        poses = read_table(ctx.path(paths.INGEST_POSES), columns=["drone"])
        check_target_logs(targets, set(poses["drone"].unique().to_list()), campaign_dir)
    cols = [*KEY, "e", "n", "u", "range_m"] + [f"{t.drone}_{c}" for t in targets for c in "enu"]
    points = read_table(points_path, columns=cols)
    out, stats = label_gps(points, targets, ctx.params.gate)
    stats["params"] = ctx.params.gate.model_dump()
    return out, stats


def _print(stats: dict, who: str = "label_gps") -> None:
    per_target = ", ".join(f"{k}: {v['labelled']}" for k, v in stats["targets"].items())
    print(f"{who}: {stats['labelled']} of {stats['returns']} returns labelled ({per_target})")
    for w in stats.get("warnings", []):
        print(f"{who}: warning: {w}", file=sys.stderr)


def sum_stats(per: list[dict]) -> dict:
    """gps.json from the recordings' stats: counts summed, class ids and params kept."""
    out = json.loads(json.dumps(per[0]))
    for s in per[1:]:
        for k in ("returns", "labelled", "in_several_gates"):
            out[k] += s[k]
        for drone, t in s["targets"].items():
            for k in ("returns_with_pose", "returns_without_pose", "labelled"):
                out["targets"][drone][k] += t[k]
            both = out["targets"][drone].get("unlabelled_recordings", [])
            both += t.get("unlabelled_recordings", [])
            out["targets"][drone]["unlabelled_recordings"] = sorted(both)
    out["warnings"] = unlabelled_warnings(out)
    return out


def run(ctx: StageContext) -> None:
    rec = ctx.args.recording
    if rec:
        out, stats = _label(
            ctx, ctx.path(paths.per_recording(paths.SYNC_POINTS_FILE, rec)), check=False
        )
        write_parquet(out, ctx.path(paths.per_recording(paths.GPS_LABELS_FILE, rec)))
        write_json(stats, ctx.path(paths.per_recording(paths.GPS_STATS_FILE, rec)))
        _print(stats, f"label_gps@{rec}")
        return
    if ctx.args.report:
        recordings = list(ctx.params.data.recordings)
        logs = json.loads(ctx.path(paths.INGEST_LOGS_REPORT).read_text())
        with_rows = {d for d, s in logs["drones"].items() if s["rows"]}
        campaign = load_campaign(str(ctx.campaign))
        check_target_logs(targets_from_campaign(campaign), with_rows, str(ctx.campaign))
        per = read_stats(ctx.root, paths.GPS_STATS_FILE, recordings, "label_gps")
        for name in prune_folder(ctx.path(paths.GPS_LABELS_DIR), set(recordings), ".parquet"):
            print(f"label_gps_report: removed {paths.GPS_LABELS_DIR}/{name}.parquet")
        prune_folder(ctx.path(paths.GPS_STATS), set(recordings), ".json")
        tables = [
            pl.read_parquet(ctx.path(paths.per_recording(paths.GPS_LABELS_FILE, r))) for r in per
        ]
        out = pl.concat(tables).rechunk() if tables else empty_labels()
        stats = sum_stats(list(per.values())) if per else None
        if stats is None:
            raise ValueError("params.yaml: `data.recordings` is empty: nothing to label")
    else:
        out, stats = _label(ctx, ctx.path(paths.SYNC_POINTS))
    write_parquet(out, ctx.path(paths.GPS_LABELS))
    write_json(stats, ctx.path(paths.GPS_REPORT))
    _print(stats)


def main(argv: list[str] | None = None) -> None:
    stage_main(
        "label_gps", __doc__, run, argv, uses_campaign=True, add_arguments=add_part_arguments
    )


if __name__ == "__main__":
    main()
