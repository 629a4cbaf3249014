"""Benchmark: split + pack (every recording) + window together (target < 10 s at paper scale).

    python bench/bench_dataset.py                     # synthetic, paper scale
    python bench/bench_dataset.py --points processed/labeled/points

Runs each stage's main() in a temporary copy (params.yaml + labeled points) and prints the
wall time of each stage and the total, plus the headline dataset figures; the times go to
bench/results/bench_dataset.json.
"""

from __future__ import annotations

import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import _common
import numpy as np
import polars as pl
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def synthetic_points(
    out: Path, recordings: int = 12, seconds: float = 600.0, seed: int = 0, frame_hz: float = 20.0
) -> int:
    """~1.1 M labelled returns, ~2 h, about the paper's class mix, in per-recording parquet."""
    rng = np.random.default_rng(seed)
    out.mkdir(parents=True, exist_ok=True)
    total = 0
    for r in range(recordings):
        n_frames = int(seconds * frame_hz)
        t0 = 1_686_744_000_000_000_000 + r * 10**12
        stamps = (
            t0
            + (np.arange(n_frames) * 1e9 / frame_hz).astype(np.int64)
            + rng.integers(0, 2_000_000, n_frames)
        )
        # active scenes: runs of frames with returns; quiet otherwise
        seg = np.repeat(rng.random(n_frames // 200 + 1) < 0.30, 200)[:n_frames]
        lam = np.where(seg, rng.lognormal(2.9, 0.9, n_frames), 0.0)
        counts = rng.poisson(lam)
        scene = np.repeat(rng.integers(0, 4, n_frames // 400 + 1), 400)[:n_frames]
        n = int(counts.sum())
        frame = np.repeat(np.arange(n_frames), counts)
        point = (np.arange(n) - np.repeat(np.cumsum(counts) - counts, counts)).astype(np.int32)
        sc = scene[frame]
        u = rng.random(n)
        label = np.zeros(n, dtype=np.int8)
        label[(sc == 1) & (u < 0.5)] = 1  # m300 scenes
        label[(sc == 2) & (u < 0.55)] = 4  # infrastructure scenes
        label[(sc == 3) & (u < 0.07)] = 3  # mini scenes
        label[(sc == 0) & (u < 0.02)] = 1
        # airplane passes: a few 8 s passes in some recordings, ~2 returns per frame
        if r % 3 == 0:
            for start in rng.integers(0, n_frames - 200, 2):
                pf = np.arange(start, start + 160)
                k = rng.poisson(1.2, pf.size)
                extra_frame = np.repeat(pf, k)
                total_extra = extra_frame.size
                frame = np.concatenate([frame, extra_frame])
                point = np.concatenate([point, 1000 + np.arange(total_extra, dtype=np.int32)])
                label = np.concatenate([label, np.full(total_extra, 2, np.int8)])
                n = frame.size
        order = np.lexsort((point, frame))
        frame, point, label = frame[order], point[order], label[order]
        x = rng.normal(40, 20, n).astype(np.float32)
        y = rng.normal(0, 15, n).astype(np.float32)
        z = rng.normal(-5, 5, n).astype(np.float32)
        moving = (label == 1) | (label == 2) | (label == 3) | (rng.random(n) < 0.15)
        doppler = np.where(moving, rng.normal(0, 5, n), 0.0).astype(np.float32)
        power = rng.normal(20, 8, n).astype(np.float32)
        rec = f"rec_{r:03d}"
        df = pl.DataFrame(
            {
                "recording": [rec] * n,
                "stamp_ns": stamps[frame],
                "point": point,
                "x": x,
                "y": y,
                "z": z,
                "doppler": doppler,
                "power": power,
                "range_m": np.sqrt(x**2 + y**2 + z**2),
                "azimuth_deg": np.degrees(np.arctan2(y, x)),
                "elevation_deg": np.zeros(n, np.float32),
                "e": x,
                "n": y,
                "u": z,
                "label": label,
                "label_source": ["default"] * n,
            }
        ).with_columns(pl.col("range_m", "azimuth_deg").cast(pl.Float32))
        df.write_parquet(out / f"{rec}.parquet")
        total += n
    from pipeline.core.base.files import write_manifest

    write_manifest(out, "merge_labels")  # the labelled-points folder is complete
    return total


def extra_inputs(points_dir: Path, processed: Path | None, work: Path, length_ms: float) -> None:
    """processed/extra_inputs (stage extra_inputs' files, which the window stage reads) in
    ``work``: copied from the run the points came from when it has them, else derived without
    a host pose (the pose-based inputs then read 0, as for any return without one)."""
    from pipeline.core.base import paths
    from pipeline.core.base.files import file_entry, write_json, write_manifest, write_parquet
    from pipeline.core.dataset.extra_inputs import extra_raw, extras_table
    from pipeline.core.dataset.features import POSE_COLUMNS

    folders = (paths.EXTRA_INPUTS, paths.EXTRA_INPUTS_STATS)
    if processed is not None and all((processed.parent / f).is_dir() for f in folders):
        for f in folders:
            shutil.copytree(processed.parent / f, work / f)
        print(f"extra inputs: copied from {processed.parent / paths.EXTRA_INPUTS}")
        return
    for f in sorted(points_dir.glob("*.parquet")):
        # synced time as the radar's own, no host pose
        pts = pl.read_parquet(f).with_columns(
            pl.col("stamp_ns").alias("t_utc_ns"),
            *(pl.lit(None, pl.Float64).alias(c) for c in POSE_COLUMNS if c != "t_utc_ns"),
        )
        raw, counts = extra_raw(pts, length_ms)
        out = work / paths.per_recording(paths.EXTRA_INPUTS_FILE, f.stem)
        write_parquet(extras_table(pts, raw), out)
        write_json(
            {**counts, "file": file_entry(out)},
            work / paths.per_recording(paths.EXTRA_INPUTS_STATS_FILE, f.stem),
        )
    write_manifest(work / paths.EXTRA_INPUTS, "extra_inputs")
    print("extra inputs: derived without a host pose (the points have no sync stage beside them)")


def main() -> None:
    ap = _common.parser("bench_dataset", __doc__)
    ap.add_argument("--points", help="an existing processed/labeled/points folder")
    ap.add_argument("--params", default=str(REPO / "params.yaml"))
    args = ap.parse_args()
    run = _common.Run("bench_dataset", args)
    work = Path(tempfile.mkdtemp(prefix="bench_dataset_"))
    try:
        dst = work / "processed/labeled/points"
        if args.points:
            dst.parent.mkdir(parents=True)
            shutil.copytree(Path(args.points).resolve(), dst)
            print(f"points: {args.points}")
        else:
            t = time.perf_counter()
            n = synthetic_points(dst)
            run.n = n
            print(f"points: synthetic, {n} returns (generated in {time.perf_counter() - t:.1f} s)")
        length_ms = float(yaml.safe_load(Path(args.params).read_text())["window"]["length_ms"])
        extra_inputs(
            dst, Path(args.points).resolve().parents[1] if args.points else None, work, length_ms
        )
        # The window stage reads what the power field measures from the ingest report: the
        # campaign's own where --points has one, else the one fact it needs of the synthetic
        # points (their power is drawn in dB, like the Oculii's), written as ingest would.
        from pipeline.core.base import paths
        from pipeline.core.base.files import write_json

        campaign_root = Path(args.points).resolve().parents[2] if args.points else None
        ingest = campaign_root / paths.INGEST_REPORT if campaign_root else None
        (work / paths.INGEST_REPORT).parent.mkdir(parents=True)
        if ingest is not None and ingest.is_file():
            shutil.copy(ingest, work / paths.INGEST_REPORT)
        else:
            write_json({"power_kind": "power_db"}, work / paths.INGEST_REPORT)
        shutil.copy(args.params, work / "params.yaml")
        os.chdir(work)
        from pipeline.stages import pack, split, window

        times, cpu = {}, {}
        # split and pack without --recording: every recording in one process
        for name, mod in (("split", split), ("pack", pack), ("window", window)):
            t, c = time.perf_counter(), time.process_time()
            mod.main()
            times[name] = time.perf_counter() - t
            cpu[name] = time.process_time() - c
        # CPU time too: on a shared machine wall time mostly measures the neighbours
        for k in times:
            print(f"{k:>10}: {times[k]:6.2f} s wall, {cpu[k]:6.2f} s CPU")
        print(
            f"{'total':>10}: {sum(times.values()):6.2f} s wall, {sum(cpu.values()):6.2f} s CPU"
            f"  (target < 10 s; load average {os.getloadavg()[0]:.1f})"
        )
        rep = {
            n: json.loads((work / f"reports/data/{n}.json").read_text())
            for n in ("split", "oversample", "window")
        }
        s = rep["window"]["samples"]
        print(
            f"samples: train {s['train']} val {s['val']} total {s['total_train_val']} "
            f"(val_all {s['val_all']})"
        )
        print(
            f"airplane fraction (train returns before packing): "
            f"{rep['oversample']['airplane_fraction_before']:.4f} -> "
            f"{rep['oversample']['airplane_fraction_after']:.4f}; packed "
            f"{rep['window']['packed_airplane_fraction_train']:.4f}"
        )
        print(
            "val share per class:",
            {k: round(v, 3) for k, v in rep["split"]["val_share_per_class"].items() if v},
        )
        print(
            f"guard windows: {rep['split']['guard']['windows']}; leaked point_index: "
            f"{rep['window']['leaked_val_point_index_in_train']}"
        )
        points = args.points or f"synthetic, {getattr(run, 'n', 0)} returns"
        for k in [*times, "total"]:
            w = sum(times.values()) if k == "total" else times[k]
            c = sum(cpu.values()) if k == "total" else cpu[k]
            run.row(points=points, stage=k, wall_s=round(w, 2), cpu_s=round(c, 2))
        run.finish(
            {"points": "points", "stage": "stage", "wall_s": "wall s", "cpu_s": "CPU s"},
            note=f"split and pack over every recording in one process, then window; "
            f"{s['train']} train / {s['val']} val samples. Target: total < 10 s.",
        )
    finally:
        os.chdir(REPO)
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
