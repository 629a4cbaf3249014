"""Leave-flights-out or leave-sites-out cross-validation of params.yaml (not a DVC stage).

k folds over recording groups (each recording whole in one fold, or the groups of a
`--groups` YAML file, `group: [recording, ...]`, e.g. one group per day or site); fold i
trains on the other folds and scores every return of its own recordings. Each fold runs the
unchanged stage modules (pack, window, train, train_pose_free, train_baselines, evaluate) as
subprocesses with `--out-root processed/crossval/fold<i>` and the fold's params (params.yaml
plus `--set` overrides, `split.require_stratified: false`: whole flights cannot be
stratified); the fold's per-recording split tables replace the `split` stages (whole flights
on each side, so no guard is needed). Needs processed/labeled/points (`dvc repro merge_labels`).

`--sites` leaves whole sites (airfields) out instead: the training campaign (site
`simulate.site`) pooled with the labelled campaigns simulated at `generalise.sites`
(processed/generalise/site<N>, `dvc repro generalise_site_merge_labels`), each recording
renamed `site<N>_<recording>` and its extra inputs derived under `--work`/pooled; one fold
per site (k = the number of sites, in the order simulate.site, then generalise.sites), fold i
trains on the other sites' recordings and scores every return of site i's.

    python -m pipeline.tools.crossval --folds 4                       # the chosen configuration
    python -m pipeline.tools.crossval --folds 2 --set train.max_epochs=1   # a quick look
    python -m pipeline.tools.crossval --sites                         # one fold per airfield

Writes reports/studies/crossval/: runs.csv (one row per fold and model: headline and per-class F1),
summary.csv and summary.md (mean, sample standard deviation, min, max over folds),
folds.json (recording -> fold; with --sites also recording -> site and each site's fold and
campaign). Each fold trains a model: on the paper profile that is k
times the `train` stage's time (docs/GUIDE.md "Unseen flights and cross-validation").
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import polars as pl
import yaml

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.files import (
    file_entry,
    output_dir,
    reset_dir,
    write_json,
    write_parquet,
    write_text,
)
from pipeline.core.base.params import parse_params
from pipeline.core.base.yaml_safe import load_yaml, loads_yaml
from pipeline.core.dataset.points import read_labeled_points
from pipeline.core.dataset.split import SPLIT_COLUMNS, window_table
from pipeline.core.evaluation.crossval import (
    assign_folds,
    fold_split,
    missing_training_classes,
    pool_sites,
    read_groups,
    run_rows,
    site_folds,
    site_problem,
    split_report,
    summary,
    summary_markdown,
)

FOLD_STAGES = ("pack", "window", "train", "train_pose_free", "train_baselines", "evaluate")
# stages whose module is another's, run with extra arguments (as dvc.yaml's cmd)
STAGE_MODULES: dict[str, tuple[str, list[str]]] = {"train_pose_free": ("train", ["--pose-free"])}


class CrossvalError(ValueError):
    """A fold cannot be trained as asked, or one of its stages failed (one line, exit 2)."""


def _set(params: dict, assignment: str) -> None:
    key, sep, value = assignment.partition("=")
    if not sep or not key:
        raise ValueError(f"--set {assignment!r}: expected KEY=VALUE, e.g. train.max_epochs=1")
    d = params
    keys = key.split(".")
    for k in keys[:-1]:
        d = d.setdefault(k, {})
        if not isinstance(d, dict):
            raise ValueError(f"--set {assignment!r}: {k} is not a section")
    d[keys[-1]] = loads_yaml(value, f"--set {assignment!r}")


def _run_stage(stage: str, root: Path, params_file: Path) -> None:
    module, extra = STAGE_MODULES.get(stage, (stage, []))
    cmd = [sys.executable, "-m", f"pipeline.stages.{module}", *extra, "--out-root", str(root)]
    cmd += ["--params", str(params_file)]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        tail = (proc.stdout + proc.stderr).strip()[-2000:]
        raise CrossvalError(f"crossval: `{' '.join(cmd)}` failed ({proc.returncode}):\n{tail}")


def _site_roots(ctx: StageContext, params) -> dict[int, tuple[Path, str]]:
    """site -> (the --out-root of its labelling chain, the command that makes it)."""
    roots = {params.simulate.site: (ctx.root, "dvc repro merge_labels_report")}
    for site in params.generalise.sites:
        make = f"dvc repro generalise_site_merge_labels@{site}"
        roots[site] = (ctx.path(paths.site_root(site)), make)
    return roots


def run(ctx: StageContext) -> None:
    a = ctx.args
    if a.sites and (a.folds is not None or a.groups):
        raise CrossvalError("crossval: --sites makes one fold per site: drop --folds / --groups")
    raw = load_yaml(a.params) or {}
    for s in a.set or []:
        _set(raw, s)
    params = parse_params(raw, f"{a.params} with --set {a.set or []}")  # fails before training
    work = ctx.path(a.work)
    source, roots, site_of = _fold_source(ctx, params, work)
    sites = list(roots) if roots else None
    labeled = source / paths.LABELED_POINTS
    windows = window_table(read_labeled_points(labeled, ["label"]), params.window.length_ms)
    folds, groups, k = _assign(a, windows, site_of, sites)
    rows = []
    t_all = time.monotonic()
    for fold in range(k):
        t0 = time.monotonic()
        site = sites[fold] if sites else None
        root = _fold_root(work / f"fold{fold}", source, raw, params, windows, folds, fold)
        rep = split_report(fold_table(windows, folds, fold, params), fold, folds, site)
        for stage in FOLD_STAGES:
            _run_stage(stage, root, root / "params.yaml")
        write_json(rep, root / paths.SPLIT_REPORT)  # the fold's, over the window stage's
        metrics = json.loads((root / paths.METRICS).read_text())
        rows += run_rows(fold, rep["val"]["recordings"], metrics, site)
        left_out = f"site {site}" if sites else f"validation {rep['val']['recordings']}"
        print(
            f"crossval: fold {fold + 1}/{k} ({left_out}) "
            f"done in {time.monotonic() - t0:.0f} s: "
            + ", ".join(f"{r['model']} accuracy {r['accuracy']:.4f}" for r in rows[-3:]),
            flush=True,
        )
    folds_json: dict = {"folds": folds, "groups": groups}
    if sites:
        folds_json["sites"] = {
            str(site): {
                "fold": i,
                "root": str(roots[site][0]),
                "recordings": sorted(r for r, x in site_of.items() if x == site),
            }
            for i, site in enumerate(sites)
        }
    setup = f"params {a.params}" + (f" with {' '.join(a.set)}" if a.set else "")
    _write_report(ctx.path(a.out), pl.DataFrame(rows), k, setup, folds_json)
    print(f"crossval: {k} folds in {time.monotonic() - t_all:.0f} s -> {ctx.path(a.out)}")


def _fold_source(ctx: StageContext, params, work: Path) -> tuple[Path, dict | None, dict | None]:
    """The root whose labelled points the folds share: this run's (`ctx.root`), or with
    --sites the training campaign's and generalise.sites' pooled under work/pooled; then
    also the sites' roots and each recording's site."""
    if not ctx.args.sites:
        if params.window.length_ms != ctx.params.window.length_ms:
            # time_in_window of processed/extra_inputs was derived with params.yaml's windows
            raise CrossvalError(
                f"crossval: --set window.length_ms={params.window.length_ms} differs from "
                f"{ctx.args.params}'s {ctx.params.window.length_ms}, which "
                "processed/extra_inputs was derived with: set it in params.yaml and "
                "`dvc repro window` first"
            )
        return ctx.root, None, None
    roots = _site_roots(ctx, params)
    if len(roots) < 2:
        raise CrossvalError(
            f"crossval --sites: generalise.sites is empty in {ctx.args.params}: no other site "
            "to leave out (set it, e.g. [1, 2], and `dvc repro generalise_site_merge_labels`)"
        )
    problems = [p for s, (r, make) in roots.items() if (p := site_problem(s, r, make))]
    if problems:
        raise CrossvalError(problems[0])
    # the extra inputs are derived here, with the fold's window length
    source = reset_dir(work / "pooled")
    site_of = pool_sites({s: r for s, (r, _) in roots.items()}, source, params.window.length_ms)
    return source, roots, site_of


def _assign(a, windows: pl.DataFrame, site_of, sites) -> tuple[dict, dict | None, int]:
    """Recording -> fold, the groups, k; refuses folds whose training lacks a class."""
    recordings = sorted(windows["recording"].unique().to_list())
    if site_of is not None:
        groups = {r: f"site{site_of[r]}" for r in recordings}
        folds, k = site_folds(site_of, sites), len(sites)
    else:
        groups = read_groups(a.groups, recordings) if a.groups else None
        k = 4 if a.folds is None else a.folds
        folds = assign_folds(windows, k, groups)
    missing = {f: c for f, c in missing_training_classes(windows, folds).items() if c}
    if missing and not a.allow_missing_classes:
        raise CrossvalError(
            "crossval: the training flights of some folds lack a class of the campaign "
            + "; ".join(
                f"fold {f} (validation {[r for r, k in folds.items() if k == f]}): {c}"
                for f, c in missing.items()
            )
            + (": " if a.sites else ": use fewer folds or --groups, or ")
            + "--allow-missing-classes (with "
            "--set oversample.airplane_fraction=0 when airplane is the one missing)"
        )
    return folds, groups, k


def fold_table(windows: pl.DataFrame, folds: dict, fold: int, params) -> pl.DataFrame:
    """The fold's split table: its validation recordings, every recording one block."""
    return fold_split(windows, folds, fold).with_columns(
        pl.lit(0, pl.Int64).alias("block"),
        pl.lit(params.window.length_ms, pl.Float64).alias("window_length_ms"),
    )


