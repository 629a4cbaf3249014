"""Packed samples and what travels with them: window parameters, feature scale, the model API.

- `WindowMeta`: written by the window stage beside its samples (processed/windows/meta.json)
  and copied into every model directory, so nothing downstream reads `window.*` from params.
- `Samples` (training) and `Windows` (one evaluation protocol) open a split's shards
  (pipeline.core.dataset.shards): the per-sample arrays in memory, the inputs read shard by shard.
- `Model`: what every trained model offers (PointNet variants and point-wise baselines alike).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from functools import cached_property
from pathlib import Path
from typing import Protocol

import numpy as np

from pipeline.core.base.files import write_json
from pipeline.core.base.schema import CLASS_NAMES, FEATURES, NUM_CLASSES
from pipeline.core.dataset.packing import first_occurrence
from pipeline.core.dataset.shards import ShardedInputs, SplitShards, iter_input_shards

PROTOCOLS: tuple[str, ...] = ("all_returns", "sampled")
WINDOW_KEYS = ("features", "labels", "point_index")


@dataclass(frozen=True)
class WindowMeta:
    """How the samples were cut and scaled."""

    length_ms: float
    points: int
    seed: int
    features: tuple[str, ...]
    scale: tuple[float, ...]  # scaled feature = raw / scale
    scale_percentile: float
    fitted_on_returns: int
    # What the power feature measures (campaign radar.power_kind, from ingest's report).
    power_kind: str = "power_db"

    def window(self) -> dict:
        """The window parameters as model directories record them."""
        return {"length_ms": self.length_ms, "points": self.points, "seed": self.seed}

    def scale_array(self) -> np.ndarray:
        return np.asarray(self.scale, dtype=np.float32)


def write_window_meta(meta: WindowMeta, path: str | Path) -> None:
    d = asdict(meta)
    d["features"], d["scale"] = list(meta.features), [float(s) for s in meta.scale]
    write_json(d, path)


def load_window_meta(path: str | Path) -> WindowMeta:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing (run the `window` stage first)")
    try:
        d = json.loads(path.read_text())
        meta = WindowMeta(
            length_ms=float(d["length_ms"]),
            points=int(d["points"]),
            seed=int(d["seed"]),
            features=tuple(d["features"]),
            scale=tuple(float(s) for s in d["scale"]),
            scale_percentile=float(d["scale_percentile"]),
            fitted_on_returns=int(d["fitted_on_returns"]),
            power_kind=str(d.get("power_kind", "power_db")),
        )
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: not a window meta file ({exc!r}; rerun `window`)") from None
    if list(meta.features) != list(FEATURES):
        raise ValueError(f"{path}: features {list(meta.features)} != {list(FEATURES)}")
    if len(meta.scale) != len(FEATURES):
        raise ValueError(f"{path}: scale must have {len(FEATURES)} values, got {meta.scale}")
    return meta


@dataclass
class Samples:
    # (N, P, C) float32, scaled: ShardedInputs (read from the split's shards) or in memory
    features: ShardedInputs | np.ndarray
    labels: np.ndarray  # (N, P) int64 class ids
    # the input channels (`train.features`) and their scales (None: the paper's, unknown)
    names: tuple[str, ...] = FEATURES
    scale: tuple[float, ...] | None = None
    shards: SplitShards | None = None  # where `features` come from (None: in memory)

    def select(self, features, scale) -> None:
        """Feed the model ``features`` (core.dataset.features; the extras from the shards)."""
        if not isinstance(self.features, ShardedInputs):
            raise TypeError("Samples.select needs samples read from shards (load_samples)")
        self.features = self.features.select(features)
        self.names, self.scale = tuple(features), tuple(scale)


def load_samples(path: str | Path) -> Samples:
    """Open a processed/windows split (its shards) and check the arrays train needs: labels
    in memory, the inputs read shard by shard (checked finite once here)."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: missing (run the `window` stage first)")
    shards = SplitShards(path)
    for key in ("features", "labels"):
        if not shards.has(key):
            raise ValueError(f"{path}: no `{key}` array (has {sorted(shards.arrays)})")
    f = ShardedInputs(shards)  # checks the (N, P, 5) shape
    if shards.tail("labels") != f.shape[1:2]:
        raise ValueError(
            f"{path}: labels (N, *{shards.tail('labels')}) do not match features {f.shape}"
        )
    if f.shape[0] == 0:
        raise ValueError(f"{path}: no samples")
    y = shards.column("labels")
    if y.size and (y.min() < 0 or y.max() >= NUM_CLASSES):
        raise ValueError(
            f"{path}: labels outside 0..{NUM_CLASSES - 1} (min {int(y.min())}, max {int(y.max())})"
        )
    for lo, _, x in f.iter_shards():
        if not np.isfinite(x).all():
            bad = np.argwhere(~np.isfinite(x))[0]
            raise ValueError(
                f"{path}: non-finite feature at sample {lo + bad[0]}, point {bad[1]}, "
                f"feature {FEATURES[bad[2]]}"
            )
    return Samples(f, y.astype(np.int64), shards=shards)


