"""Stage `train_baselines`: the paper's point-wise baselines, Random Forest and XGBoost.

Both see each return's own inputs (`baselines.features`, as train.features; null, the
default: the PointNet's own, params.baseline_features) and nothing of its window; and again,
as a second row, on the paper's five (x, y, z, power, doppler), so that a comparison can tell
the model from its inputs. Training rows are the returns of the packed training samples, each
counted once per sample (pipeline.core.learning.train_baselines). Models are saved in formats
that run no code on load: the Random Forest with skops, XGBoost as UBJSON.

Outputs: models/random_forest/{model.skops, meta.json}, models/xgboost/{model.ubj, meta.json},
and the paper row's models/random_forest_paper, models/xgboost_paper (the same files).
"""

from __future__ import annotations

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.files import check_complete
from pipeline.core.base.params import baseline_features
from pipeline.core.dataset.samples import load_samples, load_window_meta
from pipeline.core.learning.input_ranges import input_ranges
from pipeline.core.learning.model_io import save_baseline
from pipeline.core.learning.train_baselines import fit_baselines


def run(ctx: StageContext) -> None:
    check_complete(ctx.path(paths.WINDOWS_DIR), "window")
    meta = load_window_meta(ctx.path(paths.WINDOWS_META))
    train_path = ctx.path(paths.WINDOWS_TRAIN)
    train = load_samples(train_path)
    p = ctx.params.baselines
    p = p.model_copy(update={"features": baseline_features(p, ctx.params.train)})
    fits = fit_baselines(
        train,
        meta,
        p,
        ctx.path(paths.WINDOWS_EXTRA_META),
        str(train_path),
        paper_row=True,
    )
    # the training inputs' quantiles and per-class ranges (predict's guard), per input set
    ranges: dict[tuple, dict] = {}
    for name, model, model_meta in fits:
        key = tuple(model_meta["features"])
        if key not in ranges:
            ranges[key] = input_ranges(
                train.features,
                train.labels,
                model_meta["features"],
                model_meta["scale"],
                model_meta["class_names"],
            )
        save_baseline(name, model, model_meta, ctx.path(paths.model_dir(name)), ranges[key])
        del model


def main(argv: list[str] | None = None) -> None:
    stage_main("train_baselines", __doc__, run, argv)


if __name__ == "__main__":
    main()
