"""The window stage's core: labelled points + split + oversampling table -> packed samples.

Per recording (`pack_recording`, the per-recording `window` stage): its training windows'
Algorithm-1 samples (copy 0), `val` (one Algorithm-1 sample per window, as the paper scores)
and `val_all` (every validation return scored exactly once: a `valid` mask over several
samples per window where it has more returns than `points`), in raw units with the
recording's own row numbers. Campaign-wide (the campaign `window` stage): the oversampled
copies of airplane windows (`pack_copies`, with the optional jitter of `jitter_copies`), the
training sample order (`train_order`), the feature scale (`fit_scale` on the training
returns; applied as the shards are read, core.dataset.shards) and the report (`window_report`).
`build_windows` is the same for a whole campaign in memory, scaled (tests, benchmarks).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.schema import CLASS_IDS, CLASS_NAMES, FEATURES, NUM_CLASSES
from pipeline.core.dataset.extra_inputs import read_recording_extras
from pipeline.core.dataset.features import EXTRA_FEATURES
from pipeline.core.dataset.packing import draw_keys, pack_many, window_ids_expr
from pipeline.core.dataset.points import read_recording_points

AIRPLANE = CLASS_IDS["airplane"]
SPLITS = ("train", "val", "val_all")


# --------------------------------------------------------------------------- reading


def recording_inputs(root: Path, rec: str) -> tuple[pl.DataFrame, np.ndarray]:
    """One recording's labelled points (the columns packing needs), checked, and its extra
    inputs (stage extra_inputs' file, refused unless derived from exactly these rows)."""
    points = read_recording_points(
        root / paths.per_recording(paths.LABELED_POINTS_FILE, rec),
        rec,
        ["point", "label", *FEATURES],
    )
    extra, _ = read_recording_extras(
        root / paths.per_recording(paths.EXTRA_INPUTS_FILE, rec),
        root / paths.per_recording(paths.EXTRA_INPUTS_STATS_FILE, rec),
        points,
        rec,
    )
    return points, extra


def split_table(root: Path, rec: str, length_ms: float) -> pl.DataFrame:
    """One recording's split table (its per-recording `split` stage's file), refused when cut
    with another window length."""
    f = root / paths.per_recording(paths.SPLIT_FILE, rec)
    if not f.is_file():
        raise FileNotFoundError(
            f"{f}: missing; rerun `dvc repro {paths.recording_stage('split', rec)}`"
        )
    table = pl.read_parquet(f)
    if table.height and table["window_length_ms"][0] != length_ms:
        raise ValueError(
            f"{f} was cut with window.length_ms={table['window_length_ms'][0]}, params say "
            f"{length_ms} (rerun the split stage)"
        )
    return table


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
    rows = rows.reshape(-1, points).astype(np.int64, copy=False)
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
        out["valid"] = np.asarray(valid, dtype=bool).reshape(-1, points)
        out["chunk"] = np.asarray(chunk).astype(np.int32)
    return out, np.asarray(win, dtype=np.int64)


def check_split_table(
    points: pl.DataFrame, split_windows: pl.DataFrame, length_ms: float, where: str
) -> None:
    """Every row of the split table must be a window of ``points`` (its first row and its
    returns, row numbers counted within ``points``): a stale split is refused."""
    win = points.select(window_ids_expr(length_ms).alias("window"))["window"]
    pts = points.select("recording").with_columns(win).with_row_index("row")
    check = pts.group_by(["recording", "window"], maintain_order=True).agg(
        pl.col("row").first().cast(pl.Int64).alias("row_start_pts"),
        pl.len().cast(pl.Int64).alias("n_pts"),
    )
    joined = split_windows.select("recording", "window", "row_start", "n_returns").join(
        check, on=["recording", "window"], how="full", coalesce=True
    )
    mismatch = joined.filter(
        pl.col("row_start").is_null()
        | pl.col("row_start_pts").is_null()
        | (pl.col("row_start") != pl.col("row_start_pts"))
        | (pl.col("n_returns") != pl.col("n_pts"))
    )
    if mismatch.height:
        raise ValueError(
            f"{where} does not match {paths.LABELED_POINTS} (stale split?): "
            f"first mismatching windows {mismatch.head(3).to_dicts()}"
        )


def class_counts(lab: np.ndarray) -> dict[str, int]:
    """Packed returns per class name."""
    c = np.bincount(lab.ravel().astype(np.int64), minlength=NUM_CLASSES)
    return {name: int(c[i]) for i, name in enumerate(CLASS_NAMES)}


def pack_recording(
    points: pl.DataFrame,
    extra: np.ndarray | None,
    split_windows: pl.DataFrame,
    n_points: int,
    seed: int,
) -> tuple[dict[str, dict[str, np.ndarray]], dict]:
    """One recording's samples: train (copy 0 of each training window), val and val_all, raw
    features (and ``extra``, the recording's extra inputs row for row, when given), its own
    row numbers as point_index. ``split_windows``: the recording's split table (row_start
    counted within ``points``). Returns ({split: arrays}, counts for the report)."""
    feats = np.column_stack([points[c].to_numpy().astype(np.float32) for c in FEATURES])
    labels = points["label"].to_numpy().astype(np.int8)
    moving = points["doppler"].to_numpy() != 0
    sw = split_windows.sort("recording", "window").with_columns(pl.lit(0, pl.Int32).alias("copy"))
    train_t = sw.filter(pl.col("split") == "train")
    val_t = sw.filter(pl.col("split") == "val")
    train, _ = _sample_arrays(train_t, feats, labels, moving, seed, n_points, chunked=False)
    val_all, _ = _sample_arrays(val_t, feats, labels, moving, seed, n_points, chunked=True)
    # chunk 0 of each window is its Algorithm-1 sample (same RNG): that is the val split
    first = val_all["chunk"] == 0
    val = {k: v[first] for k, v in val_all.items() if k not in ("valid", "chunk")}
    arrays = {"train": train, "val": val, "val_all": val_all}
    if extra is not None:
        for a in arrays.values():
            a["extra"] = extra[a["point_index"]]

    # leakage: no validation return may appear in a training sample
    n_rows = points.height
    in_train = np.zeros(n_rows, dtype=bool)
    in_train[train["point_index"].ravel()] = True
    in_val_all = np.zeros(n_rows, dtype=bool)
    in_val_all[val_all["point_index"].ravel()] = True
    leaked = np.flatnonzero(in_train & in_val_all)
    if leaked.size:
        raise ValueError(
            f"{leaked.size} validation rows appear in training samples "
            f"(first {leaked[:5].tolist()})"
        )
    n_val_returns = int(val_t["n_returns"].sum())
    times_scored = np.bincount(val_all["point_index"][val_all["valid"]], minlength=n_rows)
    if (
        int(times_scored.sum()) != n_val_returns
        or times_scored.max(initial=0) > 1
        or int(in_val_all.sum()) != n_val_returns
    ):
        raise AssertionError("val_all does not score every validation return exactly once")
    in_val = np.zeros(n_rows, dtype=bool)
    in_val[val["point_index"].ravel()] = True
    stats = {
        "rows": n_rows,
        "samples": {k: int(a["labels"].shape[0]) for k, a in arrays.items()},
        "packed_returns_per_class": {
            "train": class_counts(train["labels"]),
            "val": class_counts(val["labels"]),
        },
        "windows_over_points": {
            "train": int((train_t["n_returns"].to_numpy() > n_points).sum()),
            "val": int((val_t["n_returns"].to_numpy() > n_points).sum()),
        },
        "distinct_returns_in_samples": {
            "train": int(in_train.sum()),
            "val": int(in_val.sum()),
            "val_all": int(in_val_all.sum()),
        },
        "train_returns": int(train_t["n_returns"].sum()),
        "val_returns": n_val_returns,
        "val_all_scored_returns": int(times_scored.sum()),
    }
    return arrays, stats


def training_samples_of(train_samples: pl.DataFrame, split_windows: pl.DataFrame) -> pl.DataFrame:
    """The oversampling table (core.dataset.oversample) joined with the split table's rows
    (row_start, start_ns), checked: every sample must be a training window, as counted."""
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
            f"oversampling table: samples that are not training windows of the split "
            f"(or stale): {bad.head(3).to_dicts()}"
        )
    return ts.drop("_n").sort(["recording", "window", "copy"])


