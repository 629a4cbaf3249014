"""Leave-flights-out cross-validation: folds over recording groups, each scored by the stages.

The core of `python -m pipeline.tools.crossval`. Each recording (or each group of recordings a
groups file names) goes whole into one of k folds; fold i trains on the other folds and is
scored on fold i's recordings, every return of them (protocol all_returns). Folds are
balanced greedily and deterministically: groups in order of how much of the campaign's rare
classes they hold, each into the fold where it least raises the sum over classes of the
squared fold shares (so every fold gets an even share of every class as far as whole
flights allow; the first k groups open the k folds).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base.yaml_safe import load_yaml
from pipeline.core.dataset.split import COUNT_COLS

RUN_METRICS = ("accuracy", "macro_precision", "macro_recall", "macro_f1", "miou")


def read_groups(path: str | Path, recordings: list[str]) -> dict[str, str]:
    """A groups file (YAML: group name -> list of recordings) -> recording -> group.

    Every recording of the campaign must be in exactly one group."""
    path = Path(path)
    raw = load_yaml(path)
    if not isinstance(raw, dict) or not all(isinstance(v, list) for v in raw.values()):
        raise ValueError(f"{path}: expected a mapping `group: [recording, ...]`")
    out: dict[str, str] = {}
    for group, recs in raw.items():
        for r in recs:
            if r in out:
                raise ValueError(f"{path}: recording {r!r} is in groups {out[r]!r} and {group!r}")
            out[str(r)] = str(group)
    unknown = sorted(set(out) - set(recordings))
    missing = sorted(set(recordings) - set(out))
    if unknown or missing:
        raise ValueError(
            f"{path}: groups must cover the campaign's recordings exactly; not in the campaign "
            f"{unknown}, in no group {missing}"
        )
    return out


def assign_folds(windows: pl.DataFrame, k: int, groups: dict[str, str] | None = None) -> dict:
    """recording -> fold (0..k-1) from the split stage's window table (n_<class> counts)."""
    per_rec = windows.group_by("recording").agg(pl.col(c).sum() for c in COUNT_COLS)
    recs = per_rec["recording"].to_list()
    group_of = groups or {r: r for r in recs}
    per_group = (
        per_rec.with_columns(pl.col("recording").replace_strict(group_of).alias("group"))
        .group_by("group")
        .agg(pl.col(c).sum() for c in COUNT_COLS)
        .sort("group")
    )
    n_groups = per_group.height
    if not 2 <= k <= n_groups:
        raise ValueError(
            f"--folds {k}: need 2 <= folds <= the number of recording groups ({n_groups})"
        )
    counts = per_group.select(COUNT_COLS).to_numpy().astype(np.float64)
    totals = counts.sum(axis=0)
    share = np.divide(counts, totals, out=np.zeros_like(counts), where=totals > 0)
    rarity = np.divide(1.0, totals, out=np.zeros_like(totals), where=totals > 0)
    weight = (counts * rarity).sum(axis=1)
    order = np.lexsort((per_group["group"].to_numpy(), -weight))
    fold_share = np.zeros((k, share.shape[1]))
    group_fold: dict[str, int] = {}
    for i in order:
        x = share[i]
        increase = (2 * fold_share * x + x * x).sum(axis=1)
        f = int(np.argmin(increase))  # ties: lowest fold
        fold_share[f] += x
        group_fold[per_group["group"][int(i)]] = f
    return {r: group_fold[group_of[r]] for r in sorted(recs)}


def missing_training_classes(windows: pl.DataFrame, folds: dict[str, int]) -> dict[int, list]:
    """Per fold, the campaign's classes its training recordings do not hold (empty: none)."""
    per_rec = windows.group_by("recording").agg(pl.col(c).sum() for c in COUNT_COLS)
    present = [c for c in COUNT_COLS if per_rec[c].sum() > 0]
    out = {}
    for fold in sorted(set(folds.values())):
        train = per_rec.filter(
            ~pl.col("recording").is_in([r for r, f in folds.items() if f == fold])
        )
        out[fold] = [c[2:] for c in present if train[c].sum() == 0]
    return out


