"""Sweeps over DVC experiments: runs from `dvc exp show --json`, per-group summaries over
seeds, the box plot (the paper's Fig. 8). Used by pipeline.tools.sweep_report (the architecture
sweep, grouped by train.model) and pipeline.tools.ablation (grouped by row)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import polars as pl  # noqa: E402

from pipeline.core.base import paths  # noqa: E402
from pipeline.core.base.files import write_json, write_text  # noqa: E402
from pipeline.core.base.names import check_name  # noqa: E402
from pipeline.core.base.params import train_preset_value  # noqa: E402
from pipeline.core.base.registry import (  # noqa: E402
    BASELINES,
    MODEL_DISPLAY,
    POINTNET_VARIANTS,
    VARIANT_DISPLAY,
)
from pipeline.core.base.schema import CLASS_NAMES  # noqa: E402
from pipeline.core.base.yaml_safe import load_yaml, loads_yaml  # noqa: E402

METRICS = ("accuracy", "macro_precision", "macro_recall", "macro_f1", "miou")
BOX_METRICS = {
    "accuracy": "Accuracy",
    "macro_precision": "Precision",
    "macro_recall": "Recall",
    "macro_f1": "F1-Score",
}
METRICS_FILE = paths.METRICS
# Per run also: each class's F1 and the unseen-flight and unseen-site headlines
# (`<model>.generalisation`, `<model>.unseen_site`: the generalise stage's pooled blocks in a
# DVC experiment, the direct runner's `--unseen`); empty where a run has none.
CLASS_F1 = tuple(f"f1_{c}" for c in CLASS_NAMES)
UNSEEN = ("unseen_accuracy", "unseen_macro_f1", "site_accuracy", "site_macro_f1")
SUMMARY_METRICS = (*METRICS, *CLASS_F1, *UNSEEN)


def display(group: str) -> str:
    return VARIANT_DISPLAY.get(group, MODEL_DISPLAY.get(group, group))


def _get(d: dict, *keys):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


FINISHED_STATES = ("success", "baseline")


def _run_row(
    entry: dict,
    baseline: str,
    state: str,
    counts: dict,
    model: str,
    metrics_file: str,
    group_of,
    seed_of,
) -> dict | None:
    """One experiment's row (None: outside every group, counted as `other_experiments`);
    its state and a missing result counted in ``counts``."""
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
        "variant": train_preset_value(params.get("train") or {}, "model"),
        "seed": seed_of(params) if seed_of else _get(params, "train", "seed"),
    }
    row["group"] = row["variant"] if group_of is None else group_of(row["name"], params)
    if row["group"] is None:
        counts["other_experiments"] = counts.get("other_experiments", 0) + 1
        return None

    def num(*keys):
        v = _get(block, *keys)
        return float(v) if isinstance(v, (int, float)) else None

    # A running or queued experiment shows its baseline commit's metrics in `dvc exp show`
    # (its own are not written yet): only a finished one's are its result.
    if state not in FINISHED_STATES:
        block = None
    for m in METRICS:
        row[m] = num(m)
    for c, col in zip(CLASS_NAMES, CLASS_F1):
        row[col] = num("per_class", c, "f1")
    row["unseen_accuracy"] = num("generalisation", "accuracy")
    row["unseen_macro_f1"] = num("generalisation", "macro_f1")
    row["site_accuracy"] = num("unseen_site", "accuracy")
    row["site_macro_f1"] = num("unseen_site", "macro_f1")
    if row["accuracy"] is None:
        counts["without_metrics"] += 1
    return row


RUN_SCHEMA = {
    "name": pl.String,
    "rev": pl.String,
    "baseline": pl.String,
    "timestamp": pl.String,
    "state": pl.String,
    "variant": pl.String,
    "group": pl.String,
    "seed": pl.Int64,
    **{m: pl.Float64 for m in SUMMARY_METRICS},
}


def _finished_runs(rows: list[dict], counts: dict, order: list[str] | None) -> pl.DataFrame:
    """The runs with a result, one per (baseline, group, seed), in ``order`` of groups."""
    runs = pl.DataFrame(rows, schema=RUN_SCHEMA)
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
    rank = {v: i for i, v in enumerate(order or POINTNET_VARIANTS)}
    return (
        dedup.with_columns(
            pl.col("group")
            .replace_strict(rank, default=len(rank), return_dtype=pl.Int64)
            .alias("_order")
        )
        .sort(["_order", "group", "seed", "name"])
        .drop("_order")
    )


def collect_runs(
    exp_show: list,
    model: str = "pointnet",
    metrics_file: str = METRICS_FILE,
    include_baseline: bool = False,
    group_of=None,
    order: list[str] | None = None,
    seed_of=None,
) -> tuple[pl.DataFrame, dict]:
    """One row per experiment (name, baseline, variant, group, seed, state, metrics) + counts.

    ``group``: what the summary groups over: the variant (train.model), or
    ``group_of(name, params)`` (the ablation runner: the row an experiment belongs to; None
    leaves the experiment out, counted as `other_experiments`), ordered by ``order``.
    ``seed``: train.seed, or ``seed_of(params)`` (a baseline's own seed)."""
    if not isinstance(exp_show, list):
        raise ValueError(
            f"dvc exp show --json: expected a list of commits, got {type(exp_show).__name__}"
        )
    rows: list[dict] = []
    counts = {"experiments": 0, "without_metrics": 0, "states": {}}

    def add(entry: dict, baseline: str, state: str) -> None:
        row = _run_row(entry, baseline, state, counts, model, metrics_file, group_of, seed_of)
        if row is not None:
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
    runs = _finished_runs(rows, counts, order)
    counts["runs"] = runs.height
    return runs, counts


def summarise(runs: pl.DataFrame, label: str = "variant") -> pl.DataFrame:
    """Per group (the column named ``label``): runs, seeds, mean/std/min/max per metric."""
    aggs = [
        pl.len().alias("runs"),
        pl.col("seed").sort().cast(pl.String).str.join(",").alias("seeds"),
    ]
    for m in SUMMARY_METRICS:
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
        f"{counts['runs']} results (one per finished run and model) from "
        f"{counts.get('source', '`dvc exp show`')}; headline protocol `all_returns`; "
        "mean ± standard deviation over seeds.",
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
        name = describe(g) if describe else f"{display(g)} (`{g}`)"
        lines.append(
            f"| {name} | {r['runs']} | {r['seeds']} | "
            + " | ".join(cell(r, m) for m in METRICS)
            + " |"
        )
    # per-class F1 and unseen flights, for the groups that have them
    more = [m for m in (*CLASS_F1, *UNSEEN) if summary[f"{m}_mean"].is_not_null().any()]
    if more:
        heads = [f"F1 {m[3:]}" if m in CLASS_F1 else m.replace("_", " ") for m in more]
        lines += [
            "",
            f"| {column} | " + " | ".join(heads) + " |",
            "|---|" + "---:|" * len(more),
        ]
        for r in summary.iter_rows(named=True):
            g = next(iter(r.values()))
            name = describe(g) if describe else f"{display(g)} (`{g}`)"
            lines.append(f"| {name} | " + " | ".join(cell(r, m) for m in more) + " |")
        if any(m in UNSEEN for m in more):
            lines += [
                "",
                "unseen: every return of the campaigns simulated with `generalise.seeds`, "
                "pooled, no retraining (the generalise protocol); site: the same at the "
                "airfields of `generalise.sites` (protocol unseen_site).",
            ]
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
    for ax, (m, metric_title) in zip(axes, BOX_METRICS.items()):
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
            [display(v) for v in variants],
            rotation=30,
            ha="right",
        )
        ax.set_title(metric_title)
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


