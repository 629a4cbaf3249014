"""Windows and the paper's Algorithm 1: one copy of each, shared by window, split, evaluate and
predict.

Algorithm 1: the moving returns (Doppler != 0) shuffled, then the static returns shuffled,
then ``take(points, cycle(...))``. A window with >= `points` returns keeps `points` distinct
returns, moving first; a window with n < `points` returns repeats each return floor or
ceil(points / n) times.

The shuffle is drawn from an RNG seeded per window, ``window_rng(seed, recording, window, copy)``,
so any code that packs the same window gets the same sample. A shuffle is the stable order of
one uniform key per return (``rng.random(n)``), moving first: ``np.lexsort((keys, ~moving))``.
That makes the per-window helpers (`pack_window`, `pack_all`) and the vectorised packer
(`pack_many`) give identical rows.
"""

from __future__ import annotations

import zlib

import numpy as np
import polars as pl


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
