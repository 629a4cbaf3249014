"""Stage `merge_labels`: one final label per ingested return.

Sources: ``manual`` (``<campaign>/labels/<recording>.csv``), ``manual_box``
(``<campaign>/labels/<recording>.boxes.yaml``, pipeline.core.inputs.boxes: every return inside a box
during its interval; per-box counts in dataset.json, a box labelling nothing is a warning),
``auto_gps`` (label_gps) and ``region`` (label_region); ``merge_labels.precedence`` says which
wins; a return no source labels keeps the default class ``ground`` (source ``default``). Two
sources disagreeing on a return is a conflict, counted per pair of sources. The work is
pipeline.core.labelling.merge_labels.

Outputs: processed/labeled/points/<recording>.parquet (every ingested return once, sorted by
key), reports/labels/dataset.{md,json} and, where ``<campaign>/truth/`` exists,
reports/labels/quality.{md,json}.

dvc.yaml runs it per recording (`--recording NAME`: merge_labels@NAME, its labelled points and
additive counts under processed/stats/merge_labels/) and then once for the campaign
(`--report`: merge_labels_report, the reports from the summed counts, the same bytes as a
whole-campaign run without a flag).
"""

from __future__ import annotations

import sys
from itertools import combinations
from pathlib import Path

import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, add_part_arguments, stage_main
from pipeline.core.base.files import (
    file_entry,
    finish_recordings,
    output_dir,
    read_table,
    write_json,
    write_parquet,
    write_text,
)
from pipeline.core.base.schema import KEY, LABEL_SOURCES, NUM_CLASSES
from pipeline.core.inputs.boxes import box_labels, load_campaign_boxes
from pipeline.core.labelling import label_report
from pipeline.core.labelling.merge_labels import (
    CARRIED,
    SOURCES,
    attach_positions,
    load_manual_labels,
    load_truth,
    merge_labels,
    output_columns,
    sort_by_key,
    truth_files,
    unlisted_label_files,
)


def _sources(ctx: StageContext, points, sync, index, only: set[str] | None, gps, region):
    campaign_dir = str(ctx.campaign)
    manual, manual_stats = load_manual_labels(campaign_dir, index, only)
    boxes, box_paths = load_campaign_boxes(campaign_dir)
    if only is not None:
        boxes = {r: b for r, b in boxes.items() if r in only}
    boxed = points.filter(pl.col("recording").is_in(list(boxes)))
    boxed = boxed.join(sync.select(*KEY, "t_utc_ns"), on=list(KEY), how="left")
    manual_box, box_stats, box_warnings = box_labels(boxed, boxes, box_paths)
    for w in box_warnings:
        print(f"warning: {w}", file=sys.stderr)
    sources = {"auto_gps": gps, "region": region, "manual": manual, "manual_box": manual_box}
    return sources, manual_stats, box_stats, box_warnings


def _inputs(ctx: StageContext, read, only: set[str] | None):
    """The ingested returns sorted by key with their positions, their index, the label sources
    and the label files' stats (_sources); ``read(folder, file, columns)`` reads a table: the
    campaign's folder or one recording's file."""
    points, index = sort_by_key(
        read(paths.INGEST_POINTS, paths.INGEST_POINTS_FILE, [*KEY, *CARRIED])
    )
    sync = read(paths.SYNC_POINTS, paths.SYNC_POINTS_FILE, [*KEY, "t_utc_ns", "e", "n", "u"])
    points = attach_positions(points, sync, index)
    gps = read(paths.GPS_LABELS, paths.GPS_LABELS_FILE, None)
    region = read(paths.REGION_LABELS, paths.REGION_LABELS_FILE, None)
    return points, index, *_sources(ctx, points, sync, index, only, gps, region)


def _write_reports(ctx: StageContext, dataset: dict, quality: dict) -> None:
    write_json(dataset, ctx.path(paths.DATASET_JSON))
    write_text(label_report.dataset_markdown(dataset), ctx.path(paths.DATASET_MD))
    write_json(quality, ctx.path(paths.QUALITY_JSON))
    write_text(label_report.quality_markdown(quality), ctx.path(paths.QUALITY_MD))


def run_all(ctx: StageContext) -> None:
    params, campaign_dir = ctx.params, str(ctx.campaign)

    def read(folder: str, _file: str, columns: list[str] | None) -> pl.DataFrame:
        return read_table(ctx.path(folder), columns=columns)

    points, index, sources, manual_stats, box_stats, box_warnings = _inputs(ctx, read, None)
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
    quality = label_report.quality_summary(df) if truth is not None else {"truth_available": 0}
    _write_reports(ctx, dataset, quality)
    print(
        f"merge_labels: {df.height} returns, sources {dataset['label_sources']}, "
        f"conflicts {merge_stats['conflicts']}"
    )


