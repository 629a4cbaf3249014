"""The architecture sweep (the paper's Fig. 8): box plots over seeds per PointNet variant.

Run the sweep, then this report:

    dvc exp run --queue -S 'train.model=pointnet,one_tnet,one_tnet_half,no_tnet' \
        -S 'train.seed=range(0,5)'
    dvc queue start -j 1
    python -m pipeline.tools.sweep_report            # reads `dvc exp show --json`

The baselines over seeds are experiments named `baselines-s<seed>` that set both
baselines' seeds (`-S baselines.random_forest.seed=1 -S baselines.xgboost.seed=1`); they
are grouped as `random_forest` and `xgboost` beside the variants.

Writes reports/studies/sweep/: runs.csv (one row per experiment), summary.csv and summary.md
(per variant: runs, seeds, mean/std/min/max of accuracy, macro precision/recall/F1, mIoU)
and boxplot.png. Headline metrics (all_returns protocol) come from reports/metrics.json.
Experiments without metrics (queued, running, failed) are counted, not plotted.

Without DVC experiments (the same trainings and headline on one workspace's windows, in
this process; results written, and resumed, after every run):

    python -m pipeline.tools.sweep_report --direct --root . --seeds 0,1,2 \
        --json logs/sweep_direct.json --note "paper profile, 3 seeds"
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from pipeline.core.base import paths
from pipeline.core.base.cli import add_debug, debug_enabled, parser, run_guarded
from pipeline.core.base.params import train_preset_value
from pipeline.core.base.registry import BASELINES, POINTNET_VARIANTS
from pipeline.core.evaluation.sweep import (  # noqa: F401 - the report's API, re-exported
    BOX_METRICS,
    DIRECT_SOURCE,
    METRICS,
    METRICS_FILE,
    collect_runs,
    exp_show_json,
    is_direct,
    plot_boxes,
    report_ready,
    summarise,
    summary_markdown,
    write_report,
)


def main(argv: list[str] | None = None) -> int:
    ap = parser("pipeline.tools.sweep_report", __doc__)
    ap.add_argument(
        "--json", type=Path, help="read this `dvc exp show --json` output instead of running dvc"
    )
    ap.add_argument(
        "-A",
        "--all-commits",
        action="store_true",
        help="experiments of all commits (dvc exp show -A)",
    )
    ap.add_argument(
        "--include-baseline",
        action="store_true",
        help="count the baseline commits' own metrics as runs too",
    )
    ap.add_argument("--model", default="pointnet", help="model key in reports/metrics.json")
    ap.add_argument("--out", type=Path, default=Path(paths.SWEEP_DIR))
    ap.add_argument("--note", default="", help="a sentence under the title (the setting)")
    d = ap.add_argument_group("direct", "train and score here instead of reading DVC experiments")
    d.add_argument("--direct", action="store_true", help="run the sweep here, then report")
    d.add_argument("--root", type=Path, default=Path("."), help="holds processed/windows")
    d.add_argument("--params", type=Path, default=Path("params.yaml"))
    d.add_argument("--models", default=",".join(POINTNET_VARIANTS), help="train.model values")
    d.add_argument("--seeds", default="0,1,2", help="train.seed (and baseline seed) values")
    d.add_argument("--no-baselines", action="store_true", help="PointNet variants only")
    d.add_argument("-S", dest="sets", action="append", default=[], help="extra train.* override")
    d.add_argument(
        "--unseen",
        action="store_true",
        help="also score each model on the unseen campaigns (generalise.seeds, labelled under "
        "--root by dvc repro generalise_merge_labels)",
    )
    add_debug(ap)
    args = ap.parse_args(argv)
    return run_guarded("sweep_report", lambda: _report(args), debug_enabled(args))


BASELINE_RUN = re.compile(r"^baselines-s(?P<seed>\d+)$")


def baseline_run_name(seed: int) -> str:
    return f"baselines-s{seed}"


def direct_runs(models: list[str], seeds: list[int], baselines: bool, extra: list[str]) -> list:
    """The variant x seed runs (and one baselines run per seed) of `--direct`."""
    from pipeline.core.evaluation.sweep import DirectRun, parse_sets

    sets = parse_sets(extra)
    unknown = [m for m in models if m not in POINTNET_VARIANTS]
    if unknown:
        raise ValueError(f"--models: unknown {unknown}; expected some of {POINTNET_VARIANTS}")
    runs = [
        DirectRun(f"sweep-{m}-s{seed}", {**sets, "train.model": m, "train.seed": seed})
        for m in models
        for seed in seeds
    ]
    if baselines:
        runs += [
            DirectRun(
                baseline_run_name(seed),
                {f"baselines.{b}.seed": seed for b in BASELINES},
                trains="baselines",
            )
            for seed in seeds
        ]
    return runs


def collect_with_baselines(data: list, model: str, include_baseline: bool):
    """The variants' runs, then each point-wise baseline's runs (`baselines-s<seed>`
    experiments) as a group of its own."""
    import polars as pl

    def variant(name, params):
        if BASELINE_RUN.match(name or ""):
            return None  # its PointNet metrics are the commit's, not a run of its own
        return train_preset_value(params.get("train") or {}, "model")

    runs, counts = collect_runs(data, model, include_baseline=include_baseline, group_of=variant)
    counts.pop("other_experiments", None)
    if model != "pointnet":
        return runs, counts
    counts["baseline_runs"] = {}
    for b in BASELINES:
        b_runs, _ = collect_runs(
            data,
            b,
            group_of=lambda name, params, b=b: b if BASELINE_RUN.match(name or "") else None,
            order=[b],
            seed_of=lambda params, b=b: ((params.get("baselines") or {}).get(b) or {}).get("seed"),
        )
        b_runs = b_runs.with_columns(pl.lit(b).alias("variant"))
        counts["baseline_runs"][b] = b_runs.height
        runs = pl.concat([runs, b_runs])
    counts["runs"] = runs.height
    return runs, counts


def _report(args) -> int:
    if args.direct:
        from pipeline.core.evaluation.sweep import run_direct

        models = [m for m in args.models.split(",") if m]
        seeds = [int(x) for x in args.seeds.split(",") if x]
        if args.json is None:
            raise ValueError("--direct needs --json FILE (the results, resumed from there)")
        runs = direct_runs(models, seeds, not args.no_baselines, args.sets)
        run_direct(args.root, args.params, runs, args.json, unseen=args.unseen)
    data = json.loads(args.json.read_text()) if args.json else exp_show_json(args.all_commits)
    runs, counts = collect_with_baselines(data, args.model, args.include_baseline)
    if not report_ready(
        data,
        runs,
        counts,
        "experiments",
        "run the sweep first (README.md, 'Experiments and sweeps')",
    ):
        return 1
    markdown = None
    if args.note:
        markdown = lambda summary, c: summary_markdown(summary, c, note=args.note)  # noqa: E731
    title = None
    if any((counts.get("baseline_runs") or {}).values()):
        title = "PointNet variants and the point-wise baselines over seeds (all_returns protocol)"
    write_report(runs, counts, args.out, markdown=markdown, plot_title=title)
    print((args.out / "summary.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
