"""Unseen flights and airfields: the trained models scored, without retraining, on other
campaigns.

The `generalise` stage's core. Each unseen campaign (simulated with one of
`generalise.seeds` at the training airfield, or at one of the other airfields of
`generalise.sites`, or one of the user's `generalise.campaigns`; labelled by the unchanged
chain ingest .. merge_labels) is cut into the
model's windows and packed exactly as the window stage packs `val_all` (core.learning.inference's
`pack_recording`: same RNG per window, same Algorithm-1 order and chunking), with the window
parameters and the feature scale of processed/windows/meta.json, which every model directory
carries too (checked equal). Nothing is refitted on the unseen campaign. Every return of
the campaign is scored exactly once (the `valid` mask); the counts are checked and reported.

Pooled numbers are one confusion matrix summed over the campaigns of a protocol (every
return of every unseen campaign counted once), not a mean of per-campaign metrics:
`pooled` (protocol `generalisation`) over the unseen flights and the user's campaigns,
`unseen_site` over the other airfields.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base import metrics as M
from pipeline.core.base import paths
from pipeline.core.base.progress import progress
from pipeline.core.base.schema import CLASS_NAMES, FEATURES, NUM_CLASSES
from pipeline.core.dataset.extra_inputs import extras_by_recording
from pipeline.core.dataset.features import load_extra_meta
from pipeline.core.dataset.points import read_labeled_points, recording_slices
from pipeline.core.dataset.samples import (
    Model,
    WindowMeta,
    Windows,
    check_model,
    predict_labels,
    windows_from_arrays,
)
from pipeline.core.evaluation.evaluate import ModelResult, Scored, _round, score
from pipeline.core.evaluation.report_tables import (
    confusion_markdown,
    model_title,
    per_class_frame,
    per_class_markdown_table,
)
from pipeline.core.learning.inference import pack_recording

PROTOCOL = "generalisation"
POOLED = "pooled"
UNSEEN_SITE = "unseen_site"  # the other airfields' pooled block and protocol
# what an unseen campaign is: flights at the training airfield (generalise.seeds), another
# airfield (generalise.sites), or one of the user's campaigns (generalise.campaigns)
FLIGHTS, SITE, CAMPAIGN = "flights", "site", "campaign"


def campaign_key(seed: int | str, group: str | None = None) -> str:
    """seed<N> for a simulated unseen campaign, site<N> for one at another airfield, the
    folder (raw/other-day) for a user's."""
    if group == SITE:
        return f"site{seed}"
    return f"seed{seed}" if isinstance(seed, int) else str(seed)


def all_returns_windows(
    points: pl.DataFrame, meta: WindowMeta, source: str = "", extra: np.ndarray | None = None
) -> Windows:
    """Every return of a labelled campaign packed into the model's windows (all_returns).

    `points`: processed/labeled/points in point_index order (core.dataset.points), with `label` and
    the model's features (raw). Features are scaled by `meta.scale` (the training scale).
    `extra`: (n, len(EXTRA_FEATURES)) scaled extra inputs of every row (unseen_extras), for
    models trained on more than the paper's features.
    """
    missing = [c for c in ("label", "doppler", *meta.features) if c not in points.columns]
    if missing:
        raise ValueError(f"{source}: labelled points lack columns {missing}")
    feats = points.select(list(meta.features)).to_numpy().astype(np.float32)
    feats_scaled = feats / meta.scale_array()
    labels = points["label"].to_numpy().astype(np.int64)
    stamps = points["stamp_ns"].to_numpy()
    doppler = points["doppler"].to_numpy()
    # one slice of rows per recording (read_labeled_points checked the sort order)
    rows_l, valid_l, recs_l, wins_l = [], [], [], []
    for name, a, b in recording_slices(points):
        win, rows, valid = pack_recording(
            stamps[a:b], doppler[a:b], name, meta.length_ms, meta.points, meta.seed
        )
        # the window of each sample: its first row's window (every row of a sample is in it)
        rows_l.append(rows + a)
        valid_l.append(valid)
        recs_l.append(np.full(rows.shape[0], name))
        wins_l.append(win[rows[:, 0]])
    rows = np.concatenate(rows_l)
    arrays = {
        "features": feats_scaled[rows],
        "labels": labels[rows],
        "point_index": rows,
        "valid": np.concatenate(valid_l),
        "recording": np.concatenate(recs_l),
        "window": np.concatenate(wins_l),
    }
    w = windows_from_arrays(arrays, "all_returns", source)
    if extra is not None:
        if extra.shape[0] != points.height:
            raise ValueError(f"{source}: extra inputs for {extra.shape[0]} of {points.height} rows")
        w.extra = extra[rows]
    return w


