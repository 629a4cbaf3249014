"""Wall time of ``pipeline.tools.predict`` on a 250 s recording, per phase, and follow-mode latency.

    .venv/bin/python bench/bench_predict.py [--duration 250] [--follow-s 10] [--threads 2]

Builds a synthetic recording like the issue's (20 Hz frames, ~471 returns/s: 117 771
returns in 250 s, 1250 windows of 200 ms) and a one_tnet model directory with random
weights, then times what ``python -m pipeline.tools.predict`` runs: read (MCAP decode + ingest's
cleaning), pack (Algorithm 1 per window), network (the deployment forward), labels back in
message order, the labelled MCAP, the Parquet. The network's share is printed as GFLOP/s
beside this machine's matmul peak measured in the same run, and the fraction reached.

Follow mode: a writer thread appends the first ``--follow-s`` seconds of the recording
frame by frame at the radar's pace (unchunked MCAP, flushed per frame) while
``pipeline.core.outputs.follow`` labels it window by window; the end-to-end latency per 200 ms
window (closing frame written -> labels ready) is printed as percentiles.
Targets: predict <= 3 s wall for 250 s; follow latency < 20 ms per window.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import _common
import numpy as np
import torch
from builders.recordings import cloud_message

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.core.inputs.radar_mcap import POINTCLOUD2_MSGDEF  # noqa: E402
from pipeline.core.learning.model import build  # noqa: E402
from pipeline.core.simulator.writers import POINT_DTYPE, write_radar_mcap  # noqa: E402

TOPIC = "/radar/points"
FRAME_NS = 50_000_000
RETURNS_PER_S = 117_771 / 250.0
T0_NS = 1_686_744_000_000_000_000


def synthetic_frames(duration_s: float, seed: int = 0):
    rng = np.random.default_rng(seed)
    n_frames = int(round(duration_s * 1e9 / FRAME_NS))
    counts = rng.poisson(RETURNS_PER_S * FRAME_NS / 1e9, n_frames)
    stamps = T0_NS + FRAME_NS * np.arange(n_frames, dtype=np.int64)
    n = int(counts.sum())
    x, y, z = rng.uniform(1, 80, n), rng.uniform(-40, 40, n), rng.uniform(-10, 20, n)
    r = np.sqrt(x * x + y * y + z * z)
    cols = {
        "x": x,
        "y": y,
        "z": z,
        "doppler": np.where(rng.random(n) < 0.2, rng.normal(0, 4, n), 0.0),
        "power": rng.uniform(0, 40, n),
        "range": r,
        "alpha": np.degrees(np.arctan2(y, x)),
        "beta": np.degrees(np.arcsin(z / r)),
    }
    return stamps, counts, {k: v.astype(np.float32) for k, v in cols.items()}


def write_recording(path: Path, stamps, counts, cols) -> None:
    frame_of_point = np.repeat(np.arange(len(stamps)), counts)
    write_radar_mcap(path, TOPIC, stamps, frame_of_point, cols)


def model_dir(path: Path, variant: str) -> Path:
    from pipeline.core.base.files import write_json, write_manifest
    from pipeline.core.base.schema import CLASS_NAMES, FEATURES

    torch.manual_seed(0)
    m = build(variant).eval()
    path.mkdir(parents=True, exist_ok=True)
    torch.save(
        {
            "variant": variant,
            "in_channels": m.in_channels,
            "num_classes": m.num_classes,
            "state_dict": m.state_dict(),
        },
        path / "model.pt",
    )
    write_json(
        {
            "name": "pointnet",
            "kind": variant,
            "class_names": list(CLASS_NAMES),
            "features": list(FEATURES),
            "scale": [40.0, 40.0, 10.0, 40.0, 5.0],
            "window": {"length_ms": 200.0, "points": 256, "seed": 0},
            "precision": "auto",
        },
        path / "meta.json",
    )
    write_manifest(path, "train")  # as the train stage leaves it: readers check it
    return path


def bench_batch(rec_path: Path, mdir: Path, out: Path) -> dict:
    from pipeline.core.base.files import write_parquet
    from pipeline.core.learning.inference import predict_returns
    from pipeline.core.learning.model_io import load_model
    from pipeline.core.outputs.labelled_mcap import labels_in_message_order, write_labelled_mcap
    from pipeline.tools import predict as P

    t = {}
    t0 = time.perf_counter()
    model = load_model(mdir)
    t["load model"] = time.perf_counter() - t0
    net = {"s": 0.0, "samples": 0}
    inner = model._predict

    def timed_predict(x):
        t1 = time.perf_counter()
        out = inner(x)
        net["s"] += time.perf_counter() - t1
        net["samples"] += x.shape[0]
        # model_io runs each sample on its distinct points: count them (not timed as any phase)
        t2 = time.perf_counter()
        net["points"] = net.get("points", 0) + sum(len(np.unique(s, axis=0)) for s in x)
        net["count_s"] = net.get("count_s", 0.0) + time.perf_counter() - t2
        return out

    model._predict = timed_predict
    t_all = time.perf_counter()
    t0 = time.perf_counter()
    rec = P.read_recording(rec_path, TOPIC)
    t["read (decode + clean)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    pred = predict_returns(rec.points, rec.recording, model, progress=False)
    t_pr = time.perf_counter() - t0 - net.get("count_s", 0.0)
    t["pack + scale"] = t_pr - net["s"]
    t["network"] = net["s"]
    t0 = time.perf_counter()
    label, conf, _ = labels_in_message_order(rec.stamps_ns, rec.counts, pred)
    t["labels to message order"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    write_labelled_mcap(rec, out, f"{TOPIC}/labels", label, conf, {"class_names": ""}, False)
    t["write labelled MCAP"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    write_parquet(pred, out.with_suffix(".parquet"))
    t["write Parquet"] = time.perf_counter() - t0
    t["total (without model load)"] = time.perf_counter() - t_all - net.get("count_s", 0.0)
    precision = getattr(inner, "precision", "?")
    return {
        "times": t,
        "samples": net["samples"],
        "distinct_points": net.get("points", 0),
        "returns": pred.height,
        "windows": int(pred["window"].n_unique()),
        "precision": precision,
        "model": model,
    }


def bench_follow(stamps, counts, cols, model, tmp: Path, follow_s: float) -> list[float]:
    from mcap_ros2._dynamic import serialize_dynamic

    from pipeline.core.inputs.ingest import points_table
    from pipeline.core.outputs.follow import FollowLabeller, tail_messages

    n_frames = min(len(stamps), int(round(follow_s * 1e9 / FRAME_NS)))
    path = tmp / "growing.mcap"
    starts = np.r_[0, np.cumsum(counts)]
    written_at: dict[int, float] = {}
    fields = [
        {"name": n, "offset": int(POINT_DTYPE.fields[n][1]), "datatype": 7, "count": 1}
        for n in POINT_DTYPE.names
    ]

    def frames():
        name = "sensor_msgs/msg/PointCloud2"
        encode = serialize_dynamic(name, POINTCLOUD2_MSGDEF)[name]
        for k in range(n_frames):  # frame k leaves the sensor k * 50 ms after the first
            pts = np.zeros(int(counts[k]), POINT_DTYPE)
            for name in POINT_DTYPE.names:
                pts[name] = cols[name][starts[k] : starts[k + 1]]
            stamp = int(stamps[k])
            yield stamp, encode(cloud_message(stamp, pts, fields))

    def writer():
        _common.paced_mcap(
            path,
            ("sensor_msgs/msg/PointCloud2", "ros2msg", POINTCLOUD2_MSGDEF.encode()),
            (TOPIC, "cdr"),
            frames(),
            library="bench_predict",
            on_write=lambda stamp: written_at.__setitem__(stamp, time.perf_counter()),
        )

    th = threading.Thread(target=writer, daemon=True)
    th.start()
    lab = FollowLabeller(model, "growing", points_table, path)
    lat = []
    for frame in tail_messages(path, TOPIC, idle_s=1.0):
        for w in lab.add(frame):
            # end to end: from the closing frame's write to labels ready
            lat.append(w.latency_ms + 1e3 * (frame.read_at - written_at[frame.stamp_ns]))
    lat += [w.latency_ms for w in lab.flush()]
    th.join()
    return lat


def main(argv: list[str] | None = None) -> int:
    ap = _common.parser("bench_predict", __doc__)
    ap.add_argument("--duration", type=float, default=250.0, help="recording length, s")
    ap.add_argument("--follow-s", type=float, default=10.0, help="follow-mode recording, s")
    ap.add_argument("--variant", default="one_tnet")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    from pipeline.core.learning.runtime import native_bf16, set_threads

    set_threads(args.threads)
    run = _common.Run("bench_predict", args, peaks=("fp32", "bf16"))
    peak = {d: run.peak(d) for d in ("fp32", "bf16")}
    load0 = os.getloadavg()[0]
    print(
        f"torch {torch.__version__}, {args.threads} threads, native bf16: {native_bf16()}; "
        f"matmul peak (2048^3, best of 5): fp32 {peak['fp32']:.0f} GFLOP/s, "
        f"bf16 {peak['bf16']:.0f} GFLOP/s; load average {load0:.1f} on {os.cpu_count()} CPUs"
    )
    from torch.utils.flop_counter import FlopCounterMode

    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        stamps, counts, cols = synthetic_frames(args.duration)
        rec = tmp / "rec-250s.mcap"
        write_recording(rec, stamps, counts, cols)
        mdir = model_dir(tmp / "model", args.variant)
        r = bench_batch(rec, mdir, tmp / "out.mcap")
        counter = FlopCounterMode(display=False)
        with counter, torch.inference_mode():
            r["model"].module(torch.zeros(1, 256, 5))
        flops = counter.get_total_flops()
        t = r["times"]
        print(
            f"predict on {args.duration:.0f} s: {int(counts.sum())} returns, {len(stamps)} frames, "
            f"{r['windows']} windows, {r['samples']} packed samples of 256 points "
            f"({r['distinct_points']} distinct points computed), {args.variant} {r['precision']}"
        )
        for k, v in t.items():
            print(f"  {k:<28s} {v * 1e3:9.1f} ms")
        pk = peak[r["precision"]] if r["precision"] in peak else peak["fp32"]
        # FLOPs done: per-point layers on the distinct points (FLOPs ~ points; the per-sample
        # TNet FC and head parts are < 1 %), so flops(256) * distinct / 256
        done = flops * r["distinct_points"] / 256
        gf = done / max(t["network"], 1e-9) / 1e9
        print(
            f"  network: {flops / 1e6:.0f} MFLOP/window, {gf:.0f} GFLOP/s = "
            f"{100 * gf / pk:.0f}% of "
            f"the {r['precision']} matmul peak; non-network share "
            f"{100 * (1 - t['network'] / t['total (without model load)']):.0f}% of the wall"
        )
        wall = t["total (without model load)"] * 250.0 / args.duration
        scaled = f" (scaled from {args.duration:.0f} s)" if args.duration != 250 else ""
        print(
            f"  target <= 3 s wall for 250 s: {wall:.2f} s{scaled} "
            f"({'met' if wall <= 3.0 else 'NOT met'})"
        )
        figures = dict(
            duration_s=args.duration,
            returns=int(counts.sum()),
            variant=f"{args.variant} {r['precision']}",
            wall_s=round(t["total (without model load)"], 2),
            network_s=round(t["network"], 3),
            gflops=round(gf, 1),
            pct_peak=round(100 * gf / pk, 1),
            follow_p50_ms=None,
            follow_p90_ms=None,
        )
        if args.follow_s > 0:
            lat = bench_follow(stamps, counts, cols, r["model"], tmp, args.follow_s)
            q = np.percentile(lat, [50, 90, 99])
            print(
                f"follow ({args.follow_s:.0f} s written at the radar's pace, {len(lat)} windows): "
                f"end-to-end latency per window p50 {q[0]:.1f} ms, p90 {q[1]:.1f} ms, "
                f"p99 {q[2]:.1f} ms, max {max(lat):.1f} ms (target < 20 ms: "
                f"{'met' if q[1] < 20 else 'NOT met'} at p90)"
            )
            figures.update(follow_p50_ms=round(float(q[0]), 1), follow_p90_ms=round(float(q[1]), 1))
        run.row(**figures)
    run.finish(
        {
            "duration_s": "recording s",
            "returns": "returns",
            "variant": "model",
            "wall_s": "wall s",
            "network_s": "network s",
            "gflops": "network GFLOP/s",
            "pct_peak": "% of peak",
            "follow_p50_ms": "follow p50 ms",
            "follow_p90_ms": "follow p90 ms",
        },
        note=f"{args.threads} threads; random weights. Targets: <= 3 s wall for 250 s, follow "
        "mode < 20 ms a window at p90.",
    )
    print(f"load average at the end {os.getloadavg()[0]:.1f} (figures are noisy when > threads)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
