"""Stage `simulate`: write a simulated campaign in the real formats (DATA_FORMATS.md).

Reads the `simulate` section of params.yaml, validates it before anything is written, then
writes `simulate.out` (default raw/simulated) with pipeline.core.simulator.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline.core.params import ParamsError, load_params
from pipeline.core.simulator.simulation import SimulateError, check_params, simulate


def main() -> None:
    try:
        p = load_params().simulate
        check_params(p)
    except (ParamsError, SimulateError) as exc:
        sys.exit(f"simulate: {exc}")
    rep = simulate(p, Path(p.out))
    print(
        f"simulate: {len(rep['recordings'])} recordings, {rep['returns']} returns, "
        f"{rep['flight_s']:.0f} s of flight -> {p.out}"
    )
    for c, v in rep["shares_pct"].items():
        print(f"  {c:15s} {rep['counts'][c]:8d}  {v:6.2f} %")
    print(
        f"  non-empty 200 ms windows {rep['windows_nonempty']}; range p99 {rep['range_p99_m']}; "
        f"median power {rep['median_power_db']}"
    )


if __name__ == "__main__":
    main()