def unseen_extras(
    points: pl.DataFrame, sync_dir: Path, length_ms: float, extra_meta: dict
) -> tuple[np.ndarray, int]:
    """The extra inputs (core.dataset.features) of an unseen campaign's returns, scaled by the
    training scale of processed/windows/extra_meta.json (never refitted), and the number of
    returns without a host pose. ``points``: its labelled points (with `point`); the poses
    are the campaign's own synchronised ones (``sync_dir``): the flight log of each
    recording (core.dataset.extra_inputs.extras_by_recording)."""
    raw, report = extras_by_recording(points, sync_dir, length_ms)
    scale = np.asarray(extra_meta["scale"], dtype=np.float32)
    if scale.shape != (raw.shape[1],) or not (scale > 0).all():
        raise ValueError(f"{sync_dir}: extra_meta scale {scale.tolist()} is not {raw.shape[1]} > 0")
    return raw / scale, int(report["without_pose"])


def needs_extras(models: dict[str, Model]) -> dict[str, list[str]]:
    """Per model, the inputs it takes beyond the paper's features (empty: none)."""
    return {n: [f for f in m.features if f not in FEATURES] for n, m in models.items()}


def coverage(w: Windows, n_points: int, where: str) -> dict:
    """The counts that show every return scored exactly once (raises if not)."""
    pi = w.scored_point_index
    times = np.bincount(pi, minlength=n_points)
    counts = {
        "labeled_points": int(n_points),
        "windows": int(
            np.unique(np.char.add(np.char.add(w.recording, "/"), w.window.astype(str))).size
        ),
        "samples": w.n_windows,
        "slots": int(w.labels.size),
        "scored": int(pi.size),
        "unique_returns": int((times > 0).sum()),
        "never_scored": int((times == 0).sum()),
        "scored_twice_or_more": int((times > 1).sum()),
        "repeats_not_scored": int(w.labels.size - pi.size),
    }
    if counts["never_scored"] or counts["scored_twice_or_more"] or pi.size != n_points:
        raise AssertionError(f"{where}: not every return scored exactly once: {counts}")
    return counts


@dataclass
class CampaignScores:
    seed: int | str  # a simulated campaign's seed or site, or a user's campaign folder
    counts: dict
    scored: dict[str, Scored]  # model name -> scores on every return
    group: str = FLIGHTS  # FLIGHTS | SITE | CAMPAIGN

    @property
    def key(self) -> str:
        return campaign_key(self.seed, self.group)


def protocol_groups(campaigns: list[CampaignScores]) -> dict[str, list[CampaignScores]]:
    """The campaigns pooled together: `pooled` (unseen flights and the user's campaigns) and
    `unseen_site` (the other airfields), each only where it has a campaign."""
    groups = {
        POOLED: [c for c in campaigns if c.group != SITE],
        UNSEEN_SITE: [c for c in campaigns if c.group == SITE],
    }
    return {k: v for k, v in groups.items() if v}


def score_campaign(
    models: dict[str, Model],
    points: pl.DataFrame,
    meta: WindowMeta,
    seed: int | str,
    where: str,
    extra: np.ndarray | None = None,
    extra_meta: dict | None = None,
    group: str = FLIGHTS,
) -> CampaignScores:
    """Pack every return of one unseen campaign and score every model on it (``extra``,
    ``extra_meta``: the campaign's extra inputs and their scale, see unseen_extras)."""
    w = all_returns_windows(points, meta, where, extra)
    counts = coverage(w, points.height, where)
    scored = {}
    for name, model in progress(list(models.items()), desc=f"generalise {where}", unit="model"):
        # the model's own scale and window = the meta's
        check_model(model, meta, name, extra_meta)
        pred = predict_labels(model, w.inputs(model.features), f"{name} on {where}")
        scored[name] = score(w, pred)
    return CampaignScores(seed, counts, scored, group)


