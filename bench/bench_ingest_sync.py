"""Benchmark the ingest and sync stages against their I/O floors (prints figures, asserts nothing).

For each stage: its wall time (in-process, and as `python -m pipeline.<stage>` the way DVC runs
it) and the I/O floor measured in the same run: reading the stage's inputs and writing its
outputs with mcap / pyarrow alone (raw MCAP message iteration without decoding, pyarrow CSV
and Parquet reads, pyarrow Parquet writes of tables of the same content and compression).

    python bench/bench_ingest_sync.py [--campaign DIR] [--estimate-offset] [--repeat 3]

Default campaign: /work/sim_paper/simulated (the simulator's paper profile) when it exists,
else a synthetic paper-sized one (2 h at 10 Hz, ~1.2 M returns) generated once under /tmp.
Figures: bench/results/bench_ingest_sync.json.
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common
import numpy as np
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import yaml
from builders.campaign import ORIGIN, airdata_campaign
from builders.tools import stage_command

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.core.base.params import GateParams, SyncParams  # noqa: E402
from pipeline.core.inputs.campaign import load_campaign  # noqa: E402

PAPER = Path("/work/sim_paper/simulated")
SYNTH = Path("/tmp/ingest_sync_bench/campaign")


def make_synthetic(
    dest: Path, hours: float = 2.0, rate_hz: float = 10.0, points: int = 1_200_000
) -> Path:
    """A paper-sized campaign: one MCAP per 20 min, 10 Hz Airdata logs for host and m300."""
    from mcap_ros2.writer import Writer

    from pipeline.core.base import geo
    from pipeline.core.inputs.radar_mcap import POINTCLOUD2, POINTCLOUD2_MSGDEF, pointcloud2_message

    if (dest / "campaign.yaml").is_file():
        return dest
    rng = np.random.default_rng(0)
    t0 = 1_781_431_200_000_000_000
    n_frames = int(hours * 3600 * rate_hz)
    per_frame = rng.poisson(points / n_frames, n_frames)
    (dest / "radar").mkdir(parents=True, exist_ok=True)
    per_file = int(1200 * rate_hz)
    for f0 in range(0, n_frames, per_file):
        with open(dest / "radar" / f"rec_{f0 // per_file:02d}.mcap", "wb") as fh:
            w = Writer(fh)
            schema = w.register_msgdef(POINTCLOUD2, POINTCLOUD2_MSGDEF)
            for i in range(f0, min(f0 + per_file, n_frames)):
                k = int(per_frame[i])
                cols = {
                    c: rng.normal(0, 30, k).astype(np.float32)
                    for c in ("x", "y", "z", "doppler", "power")
                }
                stamp = t0 + int(i * 1e9 / rate_hz)
                msg = pointcloud2_message(
                    stamp,
                    cols,
                    offsets={"x": 0, "y": 4, "z": 8, "doppler": 16, "power": 20},
                    point_step=48,
                    extra_fields=(("range", 24, 7), ("alpha", 28, 7)),
                )
                w.write_message("/radar/points", schema, msg, log_time=stamp, publish_time=stamp)
            w.finish()
    t = np.arange(-60, hours * 3600 + 60, 0.1)
    for drone, phase in (("host", 0.0), ("m300", 1.0)):
        (dest / "flightlogs" / drone).mkdir(parents=True, exist_ok=True)
        e, n, u = (
            50 * np.cos(0.01 * t + phase),
            50 * np.sin(0.013 * t + phase),
            40 + 5 * np.sin(0.02 * t),
        )
        lat, lon, alt = geo.enu_to_geodetic(e, n, u, ORIGIN)
        ms = np.round((t - t[0]) * 1000).astype(np.int64)
        secs = (t0 + np.round(t * 1e9).astype(np.int64)) // 1_000_000_000
        dts = np.datetime_as_string(secs.astype("datetime64[s]"), unit="s")
        with open(dest / "flightlogs" / drone / "log.csv", "w") as fh:
            fh.write(
                "time(millisecond),datetime(utc),latitude,longitude,altitude_above_seaLevel(meters),"
                " compass_heading(degrees), pitch(degrees), roll(degrees)\n"
            )
            for row in zip(ms, dts, lat, lon, alt, np.mod(t * 3, 360), np.sin(t), np.cos(t)):
                fh.write(
                    f"{row[0]},{row[1].replace('T', ' ')},{row[2]:.9f},{row[3]:.9f},{row[4]:.3f},"
                    f"{row[5]:.2f},{row[6]:.2f},{row[7]:.2f}\n"
                )
    (dest / "campaign.yaml").write_text(yaml.safe_dump(airdata_campaign("bench-synthetic")))
    return dest


def _write_like(tables_dir: Path, scratch: Path) -> float:
    """Seconds to write every parquet file of tables_dir again with pyarrow (zstd 3, as the stages).

    The fastest pyarrow setting is taken, so the floor is a lower bound."""
    tabs = [(f.name, pq.read_table(f)) for f in sorted(tables_dir.glob("*.parquet"))]
    scratch.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    for name, tab in tabs:
        # No dictionary encoding: pyarrow's default tries it on every float column (~8x slower).
        pq.write_table(
            tab, scratch / name, compression="zstd", compression_level=3, use_dictionary=False
        )
    return time.perf_counter() - t


def floor_ingest(campaign: Path, out: Path, scratch: Path) -> float:
    from mcap.reader import make_reader

    topic = load_campaign(campaign).radar.topic
    t = time.perf_counter()
    n = 0
    for f in sorted((campaign / "radar").glob("*.mcap")):
        reader = make_reader(io.BytesIO(f.read_bytes()))
        for _, _, m in reader.iter_messages(topics=[topic], log_time_order=False):
            n += len(m.data)
    for f in sorted((campaign / "flightlogs").glob("*/*.csv")):
        pacsv.read_csv(f)
    read_s = time.perf_counter() - t
    write_s = _write_like(out / "processed/ingest/points", scratch / "p") + _write_like(
        out / "processed/ingest/poses", scratch / "q"
    )
    print(
        f"  ingest floor: read {read_s:.2f} s (mcap raw iteration, pyarrow csv), "
        f"write {write_s:.2f} s"
    )
    return read_s + write_s


def floor_sync(out: Path, scratch: Path) -> float:
    t = time.perf_counter()
    for f in sorted((out / "processed/ingest/points").glob("*.parquet")):
        pq.read_table(
            f, columns=["recording", "stamp_ns", "point", "x", "y", "z", "range_m", "doppler"]
        )
    for f in sorted((out / "processed/ingest/poses").glob("*.parquet")):
        pq.read_table(f)
    read_s = time.perf_counter() - t
    write_s = _write_like(out / "processed/sync/points", scratch / "s")
    print(f"  sync floor: read {read_s:.2f} s (pyarrow parquet), write {write_s:.2f} s")
    return read_s + write_s


def main() -> None:
    ap = _common.parser("bench_ingest_sync", __doc__)
    ap.add_argument("--campaign", type=Path, default=None)
    ap.add_argument(
        "--estimate-offset", action="store_true", help="run sync with estimate_offset: true"
    )
    ap.add_argument("--no-subprocess", action="store_true", help="skip the `python -m` timings")
    ap.add_argument("--repeat", type=int, default=3, help="repetitions (minimum reported)")
    args = ap.parse_args()
    run = _common.Run("bench_ingest_sync", args)
    campaign = args.campaign or (PAPER if (PAPER / "campaign.yaml").is_file() else None)
    if campaign is None:
        t = time.perf_counter()
        campaign = make_synthetic(SYNTH)
        print(
            f"synthetic paper-size campaign at {campaign} (setup {time.perf_counter() - t:.1f} s)"
        )
    from pipeline.core.inputs.ingest import run_ingest
    from pipeline.stages.sync import run_sync

    with tempfile.TemporaryDirectory(prefix="bench_ingest_sync_") as tmp:
        out, scratch = Path(tmp) / "out", Path(tmp) / "scratch"
        sp = SyncParams(estimate_offset=args.estimate_offset)
        # (ingest, sync, floor ingest, floor sync) per repetition; the minimum is reported
        runs = []
        for _ in range(args.repeat):
            t = time.perf_counter()
            rep = run_ingest(campaign, out)
            ingest_s = time.perf_counter() - t
            t = time.perf_counter()
            srep = run_sync(campaign, out, sp, GateParams())
            sync_s = time.perf_counter() - t
            runs.append(
                (ingest_s, sync_s, floor_ingest(campaign, out, scratch), floor_sync(out, scratch))
            )
        ingest_s, sync_s, fi, fs = (min(r[i] for r in runs) for i in range(4))
        print(f"(min of {args.repeat} runs; the machine is shared, so single runs are noisy)")
        tot = rep["totals"]
        print(
            f"campaign {campaign}: {tot['recordings']} recordings, {tot['frames']} frames, "
            f"{tot['points']} points, {tot['log_rows_kept']} log rows"
        )
        print(f"ingest  {ingest_s:6.2f} s   floor {fi:5.2f} s   ratio {ingest_s / fi:4.2f}")
        print(
            f"sync    {sync_s:6.2f} s   floor {fs:5.2f} s   ratio {sync_s / fs:4.2f}"
            f"   (estimate_offset={args.estimate_offset})"
        )
        print(f"ingest + sync (in-process) {ingest_s + sync_s:6.2f} s   (target < 10 s)")
        if args.estimate_offset:
            for d, o in srep["offsets"].items():
                print(
                    f"  offset {d}: applied {o['applied_s']} s, "
                    f"estimate {o.get('estimate', {}).get('offset_s')}"
                )
        if not args.no_subprocess:
            env = dict(os.environ, PYTHONPATH=str(ROOT))
            walls = []
            for stage in ("ingest", "sync"):
                t = time.perf_counter()
                subprocess.run(
                    stage_command(stage, "--campaign", campaign, "--out-root", out),
                    check=True,
                    cwd=ROOT,
                    env=env,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
                walls.append(time.perf_counter() - t)
            print(
                f"as `python -m` (incl. interpreter start and imports): ingest {walls[0]:.2f} s, "
                f"sync {walls[1]:.2f} s, together {sum(walls):.2f} s"
            )
        else:
            walls = [None, None]
        for i, (stage, t_s, floor) in enumerate((("ingest", ingest_s, fi), ("sync", sync_s, fs))):
            run.row(
                stage=stage,
                points=tot["points"],
                wall_s=round(t_s, 2),
                floor_s=round(floor, 2),
                ratio=round(t_s / floor, 2),
                python_m_s=None if walls[i] is None else round(walls[i], 2),
            )
        run.finish(
            {
                "stage": "stage",
                "points": "returns",
                "wall_s": "in-process s",
                "floor_s": "I/O floor s",
                "ratio": "ratio",
                "python_m_s": "`python -m` s",
            },
            note=f"min of {args.repeat} runs; floor: the stage's reads and writes with mcap / "
            f"pyarrow alone; estimate_offset={args.estimate_offset}. Target: both < 10 s.",
        )


if __name__ == "__main__":
    main()