def _fold_root(
    root: Path, source: Path, raw: dict, params, windows: pl.DataFrame, folds: dict, fold: int
) -> Path:
    """A fresh run root for one fold: the source's labelled points, extra inputs and ingest
    report linked in, its params.yaml and split written; the fold stages run in it."""
    root = reset_dir(root)
    (root / paths.LABELED_POINTS).parent.mkdir(parents=True)
    labeled = (source / paths.LABELED_POINTS).resolve()
    os.symlink(labeled, root / paths.LABELED_POINTS, target_is_directory=True)
    # the window stage also reads the extra inputs, stage extra_inputs' files and counts
    for folder in (paths.EXTRA_INPUTS, paths.EXTRA_INPUTS_STATS):
        (root / folder).parent.mkdir(parents=True, exist_ok=True)
        os.symlink((source / folder).resolve(), root / folder, target_is_directory=True)
    (root / paths.INGEST_REPORT).parent.mkdir(parents=True)
    shutil.copyfile(source / paths.INGEST_REPORT, root / paths.INGEST_REPORT)  # power_kind
    fold_raw = {**raw, "split": {**(raw.get("split") or {}), "require_stratified": False}}
    (root / "params.yaml").write_text(yaml.safe_dump(fold_raw, sort_keys=False))
    write_fold_split(root, fold_table(windows, folds, fold, params))
    return root


