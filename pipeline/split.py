"""Stage `split`: whole time blocks to train or validation, stratified, with a guard gap.

Each recording is cut into contiguous blocks of `split.block_s` seconds (whole windows) and
blocks are assigned whole by a seeded search for a stratified 75/25 split with every class in
both; the validation windows next to a training block are a guard gap, dropped and counted
(pipeline.core.splitting).

Outputs: processed/split/windows.parquet (one row per non-empty window), reports/data/split.json.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.core import paths
from pipeline.core.cli import StageContext, stage_main
from pipeline.core.io import output_dir, write_json, write_parquet
from pipeline.core.points import read_labeled_points
from pipeline.core.splitting import split_windows, window_table


def run(ctx: StageContext) -> None:
    params = ctx.params
    points = read_labeled_points(ctx.path(paths.LABELED_POINTS), ["label"])
    windows = window_table(points, params.window.length_ms)
    out, report = split_windows(windows, params.split, params.window.length_ms)
    with output_dir(ctx.path(paths.SPLIT_DIR), "split") as tmp:
        write_parquet(out, tmp / Path(paths.SPLIT_WINDOWS).name)
    write_json(report, ctx.path(paths.SPLIT_REPORT))
    shares = {
        k: (round(x, 3) if x is not None else None)
        for k, x in report["val_share_per_class"].items()
    }
    print(
        f"split: {report['blocks']['total']} blocks of {report['blocks']['block_s']} s; "
        f"windows train {report['train']['windows']} val {report['val']['windows']} "
        f"guard {report['guard']['windows']}; val share per class {shares}"
    )


def main(argv: list[str] | None = None) -> None:
    stage_main("split", __doc__, run, argv)


if __name__ == "__main__":
    main()
