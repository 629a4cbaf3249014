"""Reports of merge_labels: the dataset table (the paper's Table 3) and label quality.

Pure functions from the merged frame (``label``, ``label_source``, ``label_<source>``,
``truth``) to dicts and Markdown. quality.json is a DVC metric: flat enough that
``dvc exp show`` shows e.g. ``auto_gps.m300.precision`` as a column.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline.core.base.schema import (
    CLASS_DISPLAY,
    CLASS_NAMES,
    GHOST_KINDS,
    LABEL_SOURCES,
    NUM_CLASSES,
)

LABELLERS = tuple(s for s in LABEL_SOURCES if s != "default")


def ghost_counts(df: pl.DataFrame) -> dict | None:
    """Per ghost kind of the truth (`truth_ghost`), its returns by final label (a list per
    class id); None when the table has no ghost column."""
    if "truth_ghost" not in df.columns:
        return None
    g = df["truth_ghost"].to_numpy().astype(np.int64)
    final = df["label"].to_numpy().astype(np.int64)
    return {
        kind: np.bincount(final[g == i + 1], minlength=NUM_CLASSES).tolist()
        for i, kind in enumerate(GHOST_KINDS)
    }


def ghost_summary(counts: dict | None) -> dict:
    """quality.json's `ghosts`: per kind, the returns and how many the labelling put in each
    class (the class a real campaign's labels would give them)."""
    if counts is None:
        return {}
    return {
        kind: {"returns": int(sum(v)), **{f"labelled_{c}": int(n) for c, n in zip(CLASS_NAMES, v)}}
        for kind, v in counts.items()
    }


def _class_table(labels: np.ndarray, weights: np.ndarray | None = None) -> dict:
    counts = np.bincount(labels.astype(np.int64), weights=weights, minlength=NUM_CLASSES).astype(
        np.int64
    )
    total = int(counts.sum())
    return {
        "returns": total,
        "classes": {
            name: {
                "id": i,
                "returns": int(counts[i]),
                "percent": round(100.0 * counts[i] / total, 2) if total else 0.0,
            }
            for i, name in enumerate(CLASS_NAMES)
        },
    }


def dataset_summary(df: pl.DataFrame) -> dict:
    """Per-class returns and % in total and per recording, and counts by label source."""
    summary = {"total": _class_table(df["label"].to_numpy())}
    per_rec = df.group_by("recording", "label").len()
    summary["recordings"] = {}
    for rec in sorted(per_rec["recording"].unique().to_list()):
        part = per_rec.filter(pl.col("recording") == rec)
        summary["recordings"][rec] = _class_table(part["label"].to_numpy(), part["len"].to_numpy())
    per_src = df.group_by("label_source", "label").len()
    summary["label_sources"], summary["label_sources_by_class"] = {}, {}
    for s in LABEL_SOURCES:
        part = per_src.filter(pl.col("label_source") == s)
        c = np.zeros(NUM_CLASSES, dtype=np.int64)
        np.add.at(c, part["label"].to_numpy().astype(np.int64), part["len"].to_numpy())
        summary["label_sources"][s] = int(c.sum())
        summary["label_sources_by_class"][s] = {
            name: int(c[i]) for i, name in enumerate(CLASS_NAMES)
        }
    return summary


def dataset_counts(df: pl.DataFrame) -> dict:
    """What dataset_summary needs, as additive counts (each recording's merge_labels writes one
    per recording, merge_labels_report sums them: ``add_counts``)."""
    per_rec = df.group_by("recording", "label").len()
    recs = {}
    for rec in sorted(per_rec["recording"].unique().to_list()):
        part = per_rec.filter(pl.col("recording") == rec)
        c = np.zeros(NUM_CLASSES, dtype=np.int64)
        np.add.at(c, part["label"].to_numpy().astype(np.int64), part["len"].to_numpy())
        recs[rec] = c.tolist()
    per_src = df.group_by("label_source", "label").len()
    sources = {}
    for s in LABEL_SOURCES:
        part = per_src.filter(pl.col("label_source") == s)
        c = np.zeros(NUM_CLASSES, dtype=np.int64)
        np.add.at(c, part["label"].to_numpy().astype(np.int64), part["len"].to_numpy())
        sources[s] = c.tolist()
    return {"recordings": recs, "label_sources": sources}


def dataset_from_counts(counts: dict) -> dict:
    """dataset_summary from (summed) dataset_counts: the same dict."""
    classes = np.arange(NUM_CLASSES)
    recs = counts["recordings"]
    total = np.sum([recs[r] for r in recs], axis=0) if recs else np.zeros(NUM_CLASSES)
    summary = {"total": _class_table(classes, np.asarray(total, dtype=np.float64))}
    summary["recordings"] = {
        r: _class_table(classes, np.asarray(recs[r], dtype=np.float64)) for r in sorted(recs)
    }
    summary["label_sources"], summary["label_sources_by_class"] = {}, {}
    for s in LABEL_SOURCES:
        c = counts["label_sources"][s]
        summary["label_sources"][s] = int(sum(c))
        summary["label_sources_by_class"][s] = {
            name: int(c[i]) for i, name in enumerate(CLASS_NAMES)
        }
    return summary


def quality_counts(df: pl.DataFrame) -> dict:
    """What quality_summary needs, as additive counts: per labeller a (pred + 1) x truth
    table (row 0: no label), the final labels' confusion, the returns without truth."""
    has_truth = df["truth"].is_not_null()
    scored = df.filter(has_truth)
    truth = scored["truth"].to_numpy().astype(np.int64)
    out: dict = {"returns_without_truth": int((~has_truth).sum()), "sources": {}}
    for s in LABELLERS:
        pred = scored[f"label_{s}"].fill_null(-1).to_numpy().astype(np.int64)
        t = np.zeros((NUM_CLASSES + 1, NUM_CLASSES), dtype=np.int64)
        np.add.at(t, (pred + 1, truth), 1)
        out["sources"][s] = t.tolist()
    final = scored["label"].to_numpy().astype(np.int64)
    conf = np.zeros((NUM_CLASSES, NUM_CLASSES), dtype=np.int64)
    np.add.at(conf, (truth, final), 1)
    out["final"] = conf.tolist()
    ghosts = ghost_counts(df)
    if ghosts is not None:
        out["ghosts"] = ghosts
    return out


def add_counts(a, b):
    """Element-wise sum of two nested count structures (dicts of lists of ints)."""
    if isinstance(a, dict):
        return {k: add_counts(a[k], b[k]) if k in b else a[k] for k in a} | {
            k: v for k, v in b.items() if k not in a
        }
    if isinstance(a, list):
        return [add_counts(x, y) for x, y in zip(a, b, strict=True)]
    return a + b


def _prf_counts(table: np.ndarray, truth_n: np.ndarray, cls: int, labelled: bool) -> dict:
    """_prf from a pred x truth count table (rows: predicted class ids)."""
    p_n = int(table[cls].sum())
    tp = int(table[cls, cls])
    out = {"labelled": p_n} if labelled else {}
    # np.float64's round, as _prf's (it may differ from Python's in the last digit)
    out["precision"] = round(np.float64(tp) / np.int64(p_n), 5) if p_n else None
    out["recall"] = round(np.float64(tp) / np.int64(truth_n[cls]), 5) if truth_n[cls] else None
    return out


def quality_from_counts(counts: dict) -> dict:
    """quality_summary from (summed) quality_counts: the same dict."""
    conf = np.asarray(counts["final"], dtype=np.int64).reshape(NUM_CLASSES, NUM_CLASSES)
    truth_n = conf.sum(axis=1)
    n = int(truth_n.sum())
    out: dict = {
        "truth_available": 1,
        "returns_scored": n,
        "returns_without_truth": int(counts["returns_without_truth"]),
        "truth_returns_per_class": truth_n.tolist(),
    }
    for s in LABELLERS:
        t = np.asarray(counts["sources"][s], dtype=np.int64).reshape(NUM_CLASSES + 1, NUM_CLASSES)
        labelled = t[1:]
        classes = [c for c in range(NUM_CLASSES) if labelled[c].sum() > 0]
        out[s] = {CLASS_NAMES[c]: _prf_counts(labelled, truth_n, c, True) for c in classes}
    final_t = conf.T  # rows: final label, columns: truth
    out["final"] = {
        "accuracy": round(int(np.trace(conf)) / n, 5) if n else None,
        **{
            name: _prf_counts(final_t, truth_n, i, labelled=False)
            for i, name in enumerate(CLASS_NAMES)
        },
    }
    out["confusion"] = {"classes": list(CLASS_NAMES), "rows_truth_cols_final": conf.tolist()}
    if "ghosts" in counts:
        out["ghosts"] = ghost_summary(counts["ghosts"])
    return out


def _table_rows(t: dict) -> list[str]:
    rows = [
        f"| {CLASS_DISPLAY[n]} | {v['id']} | {v['returns']} | {v['percent']:.2f} |"
        if v["returns"]
        else f"| {CLASS_DISPLAY[n]} | {v['id']} | not present | - |"
        for n, v in t["classes"].items()
    ]
    rows.append(f"| Total | | {t['returns']} | 100 |")
    return rows


def dataset_markdown(s: dict) -> str:
    head = ["| Class | id | Number of returns | % |", "|---|---:|---:|---:|"]
    lines = [
        "# Labelled dataset",
        "",
        "The paper's Table 3 for this campaign (ids are 0-based "
        "here; the paper numbers them from 1).",
        "",
        "## Total",
        "",
        *head,
        *_table_rows(s["total"]),
        "",
        "## Label sources",
        "",
        "| source | returns | " + " | ".join(CLASS_NAMES) + " |",
        "|---|---:|" + "---:|" * NUM_CLASSES,
    ]
    for src, n in s["label_sources"].items():
        per = s["label_sources_by_class"][src]
        lines.append(f"| {src} | {n} | " + " | ".join(str(per[c]) for c in CLASS_NAMES) + " |")
    if "conflicts" in s:
        lines += [
            "",
            "## Conflicts between sources (both label a return, different classes)",
            "",
            "| sources | conflicts | agreements |",
            "|---|---:|---:|",
        ]
        for pair, n in s["conflicts"].items():
            lines.append(f"| {pair.replace('|', ' vs ')} | {n} | {s['agreements'][pair]} |")
        lines += ["", f"Precedence: {', '.join(s['precedence'])} (then the default class)."]
    if s.get("manual_box_files"):
        lines += [
            "",
            "## Manual boxes (labels/<recording>.boxes.yaml)",
            "",
            "| recording | box | class | frame | returns labelled | inside | overridden |",
            "|---|---:|---|---|---:|---:|---:|",
        ]
        for rec, f in s["manual_box_files"].items():
            for b in f["boxes"]:
                lines.append(
                    f"| {rec} | {b['box']} | {b['class']} | {b['frame']} | {b['returns']} | "
                    f"{b['inside']} | {b['overridden']} |"
                )
        lines += ["", *[f"Warning: {w}" for w in s.get("warnings", [])]]
    if s.get("returns_without_position") is not None:
        lines += [
            "",
            f"Returns without a synchronised position (e, n, u null): "
            f"{s['returns_without_position']}.",
        ]
    lines += [
        "",
        "## Per recording (returns, and % of the recording)",
        "",
        "| recording | returns | " + " | ".join(CLASS_DISPLAY[c] for c in CLASS_NAMES) + " |",
        "|---|---:|" + "---:|" * NUM_CLASSES,
    ]
    for rec, t in s["recordings"].items():
        cells = [f"{v['returns']} ({v['percent']:.1f} %)" for v in t["classes"].values()]
        lines.append(f"| {rec} | {t['returns']} | " + " | ".join(cells) + " |")
    return "\n".join(lines).rstrip() + "\n"


def _prf(pred: np.ndarray, truth: np.ndarray, cls: int, labelled: bool = True) -> dict:
    p = pred == cls
    t = truth == cls
    tp = int((p & t).sum())
    out = {"labelled": int(p.sum())} if labelled else {}
    out["precision"] = round(tp / p.sum(), 5) if p.any() else None
    out["recall"] = round(tp / t.sum(), 5) if t.any() else None
    return out


def quality_summary(df: pl.DataFrame) -> dict:
    """Precision/recall of each source against the truth; final-label confusion."""
    has_truth = df["truth"].is_not_null()
    scored = df.filter(has_truth)
    truth = scored["truth"].to_numpy().astype(np.int64)
    # Only scalars that a user sweeps over are dicts (DVC shows each as a column); the
    # counts per class and the confusion are lists, which `dvc exp show` leaves out.
    out: dict = {
        "truth_available": 1,
        "returns_scored": scored.height,
        "returns_without_truth": int((~has_truth).sum()),
        "truth_returns_per_class": np.bincount(truth, minlength=NUM_CLASSES).tolist(),
    }
    for s in LABELLERS:
        col = scored[f"label_{s}"]
        pred = col.fill_null(-1).to_numpy().astype(np.int64)
        classes = sorted(set(np.unique(pred[pred >= 0]).tolist()))
        out[s] = {CLASS_NAMES[c]: _prf(pred, truth, c) for c in classes}
    final = scored["label"].to_numpy().astype(np.int64)
    conf = np.zeros((NUM_CLASSES, NUM_CLASSES), dtype=np.int64)
    np.add.at(conf, (truth, final), 1)
    out["final"] = {
        "accuracy": round(float((final == truth).mean()), 5) if truth.size else None,
        **{name: _prf(final, truth, i, labelled=False) for i, name in enumerate(CLASS_NAMES)},
    }
    # Rows are the truth, columns the final label; a list so `dvc exp show` keeps one column.
    out["confusion"] = {"classes": list(CLASS_NAMES), "rows_truth_cols_final": conf.tolist()}
    ghosts = ghost_counts(df)
    if ghosts is not None:
        out["ghosts"] = ghost_summary(ghosts)
    return out


def quality_markdown(q: dict) -> str:
    if not q.get("truth_available"):
        return "# Label quality\n\nThis campaign has no `truth/` folder: nothing to score.\n"
    lines = [
        "# Label quality against the simulator's truth",
        "",
        f"Returns scored: {q['returns_scored']} (without truth: {q['returns_without_truth']}).",
        "",
        "## Each labelling source",
        "",
        "| source | class | labelled | truth | precision | recall |",
        "|---|---|---:|---:|---:|---:|",
    ]
    fmt = lambda v: "-" if v is None else f"{v:.4f}"  # noqa: E731
    n_truth = dict(zip(CLASS_NAMES, q["truth_returns_per_class"]))
    for s in LABELLERS:
        for c, m in q[s].items():
            lines.append(
                f"| {s} | {c} | {m['labelled']} | {n_truth[c]} | {fmt(m['precision'])} | "
                f"{fmt(m['recall'])} |"
            )
    f = q["final"]
    lines += [
        "",
        f"## Final labels: accuracy {fmt(f['accuracy'])}",
        "",
        "| class | labelled | truth | precision | recall |",
        "|---|---:|---:|---:|---:|",
    ]
    for c in CLASS_NAMES:
        m = f[c]
        n_final = sum(row[CLASS_NAMES.index(c)] for row in q["confusion"]["rows_truth_cols_final"])
        lines.append(
            f"| {c} | {n_final} | {n_truth[c]} | {fmt(m['precision'])} | {fmt(m['recall'])} |"
        )
    lines += [
        "",
        "## Confusion (rows: truth, columns: final label)",
        "",
        "| truth \\ final | " + " | ".join(CLASS_NAMES) + " |",
        "|---|" + "---:|" * NUM_CLASSES,
    ]
    for name, row in zip(CLASS_NAMES, q["confusion"]["rows_truth_cols_final"]):
        lines.append(f"| {name} | " + " | ".join(str(v) for v in row) + " |")
    if q.get("ghosts"):
        lines += [
            "",
            "## Ghosts (the simulator's multipath and sidelobe returns, truth: ground)",
            "",
            "Labelled as real data would be: outside every gate and box they are ground; inside",
            "the GPS gate or the airplane region they take the target's class.",
            "",
            "| ghost | returns | " + " | ".join(CLASS_NAMES) + " |",
            "|---|---:|" + "---:|" * NUM_CLASSES,
        ]
        for kind, g in q["ghosts"].items():
            cells = " | ".join(str(g[f"labelled_{c}"]) for c in CLASS_NAMES)
            lines.append(f"| {kind} | {g['returns']} | {cells} |")
    return "\n".join(lines) + "\n"
