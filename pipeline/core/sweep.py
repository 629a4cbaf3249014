"""Sweeps over DVC experiments: runs from `dvc exp show --json`, per-group summaries over
seeds, the box plot (the paper's Fig. 8). Used by pipeline.sweep_report (the architecture
sweep, grouped by train.model) and pipeline.ablation (issue 15, grouped by row)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import polars as pl  # noqa: E402

from pipeline.core import paths  # noqa: E402
from pipeline.core.io import write_json, write_text  # noqa: E402
from pipeline.core.registry import POINTNET_VARIANTS, VARIANT_DISPLAY  # noqa: E402

METRICS = ("accuracy", "macro_precision", "macro_recall", "macro_f1", "miou")
BOX_METRICS = {
    "accuracy": "Accuracy",
    "macro_precision": "Precision",
    "macro_recall": "Recall",
    "macro_f1": "F1-Score",
}
METRICS_FILE = paths.METRICS


def _get(d: dict, *keys):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def collect_runs(
    exp_show: list,
    model: str = "pointnet",
    metrics_file: str = METRICS_FILE,
    include_baseline: bool = False,
    group_of=None,
    order: list[str] | None = None,
) -> tuple[pl.DataFrame, dict]:
    """One row per experiment (name, baseline, variant, group, seed, state, metrics) + counts.

    ``group``: what the summary groups over: the variant (train.model), or
    ``group_of(name, params)`` (the ablation runner: the row an experiment belongs to; None
    leaves the experiment out, counted as `other_experiments`), ordered by ``order``."""
    if not isinstance(exp_show, list):
        raise ValueError(
            f"dvc exp show --json: expected a list of commits, got {type(exp_show).__name__}"
        )
    rows: list[dict] = []
    counts = {"experiments": 0, "without_metrics": 0, "states": {}}

    def add(entry: dict, baseline: str, state: str) -> None:
        data = entry.get("data") or {}
        params = _get(data, "params", "params.yaml", "data") or {}
        block = _get(data, "metrics", metrics_file, "data", model)
        counts["states"][state] = counts["states"].get(state, 0) + 1
        row = {
            "name": entry.get("name") or entry.get("rev", "")[:7],
            "rev": entry.get("rev", ""),
            "baseline": baseline,
            "timestamp": data.get("timestamp") or "",
            "state": state,
            "variant": _get(params, "train", "model"),
            "seed": _get(params, "train", "seed"),
        }
        row["group"] = row["variant"] if group_of is None else group_of(row["name"], params)
        if row["group"] is None:
            counts["other_experiments"] = counts.get("other_experiments", 0) + 1
            return
        for m in METRICS:
            v = block.get(m) if isinstance(block, dict) else None
            row[m] = float(v) if isinstance(v, (int, float)) else None
        if row["accuracy"] is None:
            counts["without_metrics"] += 1
        rows.append(row)

    for commit in exp_show:
        if commit.get("rev") == "workspace":
            continue
        baseline = commit.get("name") or commit.get("rev", "")[:7]
        if include_baseline:
            add(commit, baseline, "baseline")
        for group in commit.get("experiments") or []:
            state = _get(group, "executor", "state") or "success"
            for rev in group.get("revs") or []:
                counts["experiments"] += 1
                add(rev, baseline, state if not rev.get("error") else "failed")

    schema = {
        "name": pl.String,
        "rev": pl.String,
        "baseline": pl.String,
        "timestamp": pl.String,
        "state": pl.String,
        "variant": pl.String,
        "group": pl.String,
        "seed": pl.Int64,
        **{m: pl.Float64 for m in METRICS},
    }
    runs = pl.DataFrame(rows, schema=schema)
    done = runs.filter(pl.col("accuracy").is_not_null())
    missing_variant = done.filter(pl.col("variant").is_null())
    if missing_variant.height:
        raise ValueError(
            f"experiments without train.model in params.yaml: "
            f"{missing_variant['name'].to_list()[:5]}"
        )
    # A (variant, seed) run twice on the same baseline counts once (the newest).
    dedup = done.sort("timestamp", descending=True).unique(
        ["baseline", "group", "seed"], keep="first", maintain_order=True
    )
    counts["duplicates_dropped"] = done.height - dedup.height
    order = {v: i for i, v in enumerate(order or POINTNET_VARIANTS)}
    dedup = (
        dedup.with_columns(
            pl.col("group")
            .replace_strict(order, default=len(order), return_dtype=pl.Int64)
            .alias("_order")
        )
        .sort(["_order", "group", "seed", "name"])
        .drop("_order")
    )
    counts["runs"] = dedup.height
    return dedup, counts


def summarise(runs: pl.DataFrame, label: str = "variant") -> pl.DataFrame:
    """Per group (the column named ``label``): runs, seeds, mean/std/min/max per metric."""
    aggs = [
        pl.len().alias("runs"),
        pl.col("seed").sort().cast(pl.String).str.join(",").alias("seeds"),
    ]
    for m in METRICS:
        aggs += [
            pl.col(m).mean().alias(f"{m}_mean"),
            pl.col(m).std().alias(f"{m}_std"),
            pl.col(m).min().alias(f"{m}_min"),
            pl.col(m).max().alias(f"{m}_max"),
        ]
    return runs.group_by(pl.col("group").alias(label), maintain_order=True).agg(aggs)


def summary_markdown(
    summary: pl.DataFrame,
    counts: dict,
    title: str = "Architecture sweep (the paper's Fig. 8)",
    column: str = "Variant",
    describe=None,
    note: str = "",
) -> str:
    lines = [
        f"# {title}",
        "",
        f"{counts['runs']} finished runs from `dvc exp show` (headline protocol "
        "`all_returns`); mean ± standard deviation over seeds.",
        *(["", note] if note else []),
        "",
        f"| {column} | Runs | Seeds | Accuracy | Precision | Recall | F1-Score | mIoU |",
        "|---|---:|---|---:|---:|---:|---:|---:|",
    ]

    def cell(r, m):
        mean, std = r[f"{m}_mean"], r[f"{m}_std"]
        if mean is None:
            return "n/a"
        return f"{mean:.3f} ± {std:.3f}" if std is not None else f"{mean:.3f}"

    for r in summary.iter_rows(named=True):
        g = next(iter(r.values()))  # the group column comes first
        name = describe(g) if describe else f"{VARIANT_DISPLAY.get(g, g)} (`{g}`)"
        lines.append(
            f"| {name} | {r['runs']} | {r['seeds']} | "
            + " | ".join(cell(r, m) for m in METRICS)
            + " |"
        )
    other = {k: v for k, v in counts["states"].items() if k not in ("success", "baseline")}
    lines += [
        "",
        f"Experiments seen: {counts['experiments']}; without metrics (queued, running "
        f"or failed): {counts['without_metrics']}"
        + (f" {other}" if other else "")
        + f"; duplicate ({column.lower()}, seed) runs dropped: {counts['duplicates_dropped']}"
        + (
            f"; other experiments ignored: {counts['other_experiments']}"
            if counts.get("other_experiments")
            else ""
        )
        + ".",
        "",
        "![box plot](boxplot.png)",
        "",
    ]
    return "\n".join(lines)


def plot_boxes(
    runs: pl.DataFrame,
    path: Path,
    title: str = "PointNet variants over seeds (all_returns protocol)",
) -> None:
    variants = runs["group"].unique(maintain_order=True).to_list()
    fig, axes = plt.subplots(
        1, len(BOX_METRICS), figsize=(3.4 * len(BOX_METRICS), 4.2), sharey=False
    )
    for ax, (m, title) in zip(axes, BOX_METRICS.items()):
        data = [runs.filter(pl.col("group") == v)[m].drop_nulls().to_numpy() for v in variants]
        ax.boxplot(data, widths=0.6)
        for k, d in enumerate(data, start=1):  # every seed as a dot over its box
            ax.plot(
                np.full(d.size, k) + np.linspace(-0.08, 0.08, d.size),
                d,
                "o",
                ms=3,
                color="#1f77b4",
                alpha=0.7,
            )
        ax.set_xticks(
            range(1, len(variants) + 1),
            [VARIANT_DISPLAY.get(v, v) for v in variants],
            rotation=30,
            ha="right",
        )
        ax.set_title(title)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)


def exp_show_json(all_commits: bool = False, cwd: str | None = None) -> list:
    # The dvc on PATH, else this interpreter's (a venv used without activating it).
    dvc = ["dvc"] if shutil.which("dvc") else [sys.executable, "-m", "dvc"]
    cmd = [*dvc, "exp", "show", "--json"] + (["-A"] if all_commits else [])
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd)
    if proc.returncode != 0:
        raise RuntimeError(f"`{' '.join(cmd)}` failed ({proc.returncode}): {proc.stderr.strip()}")
    return json.loads(proc.stdout)


def write_report(
    runs: pl.DataFrame,
    counts: dict,
    out: Path,
    markdown=None,
    plot_title: str | None = None,
    label: str = "variant",
) -> pl.DataFrame:
    """runs.csv, summary.csv, summary.md (``markdown(summary, counts)``, default the
    architecture sweep's), counts.json, boxplot.png."""
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(runs, label)
    runs.write_csv(out / "runs.csv", float_precision=6)
    summary.write_csv(out / "summary.csv", float_precision=6)
    write_text((markdown or summary_markdown)(summary, counts), out / "summary.md")
    write_json(counts, out / "counts.json")
    if plot_title:
        plot_boxes(runs, out / "boxplot.png", plot_title)
    else:
        plot_boxes(runs, out / "boxplot.png")
    return summary
