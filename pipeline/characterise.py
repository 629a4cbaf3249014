"""Stage `characterise`: the paper's sensor characterisation (its Figures 4 and 5), measured
from the labelled returns.

For every labelled class (not the default ``ground``) with at least
``characterise.min_returns`` returns:
- detection areas in the azimuth plane (range against azimuth) and the elevation plane
  (range against elevation), with the coverage boundary = the largest range seen per
  ``angle_bin_deg`` angle bin; the numbers go to ``coverage.json``;
- power (RCS proxy) rose plots by azimuth and by elevation.
Per recording: the bird's-eye view of the returns coloured by label with the targets' GPS
tracks and the host's positions, and the timeline of returns per second by class with each
GPS target's range (the paper's Figure 5).

Angles are the radar-frame azimuth (positive left) and elevation (positive up) of ingest.
Outputs: reports/characterisation/{*.png, coverage.json, README.md}.
"""

from __future__ import annotations

import sys
from datetime import UTC, datetime
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import polars as pl  # noqa: E402
from tqdm import tqdm  # noqa: E402

from pipeline.core.campaign import load_campaign  # noqa: E402
from pipeline.core.cli import stage_args
from pipeline.core.io import begin_output, commit_output, read_table, write_json, write_text  # noqa: E402
from pipeline.core.params import CharacteriseParams, load_params  # noqa: E402
from pipeline.core.schema import (  # noqa: E402
    CLASS_COLOURS,
    CLASS_DISPLAY,
    CLASS_IDS,
    CLASS_NAMES,
    DEFAULT_CLASS,
    KEY,
)

LABELED = "processed/labeled/points"
SYNC_POINTS = "processed/sync/points"
POSES = "processed/ingest/poses"
OUT_DIR = "reports/characterisation"
# Returns closer than this fraction of the class's max range count as "short range".
SHORT_RANGE_FRACTION = 0.5
N_POWER_BANDS = 4
MAX_TRACK_GAP_S = 1.0
DPI = 90


# ---------------------------------------------------------------- pure computations


def boundary(
    angle_deg: np.ndarray, range_m: np.ndarray, bin_deg: float, lim_deg: float = 90.0
) -> dict:
    """Coverage boundary: the largest range per angle bin (bins of ``bin_deg`` over +-lim).

    Returns bin centres, max range (nan where a bin is empty) and return counts per bin.
    """
    edges = np.arange(-lim_deg, lim_deg + bin_deg / 2, bin_deg)
    idx = np.digitize(angle_deg, edges) - 1
    ok = (idx >= 0) & (idx < edges.size - 1)
    nb = edges.size - 1
    max_r = np.full(nb, -np.inf)
    np.maximum.at(max_r, idx[ok], range_m[ok])
    counts = np.bincount(idx[ok], minlength=nb)
    max_r[counts == 0] = np.nan
    # 99th percentile per bin: the boundary without the strongest-fluctuation tail
    q99 = np.full(nb, np.nan)
    order = np.argsort(idx[ok], kind="stable")
    groups = np.split(range_m[ok][order], np.cumsum(counts)[:-1])
    for k, g in enumerate(groups):  # a loop over angle bins, not points
        if g.size:
            q99[k] = np.quantile(g, 0.99)
    return {
        "centre_deg": (edges[:-1] + edges[1:]) / 2,
        "max_range_m": max_r,
        "q99_range_m": q99,
        "returns": counts,
    }


