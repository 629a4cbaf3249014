"""Oversampling (campaign-wide `window` stage): replicate training windows holding airplanes.

Training split only (the split is made before anything is duplicated, so copies never reach
validation). Airplane windows whose airplane share exceeds the target (copying the others
would lower the fraction) get copies round-robin in a seeded order until airplane returns
are at least `oversample.airplane_fraction` of the training returns (counted before packing:
a copy adds all of its window's returns). The fewest copies that reach the target are used.
Copies (copy >= 1) carry the augmentation parameters the `window` stage applies. A campaign
without airplane returns in training is not refused: nothing is replicated and the report's
`decision` says why (the window stage prints it once).

The table (one row per training sample to pack) goes to processed/windows/train_samples.parquet,
the report to reports/data/oversample.json.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline.core.base import paths

CLASS_COL = "n_airplane"


def oversample(windows: pl.DataFrame, p) -> tuple[pl.DataFrame, dict]:
    """Pure core: split window table -> (training samples table, report)."""
    train = windows.filter(pl.col("split") == "train").sort(["recording", "window"])
    if train.height == 0:
        raise ValueError(f"{paths.SPLIT_DIR}: no training windows")
    n = train["n_returns"].to_numpy().astype(np.int64)
    a = train[CLASS_COL].to_numpy().astype(np.int64)
    total, air = int(n.sum()), int(a.sum())
    target = p.airplane_fraction
    # a copy of a window whose airplane share is below the target lowers the fraction: skip
    candidates = np.flatnonzero((a > 0) & (a > target * n))
    copies_of = np.zeros(train.height, dtype=np.int64)
    decision = None
    if air == 0 and target > 0:
        # a class the campaign does not have: nothing to oversample (not a failure)
        decision = (
            "the campaign's training windows hold no airplane returns: airplane is not "
            f"present, oversample.airplane_fraction={target} applies to nothing and no "
            "window is replicated"
        )
    elif air / total < target:
        if candidates.size == 0:
            raise ValueError(
                f"no training window has an airplane share above "
                f"oversample.airplane_fraction={target}: replicating them "
                "cannot reach it"
            )
        a_round, n_round = a[candidates].sum(), n[candidates].sum()
        if a_round / n_round <= target:
            raise ValueError(
                f"airplane windows hold only {a_round / n_round:.4f} airplane returns; "
                f"replicating them cannot reach oversample.airplane_fraction={target}"
            )
        order = candidates[np.random.default_rng(p.seed).permutation(candidates.size)]
        rounds = int(np.ceil((target * total - air) / (a_round - target * n_round))) + 1
        seq = np.tile(order, rounds)
        frac = (air + np.cumsum(a[seq])) / (total + np.cumsum(n[seq]))
        n_copies = int(np.argmax(frac >= target)) + 1  # frac reaches target within `rounds`
        copies_of = np.bincount(seq[:n_copies], minlength=train.height)

    base = train.select("recording", "window", "n_returns", CLASS_COL).with_columns(
        pl.lit(0, pl.Int32).alias("copy")
    )
    rep = base.with_columns(pl.Series("_k", copies_of)).filter(pl.col("_k") > 0)
    copies = (
        rep.with_columns(pl.int_ranges(1, pl.col("_k") + 1, dtype=pl.Int32).alias("copy"))
        .explode("copy")
        .drop("_k")
    )
    samples = (
        pl.concat([base, copies.select(base.columns)])
        .with_columns(
            pl.lit(p.seed, pl.Int64).alias("aug_seed"),
            pl.when(pl.col("copy") > 0)
            .then(p.jitter_m)
            .otherwise(0.0)
            .cast(pl.Float32)
            .alias("jitter_m"),
            pl.when(pl.col("copy") > 0)
            .then(p.power_jitter_db)
            .otherwise(0.0)
            .cast(pl.Float32)
            .alias("power_jitter_db"),
        )
        .sort(["recording", "window", "copy"])
    )
    after_total = int(samples["n_returns"].sum())
    after_air = int(samples[CLASS_COL].sum())
    val = windows.filter(pl.col("split") == "val")
    report = {
        "airplane_present": air > 0,
        "decision": decision,
        "target_airplane_fraction": target,
        "airplane_fraction_before": air / total,
        "airplane_fraction_after": after_air / after_total,
        "train_returns_before": total,
        "train_returns_after": after_total,
        "airplane_returns_before": air,
        "airplane_returns_after": after_air,
        "train_windows": train.height,
        "airplane_windows": int((a > 0).sum()),
        "replicated_windows": int((copies_of > 0).sum()),
        "airplane_windows_below_target_share": int(((a > 0) & ~(a > target * n)).sum()),
        "copies_added": int(copies_of.sum()),
        "copies_per_airplane_window": {
            "min": int(copies_of[candidates].min()) if copies_of.any() else 0,
            "max": int(copies_of[candidates].max()) if copies_of.any() else 0,
        },
        "train_samples": samples.height,
        "val_windows_untouched": val.height,
        "augmentation": {
            "jitter_m": p.jitter_m,
            "power_jitter_db": p.power_jitter_db,
            "seed": p.seed,
        },
    }
    return samples, report
