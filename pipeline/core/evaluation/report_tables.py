"""The evaluation's tables: per-class metrics, confusion matrices, model comparison, report.md.

Markdown for people, CSV-ready frames for machines; class names and display names from
core.base.schema, model display names from core.base.registry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base import metrics as M
from pipeline.core.base.params import EvaluateParams
from pipeline.core.base.registry import BASELINE_KIND, MODEL_DISPLAY
from pipeline.core.base.schema import CLASS_DISPLAY, CLASS_NAMES, NUM_CLASSES
from pipeline.core.dataset.samples import PROTOCOLS
from pipeline.core.evaluation.evaluate import ModelResult, Results, mini_reach_m

PROTOCOL_TEXT = {
    "all_returns": "every validation return scored once (the val_all split)",
    "sampled": "the packed points of each window, as the paper (the val split; repeats count)",
}


def per_class_frame(m: M.ClassMetrics, protocol: str) -> pl.DataFrame:
    """The paper's per-class table (+ IoU, support) with its Combined row."""
    rows = {
        "protocol": [protocol] * (NUM_CLASSES + 1),
        "class": list(CLASS_NAMES) + ["combined"],
        "support": [int(v) for v in m.support] + [m.total],
        "precision": list(m.precision) + [m.macro_precision],
        "recall": list(m.recall) + [m.macro_recall],
        "f1": list(m.f1) + [m.macro_f1],
        "accuracy": list(m.accuracy) + [m.overall_accuracy],
        "iou": list(m.iou) + [m.miou],
    }
    df = pl.DataFrame(rows, schema_overrides={"support": pl.Int64})
    return df.with_columns(
        pl.col(c).cast(pl.Float64).fill_nan(None).round(6)
        for c in ("precision", "recall", "f1", "accuracy", "iou")
    )


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "n/a"
    return f"{v:.2f}"


