"""Stage `window`: pack 200 ms windows into fixed-size samples (the paper's Algorithm 1).

Algorithm 1: the moving returns (Doppler != 0) shuffled, then the static returns shuffled,
then ``take(points, cycle(...))``. A window with >= `points` returns keeps `points` distinct
returns, moving first; a window with n < `points` returns repeats each return floor or
ceil(points / n) times.

The shuffle is drawn from an RNG seeded per window, ``window_rng(seed, recording, window, copy)``,
so any other code (predict, evaluate) that packs the same window gets the same sample. A
shuffle is the stable order of one uniform key per return (``rng.random(n)``), moving first:
``np.lexsort((keys, ~moving))``. That makes the per-window helpers (`pack_window`, `pack_all`)
and the vectorised packer used by the stage (`pack_many`) give identical rows.

Outputs: processed/windows/{train,val,val_all}.npz and scaling.json; reports/data/window.json.
"""

from __future__ import annotations

import os
import zipfile
import zlib
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.dataset as pads

from pipeline.core.io import _tmp_beside, check_complete, output_dir, output_file, write_json
from pipeline.core.schema import CLASS_IDS, CLASS_NAMES, FEATURES, NUM_CLASSES

LABELED_POINTS = "processed/labeled/points"
SPLIT_WINDOWS = "processed/split/windows.parquet"
TRAIN_WINDOWS = "processed/oversample/train_windows.parquet"
OUT_DIR = "processed/windows"
REPORT = "reports/data/window.json"

AIRPLANE = CLASS_IDS["airplane"]


# --------------------------------------------------------------------------- windows & RNG


def window_length_ns(length_ms: float) -> int:
    ns = int(round(length_ms * 1e6))
    if ns <= 0:
        raise ValueError(f"window.length_ms must be > 0, got {length_ms}")
    return ns


def window_index(
    stamp_ns: np.ndarray, length_ms: float, origin_ns: int | None = None
) -> np.ndarray:
    """Window id of each stamp of ONE recording: (stamp - first stamp) // length.

    `origin_ns` defaults to the smallest stamp; pass the recording's first stamp when
    `stamp_ns` is only part of a recording.
    """
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    if stamp_ns.size == 0:
        return np.zeros(0, dtype=np.int64)
    origin = int(stamp_ns.min()) if origin_ns is None else int(origin_ns)
    return (stamp_ns - origin) // window_length_ns(length_ms)


def window_ids_expr(length_ms: float) -> pl.Expr:
    """Polars expression: window id per row, per recording (frame must hold recording, stamp_ns)."""
    return (
        (pl.col("stamp_ns") - pl.col("stamp_ns").min().over("recording"))
        // window_length_ns(length_ms)
    ).cast(pl.Int64)


def recording_seed(recording: str) -> int:
    return zlib.crc32(recording.encode("utf-8"))


def window_rng(seed: int, recording: str, window: int, copy: int = 0) -> np.random.Generator:
    """The RNG that packs sample `copy` of window (`recording`, `window`)."""
    return np.random.default_rng([int(seed), recording_seed(recording), int(window), int(copy)])


# --------------------------------------------------------------------------- Algorithm 1


def shuffle_order(moving_mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Algorithm 1's P_v ++ P_v': moving returns shuffled, then static returns shuffled."""
    moving_mask = np.asarray(moving_mask, dtype=bool)
    keys = rng.random(moving_mask.size)
    return np.lexsort((keys, ~moving_mask))


def pack_window(moving_mask: np.ndarray, points: int, rng: np.random.Generator) -> np.ndarray:
    """Row indices (len `points`) into the window's returns: take(points, cycle(P_v ++ P_v'))."""
    n = np.asarray(moving_mask).size
    if n == 0:
        raise ValueError("pack_window: empty window (empty windows are dropped, not packed)")
    order = shuffle_order(moving_mask, rng)
    return order[np.arange(points) % n]


def chunk_positions(n: int, n_moving: int, points: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions into the Algorithm-1 order for covering every return at least once.

    Returns (positions (c, points), valid (c, points)); `valid` marks the first occurrence of
    each return in row-major order, so every return is scored exactly once. Chunk 0 is the
    Algorithm-1 sample itself. Later chunks look like Algorithm-1 samples too: when fewer than
    `points` returns move, every chunk carries all moving returns (scored in chunk 0 only)
    plus the next slice of the static ones; otherwise the cycle simply continues.
    """
    p = _positions(np.array([n]), np.array([n_moving]), points)
    return p[1], p[2]


