"""Stage `generalise_simulate`: an unseen campaign, simulated with another seed or at another site.

`--seed N` (one of `generalise.seeds`): the campaign of `simulate` with `simulate.seed`
replaced by N (new tracks, new clutter, the same airfield), written to raw/generalise/seed<N>.
`--site N` (one of `generalise.sites`): the campaign at another airfield, `simulate.site` = N
(pipeline.core.simulator.site), with new flights too (seed SITE_FLIGHT_SEED_BASE + N),
written to raw/generalise/site<N>. Either way the flight time is scaled by
`generalise.duration_scale` (on top of `simulate.duration_scale`) and the files are in the
real formats. The labelling chain then runs on it unchanged (`python -m
pipeline.stages.ingest --campaign raw/generalise/seed<N> --out-root
processed/generalise/seed<N>`, ... merge_labels) and `generalise` scores the trained models on
every return of it. The simulator itself is the `simulate` stage's (pipeline.core.simulator).

    python -m pipeline.stages.generalise_simulate --seed 1
    python -m pipeline.stages.generalise_simulate --site 2
"""

from __future__ import annotations

import argparse

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.params import SITE_FLIGHT_SEED_BASE
from pipeline.core.simulator.simulation import check_params, simulate


def run(ctx: StageContext) -> None:
    g = ctx.params.generalise
    base = ctx.params.simulate
    if (ctx.args.seed is None) == (ctx.args.site is None):
        raise ValueError("give one of --seed (generalise.seeds) or --site (generalise.sites)")
    if ctx.args.seed is not None:
        seed, site = ctx.args.seed, base.site
        if seed not in g.seeds:
            raise ValueError(f"--seed {seed} is not one of `generalise.seeds` {g.seeds}")
        out, what = paths.generalise_campaign(seed), f"seed {seed}"
    else:
        site = ctx.args.site
        if site not in g.sites:
            raise ValueError(f"--site {site} is not one of `generalise.sites` {g.sites}")
        seed = SITE_FLIGHT_SEED_BASE + site
        out, what = paths.site_campaign(site), f"site {site} (flight seed {seed})"
    p = base.model_copy(
        update={
            "seed": seed,
            "site": site,
            "out": out,
            "duration_scale": base.duration_scale * g.duration_scale,
        }
    )
    check_params(p)  # before anything is written
    out = ctx.path(p.out)
    rep = simulate(p, out)
    print(
        f"generalise_simulate: {what}, profile {p.profile}, duration_scale "
        f"{p.duration_scale:g}: {len(rep['recordings'])} recordings, {rep['returns']} returns, "
        f"{rep['flight_s']:.0f} s of flight -> {out}"
    )


def _args(ap: argparse.ArgumentParser) -> None:
    which = ap.add_mutually_exclusive_group(required=True)
    which.add_argument("--seed", type=int, help="one of generalise.seeds (unseen flights)")
    which.add_argument("--site", type=int, help="one of generalise.sites (unseen airfield)")


def main(argv: list[str] | None = None) -> None:
    stage_main("generalise_simulate", __doc__, run, argv, add_arguments=_args)


if __name__ == "__main__":
    main()
