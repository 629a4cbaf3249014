"""Block split (stage `split`): whole time blocks to train or validation, stratified, guarded.

Random 200 ms windows would leak near-duplicate neighbours into validation, so each recording
is cut into contiguous blocks of `split.block_s` seconds (whole windows; halved down to
`split.min_block_s` only when that recording cannot be stratified otherwise) and blocks are
assigned whole. Each recording is assigned on its own, seeded by a hash of `split.seed` and
its name, so adding or removing a flight never moves another flight's windows. The
assignment is a seeded search: many random block orders, each filled into validation up to
`split.val_fraction` of the returns, scored on how close every class's validation share is to
`val_fraction` (must lie within [class_val_min, class_val_max], every class in both splits),
then refined by single-block flips; the campaign as a whole must then meet the same bounds.
Between a training block and a validation block, the `guard_windows` windows of the
validation block next to the boundary are excluded ("guard") and counted.

Outputs: processed/split/windows.parquet (one row per non-empty window), reports/data/split.json.
"""

from __future__ import annotations

import hashlib

import numpy as np
import polars as pl

from pipeline.core.base.schema import CLASS_NAMES, NUM_CLASSES
from pipeline.core.dataset.packing import window_ids_expr, window_length_ns

COUNT_COLS = [f"n_{c}" for c in CLASS_NAMES]


def window_table(points: pl.DataFrame, length_ms: float) -> pl.DataFrame:
    """One row per non-empty window: recording, window, start_ns, row_start, n_returns,
    n_<class>."""
    L = window_length_ns(length_ms)
    pts = (
        points.select("recording", "stamp_ns", "label")
        .with_row_index("row")
        .with_columns(
            window_ids_expr(length_ms).alias("window"),
            pl.col("stamp_ns").min().over("recording").alias("origin_ns"),
        )
    )
    return pts.group_by(["recording", "window"], maintain_order=True).agg(
        (pl.col("origin_ns").first() + pl.col("window").first() * L).alias("start_ns"),
        pl.col("row").first().cast(pl.Int64).alias("row_start"),
        pl.len().cast(pl.Int32).alias("n_returns"),
        *[
            (pl.col("label") == i).sum().cast(pl.Int32).alias(COUNT_COLS[i])
            for i in range(NUM_CLASSES)
        ],
    )


def _windows_per_block(block_s: float, length_ms: float) -> int:
    ratio = block_s * 1000.0 / length_ms
    wpb = int(round(ratio))
    if wpb < 1 or abs(ratio - wpb) > 1e-6:
        raise ValueError(
            f"split.block_s={block_s} s is not a whole number of "
            f"window.length_ms={length_ms} ms windows"
        )
    return wpb


def _evaluate(V: np.ndarray, blocks: dict, vf: float, lo: float, hi: float):
    """Score candidate assignments V (K, B) bool (True = validation), guards included."""
    Vf = V.astype(np.float64)
    prev_train = np.zeros_like(V)
    prev_train[:, 1:] = blocks["prev"][1:] & ~V[:, :-1]
    next_train = np.zeros_like(V)
    next_train[:, :-1] = blocks["next"][:-1] & ~V[:, 1:]
    val = Vf @ blocks["C"] - (V & prev_train) @ blocks["H"] - (V & next_train) @ blocks["T"]
    train = (1.0 - Vf) @ blocks["C"]
    present = blocks["C"].sum(axis=0) > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(val + train > 0, val / (val + train), 0.0)
    overall = val.sum(axis=1) / np.maximum((val + train).sum(axis=1), 1)
    dev = np.abs(frac - vf)[:, present]
    score = dev.max(axis=1, initial=0.0) + np.abs(overall - vf)
    fp = frac[:, present]
    violation = (np.clip(lo - fp, 0, None) + np.clip(fp - hi, 0, None)).sum(axis=1) + (
        (val[:, present] == 0) | (train[:, present] == 0)
    ).sum(axis=1)
    return score, violation, frac, overall