def pack_copies(
    points: pl.DataFrame,
    extra: np.ndarray | None,
    copies: pl.DataFrame,
    n_points: int,
    seed: int,
) -> dict[str, np.ndarray]:
    """The oversampled copies (copy >= 1) of one recording's training windows, packed like
    copy 0 with their own RNG (another draw of the window's returns), raw, the recording's
    own row numbers. ``copies``: training_samples_of rows of that recording, copy >= 1."""
    feats = np.column_stack([points[c].to_numpy().astype(np.float32) for c in FEATURES])
    labels = points["label"].to_numpy().astype(np.int8)
    moving = points["doppler"].to_numpy() != 0
    out, _ = _sample_arrays(copies, feats, labels, moving, seed, n_points, chunked=False)
    if extra is not None:
        out["extra"] = extra[out["point_index"]]
    return out


def jitter_copies(copies: dict[str, np.ndarray], table: pl.DataFrame, n_points: int) -> int:
    """Small augmentations of the copies (in place, raw units: noise in m and dB), drawn in
    the training order (recording, window, copy) of ``table`` (the copies' rows of
    training_samples_of, the same order as ``copies``). Returns how many were jittered."""
    if table.height == 0 or "jitter_m" not in table.columns:
        return 0
    jitter_m = table["jitter_m"].to_numpy().astype(np.float32)
    jitter_db = table["power_jitter_db"].to_numpy().astype(np.float32)
    aug = (jitter_m > 0) | (jitter_db > 0)
    if not aug.any():
        return 0
    rng = np.random.default_rng([int(table["aug_seed"][0]), 0xA06])
    k = int(aug.sum())
    noise = rng.standard_normal((k, n_points, 4)).astype(np.float32)
    f = copies["features"][aug]
    f[:, :, 0:3] += noise[:, :, 0:3] * jitter_m[aug][:, None, None]
    f[:, :, 3] += noise[:, :, 3] * jitter_db[aug][:, None]
    copies["features"][aug] = f
    return k


