"""The tracker's input on the validation recordings (stage `track`): every validation
return scored once (val_all's `valid` slots, the returns evaluate scores) with the model's
class probabilities, its window, ENU position, Doppler, the host's synchronised position and,
for a simulated campaign, the truth's `object` and class."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base.schema import CLASS_IDS, CLASS_NAMES, KEY_DTYPES, NUM_CLASSES
from pipeline.core.dataset.samples import Model, Windows
from pipeline.core.dataset.shards import iter_input_shards
from pipeline.core.tracking.recording import PROB_COLUMNS

HOST_COLUMNS = ("host_e", "host_n", "host_u")


def predicted_returns(model: Model, w: Windows, where: str = "") -> pl.DataFrame:
    """`point_index`, `window` and prob_<class> of every scored return (each once), sorted by
    point_index; the model runs shard by shard, as evaluate's predict_labels does."""
    pis, wins, probs = [], [], []
    for lo, hi, x in iter_input_shards(w.inputs(model.features)):
        proba = np.asarray(model.predict_proba(x), dtype=np.float32)
        if proba.shape != tuple(x.shape[:2]) + (NUM_CLASSES,):
            raise ValueError(f"{where}: predict_proba returned {proba.shape}")
        sc = w.scored[lo:hi]
        pis.append(w.point_index[lo:hi][sc])
        wins.append(np.broadcast_to(w.window[lo:hi, None], sc.shape)[sc])
        probs.append(proba[sc])
    pi = np.concatenate(pis).astype(np.int64)
    order = np.argsort(pi, kind="stable")
    pr = np.concatenate(probs)[order]
    return pl.DataFrame(
        {
            "point_index": pi[order],
            "window": np.concatenate(wins).astype(np.int64)[order],
            **{c: pr[:, k] for k, c in enumerate(PROB_COLUMNS)},
        }
    )


def load_truth_objects(path: Path) -> pl.DataFrame | None:
    """truth/<recording>.parquet as `stamp_ns`, `point`, `truth` (class id), `object`; None
    where the campaign has no truth for the recording."""
    if not path.is_file():
        return None
    t = pl.read_parquet(path, columns=["stamp_ns", "point", "label", "object"])
    bad = ~t["label"].is_in(list(CLASS_NAMES))
    if bad.any():
        raise ValueError(f"{path}: unknown class {t.filter(bad)['label'][0]!r}")
    return t.select(
        pl.col("stamp_ns").cast(KEY_DTYPES["stamp_ns"]),
        pl.col("point").cast(KEY_DTYPES["point"]),
        pl.col("label").replace_strict(CLASS_IDS, return_dtype=pl.Int8).alias("truth"),
        pl.col("object").cast(pl.String),
    )


def recording_returns(
    pred: pl.DataFrame, sync: pl.DataFrame, truth: pl.DataFrame | None
) -> tuple[pl.DataFrame, int]:
    """One recording's tracker input and the number of its returns left out for want of a
    host pose (sync keeps them, with null poses; they are counted, not tracked). `pred`: its
    rows of predicted_returns with the labelled points' `stamp_ns`, `point`, `e n u`,
    `doppler` gathered in; `sync`: its processed/sync/points (key + host_e/n/u); a predicted
    return without a row there is an error."""
    s = sync.select("stamp_ns", "point", *HOST_COLUMNS).with_columns(_in_sync=pl.lit(True))
    df = pred.join(s, on=["stamp_ns", "point"], how="left")
    missing = df.filter(pl.col("_in_sync").is_null()).height
    if missing:
        raise ValueError(f"{missing} predicted returns have no row in processed/sync/points")
    posed = pl.all_horizontal(
        [pl.col(c).is_not_null() & pl.col(c).is_not_nan() for c in (*HOST_COLUMNS, "e", "n", "u")]
    )
    n_all = df.height
    df = df.filter(posed).drop("_in_sync")
    if truth is not None:
        df = df.join(truth, on=["stamp_ns", "point"], how="left")
    return df, n_all - df.height