# --- Runs without DVC experiments ---------------------------------------------------------
# The same trainings and the same headline (all_returns) as a queued experiment's train /
# train_baselines + evaluate, on one workspace's processed/windows, in one process. A study
# of many runs on a 2-core machine then spends no time on DVC's per-experiment workspace,
# data checkout and the unseen-flight stages, which a sweep over train.* does not change.


@dataclass(frozen=True)
class DirectRun:
    """One run: its name, its overrides (`train.<key>` or `baselines.<model>.<key>`) and
    what it trains: "pointnet" (train.model) or the point-wise baselines."""

    name: str
    overrides: dict = field(default_factory=dict)
    trains: str = "pointnet"  # or "baselines"

    def __post_init__(self) -> None:
        # the results file keys its runs by name, and `report` reads them as experiments
        check_name(self.name, "experiment", "direct run")


def parse_sets(sets: list[str]) -> dict:
    """`-S KEY=VALUE` options as overrides (values read as YAML, as `dvc exp run -S`)."""
    out = {}
    for s in sets:
        k, sep, v = s.partition("=")
        if not sep:
            raise ValueError(f"-S {s!r}: expected KEY=VALUE")
        out[k] = loads_yaml(v, f"-S {s!r}")
    return out


def _apply_overrides(params_path: Path, overrides: dict):
    """TrainParams and BaselinesParams of PARAMS_PATH with ``overrides`` applied, as
    `dvc exp run -S` applies them: onto the file's own keys, so that a `train.preset`
    override fills the keys the file leaves null."""
    from pipeline.core.base.params import load_params

    params = load_params(params_path)
    train = dict((load_yaml(params_path) or {}).get("train") or {})
    base = {b: getattr(params.baselines, b).model_dump() for b in BASELINES}
    for k, v in overrides.items():
        parts = k.split(".")
        if parts[0] == "train" and len(parts) == 2:
            train[parts[1]] = v
        elif parts[0] == "baselines" and len(parts) == 3 and parts[1] in BASELINES:
            base[parts[1]][parts[2]] = v
        else:
            raise ValueError(
                f"direct run: override {k!r} cannot run without DVC (expected train.<key> or "
                f"baselines.<{'|'.join(BASELINES)}>.<key>)"
            )
    from pipeline.core.base.params import BaselinesParams, TrainParams, baseline_features

    tp = TrainParams(**train)
    return tp, BaselinesParams(
        **{b: base[b] for b in BASELINES}, features=baseline_features(params.baselines, tp)
    )