def _write_report(out_dir: Path, runs: pl.DataFrame, k: int, setup: str, folds: dict) -> None:
    s = summary(runs)
    with output_dir(out_dir, "crossval") as out:
        runs.write_csv(out / "runs.csv", float_precision=6)
        s.write_csv(out / "summary.csv", float_precision=6)
        write_text(summary_markdown(s, runs, k, setup), out / "summary.md")
        write_json(folds, out / "folds.json")


def write_fold_split(root: Path, table: pl.DataFrame) -> None:
    """The fold's table as the per-recording `split` stages write theirs: one file per
    recording (row_start counted within it) and its stats, each recording one block."""
    for (rec,), part in table.group_by(["recording"], maintain_order=True):
        local = part.with_columns(pl.col("row_start") - pl.col("row_start").min()).select(
            SPLIT_COLUMNS
        )
        out = root / paths.per_recording(paths.SPLIT_FILE, rec)
        write_parquet(local, out)
        val = bool((local["split"] == "val").any())
        summary = {
            "block_s": None,
            "blocks": 1,
            "val_blocks": int(val),
            "windows_per_block": local.height,
            "stratified": False,
            "tried_block_s": [],
        }
        write_json(
            {"summary": summary, "file": file_entry(out)},
            root / paths.per_recording(paths.SPLIT_STATS_FILE, rec),
        )


def _args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument(
        "--sites",
        action="store_true",
        help="leave whole sites (airfields) out: the training campaign and those of "
        "generalise.sites pooled, one fold per site (no --folds / --groups)",
    )
    ap.add_argument("--folds", type=int, default=None, help="k (default 4)")
    ap.add_argument(
        "--set", action="append", metavar="KEY=VALUE", help="override a param (repeatable)"
    )
    ap.add_argument("--groups", type=Path, default=None, help="YAML: group -> [recordings]")
    ap.add_argument(
        "--allow-missing-classes",
        action="store_true",
        help="train folds whose training flights lack a class of the campaign",
    )
    ap.add_argument("--work", default=paths.CROSSVAL_WORK, help="folds' roots (under --out-root)")
    ap.add_argument("--out", default=paths.CROSSVAL_DIR, help="report folder (under --out-root)")


def main(argv: list[str] | None = None) -> None:
    stage_main("pipeline.tools.crossval", __doc__, run, argv, add_arguments=_args)


if __name__ == "__main__":
    main()
