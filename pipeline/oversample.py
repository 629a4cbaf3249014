"""Stage `oversample`: replicate training windows that hold airplane returns.

Training split only, so copies never reach validation: airplane windows get copies in a seeded
order until airplane returns are at least `oversample.airplane_fraction` of the training
returns (pipeline.core.oversampling). Copies carry the augmentation parameters the `window`
stage applies.

Outputs: processed/oversample/train_windows.parquet (one row per training sample to pack),
reports/data/oversample.json.
"""

from __future__ import annotations

from pathlib import Path

import polars as pl

from pipeline.core import paths
from pipeline.core.cli import StageContext, stage_main
from pipeline.core.io import output_dir, output_file, write_json, write_parquet
from pipeline.core.oversampling import oversample


def run(ctx: StageContext) -> None:
    windows = pl.read_parquet(output_file(ctx.path(paths.SPLIT_WINDOWS), "split"))
    samples, report = oversample(windows, ctx.params.oversample)
    with output_dir(ctx.path(paths.OVERSAMPLE_DIR), "oversample") as tmp:
        write_parquet(samples, tmp / Path(paths.TRAIN_WINDOWS).name)
    write_json(report, ctx.path(paths.OVERSAMPLE_REPORT))
    print(
        f"oversample: airplane fraction {report['airplane_fraction_before']:.4f} -> "
        f"{report['airplane_fraction_after']:.4f} with {report['copies_added']} copies"
    )


def main(argv: list[str] | None = None) -> None:
    stage_main("oversample", __doc__, run, argv)


if __name__ == "__main__":
    main()
