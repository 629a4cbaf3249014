"""The tracker's input on the validation recordings (stage `track`): every validation
return scored once (val_all's `valid` slots, the returns evaluate scores) with the model's
class probabilities, its window, ENU position, Doppler, the host's synchronised position and,
for a simulated campaign, the truth's `object` and class; for a real one, the cooperative
targets' synchronised GPS positions and the GPS labels, from which gps_truth_objects makes
the truth objects."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base.schema import CLASS_IDS, CLASS_NAMES, KEY_DTYPES, NUM_CLASSES
from pipeline.core.dataset.samples import Model, Windows
from pipeline.core.dataset.shards import iter_input_shards
from pipeline.core.tracking.metrics import objects_per_window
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
    pred: pl.DataFrame,
    sync: pl.DataFrame,
    truth: pl.DataFrame | None,
    sync_columns: tuple[str, ...] = (),
) -> tuple[pl.DataFrame, int]:
    """One recording's tracker input and the number of its returns left out for want of a
    host pose (sync keeps them, with null poses; they are counted, not tracked). `pred`: its
    rows of predicted_returns with the labelled points' `stamp_ns`, `point`, `e n u`,
    `doppler` gathered in; `sync`: its processed/sync/points (key + host_e/n/u and the
    `sync_columns` carried along); a predicted return without a row there is an error."""
    s = sync.select("stamp_ns", "point", *HOST_COLUMNS, *sync_columns).with_columns(
        _in_sync=pl.lit(True)
    )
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


def target_columns(targets: dict[str, str]) -> tuple[str, ...]:
    """sync's columns of the targets' synchronised GPS positions (`<drone>_e/_n/_u`)."""
    return tuple(f"{d}_{c}" for d in targets for c in "enu")


def gps_truth_objects(
    df: pl.DataFrame,
    gps_labels: pl.DataFrame,
    targets: dict[str, str],
    hazard_classes: list[str] | tuple[str, ...],
) -> pl.DataFrame:
    """Truth objects of a campaign without simulator truth, from its cooperative targets
    (`targets`: drone -> class, the role: target drones of campaign.yaml): per window, each
    target whose GPS gate labelled at least one of the window's returns (label_gps, the
    paper's inequality (1)), at the target's own logged position there (the mean over those
    returns of its synchronised `<drone>_e/_n/_u`, sync's interpolation of its log). A return
    labelled with a class that two targets share goes to the nearer one. Columns as
    metrics.truth_objects (`window`, `object` = the drone, `class`, `e n u`, `t_ns`,
    `returns`).

    `df`: the tracker input (recording_returns, with target_columns carried from sync);
    `gps_labels`: processed/labels/gps/<recording>.parquet (key + class id)."""
    out_schema = {"window": pl.Int64, "object": pl.String, "class": pl.String,
                  "e": pl.Float64, "n": pl.Float64, "u": pl.Float64, "t_ns": pl.Int64,
                  "returns": pl.UInt32}  # fmt: skip
    drones = [d for d, c in targets.items() if c in hazard_classes]
    lab = df.join(
        gps_labels.select(
            pl.col("stamp_ns").cast(KEY_DTYPES["stamp_ns"]),
            pl.col("point").cast(KEY_DTYPES["point"]),
            pl.col("label").cast(pl.Int64).alias("_gps"),
        ),
        on=["stamp_ns", "point"],
        how="inner",
    )
    if not drones or lab.height == 0:
        return pl.DataFrame(schema=out_schema)
    enu = lab.select("e", "n", "u").to_numpy()
    label = lab["_gps"].to_numpy()
    tpos = [lab.select(f"{d}_e", f"{d}_n", f"{d}_u").to_numpy().astype(np.float64) for d in drones]
    dist = np.full((lab.height, len(drones)), np.inf)
    for k, d in enumerate(drones):
        with np.errstate(invalid="ignore"):
            dk = np.linalg.norm(enu - tpos[k], axis=1)
        ok = (label == CLASS_IDS[targets[d]]) & np.isfinite(dk)
        dist[ok, k] = dk[ok]
    has = np.isfinite(dist).any(axis=1)
    best = dist.argmin(axis=1)
    pos = np.stack(tpos)[best, np.arange(lab.height)]  # each return's nearest target
    returns = pl.DataFrame(
        {
            "window": lab["window"].cast(pl.Int64),
            "t_ns": lab["stamp_ns"].cast(pl.Int64),
            "object": np.array(drones, dtype=object)[best].astype(str),
            "e": pos[:, 0],
            "n": pos[:, 1],
            "u": pos[:, 2],
        }
    ).filter(pl.Series(has))
    returns = returns.with_columns(
        pl.col("object").replace_strict(targets, return_dtype=pl.String).alias("class")
    )
    return objects_per_window(returns).select(list(out_schema))