def load_training_samples(
    root: Path, meta: WindowMeta, features_spec
) -> tuple[Samples, Samples, tuple[str, ...], list[float]]:
    """ROOT's processed/windows train and val samples with ``features_spec`` (train.features)
    selected and scaled: the paper's scale of meta.json, the extras' of extra_meta.json.
    Returns (train, val, feature names, scale): the train stage's inputs, and the direct
    runner's (pipeline.core.evaluation.sweep)."""
    from pipeline.core.base import paths
    from pipeline.core.dataset.features import input_scale, load_extra_meta, resolve_features

    root = Path(root)
    train = load_samples(root / paths.WINDOWS_TRAIN)
    val = load_samples(root / paths.WINDOWS_VAL)
    if train.features.shape[1] != meta.points:
        raise ValueError(
            f"{root / paths.WINDOWS_TRAIN}: {train.features.shape[1]} points per sample, "
            f"{root / paths.WINDOWS_META} says {meta.points} (rerun the window stage)"
        )
    features = resolve_features(features_spec)
    extra_meta = load_extra_meta(root / paths.WINDOWS_EXTRA_META)
    scale = input_scale(meta.scale, (extra_meta or {}).get("scale"), features)
    for s in (train, val):
        s.select(features, scale)
    return train, val, features, scale


class Model(Protocol):
    """What evaluate needs of pipeline.core.learning.model_io.LoadedModel."""

    name: str
    kind: str
    class_names: list[str]
    features: list[str]
    scale: np.ndarray
    window: dict

    def predict_proba(self, features: np.ndarray) -> np.ndarray: ...


@dataclass
class Windows:
    """One protocol's windows: arrays (N, P[, 5]) plus the mask of returns that are scored."""

    protocol: str
    features: np.ndarray | ShardedInputs  # (N, P, 5) paper inputs, scaled
    labels: np.ndarray
    point_index: np.ndarray
    scored: np.ndarray  # (N, P) bool
    recording: np.ndarray  # (N,) str
    window: np.ndarray  # (N,) window id within its recording (-1 when there is none)
    source: str = ""
    # (N, P, len(EXTRA_FEATURES)) scaled extra inputs (in-memory windows)
    extra: np.ndarray | None = None

    def inputs(self, features) -> np.ndarray | ShardedInputs:
        """The model inputs for `features` (pipeline.core.dataset.features.select_inputs; from the
        shards, shard by shard, for windows read by load_windows)."""
        from pipeline.core.dataset.features import select_inputs

        if isinstance(self.features, ShardedInputs):
            return self.features.select(features)
        return select_inputs(self.features, self.extra, features, self.source)

    @property
    def n_windows(self) -> int:
        return int(self.labels.shape[0])

    # The scored returns, flat, computed once: every model scored on these windows shares them.
    @cached_property
    def scored_labels(self) -> np.ndarray:
        return self.labels[self.scored]

    @cached_property
    def scored_point_index(self) -> np.ndarray:
        return self.point_index[self.scored]


