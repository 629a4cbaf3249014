"""Stage `pack`, per recording: one recording's 200 ms windows packed into fixed-size samples
(the paper's Algorithm 1).

Algorithm 1 (pipeline.core.dataset.packing): the moving returns (Doppler != 0) shuffled, then the
static ones, cycled to `window.points`; the RNG is seeded per (recording, window, copy), so a
sample never depends on another recording. Per recording (`--recording NAME`,
recordings/<NAME>/dvc.yaml; without a flag: every labelled recording): its training windows'
samples (copy 0), `val` (one sample per validation window) and `val_all` (every validation
return scored once), with the paper's inputs x, y, z, power, doppler in the radar frame as
`features` and stage extra_inputs' inputs as `extra`, in raw units, point_index counted
within the recording. The campaign-wide `window` stage adds the oversampled copies, the
feature scale and the index that train, evaluate and train_baselines read through.

Outputs: processed/packed/<recording>/{train,val,val_all}/ (shards, pipeline.core.dataset.shards),
processed/stats/window/<recording>.json (its counts and the hashes of what it packed).
"""

from __future__ import annotations

import argparse

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.files import check_complete, file_entry, output_dir, write_json
from pipeline.core.dataset.points import labelled_recordings
from pipeline.core.dataset.shards import write_split
from pipeline.core.dataset.window import (
    SPLITS,
    check_split_table,
    pack_recording,
    recording_inputs,
    split_table,
)


def run_recording(ctx: StageContext, rec: str) -> None:
    p = ctx.params.window
    points, extra = recording_inputs(ctx.root, rec)
    table = split_table(ctx.root, rec, p.length_ms)
    split_file = ctx.path(paths.per_recording(paths.SPLIT_FILE, rec))
    check_split_table(points, table, p.length_ms, str(split_file))
    arrays, stats = pack_recording(points, extra, table, p.points, p.seed)
    packed = ctx.path(paths.per_recording(paths.PACKED_DIR, rec))
    with output_dir(packed, "pack") as out:
        for name in SPLITS:
            write_split(out / name, arrays[name], p.shard_samples)
    stats = {
        "recording": rec,
        **stats,
        "split_sha256": file_entry(split_file)["sha256"],
        "packed_sha256": check_complete(packed)["content_sha256"],
    }
    write_json(stats, ctx.path(paths.per_recording(paths.WINDOW_STATS_FILE, rec)))
    print(
        f"pack@{rec}: samples train {stats['samples']['train']} (copy 0), "
        f"val {stats['samples']['val']}, val_all {stats['samples']['val_all']}"
    )


def run(ctx: StageContext) -> None:
    for rec in labelled_recordings(ctx.path(paths.LABELED_POINTS), ctx.args.recording):
        run_recording(ctx, rec)


def _args(ap: argparse.ArgumentParser) -> None:
    ap.add_argument("--recording", metavar="NAME", help="this recording's samples only")


def main(argv: list[str] | None = None) -> None:
    stage_main("pack", __doc__, run, argv, add_arguments=_args)


if __name__ == "__main__":
    main()
