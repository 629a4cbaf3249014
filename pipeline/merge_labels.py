"""Stage `merge_labels`: one final label per ingested return.

Sources: ``manual`` (``<campaign>/labels/<recording>.csv``), ``manual_box``
(``<campaign>/labels/<recording>.boxes.yaml``, pipeline.core.boxes: every return inside a box
during its interval; per-box counts in dataset.json, a box labelling nothing is a warning),
``auto_gps`` (label_gps) and ``region`` (label_region); ``merge_labels.precedence`` says which
wins; a return no source labels keeps the default class ``ground`` (source ``default``). Two
sources disagreeing on a return is a conflict, counted per pair of sources. The work is
pipeline.core.merge.

Outputs: processed/labeled/points/<recording>.parquet (every ingested return once, sorted by
key), reports/labels/dataset.{md,json} and, where ``<campaign>/truth/`` exists,
reports/labels/quality.{md,json}.
"""

from __future__ import annotations

import sys

import polars as pl

from pipeline.core import label_report, paths
from pipeline.core.boxes import box_labels, load_campaign_boxes
from pipeline.core.cli import StageContext, stage_main
from pipeline.core.io import output_dir, read_table, write_json, write_parquet, write_text
from pipeline.core.merge import (
    CARRIED,
    attach_positions,
    load_manual_labels,
    load_truth,
    merge_labels,
    output_columns,
    sort_by_key,
)
from pipeline.core.schema import KEY


def run(ctx: StageContext) -> None:
    params, campaign_dir = ctx.params, str(ctx.campaign)
    points, index = sort_by_key(read_table(ctx.path(paths.INGEST_POINTS), columns=[*KEY, *CARRIED]))
    sync = read_table(ctx.path(paths.SYNC_POINTS), columns=[*KEY, "t_utc_ns", "e", "n", "u"])
    points = attach_positions(points, sync, index)
    manual, manual_stats = load_manual_labels(campaign_dir, index)
    boxes, box_paths = load_campaign_boxes(campaign_dir)
    boxed = points.filter(pl.col("recording").is_in(list(boxes)))
    boxed = boxed.join(sync.select(*KEY, "t_utc_ns"), on=list(KEY), how="left")
    manual_box, box_stats, box_warnings = box_labels(boxed, boxes, box_paths)
    for w in box_warnings:
        print(f"warning: {w}", file=sys.stderr)
    sources = {
        "auto_gps": read_table(ctx.path(paths.GPS_LABELS)),
        "region": read_table(ctx.path(paths.REGION_LABELS)),
        "manual": manual,
        "manual_box": manual_box,
    }
    truth = load_truth(campaign_dir)
    df, merge_stats = merge_labels(points, sources, params.merge_labels, truth, index)

    cols = output_columns()
    with output_dir(ctx.path(paths.LABELED_POINTS), "merge_labels") as out_dir:
        for rec, (a, b) in index.bounds.items():
            write_parquet(df.slice(a, b - a).select(cols), out_dir / f"{rec}.parquet")

    dataset = label_report.dataset_summary(df)
    dataset.update(merge_stats)
    dataset["manual_files"] = manual_stats
    dataset["manual_box_files"] = box_stats
    dataset["warnings"] = box_warnings
    dataset["returns_without_position"] = int(df["e"].is_null().sum())
    write_json(dataset, ctx.path(paths.DATASET_JSON))
    write_text(label_report.dataset_markdown(dataset), ctx.path(paths.DATASET_MD))
    quality = label_report.quality_summary(df) if truth is not None else {"truth_available": 0}
    write_json(quality, ctx.path(paths.QUALITY_JSON))
    write_text(label_report.quality_markdown(quality), ctx.path(paths.QUALITY_MD))
    print(
        f"merge_labels: {df.height} returns, sources {dataset['label_sources']}, "
        f"conflicts {merge_stats['conflicts']}"
    )


def main(argv: list[str] | None = None) -> None:
    stage_main("merge_labels", __doc__, run, argv, uses_campaign=True)


if __name__ == "__main__":
    main()
