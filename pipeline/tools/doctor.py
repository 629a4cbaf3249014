"""Campaign doctor: read a campaign without running the pipeline and print one page.

    python -m pipeline.tools.doctor raw/<campaign> [--json] [--estimate-offsets] [--params FILE]
    python -m pipeline.tools.doctor --init raw/<campaign> [--force]

Per recording the duration, frames, returns, topic, layout and mapping used; per drone each
log's format, units, time span, rate and dropped rows by reason; the overlap of each
recording with each drone's logs and, with --estimate-offsets, the clock offsets the sync
stage would estimate; the label and region files validated. Each finding is ok, warning or
error; the exit status is 1 on any error, 0 otherwise. `--init` writes a campaign.yaml for a
folder of recordings and logs (topic, preset and log formats detected; FILL_ME placeholders
for what only you know). The same checks run at the start of `ingest`. The work is
pipeline.core.inputs.doctor (and pipeline.core.labelling.doctor_offsets).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from pipeline.core.base.cli import add_debug, debug_enabled, parser, run_guarded
from pipeline.core.base.params import load_params
from pipeline.core.inputs.doctor import examine, scaffold
from pipeline.core.labelling.doctor_offsets import estimate_offsets


def main(argv: list[str] | None = None) -> None:
    ap = parser("pipeline.tools.doctor", __doc__)
    ap.add_argument("campaign", type=Path, help="the campaign folder (raw/<campaign>)")
    ap.add_argument("--json", action="store_true", help="print the findings as JSON")
    ap.add_argument(
        "--estimate-offsets",
        action="store_true",
        help="also estimate the target clock offsets as the sync stage would (slower)",
    )
    ap.add_argument("--init", action="store_true", help="write a campaign.yaml scaffold")
    ap.add_argument("--force", action="store_true", help="with --init: replace campaign.yaml")
    ap.add_argument(
        "--params", type=Path, default=Path("params.yaml"), help="params file (default: .)"
    )
    add_debug(ap)
    args = ap.parse_args(argv)

    def go() -> int:
        if args.init:
            out, notes = scaffold(args.campaign, force=args.force)
            print(f"doctor: wrote {out}")
            for n in notes:
                print(f"  {n}")
            print(f"fill in every FILL_ME, then: python -m pipeline.tools.doctor {args.campaign}")
            return 0
        params = load_params(args.params) if args.params.is_file() else None
        skew = params.ingest.max_stamp_skew_s if params is not None else 5.0
        if args.estimate_offsets and params is None:
            from pipeline.core.base.params import Params

            params = Params()
        ex = examine(args.campaign, max_stamp_skew_s=skew)
        if args.estimate_offsets and not ex.errors:
            estimate_offsets(ex, params)
        print(json.dumps(ex.to_json(), indent=1) if args.json else ex.render())
        return 1 if ex.errors else 0

    sys.exit(run_guarded("doctor", go, debug_enabled(args)))


if __name__ == "__main__":
    main()
