"""Stage `evaluate`: score every trained model on the validation windows and write the reports.

Two protocols, both reported and named everywhere:
- `all_returns` (headline): processed/windows/val_all.npz, every validation return scored once
  (the `valid` mask, or the first occurrence of each point_index when there is none);
- `sampled`: processed/windows/val.npz, the 256 packed points per window exactly as the paper
  scores them (Algorithm 1 cycles returns, so a return may count more than once).

Outputs: reports/metrics.json, reports/<model>/per_class.{md,csv} (+ range_recall.csv),
reports/comparison.{md,csv}, reports/figures/*.png, reports/plots/confusion_<model>.csv
(actual,predicted per scored return, for DVC's confusion templates), reports/report.md and
reports/data/evaluate.json (counts: windows, scored returns, duplicates, ...).
"""

from __future__ import annotations

import json
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import polars as pl  # noqa: E402
from tqdm import tqdm  # noqa: E402

from pipeline.core import metrics as M  # noqa: E402
from pipeline.core.io import check_complete, output_dir, write_json, write_text  # noqa: E402
from pipeline.core.params import EvaluateParams, load_params  # noqa: E402
from pipeline.core.schema import CLASS_COLOURS, CLASS_DISPLAY, CLASS_NAMES, FEATURES, NUM_CLASSES  # noqa: E402

MODEL_NAMES: tuple[str, ...] = ("pointnet", "random_forest", "xgboost")
MODEL_DISPLAY = {"pointnet": "PointNet", "random_forest": "Random Forest", "xgboost": "XGBoost"}
PROTOCOLS: tuple[str, ...] = ("all_returns", "sampled")  # headline first
PROTOCOL_FILES = {"all_returns": "val_all.npz", "sampled": "val.npz"}
PROTOCOL_TEXT = {
    "all_returns": "every validation return scored once (val_all.npz)",
    "sampled": "the packed points of each window, as the paper (val.npz; repeats count)",
}
WINDOW_KEYS = ("features", "labels", "point_index")

REPORTS = Path("reports")
WINDOWS_DIR = Path("processed/windows")
LABELED_POINTS = Path("processed/labeled/points")
MODELS_DIR = Path("models")


class Model(Protocol):
    """What evaluate needs of pipeline.core.model_io.LoadedModel."""

    name: str
    kind: str
    class_names: list[str]
    features: list[str]
    scale: np.ndarray
    window: dict

    def predict_proba(self, features: np.ndarray) -> np.ndarray: ...


# ----------------------------------------------------------------------------- inputs


@dataclass
class Windows:
    """One protocol's windows: arrays (N, P[, 5]) plus the mask of returns that are scored."""

    protocol: str
    features: np.ndarray
    labels: np.ndarray
    point_index: np.ndarray
    scored: np.ndarray  # (N, P) bool
    recording: np.ndarray  # (N,) str
    window: np.ndarray  # (N,) window id within its recording (-1 when the npz has none)
    source: str = ""

    @property
    def n_windows(self) -> int:
        return int(self.labels.shape[0])


def first_occurrence(point_index: np.ndarray) -> np.ndarray:
    """(N, P) bool: True at the first slot (row-major) holding each point_index."""
    flat = point_index.ravel()
    _, first = np.unique(flat, return_index=True)
    mask = np.zeros(flat.shape, dtype=bool)
    mask[first] = True
    return mask.reshape(point_index.shape)