def extent_by_range(range_m: np.ndarray, angle_deg: np.ndarray, bin_m: float) -> dict:
    """Largest |angle| per range bin: how wide the target is seen at each distance."""
    if range_m.size == 0:
        return {
            "range_lo_m": np.zeros(0),
            "max_abs_angle_deg": np.zeros(0),
            "returns": np.zeros(0, int),
        }
    nb = int(np.floor(range_m.max() / bin_m)) + 1
    idx = np.clip((range_m // bin_m).astype(np.int64), 0, nb - 1)
    ext = np.full(nb, -np.inf)
    np.maximum.at(ext, idx, np.abs(angle_deg))
    counts = np.bincount(idx, minlength=nb)
    ext[counts == 0] = np.nan
    return {"range_lo_m": np.arange(nb) * bin_m, "max_abs_angle_deg": ext, "returns": counts}


def _r(v, nd=2):
    return None if v is None or not np.isfinite(v) else round(float(v), nd)


def coverage(range_m, azimuth_deg, elevation_deg, power, p: CharacteriseParams) -> dict:
    """The coverage numbers of one class (all angles in degrees, ranges in metres)."""
    r = np.asarray(range_m, np.float64)
    az = np.asarray(azimuth_deg, np.float64)
    el = np.asarray(elevation_deg, np.float64)
    pw = np.asarray(power, np.float64)
    out: dict = {"returns": int(r.size)}
    if r.size == 0:
        return out
    max_r = float(r.max())
    short = r <= SHORT_RANGE_FRACTION * max_r
    out.update(
        {
            "max_range_m": _r(max_r),
            "range_q99_m": _r(np.quantile(r, 0.99)),
            "range_q999_m": _r(np.quantile(r, 0.999)),
            "min_range_m": _r(r.min()),
            "azimuth_min_deg": _r(az.min()),
            "azimuth_max_deg": _r(az.max()),
            "azimuth_extent_deg": _r(np.abs(az).max()),
            "azimuth_extent_q99_deg": _r(np.quantile(np.abs(az), 0.99)),
            "azimuth_extent_short_range_deg": _r(np.abs(az[short]).max()) if short.any() else None,
            "elevation_min_deg": _r(el.min()),
            "elevation_max_deg": _r(el.max()),
            "elevation_extent_deg": _r(np.abs(el).max()),
            "elevation_extent_q99_deg": _r(np.quantile(np.abs(el), 0.99)),
            "elevation_extent_short_range_deg": _r(np.abs(el[short]).max())
            if short.any()
            else None,
            "short_range_m": _r(SHORT_RANGE_FRACTION * max_r),
            "power_db": {
                "q10": _r(np.quantile(pw, 0.1)),
                "median": _r(np.median(pw)),
                "q90": _r(np.quantile(pw, 0.9)),
            },
        }
    )
    for plane, ang in (("azimuth", az), ("elevation", el)):
        b = boundary(ang, r, p.angle_bin_deg)
        keep = b["returns"] > 0
        out[f"{plane}_boundary"] = [
            {"angle_deg": _r(c), "max_range_m": _r(m), "q99_range_m": _r(q), "returns": int(k)}
            for c, m, q, k in zip(
                b["centre_deg"][keep],
                b["max_range_m"][keep],
                b["q99_range_m"][keep],
                b["returns"][keep],
            )
        ]
        x = extent_by_range(r, ang, p.range_bin_m)
        keep = x["returns"] > 0
        out[f"{plane}_extent_by_range"] = [
            {"range_lo_m": _r(lo), "max_abs_angle_deg": _r(m), "returns": int(k)}
            for lo, m, k in zip(
                x["range_lo_m"][keep], x["max_abs_angle_deg"][keep], x["returns"][keep]
            )
        ]
    return out


def classes_to_characterise(labels: np.ndarray, min_returns: int) -> list[str]:
    counts = np.bincount(labels.astype(np.int64), minlength=len(CLASS_NAMES))
    return [c for i, c in enumerate(CLASS_NAMES) if c != DEFAULT_CLASS and counts[i] >= min_returns]


def track_range(t_ns: np.ndarray, host: pl.DataFrame, target: pl.DataFrame) -> np.ndarray:
    """Host-target distance at ``t_ns`` (nan where either log has a gap > MAX_TRACK_GAP_S)."""
    out = []
    for df in (host, target):
        tt = df["t_utc_ns"].to_numpy()
        if tt.size < 2:
            return np.full(t_ns.shape, np.nan)
        pos = np.stack([np.interp(t_ns, tt, df[c].to_numpy()) for c in ("e", "n", "u")], axis=1)
        j = np.clip(np.searchsorted(tt, t_ns), 1, tt.size - 1)
        gap = (tt[j] - tt[j - 1]) > MAX_TRACK_GAP_S * 1e9
        outside = (t_ns < tt[0]) | (t_ns > tt[-1])
        pos[gap | outside] = np.nan
        out.append(pos)
    return np.linalg.norm(out[0] - out[1], axis=1)


# ---------------------------------------------------------------- figures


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
    lab = pts["label"].to_numpy()
    e, n = pts["e"].to_numpy(), pts["n"].to_numpy()
    fig, (ax, axt) = plt.subplots(2, 1, figsize=(9, 10.5), gridspec_kw={"height_ratios": [1.5, 1]})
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
    fig.subplots_adjust(left=0.1, right=0.9, bottom=0.06, top=0.96, hspace=0.22)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return {"duration_s": round((t1 - t0) / 1e9, 2), "peak_returns_per_s": rates}


def readme(cov: dict, figures: dict) -> str:
    lines = [
        "# Sensor characterisation",
        "",
        "Measured from the labelled returns (the paper's Figures 4 and 5). Angles are the radar",
        "frame's azimuth (positive left) and elevation (positive up); the coverage boundary is",
        "the largest range seen per angle bin. Short range = within "
        f"{SHORT_RANGE_FRACTION:.0%} of the class's max range.",
        "",
        "| class | returns | max range (m) | range q99.9 (m) | range q99 (m) "
        "| azimuth extent (deg) | "
        "azimuth at short range (deg) | elevation extent (deg) | elevation at short range (deg) | "
        "median power (dB) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for c, v in cov["classes"].items():
        lines.append(
            f"| {CLASS_DISPLAY[c]} | {v['returns']} | {v['max_range_m']} | {v['range_q999_m']} | "
            f"{v['range_q99_m']} | "
            f"{v['azimuth_extent_deg']} | {v['azimuth_extent_short_range_deg']} | "
            f"{v['elevation_extent_deg']} | {v['elevation_extent_short_range_deg']} | "
            f"{v['power_db']['median']} |"
        )
    if cov["skipped_classes"]:
        lines += [
            "",
            "Not characterised (fewer than min_returns returns): "
            + ", ".join(f"{k} ({v})" for k, v in cov["skipped_classes"].items()),
        ]
    lines += [
        "",
        "## Detection areas",
        "",
        f"![detection areas]({figures['detection_areas']})",
        "",
        "## Power (RCS proxy) by angle",
        "",
    ]
    for c, f in figures["power_rose"].items():
        lines += [f"### {CLASS_DISPLAY[c]}", "", f"![power rose {c}]({f})", ""]
    lines += [
        "## Recordings: bird's-eye view and returns over time",
        "",
        "Look for returns coloured as a target far from its GPS track, or target returns",
        "left as ground near it (the paper's manual check).",
        "",
    ]
    for rec, f in figures["recordings"].items():
        lines += [f"### {rec}", "", f"![{rec}]({f})", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------- stage


def main(argv: list[str] | None = None) -> None:
    args = stage_args(argv, "characterise", __doc__)
    params = load_params(args.params)
    root = args.out_root
    p = params.characterise
    campaign = load_campaign(args.campaign or params.data.campaign)
    target_drones = list(campaign.targets)
    pts = read_table(
        root / LABELED,
        columns=[*KEY, "range_m", "azimuth_deg", "elevation_deg", "power", "e", "n", "label"],
    )
    sync = read_table(root / SYNC_POINTS, columns=[*KEY, "t_utc_ns"])
    if sync.select(KEY).equals(pts.select(KEY)):  # the usual case: both in key order
        pts = pts.with_columns(sync["t_utc_ns"])
    else:
        pts = pts.join(sync, on=list(KEY), how="left", maintain_order="left")
    poses = read_table(root / POSES, columns=["drone", "t_utc_ns", "e", "n", "u"]).sort(
        "drone", "t_utc_ns"
    )
    host = poses.filter(pl.col("drone") == campaign.host)
    targets = {d: poses.filter(pl.col("drone") == d) for d in target_drones}

    out = begin_output(root / OUT_DIR)  # renamed into place once complete (core.io)
    labels = pts["label"].to_numpy()
    classes = classes_to_characterise(labels, p.min_returns)
    counts = np.bincount(labels.astype(np.int64), minlength=len(CLASS_NAMES))
    data = {}
    for c in classes:
        sel = pts.filter(pl.col("label") == CLASS_IDS[c])
        d = {
            "r": sel["range_m"].cast(pl.Float64).to_numpy(),
            "az": sel["azimuth_deg"].cast(pl.Float64).to_numpy(),
            "el": sel["elevation_deg"].cast(pl.Float64).to_numpy(),
            "pw": sel["power"].cast(pl.Float64).to_numpy(),
        }
        d["coverage"] = coverage(d["r"], d["az"], d["el"], d["pw"], p)
        data[c] = d
    cov = {
        "classes": {c: d["coverage"] for c, d in data.items()},
        "skipped_classes": {
            c: int(counts[CLASS_IDS[c]])
            for c in CLASS_NAMES
            if c != DEFAULT_CLASS and c not in classes
        },
        "params": p.model_dump(),
        "recordings": {},
        "returns_without_time": int(pts["t_utc_ns"].is_null().sum()),
    }
    figures: dict = {"power_rose": {}, "recordings": {}}
    if data:
        detection_area_figure(data, p, out / "detection_areas.png")
        figures["detection_areas"] = "detection_areas.png"
        all_pw = np.concatenate([d["pw"] for d in data.values()])
        power_edges = np.quantile(all_pw, np.linspace(0, 1, N_POWER_BANDS + 1))
        for c, d in data.items():
            name = f"power_rose_{c}.png"
            power_rose_figure(c, d, power_edges, p, out / name)
            figures["power_rose"][c] = name
    else:
        figures["detection_areas"] = None
    timed = pts.filter(pl.col("t_utc_ns").is_not_null())
    groups = sorted(timed.group_by("recording"), key=lambda kv: kv[0][0])
    for (rec,), part in tqdm(groups, desc="characterise recordings", unit="rec"):
        name = f"recording_{rec}.png"
        cov["recordings"][rec] = recording_figure(rec, part, host, targets, p, out / name)
        figures["recordings"][rec] = name
    write_json(cov, out / "coverage.json")
    write_text(readme(cov, figures), out / "README.md")
    commit_output(root / OUT_DIR, "characterise")
    summary = ", ".join(
        f"{c}: {v['max_range_m']} m, az {v['azimuth_extent_deg']} deg, "
        f"el {v['elevation_extent_deg']} deg"
        for c, v in cov["classes"].items()
    )
    print(f"characterise: {summary}")


if __name__ == "__main__":
    main(sys.argv[1:])
