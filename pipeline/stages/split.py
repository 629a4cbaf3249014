"""Stage `split`, per recording: whole time blocks to train or validation, stratified, guarded.

Each recording (`--recording NAME`, recordings/<NAME>/dvc.yaml) is cut into contiguous blocks
of `split.block_s` seconds (whole windows) and its blocks are assigned whole by a seeded
search for a stratified 75/25 split with every class in both; the validation windows next to
a training block are a guard gap, dropped and counted (pipeline.core.dataset.split). The seed is
a hash of `split.seed` and the recording's name: adding a flight never moves another
flight's windows. The campaign-wide `window` stage then checks the campaign as a whole and
writes the report. Without a flag: every labelled recording.

Outputs: processed/split/<recording>.parquet (one row per non-empty window; row_start counts
within the recording's labelled points), processed/stats/split/<recording>.json.
"""

from __future__ import annotations

import argparse

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.files import file_entry, write_json, write_parquet
from pipeline.core.dataset.points import labelled_recordings, read_recording_points
from pipeline.core.dataset.split import split_recording, window_table


def run_recording(ctx: StageContext, rec: str) -> None:
    params = ctx.params
    src = ctx.path(paths.per_recording(paths.LABELED_POINTS_FILE, rec))
    points = read_recording_points(src, rec, ["label"])
    table, summary = split_recording(
        window_table(points, params.window.length_ms), params.split, params.window.length_ms
    )
    out = ctx.path(paths.per_recording(paths.SPLIT_FILE, rec))
    write_parquet(table, out)
    write_json(
        {"summary": summary, "file": file_entry(out)},
        ctx.path(paths.per_recording(paths.SPLIT_STATS_FILE, rec)),
    )
    counts = dict(zip(*table["split"].value_counts(sort=True).to_dict(as_series=False).values()))
    print(
        f"split@{rec}: {summary['blocks']} blocks of {summary['block_s']} s "
        f"({summary['val_blocks']} validation); windows {counts}"
        + ("" if summary["stratified"] else " (not stratified on its own)")
    )


def run(ctx: StageContext) -> None:
    for rec in labelled_recordings(ctx.path(paths.LABELED_POINTS), ctx.args.recording):
        run_recording(ctx, rec)


def _args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--recording", metavar="NAME", help="this recording's split only")


def main(argv: list[str] | None = None) -> None:
    stage_main("split", __doc__, run, argv, add_arguments=_args)


if __name__ == "__main__":
    main()
