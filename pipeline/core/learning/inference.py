"""Labelling whole recordings with a trained model (predict, review, follow mode).

Every window of a recording is packed exactly as the window stage packs val_all (the same RNG
per window, the same Algorithm-1 order and chunking: core.dataset.packing), so a return's prediction
equals evaluate's; a return that appears more than once takes its prediction from its first
occurrence (the `valid` mask).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl

from pipeline.core.base.progress import progress as show_progress
from pipeline.core.base.schema import CLASS_IDS, KEY, KEY_DTYPES
from pipeline.core.dataset.packing import draw_keys, pack_many, window_index
from pipeline.core.dataset.samples import Model, load_windows, predict_labels

# Returns ingest drops (non-finite values) are not classified; they get the default class.
UNCLASSIFIED_LABEL = CLASS_IDS["ground"]


def _window_params(model: Model) -> tuple[float, int, int]:
    w = model.window
    get = (lambda k: w[k]) if isinstance(w, dict) else (lambda k: getattr(w, k))
    return float(get("length_ms")), int(get("points")), int(get("seed"))


def pack_recording(
    stamps_ns: np.ndarray,
    doppler: np.ndarray,
    recording: str,
    length_ms: float,
    points: int,
    seed: int,
    origin_ns: int | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every window of one key-sorted recording packed as the window stage packs val_all.

    Returns (window id per row, rows (S, points) row indices, valid (S, points)): the same
    RNG per window (window.draw_keys: seed, recording, window, copy 0), the same Algorithm-1
    order and chunking (window.pack_many, chunked), so ``valid`` scores each row once.
    ``origin_ns``: the recording's first return stamp when ``stamps_ns`` is only part of it
    (follow mode: one window at a time); default the first of ``stamps_ns``."""
    n = stamps_ns.size
    win = window_index(stamps_ns, length_ms, origin_ns)
    if n == 0:
        return win, np.zeros((0, points), np.int64), np.zeros((0, points), bool)
    starts = np.flatnonzero(np.r_[True, win[1:] != win[:-1]])
    n_returns = np.diff(np.r_[starts, n])
    wins = win[starts]
    keys = draw_keys(
        seed, np.full(wins.size, recording), wins, np.zeros(wins.size, np.int64), n_returns
    )
    _, rows, valid, _ = pack_many(
        starts, n_returns, np.asarray(doppler) != 0, keys, points, chunked=True
    )
    return win, rows, valid


