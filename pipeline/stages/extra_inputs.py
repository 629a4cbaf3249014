"""Stage `extra_inputs`: the derived inputs of each recording's labelled returns.

Per labelled return, the extra inputs of pipeline.core.dataset.features (height above the ground
station, ego-motion-compensated Doppler, range, time within the window, height above the
terrain estimate, revisits) from the recording's labelled points and its synchronised poses
(processed/sync/points). It runs per recording (`--recording NAME`, recordings/<NAME>/dvc.yaml),
so a new flight derives only its own; then once (`--report`: extra_inputs_report) for the
folder's manifest and the counts (without a flag: every labelled recording, then the report).
The window stage scales them on the training returns and packs them beside the paper's inputs.
Returns without a host pose get `height` 0 and `ego_doppler` = `doppler` (no compensation
possible) and are counted (`without_pose`), as are those without a terrain estimate.

Outputs: processed/extra_inputs/<recording>.parquet (stamp_ns, point and one float32 column per
extra input, in the recording's labelled-points row order),
processed/stats/extra_inputs/<recording>.json; with --report processed/extra_inputs/_manifest.json
and reports/data/extra_inputs.json (the counts, per recording and summed).
"""

from __future__ import annotations

from pathlib import Path

import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, add_part_arguments, stage_main
from pipeline.core.base.files import (
    check_complete,
    file_entry,
    finish_recordings,
    write_json,
    write_parquet,
)
from pipeline.core.base.schema import KEY
from pipeline.core.dataset.extra_inputs import EXTRA_COUNTS, extras_table, recording_extras


def run_recording(ctx: StageContext, rec: str) -> None:
    src = ctx.path(paths.per_recording(paths.LABELED_POINTS_FILE, rec))
    if not src.is_file():
        raise FileNotFoundError(
            f"{src}: missing; rerun `dvc repro {paths.recording_stage('merge_labels', rec)}`"
        )
    points = pl.read_parquet(src, columns=[*KEY, "x", "y", "z", "doppler"])
    others = points.filter(pl.col("recording") != rec).height
    if others:
        raise ValueError(f"{src}: {others} returns of another recording than {rec!r}")
    pose = ctx.path(paths.per_recording(paths.SYNC_POINTS_FILE, rec))
    raw, counts = recording_extras(points, pose, ctx.params.window.length_ms)
    out = ctx.path(paths.per_recording(paths.EXTRA_INPUTS_FILE, rec))
    write_parquet(extras_table(points, raw), out)
    stats = {**counts, "file": file_entry(out)}
    write_json(stats, ctx.path(paths.per_recording(paths.EXTRA_INPUTS_STATS_FILE, rec)))
    print(
        f"extra_inputs@{rec}: {counts['returns']} returns, {counts['without_pose']} without a "
        f"host pose, {counts['without_terrain']} without a terrain estimate"
    )


def run_report(ctx: StageContext) -> None:
    recordings = labelled_recordings(ctx)
    per = finish_recordings(
        ctx.root,
        paths.EXTRA_INPUTS,
        paths.EXTRA_INPUTS_STATS,
        paths.EXTRA_INPUTS_STATS_FILE,
        recordings,
        "extra_inputs",
    )
    report = {
        "recordings": {r: {k: s[k] for k in EXTRA_COUNTS} for r, s in per.items()},
        **{k: sum(s[k] for s in per.values()) for k in EXTRA_COUNTS},
    }
    write_json(report, ctx.path(paths.EXTRA_INPUTS_REPORT))
    print(
        f"extra_inputs: {report['returns']} returns of {len(per)} recording(s), "
        f"{report['without_pose']} without a host pose, {report['without_terrain']} without "
        "a terrain estimate"
    )


def labelled_recordings(ctx: StageContext) -> list[str]:
    """The labelled recordings (merge_labels_report's manifest), not params.yaml's list: this
    stage derives exactly what the window stage packs."""
    labelled = check_complete(
        ctx.path(paths.LABELED_POINTS), "merge_labels_report", verify_hashes=False
    )["files"]  # the names only: each recording's stage reads its own file
    return sorted(Path(f).stem for f in labelled)


def run(ctx: StageContext) -> None:
    if ctx.args.recording:
        run_recording(ctx, ctx.args.recording)
        return
    if not ctx.args.report:  # no flag: every recording, then the report (the same bytes)
        for rec in labelled_recordings(ctx):
            run_recording(ctx, rec)
    run_report(ctx)


def main(argv: list[str] | None = None) -> None:
    stage_main("extra_inputs", __doc__, run, argv, add_arguments=add_part_arguments)


if __name__ == "__main__":
    main()
