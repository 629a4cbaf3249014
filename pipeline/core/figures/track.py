"""Figures of stage `track`: tracks against the truth in bird's-eye view, and the range at
which each object is first confirmed, per class."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import polars as pl  # noqa: E402

from pipeline.core.base.schema import CLASS_COLOURS, CLASS_DISPLAY  # noqa: E402


def plot_tracks_bev(
    tracks: pl.DataFrame, truth: pl.DataFrame | None, host: np.ndarray, title: str, path: Path
) -> None:
    """Truth objects' centroids (dots), confirmed tracks (lines, class colour, id at the
    start), the host's track (black)."""
    fig, ax = plt.subplots(figsize=(8, 7))
    if truth is not None and truth.height:
        for c in truth["class"].unique().sort():
            t = truth.filter(pl.col("class") == c)
            ax.scatter(t["e"], t["n"], s=4, c=CLASS_COLOURS[c], alpha=0.35, linewidths=0,
                       label=f"truth {CLASS_DISPLAY[c]}")  # fmt: skip
    for (tid,), g in tracks.sort("t_ns").group_by("track_id", maintain_order=True):
        c = g["class"][-1]
        ax.plot(g["e"], g["n"], "-", lw=1.2, c=CLASS_COLOURS[c])
        ax.annotate(str(tid), (g["e"][0], g["n"][0]), fontsize=6, color=CLASS_COLOURS[c])
    if host.size:
        ax.plot(host[:, 0], host[:, 1], "k-", lw=0.8, label="host")
    for c in tracks["class"].unique().sort():
        ax.plot([], [], "-", c=CLASS_COLOURS[c], label=f"track {CLASS_DISPLAY[c]}")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(title)
    ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_first_confirmation(
    first: pl.DataFrame, path: Path, ceilings: dict[str, float] | None = None
) -> None:
    """Per class: each object's first-confirmation range and the farthest range it was seen;
    `ceilings` (class -> m, e.g. the paper's Fig. 4 detection ranges) as a dashed bar."""
    classes = first["class"].unique().sort().to_list()
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, c in enumerate(classes):
        if ceilings and c in ceilings:
            ax.hlines(ceilings[c], i - 0.3, i + 0.3, colors=CLASS_COLOURS[c], linestyles="--",
                      lw=1.2, label=f"paper's Fig. 4: {CLASS_DISPLAY[c]}")  # fmt: skip
        f = first.filter(pl.col("class") == c)
        x = np.full(f.height, i) + np.linspace(-0.15, 0.15, max(f.height, 1))[: f.height]
        ax.scatter(x, f["max_range_m"], marker="_", c="grey", s=60, label=None)
        ok = f["first_confirmed_range_m"].is_not_null().to_numpy()
        ax.scatter(x[ok], f["first_confirmed_range_m"].to_numpy()[ok], c=CLASS_COLOURS[c], s=18)
        ax.scatter(x[~ok], f["max_range_m"].to_numpy()[~ok], marker="x", c=CLASS_COLOURS[c], s=18)
    ax.set_xticks(range(len(classes)), [CLASS_DISPLAY[c] for c in classes])
    ax.set_ylabel("range (m)")
    ax.set_title("first confirmation range (dots; x: never confirmed; -: farthest seen)")
    if ceilings and any(c in ceilings for c in classes):
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
