"""Figures of stage `characterise` (the paper's Figures 4 and 5)."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import polars as pl  # noqa: E402

from pipeline.core.base.params import CharacteriseParams  # noqa: E402
from pipeline.core.base.schema import (  # noqa: E402
    CLASS_COLOURS,
    CLASS_DISPLAY,
    CLASS_NAMES,
    DEFAULT_CLASS,
)
from pipeline.core.evaluation.characterise import (  # noqa: E402
    DPI,
    N_POWER_BANDS,
    boundary,
    track_range,
)

# ---------------------------------------------------------------- characterisation


def _fan(ax, ang_deg, r, b, colour, label):
    a = np.radians(ang_deg)
    big = r.size > 5000
    ax.scatter(
        r * np.cos(a),
        r * np.sin(a),
        s=2 if big else 8,
        c=colour,
        alpha=0.25 if big else 0.7,
        linewidths=0,
        rasterized=True,
        label=f"{label} returns",
    )
    bx, by = boundary_outline(b)
    ax.plot(bx, by, color="k", lw=1.1, label="coverage boundary (max range per bin)")
    bx, by = boundary_outline(b, key="q99_range_m")
    ax.plot(bx, by, color="k", lw=0.9, ls="--", label="99 % of returns per bin within")


def boundary_outline(
    b: dict, arc_points: int = 6, key: str = "max_range_m"
) -> tuple[np.ndarray, np.ndarray]:
    """The boundary as drawn: an arc at the max range across each seen bin, closed at the
    radar (empty bins between seen ones drop to the radar)."""
    seen = np.flatnonzero(np.isfinite(b[key]))
    if seen.size == 0:
        return np.zeros(0), np.zeros(0)
    half = (b["centre_deg"][1] - b["centre_deg"][0]) / 2 if b["centre_deg"].size > 1 else 0.5
    ang, rad = [seen[0] * 0.0 + b["centre_deg"][seen[0]] - half], [0.0]
    for k in range(seen[0], seen[-1] + 1):
        c, m = b["centre_deg"][k], b[key][k]
        m = 0.0 if not np.isfinite(m) else m
        ang += list(np.linspace(c - half, c + half, arc_points))
        rad += [m] * arc_points
    ang.append(b["centre_deg"][seen[-1]] + half)
    rad.append(0.0)
    a = np.radians(ang)
    r = np.asarray(rad)
    return r * np.cos(a), r * np.sin(a)


def _legend(ax, **kw):
    leg = ax.legend(**kw)
    for h in leg.legend_handles:  # readable markers whatever the plotted sizes
        if hasattr(h, "set_sizes"):
            h.set_sizes([20])
            h.set_alpha(1.0)
    return leg


def detection_area_figure(data: dict[str, dict], p: CharacteriseParams, path: Path) -> None:
    """Rows: azimuth plane, elevation plane; one column per class."""
    classes = list(data)
    fig, axes = plt.subplots(2, len(classes), figsize=(4.2 * len(classes), 7.4), squeeze=False)
    for j, c in enumerate(classes):
        d = data[c]
        cov = d["coverage"]
        for i, (plane, ang) in enumerate((("azimuth", d["az"]), ("elevation", d["el"]))):
            ax = axes[i, j]
            b = boundary(ang, d["r"], p.angle_bin_deg)
            _fan(ax, ang, d["r"], b, CLASS_COLOURS[c], CLASS_DISPLAY[c])
            ax.scatter([0], [0], marker="^", c="m", s=40, zorder=5, label="radar")
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel("forward (m)")
            ax.set_ylabel("left offset (m)" if plane == "azimuth" else "up offset (m)")
            ext = cov[f"{plane}_extent_deg"]
            ax.set_title(
                f"{CLASS_DISPLAY[c]}: {plane} plane\nmax range {cov['max_range_m']} m, "
                f"|{plane[:2]}| <= {ext} deg",
                fontsize=9,
            )
            ax.grid(alpha=0.3)
            if i == 0 and j == 0:
                _legend(ax, fontsize=7, loc="lower right")
    fig.suptitle("Detection areas (returns projected on the azimuth and elevation planes)")
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.07, top=0.88, wspace=0.35, hspace=0.4)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def power_rose_figure(
    c: str, d: dict, power_edges: np.ndarray, p: CharacteriseParams, path: Path
) -> None:
    """Stacked polar histogram of returns per angle bin, stacked by power band."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.6), subplot_kw={"projection": "polar"})
    cmap = plt.get_cmap("viridis", N_POWER_BANDS)
    band = np.clip(np.digitize(d["pw"], power_edges[1:-1]), 0, N_POWER_BANDS - 1)
    el_lim = float(min(90.0, 5.0 * np.ceil((np.abs(d["el"]).max(initial=0.0) + 1.0) / 5.0)))
    for ax, plane, ang, lim in (
        (axes[0], "azimuth", d["az"], 90.0),
        (axes[1], "elevation", d["el"], max(el_lim, 20.0)),
    ):
        edges = np.arange(-lim, lim + p.angle_bin_deg / 2, p.angle_bin_deg)
        width = np.radians(p.angle_bin_deg)
        bottom = np.zeros(edges.size - 1)
        total = max(ang.size, 1)
        for k in range(N_POWER_BANDS):
            h, _ = np.histogram(ang[band == k], bins=edges)
            frac = 100.0 * h / total
            ax.bar(
                np.radians(edges[:-1] + p.angle_bin_deg / 2),
                frac,
                width=width,
                bottom=bottom,
                color=cmap(k),
                edgecolor="white",
                linewidth=0.3,
                label=f"{power_edges[k]:.0f} to {power_edges[k + 1]:.0f} dB",
            )
            bottom += frac
        # azimuth: forward up, positive (left) to the left; elevation: forward right, up up
        ax.set_theta_zero_location("N" if plane == "azimuth" else "E")
        ax.set_theta_direction(1)
        ax.set_thetamin(-lim)
        ax.set_thetamax(lim)
        ax.set_title(f"{CLASS_DISPLAY[c]}: power by {plane} (% of returns)", fontsize=10)
    axes[1].legend(fontsize=7, loc="lower left", bbox_to_anchor=(0.85, 0.0), title="power")
    fig.subplots_adjust(left=0.04, right=0.9, bottom=0.08, top=0.88, wspace=0.25)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _birds_eye(
    ax,
    rec: str,
    pts: pl.DataFrame,
    host: pl.DataFrame,
    targets: dict[str, pl.DataFrame],
    p: CharacteriseParams,
    t0: int,
    t1: int,
) -> None:
    """The labelled returns in ENU by class, the host's and the targets' GPS tracks."""
    lab = pts["label"].to_numpy()
    e, n = pts["e"].to_numpy(), pts["n"].to_numpy()
    for i, c in enumerate(CLASS_NAMES):
        sel = np.flatnonzero((lab == i) & np.isfinite(e))
        if sel.size == 0:
            continue
        if sel.size > p.plot_max_points:  # deterministic thinning of the bulk classes
            sel = sel[:: int(np.ceil(sel.size / p.plot_max_points))]
        ax.scatter(
            e[sel],
            n[sel],
            s=1.5 if c == DEFAULT_CLASS else 4,
            c=CLASS_COLOURS[c],
            alpha=0.5 if c == DEFAULT_CLASS else 0.9,
            linewidths=0,
            rasterized=True,
            zorder=1 if c == DEFAULT_CLASS else 3,
            label=f"{CLASS_DISPLAY[c]} ({int((lab == i).sum())})",
        )
    in_rec = lambda df: df.filter(pl.col("t_utc_ns").is_between(t0, t1))  # noqa: E731
    h = in_rec(host)
    if h.height:
        ax.plot(h["e"], h["n"], color="m", lw=0.8, zorder=1)
        step = max(1, h.height // 15)
        ax.scatter(
            h["e"][::step],
            h["n"][::step],
            marker="^",
            c="m",
            s=30,
            zorder=5,
            label="host (radar) position",
        )
    for name, tdf in targets.items():
        g = in_rec(tdf)
        if g.height:
            step = max(1, g.height // 40)
            ax.plot(g["e"], g["n"], color="b", lw=0.5, alpha=0.6, zorder=1)
            ax.scatter(
                g["e"][::step],
                g["n"][::step],
                marker="+",
                c="b",
                s=14,
                zorder=4,
                linewidths=0.6,
                alpha=0.8,
                label=f"{name} GPS track",
            )
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.grid(alpha=0.3)
    _legend(ax, fontsize=7, loc="upper right")
    ax.set_title(f"{rec}: bird's-eye view of the labelled returns")


def _rates_and_range(
    axt,
    rec: str,
    pts: pl.DataFrame,
    host: pl.DataFrame,
    targets: dict[str, pl.DataFrame],
    t0: int,
    t1: int,
) -> dict[str, int]:
    """Returns per second by class (log scale) and each target's GPS range (right axis);
    returns each class's peak returns per second."""
    t = pts["t_utc_ns"].to_numpy()
    lab = pts["label"].to_numpy()
    sec = (t - t0) / 1e9
    nbins = max(1, int(np.ceil((t1 - t0) / 1e9)))
    edges = np.arange(nbins + 1, dtype=np.float64)
    rates = {}
    for i, c in enumerate(CLASS_NAMES):
        if not (lab == i).any():
            continue
        hcount, _ = np.histogram(sec[lab == i], bins=edges)
        rates[c] = int(hcount.max())
        axt.step(
            edges[:-1],
            np.where(hcount > 0, hcount, np.nan),
            where="post",
            color=CLASS_COLOURS[c],
            lw=1.0,
            label=CLASS_DISPLAY[c],
        )
    axt.set_yscale("log")
    start = datetime.fromtimestamp(t0 / 1e9, UTC).strftime("%Y-%m-%d %H:%M:%S")
    axt.set_xlabel(f"time since the first return (s), {start} UTC")
    axt.set_ylabel("returns per second")
    axt.grid(alpha=0.3)
    axr = axt.twinx()
    tgrid = np.linspace(t0, t1, 400)
    for name, tdf in targets.items():
        rr = track_range(tgrid, host, tdf)
        if np.isfinite(rr).any():
            axr.plot((tgrid - t0) / 1e9, rr, "b--", lw=1.0, label=f"{name} GPS range (m)")
    if axr.lines:
        axr.set_ylabel("GPS target range (m)")
    else:
        axr.set_axis_off()
    lines = axt.get_legend_handles_labels()
    lines2 = axr.get_legend_handles_labels()
    axt.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=7, loc="upper right")
    axt.set_title(f"{rec}: returns per second by label, and the GPS target range")
    return rates


def recording_figure(
    rec: str,
    pts: pl.DataFrame,
    host: pl.DataFrame,
    targets: dict[str, pl.DataFrame],
    p: CharacteriseParams,
    path: Path,
) -> dict:
    """Bird's-eye view (top) and returns/s by class with the targets' GPS range (bottom)."""
    t = pts["t_utc_ns"].to_numpy()
    t0, t1 = int(t.min()), int(t.max())
    fig, (ax, axt) = plt.subplots(2, 1, figsize=(9, 10.5), gridspec_kw={"height_ratios": [1.5, 1]})
    _birds_eye(ax, rec, pts, host, targets, p, t0, t1)
    rates = _rates_and_range(axt, rec, pts, host, targets, t0, t1)
    fig.subplots_adjust(left=0.1, right=0.9, bottom=0.06, top=0.96, hspace=0.22)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return {"duration_s": round((t1 - t0) / 1e9, 2), "peak_returns_per_s": rates}