def per_class_markdown_table(df: pl.DataFrame) -> str:
    lines = [
        "| Class | Precision | Recall | F1-Score | Accuracy | IoU | Returns |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in df.iter_rows(named=True):
        label = "**Combined**" if r["class"] == "combined" else CLASS_DISPLAY[r["class"]]
        if r["class"] != "combined" and r["support"] == 0:
            lines.append(f"| {label} | " + "not present | " * 5 + "0 |")
            continue
        lines.append(
            f"| {label} | {_fmt(r['precision'])} | {_fmt(r['recall'])} | {_fmt(r['f1'])} | "
            f"{_fmt(r['accuracy'])} | {_fmt(r['iou'])} | {r['support']} |"
        )
    return "\n".join(lines)


def confusion_markdown(cm: np.ndarray) -> str:
    head = "| true \\ predicted | " + " | ".join(CLASS_DISPLAY[c] for c in CLASS_NAMES) + " |"
    lines = [head, "|---|" + "---:|" * NUM_CLASSES]
    for i, c in enumerate(CLASS_NAMES):
        lines.append(f"| {CLASS_DISPLAY[c]} | " + " | ".join(str(int(v)) for v in cm[i]) + " |")
    return "\n".join(lines)


def display_title(name: str, kind: str | None) -> str:
    """A model's display name, with its kind where the name does not say it (a PointNet
    variant under another name; a baseline's display name says its kind already)."""
    base = MODEL_DISPLAY.get(name, name)
    if not kind or kind in (name, "baseline", BASELINE_KIND.get(name)):
        return base
    return f"{base} ({kind})"


def model_title(r: ModelResult) -> str:
    return display_title(r.name, r.kind)


def per_class_markdown(r: ModelResult) -> str:
    parts = [f"# {model_title(r)}: per-class performance", ""]
    for proto in PROTOCOLS:
        if proto not in r.protocols:
            continue
        s = r.protocols[proto]
        tag = " (headline)" if proto == "all_returns" else ""
        parts += [
            f"## Protocol `{proto}`{tag}",
            "",
            f"{PROTOCOL_TEXT[proto]}; {s.metrics.total} returns scored. Per-class accuracy is "
            "recall, as in the paper; the Combined row holds overall accuracy and the macro means "
            "of precision, recall, F1 and IoU (mIoU).",
            "",
            per_class_markdown_table(per_class_frame(s.metrics, proto)),
            "",
            "Confusion matrix (returns):",
            "",
            confusion_markdown(s.cm),
            "",
        ]
    return "\n".join(parts)


def comparison_frame(results: Results) -> pl.DataFrame:
    rows = []
    for name, r in results.models.items():
        for proto in PROTOCOLS:
            if proto not in r.protocols:
                continue
            m = r.protocols[proto].metrics
            rows.append(
                {
                    "model": name,
                    "kind": r.kind,
                    "protocol": proto,
                    "returns": m.total,
                    "accuracy": m.overall_accuracy,
                    "macro_precision": m.macro_precision,
                    "macro_recall": m.macro_recall,
                    "macro_f1": m.macro_f1,
                    "miou": m.miou,
                }
            )
    df = pl.DataFrame(rows)
    return df.with_columns(
        pl.col(c).cast(pl.Float64).fill_nan(None).round(6)
        for c in ("accuracy", "macro_precision", "macro_recall", "macro_f1", "miou")
    )


def comparison_markdown(df: pl.DataFrame, protocol: str) -> str:
    lines = [
        "| Model | Accuracy | Precision (macro) | Recall (macro) | F1 (macro) | mIoU | Returns |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for r in df.filter(pl.col("protocol") == protocol).iter_rows(named=True):
        title = display_title(r["model"], r["kind"])
        lines.append(
            f"| {title} | {_fmt(r['accuracy'])} | {_fmt(r['macro_precision'])} | "
            f"{_fmt(r['macro_recall'])} | {_fmt(r['macro_f1'])} | {_fmt(r['miou'])} | "
            f"{r['returns']} |"
        )
    return "\n".join(lines)


def report_markdown(
    results: Results,
    comparison: pl.DataFrame,
    p: EvaluateParams,
    labels_dir: Path,
    figures: list[str],
    generalisation: dict | None = None,
    campaign: str | None = None,
) -> str:
    where = f"`{campaign}`" if campaign else "the training campaign"
    val = f"Data: the validation split of {where}"
    parts = _protocols_section(results, where)
    parts += _comparison_section(comparison, figures, val)
    parts += generalisation_markdown(results, generalisation)
    parts += _per_class_section(results, figures, val)
    parts += _mini_reach_section(results, p, figures, val)
    parts += _bev_section(results, figures)
    parts += _dataset_section(labels_dir, where)
    parts += _more_section()
    return "\n".join(parts)


def _protocols_section(results: Results, where: str) -> list[str]:
    """report.md's opening: what the numbers are on, and each protocol's counts."""
    parts = [
        "# Results",
        "",
        f"Start here. Every number below is on the validation split of {where}, which `split` "
        "keeps apart from training in whole time blocks, before any oversampling, except the "
        "section on unseen flights (other campaigns, named there).",
        "",
        "## Protocols",
        "",
    ]
    for proto in PROTOCOLS:
        c = results.counts["protocols"].get(proto)
        if c:
            parts.append(
                f"- `{proto}`{' (headline)' if proto == 'all_returns' else ''}: "
                f"{PROTOCOL_TEXT[proto]}: {c['windows']} windows in {c['samples']} "
                f"samples of {c['slots'] // max(c['samples'], 1)} points, "
                f"{c['scored']} returns scored."
            )
    return parts


def _comparison_section(comparison: pl.DataFrame, figures: list[str], val: str) -> list[str]:
    """report.md's model comparison (the paper's Fig. 6), both protocols."""
    parts = [
        "",
        "## Model comparison (the paper's Fig. 6)",
        "",
        f"{val}: every return once (`all_returns`), then the sampled windows (`sampled`).",
        "",
        comparison_markdown(comparison, "all_returns"),
        "",
        "Protocol `sampled`:",
        "",
        comparison_markdown(comparison, "sampled"),
        "",
        "Table: [comparison.csv](comparison.csv) (both protocols).",
        "",
    ]
    if "figures/model_comparison.png" in figures:
        parts += ["![model comparison](figures/model_comparison.png)", ""]
    return parts


def _per_class_section(results: Results, figures: list[str], val: str) -> list[str]:
    """report.md's per-class tables, one per model, protocol `all_returns`."""
    parts = ["## Per-class performance", "", f"{val}, protocol `all_returns`.", ""]
    for name, r in results.models.items():
        parts += [
            f"### {model_title(r)}",
            "",
            per_class_markdown_table(
                per_class_frame(r.protocols["all_returns"].metrics, "all_returns")
            ),
            "",
            f"Both protocols and the confusion counts: [{name}/per_class.md]"
            f"({name}/per_class.md), [csv]({name}/per_class.csv); recall by range: "
            f"[{name}/range_recall.csv]({name}/range_recall.csv).",
            "",
        ]
        fig = f"figures/confusion_{name}.png"
        if fig in figures:
            parts += [f"![{name} confusion]({fig})", ""]
    return parts


def _mini_reach_section(
    results: Results, p: EvaluateParams, figures: list[str], val: str
) -> list[str]:
    """report.md's section on how far out each model still recalls the Mini."""
    parts = ["## Where does the model stop seeing the Mini?", "", f"{val}.", ""]
    data_reach = None
    for name, r in results.models.items():
        reach = mini_reach_m(r.range_table, p.range_min_support)
        msg = (
            f"recalls at least half of the Mini's returns out to {reach:g} m"
            if reach is not None
            else f"never recalls half of the Mini's returns in a range bin with >= "
            f"{p.range_min_support} Mini returns"
        )
        parts.append(f"- {model_title(r)} {msg} ([figure](figures/range_recall_{name}.png)).")
        mini = r.range_table.filter(
            (pl.col("class") == "mini") & (pl.col("support") >= p.range_min_support)
        )
        data_reach = float(mini["range_hi_m"].max()) if mini.height else None
    parts += [
        "",
        f"Bins hold at least {p.range_min_support} Mini returns out to "
        f"{data_reach:g} m in the validation data; a model that reaches that far is limited "
        "by the data, not by what it can see."
        if data_reach is not None
        else "",
        "",
    ]
    if "figures/range_recall_pointnet.png" in figures:
        parts += ["![recall by range](figures/range_recall_pointnet.png)", ""]
    return parts


def _bev_section(results: Results, figures: list[str]) -> list[str]:
    """report.md's bird's-eye views (the paper's Fig. 10), where a recording was drawn."""
    parts = []
    if results.bev_recording is not None:
        parts += ["## Bird's-eye view (the paper's Fig. 10)", ""]
        for fig in figures:
            if fig.startswith("figures/bev_"):
                parts += [f"![bird's-eye view]({fig})", ""]
    return parts


def _dataset_section(labels_dir: Path, where: str) -> list[str]:
    """report.md's dataset and label-quality pages (reports/labels/), included."""
    parts = [
        "## Dataset and labels",
        "",
        f"Data: every labelled return of {where} (training and validation).",
        "",
    ]
    for fname, title in (("dataset.md", "Dataset"), ("quality.md", "Label quality")):
        f = labels_dir / fname
        if f.is_file():
            body = f.read_text().strip()
            # Demote the included page's headings under this section.
            body = "\n".join(("##" + ln) if ln.startswith("#") else ln for ln in body.splitlines())
            parts += [f"### {title} ([labels/{fname}](labels/{fname}))", "", body, ""]
        else:
            parts += [f"- {title}: labels/{fname} not present.", ""]
    return parts


def _more_section() -> list[str]:
    """report.md's links to the other reports."""
    return [
        "## More",
        "",
        "- Sensor characterisation: [characterisation/README.md](characterisation/README.md)",
        "- Stage reports: [data/](data/) (ingest, sync, split, oversample, evaluate counts)",
        "- Studies, not run by `dvc repro` (the architecture sweep of the paper's Fig. 8 and the "
        "baselines over seeds, the ablation of inputs and training options, leave-flights-out "
        "cross-validation): [studies/README.md](studies/README.md), written by "
        "`radar-hazard sweep-report`, `radar-hazard ablation` and `radar-hazard crossval`",
        "- Confusion plots for `dvc plots show` / `dvc plots diff main`: [plots/](plots/)",
        "",
    ]


def generalisation_markdown(results: Results, generalisation: dict | None) -> list[str]:
    """report.md's section on unseen flights: validation beside the pooled unseen numbers."""
    parts = ["## Unseen flights (protocol `generalisation`)", ""]
    if generalisation == {}:
        return parts + [
            "Not run: `generalise.seeds` and `generalise.campaigns` are empty (see "
            "[generalisation/report.md](generalisation/report.md)); name your own unseen "
            "campaigns in `generalise.campaigns` to score the models on them.",
            "",
        ]
    if not generalisation:
        return parts + [
            "Not run here (no generalisation/metrics.json): `dvc repro generalise` scores the "
            "models on campaigns simulated with other seeds.",
            "",
        ]
    first = next(iter(generalisation.values()))
    seeds, own = first["seeds"], first.get("campaigns", [])
    what = []
    if seeds:
        what.append(f"campaigns simulated with seeds {seeds} (new tracks, new clutter)")
    if own:
        what.append(f"your unseen campaigns {own}, scored against their own labels")
    parts += [
        f"The same models, not retrained, on every return of {' and '.join(what)}, pooled. "
        "Per campaign, per class and the confusion matrices: "
        "[generalisation/report.md](generalisation/report.md).",
        "",
        "Data: validation columns as above; unseen columns: the unseen campaigns "
        f"{[f'seed{s}' for s in seeds] + list(own)}, not the training campaign.",
        "",
        "| Model | Accuracy (validation) | Accuracy (unseen) | F1 macro (validation) | "
        "F1 macro (unseen) | mIoU (unseen) | Returns (unseen) |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for name, r in results.models.items():
        g = generalisation.get(name)
        if g is None:
            continue
        m = r.protocols["all_returns"].metrics
        parts.append(
            f"| {model_title(r)} | {_fmt(m.overall_accuracy)} | {_fmt(g['accuracy'])} | "
            f"{_fmt(m.macro_f1)} | {_fmt(g['macro_f1'])} | {_fmt(g['miou'])} | "
            f"{g['returns']} |"
        )
    return parts + [""]


def tracks_markdown_link(tracks: dict | None) -> str:
    """report.md's section on stage track: the headline per class and a link."""
    if not tracks:
        return ""
    lines = [
        "",
        "## Tracked hazards",
        "",
        f"Stage `track` ({tracks.get('model')}): [tracks/tracks.md](tracks/tracks.md); "
        f"false confirmed tracks per hour: {_fmt(tracks.get('false_tracks_per_hour'))}.",
        "",
        "| class | recall | precision | MOTA | MOTP (m) | IDF1 | ID switches "
        "| first confirmed (m) | CPA error (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c, v in tracks["per_class"].items():
        keys = ("recall", "precision", "mota", "motp", "idf1", "id_switches",
                "first_confirmed_range_m", "cpa_error_m")  # fmt: skip
        lines.append("| " + " | ".join([c, *(_fmt(v.get(k)) for k in keys)]) + " |")
    return "\n".join(lines) + "\n"


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) < 100 else f"{v:.0f}"
    return str(v)


def unseen_site_markdown(results: Results, unseen_site: dict | None) -> str:
    """report.md's section on the other airfields (protocol `unseen_site`): validation beside
    the pooled numbers at sites the models never saw, per class."""
    if not unseen_site:
        return ""
    sites = next(iter(unseen_site.values()))["sites"]
    lines = [
        "",
        "## Other airfields (protocol `unseen_site`)",
        "",
        f"The same models, not retrained, on every return of campaigns simulated at the "
        f"airfields {sites} (simulate.site: another terrain, runway, buildings, vegetation "
        "and host spots, new flights), pooled. Per campaign and the confusion matrices: "
        "[generalisation/report.md](generalisation/report.md).",
        "",
        f"Data: validation columns: the training airfield's validation returns; site columns: "
        f"the campaigns {[f'site{s}' for s in sites]}, not the training campaign.",
        "",
        "| Model | Accuracy (validation) | Accuracy (sites) | F1 macro (validation) | "
        "F1 macro (sites) | "
        + " | ".join(f"F1 {c} (sites)" for c in CLASS_NAMES)
        + " | Returns (sites) |",
        "|---|---:|---:|---:|---:|" + "---:|" * len(CLASS_NAMES) + "---:|",
    ]
    for name, r in results.models.items():
        g = unseen_site.get(name)
        if g is None:
            continue
        m = r.protocols["all_returns"].metrics
        f1 = [g["per_class"][c]["f1"] for c in CLASS_NAMES]
        lines.append(
            f"| {model_title(r)} | {_fmt(m.overall_accuracy)} | {_fmt(g['accuracy'])} | "
            f"{_fmt(m.macro_f1)} | {_fmt(g['macro_f1'])} | "
            + " | ".join(_fmt(v) for v in f1)
            + f" | {g['returns']} |"
        )
    return "\n".join(lines) + "\n"
