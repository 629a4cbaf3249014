"""What a model could learn without learning radar: the shortcut report.

- Per class, the distribution (5/25/50/75/95th percentiles) of each input, the paper's five
  (radar frame) and the derived ones (pipeline.core.dataset.features), over the campaign's labelled
  returns.
- Per input alone, the AUC for infrastructure against ground (infrastructure the positive
  class; 0.5 is no separation, 0 or 1 a perfect one; `separation` = max(AUC, 1 - AUC)).
- A nearest-neighbour memoriser: every return of an unseen campaign takes the label of the
  nearest labelled return of the training campaign in ENU position (e, n, u), no model and no
  radar at all. Scored on each unseen campaign against its labels: accuracy, and accuracy on
  its ground and infrastructure returns, beside the class prior (the share of the commonest
  class) of the same returns. Where the memoriser beats the prior, the unseen campaign shares
  the training campaign's layout, and a score there can be memorisation: at the training
  airfield (seed<N>) it does; at another airfield (site<N>) it must not.
"""

from __future__ import annotations

import numpy as np

from pipeline.core.base.schema import CLASS_IDS, CLASS_NAMES, FEATURES

PERCENTILES = (5, 25, 50, 75, 95)


def auc(pos: np.ndarray, neg: np.ndarray) -> float | None:
    """Mann-Whitney AUC of scores pos against neg (ties count half); None if one is empty."""
    from scipy.stats import rankdata

    if pos.size == 0 or neg.size == 0:
        return None
    r = rankdata(np.concatenate([pos, neg]))
    return float((r[: pos.size].sum() - pos.size * (pos.size + 1) / 2) / (pos.size * neg.size))


def input_distributions(inputs: dict[str, np.ndarray], labels: np.ndarray) -> dict:
    """Per input and class: count and percentiles (rounded to 1e-4)."""
    out: dict = {}
    for name, v in inputs.items():
        out[name] = {}
        for i, c in enumerate(CLASS_NAMES):
            x = v[labels == i]
            out[name][c] = {
                "returns": int(x.size),
                **{
                    f"p{p}": (round(float(q), 4) if x.size else None)
                    for p, q in zip(
                        PERCENTILES, np.percentile(x, PERCENTILES) if x.size else [0] * 5
                    )
                },
            }
    return out


def infra_vs_ground_auc(inputs: dict[str, np.ndarray], labels: np.ndarray) -> dict:
    inf, gnd = labels == CLASS_IDS["infrastructure"], labels == CLASS_IDS["ground"]
    out = {}
    for name, v in inputs.items():
        a = auc(v[inf].astype(np.float64), v[gnd].astype(np.float64))
        out[name] = {
            "auc": None if a is None else round(a, 4),
            "separation": None if a is None else round(max(a, 1.0 - a), 4),
        }
    return out


def memoriser(train_enu: np.ndarray, train_labels: np.ndarray, enu: np.ndarray, labels):
    """1-nearest-neighbour labels from the training positions, scored against ``labels``."""
    from scipy.spatial import cKDTree

    _, idx = cKDTree(train_enu).query(enu, k=1, workers=-1)
    pred = train_labels[idx]
    gi = np.isin(labels, [CLASS_IDS["ground"], CLASS_IDS["infrastructure"]])
    counts = np.bincount(labels, minlength=len(CLASS_NAMES))
    gi_counts = counts[[CLASS_IDS["ground"], CLASS_IDS["infrastructure"]]]
    r = lambda x: round(float(x), 4)  # noqa: E731
    return {
        "returns": int(labels.size),
        "accuracy": r(np.mean(pred == labels)) if labels.size else None,
        "class_prior": r(counts.max() / labels.size) if labels.size else None,
        "ground_infrastructure_returns": int(gi.sum()),
        "ground_infrastructure_accuracy": r(np.mean(pred[gi] == labels[gi])) if gi.any() else None,
        "ground_infrastructure_prior": r(gi_counts.max() / gi.sum()) if gi.any() else None,
        "infrastructure_recall": (
            r(np.mean(pred[labels == CLASS_IDS["infrastructure"]] == CLASS_IDS["infrastructure"]))
            if counts[CLASS_IDS["infrastructure"]]
            else None
        ),
    }


def markdown(rep: dict) -> str:
    lines = [
        "# Shortcuts: what separates the classes without radar",
        "",
        f"Training campaign: `{rep['campaign']}`, {rep['returns']} labelled returns "
        f"({rep['returns_with_pose']} with a host pose).",
        "",
        "## Each input alone: infrastructure against ground",
        "",
        "AUC with infrastructure the positive class; separation = max(AUC, 1 - AUC).",
        "",
        "| input | AUC | separation |",
        "|---|---:|---:|",
    ]
    fmt = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
    for name, a in rep["auc_infrastructure_vs_ground"].items():
        lines.append(f"| {name} | {fmt(a['auc'])} | {fmt(a['separation'])} |")
    lines += [
        "",
        "## Nearest-neighbour memoriser on the unseen campaigns",
        "",
        "Each unseen return labelled as the nearest training return in ENU position. "
        "`seed<N>`: other flights at the training airfield (a memoriser above the prior "
        "there is what a model can learn of the layout); `site<N>`: other airfields, where "
        "it should do no better than the class prior.",
        "",
        "| campaign | returns | accuracy | class prior | ground+infra accuracy | "
        "ground+infra prior | infrastructure recall |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for key, m in rep["memoriser"].items():
        lines.append(
            f"| {key} | {m['returns']} | {fmt(m['accuracy'])} | {fmt(m['class_prior'])} | "
            f"{fmt(m['ground_infrastructure_accuracy'])} | "
            f"{fmt(m['ground_infrastructure_prior'])} | {fmt(m['infrastructure_recall'])} |"
        )
    lines += ["", "## Distribution of each input per class (median [5th, 95th percentile])", ""]
    lines.append("| input | " + " | ".join(CLASS_NAMES) + " |")
    lines.append("|---|" + "---|" * len(CLASS_NAMES))
    for name, per in rep["distributions"].items():
        cells = [
            "-" if d["returns"] == 0 else f"{d['p50']:.3g} [{d['p5']:.3g}, {d['p95']:.3g}]"
            for d in per.values()
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


__all__ = ["FEATURES", "auc", "infra_vs_ground_auc", "input_distributions", "markdown", "memoriser"]