def _n_chunks(n: np.ndarray, m: np.ndarray, points: int) -> np.ndarray:
    s = points - m  # static slots per chunk when every chunk carries all moving returns
    chunks = np.ones_like(n)
    big = n > points
    moving_fill = big & (m >= points)
    chunks[moving_fill] = -(-n[moving_fill] // points)
    mixed = big & (m < points)
    chunks[mixed] = -(-(n[mixed] - m[mixed]) // s[mixed])
    return chunks


def _positions(n: np.ndarray, m: np.ndarray, points: int, chunked: bool = True):
    """Vectorised positions for windows with `n` returns of which `m` move.

    Returns (window_of_sample (S,), positions (S, points), valid (S, points), chunk (S,)).
    With chunked=False: one sample per window, the plain Algorithm 1 cycle.
    """
    n = np.asarray(n, dtype=np.int64)
    m = np.asarray(m, dtype=np.int64)
    chunks = _n_chunks(n, m, points) if chunked else np.ones_like(n)
    win = np.repeat(np.arange(n.size), chunks)
    first = np.repeat(np.cumsum(chunks) - chunks, chunks)
    k = (np.arange(win.size) - first)[:, None]
    j = np.arange(points)[None, :]
    nw, mw = n[win][:, None], m[win][:, None]
    # cycle continued over the whole order (also covers n <= points with k = 0)
    t = k * points + j
    pos = t % nw
    valid = t < nw
    mixed = ((nw > points) & (mw < points))[:, 0]
    if mixed.any():
        km, nm, mm = k[mixed], nw[mixed], mw[mixed]
        s = points - mm
        ts = km * s + (j - mm)
        n_static = nm - mm
        is_moving = j < mm
        pos[mixed] = np.where(is_moving, j, mm + ts % np.maximum(n_static, 1))
        valid[mixed] = np.where(is_moving, km == 0, ts < n_static)
    return win, pos, valid, k[:, 0]


def pack_all(moving_mask: np.ndarray, points: int, rng: np.random.Generator) -> np.ndarray:
    """Index arrays (c, points) covering every return of the window at least once.

    Row 0 equals ``pack_window`` with the same RNG state. Use `first_occurrence` for the mask
    that scores each return once.
    """
    moving_mask = np.asarray(moving_mask, dtype=bool)
    if moving_mask.size == 0:
        raise ValueError("pack_all: empty window")
    order = shuffle_order(moving_mask, rng)
    pos, _ = chunk_positions(moving_mask.size, int(moving_mask.sum()), points)
    return order[pos]


def first_occurrence(index_arrays: np.ndarray) -> np.ndarray:
    """Boolean mask, same shape: True at the first occurrence (row-major) of each index."""
    flat = np.asarray(index_arrays).ravel()
    mask = np.zeros(flat.size, dtype=bool)
    mask[np.unique(flat, return_index=True)[1]] = True
    return mask.reshape(np.shape(index_arrays))


def pack_many(
    row_start: np.ndarray,
    n_returns: np.ndarray,
    moving: np.ndarray,
    keys: np.ndarray,
    points: int,
    chunked: bool = False,
):
    """Pack many windows at once. Window i's returns are rows row_start[i] .. + n_returns[i]
    of the global arrays (`moving`: bool per global row).

    `keys`: concatenated per-window uniform keys (window i's keys drawn by its own RNG as
    ``rng.random(n_returns[i])``), so the result equals `pack_window`/`pack_all` per window.
    Returns (window_of_sample, rows (S, points) global row indices, valid, chunk).
    """
    row_start = np.asarray(row_start, dtype=np.int64)
    n_returns = np.asarray(n_returns, dtype=np.int64)
    total = int(n_returns.sum())
    if (n_returns <= 0).any():
        raise ValueError("pack_many: empty window (empty windows are dropped, not packed)")
    keys = np.asarray(keys)
    if keys.size != total:
        raise ValueError(f"pack_many: {keys.size} keys for {total} returns")
    offsets = np.cumsum(n_returns) - n_returns
    sample_of_row = np.repeat(np.arange(n_returns.size), n_returns)
    rows = np.repeat(row_start - offsets, n_returns) + np.arange(total)
    static = ~moving[rows]
    order = np.lexsort((keys, static, sample_of_row))  # per window: moving first, then keys
    ordered_rows = rows[order]
    n_moving = np.bincount(sample_of_row, weights=~static, minlength=n_returns.size).astype(
        np.int64
    )
    win, pos, valid, chunk = _positions(n_returns, n_moving, points, chunked=chunked)
    return win, ordered_rows[offsets[win][:, None] + pos], valid, chunk


def draw_keys(
    seed: int,
    recordings: np.ndarray,
    windows: np.ndarray,
    copies: np.ndarray,
    n_returns: np.ndarray,
) -> np.ndarray:
    """Concatenated per-window shuffle keys (one RNG per window: the loop is per window)."""
    crc = {r: recording_seed(r) for r in np.unique(recordings)}
    parts = [
        np.random.default_rng([int(seed), crc[r], int(w), int(c)]).random(int(n))
        for r, w, c, n in zip(recordings, windows, copies, n_returns)
    ]
    return np.concatenate(parts) if parts else np.zeros(0)


# --------------------------------------------------------------------------- reading


def labeled_point_files(path: str | Path) -> list[str]:
    """The labeled-points files in the order that defines point_index (sorted)."""
    path = Path(path)
    check_complete(path, "merge_labels")
    ds = pads.dataset(str(path), format="parquet")
    files = list(ds.files)
    if files != sorted(files):
        raise ValueError(
            f"{path}: pyarrow lists the files out of sorted order; point_index would be ambiguous"
        )
    return files


def read_labeled_points(path: str | Path, columns: list[str]) -> pl.DataFrame:
    """Read processed/labeled/points (global row order = point_index) and check its order."""
    files = labeled_point_files(path)
    cols = list(dict.fromkeys(["recording", "stamp_ns", *columns]))
    table = pads.dataset(files, format="parquet").to_table(columns=cols)
    df = pl.from_arrow(table)
    if df.height == 0:
        raise ValueError(f"{path}: no returns")
    rec = df["recording"]
    if rec.null_count() or df["stamp_ns"].null_count():
        raise ValueError(f"{path}: null recording or stamp_ns")
    bad = df.select(
        (
            (pl.col("recording") < pl.col("recording").shift(1))
            | (
                (pl.col("recording") == pl.col("recording").shift(1))
                & (pl.col("stamp_ns") < pl.col("stamp_ns").shift(1))
            )
        )
        .fill_null(False)
        .arg_true()
    )
    if bad.height:
        i = int(bad.item(0, 0))
        raise ValueError(
            f"{path}: rows not sorted by (recording, stamp_ns) at point_index {i}: "
            f"{df.row(i - 1, named=True)} then {df.row(i, named=True)}"
        )
    if "label" in cols:
        lab = df["label"]
        if lab.null_count() or lab.min() < 0 or lab.max() >= NUM_CLASSES:
            i = int(
                df.select(
                    (
                        (pl.col("label") < 0)
                        | (pl.col("label") >= NUM_CLASSES)
                        | pl.col("label").is_null()
                    ).arg_true()
                ).item(0, 0)
            )
            raise ValueError(
                f"{path}: label at point_index {i} is {lab[i]!r}; expected a class "
                f"id 0..{NUM_CLASSES - 1} ({', '.join(CLASS_NAMES)})"
            )
    for c in FEATURES:
        if c in cols:
            s = df[c]
            nonfinite = s.is_null() | ~s.cast(pl.Float64).is_finite().fill_null(False)
            if nonfinite.any():
                i = int(nonfinite.arg_true()[0])
                raise ValueError(
                    f"{path}: {c} at point_index {i} ({df.row(i, named=True)}) is "
                    "null or not finite"
                )
    return df


# --------------------------------------------------------------------------- scaling


def fit_scale(values: np.ndarray, percentile: float) -> np.ndarray:
    """Per-feature scale = percentile of |value| (max |value|, then 1, where that is 0)."""
    absval = np.abs(values.astype(np.float64))
    scale = np.percentile(absval, percentile, axis=0)
    fallback = absval.max(axis=0)
    scale = np.where(scale > 0, scale, np.where(fallback > 0, fallback, 1.0))
    return scale.astype(np.float32)


# --------------------------------------------------------------------------- npz writing


def write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Uncompressed .npz (np.load-able) with fixed zip timestamps: byte-identical reruns."""
    path = Path(path)
    tmp = _tmp_beside(path)
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
            for name in sorted(arrays):
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.external_attr = 0o644 << 16
                with zf.open(info, "w", force_zip64=True) as fh:
                    np.lib.format.write_array(
                        fh, np.ascontiguousarray(arrays[name]), allow_pickle=False
                    )
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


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
            f"{SPLIT_WINDOWS} does not match {LABELED_POINTS} (stale split?): "
            f"first mismatching windows {mismatch.head(3).to_dicts()}"
        )

    feats = np.column_stack([points[c].to_numpy().astype(np.float32) for c in FEATURES])
    labels = points["label"].to_numpy().astype(np.int8)
    moving = points["doppler"].to_numpy() != 0

    sw = split_windows.with_columns(pl.lit(0, pl.Int32).alias("copy"))
    train_orig = sw.filter(pl.col("split") == "train")
    val = sw.filter(pl.col("split") == "val")
    if train_orig.height == 0 or val.height == 0:
        raise ValueError(
            f"{SPLIT_WINDOWS}: {train_orig.height} train and {val.height} val "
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
            f"{TRAIN_WINDOWS}: samples that are not training windows of "
            f"{SPLIT_WINDOWS} (or stale): {bad.head(3).to_dicts()}"
        )
    ts = ts.sort(["recording", "window", "copy"])

    # scale once at the source (scaled = raw / scale), then gather
    feats_scaled = feats / scale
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
    # chunk 0 of each window is its Algorithm-1 sample (same RNG): that is val.npz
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


def main() -> None:
    from pipeline.core.params import load_params

    params = load_params()
    p = params.window
    points = read_labeled_points(LABELED_POINTS, ["label", *FEATURES])
    split_windows = pl.read_parquet(output_file(SPLIT_WINDOWS, "split"))
    train_samples = pl.read_parquet(output_file(TRAIN_WINDOWS, "oversample"))
    if split_windows["window_length_ms"][0] != p.length_ms:
        raise ValueError(
            f"{SPLIT_WINDOWS} was cut with window.length_ms="
            f"{split_windows['window_length_ms'][0]}, params say {p.length_ms}"
        )
    arrays, scaling, report = build_windows(
        points, split_windows, train_samples, p.length_ms, p.points, p.seed, p.scale_percentile
    )
    with output_dir(OUT_DIR, "window") as out:
        for name, arr in arrays.items():
            write_npz(out / f"{name}.npz", arr)
        write_json(scaling, out / "scaling.json")
    write_json(report, REPORT)
    print(
        f"window: {report['samples']} samples; packed airplane fraction in train "
        f"{report['packed_airplane_fraction_train']:.4f}"
    )


if __name__ == "__main__":
    main()
