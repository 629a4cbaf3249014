"""Stage `generalise_simulate`: an unseen campaign, simulated with another seed.

The campaign of `simulate` with `simulate.seed` replaced by `--seed` (one of
`generalise.seeds`: new tracks, new clutter) and its flight time scaled by
`generalise.duration_scale` (on top of `simulate.duration_scale`), written to
raw/generalise/seed<N> in the real formats. The labelling chain then runs on it unchanged
(`python -m pipeline.stages.ingest --campaign raw/generalise/seed<N> --out-root
processed/generalise/seed<N>`, ... merge_labels) and `generalise` scores the trained models on
every return of it. The simulator itself is the `simulate` stage's (pipeline.core.simulator).

    python -m pipeline.stages.generalise_simulate --seed 1
"""

from __future__ import annotations

import argparse

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.simulator.simulation import check_params, simulate


def run(ctx: StageContext) -> None:
    seed = ctx.args.seed
    g = ctx.params.generalise
    if seed not in g.seeds:
        raise ValueError(f"--seed {seed} is not one of `generalise.seeds` {g.seeds}")
    base = ctx.params.simulate
    p = base.model_copy(
        update={
            "seed": seed,
            "out": paths.generalise_campaign(seed),
            "duration_scale": base.duration_scale * g.duration_scale,
        }
    )
    check_params(p)  # before anything is written
    out = ctx.path(p.out)
    rep = simulate(p, out)
    print(
        f"generalise_simulate: seed {seed}, profile {p.profile}, duration_scale "
        f"{p.duration_scale:g}: {len(rep['recordings'])} recordings, {rep['returns']} returns, "
        f"{rep['flight_s']:.0f} s of flight -> {out}"
    )


def _args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--seed", type=int, required=True, help="one of generalise.seeds")


def main(argv: list[str] | None = None) -> None:
    stage_main("generalise_simulate", __doc__, run, argv, add_arguments=_args)


if __name__ == "__main__":
    main()
