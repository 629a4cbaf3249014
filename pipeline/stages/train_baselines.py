"""Stage `train_baselines`: the paper's point-wise baselines, Random Forest and XGBoost.

Both see each return's own 5 features (x, y, z, power, doppler, scaled as for PointNet; or
`baselines.features`, as train.features) and nothing of its window; training rows are the
returns of the packed training samples, each counted once per sample
(pipeline.core.learning.train_baselines). Models are saved in formats that run no code on load: the
Random
Forest with skops, XGBoost as UBJSON.

Outputs: models/random_forest/{model.skops, meta.json}, models/xgboost/{model.ubj, meta.json}.
"""

from __future__ import annotations

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.files import check_complete
from pipeline.core.dataset.samples import load_samples, load_window_meta
from pipeline.core.learning.input_ranges import input_ranges
from pipeline.core.learning.model_io import save_baseline
from pipeline.core.learning.train_baselines import fit_baselines


def run(ctx: StageContext) -> None:
    check_complete(ctx.path(paths.WINDOWS_DIR), "window")
    meta = load_window_meta(ctx.path(paths.WINDOWS_META))
    train_path = ctx.path(paths.WINDOWS_TRAIN)
    # baselines.features (default the paper's five, as before; pipeline.core.dataset.features)
    train = load_samples(train_path)
    fits = fit_baselines(
        train,
        meta,
        ctx.params.baselines,
        ctx.path(paths.WINDOWS_EXTRA_META),
        str(train_path),
    )
    ranges = None  # the training inputs' quantiles and per-class ranges (predict's guard)
    for name, model, model_meta in fits:
        if ranges is None:
            ranges = input_ranges(
                train.features,
                train.labels,
                model_meta["features"],
                model_meta["scale"],
                model_meta["class_names"],
            )
        save_baseline(name, model, model_meta, ctx.path(paths.model_dir(name)), ranges)
        del model


def main(argv: list[str] | None = None) -> None:
    stage_main("train_baselines", __doc__, run, argv)


if __name__ == "__main__":
    main()