def _exp_entry(name: str, train, baselines, metrics: dict, extra: dict) -> dict:
    data = {
        "rev": name,
        "timestamp": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "params": {
            "params.yaml": {
                "data": {"train": train.model_dump(), "baselines": baselines.model_dump()}
            }
        },
        "metrics": {paths.METRICS: {"data": metrics}},
        "direct": extra,
    }
    return {
        "name": name,
        "executor": {"state": "success"},
        "revs": [{"rev": name, "name": name, "data": data, "error": None}],
    }


DIRECT_SOURCE = "direct runs without DVC experiments (`--direct`)"


def is_direct(exp_show: list) -> bool:
    """Whether these results are a direct runner's (run_direct), not `dvc exp show`'s."""
    return any(str(c.get("name", "")).startswith("direct:") for c in exp_show)


def report_ready(exp_show: list, runs: pl.DataFrame, counts: dict, what: str, hint: str) -> bool:
    """Whether any run finished, to report on: a direct runner's counts are marked with their
    source; with none, a line on stderr says what was seen and ``hint`` what to do."""
    if is_direct(exp_show):
        counts["source"] = DIRECT_SOURCE
    if runs.height:
        return True
    print(
        f"no finished {what} with {METRICS_FILE} metrics "
        f"(seen {counts['experiments']}: {counts['states']}); {hint}",
        file=sys.stderr,
    )
    return False


def read_direct(path: Path) -> list:
    """A direct runner's JSON (`dvc exp show --json`'s shape); [] when absent."""
    path = Path(path)
    if not path.exists():
        return []
    data = json.loads(path.read_text())
    if not isinstance(data, list):
        raise ValueError(f"{path}: expected a list of commits (dvc exp show --json's shape)")
    return data


