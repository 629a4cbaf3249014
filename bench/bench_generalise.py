"""What one unseen campaign (protocol `generalisation`) costs: data stages and scoring.

    python bench/bench_generalise.py [--profile paper] [--duration-scale 0.25] [--seed 1]
        [--models ROOT]     # ROOT holds models/ and processed/windows/meta.json (default: .)
        [--out DIR]         # default bench/out/generalise

Simulates the campaign as `generalise_simulate` does (the `simulate` params of params.yaml
with --seed and the flight time x --duration-scale), runs ingest, sync, label_gps,
label_region and merge_labels on it in process (each stage's main(), imports not counted),
then packs every return (all_returns) and scores each model of ROOT/models as `generalise`
does. Prints per step the wall and CPU seconds and the load average (a shared machine makes
the figures noisy: say so when quoting them). Without --models, only the data stages run.
"""

from __future__ import annotations

import importlib
import os
import resource
import sys
import time
from pathlib import Path

import _common

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pipeline.core.base import paths  # noqa: E402
from pipeline.core.base.params import load_params  # noqa: E402

CHAIN = ("ingest", "sync", "label_gps", "label_region", "merge_labels")


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


class Clock:
    def __init__(self) -> None:
        self.rows: list[tuple[str, float, float]] = []

    def time(self, name: str, fn):
        t0, c0 = time.monotonic(), _cpu()
        out = fn()
        self.rows.append((name, time.monotonic() - t0, _cpu() - c0))
        print(f"  {name:<28s} wall {self.rows[-1][1]:7.1f} s  cpu {self.rows[-1][2]:7.1f} s")
        return out


def main() -> None:
    ap = _common.parser("bench_generalise", __doc__)
    ap.add_argument("--profile", default=None, help="default: simulate.profile of params.yaml")
    ap.add_argument("--duration-scale", type=float, default=None, help="default: params")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--models", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "out" / "generalise")
    a = ap.parse_args()
    run = _common.Run("bench_generalise", a)
    params = load_params(REPO / "params.yaml")
    scale = a.duration_scale if a.duration_scale is not None else params.generalise.duration_scale
    base = params.simulate
    p = base.model_copy(
        update={
            "seed": a.seed,
            "profile": a.profile or base.profile,
            "duration_scale": base.duration_scale * scale,
            "out": str(a.out / "campaign"),
        }
    )
    from pipeline.core.simulator.simulation import simulate

    print(f"load average {os.getloadavg()}; profile {p.profile}, seed {a.seed}, x{scale:g}")
    clock = Clock()
    rep = clock.time("simulate", lambda: simulate(p, a.out / "campaign", progress=False))
    root = a.out / "out"
    for stage in CHAIN:
        mod = importlib.import_module(f"pipeline.stages.{stage}")
        argv = ["--campaign", str(a.out / "campaign"), "--out-root", str(root)]
        clock.time(stage, lambda mod=mod, argv=argv: mod.main(argv))
    data_wall = sum(r[1] for r in clock.rows)
    data_cpu = sum(r[2] for r in clock.rows)
    print(
        f"  {'data stages':<28s} wall {data_wall:7.1f} s  cpu {data_cpu:7.1f} s "
        f"({rep['returns']} returns)"
    )
    if a.models is not None:
        from pipeline.core.base.registry import EVALUATED_MODELS
        from pipeline.core.dataset.points import read_labeled_points
        from pipeline.core.dataset.samples import check_model, load_window_meta, predict_labels
        from pipeline.core.evaluation.evaluate import score
        from pipeline.core.evaluation.generalise import all_returns_windows, coverage
        from pipeline.core.learning.model_io import load_model

        meta = load_window_meta(a.models / paths.WINDOWS_META)
        cols = list(dict.fromkeys(["label", "doppler", *meta.features]))
        pts = read_labeled_points(root / paths.LABELED_POINTS, cols)
        w = clock.time("pack all returns", lambda: all_returns_windows(pts, meta, "bench"))
        c = coverage(w, pts.height, "bench")
        print(f"    {c['scored']} returns scored once in {c['samples']} samples")
        for name in EVALUATED_MODELS:
            m = load_model(a.models / paths.model_dir(name))
            check_model(m, meta, name)
            s = clock.time(f"score {name}", lambda m=m: score(w, predict_labels(m, w.features)))
            print(
                f"    accuracy {s.metrics.overall_accuracy:.4f} macro F1 {s.metrics.macro_f1:.4f}"
            )
    print(f"load average {os.getloadavg()}")
    for name, wall, cpu in clock.rows:
        run.row(step=name, wall_s=round(wall, 1), cpu_s=round(cpu, 1))
    run.row(step="data stages", wall_s=round(data_wall, 1), cpu_s=round(data_cpu, 1))
    run.finish(
        {"step": "step", "wall_s": "wall s", "cpu_s": "CPU s"},
        note=f"profile {p.profile}, seed {a.seed}, flight time x{scale:g}; "
        f"{rep['returns']} returns; each stage's main() in process (imports not counted).",
    )


if __name__ == "__main__":
    main()
