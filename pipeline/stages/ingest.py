"""Stage `ingest`: every radar return and every flight-log row of a campaign, in Parquet.

Outputs (DATA_FORMATS.md):
- processed/ingest/points/<recording>.parquet: key (recording, stamp_ns, point), x y z doppler
  power, range_m azimuth_deg elevation_deg (float32), sorted by key.
- processed/ingest/poses/<drone>.parquet: drone, t_utc_ns (the log's own clock: sync applies
  clock_offset_s), lat_deg lon_deg alt_m yaw_deg pitch_deg roll_deg, e n u (m, pyproj
  topocentric about the ground station), plus height_m, speed_mps, log, log_row.
- reports/data/ingest.json: per recording frames, points, time span, drops, the layout found
  and the mapping used; per log rows kept and dropped by reason; the power_kind; warnings.

dvc.yaml runs it in three parts, so that a new recording costs only its own share:

    python -m pipeline.stages.ingest --logs               # ingest_logs: doctor checks, poses,
    digests
    python -m pipeline.stages.ingest --recording NAME     # ingest@NAME: one recording's points
    python -m pipeline.stages.ingest --report             # ingest_report: ingest.json, the manifest

Without a flag it does all of it at once (the same bytes). The campaign doctor's checks
(python -m pipeline.tools.doctor) run first: a bad campaign fails before anything is written. The
work is pipeline.core.inputs.ingest.

    python -m pipeline.stages.ingest [--campaign DIR] [--out-root DIR] [--params FILE]
"""

from __future__ import annotations

import sys

from pipeline.core.base.cli import StageContext, add_part_arguments, stage_main
from pipeline.core.inputs.ingest import (  # noqa: F401 - tests use them
    POINT_COLUMNS,
    ingest_one,
    run_ingest,
    run_ingest_logs,
    run_ingest_report,
)


def _print_report(report: dict) -> None:
    t = report["totals"]
    if report["warnings"]:
        print("ingest: warnings:\n  " + "\n  ".join(report["warnings"]), file=sys.stderr)
    print(
        f"ingest: {t['recordings']} recordings, {t['frames']} frames, {t['points']} points "
        f"({t['points_in_files'] - t['points']} dropped), {t['log_rows_kept']} log rows kept, "
        f"power_kind {report['power_kind']}"
    )


def run(ctx: StageContext) -> None:
    skew = ctx.params.ingest.max_stamp_skew_s
    recordings = list(ctx.params.data.recordings)
    if ctx.args.recording:
        s = ingest_one(ctx.campaign, ctx.root, ctx.args.recording, skew)
        print(f"ingest@{ctx.args.recording}: {s['frames']} frames, {s['points']} points")
    elif ctx.args.logs:
        part = run_ingest_logs(ctx.campaign, ctx.root, recordings)
        rows = sum(d["rows"] for d in part["drones"].values())
        print(f"ingest_logs: {len(part['drones'])} drones, {rows} pose rows")
    elif ctx.args.report:
        _print_report(run_ingest_report(ctx.campaign, ctx.root, recordings))
    else:
        _print_report(run_ingest(ctx.campaign, ctx.root, skew))


def main(argv: list[str] | None = None) -> None:
    stage_main(
        "ingest",
        __doc__,
        run,
        argv,
        uses_campaign=True,
        add_arguments=lambda ap: add_part_arguments(ap, ("logs", "the flight logs (ingest_logs)")),
    )


if __name__ == "__main__":
    main()