def windows_from_arrays(arrays: dict, protocol: str, source: str = "") -> Windows:
    """Validate one npz's arrays and build the scored mask of its protocol."""
    where = source or protocol
    missing = [k for k in WINDOW_KEYS if k not in arrays]
    if missing:
        raise ValueError(f"{where}: missing arrays {missing}; has {sorted(arrays)}")
    features = np.asarray(arrays["features"])
    labels = np.asarray(arrays["labels"])
    point_index = np.asarray(arrays["point_index"])
    if features.ndim != 3 or features.shape[2] != len(FEATURES):
        raise ValueError(f"{where}: features must be (N, P, {len(FEATURES)}), got {features.shape}")
    if labels.shape != features.shape[:2] or point_index.shape != features.shape[:2]:
        raise ValueError(
            f"{where}: labels {labels.shape} and point_index {point_index.shape} must both be "
            f"{features.shape[:2]} (features' N, P)"
        )
    if labels.size and (labels.min() < 0 or labels.max() >= NUM_CLASSES):
        raise ValueError(f"{where}: labels outside 0..{NUM_CLASSES - 1}")
    n = features.shape[0]
    recording = (
        np.asarray(arrays["recording"]).astype(str)
        if "recording" in arrays
        else (np.full(n, "", dtype=str))
    )
    if recording.shape != (n,):
        raise ValueError(f"{where}: recording must be ({n},), got {recording.shape}")
    window = (
        np.asarray(arrays["window"]).astype(np.int64)
        if "window" in arrays
        else (np.full(n, -1, dtype=np.int64))
    )
    if protocol == "sampled":
        scored = np.ones(labels.shape, dtype=bool)
    elif protocol == "all_returns":
        if "valid" in arrays:
            scored = np.asarray(arrays["valid"]).astype(bool)
            if scored.shape != labels.shape:
                raise ValueError(f"{where}: valid must be {labels.shape}, got {scored.shape}")
            pi = point_index[scored]
            if np.unique(pi).size != pi.size:
                raise ValueError(
                    f"{where}: `valid` marks {pi.size - np.unique(pi).size} returns more than once;"
                    " all_returns must score each return once"
                )
        else:
            scored = first_occurrence(point_index)
    else:
        raise ValueError(f"unknown protocol {protocol!r}; expected one of {PROTOCOLS}")
    return Windows(
        protocol,
        features.astype(np.float32, copy=False),
        labels.astype(np.int64),
        point_index.astype(np.int64),
        scored,
        recording,
        window,
        source,
    )


