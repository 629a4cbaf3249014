"""Stage `label_region`: polygon-region labelling (the paper's airplane circuit areas).

Each Feature of ``<campaign>/regions/*.geojson`` labels the returns inside its Polygon, between
``min_height_m`` and ``max_height_m`` above the ground station, with ``|doppler| >=
min_abs_doppler_mps`` and ``start_utc <= t <= end_utc`` if given (pipeline.core.regions).

Outputs: processed/labels/region.parquet (key + label), reports/labels/region.json (counts).
"""

from __future__ import annotations

from pathlib import Path

from pipeline.core import paths
from pipeline.core.campaign import load_campaign
from pipeline.core.cli import StageContext, stage_main
from pipeline.core.io import read_table, write_json, write_parquet
from pipeline.core.regions import label_region, load_regions
from pipeline.core.schema import KEY


def run(ctx: StageContext) -> None:
    campaign_dir = str(ctx.campaign)
    origin = load_campaign(campaign_dir).ground_station.origin
    regions = load_regions(campaign_dir)
    points = read_table(
        ctx.path(paths.SYNC_POINTS), columns=[*KEY, "t_utc_ns", "e", "n", "u", "doppler"]
    )
    out, stats = label_region(points, regions, origin)
    stats["files"] = sorted(str(p) for p in Path(campaign_dir, "regions").glob("*.geojson"))
    write_parquet(out, ctx.path(paths.REGION_LABELS))
    write_json(stats, ctx.path(paths.REGION_REPORT))
    print(
        f"label_region: {stats['labelled']} of {stats['returns']} returns labelled by "
        f"{len(regions)} region(s)"
    )


def main(argv: list[str] | None = None) -> None:
    stage_main("label_region", __doc__, run, argv, uses_campaign=True)


if __name__ == "__main__":
    main()
