"""Pure segmentation metrics: confusion matrix, per-class precision/recall/F1/accuracy/IoU,
macro averages and mIoU. No I/O; numpy in, numpy/dicts out.

Conventions (as the paper's per-class table):
- rows of the confusion matrix are the true class, columns the predicted class;
- per-class "accuracy" is the paper's column of that name, which equals recall;
- the Combined row holds overall accuracy (trace / total) and the unweighted (macro) mean of
  per-class precision, recall and F1 over the classes present in the truth;
- IoU_c = TP / (TP + FP + FN); mIoU is the mean over classes present in the truth.

A class absent from the truth has undefined recall/F1/IoU (NaN) and is left out of the macro
means (reported as n/a, not silently averaged as 0). A present class that is never predicted has
precision 0 (sklearn's zero_division=0): the model missed all of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def confusion_matrix(y_true: np.ndarray, y_pred: np.ndarray, num_classes: int) -> np.ndarray:
    """(C, C) int64 counts; row = true class, column = predicted class."""
    y_true = np.asarray(y_true).ravel()
    y_pred = np.asarray(y_pred).ravel()
    if y_true.shape != y_pred.shape:
        raise ValueError(f"y_true has {y_true.size} values but y_pred has {y_pred.size}")
    for name, y in (("y_true", y_true), ("y_pred", y_pred)):
        if y.size and (y.min() < 0 or y.max() >= num_classes):
            bad = y[(y < 0) | (y >= num_classes)]
            raise ValueError(
                f"{name} has class ids outside 0..{num_classes - 1} "
                f"({bad.size} values, first {int(bad[0])})"
            )
    flat = y_true.astype(np.int64) * num_classes + y_pred.astype(np.int64)
    return np.bincount(flat, minlength=num_classes * num_classes).reshape(num_classes, num_classes)


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    num = np.asarray(num, dtype=np.float64)
    den = np.asarray(den, dtype=np.float64)
    out = np.full(num.shape, np.nan)
    np.divide(num, den, out=out, where=den > 0)
    return out


@dataclass(frozen=True)
class ClassMetrics:
    """Per-class arrays (length C) and the summary of one confusion matrix."""

    support: np.ndarray  # true returns per class
    predicted: np.ndarray  # predicted returns per class
    precision: np.ndarray
    recall: np.ndarray
    f1: np.ndarray
    accuracy: np.ndarray  # the paper's per-class accuracy == recall
    iou: np.ndarray
    overall_accuracy: float
    macro_precision: float
    macro_recall: float
    macro_f1: float
    miou: float
    total: int


def _nanmean(values: np.ndarray, mask: np.ndarray) -> float:
    picked = values[mask & ~np.isnan(values)]
    return float(picked.mean()) if picked.size else float("nan")


def class_metrics(cm: np.ndarray) -> ClassMetrics:
    cm = np.asarray(cm, dtype=np.int64)
    if cm.ndim != 2 or cm.shape[0] != cm.shape[1]:
        raise ValueError(f"confusion matrix must be square, got shape {cm.shape}")
    tp = np.diag(cm)
    support = cm.sum(axis=1)
    predicted = cm.sum(axis=0)
    fp = predicted - tp
    fn = support - tp
    present = support > 0
    # A present class never predicted has precision 0/0: count it as 0 (sklearn's
    # zero_division=0), since the model missed every one of its returns.
    precision = np.where(present & (predicted == 0), 0.0, _ratio(tp, predicted))
    recall = _ratio(tp, support)
    f1 = _ratio(2 * tp, 2 * tp + fp + fn)  # == harmonic mean of P and R where both defined
    f1[(support == 0)] = np.nan
    iou = _ratio(tp, tp + fp + fn)
    iou[(support == 0)] = np.nan
    total = int(cm.sum())
    return ClassMetrics(
        support=support,
        predicted=predicted,
        precision=precision,
        recall=recall,
        f1=f1,
        accuracy=recall.copy(),
        iou=iou,
        overall_accuracy=float(tp.sum() / total) if total else float("nan"),
        macro_precision=_nanmean(precision, present),
        macro_recall=_nanmean(recall, present),
        macro_f1=_nanmean(f1, present),
        miou=_nanmean(iou, present),
        total=total,
    )


def normalise_rows(cm: np.ndarray) -> np.ndarray:
    """Row-normalised confusion matrix (each true class sums to 1; empty rows stay 0)."""
    cm = np.asarray(cm, dtype=np.float64)
    rows = cm.sum(axis=1, keepdims=True)
    return np.divide(cm, rows, out=np.zeros_like(cm), where=rows > 0)


def headline(m: ClassMetrics, class_names: tuple[str, ...] | list[str]) -> dict:
    """The metrics.json block of one model: headline numbers plus per-class P/R/F1/IoU.

    A class absent from the truth is not present: its scores are null with `present: false`
    (its precision would read 0 wherever the model predicted it), never a 0 that reads as a
    failure, and `classes_not_present` names it."""
    absent = [name for i, name in enumerate(class_names) if m.support[i] == 0]
    block = {
        "accuracy": m.overall_accuracy,
        "macro_precision": m.macro_precision,
        "macro_recall": m.macro_recall,
        "macro_f1": m.macro_f1,
        "miou": m.miou,
        "per_class": {
            name: (
                {
                    "precision": float(m.precision[i]),
                    "recall": float(m.recall[i]),
                    "f1": float(m.f1[i]),
                    "iou": float(m.iou[i]),
                }
                if name not in absent
                else {"precision": None, "recall": None, "f1": None, "iou": None, "present": False}
            )
            for i, name in enumerate(class_names)
        },
    }
    if absent:
        block["classes_not_present"] = absent
    return block


def recall_by_bin(
    y_true: np.ndarray, y_pred: np.ndarray, values: np.ndarray, edges: np.ndarray, num_classes: int
) -> tuple[np.ndarray, np.ndarray]:
    """Per-class recall in bins of `values` (e.g. range in metres).

    Returns (recall (B, C) with NaN where a bin holds no return of the class,
    support (B, C) int64). Values outside [edges[0], edges[-1]) go to no bin; the caller
    counts them (support sums tell how many were binned).
    """
    edges = np.asarray(edges, dtype=np.float64)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError(f"bin edges must be strictly increasing with at least 2 values: {edges}")
    nbins = edges.size - 1
    b = np.searchsorted(edges, np.asarray(values, dtype=np.float64), side="right") - 1
    inside = (b >= 0) & (b < nbins) & np.isfinite(values)
    y_true = np.asarray(y_true, dtype=np.int64)[inside]
    correct = (np.asarray(y_pred)[inside] == y_true).astype(np.int64)
    flat = b[inside] * num_classes + y_true
    support = np.bincount(flat, minlength=nbins * num_classes).reshape(nbins, num_classes)
    hits = np.bincount(flat, weights=correct, minlength=nbins * num_classes).reshape(
        nbins, num_classes
    )
    return _ratio(hits, support), support
