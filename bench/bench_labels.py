"""Benchmark of the three label stages (label_gps, label_region, merge_labels).

    python bench/bench_labels.py --root DIR [--campaign C]
                                # DIR: where processed/ingest and processed/sync are (an
                                # --out-root of ingest/sync); params: DIR/params.yaml if
                                # there, else the repo's; C: the campaign (default: params)
    python bench/bench_labels.py               # a synthetic paper-size set (~1.2M returns)
                                               # built under bench/out/labels/

Prints, per stage, the wall time of `python -m pipeline.<stage>` (what `dvc repro` runs,
interpreter start and imports included) and of the stage's main() alone, and the totals.
The acceptance target is the three together under 5 s. Figures (the last repetition):
bench/results/bench_labels.json.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import _common
import numpy as np
import polars as pl
import yaml
from builders.campaign import airdata_campaign, write_circuit_region, write_ingest_poses

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pipeline.core.base.geo import cartesian_to_polar, enu_to_radar  # noqa: E402

STAGES = ("label_gps", "label_region", "merge_labels")
T0 = 1_781_438_400_000_000_000


def build_synthetic(root: Path, n_recordings: int = 12, per_recording: int = 100_000) -> None:
    """A paper-size campaign in processed/ form: ~70 % ground, 14 % M300, 1.6 % Mini, etc."""
    rng = np.random.default_rng(0)
    camp = root / "raw" / "bench"
    for d in ("labels", "truth"):
        (camp / d).mkdir(parents=True, exist_ok=True)
    for d in ("ingest/points", "sync/points"):
        (root / "processed" / d).mkdir(parents=True, exist_ok=True)
    (camp / "campaign.yaml").write_text(yaml.safe_dump(airdata_campaign("bench")))
    write_circuit_region(camp, e=(-800, 800), n=(300, 700), heights_m=(30, 400))
    poses = []
    for k in range(n_recordings):
        rec = f"rec{k:02d}"
        n = per_recording
        frame = np.arange(n) // 100
        nf = frame[-1] + 1
        t_frame = T0 + k * 10**12 + np.arange(nf, dtype=np.int64) * 66_666_667
        stamp = t_frame[frame]
        point = (np.arange(n) % 100).astype(np.int32)
        s = np.linspace(0, 1, nf)
        m300 = np.stack([40 * np.sin(6 * s), 20 + 60 * s, 30 + 5 * np.cos(3 * s)], 1)
        cls = rng.choice(5, size=n, p=[0.70, 0.137, 0.0014, 0.016, 0.1456])
        pos = np.c_[rng.uniform(-150, 150, n), rng.uniform(0, 200, n), rng.normal(0, 0.3, n)]
        m = cls == 1
        pos[m] = m300[frame[m]] + rng.normal(0, 0.35, (m.sum(), 3))
        m = cls == 2
        pos[m] = np.c_[
            rng.uniform(-700, 700, m.sum()),
            rng.uniform(400, 600, m.sum()),
            rng.uniform(60, 200, m.sum()),
        ]
        m = cls == 3
        pos[m] = np.c_[
            rng.uniform(-10, 10, m.sum()),
            rng.uniform(10, 30, m.sum()),
            rng.uniform(25, 35, m.sum()),
        ]
        m = cls == 4
        pos[m, 2] = rng.uniform(0, 8, m.sum())
        dop = np.where(np.isin(cls, (1, 3)), rng.normal(0, 2, n), 0.0)
        dop[cls == 2] = rng.choice([-1, 1], (cls == 2).sum()) * rng.uniform(
            20, 40, (cls == 2).sum()
        )
        x, y, z = enu_to_radar(pos[:, 0], pos[:, 1], pos[:, 2], 0.0, 0.0, 30.0, 0.0)
        r, az, el = cartesian_to_polar(x, y, z)
        f32 = np.float32
        key = {"recording": [rec] * n, "stamp_ns": stamp, "point": point}
        pl.DataFrame(
            {
                **key,
                "x": x.astype(f32),
                "y": y.astype(f32),
                "z": z.astype(f32),
                "doppler": dop.astype(f32),
                "power": rng.uniform(0, 40, n).astype(f32),
                "range_m": r.astype(f32),
                "azimuth_deg": az.astype(f32),
                "elevation_deg": el.astype(f32),
            }
        ).write_parquet(root / f"processed/ingest/points/{rec}.parquet")
        pl.DataFrame(
            {
                **key,
                "t_utc_ns": stamp,
                "host_e": 0.0,
                "host_n": 0.0,
                "host_u": 30.0,
                "host_yaw_deg": 0.0,
                "host_pitch_deg": 0.0,
                "host_roll_deg": 0.0,
                "e": pos[:, 0],
                "n": pos[:, 1],
                "u": pos[:, 2],
                "range_m": r,
                "doppler": dop,
                "m300_e": m300[frame, 0],
                "m300_n": m300[frame, 1],
                "m300_u": m300[frame, 2],
            }
        ).write_parquet(root / f"processed/sync/points/{rec}.parquet")
        names = np.array(["ground", "m300", "airplane", "mini", "infrastructure"])
        pl.DataFrame(
            {"stamp_ns": stamp, "point": point, "label": names[cls], "object": names[cls]}
        ).write_parquet(camp / f"truth/{rec}.parquet")
        man = np.isin(cls, (3, 4))
        pl.DataFrame(
            {"stamp_ns": stamp[man], "point": point[man], "label": names[cls[man]]}
        ).write_csv(camp / f"labels/{rec}.csv")
        tp = t_frame[::2]
        poses += [
            pl.DataFrame({"drone": "host", "t_utc_ns": tp, "e": 0.0, "n": 0.0, "u": 30.0}),
            pl.DataFrame(
                {
                    "drone": "m300",
                    "t_utc_ns": tp,
                    "e": m300[::2, 0],
                    "n": m300[::2, 1],
                    "u": m300[::2, 2],
                }
            ),
        ]
    write_ingest_poses(root, pl.concat(poses))
    (root / "params.yaml").write_text(yaml.safe_dump({"data": {"campaign": "raw/bench"}}))
    # the stages refuse a folder without its manifest (a complete output), as ingest writes it
    from pipeline.core.base.files import write_manifest

    write_manifest(root / "processed/ingest/points", "ingest")
    write_manifest(root / "processed/sync/points", "sync")


def main() -> None:
    ap = _common.parser("bench_labels", __doc__)
    ap.add_argument(
        "--root", type=Path, help="repo copy with processed/ingest, processed/sync, params.yaml"
    )
    ap.add_argument(
        "--campaign", type=Path, help="campaign folder (default: data.campaign of the params)"
    )
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    run = _common.Run("bench_labels", args)
    walls: dict[str, tuple[float, float]] = {}
    root = args.root
    if root is None:
        root = REPO / "bench" / "out" / "labels"
        if not (root / "params.yaml").exists():
            print(f"building a synthetic paper-size set in {root} ...", flush=True)
            build_synthetic(root)
    root = root.resolve()
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    params = root / "params.yaml" if (root / "params.yaml").exists() else REPO / "params.yaml"
    cli = ["--out-root", str(root), "--params", str(params)]
    if args.campaign is not None:
        cli += ["--campaign", str(args.campaign.resolve())]
    n = (
        pl.scan_parquet(root / "processed/ingest/points/*.parquet")
        .select(pl.len())
        .collect()
        .item()
    )
    print(f"returns: {n}  root: {root}")
    for _ in range(args.repeat):
        total = cpu_total = 0.0
        for stage in STAGES:
            t = time.perf_counter()
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            subprocess.run(
                [sys.executable, "-m", f"pipeline.stages.{stage}", *cli],
                cwd=root,
                env=env,
                check=True,
                stdout=subprocess.DEVNULL,
            )
            dt = time.perf_counter() - t
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
            total += dt
            cpu_total += cpu
            walls[stage] = (dt, cpu)
            print(f"  python -m pipeline.{stage:13s} {dt:6.2f} s wall  {cpu:6.2f} s cpu")
        print(
            f"three label stages (subprocesses, imports included): {total:.2f} s wall, "
            f"{cpu_total:.2f} s cpu (load average now {os.getloadavg()[0]:.1f} "
            f"on {os.cpu_count()} cores)"
        )
    # the stage bodies alone, in this process (imports already paid)
    import importlib

    os.chdir(root)
    body = 0.0
    for stage in STAGES:
        mod = importlib.import_module(f"pipeline.stages.{stage}")
        t = time.perf_counter()
        mod.main(cli)
        dt = time.perf_counter() - t
        body += dt
        run.row(
            stage=stage,
            returns=n,
            python_m_s=round(walls[stage][0], 2) if stage in walls else None,
            python_m_cpu_s=round(walls[stage][1], 2) if stage in walls else None,
            main_s=round(dt, 2),
        )
        print(f"  {stage}.main() {dt:6.2f} s")
    print(f"three label stages (main() only): {body:.2f} s")
    run.row(
        stage="total",
        returns=n,
        python_m_s=round(sum(w for w, _ in walls.values()), 2) if walls else None,
        python_m_cpu_s=round(sum(c for _, c in walls.values()), 2) if walls else None,
        main_s=round(body, 2),
    )
    run.finish(
        {
            "stage": "stage",
            "returns": "returns",
            "python_m_s": "`python -m` wall s",
            "python_m_cpu_s": "`python -m` CPU s",
            "main_s": "main() s",
        },
        note="`python -m`: interpreter start and imports included, as `dvc repro` runs it. "
        "Target: the three main() under 5 s.",
    )
    q = json.loads((root / "reports/labels/quality.json").read_text())
    if q.get("truth_available"):
        for src in ("auto_gps", "region", "manual"):
            for c, m in q[src].items():
                print(f"  quality {src:8s} {c:14s} precision {m['precision']} recall {m['recall']}")
        print(f"  final labels == truth on {q['final']['accuracy']:.4%} of returns")


if __name__ == "__main__":
    main()
