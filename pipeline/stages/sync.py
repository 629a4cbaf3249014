"""Stage `sync`: each radar return at its own UTC instant, with host and target poses.

t_utc_ns = stamp_ns + radar.clock_offset_s; a drone's log time maps to UTC through its
clock_offset_s (campaign.yaml) or, with sync.estimate_offset, the offset estimated from the
returns inside the GPS gate. Host pose interpolated at each frame; each return's ENU position;
each target's position. No interpolation across log gaps longer than sync.max_gap_s: those
poses are null and counted. The work is pipeline.core.labelling.sync, over files in
pipeline.core.labelling.sync_files.

Outputs: processed/sync/points/<recording>.parquet, reports/data/sync.json.

dvc.yaml runs it in three parts (a new recording costs only its own share):

    python -m pipeline.stages.sync --offsets            # sync_offsets: the applied clock offsets
    python -m pipeline.stages.sync --recording NAME     # sync@NAME: one recording
    python -m pipeline.stages.sync --report             # sync_report: sync.json, the manifest

`--offsets` estimates over every recording when sync.estimate_offset is true (then a new
recording can move the offsets and so every recording's sync); otherwise it writes the
configured offsets and reads no points. Without a flag: all at once, the same bytes.
"""

from __future__ import annotations

from pipeline.core.base.cli import StageContext, add_part_arguments, stage_main
from pipeline.core.labelling.sync_files import (
    offsets_line,
    recording_line,
    report_line,
    run_sync,
    run_sync_offsets,
    run_sync_report,
    sync_one,
)


def run(ctx: StageContext) -> None:
    args, p, gate_p = ctx.args, ctx.params.sync, ctx.params.gate
    recordings = list(ctx.params.data.recordings)
    if args.offsets:
        print(offsets_line(run_sync_offsets(ctx.campaign, ctx.root, p, gate_p, recordings)))
    elif args.recording:
        stats = sync_one(ctx.campaign, ctx.root, args.recording, p, gate_p)
        print(recording_line(args.recording, stats))
    elif args.report:
        print(report_line(run_sync_report(ctx.campaign, ctx.root, recordings)))
    else:
        print(report_line(run_sync(ctx.campaign, ctx.root, p, gate_p)))


def main(argv: list[str] | None = None) -> None:
    stage_main(
        "sync",
        __doc__,
        run,
        argv,
        uses_campaign=True,
        add_arguments=lambda ap: add_part_arguments(
            ap, ("offsets", "the clock offsets, once (sync_offsets)")
        ),
    )


if __name__ == "__main__":
    main()
