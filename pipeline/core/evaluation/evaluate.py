"""Scoring trained models on the validation windows: the evaluate stage's core.

Two protocols (core.dataset.samples.PROTOCOLS), both reported and named everywhere:
- `all_returns` (headline): every validation return scored once;
- `sampled`: the packed points of each window exactly as the paper scores them (Algorithm 1
  cycles returns, so a return may count more than once).
Tables are written by core.evaluation.report_tables, figures by core.figures.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base import metrics as M
from pipeline.core.base import paths
from pipeline.core.base.params import EvaluateParams
from pipeline.core.base.progress import progress
from pipeline.core.base.registry import BASELINE_KIND
from pipeline.core.base.schema import CLASS_NAMES, NUM_CLASSES
from pipeline.core.dataset.samples import Model, WindowMeta, Windows, check_model, predict_labels


@dataclass
class Scored:
    """One model under one protocol. y_true and point_index are the protocol's own arrays
    (Windows.scored_labels / scored_point_index), the same objects for every model scored."""

    cm: np.ndarray
    metrics: M.ClassMetrics
    y_true: np.ndarray  # scored returns only, flat
    y_pred: np.ndarray  # int8 class ids, aligned with y_true
    point_index: np.ndarray


@dataclass
class ModelResult:
    name: str
    kind: str
    protocols: dict[str, Scored]
    range_table: pl.DataFrame | None = None


@dataclass
class Results:
    models: dict[str, ModelResult]
    counts: dict = field(default_factory=dict)
    bev_recording: str | None = None
    bev_points: pl.DataFrame | None = None  # e, n, label for the BEV recording's scored returns


def score(w: Windows, pred: np.ndarray) -> Scored:
    """``pred``: (N, P) class ids of every slot. Only the predictions are the model's own: one
    byte per scored return (x10 scores ~10 M returns per model over both protocols)."""
    y_pred = pred[w.scored].astype(np.int8)
    cm = M.confusion_matrix(w.scored_labels, y_pred, NUM_CLASSES)
    return Scored(cm, M.class_metrics(cm), w.scored_labels, y_pred, w.scored_point_index)


def range_table(s: Scored, range_m: np.ndarray, edges: list[float]) -> pl.DataFrame:
    """Per-class recall by range bin (all_returns), long format."""
    rec, sup = M.recall_by_bin(s.y_true, s.y_pred, range_m, np.asarray(edges), NUM_CLASSES)
    nb = len(edges) - 1
    return pl.DataFrame(
        {
            "range_lo_m": np.repeat(np.asarray(edges[:-1], dtype=np.float64), NUM_CLASSES),
            "range_hi_m": np.repeat(np.asarray(edges[1:], dtype=np.float64), NUM_CLASSES),
            "class": np.tile(np.asarray(CLASS_NAMES), nb),
            "support": sup.ravel().astype(np.int64),
            "recall": rec.ravel(),
        }
    ).with_columns(pl.col("recall").fill_nan(None))


def choose_bev_recording(w: Windows, requested: str | None) -> str | None:
    """The requested recording, else the validation recording whose labels hold most classes."""
    recs = w.recording
    if requested is not None:
        if requested not in set(recs.tolist()):
            raise ValueError(
                f"evaluate.bev_recording={requested!r} is not a validation recording; "
                f"validation holds {sorted(set(recs.tolist()))}"
            )
        return requested
    if recs.size == 0 or (recs == "").all():
        return None
    best = None
    for rec in sorted(set(recs.tolist())):
        sel = (recs == rec)[:, None] & w.scored
        labels = w.labels[sel]
        key = (np.unique(labels).size, int(labels.size))
        if best is None or key > best[0]:
            best = (key, rec)
    return best[1]


@dataclass
class PointTable:
    """What scoring needs of processed/labeled/points, indexed by point_index: each return's
    label and range, and the rows of the bird's-eye-view recording. The whole table with its
    keys and ENU columns is ~0.8 GB on x10; this is ~0.07 GB plus one recording."""

    n_points: int
    labels: np.ndarray
    range_m: np.ndarray  # NaN where the table has no range_m
    bev_recording: str | None = None
    bev: pl.DataFrame | None = None  # e, n[, u], label, point_index of its scored returns


def point_table(
    points: pl.DataFrame, windows: dict[str, Windows], bev_requested: str | None = None
) -> PointTable:
    """Check every protocol's windows against the labelled points (point_index in range,
    labels equal) and keep what scoring needs. `points` is processed/labeled/points in its
    global row order (row number == point_index), with at least `label` (`range_m` for the
    range bins, `e`, `n` for the BEV figure); the caller may free it afterwards."""
    if "all_returns" not in windows:
        raise ValueError("the all_returns protocol (the val_all split) is required: the headline")
    n_points = points.height
    labels_all = points["label"].to_numpy()  # its own dtype: only compared
    for proto, w in windows.items():
        pi = w.point_index
        bad = (pi < 0) | (pi >= n_points)
        if bad.any():
            raise ValueError(
                f"{w.source or proto}: {int(bad.sum())} point_index values outside "
                f"0..{n_points - 1} (processed/labeled/points has {n_points} rows); first "
                f"{int(pi[bad][0])}"
            )
        mismatch = labels_all[pi] != w.labels
        if mismatch.any():
            i = np.argwhere(mismatch)[0]
            raise ValueError(
                f"{w.source or proto}: {int(mismatch.sum())} labels disagree with "
                f"{paths.LABELED_POINTS}; first at window {i[0]} slot {i[1]}: window label "
                f"{int(w.labels[tuple(i)])}, labeled points {int(labels_all[pi[tuple(i)]])}"
            )
    # range_m as stored (float32): the range bins compare it in float64 either way
    range_m = (
        points["range_m"].to_numpy()
        if "range_m" in points.columns
        else np.full(n_points, np.nan, dtype=np.float32)
    )
    w_all = windows["all_returns"]
    bev_rec = choose_bev_recording(w_all, bev_requested)
    bev = None
    cols = [c for c in ("e", "n", "u") if c in points.columns]
    if bev_rec is not None and {"e", "n"} <= set(cols):
        pi_bev = w_all.point_index[(w_all.recording == bev_rec)[:, None] & w_all.scored]
        bev = points.select(pl.col(cols + ["label"]).gather(pi_bev)).with_columns(
            pl.Series("point_index", pi_bev)
        )
    return PointTable(n_points, labels_all, range_m, bev_rec, bev)


def evaluate(
    models: Mapping[str, Model],
    windows: dict[str, Windows],
    points: pl.DataFrame | PointTable,
    p: EvaluateParams,
    meta: WindowMeta | None = None,
    extra_meta: dict | None = None,
) -> Results:
    """The pure core: predictions, confusion matrices, per-class metrics, range bins, BEV data.

    `points`: processed/labeled/points (see point_table) or its PointTable. `models` is read
    one model at a time (model_io.LazyModels loads each when it is scored and keeps none).
    """
    if not isinstance(points, PointTable):
        points = point_table(points, windows, p.bev_recording)
    counts: dict = {"labeled_points": points.n_points, "protocols": {}}
    for proto, w in windows.items():
        counts["protocols"][proto] = {
            "samples": w.n_windows,
            "windows": int(
                np.unique(np.char.add(np.char.add(w.recording, "/"), w.window.astype(str))).size
            ),
            "slots": int(w.labels.size),
            "scored": int(w.scored.sum()),
            "unique_returns": int(np.unique(w.scored_point_index).size),
            "repeats_not_scored": int(w.labels.size - w.scored.sum()),
        }

    range_all = points.range_m
    # Baselines first: a baseline's memory is handed back when it is freed, the PointNet
    # runtime keeps what it allocated (the heap runtime.keep_freed_memory does not trim; in
    # bf16, oneDNN's primitive cache too), so in this order the peak is the larger of the
    # two rather than their sum (x10, bf16 inference: 3.03 -> 2.65 GB, measured).
    order = [n for n in models if n in BASELINE_KIND]
    order += [n for n in models if n not in BASELINE_KIND]
    results: dict[str, ModelResult] = {}
    for name in progress(order, desc="evaluate", unit="model"):
        model = models[name]
        check_model(model, meta, paths.model_dir(name), extra_meta)
        scored: dict[str, Scored] = {}
        for proto, w in windows.items():
            pred = predict_labels(
                model,
                w.inputs(model.features),
                f"{paths.model_dir(name)} on {w.source or proto}",
            )
            scored[proto] = score(w, pred)
            del pred
        head = scored["all_returns"]
        rt = range_table(head, range_all[head.point_index], p.range_bins_m)
        results[name] = ModelResult(name, getattr(model, "kind", name), scored, rt)
        del model  # the next model loads into the memory this one held
    results = {name: results[name] for name in models}  # reports keep the caller's order

    w_all = windows["all_returns"]
    r_scored = range_all[w_all.scored_point_index]
    lo, hi = p.range_bins_m[0], p.range_bins_m[-1]
    binned = int(((r_scored >= lo) & (r_scored < hi)).sum())
    counts["range_bins"] = {
        "edges_m": list(p.range_bins_m),
        "binned": binned,
        "outside_bins_or_no_range": int(r_scored.size - binned),
    }
    bev = points.bev
    if bev is not None:
        pi_bev = bev["point_index"].to_numpy()
        for name, r in results.items():
            head = r.protocols["all_returns"]
            # The scored returns of this recording, in the same order as pi_bev.
            pred_by_pi = dict_lookup(head.point_index, head.y_pred, pi_bev)
            bev = bev.with_columns(pl.Series(f"pred_{name}", pred_by_pi))
        n_nan = int(
            bev.select(
                pl.any_horizontal(
                    pl.col("e").is_null() | pl.col("e").is_nan(),
                    pl.col("n").is_null() | pl.col("n").is_nan(),
                )
            )
            .to_series()
            .sum()
        )
        counts["bev"] = {
            "recording": points.bev_recording,
            "returns": bev.height,
            "without_enu": n_nan,
        }
    return Results(results, counts, points.bev_recording, bev)


def dict_lookup(keys: np.ndarray, values: np.ndarray, query: np.ndarray) -> np.ndarray:
    """values[keys == q] for each q (keys unique), vectorised through a sort."""
    order = np.argsort(keys, kind="stable")
    pos = np.searchsorted(keys[order], query)
    if pos.size and (pos.max() >= keys.size or not np.array_equal(keys[order][pos], query)):
        raise ValueError("lookup: some query keys are not among the scored returns")
    return values[order][pos]


def mini_reach_m(rt: pl.DataFrame, min_support: int, min_recall: float = 0.5) -> float | None:
    """Upper edge of the farthest range bin where the Mini's recall is >= min_recall."""
    ok = rt.filter(
        (pl.col("class") == "mini")
        & (pl.col("support") >= min_support)
        & (pl.col("recall") >= min_recall)
    )
    return float(ok["range_hi_m"].max()) if ok.height else None


