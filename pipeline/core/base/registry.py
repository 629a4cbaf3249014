"""The models the pipeline knows, named once (no torch import: params and reports use it).

A new PointNet variant: add it to POINTNET_VARIANTS (and VARIANT_DISPLAY) and its builder to
core.learning.model.BUILDERS. A new point-wise baseline: BASELINES,
core.learning.train_baselines.FITTERS and
core.learning.model_io's loader. evaluate scores every directory of EVALUATED_MODELS.
"""

from __future__ import annotations

POINTNET_VARIANTS: tuple[str, ...] = ("pointnet", "one_tnet", "one_tnet_half", "no_tnet")
VARIANT_DISPLAY: dict[str, str] = {
    "pointnet": "PointNet",
    "one_tnet": "One TNet",
    "one_tnet_half": "One TNet, half width",
    "no_tnet": "No TNet",
}
BASELINES: tuple[str, ...] = ("random_forest", "xgboost")
# Model directories (models/<name>) that evaluate scores, in report order.
EVALUATED_MODELS: tuple[str, ...] = ("pointnet", *BASELINES)
MODEL_DISPLAY: dict[str, str] = {
    "pointnet": "PointNet",
    "random_forest": "Random Forest",
    "xgboost": "XGBoost",
}
# Weights file of each model kind inside its directory.
WEIGHTS_FILE: dict[str, str] = {
    **{v: "model.pt" for v in POINTNET_VARIANTS},
    "random_forest": "model.skops",
    "xgboost": "model.ubj",
}
