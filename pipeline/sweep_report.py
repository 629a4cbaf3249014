"""The architecture sweep (the paper's Fig. 8): box plots over seeds per PointNet variant.

Run the sweep, then this report:

    dvc exp run --queue -S 'train.model=pointnet,one_tnet,one_tnet_half,no_tnet' \
        -S 'train.seed=range(0,5)'
    dvc queue start -j 1
    python -m pipeline.sweep_report            # reads `dvc exp show --json`

Writes reports/sweep/: runs.csv (one row per experiment), summary.csv and summary.md
(per variant: runs, seeds, mean/std/min/max of accuracy, macro precision/recall/F1, mIoU)
and boxplot.png. Headline metrics (all_returns protocol) come from reports/metrics.json.
Experiments without metrics (queued, running, failed) are counted, not plotted.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from pipeline.core import paths
from pipeline.core.cli import add_debug, debug_enabled, parser, run_guarded
from pipeline.core.sweep import (  # noqa: F401 - the report's API, re-exported
    BOX_METRICS,
    METRICS,
    METRICS_FILE,
    collect_runs,
    exp_show_json,
    plot_boxes,
    summarise,
    summary_markdown,
    write_report,
)


def main(argv: list[str] | None = None) -> int:
    ap = parser("sweep_report", __doc__)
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
    add_debug(ap)
    args = ap.parse_args(argv)
    return run_guarded("sweep_report", lambda: _report(args), debug_enabled(args))


def _report(args) -> int:
    data = json.loads(args.json.read_text()) if args.json else exp_show_json(args.all_commits)
    runs, counts = collect_runs(data, args.model, include_baseline=args.include_baseline)
    if runs.height == 0:
        print(
            f"no finished experiments with {METRICS_FILE} metrics "
            f"(seen {counts['experiments']}: {counts['states']}); run the sweep first "
            "(see README, 'Sweeps')",
            file=sys.stderr,
        )
        return 1
    write_report(runs, counts, args.out)
    print((args.out / "summary.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