def thin_counts(cm: np.ndarray, max_rows: int) -> np.ndarray:
    """Cell counts scaled to sum to about max_rows (largest remainder; every non-empty cell
    keeps at least one row), so row-normalised plots stay right within 1/max_rows."""
    total = int(cm.sum())
    if total <= max_rows:
        return cm.astype(np.int64)
    target = cm.astype(np.float64) * max_rows / total
    out = np.floor(target).astype(np.int64)
    out[(cm > 0) & (out == 0)] = 1
    short = max_rows - int(out.sum())
    if short > 0:
        frac = np.where(cm > 0, target - np.floor(target), -1.0).ravel()
        order = np.lexsort((np.arange(frac.size), -frac))[:short]  # ties: lowest cell first
        flat = out.ravel()  # a view: out changes with it
        flat[order] += 1
    return out


def confusion_plot_frame(s: Scored, max_rows: int | None = None) -> pl.DataFrame:
    """actual,predicted class names, one row per scored return, sorted (stable diffs).

    With max_rows (evaluate.confusion_plot_max_rows) and more returns than that, the rows are
    thinned in proportion per cell: the row-normalised plot stays right, the counts plot is
    scaled (exact counts are in per_class.md and the PNG).
    """
    names = np.asarray(CLASS_NAMES)
    counts = s.cm if max_rows is None else thin_counts(s.cm, max_rows)
    flat = counts.ravel()
    cells = np.repeat(np.arange(flat.size), flat)
    return pl.DataFrame(
        {"actual": names[cells // NUM_CLASSES], "predicted": names[cells % NUM_CLASSES]}
    )


GENERALISATION_KEYS = ("accuracy", "macro_precision", "macro_recall", "macro_f1", "miou", "returns")


def generalisation_blocks(
    path: Path, model_hashes: dict[str, str], pool: str = "pooled"
) -> dict | None:
    """Per model, a pooled headline of the `generalise` stage's metrics.json, or None where
    the file is absent: ``pool`` `pooled` (protocol `generalisation`: unseen flights and the
    user's campaigns) or `unseen_site` (the other airfields, with the per-class scores).
    Numbers of other models (a model directory's content hash differs) are refused, never
    mixed in."""
    if not path.is_file():
        return None
    try:
        g = json.loads(path.read_text())
        blocks = {}
        for name, want in model_hashes.items():
            entry = g["models"].get(name)
            if entry is None or pool not in entry:
                continue
            if entry["model_sha256"] != want:
                raise ValueError(
                    f"{path}: scored {paths.model_dir(name)} with content hash "
                    f"{entry['model_sha256'][:12]}, the model now has {want[:12]}: rerun "
                    "`generalise` (dvc repro) before evaluate"
                )
            pooled = entry[pool]
            blocks[name] = {k: pooled[k] for k in GENERALISATION_KEYS}
            if pool == "pooled":
                blocks[name]["seeds"] = list(g["seeds"])
                if g.get("campaigns"):
                    blocks[name]["campaigns"] = list(g["campaigns"])
            else:
                blocks[name]["per_class"] = pooled["per_class"]
                blocks[name]["sites"] = list(g["sites"])
    except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"{path}: not the generalise stage's metrics.json ({exc!r})") from None
    return blocks


TRACKS_CLASS_KEYS = (
    "precision",
    "recall",
    "mota",
    "motp",
    "idf1",
    "id_switches",
    "first_confirmed_range_m",
    "cpa_error_m",
)


def tracks_block(path: Path) -> dict | None:
    """The `tracks` entry of reports/metrics.json from stage track's metrics.json:
    per class the object metrics, and false_tracks_per_hour; None where it is absent or the
    campaign had no truth."""
    if not path.is_file():
        return None
    try:
        t = json.loads(path.read_text())
        if not t.get("per_class"):
            return None
        return {
            "per_class": {
                c: {k: v.get(k) for k in TRACKS_CLASS_KEYS} for c, v in t["per_class"].items()
            },
            "false_tracks_per_hour": t.get("false_tracks_per_hour"),
            "model": t.get("model"),
        }
    except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"{path}: not the track stage's metrics.json ({exc!r})") from None