def train_order(recording: np.ndarray, window: np.ndarray, copy: np.ndarray) -> np.ndarray:
    """The training samples' order (by recording, window, copy) over the shards that hold
    them in another order (each recording's copy 0, then the copies)."""
    _, rank = np.unique(np.asarray(recording).astype(str), return_inverse=True)
    return np.lexsort((np.asarray(copy), np.asarray(window), rank)).astype(np.int64)


def train_returns_rows(split_windows: pl.DataFrame) -> np.ndarray:
    """Rows (of the table the split's row_start counts in) of every training return: the
    returns the scales are fitted on."""
    tr = split_windows.filter(pl.col("split") == "train")
    n = tr["n_returns"].to_numpy().astype(np.int64)
    starts = tr["row_start"].to_numpy().astype(np.int64)
    return np.repeat(starts - (np.cumsum(n) - n), n) + np.arange(int(n.sum()))


def window_report(
    per_recording: dict[str, dict],
    copies_per_class: dict[str, int],
    copies: int,
    copies_over_points: int,
    augmented: int,
    distinct_train: int,
    n_points: int,
    length_ms: float,
) -> dict:
    """reports/data/window.json from pack_recording's counts of each recording and the
    campaign's copies (their packed returns per class, how many, how many of windows with
    more returns than `points`, jittered, and the distinct training returns with them)."""

    def total(*keys):
        out = 0
        for st in per_recording.values():
            v = st
            for k in keys:
                v = v[k]
            out += v
        return out

    packed_train = {
        c: total("packed_returns_per_class", "train", c) + copies_per_class[c] for c in CLASS_NAMES
    }
    packed_val = {c: total("packed_returns_per_class", "val", c) for c in CLASS_NAMES}
    n_train = total("samples", "train") + copies
    n_val = total("samples", "val")
    return {
        "points": n_points,
        "length_ms": length_ms,
        "samples": {
            "train": n_train,
            "val": n_val,
            "val_all": total("samples", "val_all"),
            "total_train_val": n_train + n_val,
        },
        "train_copies": copies,
        "augmented_samples": augmented,
        "packed_returns_per_class": {"train": packed_train, "val": packed_val},
        "packed_airplane_fraction_train": packed_train["airplane"]
        / max(1, sum(packed_train.values())),
        "packed_airplane_fraction_val": packed_val["airplane"] / max(1, sum(packed_val.values())),
        "windows_over_points": {
            "train": total("windows_over_points", "train") + copies_over_points,
            "val": total("windows_over_points", "val"),
        },
        "distinct_returns_in_samples": {
            "train": distinct_train,
            "val": total("distinct_returns_in_samples", "val"),
            "val_all": total("distinct_returns_in_samples", "val_all"),
        },
        "val_returns": total("val_returns"),
        "val_all_scored_returns": total("val_all_scored_returns"),
        "leaked_val_point_index_in_train": 0,
    }