def fold_split(windows: pl.DataFrame, folds: dict[str, int], fold: int) -> pl.DataFrame:
    """The split stage's table for one fold: fold's recordings `val`, the others `train`.

    Whole flights on each side, so there is no boundary inside a recording and no guard."""
    val = [r for r, f in folds.items() if f == fold]
    return windows.with_columns(
        pl.when(pl.col("recording").is_in(val))
        .then(pl.lit("val"))
        .otherwise(pl.lit("train"))
        .alias("split")
    )


def split_report(table: pl.DataFrame, fold: int, folds: dict[str, int]) -> dict:
    """reports/data/split.json of a fold (what the split stage reports, in brief)."""
    rep: dict = {"method": "leave_flights_out", "fold": fold, "folds": folds}
    for s in ("train", "val"):
        sub = table.filter(pl.col("split") == s)
        rep[s] = {
            "recordings": sorted(sub["recording"].unique().to_list()),
            "windows": sub.height,
            "returns": int(sub["n_returns"].sum()),
            "returns_per_class": {c[2:]: int(sub[c].sum()) for c in COUNT_COLS},
        }
    rep["guard"] = {"windows": 0, "returns": 0}
    return rep


def run_rows(fold: int, val_recordings: list[str], metrics: dict) -> list[dict]:
    """runs.csv rows of one fold: one per model (headline + per-class F1, all_returns)."""
    rows = []
    for model, m in metrics.items():
        if not isinstance(m, dict) or "accuracy" not in m:
            continue
        row = {"fold": fold, "val_recordings": " ".join(val_recordings), "model": model}
        row.update({k: m.get(k) for k in RUN_METRICS})
        row.update({f"f1_{c}": (m.get("per_class", {}).get(c) or {}).get("f1") for c in _classes()})
        row["returns"] = m.get("returns")
        rows.append(row)
    return rows


def _classes() -> list[str]:
    return [c[2:] for c in COUNT_COLS]


def summary(runs: pl.DataFrame) -> pl.DataFrame:
    """Per model and metric: folds, mean, sample standard deviation, min, max (NaN-free)."""
    cols = [*RUN_METRICS, *[f"f1_{c}" for c in _classes()]]
    rows = []
    for model in runs["model"].unique(maintain_order=True).to_list():
        sub = runs.filter(pl.col("model") == model)
        for c in cols:
            v = sub[c].cast(pl.Float64).drop_nulls().drop_nans().to_numpy()
            rows.append(
                {
                    "model": model,
                    "metric": c,
                    "folds": int(v.size),
                    "mean": float(v.mean()) if v.size else None,
                    "std": float(v.std(ddof=1)) if v.size > 1 else None,
                    "min": float(v.min()) if v.size else None,
                    "max": float(v.max()) if v.size else None,
                }
            )
    return pl.DataFrame(rows, schema_overrides={"mean": pl.Float64, "std": pl.Float64})


def summary_markdown(s: pl.DataFrame, runs: pl.DataFrame, k: int, setup: str) -> str:
    def f(v):
        return "n/a" if v is None else f"{v:.3f}"

    lines = [
        "# Leave-flights-out cross-validation",
        "",
        f"{k} folds over recording groups ({setup}); fold i trains on the other folds' "
        "recordings and scores every return of its own (protocol all_returns). Mean, sample "
        "standard deviation, min and max over the folds; a class absent from a fold's "
        "validation recordings is left out of that fold's mean (`folds` counts the rest).",
        "",
        "| Model | Metric | Folds | Mean | Std | Min | Max |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in s.iter_rows(named=True):
        lines.append(
            f"| {r['model']} | {r['metric']} | {r['folds']} | {f(r['mean'])} | {f(r['std'])} "
            f"| {f(r['min'])} | {f(r['max'])} |"
        )
    lines += ["", "## Folds", "", "| Fold | Validation recordings | Returns |", "|---:|---|---:|"]
    seen = set()
    for r in runs.iter_rows(named=True):
        if r["fold"] in seen:
            continue
        seen.add(r["fold"])
        lines.append(f"| {r['fold']} | {r['val_recordings']} | {r['returns']} |")
    return "\n".join(lines) + "\n\nEvery run: [runs.csv](runs.csv).\n"