def score_unseen(
    models: dict[str, Model],
    seed_roots: dict[int | str, Path],
    meta: WindowMeta,
    extra_meta_path: Path,
    log=print,
    site_roots: dict[int, Path] | None = None,
) -> list[CampaignScores]:
    """Score every model on every return of each unseen campaign (seed, or a user's campaign
    folder -> the folder that holds its processed/ chain: paths.generalise_root,
    paths.unseen_root; ``site_roots``: site -> paths.site_root). Models on more than the paper's
    inputs get the extras from each campaign's own flight log, scaled by ``extra_meta_path``
    (processed/windows/extra_meta.json). The generalise stage's loop and the direct
    runner's (core.evaluation.sweep)."""
    extra_meta = None
    beyond = {n: f for n, f in needs_extras(models).items() if f}
    if beyond:
        extra_meta = load_extra_meta(extra_meta_path)
        if extra_meta is None:
            raise FileNotFoundError(
                f"{extra_meta_path}: missing; models {beyond} need it (rerun window)"
            )
    unseen = [(s, FLIGHTS if isinstance(s, int) else CAMPAIGN, r) for s, r in seed_roots.items()]
    unseen += [(s, SITE, r) for s, r in (site_roots or {}).items()]
    campaigns = []
    for seed, group, root in progress(unseen, desc="generalise", unit="campaign"):
        lp = Path(root) / paths.LABELED_POINTS
        keys = ["point"] if extra_meta else []
        cols = list(dict.fromkeys(["label", "doppler", *keys, *meta.features]))
        points = read_labeled_points(lp, cols)
        ingest_report = Path(root) / paths.INGEST_REPORT
        ingested = json.loads(ingest_report.read_text())["totals"]["points"]
        if ingested != points.height:
            raise ValueError(
                f"{lp}: {points.height} labelled returns, but {ingest_report} ingested "
                f"{ingested}: rerun the chain of {campaign_key(seed, group)} (dvc repro "
                "generalise_ingest / generalise_site_ingest / generalise_campaign_ingest ... "
                "merge_labels)"
            )
        extra = None
        if extra_meta:
            extra, without_pose = unseen_extras(
                points, Path(root) / paths.SYNC_POINTS, meta.length_ms, extra_meta
            )
        c = score_campaign(models, points, meta, seed, str(lp), extra, extra_meta, group)
        c.counts["ingested_returns"] = int(ingested)
        if extra_meta:
            c.counts["without_pose"] = without_pose
        campaigns.append(c)
        log(
            f"generalise: {c.key}: {c.counts['scored']} of {points.height} returns "
            "scored once; "
            + ", ".join(
                f"{n} accuracy {s.metrics.overall_accuracy:.4f} macro F1 {s.metrics.macro_f1:.4f}"
                for n, s in c.scored.items()
            )
        )
    return campaigns


def pooled_headline(campaigns: list[CampaignScores], name: str) -> dict:
    """One model's pooled block (as reports/metrics.json's `<model>.generalisation`)."""
    cm = pooled_cm(campaigns, name)
    return _round(_block(M.class_metrics(cm), cm))


def pooled_cm(campaigns: list[CampaignScores], name: str) -> np.ndarray:
    return np.sum([c.scored[name].cm for c in campaigns], axis=0).astype(np.int64)


def _block(m: M.ClassMetrics, cm: np.ndarray) -> dict:
    block = M.headline(m, CLASS_NAMES)
    block["returns"] = m.total
    block["confusion"] = cm.astype(np.int64).tolist()
    return block


def metrics_dict(
    campaigns: list[CampaignScores],
    kinds: dict[str, str],
    model_hashes: dict[str, str],
    meta: WindowMeta,
    setup: dict,
) -> dict:
    """reports/generalisation/metrics.json: per model, pooled per protocol (`pooled`:
    unseen flights and the user's campaigns; `unseen_site`: the other airfields) and per
    campaign (with confusion)."""
    out: dict = {
        "protocol": PROTOCOL,
        "seeds": [c.seed for c in campaigns if c.group == FLIGHTS],
        "sites": [c.seed for c in campaigns if c.group == SITE],
        "campaigns": [c.seed for c in campaigns if c.group == CAMPAIGN],
        **setup,
        "window": meta.window(),
        "scale": [float(s) for s in meta.scale],
        "counts": {c.key: c.counts for c in campaigns},
        "models": {},
    }
    groups = protocol_groups(campaigns)
    for name in kinds:
        entry: dict = {"kind": kinds[name], "model_sha256": model_hashes[name]}
        for key, members in groups.items():
            entry[key] = pooled_headline(members, name)
        for c in campaigns:
            s = c.scored[name]
            entry[c.key] = _block(s.metrics, s.cm)
        out["models"][name] = entry
    return _round(out)