def load_windows(path: Path, protocol: str) -> Windows:
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing (run the `window` stage first)")
    with np.load(path, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    return windows_from_arrays(arrays, protocol, str(path))


# ----------------------------------------------------------------------------- scoring


@dataclass
class Scored:
    """One model under one protocol."""

    cm: np.ndarray
    metrics: M.ClassMetrics
    y_true: np.ndarray  # scored returns only, flat
    y_pred: np.ndarray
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


def check_model(model: Model, scale: np.ndarray | None, where: str) -> None:
    if list(model.class_names) != list(CLASS_NAMES):
        raise ValueError(f"{where}: class_names {list(model.class_names)} != {list(CLASS_NAMES)}")
    if list(model.features) != list(FEATURES):
        raise ValueError(f"{where}: features {list(model.features)} != {list(FEATURES)}")
    if scale is not None and not np.allclose(
        np.asarray(model.scale, dtype=np.float64), scale, rtol=1e-6, atol=0
    ):
        raise ValueError(
            f"{where}: model scale {np.asarray(model.scale).tolist()} differs from "
            f"processed/windows/scaling.json {scale.tolist()}: model and windows are out of step"
        )


def predict_labels(model: Model, features: np.ndarray, where: str = "") -> np.ndarray:
    proba = np.asarray(model.predict_proba(features))
    expected = features.shape[:2] + (NUM_CLASSES,)
    if proba.shape != expected:
        raise ValueError(f"{where}: predict_proba returned {proba.shape}, expected {expected}")
    return proba.argmax(axis=-1).astype(np.int64)


def score(w: Windows, pred: np.ndarray) -> Scored:
    y_true = w.labels[w.scored]
    y_pred = pred[w.scored]
    cm = M.confusion_matrix(y_true, y_pred, NUM_CLASSES)
    return Scored(cm, M.class_metrics(cm), y_true, y_pred, w.point_index[w.scored])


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


def evaluate(
    models: dict[str, Model],
    windows: dict[str, Windows],
    points: pl.DataFrame,
    p: EvaluateParams,
    scale: np.ndarray | None = None,
) -> Results:
    """The pure core: predictions, confusion matrices, per-class metrics, range bins, BEV data.

    `points` is processed/labeled/points in its global row order (row number == point_index),
    with at least `label` and `range_m` (and `e`, `n` for the BEV figure).
    """
    if "all_returns" not in windows:
        raise ValueError("the all_returns protocol (val_all.npz) is required: it is the headline")
    n_points = points.height
    labels_all = points["label"].to_numpy().astype(np.int64)
    counts: dict = {"labeled_points": n_points, "protocols": {}}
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
                f"processed/labeled/points; first at window {i[0]} slot {i[1]}: npz label "
                f"{int(w.labels[tuple(i)])}, labeled points {int(labels_all[pi[tuple(i)]])}"
            )
        counts["protocols"][proto] = {
            "samples": w.n_windows,
            "windows": int(
                np.unique(np.char.add(np.char.add(w.recording, "/"), w.window.astype(str))).size
            ),
            "slots": int(w.labels.size),
            "scored": int(w.scored.sum()),
            "unique_returns": int(np.unique(pi[w.scored]).size),
            "repeats_not_scored": int(w.labels.size - w.scored.sum()),
        }

    range_all = (
        points["range_m"].to_numpy().astype(np.float64)
        if "range_m" in points.columns
        else np.full(n_points, np.nan)
    )
    results: dict[str, ModelResult] = {}
    for name, model in tqdm(models.items(), desc="evaluate", unit="model"):
        check_model(model, scale, f"models/{name}")
        scored: dict[str, Scored] = {}
        for proto, w in windows.items():
            pred = predict_labels(model, w.features, f"models/{name} on {w.source or proto}")
            scored[proto] = score(w, pred)
        head = scored["all_returns"]
        rt = range_table(head, range_all[head.point_index], p.range_bins_m)
        results[name] = ModelResult(name, getattr(model, "kind", name), scored, rt)

    w_all = windows["all_returns"]
    r_scored = range_all[w_all.point_index[w_all.scored]]
    lo, hi = p.range_bins_m[0], p.range_bins_m[-1]
    binned = int(((r_scored >= lo) & (r_scored < hi)).sum())
    counts["range_bins"] = {
        "edges_m": list(p.range_bins_m),
        "binned": binned,
        "outside_bins_or_no_range": int(r_scored.size - binned),
    }
    bev_rec = choose_bev_recording(w_all, p.bev_recording)
    bev = None
    if bev_rec is not None:
        sel = (w_all.recording == bev_rec)[:, None] & w_all.scored
        pi_bev = w_all.point_index[sel]
        cols = [c for c in ("e", "n", "u") if c in points.columns]
        bev = (
            points.select(pl.col(cols + ["label"]).gather(pi_bev))
            if {"e", "n"} <= set(cols)
            else None
        )
        if bev is not None:
            bev = bev.with_columns(pl.Series("point_index", pi_bev))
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
            counts["bev"] = {"recording": bev_rec, "returns": bev.height, "without_enu": n_nan}
    return Results(results, counts, bev_rec, bev)


def dict_lookup(keys: np.ndarray, values: np.ndarray, query: np.ndarray) -> np.ndarray:
    """values[keys == q] for each q (keys unique), vectorised through a sort."""
    order = np.argsort(keys, kind="stable")
    pos = np.searchsorted(keys[order], query)
    if pos.size and (pos.max() >= keys.size or not np.array_equal(keys[order][pos], query)):
        raise ValueError("lookup: some query keys are not among the scored returns")
    return values[order][pos]


# ----------------------------------------------------------------------------- tables


def per_class_frame(m: M.ClassMetrics, protocol: str) -> pl.DataFrame:
    """The paper's per-class table (+ IoU, support) with its Combined row."""
    rows = {
        "protocol": [protocol] * (NUM_CLASSES + 1),
        "class": list(CLASS_NAMES) + ["combined"],
        "support": [int(v) for v in m.support] + [m.total],
        "precision": list(m.precision) + [m.macro_precision],
        "recall": list(m.recall) + [m.macro_recall],
        "f1": list(m.f1) + [m.macro_f1],
        "accuracy": list(m.accuracy) + [m.overall_accuracy],
        "iou": list(m.iou) + [m.miou],
    }
    df = pl.DataFrame(rows, schema_overrides={"support": pl.Int64})
    return df.with_columns(
        pl.col(c).cast(pl.Float64).fill_nan(None).round(6)
        for c in ("precision", "recall", "f1", "accuracy", "iou")
    )


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "n/a"
    return f"{v:.2f}"


