"""Stage `evaluate`: score every trained model on the validation windows and write the reports.

Two protocols, both reported and named everywhere:
- `all_returns` (headline): processed/windows/val_all, every validation return scored once
  (the `valid` mask, or the first occurrence of each point_index when there is none);
- `sampled`: processed/windows/val, the 256 packed points per window exactly as the paper
  scores them (Algorithm 1 cycles returns, so a return may count more than once).

Outputs: reports/metrics.json, reports/<model>/per_class.{md,csv} (+ range_recall.csv),
reports/comparison.{md,csv}, reports/figures/*.png, reports/plots/confusion_<model>.csv
(actual,predicted per scored return, for DVC's confusion templates), reports/report.md and
reports/data/evaluate.json (counts: windows, scored returns, duplicates, ...).
"""

from __future__ import annotations

from contextlib import ExitStack
from pathlib import Path

import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.files import check_complete, output_dir, write_json, write_text
from pipeline.core.base.params import EvaluateParams
from pipeline.core.base.registry import EVALUATED_MODELS
from pipeline.core.dataset.features import load_extra_meta
from pipeline.core.dataset.points import read_labeled_points
from pipeline.core.dataset.samples import PROTOCOLS, load_window_meta, load_windows
from pipeline.core.evaluation.evaluate import (
    Results,
    confusion_plot_frame,
    evaluate,
    generalisation_blocks,
    headline_json,
    metrics_json,
    mini_reach_m,
    point_table,
    tracks_block,
)
from pipeline.core.evaluation.report_tables import (
    comparison_frame,
    comparison_markdown,
    per_class_frame,
    per_class_markdown,
    report_markdown,
    tracks_markdown_link,
    unseen_site_markdown,
)
from pipeline.core.figures.evaluate import (
    plot_bev,
    plot_comparison,
    plot_confusion,
    plot_range_recall,
)
from pipeline.core.learning.model_io import LazyModels

PROTOCOL_FILES = {"all_returns": paths.WINDOWS_VAL_ALL, "sampled": paths.WINDOWS_VAL}


def write_outputs(
    results: Results,
    p: EvaluateParams,
    root: Path,
    generalisation: dict | None = None,
    tracks: dict | None = None,
    campaign: str | None = None,
    unseen_site: dict | None = None,
) -> None:
    """Every report folder is written beside its final name and renamed into place at the end
    (core.base.files.output_dir); figures/ and plots/ carry no manifest (DVC renders them as
    plots)."""
    with ExitStack() as stack:
        figures_dir = stack.enter_context(output_dir(root / "figures", "evaluate", manifest=False))
        plots_dir = stack.enter_context(output_dir(root / "plots", "evaluate", manifest=False))
        dirs = {n: stack.enter_context(output_dir(root / n, "evaluate")) for n in results.models}
        _write_outputs(
            results,
            p,
            root,
            figures_dir,
            plots_dir,
            dirs,
            generalisation,
            tracks,
            campaign,
            unseen_site,
        )


