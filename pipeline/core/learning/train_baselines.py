"""The paper's point-wise baselines, Random Forest and XGBoost (stage `train_baselines`).

Both see each return's own inputs (`baselines.features`, default the default PointNet's; and,
as a second row named PAPER_BASELINES, the paper's five: x, y, z, power, doppler), scaled as
for PointNet, and nothing of its window. Training rows are the returns of the packed training
samples (processed/windows/train), each counted once per sample it is packed in:
- a return repeated inside one sample by Algorithm 1's cyclic padding counts once, because that
  repetition is an artefact of the fixed tensor size (a lone return in a sparse window would
  otherwise weigh 256 times as much as a return in a full window);
- a return in several samples (the oversampled copies of airplane windows, possibly jittered)
  counts once per copy, so the baselines get the same class balance after oversampling as
  PointNet does.
A seeded uniform subsample caps the rows at `max_train_points` for speed.

"""

from __future__ import annotations

import numpy as np

from pipeline.core.base.schema import CLASS_NAMES, FEATURES, NUM_CLASSES
from pipeline.core.dataset.samples import WindowMeta

N_JOBS = 2


def sample_unique_mask(point_index: np.ndarray) -> np.ndarray:
    """(N, P) bool: True at the first occurrence of each point_index within its sample."""
    order = np.argsort(point_index, axis=1, kind="stable")
    srt = np.take_along_axis(point_index, order, axis=1)
    first_sorted = np.ones_like(srt, dtype=bool)
    first_sorted[:, 1:] = srt[:, 1:] != srt[:, :-1]
    mask = np.zeros_like(first_sorted)
    np.put_along_axis(mask, order, first_sorted, axis=1)
    return mask


def training_points(
    features: np.ndarray, labels: np.ndarray, point_index: np.ndarray, max_points: int, seed: int
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Per-point rows (M, 5) float32 and labels (M,) for the baselines, plus counts."""
    mask = sample_unique_mask(point_index)
    x = features[mask]
    y = labels[mask].astype(np.int64)
    counts = {"packed_points": int(labels.size), "rows_unique_per_sample": int(y.size)}
    if y.size > max_points:
        rng = np.random.default_rng(seed)
        keep = np.sort(rng.choice(y.size, size=max_points, replace=False))
        x, y = x[keep], y[keep]
    counts["rows_used"] = int(y.size)
    counts["rows_per_class"] = {
        n: int(c) for n, c in zip(CLASS_NAMES, np.bincount(y, minlength=NUM_CLASSES))
    }
    return np.ascontiguousarray(x, dtype=np.float32), y, counts


def fit_random_forest(x: np.ndarray, y: np.ndarray, p):
    from sklearn.ensemble import RandomForestClassifier

    rf = RandomForestClassifier(
        n_estimators=p.n_estimators,
        max_depth=p.max_depth,
        min_samples_leaf=p.min_samples_leaf,
        n_jobs=N_JOBS,
        random_state=p.seed,
    )
    rf.fit(x, y)
    return rf


def fit_xgboost(x: np.ndarray, y: np.ndarray, p):
    import xgboost as xgb

    # xgb.train with num_class fixed, so a class absent from training keeps its column.
    booster = xgb.train(
        {
            "objective": "multi:softprob",
            "num_class": NUM_CLASSES,
            "tree_method": "hist",
            "max_depth": p.max_depth,
            "eta": p.learning_rate,
            "nthread": N_JOBS,
            "seed": p.seed,
            "eval_metric": "mlogloss",
        },
        xgb.DMatrix(x, label=y, nthread=N_JOBS),
        num_boost_round=p.n_estimators,
    )
    return booster


def baseline_meta(
    name: str,
    meta: WindowMeta,
    params: dict,
    counts: dict,
    features: tuple[str, ...] = FEATURES,
    scale: list[float] | None = None,
    kind: str | None = None,
) -> dict:
    """meta.json of a baseline model directory (window and scale copied from the windows;
    `baselines.features` beyond the paper's: their names and scales). ``kind``: the
    baseline's kind where the name is not it (the paper row: random_forest_paper)."""
    return {
        "name": name,
        "kind": kind or name,
        "class_names": list(CLASS_NAMES),
        "features": list(features),
        "scale": [float(s) for s in (meta.scale if scale is None else scale)],
        "window": meta.window(),
        "power_kind": meta.power_kind,
        "params": params,
        "training_rows": counts,
    }


# Fit function of each baseline in core.base.registry.BASELINES.
FITTERS = {"random_forest": fit_random_forest, "xgboost": fit_xgboost}


def fit_baselines(
    train, meta: WindowMeta, p, extra_meta_path, where: str, log=print, paper_row: bool = False
):
    """The train_baselines stage's fits, in BASELINES order: yields (name, fitted model,
    its meta.json dict). ``train``: the packed training samples (core.dataset.samples.load_samples
    of processed/windows/train, with their point_index); `baselines.features` (``p``)
    beyond the paper's five are selected with the campaign's scale (``extra_meta_path``).
    ``paper_row``: then the same kinds again on the paper's five inputs, named
    PAPER_BASELINES (the stage's second row; the studies' runs skip it).
    The stage saves each model; the direct runner (core.evaluation.sweep) saves and scores it."""
    import time

    from pipeline.core.base.registry import BASELINES, PAPER_BASELINES, PAPER_ROW_FEATURES
    from pipeline.core.dataset.features import input_scale, load_extra_meta, resolve_features

    if p.features is None:
        raise ValueError(
            "baselines.features is unset (null: the PointNet's inputs); resolve it with "
            "params.baseline_features(baselines, train) before fitting"
        )
    if not train.shards.has("point_index"):
        raise ValueError(f"{where}: no `point_index` array (rerun the window stage)")
    rows = [(p.features, BASELINES)]
    if paper_row:
        rows.append((PAPER_ROW_FEATURES, PAPER_BASELINES))
    for spec, names in rows:
        features = resolve_features(spec)
        scale = None
        if features != FEATURES:
            extra_meta = load_extra_meta(extra_meta_path)
            scale = input_scale(meta.scale, (extra_meta or {}).get("scale"), features)
            train.select(features, scale)
        elif tuple(train.names) != FEATURES:
            # back to the paper's five after a row on more inputs
            train.select(FEATURES, meta.scale)
        for kind, name in zip(BASELINES, names):
            sub = getattr(p, kind)
            x, y, counts = training_points(
                train.features,
                train.labels,
                train.shards.column("point_index"),
                sub.max_train_points,
                sub.seed,
            )
            t0 = time.perf_counter()
            model = FITTERS[kind](x, y, sub)
            took = time.perf_counter() - t0
            log(f"train_baselines: {name} fitted on {y.size} rows of {features} in {took:.1f} s")
            del x, y
            yield (
                name,
                model,
                baseline_meta(name, meta, sub.model_dump(), counts, features, scale, kind),
            )
