"""Cross-validation leaving flights or sites out: folds of recordings, scored by the stages.

The core of `python -m pipeline.tools.crossval`. Each recording (or each group of recordings a
groups file names) goes whole into one of k folds; fold i trains on the other folds and is
scored on fold i's recordings, every return of them (protocol all_returns). Folds are
balanced greedily and deterministically: groups in order of how much of the campaign's rare
classes they hold, each into the fold where it least raises the sum over classes of the
squared fold shares (so every fold gets an even share of every class as far as whole
flights allow; the first k groups open the k folds).

Leave-sites-out (`--sites`): the training campaign and the labelled campaigns simulated at
the other airfields of `generalise.sites` pooled into one campaign (pool_sites: each
recording renamed `site<N>_<recording>`, its extra inputs derived as stage extra_inputs
derives them), one fold per site (site_folds).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.files import (
    IncompleteOutputError,
    check_complete,
    file_entry,
    write_json,
    write_manifest,
    write_parquet,
)
from pipeline.core.base.schema import KEY
from pipeline.core.base.yaml_safe import load_yaml
from pipeline.core.dataset.extra_inputs import EXTRA_COUNTS, extras_table, recording_extras
from pipeline.core.dataset.split import COUNT_COLS
from pipeline.core.inputs.radar_layouts import power_kind_of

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


def split_report(
    table: pl.DataFrame, fold: int, folds: dict[str, int], site: int | None = None
) -> dict:
    """reports/data/split.json of a fold (what the split stage reports, in brief); with
    ``site``, the site the fold leaves out (method leave_sites_out)."""
    method = "leave_flights_out" if site is None else "leave_sites_out"
    rep: dict = {"method": method, "fold": fold, "folds": folds}
    if site is not None:
        rep["site"] = site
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


def run_rows(
    fold: int, val_recordings: list[str], metrics: dict, site: int | None = None
) -> list[dict]:
    """runs.csv rows of one fold: one per model (headline + per-class F1, all_returns); with
    ``site``, a `val_site` column (the site the fold leaves out)."""
    rows = []
    for model, m in metrics.items():
        if not isinstance(m, dict) or "accuracy" not in m:
            continue
        row: dict = {"fold": fold}
        if site is not None:
            row["val_site"] = site
        row.update({"val_recordings": " ".join(val_recordings), "model": model})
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

    by_site = "val_site" in runs.columns
    if by_site:
        head = [
            "# Leave-sites-out cross-validation",
            "",
            f"{k} folds, one per site (airfield: the training campaign's and those of "
            f"generalise.sites; {setup}); fold i trains on the other sites' recordings and "
            "scores every return of its own site's (protocol all_returns).",
        ]
    else:
        head = [
            "# Leave-flights-out cross-validation",
            "",
            f"{k} folds over recording groups ({setup}); fold i trains on the other folds' "
            "recordings and scores every return of its own (protocol all_returns).",
        ]
    lines = [
        *head[:-1],
        head[-1] + " Mean, sample "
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
    lines += ["", "## Folds", ""]
    if by_site:
        lines += [
            "| Fold | Left-out site | Validation recordings | Returns |",
            "|---:|---:|---|---:|",
        ]
    else:
        lines += ["| Fold | Validation recordings | Returns |", "|---:|---|---:|"]
    seen = set()
    for r in runs.iter_rows(named=True):
        if r["fold"] in seen:
            continue
        seen.add(r["fold"])
        site = f" {r['val_site']} |" if by_site else ""
        lines.append(f"| {r['fold']} |{site} {r['val_recordings']} | {r['returns']} |")
    return "\n".join(lines) + "\n\nEvery run: [runs.csv](runs.csv).\n"


# --------------------------------------------------------------------------- leave sites out


def site_recording(site: int, recording: str) -> str:
    """A recording's name in the pooled campaign: the site campaigns reuse the training
    campaign's names, so the site number makes them unique (and sorts them by site)."""
    return f"site{site}_{recording}"