def per_class_table(campaigns: list[CampaignScores], names: list[str]) -> pl.DataFrame:
    """model, campaign (seed<N> | site<N> | a folder | pooled | unseen_site) + the per-class
    table with its Combined row."""
    parts = []
    for name in names:
        cms = [(c.key, c.scored[name].cm) for c in campaigns]
        cms += [(k, pooled_cm(v, name)) for k, v in protocol_groups(campaigns).items()]
        for key, cm in cms:
            df = per_class_frame(M.class_metrics(cm), PROTOCOL)
            parts.append(
                df.with_columns(pl.lit(name).alias("model"), pl.lit(key).alias("campaign"))
            )
    df = pl.concat(parts)
    return df.select(
        "model", "campaign", *[c for c in df.columns if c not in ("model", "campaign")]
    )


def result_for_figure(name: str, kind: str, cm: np.ndarray, label: str) -> ModelResult:
    """A ModelResult holding one confusion matrix under protocol `label` (for the figures)."""
    empty = np.zeros(0, np.int64)
    s = Scored(cm, M.class_metrics(cm), empty, empty, empty)
    return ModelResult(name, kind, {label: s})


def _fmt(v) -> str:
    return "n/a" if v is None or not np.isfinite(v) else f"{v:.3f}"


def data_line(campaigns: list[CampaignScores]) -> str:
    """The sentence under each table of report.md: which data it is about."""
    keys = [c.key for c in campaigns]
    return f"Data: the unseen campaigns {keys} (not the training campaign), every return."


def off_markdown(why: str) -> str:
    """reports/generalisation/report.md when no unseen campaign is scored."""
    return (
        "# Unseen flights and airfields (protocols `generalisation`, `unseen_site`)\n\n"
        f"Not run: {why}. Name your own unseen campaigns in `generalise.campaigns` (e.g. "
        "[raw/other-day]) to score the models on them against their labels.\n"
    )


POOL_TITLES = {
    POOLED: "unseen flights and your campaigns, pooled (protocol `generalisation`)",
    UNSEEN_SITE: "other airfields, pooled (protocol `unseen_site`)",
}


def _what(campaigns: list[CampaignScores], setup: dict) -> str:
    sim = [c.seed for c in campaigns if c.group == FLIGHTS]
    sites = [c.seed for c in campaigns if c.group == SITE]
    own = [c.seed for c in campaigns if c.group == CAMPAIGN]
    scale = f"flight time x{setup['duration_scale']:g} of the profile `{setup['profile']}`"
    what = []
    if sim:
        what.append(
            f"{len(sim)} campaign(s) simulated with seeds {sim} at the training airfield "
            f"({scale}: new tracks, new clutter)"
        )
    if sites:
        what.append(
            f"{len(sites)} campaign(s) simulated at other airfields, sites {sites} (another "
            "terrain, runway, buildings, vegetation and host spots, and new flights; "
            f"{scale})"
        )
    if own:
        what.append(f"your unseen campaign(s) {own}, each scored against its own labels")
    return " and ".join(what)


def _headline_rows(members: list[CampaignScores], kinds: dict[str, str], key: str) -> list[str]:
    rows = [
        "| Model | Accuracy | Precision (macro) | Recall (macro) | F1 (macro) | mIoU | "
        + " | ".join(f"F1 {c}" for c in CLASS_NAMES)
        + " | Returns |",
        "|---|---:|---:|---:|---:|---:|" + "---:|" * NUM_CLASSES + "---:|",
    ]
    for name, kind in kinds.items():
        cm = pooled_cm(members, name)
        m = M.class_metrics(cm)
        title = model_title(result_for_figure(name, kind, cm, key))
        rows.append(
            f"| {title} | {_fmt(m.overall_accuracy)} | {_fmt(m.macro_precision)} | "
            f"{_fmt(m.macro_recall)} | {_fmt(m.macro_f1)} | {_fmt(m.miou)} | "
            + " | ".join(_fmt(float(v)) for v in m.f1)
            + f" | {m.total} |"
        )
    return rows


