"""The window stage's core: labelled points + split + oversampling table -> packed samples.

Training samples: one Algorithm-1 sample per (window, copy) of the oversampled training table,
with the optional jitter of replicated copies. Validation: `val` (one Algorithm-1 sample per
window, as the paper scores) and `val_all` (every validation return scored exactly once: a
`valid` mask over several samples per window where it has more returns than `points`).
Features are scaled at the source by the training returns' percentile of |value|.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline.core import paths
from pipeline.core.features import EXTRA_FEATURES
from pipeline.core.packing import draw_keys, pack_many, window_ids_expr
from pipeline.core.schema import CLASS_IDS, CLASS_NAMES, FEATURES, NUM_CLASSES

AIRPLANE = CLASS_IDS["airplane"]


# --------------------------------------------------------------------------- windows & RNG


# --------------------------------------------------------------------------- Algorithm 1


# --------------------------------------------------------------------------- reading


# --------------------------------------------------------------------------- scaling


def fit_scale(values: np.ndarray, percentile: float) -> np.ndarray:
    """Per-feature scale = percentile of |value| (max |value|, then 1, where that is 0).

    One column at a time: the float64 copies are one feature's, not the table's (the same
    numbers as np.percentile over axis 0)."""
    scale = np.empty(values.shape[1], dtype=np.float32)
    for j in range(values.shape[1]):
        absval = np.abs(values[:, j].astype(np.float64))
        s, fallback = np.percentile(absval, percentile), absval.max()
        scale[j] = s if s > 0 else (fallback if fallback > 0 else 1.0)
    return scale


# --------------------------------------------------------------------------- packed arrays


# --------------------------------------------------------------------------- the stage core


def _sample_arrays(
    samples: pl.DataFrame,
    feats: np.ndarray,
    labels: np.ndarray,
    moving: np.ndarray,
    seed: int,
    points: int,
    chunked: bool,
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    recs = samples["recording"].to_numpy()
    wins = samples["window"].to_numpy()
    copies = samples["copy"].to_numpy()
    n = samples["n_returns"].to_numpy().astype(np.int64)
    keys = draw_keys(seed, recs, wins, copies, n)
    win, rows, valid, chunk = pack_many(
        samples["row_start"].to_numpy(), n, moving, keys, points, chunked=chunked
    )
    out = {
        "features": feats[rows],
        "labels": labels[rows],
        "point_index": rows,
        "recording": recs[win].astype(str),
        "window": wins[win].astype(np.int64),
        "start_ns": samples["start_ns"].to_numpy()[win].astype(np.int64),
        "n_returns": n[win].astype(np.int32),
        "copy": copies[win].astype(np.int32),
    }
    if chunked:
        out["valid"] = valid
        out["chunk"] = chunk.astype(np.int32)
    return out, win


def build_windows(
    points: pl.DataFrame,
    split_windows: pl.DataFrame,
    train_samples: pl.DataFrame,
    length_ms: float,
    n_points: int,
    seed: int,
    scale_percentile: float,
) -> tuple[dict[str, dict[str, np.ndarray]], dict, dict]:
    """Pure core: labeled points (point_index order) + split + oversample table -> samples.

    Returns ({"train": arrays, "val": arrays, "val_all": arrays}, scaling, report).
    """
    win = points.select(window_ids_expr(length_ms).alias("window"))["window"]
    pts = points.with_columns(win).with_row_index("row")
    # every windows.parquet row must match the points it was computed from
    check = pts.group_by(["recording", "window"], maintain_order=True).agg(
        pl.col("row").first().cast(pl.Int64).alias("row_start_pts"),
        pl.len().cast(pl.Int64).alias("n_pts"),
    )
    joined = split_windows.join(check, on=["recording", "window"], how="full", coalesce=True)
    mismatch = joined.filter(
        pl.col("row_start").is_null()
        | pl.col("row_start_pts").is_null()
        | (pl.col("row_start") != pl.col("row_start_pts"))
        | (pl.col("n_returns") != pl.col("n_pts"))
    )
    if mismatch.height:
        raise ValueError(
            f"{paths.SPLIT_WINDOWS} does not match {paths.LABELED_POINTS} (stale split?): "
            f"first mismatching windows {mismatch.head(3).to_dicts()}"
        )

    del pts, check, joined, mismatch  # only the check needed them
    feats = np.column_stack([points[c].to_numpy().astype(np.float32) for c in FEATURES])
    labels = points["label"].to_numpy().astype(np.int8)
    moving = points["doppler"].to_numpy() != 0

    sw = split_windows.with_columns(pl.lit(0, pl.Int32).alias("copy"))
    train_orig = sw.filter(pl.col("split") == "train")
    val = sw.filter(pl.col("split") == "val")
    if train_orig.height == 0 or val.height == 0:
        raise ValueError(
            f"{paths.SPLIT_WINDOWS}: {train_orig.height} train and {val.height} val "
            "windows; both splits need windows"
        )

    # scale: fitted on the (unique) training returns
    n_tr = train_orig["n_returns"].to_numpy().astype(np.int64)
    tr_rows = np.repeat(
        train_orig["row_start"].to_numpy() - (np.cumsum(n_tr) - n_tr), n_tr
    ) + np.arange(int(n_tr.sum()))
    scale = fit_scale(feats[tr_rows], scale_percentile)

    ts = train_samples.join(
        split_windows.select(
            "recording", "window", "split", "row_start", "start_ns", pl.col("n_returns").alias("_n")
        ),
        on=["recording", "window"],
        how="left",
    )
    bad = ts.filter(
        pl.col("split").is_null()
        | (pl.col("split") != "train")
        | (pl.col("_n") != pl.col("n_returns"))
    )
    if bad.height:
        raise ValueError(
            f"{paths.TRAIN_WINDOWS}: samples that are not training windows of "
            f"{paths.SPLIT_WINDOWS} (or stale): {bad.head(3).to_dicts()}"
        )
    ts = ts.sort(["recording", "window", "copy"])

    # scale once at the source (scaled = raw / scale, in place: the raw copy is not needed
    # again), then gather
    feats /= scale
    feats_scaled = feats
    train, twin = _sample_arrays(ts, feats_scaled, labels, moving, seed, n_points, chunked=False)
    # small augmentations of replicated copies: noise in raw units (m, dB), then scaled
    jitter_m = ts["jitter_m"].to_numpy()[twin] if "jitter_m" in ts.columns else np.zeros(twin.size)
    jitter_db = (
        ts["power_jitter_db"].to_numpy()[twin]
        if "power_jitter_db" in ts.columns
        else np.zeros(twin.size)
    )
    aug = (train["copy"] > 0) & ((jitter_m > 0) | (jitter_db > 0))
    if aug.any():
        aug_seed = int(ts["aug_seed"][0]) if "aug_seed" in ts.columns else 0
        rng = np.random.default_rng([aug_seed, 0xA06])
        k = int(aug.sum())
        noise = rng.standard_normal((k, n_points, 4)).astype(np.float32)
        f = train["features"][aug]
        f[:, :, 0:3] += (
            noise[:, :, 0:3] * jitter_m[aug][:, None, None].astype(np.float32) / scale[0:3]
        )
        f[:, :, 3] += noise[:, :, 3] * jitter_db[aug][:, None].astype(np.float32) / scale[3]
        train["features"][aug] = f

    val_all, _ = _sample_arrays(val, feats_scaled, labels, moving, seed, n_points, chunked=True)
    # chunk 0 of each window is its Algorithm-1 sample (same RNG): that is the val split
    first_chunk = val_all["chunk"] == 0
    val_s = {k: v[first_chunk] for k, v in val_all.items() if k not in ("valid", "chunk")}

    # leakage check: no validation return may appear in training samples (masks, not unique)
    n_rows = points.height

    def row_mask(pi: np.ndarray) -> np.ndarray:
        m = np.zeros(n_rows, dtype=bool)
        m[pi.ravel()] = True
        return m

    in_train, in_val_all = row_mask(train["point_index"]), row_mask(val_all["point_index"])
    leaked = np.flatnonzero(in_train & in_val_all)
    if leaked.size:
        raise ValueError(
            f"{leaked.size} validation point_index values appear in train "
            f"(first {leaked[:5].tolist()})"
        )
    n_val_returns = int(val["n_returns"].sum())
    times_scored = np.bincount(val_all["point_index"][val_all["valid"]], minlength=n_rows)
    scored = int(times_scored.sum())
    if scored != n_val_returns or times_scored.max() > 1 or in_val_all.sum() != n_val_returns:
        raise AssertionError("val_all does not score every validation return exactly once")

    def class_counts(lab: np.ndarray) -> dict[str, int]:
        c = np.bincount(lab.ravel().astype(np.int64), minlength=NUM_CLASSES)
        return {name: int(c[i]) for i, name in enumerate(CLASS_NAMES)}

    packed_train = class_counts(train["labels"])
    tr_total = sum(packed_train.values())
    n_in = train["n_returns"].astype(np.int64)
    report = {
        "points": n_points,
        "length_ms": length_ms,
        "samples": {
            "train": int(train["labels"].shape[0]),
            "val": int(val_s["labels"].shape[0]),
            "val_all": int(val_all["labels"].shape[0]),
            "total_train_val": int(train["labels"].shape[0] + val_s["labels"].shape[0]),
        },
        "train_copies": int((train["copy"] > 0).sum()),
        "augmented_samples": int(aug.sum()),
        "packed_returns_per_class": {"train": packed_train, "val": class_counts(val_s["labels"])},
        "packed_airplane_fraction_train": packed_train["airplane"] / tr_total,
        "packed_airplane_fraction_val": class_counts(val_s["labels"])["airplane"]
        / max(1, val_s["labels"].size),
        "windows_over_points": {
            "train": int((n_in > n_points).sum()),
            "val": int((val["n_returns"].to_numpy() > n_points).sum()),
        },
        "distinct_returns_in_samples": {
            "train": int(in_train.sum()),
            "val": int(row_mask(val_s["point_index"]).sum()),
            "val_all": int(in_val_all.sum()),
        },
        "val_returns": n_val_returns,
        "val_all_scored_returns": scored,
        "leaked_val_point_index_in_train": int(leaked.size),
    }
    scaling = {
        "features": list(FEATURES),
        "scale": [float(s) for s in scale],
        "percentile": scale_percentile,
        "fitted_on_returns": int(tr_rows.size),
    }
    return {"train": train, "val": val_s, "val_all": val_all}, scaling, report


# --------------------------------------------------------------------------- extra inputs


def train_rows(split_windows: pl.DataFrame) -> np.ndarray:
    """Rows (point_index) of every training return: the returns the scales are fitted on."""
    tr = split_windows.filter(pl.col("split") == "train")
    n = tr["n_returns"].to_numpy().astype(np.int64)
    starts = tr["row_start"].to_numpy().astype(np.int64)
    return np.repeat(starts - (np.cumsum(n) - n), n) + np.arange(int(n.sum()))


def window_extras(
    raw: np.ndarray,
    report: dict,
    split_windows: pl.DataFrame,
    arrays: dict[str, dict[str, np.ndarray]],
    scale_percentile: float,
) -> tuple[dict[str, dict[str, np.ndarray]], dict]:
    """The window stage's extra inputs: per split, `extra` (N, P, len(EXTRA_FEATURES))
    float32, scaled like the paper's features (raw / scale, the training returns'
    percentile of |value|), gathered through each split's point_index.

    ``raw``, ``report``: core.extra_inputs.read_extras (or extras_by_recording) of
    processed/labeled/points in point_index order. Returns ({split: {"extra": array}}, meta
    for extra_meta.json)."""
    rows = train_rows(split_windows)
    scale = fit_scale(raw[rows], scale_percentile)
    scaled = raw / scale
    out = {name: {"extra": scaled[a["point_index"]]} for name, a in arrays.items()}
    meta = {
        "features": list(EXTRA_FEATURES),
        "scale": [float(s) for s in scale],
        "percentile": scale_percentile,
        "fitted_on_returns": int(rows.size),
        "returns": report["returns"],
        "without_pose": report["without_pose"],
        "without_terrain": report["without_terrain"],
    }
    return out, meta