def site_problem(site: int, root: Path, make: str) -> str | None:
    """What a site's labelled campaign under ``root`` lacks for pool_sites, in one line
    naming the command ``make`` that makes it; None when it is complete."""
    for rel in (paths.LABELED_POINTS, paths.SYNC_POINTS, paths.INGEST_REPORT):
        p = root / rel
        try:
            if rel == paths.INGEST_REPORT:
                if not p.is_file():
                    raise FileNotFoundError(p)
            else:  # the hashes are checked as pool_sites reads the files
                check_complete(p, verify_hashes=False)
        except (FileNotFoundError, IncompleteOutputError):
            state = "missing" if not p.exists() else "incomplete"
            return (
                f"crossval --sites: site {site}'s labelled campaign lacks {p} ({state}): "
                f"`{make}` makes it"
            )
    return None


def site_folds(site_of: dict[str, int], sites: list[int]) -> dict[str, int]:
    """recording -> fold: fold i holds the recordings of ``sites[i]``."""
    fold_of = {s: i for i, s in enumerate(sites)}
    return {r: fold_of[site_of[r]] for r in sorted(site_of)}


def pool_sites(site_roots: dict[int, Path], out_root: Path, length_ms: float) -> dict[str, int]:
    """The campaigns of ``site_roots`` (site -> the --out-root of its labelling chain) as one
    campaign under ``out_root``: what a fold's stages read, for every recording renamed
    site_recording(site, name).

    Labelled points (processed/labeled/points with its manifest), the extra inputs and their
    stats (derived per recording from the site's own labelled points and sync file, as stage
    extra_inputs derives them: their keys hold no recording name) and an ingest report giving
    the campaigns' power_kind (all sites must share it). Returns pooled recording -> site."""
    kinds = {s: power_kind_of(r / paths.INGEST_REPORT) for s, r in site_roots.items()}
    if len(set(kinds.values())) > 1:
        raise ValueError(f"crossval --sites: the sites' power_kind differ ({kinds})")
    site_of: dict[str, int] = {}
    points_entries: dict[str, dict] = {}
    extra_entries: dict[str, dict] = {}
    counts_of: dict[str, dict] = {}
    returns: dict[int, int] = {}
    for site, root in site_roots.items():
        manifest = check_complete(root / paths.LABELED_POINTS)
        returns[site] = 0
        for fname in sorted(manifest["files"]):
            rec = Path(fname).stem
            name = site_recording(site, rec)
            src = root / paths.per_recording(paths.LABELED_POINTS_FILE, rec)
            points = pl.read_parquet(src)
            others = points.filter(pl.col("recording") != rec).height
            if others:
                raise ValueError(f"{src}: {others} returns of another recording than {rec!r}")
            pose = root / paths.per_recording(paths.SYNC_POINTS_FILE, rec)
            cols = [*KEY, "x", "y", "z", "doppler"]
            raw, counts = recording_extras(points.select(cols), pose, length_ms)
            out = out_root / paths.per_recording(paths.LABELED_POINTS_FILE, name)
            write_parquet(points.with_columns(pl.lit(name, pl.String).alias("recording")), out)
            points_entries[f"{name}.parquet"] = file_entry(out)
            out = out_root / paths.per_recording(paths.EXTRA_INPUTS_FILE, name)
            write_parquet(extras_table(points, raw), out)
            extra_entries[f"{name}.parquet"] = file_entry(out)
            counts_of[name] = {k: int(counts[k]) for k in EXTRA_COUNTS}
            write_json(
                {**counts_of[name], "file": extra_entries[f"{name}.parquet"]},
                out_root / paths.per_recording(paths.EXTRA_INPUTS_STATS_FILE, name),
            )
            site_of[name] = site
            returns[site] += points.height
    write_manifest(out_root / paths.LABELED_POINTS, "merge_labels_report", points_entries)
    write_manifest(out_root / paths.EXTRA_INPUTS, "extra_inputs_report", extra_entries)
    report = {
        "power_kind": next(iter(kinds.values())),
        "sites": {str(s): {"root": str(r), "returns": returns[s]} for s, r in site_roots.items()},
        "totals": {"points": sum(returns.values())},
    }
    write_json(report, out_root / paths.INGEST_REPORT)  # power_kind, for the window stage
    totals = {k: sum(c[k] for c in counts_of.values()) for k in EXTRA_COUNTS}
    write_json({"recordings": counts_of, **totals}, out_root / paths.EXTRA_INPUTS_REPORT)
    return site_of
