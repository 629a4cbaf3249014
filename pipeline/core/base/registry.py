"""The models the pipeline knows, named once (no torch import: params and reports use it).

A new PointNet variant: add it to POINTNET_VARIANTS (and VARIANT_DISPLAY) and its builder to
core.learning.model.BUILDERS. A new point-wise baseline: BASELINES (its paper row follows),
MODEL_DISPLAY, core.learning.train_baselines.FITTERS and core.learning.model_io's loader.
evaluate scores every directory of EVALUATED_MODELS.
"""

from __future__ import annotations

POINTNET_VARIANTS: tuple[str, ...] = ("pointnet", "one_tnet", "one_tnet_half", "no_tnet")
VARIANT_DISPLAY: dict[str, str] = {
    "pointnet": "PointNet",
    "one_tnet": "One TNet",
    "one_tnet_half": "One TNet, half width",
    "no_tnet": "No TNet",
}
# Baseline kinds; each is also the name of its model on `baselines.features`.
BASELINES: tuple[str, ...] = ("random_forest", "xgboost")
# The second row: the same kinds on the paper's five inputs, so that the comparison shows
# both what the model adds and what the inputs add.
PAPER_ROW_FEATURES = "paper"
PAPER_BASELINES: tuple[str, ...] = tuple(f"{b}_paper" for b in BASELINES)
# Kind of each baseline model name (a name is not always its kind).
BASELINE_KIND: dict[str, str] = {
    **{b: b for b in BASELINES},
    **dict(zip(PAPER_BASELINES, BASELINES)),
}
# Model directories (models/<name>) that evaluate scores, in report order.
# pointnet_pose_free is predict's fallback for a recording without a flight log: scored so
# that a user knows what labelling without the host's log costs.
POSE_FREE_MODEL = "pointnet_pose_free"
EVALUATED_MODELS: tuple[str, ...] = ("pointnet", POSE_FREE_MODEL, *BASELINES, *PAPER_BASELINES)
MODEL_DISPLAY: dict[str, str] = {
    "pointnet": "PointNet",
    POSE_FREE_MODEL: "PointNet without the host pose (predict's fallback)",
    "random_forest": "Random Forest",
    "xgboost": "XGBoost",
    "random_forest_paper": "Random Forest (paper's five inputs)",
    "xgboost_paper": "XGBoost (paper's five inputs)",
}
# Weights file of each model kind inside its directory.
WEIGHTS_FILE: dict[str, str] = {
    **{v: "model.pt" for v in POINTNET_VARIANTS},
    "random_forest": "model.skops",
    "xgboost": "model.ubj",
}
