"""Stage `simulate`: write a simulated campaign in the real formats (DATA_FORMATS.md).

Reads the `simulate` section of params.yaml, validates it before anything is written, then
writes `simulate.out` (default raw/simulated) with pipeline.core.simulator.
"""

from __future__ import annotations

from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.simulator.simulation import check_params, simulate


def run(ctx: StageContext) -> None:
    p = ctx.params.simulate
    check_params(p)  # before anything is written
    out = ctx.path(p.out)
    rep = simulate(p, out)
    print(
        f"simulate: {len(rep['recordings'])} recordings, {rep['returns']} returns, "
        f"{rep['flight_s']:.0f} s of flight -> {out}"
    )
    for c, v in rep["shares_pct"].items():
        print(f"  {c:15s} {rep['counts'][c]:8d}  {v:6.2f} %")
    print(
        f"  non-empty 200 ms windows {rep['windows_nonempty']}; range p99 {rep['range_p99_m']}; "
        f"median power {rep['median_power_db']}"
    )


def main(argv: list[str] | None = None) -> None:
    stage_main("simulate", __doc__, run, argv)


if __name__ == "__main__":
    main()
