"""Stage `shortcuts`: the shortcut report (pipeline.core.evaluation.shortcuts).

Reads the campaign's labelled returns (processed/labeled/points) and their derived inputs
(processed/extra_inputs), and the labelled returns of every unseen campaign of `generalise`
(processed/generalise/seed<N>/processed/labeled/points: other flights at the training
airfield; processed/generalise/site<N>/...: other airfields, where the memoriser should do
no better than the class prior).

Outputs: reports/data/shortcuts.json and reports/data/shortcuts.md.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.files import check_complete, write_json, write_text
from pipeline.core.base.schema import FEATURES
from pipeline.core.evaluation.shortcuts import (
    infra_vs_ground_auc,
    input_distributions,
    markdown,
    memoriser,
)


def _labelled(root, recordings) -> pl.DataFrame:
    files = [root / paths.per_recording(paths.LABELED_POINTS_FILE, r) for r in recordings]
    return pl.concat(
        [
            pl.read_parquet(f, columns=["e", "n", "u", "label", *FEATURES])
            for f in files
            if f.is_file()
        ]
    )


def run(ctx: StageContext) -> None:
    recs = list(ctx.params.data.recordings)
    check_complete(ctx.path(paths.LABELED_POINTS), "merge_labels")
    pts = _labelled(ctx.path("."), recs)
    extra = pl.concat(
        [pl.read_parquet(ctx.path(paths.per_recording(paths.EXTRA_INPUTS_FILE, r))) for r in recs]
    )
    labels = pts["label"].to_numpy().astype(np.int64)
    inputs = {c: pts[c].to_numpy() for c in FEATURES}
    inputs.update({c: extra[c].to_numpy() for c in extra.columns if c not in ("stamp_ns", "point")})
    pose = pts.select(pl.all_horizontal(pl.col("e", "n", "u").is_not_null())).to_series().to_numpy()
    enu = pts.filter(pl.Series(pose)).select("e", "n", "u").to_numpy()
    train_labels = labels[pose]
    mem = {}
    g = ctx.params.generalise
    unseen_roots = {f"seed{s}": paths.generalise_root(s) for s in g.seeds}
    unseen_roots |= {f"site{s}": paths.site_root(s) for s in g.sites}
    for key, root in unseen_roots.items():
        folder = ctx.path(root) / paths.LABELED_POINTS
        files = sorted(folder.glob("*.parquet"))
        unseen = pl.concat([pl.read_parquet(f, columns=["e", "n", "u", "label"]) for f in files])
        unseen = unseen.drop_nulls(["e", "n", "u"])
        mem[key] = memoriser(
            enu,
            train_labels,
            unseen.select("e", "n", "u").to_numpy(),
            unseen["label"].to_numpy().astype(np.int64),
        )
    rep = {
        "campaign": str(ctx.params.data.campaign),
        "returns": int(labels.size),
        "returns_with_pose": int(pose.sum()),
        "auc_infrastructure_vs_ground": infra_vs_ground_auc(inputs, labels),
        "memoriser": mem,
        "distributions": input_distributions(inputs, labels),
    }
    write_json(rep, ctx.path(paths.SHORTCUTS_JSON))
    write_text(markdown(rep), ctx.path(paths.SHORTCUTS_MD))
    a = rep["auc_infrastructure_vs_ground"]
    print(
        "shortcuts: AUC infra vs ground "
        + ", ".join(f"{k} {v['auc']}" for k, v in a.items())
        + "; memoriser "
        + ", ".join(f"{k} {v['accuracy']} (prior {v['class_prior']})" for k, v in mem.items())
    )


def main(argv: list[str] | None = None) -> None:
    stage_main("shortcuts", __doc__, run, argv)


if __name__ == "__main__":
    main()
