"""Stage `label_gps`: the paper's GPS auto-labelling (inequality (1)) for every target drone.

A return gets a target's class when its 3D distance to the target's time-synchronised GPS
position is below the gate radius (pipeline.core.gate, params `gate`); pipeline.core.gps_labels
does the work.

Outputs: processed/labels/gps.parquet (key + label int8, one row per labelled return),
reports/labels/gps.json (counts).
"""

from __future__ import annotations

from pipeline.core import paths
from pipeline.core.campaign import load_campaign
from pipeline.core.cli import StageContext, stage_main
from pipeline.core.gps_labels import check_target_logs, label_gps, targets_from_campaign
from pipeline.core.io import read_table, write_json, write_parquet
from pipeline.core.schema import KEY


def run(ctx: StageContext) -> None:
    campaign_dir = str(ctx.campaign)
    targets = targets_from_campaign(load_campaign(campaign_dir))
    poses = read_table(ctx.path(paths.INGEST_POSES), columns=["drone"])
    check_target_logs(targets, set(poses["drone"].unique().to_list()), campaign_dir)
    cols = [*KEY, "e", "n", "u", "range_m"] + [f"{t.drone}_{c}" for t in targets for c in "enu"]
    points = read_table(ctx.path(paths.SYNC_POINTS), columns=cols)
    out, stats = label_gps(points, targets, ctx.params.gate)
    stats["params"] = ctx.params.gate.model_dump()
    write_parquet(out, ctx.path(paths.GPS_LABELS))
    write_json(stats, ctx.path(paths.GPS_REPORT))
    per_target = ", ".join(f"{k}: {v['labelled']}" for k, v in stats["targets"].items())
    print(f"label_gps: {stats['labelled']} of {stats['returns']} returns labelled ({per_target})")


def main(argv: list[str] | None = None) -> None:
    stage_main("label_gps", __doc__, run, argv, uses_campaign=True)


if __name__ == "__main__":
    main()