def _write_outputs(
    results: Results,
    p: EvaluateParams,
    root: Path,
    figures_dir: Path,
    plots_dir: Path,
    dirs: dict[str, Path],
    generalisation: dict | None = None,
    tracks: dict | None = None,
    campaign: str | None = None,
    unseen_site: dict | None = None,
) -> None:
    figures: list[str] = []
    comparison = comparison_frame(results)
    for name, r in results.models.items():
        d = dirs[name]
        pcf = pl.concat(
            [per_class_frame(r.protocols[pr].metrics, pr) for pr in PROTOCOLS if pr in r.protocols]
        )
        pcf.write_csv(d / "per_class.csv", float_precision=6)
        write_text(per_class_markdown(r) + "\n", d / "per_class.md")
        r.range_table.write_csv(d / "range_recall.csv", float_precision=6)
        confusion_plot_frame(r.protocols["all_returns"], p.confusion_plot_max_rows).write_csv(
            plots_dir / f"confusion_{name}.csv"
        )
        plot_confusion(r, figures_dir / f"confusion_{name}.png")
        plot_range_recall(r, p.range_min_support, figures_dir / f"range_recall_{name}.png")
        figures += [f"figures/confusion_{name}.png", f"figures/range_recall_{name}.png"]
        if results.bev_points is not None:
            plot_bev(results, name, figures_dir / f"bev_{name}.png")
            figures.append(f"figures/bev_{name}.png")
    plot_comparison(comparison, figures_dir / "model_comparison.png")
    figures.append("figures/model_comparison.png")
    comparison.write_csv(root / "comparison.csv", float_precision=6)
    write_text(
        "# Model comparison\n\n## Protocol `all_returns` (headline)\n\n"
        + comparison_markdown(comparison, "all_returns")
        + "\n\n## Protocol `sampled`\n\n"
        + comparison_markdown(comparison, "sampled")
        + "\n",
        root / "comparison.md",
    )
    full = metrics_json(results, generalisation, unseen_site)
    # the headline is per model: taken before the tracks' block joins the models' ones
    write_json(headline_json(full), root / Path(paths.HEADLINE_METRICS).name)
    if tracks is not None:  # stage track: reports/tracks/metrics.json
        full["tracks"] = tracks
    write_json(full, root / "metrics.json")
    counts = dict(results.counts)
    counts["mini_reach_m"] = {
        n: mini_reach_m(r.range_table, p.range_min_support) for n, r in results.models.items()
    }
    write_json(counts, root / "data" / "evaluate.json")
    write_text(
        report_markdown(
            results, comparison, p, root / "labels", sorted(figures), generalisation, campaign
        )
        + unseen_site_markdown(results, unseen_site)
        + tracks_markdown_link(tracks),
        root / "report.md",
    )


def run(ctx: StageContext) -> None:
    p = ctx.params.evaluate
    check_complete(ctx.path(paths.WINDOWS_DIR), "window")
    windows = {proto: load_windows(ctx.path(PROTOCOL_FILES[proto]), proto) for proto in PROTOCOLS}
    meta = load_window_meta(ctx.path(paths.WINDOWS_META))
    model_dirs = {n: ctx.path(paths.model_dir(n)) for n in EVALUATED_MODELS}
    missing = [n for n, d in model_dirs.items() if not d.is_dir()]
    if missing:
        raise FileNotFoundError(
            f"{ctx.path(paths.MODELS_DIR)}: missing {missing} (run train / train_baselines first)"
        )
    # the message names train / train_baselines
    hashes = {n: check_complete(d)["content_sha256"] for n, d in model_dirs.items()}
    # protocol `generalisation` (stage generalise: unseen campaigns), when it has run
    generalisation = generalisation_blocks(ctx.path(paths.GENERALISATION_METRICS), hashes)
    # protocol `unseen_site` (the same stage: other airfields)
    unseen_site = generalisation_blocks(
        ctx.path(paths.GENERALISATION_METRICS), hashes, pool="unseen_site"
    )
    models = LazyModels(model_dirs)  # loaded one at a time as they are scored
    # The same reader as the window stage: its row order defines point_index. Only what
    # scoring needs is kept (point_table), the table itself is freed before any model loads.
    points = read_labeled_points(
        ctx.path(paths.LABELED_POINTS), ["label", "range_m", "e", "n", "u"]
    )
    table = point_table(points, windows, p.bev_recording)
    del points
    extra_meta = load_extra_meta(ctx.path(paths.WINDOWS_EXTRA_META))
    results = evaluate(models, windows, table, p, meta, extra_meta)
    tracks = tracks_block(ctx.path(paths.TRACKS_METRICS))
    write_outputs(
        results,
        p,
        ctx.path(paths.REPORTS),
        generalisation,
        tracks,
        ctx.params.data.campaign,
        unseen_site,
    )
    for name, r in results.models.items():
        m = r.protocols["all_returns"].metrics
        print(
            f"{name}: all_returns accuracy {m.overall_accuracy:.4f} macro F1 {m.macro_f1:.4f} "
            f"mIoU {m.miou:.4f} ({m.total} returns)"
        )


def main(argv: list[str] | None = None) -> None:
    stage_main("evaluate", __doc__, run, argv)


if __name__ == "__main__":
    main()