def _per_campaign_rows(campaigns: list[CampaignScores], kinds: dict[str, str]) -> list[str]:
    rows = [
        "| Model | Campaign | Accuracy | F1 (macro) | mIoU | "
        + " | ".join(f"F1 {c}" for c in CLASS_NAMES)
        + " | Returns |",
        "|---|---|---:|---:|---:|" + "---:|" * NUM_CLASSES + "---:|",
    ]
    for name in kinds:
        for c in campaigns:
            m = c.scored[name].metrics
            rows.append(
                f"| {name} | {c.key} | {_fmt(m.overall_accuracy)} | "
                f"{_fmt(m.macro_f1)} | {_fmt(m.miou)} | "
                + " | ".join(_fmt(float(v)) for v in m.f1)
                + f" | {m.total} |"
            )
    return rows


def _coverage_rows(campaigns: list[CampaignScores]) -> list[str]:
    rows = [
        "| Campaign | Labelled returns | Windows | Samples | Scored | Never scored | "
        "Scored twice | Repeats (not scored) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for c in campaigns:
        k = c.counts
        rows.append(
            f"| {c.key} | {k['labeled_points']} | {k['windows']} | "
            f"{k['samples']} | {k['scored']} | {k['never_scored']} | "
            f"{k['scored_twice_or_more']} | {k['repeats_not_scored']} |"
        )
    return rows


def report_markdown(
    campaigns: list[CampaignScores],
    kinds: dict[str, str],
    setup: dict,
    meta: WindowMeta,
    figures: dict[tuple[str, str], str],
) -> str:
    """reports/generalisation/report.md (the validation numbers beside these are in
    reports/report.md, which evaluate writes after this stage)."""
    groups = protocol_groups(campaigns)
    lines = [
        "# Unseen flights and airfields (protocols `generalisation`, `unseen_site`)",
        "",
        f"The trained models scored, without retraining, on {_what(campaigns, setup)}, "
        "labelled by the same chain as the training campaign (ingest, sync, label_gps, "
        "label_region, merge_labels). Every return of every unseen campaign is scored exactly "
        "once (all_returns packing, as `val_all`), with the window parameters "
        f"({meta.length_ms:g} ms, {meta.points} points, seed {meta.seed}) and the feature "
        f"scale ({', '.join(f'{f} {s:.4g}' for f, s in zip(meta.features, meta.scale))}) "
        "the models were trained with (processed/windows/meta.json = each model's meta.json); "
        "nothing is refitted on the unseen data. Pooled = one confusion matrix summed over the "
        "campaigns of a protocol.",
        "",
    ]
    for key, members in groups.items():
        lines += [f"## Headline: {POOL_TITLES[key]}", "", data_line(members), ""]
        lines += _headline_rows(members, kinds, key) + [""]
    lines += ["## Per campaign", "", data_line(campaigns), ""]
    lines += _per_campaign_rows(campaigns, kinds)
    lines += ["", "## Returns scored (each exactly once)", "", data_line(campaigns), ""]
    lines += _coverage_rows(campaigns)
    for key, members in groups.items():
        lines += ["", f"## Per class: {POOL_TITLES[key]}", "", data_line(members), ""]
        for name, kind in kinds.items():
            cm = pooled_cm(members, name)
            r = result_for_figure(name, kind, cm, key)
            lines += [
                f"### {model_title(r)}",
                "",
                per_class_markdown_table(per_class_frame(M.class_metrics(cm), PROTOCOL)),
                "",
                "Confusion matrix (returns, pooled):",
                "",
                confusion_markdown(cm),
                "",
            ]
            for fig_key in [key] + [c.key for c in members]:
                fig = figures.get((name, fig_key))
                if fig:
                    lines += [f"![{name} {fig_key}]({fig})", ""]
    lines += [
        "Tables: [per_class.csv](per_class.csv) (every model x campaign and pooled), "
        "[metrics.json](metrics.json) (with the confusion matrices).",
        "",
    ]
    return "\n".join(lines)