def predict_returns(
    points: pl.DataFrame,
    recording: str,
    model: Model,
    batch_samples: int = 4096,
    progress: bool = True,
    origin_ns: int | None = None,
) -> pl.DataFrame:
    """Classify every return of one recording (the pure core: no I/O).

    ``origin_ns``: see pack_recording (follow mode passes the recording's first stamp).

    ``points``: stamp_ns, point and the model's features (raw, unscaled), sorted by
    (stamp_ns, point) as ingest writes them. Returns key + window + label (int8) +
    confidence (float32, the winning probability) + prob_<class> (float32), same row order.
    """
    length_ms, n_points, seed = _window_params(model)
    class_names = list(model.class_names)
    feats = list(model.features)
    unknown = [f for f in feats if f not in points.columns]
    if unknown:
        raise PredictInputError(
            f"model {model.name!r} wants features {unknown} that the "
            f"recording does not have (has {points.columns})"
        )
    scale = np.asarray(model.scale, np.float32).reshape(-1)
    if scale.size != len(feats) or not np.all(np.isfinite(scale)) or np.any(scale == 0):
        raise PredictInputError(
            f"model {model.name!r}: scale {scale.tolist()} must be "
            f"{len(feats)} finite non-zero numbers"
        )
    stamps = points["stamp_ns"].to_numpy()
    pidx = points["point"].to_numpy()
    if points.height > 1:
        step = np.diff(stamps)
        bad = (step < 0) | ((step == 0) & (np.diff(pidx) <= 0))
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"{recording}: points not sorted by unique (stamp_ns, point) at "
                f"row {j + 1}: ({stamps[j]}, {pidx[j]}) then "
                f"({stamps[j + 1]}, {pidx[j + 1]})"
            )

    win, rows, valid = pack_recording(
        stamps,
        points["doppler"].to_numpy(),
        recording,
        length_ms,
        n_points,
        seed,
        origin_ns=origin_ns,
    )
    x_scaled = (points.select(feats).to_numpy().astype(np.float32) / scale).astype(np.float32)
    probs = np.full((points.height, len(class_names)), np.nan, np.float32)
    bounds = range(0, rows.shape[0], batch_samples)
    for b0 in show_progress(bounds, desc=f"classify {recording}", unit="batch", enabled=progress):
        r = rows[b0 : b0 + batch_samples]
        v = valid[b0 : b0 + batch_samples]
        p = np.asarray(model.predict_proba(x_scaled[r]), np.float32)
        if p.shape != (*r.shape, len(class_names)):
            raise RuntimeError(
                f"model {model.name!r}: predict_proba returned {p.shape}, "
                f"expected {(*r.shape, len(class_names))}"
            )
        probs[r[v]] = p[v]
    missing = np.isnan(probs).any(axis=1)
    if missing.any():  # pack_many must cover every return; say so loudly if it did not
        j = int(np.flatnonzero(missing)[0])
        raise RuntimeError(
            f"{recording}: {int(missing.sum())} returns were not scored "
            f"(first: stamp_ns={stamps[j]}, window {win[j]})"
        )
    return pl.DataFrame(
        {
            "recording": pl.Series(np.full(points.height, recording), dtype=pl.String),
            "stamp_ns": pl.Series(stamps, dtype=KEY_DTYPES["stamp_ns"]),
            "point": pl.Series(pidx, dtype=KEY_DTYPES["point"]),
            "window": pl.Series(win, dtype=pl.Int64),
            "label": pl.Series(probs.argmax(axis=1).astype(np.int8), dtype=pl.Int8),
            "confidence": pl.Series(probs.max(axis=1), dtype=pl.Float32),
            **{
                f"prob_{c}": pl.Series(probs[:, i], dtype=pl.Float32)
                for i, c in enumerate(class_names)
            },
        }
    )


def agreement(predicted: pl.DataFrame, reference: pl.DataFrame) -> dict[str, Any]:
    """Compare predict's labels with a reference (evaluate's) on the reference's keys.

    Both frames: key + ``label``. A reference key predict did not label counts as missing
    (and as a disagreement)."""
    ref = reference.select(*KEY, pl.col("label").cast(pl.Int16).alias("label_ref"))
    joined = ref.join(
        predicted.select(*KEY, pl.col("label").cast(pl.Int16)), on=list(KEY), how="left"
    )
    missing = int(joined["label"].null_count())
    same = int((joined["label"] == joined["label_ref"]).fill_null(False).sum())
    total = reference.height
    return {
        "reference_returns": total,
        "missing_in_prediction": missing,
        "agreeing": same,
        "agreement": same / total if total else float("nan"),
    }


def evaluate_labels(
    model: Model, val_all: str | Path, labeled_points: str | Path, recording: str
) -> pl.DataFrame:
    """Evaluate's labels for one recording's validation returns: evaluate's own loader and
    predictor (all_returns protocol, the ``valid`` mask) on processed/windows/val_all,
    point_index mapped to the key through processed/labeled/points."""
    w = load_windows(Path(val_all), "all_returns")
    keep = w.recording == recording
    if not keep.any():
        raise PredictInputError(
            f"{val_all}: no validation samples of recording {recording!r} "
            f"(it has {sorted(set(w.recording.tolist()))})"
        )
    pred = predict_labels(model, w.inputs(model.features)[keep], str(val_all))
    scored = w.scored[keep]
    import pyarrow.dataset as pads

    keys = pl.from_arrow(
        pads.dataset(str(labeled_points), format="parquet").to_table(columns=list(KEY))
    )
    ref = keys[w.point_index[keep][scored]]
    return ref.with_columns(pl.Series("label", pred[scored].astype(np.int8), dtype=pl.Int8))


class PredictInputError(ValueError):
    """The recording or the model directory is not what predict expects."""


@dataclass
class Recording:
    """One radar recording: ingest's points table plus the per-message layout to write back."""

    recording: str
    path: Path
    topic: str
    stamps_ns: np.ndarray  # (M,) int64 header stamp per radar message, file order
    counts: np.ndarray  # (M,) int64 returns per message
    points: pl.DataFrame  # ingest's table: key + features, sorted by key, drops counted
    stats: dict[str, Any]