class _Scorer:
    """Scores a saved model as evaluate does (all_returns) and, with ``unseen``, as generalise
    does on the unseen campaigns of `generalise.seeds` and `generalise.sites` under ROOT."""

    def __init__(self, root: Path, params, unseen: bool) -> None:
        from pipeline.core.dataset.samples import load_window_meta, load_windows

        self.root, self.unseen = root, unseen
        self.meta = load_window_meta(root / paths.WINDOWS_META)
        self.val_all = load_windows(root / paths.WINDOWS_VAL_ALL, "all_returns")
        self.seed_roots = {s: root / paths.generalise_root(s) for s in params.generalise.seeds}
        self.site_roots = {s: root / paths.site_root(s) for s in params.generalise.sites}

    def check_unseen(self) -> None:
        if not self.unseen:
            return
        roots = [*self.seed_roots.values(), *self.site_roots.values()]
        missing = [str(r / paths.LABELED_POINTS) for r in roots]
        missing = [m for m in missing if not Path(m).exists()]
        if missing:
            raise FileNotFoundError(
                f"--unseen: {missing} missing: label the unseen campaigns first "
                "(dvc repro generalise_merge_labels generalise_site_merge_labels)"
            )

    def __call__(self, name: str, loaded, where: str, extra: dict) -> dict:
        """A model scored from its saved files, as evaluate (all_returns) and, with
        ``unseen``, as generalise score models/<name>."""
        from pipeline.core.base.metrics import headline
        from pipeline.core.base.schema import CLASS_NAMES
        from pipeline.core.dataset.samples import predict_labels
        from pipeline.core.evaluation.evaluate import score
        from pipeline.core.evaluation.generalise import (
            UNSEEN_SITE,
            pooled_headline,
            protocol_groups,
            score_unseen,
        )

        pred = predict_labels(loaded, self.val_all.inputs(tuple(loaded.features)), where)
        block = headline(score(self.val_all, pred).metrics, CLASS_NAMES)
        if self.unseen:
            campaigns = score_unseen(
                {name: loaded},
                self.seed_roots,
                self.meta,
                self.root / paths.WINDOWS_EXTRA_META,
                log=lambda m: None,
                site_roots=self.site_roots,
            )
            extra.setdefault("unseen_accuracy", {}).update(
                {
                    f"{name}/{c.key}": round(c.scored[name].metrics.overall_accuracy, 6)
                    for c in campaigns
                }
            )
            groups = protocol_groups(campaigns)
            if "pooled" in groups:
                block["generalisation"] = pooled_headline(groups["pooled"], name)
            if UNSEEN_SITE in groups:
                block[UNSEEN_SITE] = pooled_headline(groups[UNSEEN_SITE], name)
        return block


def _direct_pointnet(run: DirectRun, p_train, scorer: _Scorer, extra: dict):
    """Train PointNet on ROOT's windows, save and score it; its metrics and summary line."""
    import tempfile

    from pipeline.core.dataset.samples import load_training_samples
    from pipeline.core.learning.model_io import load_model, save_pointnet
    from pipeline.core.learning.train import fit

    meta = scorer.meta
    train, val, feats, scale = load_training_samples(scorer.root, meta, p_train.features)
    result = fit(train, val, p_train, progress=False)
    del train, val
    with tempfile.TemporaryDirectory() as tmp:
        save_pointnet(result.model, p_train, meta, tmp, {}, features=feats, scale=scale)
        loaded = load_model(tmp)
    metrics = {"pointnet": scorer("pointnet", loaded, f"pointnet {run.name}", extra)}
    del loaded
    extra |= {
        "epochs_run": len(result.history),
        "best_epoch": result.best_epoch,
        "stopped_early": result.stopped_early,
        "history": result.history,
    }
    summary = (
        f"accuracy {metrics['pointnet']['accuracy']:.4f} macro_f1 "
        f"{metrics['pointnet']['macro_f1']:.4f}, epochs {len(result.history)} "
        f"(best {result.best_epoch})"
    )
    for key, what in (("generalisation", "unseen"), ("unseen_site", "unseen site")):
        g = metrics["pointnet"].get(key)
        if g:
            summary += f"; {what} accuracy {g['accuracy']:.4f} macro_f1 {g['macro_f1']:.4f}"
    return metrics, summary


