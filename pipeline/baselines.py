"""Stage `train_baselines`: the paper's point-wise baselines, Random Forest and XGBoost.

Both see each return's own 5 features (x, y, z, power, doppler, scaled as for PointNet; or
`baselines.features`, as train.features) and nothing of its window; training rows are the
returns of the packed training samples, each counted once per sample
(pipeline.core.baselines). Models are saved in formats that run no code on load: the Random
Forest with skops, XGBoost as UBJSON.

Outputs: models/random_forest/{model.skops, meta.json}, models/xgboost/{model.ubj, meta.json}.
"""

from __future__ import annotations

import time

from pipeline.core import paths
from pipeline.core.baselines import FITTERS, baseline_meta, training_points
from pipeline.core.cli import StageContext, stage_main
from pipeline.core.features import input_scale, load_extra_meta, resolve_features
from pipeline.core.io import check_complete
from pipeline.core.model_io import save_baseline
from pipeline.core.registry import BASELINES
from pipeline.core.samples import load_samples, load_window_meta
from pipeline.core.schema import FEATURES


def run(ctx: StageContext) -> None:
    check_complete(ctx.path(paths.WINDOWS_DIR), "window")
    meta = load_window_meta(ctx.path(paths.WINDOWS_META))
    train_path = ctx.path(paths.WINDOWS_TRAIN)
    train = load_samples(train_path)
    if not train.shards.has("point_index"):
        raise ValueError(f"{train_path}: no `point_index` array (rerun the window stage)")
    # baselines.features (default the paper's five, as before; pipeline.core.features)
    features = resolve_features(ctx.params.baselines.features)
    scale = None
    if features != FEATURES:
        extra_meta = load_extra_meta(ctx.path(paths.WINDOWS_EXTRA_META))
        scale = input_scale(meta.scale, (extra_meta or {}).get("scale"), features)
        train.select(features, scale)
    for name in BASELINES:
        sub = getattr(ctx.params.baselines, name)
        x, y, counts = training_points(
            train.features,
            train.labels,
            train.shards.column("point_index"),
            sub.max_train_points,
            sub.seed,
        )
        t0 = time.perf_counter()
        model = FITTERS[name](x, y, sub)
        print(
            f"train_baselines: {name} fitted on {y.size} rows in {time.perf_counter() - t0:.1f} s"
        )
        save_baseline(
            name,
            model,
            baseline_meta(name, meta, sub.model_dump(), counts, features, scale),
            ctx.path(paths.model_dir(name)),
        )


def main(argv: list[str] | None = None) -> None:
    stage_main("train_baselines", __doc__, run, argv)


if __name__ == "__main__":
    main()
