"""Stage `ingest`: every radar return and every flight-log row of a campaign, in Parquet.

Outputs (DATA_FORMATS.md):
- processed/ingest/points/<recording>.parquet: key (recording, stamp_ns, point), x y z doppler
  power, range_m azimuth_deg elevation_deg (float32), sorted by key.
- processed/ingest/poses/<drone>.parquet: drone, t_utc_ns (the log's own clock: sync applies
  clock_offset_s), lat_deg lon_deg alt_m yaw_deg pitch_deg roll_deg, e n u (m, pyproj
  topocentric about the ground station), plus height_m, speed_mps, log, log_row.
- reports/data/ingest.json: per recording frames, points, time span, drops, the layout found
  and the mapping used; per log rows kept and dropped by reason; the power_kind; warnings.

The campaign doctor's checks (python -m pipeline.doctor) run first: a bad campaign fails
before anything is written. The work is pipeline.core.ingestion.

    python -m pipeline.ingest [--campaign DIR] [--out-root DIR] [--params FILE]
"""

from __future__ import annotations

import sys

from pipeline.core.cli import StageContext, stage_main
from pipeline.core.ingestion import POINT_COLUMNS, run_ingest  # noqa: F401 - tests use them


def run(ctx: StageContext) -> None:
    report = run_ingest(ctx.campaign, ctx.root, ctx.params.ingest.max_stamp_skew_s)
    t = report["totals"]
    if report["warnings"]:
        print("ingest: warnings:\n  " + "\n  ".join(report["warnings"]), file=sys.stderr)
    print(
        f"ingest: {t['recordings']} recordings, {t['frames']} frames, {t['points']} points "
        f"({t['points_in_files'] - t['points']} dropped), {t['log_rows_kept']} log rows kept, "
        f"power_kind {report['power_kind']}"
    )


def main(argv: list[str] | None = None) -> None:
    stage_main("ingest", __doc__, run, argv, uses_campaign=True)


if __name__ == "__main__":
    main()
