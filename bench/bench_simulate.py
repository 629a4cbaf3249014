"""Wall time of the `paper` simulation profile (target <= 60 s on the 2-core dev machine).

    python bench/bench_simulate.py [--profile paper] [--seed 0]

Prints the wall time and the campaign statistics (class shares against the paper's, returns,
non-empty 200 ms windows, range percentiles, median power) and writes them to
bench/results/bench_simulate.json.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import _common

PAPER_SHARES = {
    "ground": 70.16,
    "m300": 13.68,
    "airplane": 0.14,
    "mini": 1.58,
    "infrastructure": 14.45,
}


def main() -> None:
    ap = _common.parser("bench_simulate", __doc__)
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    run = _common.Run("bench_simulate", a)
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        rep = _common.simulated_campaign(Path(tmp) / "simulated", a.profile, a.seed)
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
    run.row(
        profile=a.profile,
        seed=a.seed,
        wall_s=round(wall, 1),
        mb=round(size / 1e6, 1),
        recordings=len(rep["recordings"]),
        flight_h=round(rep["flight_s"] / 3600, 2),
        returns=rep["returns"],
        windows=rep["windows_nonempty"],
        shares_pct={c: round(v, 2) for c, v in rep["shares_pct"].items()},
    )
    run.finish(
        {
            "profile": "profile",
            "wall_s": "wall s",
            "mb": "MB written",
            "recordings": "recordings",
            "flight_h": "flight h",
            "returns": "returns",
            "windows": "non-empty windows",
        },
        note="Target: <= 60 s for the paper profile on a 2-core machine.",
    )


if __name__ == "__main__":
    main()