def metrics_json(
    results: Results, generalisation: dict | None = None, unseen_site: dict | None = None
) -> dict:
    out = {}
    for name, r in results.models.items():
        block = M.headline(r.protocols["all_returns"].metrics, CLASS_NAMES)
        block["returns"] = r.protocols["all_returns"].metrics.total
        if "sampled" in r.protocols:
            sm = r.protocols["sampled"].metrics
            block["sampled"] = {
                "accuracy": sm.overall_accuracy,
                "macro_precision": sm.macro_precision,
                "macro_recall": sm.macro_recall,
                "macro_f1": sm.macro_f1,
                "miou": sm.miou,
                "returns": sm.total,
            }
        if generalisation and name in generalisation:
            block["generalisation"] = generalisation[name]
        if unseen_site and name in unseen_site:
            block["unseen_site"] = unseen_site[name]
        out[name] = _round(block)
    return out


HEADLINE_KEYS = {"acc": "accuracy", "f1": "macro_f1", "miou": "miou"}


def headline_json(metrics: dict) -> dict:
    """reports/headline.json: per model the all_returns accuracy, macro F1 and mIoU (and the
    unseen-flight and unseen-site macro F1 where generalise scored them), keyed
    `<short>.<model>` (f1.pointnet): names that no other metrics file uses, so `dvc exp show`
    prints them short (a name two files
    share is shown with its file) and the set fits 120 columns."""
    out: dict = {short: {} for short in [*HEADLINE_KEYS, "unseen_f1", "site_f1"]}
    for name, block in metrics.items():
        for short, key in HEADLINE_KEYS.items():
            out[short][name] = block[key]
        if "generalisation" in block:
            out["unseen_f1"][name] = block["generalisation"]["macro_f1"]
        if "unseen_site" in block:
            out["site_f1"][name] = block["unseen_site"]["macro_f1"]
    return {k: v for k, v in out.items() if v}


def _round(obj):
    if isinstance(obj, dict):
        return {k: _round(v) for k, v in obj.items()}
    if isinstance(obj, float):
        return round(obj, 6) if np.isfinite(obj) else None
    return obj
