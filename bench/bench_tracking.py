"""Cost of detections + tracking + CPA per 200 ms window, beside the model's own time.

    .venv/bin/python bench/bench_tracking.py [--windows 500] [--targets 3] [--threads 1]

A synthetic recording (no data needed): the host flying at 5 m/s, `--targets` hazards on
straight courses, ground and clutter returns, 256 returns per window (a packed window's
size), class probabilities as a model gives them (5 % misclassified). Per window, as the
live path runs it: core.tracking.detections.detect on the window's returns, Tracker.step,
closest_approach + alert_level on the confirmed tracks. Printed: median / p90 / p99 ms per
window of each part and of the sum, beside one_tnet's batch-1 forward on a 256 x 5 window
(core.learning.deploy.InferencePointNet, fp32, random weights: the model's own time per
window), with the machine and the matmul peak of the same run (bench/_common.py). Writes
bench/results/bench_tracking.json. The budget: <= 2 ms per window for detections + tracking
+ CPA.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import _common  # noqa: E402

from pipeline.core.base.params import TracksParams  # noqa: E402
from pipeline.core.base.schema import CLASS_IDS  # noqa: E402
from pipeline.core.tracking.cpa import alert_level, closest_approach  # noqa: E402
from pipeline.core.tracking.detections import detect, proba_from_confidence  # noqa: E402
from pipeline.core.tracking.recording import tracker_config  # noqa: E402
from pipeline.core.tracking.tracker import Tracker  # noqa: E402

POINTS = 256


def scene(n_windows: int, n_targets: int, seed: int = 0):
    """Per window: (t_s, enu (256, 3), doppler, proba (256, C), host_p, host_v)."""
    rng = np.random.default_rng(seed)
    hv = np.array([0.0, 5.0, 0.0])
    p0 = rng.uniform([-80, 40, 10], [80, 150, 60], (n_targets, 3))
    v = rng.uniform(-15, 15, (n_targets, 3)) * [1, 1, 0.2]
    cls = rng.choice([CLASS_IDS["m300"], CLASS_IDS["mini"], CLASS_IDS["airplane"]], n_targets)
    out = []
    for k in range(n_windows):
        t = 0.2 * k
        hp = np.array([0.0, 5.0 * t, 30.0])
        per = 6
        tgt = (p0 + v * t)[:, None, :] + rng.normal(0, 0.6, (n_targets, per, 3))
        tgt = tgt.reshape(-1, 3)
        tv = np.repeat(v, per, axis=0)
        lab = np.repeat(cls, per)
        n_bg = POINTS - tgt.shape[0]
        bg = np.column_stack(
            [
                rng.uniform(-100, 100, n_bg),
                hp[1] + rng.uniform(0, 150, n_bg),
                rng.uniform(0, 5, n_bg),
            ]
        )
        enu = np.concatenate([tgt, bg])
        vel = np.concatenate([tv, np.zeros((n_bg, 3))])
        lab = np.concatenate([lab, np.full(n_bg, CLASS_IDS["ground"])])
        wrong = rng.random(POINTS) < 0.05
        lab = np.where(wrong, rng.integers(0, 5, POINTS), lab)
        r = enu - hp
        dop = ((vel - hv) * r).sum(1) / np.linalg.norm(r, axis=1)
        proba = proba_from_confidence(lab, rng.uniform(0.6, 1.0, POINTS))
        out.append((t, enu, dop, proba, hp, hv))
    return out


def model_batch1_ms(repeats: int = 200) -> float | None:
    try:
        import torch

        from pipeline.core.learning.deploy import InferencePointNet, random_windows
        from pipeline.core.learning.model import build
    except ImportError:
        return None
    torch.manual_seed(0)
    net = build("one_tnet", in_channels=5).eval()
    mod = InferencePointNet(net, torch.float32, None)
    x = torch.from_numpy(random_windows(1, POINTS, seed=1))
    times = []
    with torch.inference_mode():
        for i in range(repeats + 20):
            t0 = time.perf_counter()
            mod(x)
            if i >= 20:
                times.append((time.perf_counter() - t0) * 1e3)
    return float(np.median(times))


def main(argv=None) -> int:
    ap = _common.parser("bench_tracking", __doc__)
    ap.add_argument("--windows", type=int, default=500)
    ap.add_argument("--targets", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1, help="torch threads for the model")
    args = ap.parse_args(argv)
    run = _common.Run("bench_tracking", args)
    try:
        import torch

        torch.set_num_threads(args.threads)
    except ImportError:
        pass
    p = TracksParams()
    a = p.alert
    windows = scene(args.windows, args.targets)
    tracker = Tracker(tracker_config(p))
    parts = {"detect": [], "track": [], "cpa": []}
    confirmed = []
    for k, (t, enu, dop, proba, hp, hv) in enumerate(windows):
        w = np.zeros(POINTS, np.int64)
        t0 = time.perf_counter()
        det = detect(
            w,
            np.full(POINTS, t),
            enu,
            dop,
            proba,
            hazard_classes=p.hazard_classes,
            eps_m=p.eps_m,
            doppler_scale_s=p.doppler_scale_s,
            min_returns=p.min_returns,
        )
        t1 = time.perf_counter()
        st = tracker.step(t, det, hp, hv)
        t2 = time.perf_counter()
        c = st.confirmed
        ap_ = closest_approach(st.x[c, :3] - hp, st.x[c, 3:] - hv)
        alert_level(
            ap_.cpa_m,
            ap_.tcpa_s,
            ap_.range_m,
            warning_cpa_m=a.warning_cpa_m,
            warning_tcpa_s=a.warning_tcpa_s,
            caution_cpa_m=a.caution_cpa_m,
            caution_tcpa_s=a.caution_tcpa_s,
            advisory_range_m=a.advisory_range_m,
        )
        t3 = time.perf_counter()
        if k >= 10:  # warm-up windows left out
            parts["detect"].append((t1 - t0) * 1e3)
            parts["track"].append((t2 - t1) * 1e3)
            parts["cpa"].append((t3 - t2) * 1e3)
            confirmed.append(int(c.sum()))
    total = np.sum([parts[k] for k in parts], axis=0)

    def q(x):
        x = np.asarray(x)
        return {f"p{n}": float(np.percentile(x, n)) for n in (50, 90, 99)}

    model_ms = model_batch1_ms() or float("nan")
    per_window = {**{k: q(v) for k, v in parts.items()}, "total": q(total)}
    print(
        f"{len(total)} windows of {POINTS} returns, {args.targets} targets, "
        f"{float(np.mean(confirmed)):.1f} confirmed tracks on average"
    )
    for k, v in per_window.items():
        print(f"  {k:7s} p50 {v['p50']:.3f} ms  p90 {v['p90']:.3f} ms  p99 {v['p99']:.3f} ms")
        run.row(
            part=k,
            p50_ms=v["p50"],
            p90_ms=v["p90"],
            p99_ms=v["p99"],
            targets=args.targets,
            confirmed_tracks=float(np.mean(confirmed)),
        )
    print(f"  model (one_tnet, batch 1, fp32): {model_ms:.3f} ms")
    run.row(part="model one_tnet batch 1 fp32", p50_ms=model_ms, targets=args.targets)
    run.finish(
        {
            "part": "per window",
            "p50_ms": "p50 ms",
            "p90_ms": "p90 ms",
            "p99_ms": "p99 ms",
            "targets": "targets",
            "confirmed_tracks": "confirmed tracks",
        },
        note=f"{len(total)} windows of {POINTS} returns; budget 2 ms a window for "
        f"detections + tracking + CPA; torch threads {args.threads}",
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
