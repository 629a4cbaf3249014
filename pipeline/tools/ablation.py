"""The input and training ablation: one DVC experiment per (row, seed).

    python -m pipeline.tools.ablation queue --seeds 0,1,2          # dvc exp run --queue, per row
    dvc queue start -j 1                                      # one at a time on 2 cores
    python -m pipeline.tools.ablation report                        # reports/studies/ablation/

Each row changes one thing against the params.yaml of the commit the experiments are based
on, params.yaml being the reference (the `paper` row pins the paper's five inputs:
params.yaml's default adds `revisits`, as the `revisits` row does; `height_revisits` is the
former default, with the height above the ground station as well). Experiments are named
``abl-<row>-s<seed>``; the report groups them by that name, so rows that share
train.model and train.seed are told apart. `--rows` picks rows, `-S key=value` adds an
override to every row (e.g. a smaller setting: ``-S simulate.duration_scale=0.2``).
`queue --dry-run` prints the commands. The report reuses pipeline.core.evaluation.sweep (runs.csv,
summary.csv, summary.md, counts.json, boxplot.png) under reports/studies/ablation/.

Without DVC experiments (a quick look on a machine under load):

    python -m pipeline.tools.ablation direct --root . --seeds 0 --json logs/ablation_direct.json
    python -m pipeline.tools.ablation report --json logs/ablation_direct.json

`direct` trains each row in this process on ROOT's processed/windows (the train stage's
core, pipeline.core.learning.train.fit, with params.yaml's `train` section plus the row's
overrides) and scores it as evaluate's headline protocol does (`all_returns`: every
validation return of val_all once, pipeline.core.evaluation.evaluate.score); it writes the
results in `dvc exp show --json`'s shape after every run
(pipeline.core.evaluation.sweep.run_direct),
so `report` reads both alike and a stopped `direct` run goes on where it was.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

from pipeline.core.base import paths
from pipeline.core.base.cli import add_debug, debug_enabled, parser, run_guarded
from pipeline.core.base.names import check_name

# row -> (overrides, what it tests)
ROWS: dict[str, tuple[dict[str, object], str]] = {
    # pins the paper's inputs (params.yaml's default, the reference, adds revisits)
    "paper": ({"train.features": "paper"}, "the paper's five inputs only"),
    "height": ({"train.features": "paper+height"}, "+ height above the ground station"),
    "ego_doppler": ({"train.features": "paper+ego_doppler"}, "+ ego-motion-compensated Doppler"),
    "range": ({"train.features": "paper+range"}, "+ range"),
    "time": ({"train.features": "paper+time"}, "+ frame time within the window"),
    "terrain": ({"train.features": "paper+terrain"}, "+ height above the terrain estimate"),
    "height_terrain": (
        {"train.features": "paper+height+terrain"},
        "+ height and height above the terrain estimate",
    ),
    "revisits": ({"train.features": "paper+revisits"}, "+ revisits, without the height"),
    "height_revisits": (
        {"train.features": "paper+height+revisits"},
        "+ height and revisits (returns near it in the 2 s before)",
    ),
    "all_features": ({"train.features": "all"}, "+ all six extra inputs"),
    "loss_inverse_sqrt": ({"train.class_weights": "inverse_sqrt"}, "class-balanced loss"),
    # params.yaml's default weights the loss (inverse_sqrt): this row is the paper's plain loss
    "loss_none": ({"train.class_weights": "none"}, "unweighted loss (the paper's)"),
    "sampling_inverse_sqrt": ({"train.sampling": "inverse_sqrt"}, "class-balanced sampling"),
    "aug_rotate": ({"train.aug_rotate_deg": 15.0}, "rotation about z, +-15 deg"),
    "aug_jitter": ({"train.aug_jitter_m": 0.1}, "xyz jitter, sigma 0.1 m"),
    "aug_dropout": ({"train.aug_dropout": 0.1}, "return dropout 10 %"),
    "lr_cosine": ({"train.lr_schedule": "cosine"}, "cosine learning-rate schedule"),
    # params.yaml's default is the cosine schedule: this row is the paper's constant rate
    "lr_constant": ({"train.lr_schedule": "constant"}, "constant learning rate (the paper's)"),
    "lr_onecycle": ({"train.lr_schedule": "onecycle"}, "one-cycle learning-rate schedule"),
    "long_early_stop": (
        {"train.max_epochs": 12, "train.patience": 3},
        "3x the epochs, early stopping (patience 3)",
    ),
}
PREFIX = "abl-"
NAME_RE = re.compile(r"^abl-(?P<row>[a-z0-9_]+)-s(?P<seed>\d+)$")


def experiment_name(row: str, seed: int) -> str:
    """`abl-<row>-s<seed>`, checked: `dvc exp run -n` makes it a git ref."""
    return check_name(f"{PREFIX}{row}-s{seed}", "experiment", f"--rows {row!r}, --seeds {seed}")


def row_of(name: str, params: dict | None = None) -> str | None:
    """The ablation row of an experiment name (None: not an ablation experiment)."""
    m = NAME_RE.match(name or "")
    return m.group("row") if m and m.group("row") in ROWS else None


def commands(rows: list[str], seeds: list[int], extra: list[str]) -> list[list[str]]:
    dvc = ["dvc"] if shutil.which("dvc") else [sys.executable, "-m", "dvc"]
    out = []
    for row in rows:
        overrides, _ = ROWS[row]
        for seed in seeds:
            sets = [f"{k}={v}" for k, v in overrides.items()] + [f"train.seed={seed}", *extra]
            cmd = [*dvc, "exp", "run", "--queue", "-n", experiment_name(row, seed)]
            for s in sets:
                cmd += ["-S", s]
            out.append(cmd)
    return out


def direct_runs(rows: list[str], seeds: list[int], extra: list[str]) -> list:
    """The (row, seed) runs of `direct` (pipeline.core.evaluation.sweep.DirectRun), `-S` values as
    YAML."""
    from pipeline.core.evaluation.sweep import DirectRun, parse_sets

    sets = parse_sets(extra)
    return [
        DirectRun(experiment_name(row, seed), {**ROWS[row][0], **sets, "train.seed": seed})
        for row in rows
        for seed in seeds
    ]


def markdown(note: str = ""):
    from pipeline.core.evaluation.sweep import summary_markdown

    def describe(row: str) -> str:
        overrides, what = ROWS.get(row, ({}, row))
        sets = ", ".join(f"`{k}={v}`" for k, v in overrides.items()) or "(params.yaml)"
        return f"`{row}`: {what}; {sets}"

    return lambda summary, counts: summary_markdown(
        summary,
        counts,
        title="Ablation: model inputs and training options",
        column="Row",
        describe=describe,
        note=note,
    )


def report(exp_show: list, out: Path, note: str = "") -> int:
    from pipeline.core.evaluation.sweep import collect_runs, report_ready, write_report

    runs, counts = collect_runs(exp_show, group_of=row_of, order=list(ROWS))
    if not report_ready(
        exp_show,
        runs,
        counts,
        "ablation experiments (abl-<row>-s<seed>)",
        "queue them first (python -m pipeline.tools.ablation queue; dvc queue start)",
    ):
        return 1
    write_report(
        runs,
        counts,
        out,
        markdown=markdown(note),
        plot_title="Ablation rows over seeds (all_returns protocol)",
        label="row",
    )
    print((out / "summary.md").read_text())
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = parser("pipeline.tools.ablation", __doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)
    q = sub.add_parser("queue", help="queue one experiment per (row, seed)")
    q.add_argument("--rows", default=",".join(ROWS), help="comma-separated rows (default all)")
    q.add_argument("--seeds", default="0,1,2", help="comma-separated train.seed values")
    q.add_argument("-S", dest="sets", action="append", default=[], help="extra override")
    q.add_argument("--dry-run", action="store_true", help="print the commands only")
    d = sub.add_parser("direct", help="train + score each row here, without DVC")
    d.add_argument("--root", type=Path, default=Path("."), help="holds processed/windows")
    d.add_argument(
        "--params", type=Path, default=Path("params.yaml"), help="the params each row changes"
    )
    d.add_argument("--rows", default=",".join(ROWS), help="comma-separated rows (default all)")
    d.add_argument("--seeds", default="0", help="comma-separated train.seed values (default 0)")
    d.add_argument("-S", dest="sets", action="append", default=[], help="extra train.* override")
    d.add_argument("--json", type=Path, required=True, help="write (and resume) the results here")
    d.add_argument(
        "--unseen",
        action="store_true",
        help="also score on the unseen campaigns (dvc repro generalise_merge_labels first)",
    )
    r = sub.add_parser("report", help="write reports/studies/ablation from `dvc exp show --json`")
    r.add_argument(
        "--json",
        type=Path,
        help="read this `dvc exp show --json` output (or a `direct` run's --json) instead",
    )
    r.add_argument("--out", type=Path, default=Path(paths.ABLATION_DIR), help="the report's folder")
    r.add_argument("--note", default="", help="a sentence under the title (the setting)")
    r.add_argument("-A", "--all-commits", action="store_true", help="experiments of every commit")
    add_debug(ap)
    args = ap.parse_args(argv)

    def go() -> int:
        import json

        if args.cmd in ("queue", "direct"):
            rows = [x for x in args.rows.split(",") if x]
            unknown = [x for x in rows if x not in ROWS]
            if unknown:
                raise ValueError(f"--rows: unknown rows {unknown}; expected some of {list(ROWS)}")
            seeds = [int(x) for x in args.seeds.split(",") if x]
        if args.cmd == "direct":
            from pipeline.core.evaluation.sweep import run_direct

            run_direct(
                args.root,
                args.params,
                direct_runs(rows, seeds, args.sets),
                args.json,
                unseen=args.unseen,
            )
            return 0
        if args.cmd == "queue":
            for cmd in commands(rows, seeds, args.sets):
                print(" ".join(cmd), flush=True)
                if not args.dry_run:
                    subprocess.run(cmd, check=True)
            return 0
        from pipeline.core.evaluation.sweep import exp_show_json

        data = json.loads(args.json.read_text()) if args.json else exp_show_json(args.all_commits)
        return report(data, args.out, args.note)

    return run_guarded("ablation", go, debug_enabled(args))


if __name__ == "__main__":
    sys.exit(main())