def assign_blocks(
    blocks: dict,
    vf: float,
    lo: float,
    hi: float,
    seed: int,
    candidates: int,
    refine_steps: int = 200,
):
    """Seeded search over block assignments; returns (V (B,) bool, info dict)."""
    C = blocks["C"]
    n_blocks = C.shape[0]
    if n_blocks < 2:
        raise ValueError(f"only {n_blocks} time block(s): cannot split; lower split.block_s")
    tot = C.sum(axis=1)
    rng = np.random.default_rng(seed)
    order = np.argsort(rng.random((candidates, n_blocks)), axis=1)
    sorted_tot = tot[order]
    before = np.cumsum(sorted_tot, axis=1) - sorted_tot
    take = before + sorted_tot / 2 < vf * tot.sum()  # fill validation to about val_fraction
    take[:, 0] = True  # both splits non-empty
    take[:, -1] = False
    V = np.zeros((candidates, n_blocks), dtype=bool)
    np.put_along_axis(V, order, take, axis=1)
    score, violation, _, _ = _evaluate(V, blocks, vf, lo, hi)
    feasible = violation == 0
    objective = violation * 10.0 + score
    best = int(np.argmin(objective))  # first minimum: deterministic
    v = V[best].copy()
    cur = float(objective[best])
    # refinement: best single-block flip while it improves
    flips = 0
    eye = np.eye(n_blocks, dtype=bool)
    for _ in range(refine_steps):
        cand = v[None, :] ^ eye
        cand = cand[cand.any(axis=1) & ~cand.all(axis=1)]
        if cand.shape[0] == 0:
            break
        s, vio, _, _ = _evaluate(cand, blocks, vf, lo, hi)
        obj = vio * 10.0 + s
        i = int(np.argmin(obj))
        if obj[i] >= cur - 1e-12:
            break
        v, cur = cand[i], float(obj[i])
        flips += 1
    s, vio, frac, overall = _evaluate(v[None, :], blocks, vf, lo, hi)
    info = {
        "candidates": candidates,
        "feasible_candidates": int(feasible.sum()),
        "refinement_flips": flips,
        "score": float(s[0]),
        "violation": float(vio[0]),
        "stratified": bool(vio[0] == 0),
    }
    return v, info