def _direct_baselines(run: DirectRun, p_base, scorer: _Scorer, extra: dict):
    """Fit the point-wise baselines on ROOT's windows, save and score each; their metrics
    and summary line."""
    import tempfile

    from pipeline.core.dataset.samples import load_samples
    from pipeline.core.learning.model_io import load_model, save_baseline
    from pipeline.core.learning.train_baselines import fit_baselines

    root = scorer.root
    metrics, parts = {}, []
    fits = fit_baselines(
        load_samples(root / paths.WINDOWS_TRAIN),
        scorer.meta,
        p_base,
        root / paths.WINDOWS_EXTRA_META,
        str(root / paths.WINDOWS_TRAIN),
        log=lambda m: None,
    )
    for name, model, meta_b in fits:
        with tempfile.TemporaryDirectory() as tmp:
            save_baseline(name, model, meta_b, tmp)
            del model
            loaded = load_model(tmp)
        metrics[name] = scorer(name, loaded, f"{name} {run.name}", extra)
        del loaded
        parts.append(
            f"{name} accuracy {metrics[name]['accuracy']:.4f} "
            f"macro_f1 {metrics[name]['macro_f1']:.4f}"
        )
    return metrics, "; ".join(parts)


def _save_direct(commits: list, out_json: Path) -> None:
    out_json.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_json.with_suffix(".tmp")
    tmp.write_text(json.dumps(commits, indent=1))
    tmp.replace(out_json)


def run_direct(
    root: Path, params_path: Path, runs: list[DirectRun], out_json: Path, unseen: bool = False
) -> list:
    """Train and score each run on ROOT's windows; the results, in `dvc exp show --json`'s
    shape, are rewritten to ``out_json`` after every run, and runs already there (same
    name and overrides) are not run again: a study that is stopped goes on where it was.
    ``unseen``: also score every model on the unseen campaigns of `generalise.seeds` under
    ROOT (the generalise stage's protocol, `<model>.generalisation`), which the generalise
    chain must have labelled (`dvc repro generalise_merge_labels`)."""
    from pipeline.core.base.params import load_params

    root, out_json = Path(root), Path(out_json)
    params = load_params(params_path)
    scorer = _Scorer(root, params, unseen)
    commits = read_direct(out_json) or [
        {"rev": "direct", "name": f"direct:{root.resolve()}", "data": {}, "experiments": []}
    ]
    experiments = commits[0]["experiments"]
    done = {e["name"]: e["revs"][0]["data"].get("direct", {}).get("overrides") for e in experiments}
    scorer.check_unseen()
    for k, run in enumerate(runs, start=1):
        overrides = {key: run.overrides[key] for key in sorted(run.overrides)}
        if run.name in done:
            if done[run.name] != overrides:
                raise ValueError(
                    f"{out_json}: run {run.name!r} is there with overrides {done[run.name]}, "
                    f"not {overrides}; use another --json"
                )
            print(f"[{k}/{len(runs)}] {run.name}: already in {out_json}", flush=True)
            continue
        p_train, p_base = _apply_overrides(params_path, overrides)
        t_wall, t_cpu = time.perf_counter(), time.process_time()
        extra: dict = {"overrides": overrides, "trains": run.trains}
        if run.trains == "pointnet":
            metrics, summary = _direct_pointnet(run, p_train, scorer, extra)
        elif run.trains == "baselines":
            metrics, summary = _direct_baselines(run, p_base, scorer, extra)
        else:
            raise ValueError(f"direct run {run.name!r}: trains {run.trains!r}?")
        extra |= {
            "wall_s": round(time.perf_counter() - t_wall, 1),
            "cpu_s": round(time.process_time() - t_cpu, 1),
        }
        experiments.append(_exp_entry(run.name, p_train, p_base, metrics, extra))
        done[run.name] = overrides
        _save_direct(commits, out_json)
        print(
            f"[{k}/{len(runs)}] {run.name}: {summary}; {extra['wall_s']:.0f} s wall, "
            f"{extra['cpu_s']:.0f} s CPU",
            flush=True,
        )
    _save_direct(commits, out_json)
    return commits