def distinct_rows(*point_index: np.ndarray) -> int:
    """How many distinct rows the point_index arrays hold together."""
    parts = [np.asarray(p).ravel() for p in point_index if np.size(p)]
    return int(np.unique(np.concatenate(parts)).size) if parts else 0


def build_windows(
    points: pl.DataFrame,
    split_windows: pl.DataFrame,
    train_samples: pl.DataFrame,
    length_ms: float,
    n_points: int,
    seed: int,
    scale_percentile: float,
) -> tuple[dict[str, dict[str, np.ndarray]], dict, dict]:
    """A whole campaign in memory, the two window stages' work at once: labelled points
    (point_index order) + split (row_start counted over all of them) + oversampling table
    -> scaled samples, point_index global, train in (recording, window, copy) order.

    Returns ({"train": arrays, "val": arrays, "val_all": arrays}, scaling, report).
    """
    check_split_table(points, split_windows, length_ms, paths.SPLIT_DIR)
    sw = split_windows.sort(["recording", "window"])
    if not (sw["split"] == "train").any() or not (sw["split"] == "val").any():
        raise ValueError(
            f"{paths.SPLIT_DIR}: {int((sw['split'] == 'train').sum())} train and "
            f"{int((sw['split'] == 'val').sum())} val windows; both splits need windows"
        )
    ts = training_samples_of(train_samples, sw)
    starts = (
        points.select("recording")
        .with_row_index("row")
        .group_by("recording", maintain_order=True)
        .agg(pl.col("row").first().cast(pl.Int64))
    )
    offset = dict(zip(starts["recording"].to_list(), starts["row"].to_list()))
    parts: dict[str, list] = {k: [] for k in SPLITS}
    copy_parts, per = [], {}
    for rec in sorted(offset):
        a = offset[rec]
        rows = points.filter(pl.col("recording") == rec)
        local = sw.filter(pl.col("recording") == rec).with_columns(pl.col("row_start") - a)
        arrays, per[rec] = pack_recording(rows, None, local, n_points, seed)
        for k in SPLITS:
            arrays[k]["point_index"] = arrays[k]["point_index"] + a
            parts[k].append(arrays[k])
        cp = ts.filter((pl.col("recording") == rec) & (pl.col("copy") > 0))
        if cp.height:
            c = pack_copies(rows, None, cp.with_columns(pl.col("row_start") - a), n_points, seed)
            c["point_index"] = c["point_index"] + a
            copy_parts.append(c)

    def cat(ps: list[dict]) -> dict[str, np.ndarray]:
        return {k: np.concatenate([p[k] for p in ps]) for k in ps[0]}

    out = {k: cat(parts[k]) for k in SPLITS}
    copies_tab = ts.filter(pl.col("copy") > 0)
    copies = cat(copy_parts) if copy_parts else None
    augmented = jitter_copies(copies, copies_tab, n_points) if copies is not None else 0
    if copies is not None:
        both = cat([out["train"], copies])
        order = train_order(both["recording"], both["window"], both["copy"])
        out["train"] = {k: v[order] for k, v in both.items()}
    # scale: fitted on the (unique) training returns, raw / scale
    feats = np.column_stack([points[c].to_numpy().astype(np.float32) for c in FEATURES])
    tr_rows = train_returns_rows(sw)
    scale = fit_scale(feats[tr_rows], scale_percentile)
    for a in out.values():
        a["features"] = a["features"] / scale
    report = window_report(
        per,
        class_counts(copies["labels"]) if copies is not None else dict.fromkeys(CLASS_NAMES, 0),
        int(copies_tab.height),
        int((copies_tab["n_returns"].to_numpy() > n_points).sum()),
        augmented,
        distinct_rows(out["train"]["point_index"]),
        n_points,
        length_ms,
    )
    scaling = {
        "features": list(FEATURES),
        "scale": [float(s) for s in scale],
        "percentile": scale_percentile,
        "fitted_on_returns": int(tr_rows.size),
    }
    return out, scaling, report


# --------------------------------------------------------------------------- extra inputs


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

    ``raw``, ``report``: core.dataset.extra_inputs.read_extras (or extras_by_recording) of
    processed/labeled/points in point_index order. Returns ({split: {"extra": array}}, meta
    for extra_meta.json)."""
    rows = train_returns_rows(split_windows)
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
