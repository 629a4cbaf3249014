"""Wall time of the `paper` simulation profile (target <= 60 s on the 2-core dev machine).

    .venv/bin/python bench/bench_simulate.py [--profile paper] [--seed 0]

Prints the wall time and the campaign statistics the issue asks for (class shares, returns,
non-empty 200 ms windows, range percentiles, median power).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from pipeline.core.base.params import SimulateParams
from pipeline.core.simulator.simulation import simulate

PAPER_SHARES = {
    "ground": 70.16,
    "m300": 13.68,
    "airplane": 0.14,
    "mini": 1.58,
    "infrastructure": 14.45,
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        rep = simulate(
            SimulateParams(profile=a.profile, seed=a.seed), Path(tmp) / "simulated", progress=False
        )
        wall = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in (Path(tmp) / "simulated").rglob("*") if p.is_file())
    print(
        f"profile {a.profile} seed {a.seed}: wall {wall:.1f} s (target <= 60 s), "
        f"{size / 1e6:.1f} MB written"
    )
    print(
        f"recordings {len(rep['recordings'])}, flight {rep['flight_s'] / 3600:.2f} h, "
        f"returns {rep['returns']}, non-empty 200 ms windows {rep['windows_nonempty']}"
    )
    for c, share in rep["shares_pct"].items():
        ref = PAPER_SHARES[c]
        print(
            f"  {c:15s} {rep['counts'][c]:8d} {share:6.2f} %  "
            f"(paper {ref:5.2f} %, rel {share / ref - 1:+.1%})"
        )
    print(f"range p99 (m): { ({k: round(v, 1) for k, v in rep['range_p99_m'].items()}) }")
    print(f"median power (dB): { ({k: round(v, 1) for k, v in rep['median_power_db'].items()}) }")


if __name__ == "__main__":
    main()
