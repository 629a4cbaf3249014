"""Stage `generalise`: the trained models scored, without retraining, on unseen flights and
unseen airfields.

For every seed of `generalise.seeds` (and every site of `generalise.sites`), the campaign
`generalise_simulate` wrote to raw/generalise/seed<N> (site<N>) and the labelling chain
labelled under processed/generalise/seed<N> (site<N>; the stage modules ingest ..
merge_labels run with --campaign / --out-root), and every campaign of
`generalise.campaigns` labelled under processed/generalise/<folder>, is cut into the
models' windows and every one of its returns is scored exactly once (all_returns packing,
as val_all), with the window parameters and the feature scale of
processed/windows/meta.json (= every model's meta.json, checked): nothing is refitted on the
unseen data. A model trained on more than the paper's inputs (`train.features`) gets the
extras computed from the unseen campaign's own synchronised flight log
(processed/generalise/seed<N>/processed/sync/points), scaled by extra_meta.json.
Per model: per campaign, and pooled per protocol (one confusion matrix summed over its
campaigns): `pooled` over the unseen flights and the user's campaigns (protocol
`generalisation`), `unseen_site` over the other airfields.

Outputs (reports/generalisation/): report.md, metrics.json (per model pooled and per
campaign, with the confusion matrices, the counts and each model's content hash),
per_class.csv, figures/confusion_<model>_<seed<N>|site<N>|pooled|unseen_site>.png. evaluate
copies the pooled headlines into reports/metrics.json as `<model>.generalisation` and
`<model>.unseen_site`.
"""

from __future__ import annotations

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.files import check_complete, output_dir, output_file, write_json, write_text
from pipeline.core.base.registry import EVALUATED_MODELS
from pipeline.core.dataset.samples import load_window_meta
from pipeline.core.evaluation.generalise import (
    metrics_dict,
    off_markdown,
    per_class_table,
    pooled_cm,
    protocol_groups,
    report_markdown,
    result_for_figure,
    score_unseen,
)
from pipeline.core.figures.evaluate import plot_confusion
from pipeline.core.learning.model_io import load_model


def run(ctx: StageContext) -> None:
    g = ctx.params.generalise
    profile = ctx.params.simulate.profile
    if not g.seeds and not g.sites and not g.campaigns:
        why = (
            "generalise.seeds, generalise.sites and generalise.campaigns are empty "
            "(generalise is off)"
        )
        with output_dir(ctx.path(paths.GENERALISATION), "generalise") as out:
            off = {"protocol": "generalisation", "run": False, "why": why}
            empty = {"seeds": [], "sites": [], "campaigns": [], "models": {}}
            write_json({**off, **empty}, out / "metrics.json")
            write_text(off_markdown(why), out / "report.md")
        print(f"generalise: not run: {why}")
        return
    meta = load_window_meta(output_file(ctx.path(paths.WINDOWS_META), "window"))
    models, hashes = {}, {}
    for name in EVALUATED_MODELS:
        d = ctx.path(paths.model_dir(name))
        hashes[name] = check_complete(d)["content_sha256"]  # names train / train_baselines
        models[name] = load_model(d)
    # models on more than the paper's inputs: the campaign's extras from its own flight log,
    # scaled by the training scale (processed/windows/extra_meta.json)
    campaigns = score_unseen(
        models,
        {seed: ctx.path(paths.generalise_root(seed)) for seed in g.seeds}
        | {c: ctx.path(paths.unseen_root(c)) for c in g.campaigns},
        meta,
        ctx.path(paths.WINDOWS_EXTRA_META),
        site_roots={site: ctx.path(paths.site_root(site)) for site in g.sites},
    )
    kinds = {n: m.kind for n, m in models.items()}
    groups = protocol_groups(campaigns)
    setup = {
        "profile": profile,
        "duration_scale": ctx.params.simulate.duration_scale * g.duration_scale,
    }
    with output_dir(ctx.path(paths.GENERALISATION), "generalise") as out:
        figures = {}
        for name, kind in kinds.items():
            cms = {c.key: (c.scored[name].cm, f"unseen {c.key}") for c in campaigns}
            for key, members in groups.items():
                cms[key] = (pooled_cm(members, name), f"{key} {[c.key for c in members]}")
            for key, (cm, label) in cms.items():
                rel = f"figures/confusion_{name}_{key}.png"
                plot_confusion(result_for_figure(name, kind, cm, label), out / rel, protocol=label)
                figures[(name, key)] = rel
        write_json(metrics_dict(campaigns, kinds, hashes, meta, setup), out / "metrics.json")
        per_class_table(campaigns, list(kinds)).write_csv(out / "per_class.csv", float_precision=6)
        write_text(report_markdown(campaigns, kinds, setup, meta, figures), out / "report.md")
    for key, members in groups.items():
        for name in kinds:
            cm = pooled_cm(members, name)
            tp, total = int(cm.trace()), int(cm.sum())
            print(f"generalise: {name} {key} accuracy {tp / total:.4f} ({total} returns)")


def main(argv: list[str] | None = None) -> None:
    stage_main("generalise", __doc__, run, argv)


if __name__ == "__main__":
    main()
