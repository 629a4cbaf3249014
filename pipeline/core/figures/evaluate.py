"""Figures of stage `evaluate`: confusion matrices, comparison, recall by range, BEV."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import polars as pl  # noqa: E402

from pipeline.core.base import metrics as M  # noqa: E402
from pipeline.core.base.registry import MODEL_DISPLAY  # noqa: E402
from pipeline.core.base.schema import (  # noqa: E402
    CLASS_COLOURS,
    CLASS_DISPLAY,
    CLASS_NAMES,
    NUM_CLASSES,
)
from pipeline.core.evaluation.evaluate import ModelResult, Results  # noqa: E402
from pipeline.core.evaluation.report_tables import model_title  # noqa: E402


def _save(fig, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)


def plot_confusion(r: ModelResult, path: Path, protocol: str = "all_returns") -> None:
    s = r.protocols[protocol]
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
    fig.suptitle(f"{model_title(r)}: confusion matrix, {protocol} ({s.metrics.total} returns)")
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