def _blocks(windows: pl.DataFrame, wpb: int, g: int):
    """Per-block class counts, guard-region counts (head/tail windows) and adjacency."""
    w = windows.with_columns(
        (pl.col("window") // wpb).alias("block"), (pl.col("window") % wpb).alias("_local")
    )
    bl = (
        w.group_by(["recording", "block"], maintain_order=True)
        .agg(
            *[pl.col(c).sum() for c in COUNT_COLS],
            *[pl.col(c).filter(pl.col("_local") < g).sum().alias(f"h_{c}") for c in COUNT_COLS],
            *[
                pl.col(c)
                .filter((pl.col("_local") >= wpb - g) & (pl.col("_local") >= g))
                .sum()
                .alias(f"t_{c}")
                for c in COUNT_COLS
            ],
        )
        .sort(["recording", "block"])
    )
    rec = bl["recording"].to_numpy()
    blk = bl["block"].to_numpy()
    same_prev = np.zeros(bl.height, dtype=bool)
    same_prev[1:] = (rec[1:] == rec[:-1]) & (blk[1:] == blk[:-1] + 1)
    same_next = np.zeros(bl.height, dtype=bool)
    same_next[:-1] = same_prev[1:]
    blocks = {
        "C": bl.select(COUNT_COLS).to_numpy().astype(np.float64),
        "H": bl.select([f"h_{c}" for c in COUNT_COLS]).to_numpy().astype(np.float64),
        "T": bl.select([f"t_{c}" for c in COUNT_COLS]).to_numpy().astype(np.float64),
        "prev": same_prev,
        "next": same_next,
    }
    return w, rec, blk, blocks


def recording_seed(seed: int, recording: str) -> int:
    """A recording's own search seed: a hash of `split.seed` and its name, so a recording's
    assignment depends on nothing but its own windows (adding a flight moves no old window)."""
    digest = hashlib.sha256(f"{seed}\x00{recording}".encode()).digest()
    return int.from_bytes(digest[:8], "little")


def _split_recording(windows: pl.DataFrame, p, length_ms: float, seed: int):
    """One recording: blocks of `block_s`, halved (not below `min_block_s`) while the
    recording's own assignment is not stratified; the best assignment found is kept."""
    wpb_max = _windows_per_block(p.block_s, length_ms)
    wpb_min = max(1, int(np.ceil(p.min_block_s * 1000.0 / length_ms - 1e-9)))
    g = p.guard_windows
    tried = []
    wpb = wpb_max
    best = None
    while True:
        w, rec, blk, blocks = _blocks(windows, wpb, g)
        if rec.size >= 2:
            v, info = assign_blocks(
                blocks,
                p.val_fraction,
                p.class_val_min,
                p.class_val_max,
                seed,
                p.search_candidates,
            )
            tried.append({"block_s": wpb * length_ms / 1000.0, "stratified": info["stratified"]})
            key = (info["violation"], info["score"])
            if best is None or key < best[0]:
                best = (key, wpb, w, rec, blk, blocks, v, info)
            if info["stratified"]:
                break
        if wpb // 2 < wpb_min:
            break
        wpb //= 2
    if best is None:
        # a recording shorter than two of the smallest blocks goes whole, by its hash
        w, rec, blk, blocks = _blocks(windows, wpb, g)
        v = np.full(rec.size, (seed >> 11) / 2.0**53 < p.val_fraction)
        info = {"stratified": False, "violation": float("nan"), "score": float("nan")}
        tried.append({"block_s": wpb * length_ms / 1000.0, "stratified": False, "whole": True})
        best = (None, wpb, w, rec, blk, blocks, v, info)
    _, wpb, w, rec, blk, blocks, v, info = best
    prev_train = blocks["prev"] & np.concatenate([[False], ~v[:-1]])
    next_train = blocks["next"] & np.concatenate([~v[1:], [False]])
    bt = pl.DataFrame(
        {"recording": rec, "block": blk, "_val": v, "_pt": prev_train, "_nt": next_train}
    )
    out = w.join(bt, on=["recording", "block"], how="left").with_columns(
        pl.when(~pl.col("_val"))
        .then(pl.lit("train"))
        .when(
            (pl.col("_pt") & (pl.col("_local") < g))
            | (pl.col("_nt") & (pl.col("_local") >= wpb - g))
        )
        .then(pl.lit("guard"))
        .otherwise(pl.lit("val"))
        .alias("split"),
        pl.lit(length_ms, pl.Float64).alias("window_length_ms"),
    )
    summary = {
        "block_s": wpb * length_ms / 1000.0,
        "blocks": int(rec.size),
        "val_blocks": int(v.sum()),
        "windows_per_block": wpb,
        "stratified": bool(info["stratified"]),
        "tried_block_s": [t["block_s"] for t in tried],
    }
    return out, summary


SPLIT_COLUMNS = (
    "recording",
    "window",
    "start_ns",
    "block",
    "split",
    "row_start",
    "n_returns",
    *COUNT_COLS,
    "window_length_ms",
)


def split_recording(windows: pl.DataFrame, p, length_ms: float) -> tuple[pl.DataFrame, dict]:
    """One recording's window table -> (its table with block and split, its summary): the
    per-recording `split` stage. Seeded by `recording_seed`, so it depends on nothing but
    the recording's own windows."""
    names = windows["recording"].unique().to_list()
    if len(names) != 1:
        raise ValueError(f"split: one recording's windows expected, got {sorted(names)[:5]}")
    part, summary = _split_recording(windows, p, length_ms, recording_seed(p.seed, names[0]))
    return part.select(*SPLIT_COLUMNS).sort(["recording", "window"]), summary


def campaign_split(tables: pl.DataFrame, per_recording: dict, p) -> dict:
    """The campaign's split (every recording's table, concatenated) checked as a whole:
    every class's validation share within [class_val_min, class_val_max] (refused unless
    `split.require_stratified` is false). Returns reports/data/split.json."""
    if tables.height == 0:
        raise ValueError("split: no windows to split")
    report = _report(tables, per_recording, p)
    if not report["search"]["stratified"] and p.require_stratified:
        raise ValueError(
            "split: the per-recording block assignments do not put every class's validation "
            f"share within [{p.class_val_min}, {p.class_val_max}] with the class in both "
            f"splits (got {report['val_share_per_class']}); lower split.min_block_s or set "
            "split.require_stratified: false"
        )
    return report


def split_windows(windows: pl.DataFrame, p, length_ms: float) -> tuple[pl.DataFrame, dict]:
    """Pure core: a whole campaign's window table -> (window table with block and split,
    report): split_recording for each recording, then campaign_split."""
    parts, per_recording = [], {}
    for recording in sorted(windows["recording"].unique().to_list()):
        part, per_recording[recording] = split_recording(
            windows.filter(pl.col("recording") == recording), p, length_ms
        )
        parts.append(part)
    if not parts:
        raise ValueError("split: no windows to split")
    out = pl.concat(parts).sort(["recording", "window"])
    return out, campaign_split(out, per_recording, p)


def _report(out: pl.DataFrame, per_recording: dict, p) -> dict:
    per = out.group_by("split").agg(
        pl.len().alias("windows"),
        pl.col("n_returns").sum().alias("returns"),
        *[pl.col(c).sum() for c in COUNT_COLS],
    )
    rows = {r["split"]: r for r in per.to_dicts()}
    report: dict = {}
    for s in ("train", "val", "guard"):
        r = rows.get(s, {})
        report[s] = {
            "windows": int(r.get("windows", 0) or 0),
            "returns": int(r.get("returns", 0) or 0),
            "returns_per_class": {c: int(r.get(f"n_{c}", 0) or 0) for c in CLASS_NAMES},
        }
    per_class_windows = {}
    for s in ("train", "val", "guard"):
        sub = out.filter(pl.col("split") == s)
        per_class_windows[s] = {c: int((sub[f"n_{c}"] > 0).sum()) for c in CLASS_NAMES}
        report[s]["windows_with_class"] = per_class_windows[s]
    tr, va = report["train"], report["val"]
    report["val_share_per_class"] = {
        c: (
            va["returns_per_class"][c] / (tr["returns_per_class"][c] + va["returns_per_class"][c])
            if tr["returns_per_class"][c] + va["returns_per_class"][c]
            else None
        )
        for c in CLASS_NAMES
    }
    report["val_share_returns"] = va["returns"] / max(1, tr["returns"] + va["returns"])
    report["absent_classes"] = [
        c
        for c in CLASS_NAMES
        if tr["returns_per_class"][c]
        + va["returns_per_class"][c]
        + report["guard"]["returns_per_class"][c]
        == 0
    ]
    blocks_total = sum(r["blocks"] for r in per_recording.values())
    blocks_val = sum(r["val_blocks"] for r in per_recording.values())
    block_lengths = sorted({r["block_s"] for r in per_recording.values()})
    report["blocks"] = {
        "total": blocks_total,
        "val": blocks_val,
        "train": blocks_total - blocks_val,
        "block_s": block_lengths,  # the lengths used; each recording's in "recordings"
    }
    report["guard_windows_per_boundary"] = p.guard_windows
    report["params"] = {
        "block_s": p.block_s,
        "min_block_s": p.min_block_s,
        "val_fraction": p.val_fraction,
        "seed": p.seed,
        "class_val_min": p.class_val_min,
        "class_val_max": p.class_val_max,
    }
    present = [c for c in CLASS_NAMES if c not in report["absent_classes"]]
    shares = report["val_share_per_class"]
    report["search"] = {
        "method": "per_recording",
        "candidates": p.search_candidates,
        "stratified": all(
            tr["returns_per_class"][c] > 0
            and va["returns_per_class"][c] > 0
            and p.class_val_min <= shares[c] <= p.class_val_max
            for c in present
        ),
        "recordings_stratified": sum(r["stratified"] for r in per_recording.values()),
    }
    report["recordings"] = per_recording
    return report
