"""Leave-flights-out cross-validation of the configuration in params.yaml (not a DVC stage).

k folds over recording groups (each recording whole in one fold, or the groups of a
`--groups` YAML file, `group: [recording, ...]`, e.g. one group per day or site); fold i
trains on the other folds and scores every return of its own recordings. Each fold runs the
unchanged stage modules (pack, window, train, train_pose_free, train_baselines, evaluate) as
subprocesses with
`--out-root processed/crossval/fold<i>` and the fold's params (params.yaml plus `--set`
overrides, `split.require_stratified: false`: whole flights cannot be stratified); the
fold's per-recording split tables replace the `split` stages (whole flights on each side, so
no guard is needed). Needs processed/labeled/points (`dvc repro merge_labels`).

    python -m pipeline.tools.crossval --folds 4                       # the chosen configuration
    python -m pipeline.tools.crossval --folds 2 --set train.max_epochs=1   # a quick look

Writes reports/studies/crossval/: runs.csv (one row per fold and model: headline and per-class F1),
summary.csv and summary.md (mean, sample standard deviation, min, max over folds),
folds.json (recording -> fold). Each fold trains a model: on the paper profile that is k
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
    read_groups,
    run_rows,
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


def run(ctx: StageContext) -> None:
    a = ctx.args
    raw = load_yaml(a.params) or {}
    for s in a.set or []:
        _set(raw, s)
    params = parse_params(raw, f"{a.params} with --set {a.set or []}")  # fails before training
    if params.window.length_ms != ctx.params.window.length_ms:
        # time_in_window of processed/extra_inputs was derived with params.yaml's windows
        raise CrossvalError(
            f"crossval: --set window.length_ms={params.window.length_ms} differs from "
            f"{a.params}'s {ctx.params.window.length_ms}, which processed/extra_inputs was "
            "derived with: set it in params.yaml and `dvc repro window` first"
        )
    labeled = ctx.path(paths.LABELED_POINTS)
    points = read_labeled_points(labeled, ["label"])
    windows = window_table(points, params.window.length_ms)
    recordings = sorted(windows["recording"].unique().to_list())
    groups = read_groups(a.groups, recordings) if a.groups else None
    folds = assign_folds(windows, a.folds, groups)
    missing = {f: c for f, c in missing_training_classes(windows, folds).items() if c}
    if missing and not a.allow_missing_classes:
        raise CrossvalError(
            "crossval: the training flights of some folds lack a class of the campaign "
            + "; ".join(
                f"fold {f} (validation {[r for r, k in folds.items() if k == f]}): {c}"
                for f, c in missing.items()
            )
            + ": use fewer folds or --groups, or --allow-missing-classes (with "
            "--set oversample.airplane_fraction=0 when airplane is the one missing)"
        )
    work = ctx.path(a.work)
    rows = []
    t_all = time.monotonic()
    for fold in range(a.folds):
        t0 = time.monotonic()
        root = reset_dir(work / f"fold{fold}")
        (root / paths.LABELED_POINTS).parent.mkdir(parents=True)
        os.symlink(labeled.resolve(), root / paths.LABELED_POINTS, target_is_directory=True)
        # the window stage also reads the extra inputs, stage extra_inputs' files and counts
        for folder in (paths.EXTRA_INPUTS, paths.EXTRA_INPUTS_STATS):
            (root / folder).parent.mkdir(parents=True, exist_ok=True)
            os.symlink(ctx.path(folder).resolve(), root / folder, target_is_directory=True)
        ingest_report = ctx.path(paths.INGEST_REPORT)
        (root / paths.INGEST_REPORT).parent.mkdir(parents=True)
        shutil.copyfile(ingest_report, root / paths.INGEST_REPORT)  # power_kind, for window
        pfile = root / "params.yaml"
        fold_raw = {**raw, "split": {**(raw.get("split") or {}), "require_stratified": False}}
        pfile.write_text(yaml.safe_dump(fold_raw, sort_keys=False))
        table = fold_split(windows, folds, fold).with_columns(
            pl.lit(0, pl.Int64).alias("block"),
            pl.lit(params.window.length_ms, pl.Float64).alias("window_length_ms"),
        )
        write_fold_split(root, table)
        rep = split_report(table, fold, folds)
        for stage in FOLD_STAGES:
            _run_stage(stage, root, pfile)
        write_json(rep, root / paths.SPLIT_REPORT)  # the fold's, over the window stage's
        metrics = json.loads((root / paths.METRICS).read_text())
        rows += run_rows(fold, rep["val"]["recordings"], metrics)
        print(
            f"crossval: fold {fold + 1}/{a.folds} (validation {rep['val']['recordings']}) "
            f"done in {time.monotonic() - t0:.0f} s: "
            + ", ".join(f"{r['model']} accuracy {r['accuracy']:.4f}" for r in rows[-3:]),
            flush=True,
        )
    runs = pl.DataFrame(rows)
    s = summary(runs)
    setup = f"params {a.params}" + (f" with {' '.join(a.set)}" if a.set else "")
    with output_dir(ctx.path(a.out), "crossval") as out:
        runs.write_csv(out / "runs.csv", float_precision=6)
        s.write_csv(out / "summary.csv", float_precision=6)
        write_text(summary_markdown(s, runs, a.folds, setup), out / "summary.md")
        write_json({"folds": folds, "groups": groups}, out / "folds.json")
    print(f"crossval: {a.folds} folds in {time.monotonic() - t_all:.0f} s -> {ctx.path(a.out)}")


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
    ap.add_argument("--folds", type=int, default=4, help="k (default 4)")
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
