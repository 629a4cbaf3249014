"""Stage `label_region`: polygon-region labelling (the paper's airplane circuit areas).

Each Feature of ``<campaign>/regions/*.geojson`` labels the returns inside its Polygon, between
``min_height_m`` and ``max_height_m`` above the ground station, with ``|doppler| >=
min_abs_doppler_mps`` and ``start_utc <= t <= end_utc`` if given
(pipeline.core.labelling.label_region).

Outputs: processed/labels/region.parquet (key + label), reports/labels/region.json (counts).
dvc.yaml runs it per recording (`--recording NAME`: label_region@NAME) and then once
(`--report`: label_region_report concatenates them; the same bytes as a run without a flag).
"""

from __future__ import annotations

import json
from pathlib import Path

import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, add_part_arguments, stage_main
from pipeline.core.base.files import prune_folder, read_stats, read_table, write_json, write_parquet
from pipeline.core.base.schema import KEY
from pipeline.core.inputs.campaign import load_campaign
from pipeline.core.labelling.label_region import label_region, load_regions


def _label(ctx: StageContext, points_path: Path):
    campaign_dir = str(ctx.campaign)
    origin = load_campaign(campaign_dir).ground_station.origin
    regions = load_regions(campaign_dir)
    points = read_table(points_path, columns=[*KEY, "t_utc_ns", "e", "n", "u", "doppler"])
    out, stats = label_region(points, regions, origin)
    stats["files"] = sorted(str(p) for p in Path(campaign_dir, "regions").glob("*.geojson"))
    return out, stats, len(regions)


def sum_stats(per: list[dict]) -> dict:
    """region.json from the recordings' stats: counts summed, labels and files kept."""
    out = json.loads(json.dumps(per[0]))
    for s in per[1:]:
        for k in ("returns", "returns_without_position", "in_several_regions", "labelled"):
            out[k] += s[k]
        for src, r in s["regions"].items():
            for k in ("inside", "prefilter_candidates"):
                out["regions"][src][k] += r[k]
    return out


def run(ctx: StageContext) -> None:
    rec = ctx.args.recording
    if rec:
        out, stats, n = _label(ctx, ctx.path(paths.per_recording(paths.SYNC_POINTS_FILE, rec)))
        write_parquet(out, ctx.path(paths.per_recording(paths.REGION_LABELS_FILE, rec)))
        write_json(stats, ctx.path(paths.per_recording(paths.REGION_STATS_FILE, rec)))
        print(f"label_region@{rec}: {stats['labelled']} of {stats['returns']} returns labelled")
        return
    if ctx.args.report:
        recordings = list(ctx.params.data.recordings)
        per = read_stats(ctx.root, paths.REGION_STATS_FILE, recordings, "label_region")
        for name in prune_folder(ctx.path(paths.REGION_LABELS_DIR), set(recordings), ".parquet"):
            print(f"label_region_report: removed {paths.REGION_LABELS_DIR}/{name}.parquet")
        prune_folder(ctx.path(paths.REGION_STATS), set(recordings), ".json")
        if not per:
            raise ValueError("params.yaml: `data.recordings` is empty: nothing to label")
        out = pl.concat(
            [
                pl.read_parquet(ctx.path(paths.per_recording(paths.REGION_LABELS_FILE, r)))
                for r in per
            ]
        ).rechunk()
        stats = sum_stats(list(per.values()))
        n = len(stats["regions"])
    else:
        out, stats, n = _label(ctx, ctx.path(paths.SYNC_POINTS))
    write_parquet(out, ctx.path(paths.REGION_LABELS))
    write_json(stats, ctx.path(paths.REGION_REPORT))
    print(
        f"label_region: {stats['labelled']} of {stats['returns']} returns labelled by {n} region(s)"
    )


def main(argv: list[str] | None = None) -> None:
    stage_main(
        "label_region", __doc__, run, argv, uses_campaign=True, add_arguments=add_part_arguments
    )


if __name__ == "__main__":
    main()
