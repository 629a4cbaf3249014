"""Typed, validated ``params.yaml``: one section per stage, one clear error per bad key.

Each stage reads its own section: ``load_params().gate.epsilon_m``. Unknown keys are
errors (a typo in a sweep must not silently fall back to a default).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from pipeline.core.base.feature_names import resolve_features
from pipeline.core.base.names import name_problem
from pipeline.core.base.registry import EVALUATED_MODELS, POINTNET_VARIANTS
from pipeline.core.base.schema import CLASS_NAMES, LABEL_SOURCES
from pipeline.core.base.yaml_safe import YamlError, load_yaml

# Bump when a check is added that can reject a params.yaml the previous version accepted:
# check_params writes it into its (otherwise constant) output.
SCHEMA_VERSION = 2


class _Section(BaseModel):
    # strict: `points: true` is not 1 and `max_epochs: "4"` is not 4; an int is still a float.
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True, allow_inf_nan=False)


def _min_le_max(lo_name: str, lo, hi_name: str, hi) -> None:
    if lo is not None and hi is not None and lo > hi:
        raise ValueError(f"`{lo_name}` ({lo}) must be <= `{hi_name}` ({hi})")


class DataParams(_Section):
    campaign: str = "raw/simulated"
    # The campaign's recordings (radar/<name>.mcap stems), sorted: each has its stages in
    # recordings/<name>/dvc.yaml, which DVC must find when it builds the DAG, before the
    # campaign exists. check_inputs refuses a list that disagrees with radar/ (or with those
    # files); `python -m pipeline.tools.recordings --write` rewrites both from the campaign.
    recordings: list[str] = Field(default_factory=list)

    @field_validator("recordings")
    @classmethod
    def _plain_names(cls, v: list[str]) -> list[str]:
        bad = [f"{n!r} {name_problem(n)}" for n in v if name_problem(n)]
        if bad:
            raise ValueError(f"recording name(s) are not plain file names: {'; '.join(bad)}")
        return v


class SimulateParams(_Section):
    profile: Literal["paper", "tiny", "x10"] = "paper"
    # The flights (tracks, timings, clutter draws) and the airfield they fly at: site 0 is
    # Strathaven, every other number draws another airfield (pipeline.core.simulator.site).
    seed: int = Field(default=0, ge=0)
    site: int = Field(default=0, ge=0, le=1_000_000)
    out: str = "raw/simulated"
    # Fraction of Mini / infrastructure points a careful human labeller misses.
    manual_miss_rate: float = Field(default=0.01, ge=0.0, le=1.0)
    # Radar computer clock offset written into campaign.yaml (UTC = stamp + offset).
    radar_clock_offset_s: float = 0.0
    # Target (M300) log clock offset injected into the logs, *not* written into
    # campaign.yaml: what sync.estimate_offset must recover.
    target_clock_offset_s: float = Field(default=0.0, ge=-5.0, le=5.0)
    # Per-flight latency of the target's logged GNSS fix, drawn uniformly in [min, max] s.
    # A constant latency is indistinguishable from a clock offset: sync's estimate recovers
    # (target_clock_offset_s - latency); simulation.json reports both.
    # (strict=False: YAML gives a list, not a tuple; booleans are refused below.)
    target_log_latency_s: tuple[float, float] = Field(default=(0.05, 0.25), strict=False)

    @field_validator("target_log_latency_s", mode="before")
    @classmethod
    def _latency_numbers(cls, v):
        if isinstance(v, (list, tuple)) and any(isinstance(x, (bool, str)) for x in v):
            raise ValueError(f"expected two numbers [min, max], got {list(v)}")
        return v

    @field_validator("target_log_latency_s")
    @classmethod
    def _latency_range(cls, v: tuple[float, float]) -> tuple[float, float]:
        if v[0] > v[1]:
            raise ValueError(f"min ({v[0]}) must be <= max ({v[1]}), got {list(v)}")
        if not (0.0 <= v[0] <= v[1] <= 2.0):
            raise ValueError(f"expected [min, max] with 0 <= min <= max <= 2, got {list(v)}")
        return v

    # Scale the profile's flight time (1.0 = the profile as designed); > 0.
    duration_scale: float = Field(default=1.0, gt=0.0)


class IngestParams(_Section):
    # A frame whose header.stamp is further than this from its MCAP log_time is an error
    # (unless campaign.yaml says `radar.stamp: log_time`).
    max_stamp_skew_s: float = Field(default=5.0, gt=0.0)


class SyncParams(_Section):
    max_gap_s: float = Field(default=1.0, gt=0.0)
    estimate_offset: bool = False
    offset_search_s: float = Field(default=1.5, gt=0.0)


class GateParams(_Section):
    """The GPS gate (the paper's inequality 1), shared by label_gps and sync's offset search."""

    range_accuracy_m: float = Field(default=0.3, ge=0.0)
    azimuth_accuracy_deg: float = Field(default=1.0, ge=0.0)
    elevation_accuracy_deg: float = Field(default=1.0, ge=0.0)
    epsilon_m: float = Field(default=1.5, ge=0.0)


class LabelRegionParams(_Section):
    pass


class MergeLabelsParams(_Section):
    # manual_box first: boxes are the reviewer's corrections (docs/GUIDE.md "Reviewing labels").
    precedence: list[str] = ["manual_box", "manual", "auto_gps", "region"]

    @field_validator("precedence")
    @classmethod
    def _sources(cls, v: list[str]) -> list[str]:
        allowed = [s for s in LABEL_SOURCES if s != "default"]
        bad = [s for s in v if s not in allowed]
        if bad or len(set(v)) != len(v):
            raise ValueError(f"precedence must list distinct sources from {allowed}, got {v}")
        return v


class CharacteriseParams(_Section):
    min_returns: int = Field(default=50, ge=1)
    range_bin_m: float = Field(default=5.0, gt=0.0)
    angle_bin_deg: float = Field(default=5.0, gt=0.0)
    # Most returns of one class drawn in a bird's-eye view (deterministic thinning beyond).
    plot_max_points: int = Field(default=50_000, ge=1)


class SplitParams(_Section):
    block_s: float = Field(default=10.0, gt=0.0)
    val_fraction: float = Field(default=0.25, gt=0.0, lt=1.0)
    seed: int = Field(default=0, ge=0)
    # Shortest block tried when `block_s` blocks cannot be stratified (short campaigns).
    min_block_s: float = Field(default=1.0, gt=0.0)
    # Windows of a validation block dropped next to a training block (leak guard).
    guard_windows: int = Field(default=1, ge=1)
    # Every class's validation share of its returns must lie in [class_val_min, class_val_max].
    class_val_min: float = Field(default=0.15, ge=0.0, le=1.0)
    class_val_max: float = Field(default=0.35, ge=0.0, le=1.0)
    search_candidates: int = Field(default=1024, ge=1)
    # false: use the best assignment found even if it misses the bounds (reported).
    require_stratified: bool = True

    @model_validator(mode="after")
    def _bounds(self) -> SplitParams:
        _min_le_max("class_val_min", self.class_val_min, "class_val_max", self.class_val_max)
        if self.min_block_s > self.block_s:
            raise ValueError(
                f"`min_block_s` ({self.min_block_s}) must be <= `block_s` ({self.block_s}): "
                "blocks start at block_s and are shortened down to min_block_s only when a "
                "short campaign cannot be stratified; lower min_block_s or raise block_s"
            )
        return self


class OversampleParams(_Section):
    airplane_fraction: float = Field(default=0.02, ge=0.0, lt=1.0)
    seed: int = Field(default=0, ge=0)
    # Small augmentations of replicated windows (0 disables).
    jitter_m: float = Field(default=0.0, ge=0.0)
    power_jitter_db: float = Field(default=0.0, ge=0.0)


class WindowParams(_Section):
    length_ms: float = Field(default=200.0, gt=0.0)
    points: int = Field(default=256, ge=1)
    seed: int = Field(default=0, ge=0)
    # Feature scale = this percentile of |value| over the training returns (no shift).
    scale_percentile: float = Field(default=99.0, gt=0.0, le=100.0)
    # samples per window shard at most (pipeline.core.dataset.shards; a shard is one recording's)
    shard_samples: int = Field(default=2048, ge=1)


# `train.preset`: named configurations of the keys below. A key that params.yaml (or `-S`)
# leaves null takes the preset's value; a key set there wins. `paper` is the paper's
# configuration (and each key's default when params.yaml has no preset); `tuned` is the
# default, chosen by the studies of reports/studies/ (default_seeds: its three seeds).
TRAIN_PRESETS: dict[str, dict[str, object]] = {
    "paper": {
        "model": "one_tnet",
        "features": "paper",
        "lr_schedule": "constant",
        "max_epochs": 4,
        "class_weights": "none",
    },
    "tuned": {
        "model": "one_tnet_half",
        "features": "paper+revisits",
        "lr_schedule": "cosine",
        "max_epochs": 5,
        "class_weights": "inverse_sqrt",
    },
}
PRESET_KEYS = tuple(TRAIN_PRESETS["paper"])  # every preset sets the same keys (a test checks)
_PAPER = TRAIN_PRESETS["paper"]


def preset_filled(train: dict) -> dict:
    """A raw `train` section with every key it leaves null (or out) that its preset sets
    filled from the preset (no preset: `paper`; an unknown one fills nothing)."""
    train = train or {}
    preset = TRAIN_PRESETS.get(train.get("preset") or "paper", {})
    return {**train, **{k: v for k, v in preset.items() if train.get(k) is None}}


def train_preset_value(train: dict, key: str):
    """`train.<key>` of a raw (unvalidated) params section as the train stage runs it (for
    readers of `dvc exp show` params)."""
    return preset_filled(train).get(key)


class TrainParams(_Section):
    preset: Literal[tuple(TRAIN_PRESETS)] = "paper"
    model: Literal[POINTNET_VARIANTS] = _PAPER["model"]
    lr: float = Field(default=1e-3, gt=0.0)
    batch_size: int = Field(default=32, ge=1)
    max_epochs: int = Field(default=_PAPER["max_epochs"], ge=1)  # paper: ~320 steps per epoch
    patience: int = Field(default=2, ge=1)
    # loss weight per class from the class counts of the training samples' points, as packed
    # (repeats counted; training.class_weights)
    class_weights: Literal["none", "inverse_sqrt", "inverse"] = _PAPER["class_weights"]
    seed: int = Field(default=0, ge=0)
    # auto: bf16 where the CPU has AMX/AVX512-BF16 (or CUDA), else fp32 (core.learning.runtime)
    precision: Literal["auto", "bf16", "fp32"] = "auto"
    threads: int = Field(default=2, ge=1)
    # torch.compile the training step (runs of >= 500 steps); falls back to eager on failure
    compile: bool = True
    # Options beyond the paper (each class default = the paper's behaviour; params.yaml's
    # preset picks the tuned one; pipeline.core.dataset.features / augment):
    # model inputs: a set name (feature_names.FEATURE_SETS: paper, paper+height, paper+revisits,
    # paper+height+revisits, all, ...) or a list of names from feature_names.ALL_FEATURES
    features: str | list[str] = _PAPER["features"]
    # class-balanced sampling of samples: each epoch draws N samples with replacement,
    # P(sample) ~ mean class weight of its returns (none: every sample once, shuffled)
    sampling: Literal["none", "inverse_sqrt", "inverse"] = "none"
    # augmentation of training batches (seeded): rotation about the radar's z axis by a
    # uniform angle in +-aug_rotate_deg, Gaussian jitter of x, y, z (metres), return dropout
    aug_rotate_deg: float = Field(default=0.0, ge=0.0, le=180.0)
    aug_jitter_m: float = Field(default=0.0, ge=0.0)
    aug_dropout: float = Field(default=0.0, ge=0.0, lt=1.0)
    # learning-rate schedule over max_epochs (per step): constant | cosine | onecycle
    lr_schedule: Literal["constant", "cosine", "onecycle"] = _PAPER["lr_schedule"]

    @model_validator(mode="before")
    @classmethod
    def _fill_from_preset(cls, data):
        if not isinstance(data, dict):
            return data
        preset = data.get("preset", "paper")
        if preset not in TRAIN_PRESETS:
            raise ValueError(
                f"`preset`: expected one of {sorted(TRAIN_PRESETS)}, got {preset!r} "
                f"(it fills {', '.join(PRESET_KEYS)} where they are null)"
            )
        return preset_filled(data)

    @field_validator("features")
    @classmethod
    def _known_features(cls, v):
        resolve_features(v)
        return v

    @model_validator(mode="after")
    def _rotation_needs_paper_xy(self) -> TrainParams:
        feats = resolve_features(self.features)
        if self.aug_rotate_deg > 0 and not {"x", "y"} <= set(feats):
            raise ValueError("`aug_rotate_deg` > 0 rotates x and y: `features` must include both")
        return self

    # processes per node (GPUs on CUDA) and nodes: > 1 in all runs DistributedDataParallel
    # under torchrun (core.learning.distributed); batch_size is the global batch, split over them
    devices: int = Field(default=1, ge=1)
    nodes: int = Field(default=1, ge=1)

    @model_validator(mode="after")
    def _world(self) -> TrainParams:
        world = self.devices * self.nodes
        if world > 1 and (self.batch_size % world or self.batch_size // world < 2):
            raise ValueError(
                f"`batch_size` ({self.batch_size}) is the global batch, split over "
                f"`devices` x `nodes` = {world} processes: it must be a multiple of {world} "
                f"with at least 2 samples per process (BatchNorm), e.g. {2 * world}"
            )
        if world > 1 and self.sampling != "none":
            raise ValueError(
                f"`sampling: {self.sampling}` runs in one process only (the ranks' shares of a "
                "batch come from one shuffled permutation); use `class_weights` for a "
                "class-balanced loss with several processes"
            )
        return self


# Keys added after the first release: left out of a model's meta.json `train_params` while at their
# defaults, so the default model directory keeps its bytes.
TRAIN_KEYS_V15 = (
    "features",
    "sampling",
    "aug_rotate_deg",
    "aug_jitter_m",
    "aug_dropout",
    "lr_schedule",
    "devices",  # distributed training: one process by default
    "nodes",
)


def train_params_dump(p: TrainParams) -> dict:
    """The resolved keys (the preset's name is left out: its values are there)."""
    d = p.model_dump()
    d.pop("preset")
    default = TrainParams()
    for k in TRAIN_KEYS_V15:
        if d[k] == getattr(default, k):
            d.pop(k)
    return d


class RandomForestParams(_Section):
    n_estimators: int = Field(default=100, ge=1)
    max_depth: int | None = Field(default=20, ge=1)  # null: grow until leaves are pure
    min_samples_leaf: int = Field(default=1, ge=1)
    max_train_points: int = Field(default=300_000, ge=1)
    seed: int = Field(default=0, ge=0)


class XGBoostParams(_Section):
    n_estimators: int = Field(default=100, ge=1)
    max_depth: int = Field(default=8, ge=1)
    learning_rate: float = Field(default=0.2, gt=0.0)
    max_train_points: int = Field(default=300_000, ge=1)
    seed: int = Field(default=0, ge=0)


class BaselinesParams(_Section):
    random_forest: RandomForestParams = RandomForestParams()
    xgboost: XGBoostParams = XGBoostParams()
    # the baselines' inputs (values as train.features); null: the PointNet's (baseline_features)
    features: str | list[str] | None = None

    @field_validator("features")
    @classmethod
    def _known_features(cls, v):
        if v is not None:
            resolve_features(v)
        return v


def baseline_features(baselines: BaselinesParams, train: TrainParams) -> str | list[str]:
    """The baselines' inputs: `baselines.features`, or where it is null the PointNet's own
    (train.features as its preset fills it), so that the comparison measures the model and
    not the inputs."""
    return train.features if baselines.features is None else baselines.features


class EvaluateParams(_Section):
    range_bins_m: list[float] = [0, 10, 20, 30, 40, 60, 80, 100, 150]
    bev_recording: str | None = None  # default: the validation recording with most classes
    # Range bins with fewer returns of a class than this are drawn hollow and not used to say
    # how far a class is seen.
    range_min_support: int = Field(default=20, ge=1)
    # Rows in reports/plots/confusion_<model>.csv: null = one per scored return (the contract);
    # a number thins the rows in proportion per cell (dvc plots HTML grows ~400 B per row).
    confusion_plot_max_rows: int | None = Field(default=20000, ge=100)

    @field_validator("range_bins_m")
    @classmethod
    def _bins(cls, v: list[float]) -> list[float]:
        if len(v) < 2:
            raise ValueError(f"expected at least 2 bin edges, got {v}")
        if v[0] < 0:
            raise ValueError(f"bin edges are ranges in metres, >= 0; got {v}")
        bad = [i for i in range(1, len(v)) if not v[i] > v[i - 1]]
        if bad:
            i = bad[0]
            raise ValueError(
                f"bin edges must be strictly increasing: edge {i} ({v[i]}) is not greater "
                f"than edge {i - 1} ({v[i - 1]}); got {v}"
            )
        return v


# The flights of the unseen-site campaigns: seed SITE_FLIGHT_SEED_BASE + site, apart from
# the training seed and generalise.seeds (new airfield, new flights).
SITE_FLIGHT_SEED_BASE = 1000


class GeneraliseParams(_Section):
    """Unseen flights and airfields: the trained models scored, without retraining, on
    campaigns simulated with these seeds (same `simulate` profile, settings and site, flight
    time scaled), on campaigns simulated at these other sites (`simulate.site` = each, new
    flights: seed SITE_FLIGHT_SEED_BASE + site), and on the unseen campaigns of `campaigns`
    (the user's own, scored against their labels).

    The simulated protocols are about the simulator's radar and world: they run only for a
    simulated `data.campaign` (check_inputs refuses seeds and sites with any other campaign;
    `python -m pipeline.tools.recordings --write --campaign DIR` empties them). All three
    lists empty: generalise is off (reports/generalisation says so, metrics.json holds no
    such scores)."""

    seeds: list[int] = Field(default=[1, 2])
    # Other airfields (protocol `unseen_site`): a campaign simulated at each site number.
    sites: list[int] = Field(default=[1, 2])
    # Unseen campaigns of the user's (folders like data.campaign, e.g. raw/other-day), each
    # labelled by the training chain's stage modules and scored against its own labels.
    campaigns: list[str] = Field(default_factory=list)
    # Scales the unseen campaigns' flight time on top of simulate.duration_scale (cost bound).
    duration_scale: float = Field(default=0.25, gt=0.0)

    @field_validator("seeds")
    @classmethod
    def _seeds(cls, v: list[int]) -> list[int]:
        if any(s < 0 for s in v) or len(set(v)) != len(v):
            raise ValueError(f"expected distinct seeds >= 0, got {v}")
        return v

    @field_validator("sites")
    @classmethod
    def _sites(cls, v: list[int]) -> list[int]:
        if any(s < 0 or s > 1_000_000 for s in v) or len(set(v)) != len(v):
            raise ValueError(f"expected distinct site numbers 0 .. 1000000, got {v}")
        return v

    @field_validator("campaigns")
    @classmethod
    def _campaigns(cls, v: list[str]) -> list[str]:
        plain = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._/-]*$")
        bad = [c for c in v if not plain.match(c) or ".." in c.split("/")]
        if bad or len(set(v)) != len(v):
            raise ValueError(
                f"expected distinct plain campaign folders (e.g. raw/other-day), got {v}"
            )
        return [c.rstrip("/") for c in v]


class TrackAlertParams(_Section):
    """Alert levels of a confirmed track (core.tracking.cpa.alert_level): warning when its
    closest approach to the host is within warning_cpa_m in at most warning_tcpa_s, caution
    likewise, advisory inside advisory_range_m."""

    warning_cpa_m: float = Field(default=20.0, gt=0.0)
    warning_tcpa_s: float = Field(default=10.0, gt=0.0)
    caution_cpa_m: float = Field(default=50.0, gt=0.0)
    caution_tcpa_s: float = Field(default=20.0, gt=0.0)
    advisory_range_m: float = Field(default=100.0, gt=0.0)

    @model_validator(mode="after")
    def _ordered(self) -> TrackAlertParams:
        _min_le_max("warning_cpa_m", self.warning_cpa_m, "caution_cpa_m", self.caution_cpa_m)
        _min_le_max("warning_tcpa_s", self.warning_tcpa_s, "caution_tcpa_s", self.caution_tcpa_s)
        return self


class TracksParams(_Section):
    """Stage `track` and `predict --tracks`: detections, tracker, evaluation."""

    model: str = "pointnet"  # whose predictions are tracked (a registry name)
    hazard_classes: list[str] = ["m300", "airplane", "mini"]
    # DBSCAN on (e, n, u, doppler_scale_s * doppler): eps in metres, core points
    eps_m: float = Field(default=4.0, gt=0.0)
    doppler_scale_s: float = Field(default=0.5, ge=0.0)
    min_returns: int = Field(default=1, ge=1)
    # class -> returns, for a class whose detections must hold more (or may hold fewer): lone
    # returns the model calls airplane are mostly far clutter
    min_returns_by_class: dict[str, int] = {"airplane": 2}
    # obstacle map: voxels of infrastructure returns
    obstacle_voxel_m: float = Field(default=5.0, gt=0.0)
    obstacle_min_returns: int = Field(default=3, ge=1)
    # the constant-velocity EKF and the association
    accel_sigma_mps2: float = Field(default=3.0, gt=0.0)
    pos_sigma_m: float = Field(default=1.5, gt=0.0)
    vr_sigma_mps: float = Field(default=0.5, gt=0.0)
    init_speed_sigma_mps: float = Field(default=20.0, gt=0.0)
    gate_chi2: float = Field(default=16.0, gt=0.0)
    confirm_m: int = Field(default=3, ge=1)
    confirm_n: int = Field(default=5, ge=1)
    delete_misses: int = Field(default=5, ge=1)
    # a gap between windows longer than this (validation blocks) ends every track, and the
    # evaluation scores the stretches on either side as separate sequences
    max_gap_s: float = Field(default=2.0, gt=0.0)
    # evaluation against the truth: a track or detection matches a true object within match_m;
    # the CPA error is scored at windows match_lead_s before the true closest approach
    match_m: float = Field(default=10.0, gt=0.0)
    cpa_min_lead_s: float = Field(default=3.0, ge=0.0)
    cpa_max_lead_s: float = Field(default=10.0, gt=0.0)
    # detection recall per host-object range bin (reports/tracks/recall_by_range.csv)
    range_bins_m: list[float] = [0, 25, 50, 75, 100, 150, 200, 300]
    alert: TrackAlertParams = TrackAlertParams()

    @field_validator("hazard_classes")
    @classmethod
    def _hazards(cls, v: list[str]) -> list[str]:
        bad = [c for c in v if c not in CLASS_NAMES or c in ("ground", "infrastructure")]
        if bad or not v or len(set(v)) != len(v):
            raise ValueError(
                f"expected distinct moving classes of {list(CLASS_NAMES[1:4])}, got {v}"
            )
        return v

    @field_validator("range_bins_m")
    @classmethod
    def _range_bins(cls, v: list[float]) -> list[float]:
        if len(v) < 2 or v[0] < 0 or any(b <= a for a, b in zip(v, v[1:])):
            raise ValueError(f"expected at least 2 increasing range edges >= 0 (m), got {v}")
        return v

    @field_validator("model")
    @classmethod
    def _model(cls, v: str) -> str:
        if v not in EVALUATED_MODELS:
            raise ValueError(f"expected one of {list(EVALUATED_MODELS)}, got {v!r}")
        return v

    @model_validator(mode="after")
    def _bounds(self) -> TracksParams:
        bad = {c: k for c, k in self.min_returns_by_class.items()
               if c not in self.hazard_classes or k < 1}  # fmt: skip
        if bad:
            raise ValueError(
                f"`min_returns_by_class`: expected hazard classes of {self.hazard_classes} "
                f"mapped to at least 1 return, got {bad}"
            )
        _min_le_max("confirm_m", self.confirm_m, "confirm_n", self.confirm_n)
        _min_le_max("cpa_min_lead_s", self.cpa_min_lead_s, "cpa_max_lead_s", self.cpa_max_lead_s)
        return self


class Params(_Section):
    data: DataParams = DataParams()
    simulate: SimulateParams = SimulateParams()
    ingest: IngestParams = IngestParams()
    sync: SyncParams = SyncParams()
    gate: GateParams = GateParams()
    label_region: LabelRegionParams = LabelRegionParams()
    merge_labels: MergeLabelsParams = MergeLabelsParams()
    characterise: CharacteriseParams = CharacteriseParams()
    split: SplitParams = SplitParams()
    oversample: OversampleParams = OversampleParams()
    window: WindowParams = WindowParams()
    train: TrainParams = TrainParams()
    baselines: BaselinesParams = BaselinesParams()
    evaluate: EvaluateParams = EvaluateParams()
    generalise: GeneraliseParams = GeneraliseParams()
    tracks: TracksParams = TracksParams()

    @model_validator(mode="after")
    def _unseen_seeds(self) -> Params:
        if self.simulate.seed in self.generalise.seeds:
            raise ValueError(
                f"`generalise.seeds` {self.generalise.seeds} holds `simulate.seed` "
                f"({self.simulate.seed}): that campaign is the training campaign, not an "
                "unseen one; pick other seeds"
            )
        if self.simulate.site in self.generalise.sites:
            raise ValueError(
                f"`generalise.sites` {self.generalise.sites} holds `simulate.site` "
                f"({self.simulate.site}): the training airfield is not an unseen one; pick "
                "other sites"
            )
        return self


class ParamsError(ValueError):
    """params.yaml has an unknown key or a bad value."""


def parse_params(raw: dict, source: str = "params.yaml") -> Params:
    try:
        return Params.model_validate(raw or {})
    except ValidationError as exc:
        parts = []
        for err in exc.errors():
            key = ".".join(str(p) for p in err["loc"])
            got = err.get("input")
            msg = err["msg"].removeprefix("Value error, ")
            if isinstance(got, dict) and not key:  # a check across sections: msg says it
                parts.append(msg)
            elif isinstance(got, dict):  # a check across a section's keys: the message says it
                parts.append(f"`{key}`: {msg}")
            else:
                parts.append(f"`{key}`: {msg} (got {got!r})")
        raise ParamsError(f"{source}: " + "; ".join(parts)) from None


def load_params(path: str | Path = "params.yaml") -> Params:
    path = Path(path)
    if not path.is_file():
        raise ParamsError(f"{path}: missing (run from the repository root)")
    try:
        raw = load_yaml(path)
    except YamlError as exc:
        raise ParamsError(str(exc)) from None
    if raw is not None and not isinstance(raw, dict):
        raise ParamsError(f"{path}: expected a mapping at the top level")
    return parse_params(raw or {}, str(path))


__all__ = [
    "SCHEMA_VERSION",
    "Params",
    "ParamsError",
    "load_params",
    "parse_params",
    "CLASS_NAMES",
]