def windows_from_arrays(arrays: dict, protocol: str, source: str = "") -> Windows:
    """Validate one split's arrays and build the scored mask of its protocol."""
    where = source or protocol
    missing = [k for k in WINDOW_KEYS if k not in arrays]
    if missing:
        raise ValueError(f"{where}: missing arrays {missing}; has {sorted(arrays)}")
    features = arrays["features"]
    if not isinstance(features, ShardedInputs):
        features = np.asarray(features).astype(np.float32, copy=False)
    labels = np.asarray(arrays["labels"])
    point_index = np.asarray(arrays["point_index"])
    if features.ndim != 3 or features.shape[2] != len(FEATURES):
        raise ValueError(f"{where}: features must be (N, P, {len(FEATURES)}), got {features.shape}")
    if labels.shape != features.shape[:2] or point_index.shape != features.shape[:2]:
        raise ValueError(
            f"{where}: labels {labels.shape} and point_index {point_index.shape} must both be "
            f"{features.shape[:2]} (features' N, P)"
        )
    if labels.size and (labels.min() < 0 or labels.max() >= NUM_CLASSES):
        raise ValueError(f"{where}: labels outside 0..{NUM_CLASSES - 1}")
    n = features.shape[0]
    recording = (
        np.asarray(arrays["recording"]).astype(str)
        if "recording" in arrays
        else (np.full(n, "", dtype=str))
    )
    if recording.shape != (n,):
        raise ValueError(f"{where}: recording must be ({n},), got {recording.shape}")
    window = (
        np.asarray(arrays["window"]).astype(np.int64)
        if "window" in arrays
        else (np.full(n, -1, dtype=np.int64))
    )
    if protocol == "sampled":
        scored = np.ones(labels.shape, dtype=bool)
    elif protocol == "all_returns":
        if "valid" in arrays:
            scored = np.asarray(arrays["valid"]).astype(bool)
            if scored.shape != labels.shape:
                raise ValueError(f"{where}: valid must be {labels.shape}, got {scored.shape}")
            pi = point_index[scored]
            if np.unique(pi).size != pi.size:
                raise ValueError(
                    f"{where}: `valid` marks {pi.size - np.unique(pi).size} returns more than once;"
                    " all_returns must score each return once"
                )
        else:
            scored = first_occurrence(point_index)
    else:
        raise ValueError(f"unknown protocol {protocol!r}; expected one of {PROTOCOLS}")
    return Windows(
        protocol,
        features,
        labels.astype(np.int64),
        point_index.astype(np.int64),
        scored,
        recording,
        window,
        source,
    )


def load_windows(path: Path, protocol: str) -> Windows:
    """Open a processed/windows split for one protocol: the per-sample arrays (labels,
    point_index, valid, recording, window) in memory, the inputs read shard by shard."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: missing (run the `window` stage first)")
    shards = SplitShards(path)
    arrays: dict = {
        k: shards.column(k)
        for k in ("labels", "point_index", "valid", "recording", "window")
        if shards.has(k)
    }
    if shards.has("features"):
        arrays["features"] = ShardedInputs(shards)
    return windows_from_arrays(arrays, protocol, str(path))


def check_model(
    model: Model, meta: WindowMeta | None, where: str, extra_meta: dict | None = None
) -> None:
    """A model fits these samples: same classes, features, scale and window parameters.

    The model's features are the paper's or any of pipeline.core.dataset.features.ALL_FEATURES
    (`train.features`); ``extra_meta`` (processed/windows/extra_meta.json) scales the extras."""
    from pipeline.core.dataset.features import input_scale, resolve_features

    if list(model.class_names) != list(CLASS_NAMES):
        raise ValueError(f"{where}: class_names {list(model.class_names)} != {list(CLASS_NAMES)}")
    try:
        resolve_features(list(model.features))
    except ValueError as exc:
        raise ValueError(f"{where}: model features: {exc}") from None
    if meta is None:
        return
    scale = np.asarray(
        input_scale(meta.scale, (extra_meta or {}).get("scale"), model.features), np.float64
    )
    if not np.allclose(np.asarray(model.scale, dtype=np.float64), scale, rtol=1e-6, atol=0):
        raise ValueError(
            f"{where}: model scale {np.asarray(model.scale).tolist()} differs from the windows' "
            f"meta.json scale {scale.tolist()}: model and windows are out of step (retrain)"
        )
    window = {k: model.window.get(k) for k in ("length_ms", "points", "seed")}
    if window != meta.window():
        raise ValueError(
            f"{where}: model window {window} differs from the windows' meta.json "
            f"{meta.window()}: model and windows are out of step (retrain)"
        )


def predict_labels(
    model: Model, features: np.ndarray | ShardedInputs, where: str = ""
) -> np.ndarray:
    """(N, P) predicted class ids; sharded inputs are scored shard by shard."""
    out = np.empty(tuple(features.shape[:2]), dtype=np.int64)
    for lo, hi, x in iter_input_shards(features):
        proba = np.asarray(model.predict_proba(x))
        expected = tuple(x.shape[:2]) + (NUM_CLASSES,)
        if proba.shape != expected:
            raise ValueError(f"{where}: predict_proba returned {proba.shape}, expected {expected}")
        out[lo:hi] = proba.argmax(axis=-1)
    return out
