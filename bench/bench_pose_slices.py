"""sync_offsets' pose slices as the campaign grows: one slice per recording, the whole tracks
prepared once (`synchronise.PoseSlicer`, what sync_offsets runs) against prepared again for
every recording (`synchronise.pose_slice` in a loop, what it ran before).

    .venv/bin/python bench/bench_pose_slices.py [--root .] [--tile 10] [--recordings 120]

Reads ROOT's processed/ingest/poses (run `dvc repro ingest_logs` first), tiles every drone's
track `--tile` times in time (x10: about 20 h of flight), cuts `--recordings` slices of 250 s
spread over the host's span and prints the wall time of each way (best of 3), the rows per
drone and whether the two ways give equal tables.
"""

from __future__ import annotations

import sys
from pathlib import Path

import _common
import numpy as np
import polars as pl

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # run from anywhere

from pipeline.core.base import paths  # noqa: E402
from pipeline.core.base.params import load_params  # noqa: E402
from pipeline.core.inputs.campaign import load_campaign  # noqa: E402
from pipeline.core.labelling.sync import PoseSlicer, Track, pose_slice  # noqa: E402

SLICE_S = 250.0


def tiled(track: Track, k: int) -> Track:
    span = int(track.t_ns[-1] - track.t_ns[0]) + 10**9
    times = np.concatenate([track.t_ns + i * span for i in range(k)])
    cols = [np.tile(getattr(track, c), k) for c in ("e", "n", "u", "yaw", "pitch", "roll")]
    return Track(times, *cols, track.pitch_roll_logged)


def main() -> None:
    ap = _common.parser("bench_pose_slices", __doc__)
    ap.add_argument("--root", type=Path, default=Path("."))
    ap.add_argument("--tile", type=int, default=10)
    ap.add_argument("--recordings", type=int, default=120)
    args = ap.parse_args()
    run = _common.Run("bench_pose_slices", args)
    root = args.root
    campaign = load_campaign(root / load_params(root / "params.yaml").data.campaign)
    tracks = {
        d: tiled(
            Track.from_poses(pl.read_parquet(root / paths.INGEST_POSES / f"{d}.parquet")), args.tile
        )
        for d in campaign.drones
    }
    t0, t1 = tracks[campaign.host].t_ns[0], tracks[campaign.host].t_ns[-1]
    spans = [
        (int(a), int(a + SLICE_S * 1e9))
        for a in np.linspace(t0, t1 - SLICE_S * 1e9, args.recordings)
    ]
    offsets = {d: {"applied_s": campaign.drones[d].clock_offset_s} for d in campaign.targets}

    def prepared_once() -> list[pl.DataFrame]:
        slicer = PoseSlicer(campaign, tracks, offsets)
        return [slicer(a, b) for a, b in spans]

    once, fast = _common.best_of(prepared_once)
    each, slow = _common.best_of(
        lambda: [pose_slice(campaign, tracks, offsets, a, b) for a, b in spans]
    )
    same = all(f.equals(s) for f, s in zip(fast, slow))
    print(f"rows per drone: {', '.join(f'{d} {len(t)}' for d, t in tracks.items())}")
    print(
        f"{args.recordings} slices of {SLICE_S:.0f} s: tracks prepared once {once:.3f} s, "
        f"prepared for every slice {each:.3f} s ({each / once:.1f}x); equal tables: {same}"
    )
    run.row(
        tile=args.tile,
        recordings=args.recordings,
        once_s=round(once, 3),
        each_s=round(each, 3),
        speedup=round(each / once, 1),
        equal=same,
    )
    run.finish(
        {
            "tile": "tracks tiled",
            "recordings": "slices",
            "once_s": "prepared once s",
            "each_s": "prepared per slice s",
            "speedup": "speed-up",
            "equal": "equal tables",
        },
        note=f"best of 3; slices of {SLICE_S:.0f} s over the host's span.",
    )


if __name__ == "__main__":
    main()
