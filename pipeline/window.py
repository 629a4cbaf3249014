"""Stage `window`: pack 200 ms windows into fixed-size samples (the paper's Algorithm 1).

Algorithm 1 (pipeline.core.packing): the moving returns (Doppler != 0) shuffled, then the
static ones, cycled to `window.points`. Features x, y, z, power, doppler in the radar frame,
scaled by the `window.scale_percentile` percentile of |value| over the training returns.
The window parameters and the feature scale travel with the data in meta.json: train,
train_baselines, evaluate and predict read them from there.

Extra inputs (pipeline.core.features: height, ego_doppler, range, time_in_window,
height_above_terrain, revisits; derived per recording by stage extra_inputs into
processed/extra_inputs) go beside the paper's as `extra` arrays, scaled like the paper's, their
scale to extra_meta.json; `train.features` picks.

Each split is written as shards (pipeline.core.shards): one recording's samples, at most
`window.shard_samples` of them, one memory-mappable .npy per array, so train, evaluate and
train_baselines read a batch or a shard at a time, never a whole split's inputs.

Outputs: processed/windows/{train,val,val_all}/ (index.json + shards), meta.json,
extra_meta.json; reports/data/window.json.
"""

from __future__ import annotations

from pathlib import Path

import polars as pl

from pipeline.core import paths
from pipeline.core.cli import StageContext, stage_main
from pipeline.core.extra_inputs import read_extras
from pipeline.core.io import output_dir, output_file, write_json
from pipeline.core.points import read_labeled_points
from pipeline.core.radar_layouts import power_kind_of
from pipeline.core.samples import WindowMeta, write_window_meta
from pipeline.core.schema import FEATURES
from pipeline.core.shards import write_split
from pipeline.core.windows import build_windows, window_extras


def run(ctx: StageContext) -> None:
    p = ctx.params.window
    split_path = ctx.path(paths.SPLIT_WINDOWS)
    points = read_labeled_points(ctx.path(paths.LABELED_POINTS), ["point", "label", *FEATURES])
    split_windows = pl.read_parquet(output_file(split_path, "split"))
    train_samples = pl.read_parquet(output_file(ctx.path(paths.TRAIN_WINDOWS), "oversample"))
    if split_windows["window_length_ms"][0] != p.length_ms:
        raise ValueError(
            f"{split_path} was cut with window.length_ms="
            f"{split_windows['window_length_ms'][0]}, params say {p.length_ms} "
            "(rerun the split stage)"
        )
    # the extra inputs first (stage extra_inputs derived them recording by recording), then
    # the packed samples
    raw_extra, extra_report = read_extras(
        ctx.path(paths.EXTRA_INPUTS), ctx.path(paths.EXTRA_INPUTS_STATS), points
    )
    arrays, scaling, report = build_windows(
        points, split_windows, train_samples, p.length_ms, p.points, p.seed, p.scale_percentile
    )
    del points
    extras, extra_meta = window_extras(
        raw_extra, extra_report, split_windows, arrays, p.scale_percentile
    )
    del raw_extra
    report["extra_features"] = {
        k: extra_meta[k]
        for k in ("features", "returns", "without_pose", "without_terrain", "scale")
    }
    with output_dir(ctx.path(paths.WINDOWS_DIR), "window") as out:
        for name, arr in arrays.items():
            index = write_split(out / name, {**arr, **extras[name]}, p.shard_samples)
            report.setdefault("shards", {})[name] = len(index["shards"])
        write_json(extra_meta, out / Path(paths.WINDOWS_EXTRA_META).name)
        meta = WindowMeta(
            length_ms=p.length_ms,
            points=p.points,
            seed=p.seed,
            features=tuple(scaling["features"]),
            scale=tuple(scaling["scale"]),
            scale_percentile=scaling["percentile"],
            fitted_on_returns=scaling["fitted_on_returns"],
            power_kind=power_kind_of(ctx.path(paths.INGEST_REPORT)),
        )
        write_window_meta(meta, out / Path(paths.WINDOWS_META).name)
    write_json(report, ctx.path(paths.WINDOW_REPORT))
    print(
        f"window: {report['samples']} samples; packed airplane fraction in train "
        f"{report['packed_airplane_fraction_train']:.4f}"
    )


def main(argv: list[str] | None = None) -> None:
    stage_main("window", __doc__, run, argv)


if __name__ == "__main__":
    main()