def per_class_markdown_table(df: pl.DataFrame) -> str:
    lines = [
        "| Class | Precision | Recall | F1-Score | Accuracy | IoU | Returns |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in df.iter_rows(named=True):
        label = "**Combined**" if r["class"] == "combined" else CLASS_DISPLAY[r["class"]]
        lines.append(
            f"| {label} | {_fmt(r['precision'])} | {_fmt(r['recall'])} | {_fmt(r['f1'])} | "
            f"{_fmt(r['accuracy'])} | {_fmt(r['iou'])} | {r['support']} |"
        )
    return "\n".join(lines)


def confusion_markdown(cm: np.ndarray) -> str:
    head = "| true \\ predicted | " + " | ".join(CLASS_DISPLAY[c] for c in CLASS_NAMES) + " |"
    lines = [head, "|---|" + "---:|" * NUM_CLASSES]
    for i, c in enumerate(CLASS_NAMES):
        lines.append(f"| {CLASS_DISPLAY[c]} | " + " | ".join(str(int(v)) for v in cm[i]) + " |")
    return "\n".join(lines)


def model_title(r: ModelResult) -> str:
    base = MODEL_DISPLAY.get(r.name, r.name)
    return f"{base} ({r.kind})" if r.kind and r.kind not in (r.name, "baseline") else base


def per_class_markdown(r: ModelResult) -> str:
    parts = [f"# {model_title(r)}: per-class performance", ""]
    for proto in PROTOCOLS:
        if proto not in r.protocols:
            continue
        s = r.protocols[proto]
        tag = " (headline)" if proto == "all_returns" else ""
        parts += [
            f"## Protocol `{proto}`{tag}",
            "",
            f"{PROTOCOL_TEXT[proto]}; {s.metrics.total} returns scored. Per-class accuracy is "
            "recall, as in the paper; the Combined row holds overall accuracy and the macro means "
            "of precision, recall, F1 and IoU (mIoU).",
            "",
            per_class_markdown_table(per_class_frame(s.metrics, proto)),
            "",
            "Confusion matrix (returns):",
            "",
            confusion_markdown(s.cm),
            "",
        ]
    return "\n".join(parts)


def comparison_frame(results: Results) -> pl.DataFrame:
    rows = []
    for name, r in results.models.items():
        for proto in PROTOCOLS:
            if proto not in r.protocols:
                continue
            m = r.protocols[proto].metrics
            rows.append(
                {
                    "model": name,
                    "kind": r.kind,
                    "protocol": proto,
                    "returns": m.total,
                    "accuracy": m.overall_accuracy,
                    "macro_precision": m.macro_precision,
                    "macro_recall": m.macro_recall,
                    "macro_f1": m.macro_f1,
                    "miou": m.miou,
                }
            )
    df = pl.DataFrame(rows)
    return df.with_columns(
        pl.col(c).cast(pl.Float64).fill_nan(None).round(6)
        for c in ("accuracy", "macro_precision", "macro_recall", "macro_f1", "miou")
    )


def comparison_markdown(df: pl.DataFrame, protocol: str) -> str:
    lines = [
        "| Model | Accuracy | Precision (macro) | Recall (macro) | F1 (macro) | mIoU | Returns |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in df.filter(pl.col("protocol") == protocol).iter_rows(named=True):
        title = MODEL_DISPLAY.get(r["model"], r["model"])
        if r["kind"] and r["kind"] not in (r["model"], "baseline"):
            title += f" ({r['kind']})"
        lines.append(
            f"| {title} | {_fmt(r['accuracy'])} | {_fmt(r['macro_precision'])} | "
            f"{_fmt(r['macro_recall'])} | {_fmt(r['macro_f1'])} | {_fmt(r['miou'])} | "
            f"{r['returns']} |"
        )
    return "\n".join(lines)


def metrics_json(results: Results) -> dict:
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
        out[name] = _round(block)
    return out


def _round(obj):
    if isinstance(obj, dict):
        return {k: _round(v) for k, v in obj.items()}
    if isinstance(obj, float):
        return round(obj, 6) if np.isfinite(obj) else None
    return obj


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


# ----------------------------------------------------------------------------- figures


def _save(fig, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)


def plot_confusion(r: ModelResult, path: Path) -> None:
    s = r.protocols["all_returns"]
    labels = [CLASS_DISPLAY[c] for c in CLASS_NAMES]
    norm = M.normalise_rows(s.cm)
    fig, axes = plt.subplots(1, 2, figsize=(13.5, 5.4), gridspec_kw={"wspace": 0.35})
    for ax, data, title, fmt in (
        (axes[0], s.cm, "counts", lambda v: f"{int(v)}"),
        (axes[1], norm, "row-normalised (recall on the diagonal)", lambda v: f"{v:.2f}"),
    ):
        shown = norm if ax is axes[1] else np.log10(1 + s.cm)
        im = ax.imshow(shown, cmap="Blues", vmin=0)
        for i in range(NUM_CLASSES):
            for j in range(NUM_CLASSES):
                dark = shown[i, j] > 0.6 * max(shown.max(), 1e-9)
                ax.text(
                    j,
                    i,
                    fmt(data[i, j]),
                    ha="center",
                    va="center",
                    fontsize=9,
                    color="white" if dark else "black",
                )
        ax.set_xticks(range(NUM_CLASSES), labels, rotation=30, ha="right")
        ax.set_yticks(range(NUM_CLASSES), labels)
        ax.set_xlabel("predicted class")
        if ax is axes[0]:
            ax.set_ylabel("true class")
        ax.set_title(title)
        if ax is axes[1]:
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.suptitle(f"{model_title(r)}: confusion matrix, all_returns ({s.metrics.total} returns)")
    _save(fig, path)


def plot_comparison(df: pl.DataFrame, path: Path) -> None:
    """The paper's Fig. 6: accuracy, precision, recall, F1 (and mIoU) per model."""
    d = df.filter(pl.col("protocol") == "all_returns")
    metric_cols = ["accuracy", "macro_precision", "macro_recall", "macro_f1", "miou"]
    metric_names = ["Accuracy", "Precision", "Recall", "F1-Score", "mIoU"]
    fig, ax = plt.subplots(figsize=(9, 4.5))
    n = d.height
    width = 0.8 / max(n, 1)
    x = np.arange(len(metric_cols))
    for k, r in enumerate(d.iter_rows(named=True)):
        vals = [r[c] if r[c] is not None else 0.0 for c in metric_cols]
        bars = ax.bar(
            x + (k - (n - 1) / 2) * width,
            vals,
            width,
            label=MODEL_DISPLAY.get(r["model"], r["model"]),
        )
        ax.bar_label(bars, fmt="%.2f", fontsize=7, padding=1)
    ax.set_xticks(x, metric_names)
    ax.set_ylim(0, 1.2)
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.set_ylabel("score (P, R, F1, IoU: macro over classes)")
    ax.set_title("Model comparison, all_returns protocol")
    ax.legend(loc="upper center", ncol=max(n, 1), fontsize=8, frameon=False)
    ax.grid(axis="y", alpha=0.3)
    _save(fig, path)


def plot_range_recall(r: ModelResult, min_support: int, path: Path) -> None:
    rt = r.range_table
    lo = rt["range_lo_m"].unique(maintain_order=True).to_numpy()
    hi = rt["range_hi_m"].unique(maintain_order=True).to_numpy()
    centres = (lo + hi) / 2
    fig, (ax, axs) = plt.subplots(
        2, 1, figsize=(9, 6.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]}
    )
    markers = dict(zip(CLASS_NAMES, ("o", "s", "^", "D", "v")))
    for k, c in enumerate(CLASS_NAMES):
        d = rt.filter(pl.col("class") == c)
        rec = d["recall"].fill_null(np.nan).to_numpy()
        sup = d["support"].to_numpy()
        x = centres + (k - 2) * 0.012 * (hi[-1] - lo[0])  # overlapping lines stay visible
        solid = np.where(sup >= min_support, rec, np.nan)
        ax.plot(
            x,
            solid,
            "-",
            marker=markers[c],
            color=CLASS_COLOURS[c],
            label=CLASS_DISPLAY[c],
            lw=2.4 if c == "mini" else 1.2,
            ms=6,
        )
        thin = np.where((sup > 0) & (sup < min_support), rec, np.nan)
        ax.plot(x, thin, markers[c], mfc="none", color=CLASS_COLOURS[c], ms=6)
        axs.step(np.r_[lo, hi[-1]], np.r_[sup, sup[-1]], where="post", color=CLASS_COLOURS[c])
    ax.set_ylim(-0.03, 1.03)
    ax.set_ylabel("recall")
    ax.set_title(
        f"{model_title(r)}: recall by range (all_returns; hollow: < {min_support} returns)"
    )
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax.grid(alpha=0.3)
    axs.set_yscale("symlog", linthresh=10)
    axs.set_ylim(bottom=0)
    axs.set_ylabel("returns")
    axs.set_xlabel("range (m)")
    axs.set_xticks(np.r_[lo, hi[-1]])
    axs.grid(alpha=0.3)
    _save(fig, path)


def plot_bev(results: Results, model: str, path: Path) -> None:
    """The paper's Fig. 10: labels (left) and predictions (right) in bird's-eye view."""
    bev = results.bev_points.filter(
        pl.col("e").is_not_null()
        & pl.col("n").is_not_null()
        & pl.col("e").is_not_nan()
        & pl.col("n").is_not_nan()
    )
    e, n = bev["e"].to_numpy(), bev["n"].to_numpy()
    fig, axes = plt.subplots(1, 2, figsize=(13, 6.2), sharex=True, sharey=True)
    for ax, col, title in (
        (axes[0], "label", "labels"),
        (axes[1], f"pred_{model}", f"{MODEL_DISPLAY.get(model, model)} predictions"),
    ):
        cls = bev[col].to_numpy()
        for k in range(NUM_CLASSES):  # ground first, rare classes drawn on top
            sel = cls == k
            if not sel.any():
                continue
            c = CLASS_NAMES[k]
            ax.scatter(
                e[sel],
                n[sel],
                s=3 if c == "ground" else 9,
                c=CLASS_COLOURS[c],
                label=f"{CLASS_DISPLAY[c]} ({int(sel.sum())})",
                linewidths=0,
                alpha=0.5 if c == "ground" else 0.9,
            )
        ax.plot([0], [0], "k^", ms=4, label="ground station")
        ax.set_title(title)
        ax.set_xlabel("east (m)")
        ax.set_aspect("equal", adjustable="box")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best", markerscale=2)
    axes[0].set_ylabel("north (m)")
    dropped = results.bev_points.height - bev.height
    fig.suptitle(
        f"Bird's-eye view of validation recording {results.bev_recording} "
        f"({bev.height} returns" + (f"; {dropped} without ENU not drawn" if dropped else "") + ")"
    )
    _save(fig, path)


# ----------------------------------------------------------------------------- writing


def report_markdown(
    results: Results,
    comparison: pl.DataFrame,
    p: EvaluateParams,
    labels_dir: Path,
    figures: list[str],
) -> str:
    parts = [
        "# Results",
        "",
        "Start here. Every number below is on the validation split, which `split` keeps apart "
        "from training in whole time blocks, before any oversampling.",
        "",
        "## Protocols",
        "",
    ]
    for proto in PROTOCOLS:
        c = results.counts["protocols"].get(proto)
        if c:
            parts.append(
                f"- `{proto}`{' (headline)' if proto == 'all_returns' else ''}: "
                f"{PROTOCOL_TEXT[proto]}: {c['windows']} windows in {c['samples']} "
                f"samples of {c['slots'] // max(c['samples'], 1)} points, "
                f"{c['scored']} returns scored."
            )
    parts += [
        "",
        "## Model comparison (the paper's Fig. 6)",
        "",
        comparison_markdown(comparison, "all_returns"),
        "",
        "Protocol `sampled`:",
        "",
        comparison_markdown(comparison, "sampled"),
        "",
        "Table: [comparison.csv](comparison.csv) (both protocols).",
        "",
    ]
    if "figures/model_comparison.png" in figures:
        parts += ["![model comparison](figures/model_comparison.png)", ""]
    parts += ["## Per-class performance", ""]
    for name, r in results.models.items():
        parts += [
            f"### {model_title(r)}",
            "",
            per_class_markdown_table(
                per_class_frame(r.protocols["all_returns"].metrics, "all_returns")
            ),
            "",
            f"Both protocols and the confusion counts: [{name}/per_class.md]"
            f"({name}/per_class.md), [csv]({name}/per_class.csv); recall by range: "
            f"[{name}/range_recall.csv]({name}/range_recall.csv).",
            "",
        ]
        fig = f"figures/confusion_{name}.png"
        if fig in figures:
            parts += [f"![{name} confusion]({fig})", ""]
    parts += ["## Where does the model stop seeing the Mini?", ""]
    data_reach = None
    for name, r in results.models.items():
        reach = mini_reach_m(r.range_table, p.range_min_support)
        msg = (
            f"recalls at least half of the Mini's returns out to {reach:g} m"
            if reach is not None
            else f"never recalls half of the Mini's returns in a range bin with >= "
            f"{p.range_min_support} Mini returns"
        )
        parts.append(f"- {model_title(r)} {msg} ([figure](figures/range_recall_{name}.png)).")
        mini = r.range_table.filter(
            (pl.col("class") == "mini") & (pl.col("support") >= p.range_min_support)
        )
        data_reach = float(mini["range_hi_m"].max()) if mini.height else None
    parts += [
        "",
        f"Bins hold at least {p.range_min_support} Mini returns out to "
        f"{data_reach:g} m in the validation data; a model that reaches that far is limited "
        "by the data, not by what it can see."
        if data_reach is not None
        else "",
        "",
    ]
    if "figures/range_recall_pointnet.png" in figures:
        parts += ["![recall by range](figures/range_recall_pointnet.png)", ""]
    if results.bev_recording is not None:
        parts += ["## Bird's-eye view (the paper's Fig. 10)", ""]
        for fig in figures:
            if fig.startswith("figures/bev_"):
                parts += [f"![bird's-eye view]({fig})", ""]
    parts += ["## Dataset and labels", ""]
    for fname, title in (("dataset.md", "Dataset"), ("quality.md", "Label quality")):
        f = labels_dir / fname
        if f.is_file():
            body = f.read_text().strip()
            # Demote the included page's headings under this section.
            body = "\n".join(("##" + ln) if ln.startswith("#") else ln for ln in body.splitlines())
            parts += [f"### {title} ([labels/{fname}](labels/{fname}))", "", body, ""]
        else:
            parts += [f"- {title}: labels/{fname} not present.", ""]
    parts += [
        "## More",
        "",
        "- Sensor characterisation: [characterisation/README.md](characterisation/README.md)",
        "- Stage reports: [data/](data/) (ingest, sync, split, oversample, evaluate counts)",
        "- Architecture sweep (the paper's Fig. 8): [sweep/summary.md](sweep/summary.md) "
        "after "
        "`python -m pipeline.sweep_report`",
        "- Confusion plots for `dvc plots show` / `dvc plots diff main`: [plots/](plots/)",
        "",
    ]
    return "\n".join(parts)


def write_outputs(results: Results, p: EvaluateParams, root: Path = REPORTS) -> None:
    """Every report folder is written beside its final name and renamed into place at the end
    (core.io.output_dir); figures/ and plots/ carry no manifest (DVC renders them as plots)."""
    with ExitStack() as stack:
        figures_dir = stack.enter_context(output_dir(root / "figures", "evaluate", manifest=False))
        plots_dir = stack.enter_context(output_dir(root / "plots", "evaluate", manifest=False))
        dirs = {n: stack.enter_context(output_dir(root / n, "evaluate")) for n in results.models}
        _write_outputs(results, p, root, figures_dir, plots_dir, dirs)


def _write_outputs(
    results: Results,
    p: EvaluateParams,
    root: Path,
    figures_dir: Path,
    plots_dir: Path,
    dirs: dict[str, Path],
) -> None:
    figures: list[str] = []
    comparison = comparison_frame(results)
    for name, r in results.models.items():
        d = dirs[name]
        pcf = pl.concat(
            [per_class_frame(r.protocols[pr].metrics, pr) for pr in PROTOCOLS if pr in r.protocols]
        )
        pcf.write_csv(d / "per_class.csv", float_precision=6)
        write_text(per_class_markdown(r) + "\n", d / "per_class.md")
        r.range_table.write_csv(d / "range_recall.csv", float_precision=6)
        confusion_plot_frame(r.protocols["all_returns"], p.confusion_plot_max_rows).write_csv(
            plots_dir / f"confusion_{name}.csv"
        )
        plot_confusion(r, figures_dir / f"confusion_{name}.png")
        plot_range_recall(r, p.range_min_support, figures_dir / f"range_recall_{name}.png")
        figures += [f"figures/confusion_{name}.png", f"figures/range_recall_{name}.png"]
        if results.bev_points is not None:
            plot_bev(results, name, figures_dir / f"bev_{name}.png")
            figures.append(f"figures/bev_{name}.png")
    plot_comparison(comparison, figures_dir / "model_comparison.png")
    figures.append("figures/model_comparison.png")
    comparison.write_csv(root / "comparison.csv", float_precision=6)
    write_text(
        "# Model comparison\n\n## Protocol `all_returns` (headline)\n\n"
        + comparison_markdown(comparison, "all_returns")
        + "\n\n## Protocol `sampled`\n\n"
        + comparison_markdown(comparison, "sampled")
        + "\n",
        root / "comparison.md",
    )
    write_json(metrics_json(results), root / "metrics.json")
    counts = dict(results.counts)
    counts["mini_reach_m"] = {
        n: mini_reach_m(r.range_table, p.range_min_support) for n, r in results.models.items()
    }
    write_json(counts, root / "data" / "evaluate.json")
    write_text(
        report_markdown(results, comparison, p, root / "labels", sorted(figures)),
        root / "report.md",
    )


def read_scale(path: Path) -> np.ndarray | None:
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    if list(data.get("features", FEATURES)) != list(FEATURES):
        raise ValueError(f"{path}: features {data.get('features')} != {list(FEATURES)}")
    scale = np.asarray(data["scale"], dtype=np.float64)
    if scale.shape != (len(FEATURES),):
        raise ValueError(f"{path}: scale must hold {len(FEATURES)} numbers, got {scale.tolist()}")
    return scale


def main() -> None:
    from pipeline.core.model_io import load_model

    p = load_params().evaluate
    check_complete(WINDOWS_DIR, "window")
    windows = {
        proto: load_windows(WINDOWS_DIR / PROTOCOL_FILES[proto], proto) for proto in PROTOCOLS
    }
    missing = [n for n in MODEL_NAMES if not (MODELS_DIR / n).is_dir()]
    if missing:
        raise FileNotFoundError(f"models/: missing {missing} (run train / train_baselines first)")
    for n in MODEL_NAMES:
        check_complete(MODELS_DIR / n)  # the message names train / train_baselines
    models = {n: load_model(MODELS_DIR / n) for n in MODEL_NAMES}
    # The same reader as the window stage: its row order defines point_index.
    from pipeline.window import read_labeled_points

    points = read_labeled_points(LABELED_POINTS, ["label", "range_m", "e", "n", "u"])
    results = evaluate(models, windows, points, p, read_scale(WINDOWS_DIR / "scaling.json"))
    write_outputs(results, p)
    for name, r in results.models.items():
        m = r.protocols["all_returns"].metrics
        print(
            f"{name}: all_returns accuracy {m.overall_accuracy:.4f} macro F1 {m.macro_f1:.4f} "
            f"mIoU {m.miou:.4f} ({m.total} returns)"
        )


if __name__ == "__main__":
    main()