def run_one(ctx: StageContext, rec: str) -> None:
    """A recording's merge_labels stage: one recording's labelled points and its additive stats."""
    campaign_dir = str(ctx.campaign)

    def own(template: str) -> Path:
        f = ctx.path(paths.per_recording(template, rec))
        if not f.is_file():
            raise FileNotFoundError(f"{f}: missing; rerun `dvc repro` (its recording: {rec})")
        return f

    def read(_folder: str, file: str, columns: list[str] | None) -> pl.DataFrame:
        return pl.read_parquet(own(file), columns=columns)

    points, index, sources, manual_stats, box_stats, box_warnings = _inputs(ctx, read, {rec})
    truth = load_truth(campaign_dir, {rec})
    df, merge_stats = merge_labels(points, sources, ctx.params.merge_labels, truth, index)
    out = ctx.path(paths.per_recording(paths.LABELED_POINTS_FILE, rec))
    out.parent.mkdir(parents=True, exist_ok=True)
    write_parquet(df.select(output_columns()), out)
    stats = {
        "file": file_entry(out),
        "merge": merge_stats,
        "manual_files": manual_stats,
        "manual_box_files": box_stats,
        "warnings": box_warnings,
        "returns_without_position": int(df["e"].is_null().sum()),
        "dataset_counts": label_report.dataset_counts(df),
        "quality_counts": label_report.quality_counts(df) if truth is not None else None,
    }
    write_json(stats, ctx.path(paths.per_recording(paths.MERGE_STATS_FILE, rec)))
    print(f"merge_labels@{rec}: {df.height} returns, conflicts {merge_stats['conflicts']}")


def run_report(ctx: StageContext) -> None:
    """merge_labels_report: dataset.{md,json}, quality.{md,json} and the folder's manifest."""
    recordings = list(ctx.params.data.recordings)
    per = finish_recordings(
        ctx.root,
        paths.LABELED_POINTS,
        paths.MERGE_STATS,
        paths.MERGE_STATS_FILE,
        recordings,
        "merge_labels",
    )
    unlisted = unlisted_label_files(ctx.campaign, recordings)
    has_truth = bool(truth_files(ctx.campaign))
    stats = list(per.values())
    counts = {"recordings": {}, "label_sources": {s: [0] * NUM_CLASSES for s in LABEL_SOURCES}}
    for s in stats:
        counts = label_report.add_counts(counts, s["dataset_counts"])
    dataset = label_report.dataset_from_counts(counts)
    merge_stats = {
        "conflicts": {},
        "agreements": {},
        "labels_of_unused_sources": {},
        "precedence": list(ctx.params.merge_labels.precedence),
    }
    for key in ("conflicts", "agreements", "labels_of_unused_sources"):
        for s in stats:
            merge_stats[key] = label_report.add_counts(merge_stats[key], s["merge"][key])
    # merge_labels' order (the Markdown tables follow it; JSON files sort their keys)
    pairs = [f"{a}|{b}" for a, b in combinations(SOURCES, 2)]
    for key in ("conflicts", "agreements"):
        merge_stats[key] = {k: merge_stats[key][k] for k in pairs if k in merge_stats[key]}
    unused = merge_stats["labels_of_unused_sources"]
    merge_stats["labels_of_unused_sources"] = {k: unused[k] for k in SOURCES if k in unused}
    if has_truth:
        merge_stats["truth_rows_matching_no_return"] = unlisted["truth_rows"] + sum(
            s["merge"]["truth_rows_matching_no_return"] for s in stats
        )
    dataset.update(merge_stats)
    manual = {}
    for s in stats:
        manual.update(s["manual_files"])
    manual.update(unlisted["manual"])
    dataset["manual_files"] = {k: manual[k] for k in sorted(manual)}
    dataset["manual_box_files"] = {}
    for s in stats:
        dataset["manual_box_files"].update(s["manual_box_files"])
    dataset["warnings"] = [w for s in stats for w in s["warnings"]]
    dataset["returns_without_position"] = sum(s["returns_without_position"] for s in stats)
    if has_truth:
        q = None
        for s in stats:
            c = s["quality_counts"]
            q = c if q is None else label_report.add_counts(q, c)
        quality = label_report.quality_from_counts(q)
    else:
        quality = {"truth_available": 0}
    _write_reports(ctx, dataset, quality)
    print(
        f"merge_labels_report: {dataset['total']['returns']} returns, sources "
        f"{dataset['label_sources']}, conflicts {merge_stats['conflicts']}"
    )


def run(ctx: StageContext) -> None:
    if ctx.args.recording:
        run_one(ctx, ctx.args.recording)
    elif ctx.args.report:
        run_report(ctx)
    else:
        run_all(ctx)


def main(argv: list[str] | None = None) -> None:
    stage_main(
        "merge_labels", __doc__, run, argv, uses_campaign=True, add_arguments=add_part_arguments
    )


if __name__ == "__main__":
    main()
