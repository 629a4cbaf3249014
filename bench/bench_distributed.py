"""One process vs N gloo processes for the train stage, on windows you already have.

    python bench/bench_distributed.py --root DIR [--processes 2] [--epochs 3] [--threads 2]
                                # DIR: an --out-root holding processed/windows (e.g. a
                                # tiny-profile run); the runs go to DIR/bench_distributed/

Runs `python -m pipeline.stages.train` (what `dvc repro` runs) three times with the same params
except: one process (train.threads threads), N processes (train.devices = N, so
train.threads // N threads each), and one process with train.seed + 1 (what a seed changes,
to judge the N-process difference against). Prints per run the epoch times (train part and
whole epoch with validation) and the stage's wall time, then the differences of the final
validation metrics and the relative distance of the weights, and the load average (a shared
machine makes the times noisy: say so when you quote them).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import _common
from builders.tools import stage_command, write_train_params

REPO = Path(__file__).resolve().parents[1]


def run(root: Path, train: dict) -> dict:
    write_train_params(root, train)
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    t0 = time.monotonic()
    subprocess.run(
        stage_command("train", "--params", "params.yaml", "--out-root", "."),
        cwd=root,
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
    )
    wall = time.monotonic() - t0
    log = json.loads((root / "logs/train.json").read_text())
    metrics = json.loads((root / "dvclive/train/metrics.json").read_text())
    return {"wall": wall, "log": log, "metrics": metrics}


def weights(root: Path):
    """The trained parameters (BatchNorm running statistics left out) as one vector."""
    import torch

    sd = torch.load(root / "models/pointnet/model.pt", weights_only=True)["state_dict"]
    keys = [k for k in sd if sd[k].is_floating_point() and "running_" not in k]
    return torch.cat([sd[k].double().ravel() for k in keys])


def main() -> None:
    ap = _common.parser("bench_distributed", __doc__)
    ap.add_argument("--root", type=Path, required=True)
    ap.add_argument("--processes", type=int, default=2)
    ap.add_argument("--epochs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args()
    bench = _common.Run("bench_distributed", args)
    base = {
        "max_epochs": args.epochs,
        "patience": args.epochs,
        "threads": args.threads,
        "precision": "fp32",
        "compile": False,
    }
    out = args.root / "bench_distributed"
    shutil.rmtree(out, ignore_errors=True)
    runs = {
        "one": {},
        f"{args.processes} procs": {"devices": args.processes},
        "one, seed+1": {"seed": 1},
    }
    res = {}
    for name, extra in runs.items():
        d = out / name.replace(" ", "_").replace(",", "").replace("+", "p")
        (d / "processed").mkdir(parents=True)
        shutil.copytree(args.root / "processed/windows", d / "processed/windows")
        packed = args.root / "processed/packed"
        if packed.is_dir():  # the windows index their returns in packed/, read in place
            (d / "processed/packed").symlink_to(packed.resolve(), target_is_directory=True)
        res[name] = run(d, {**base, **extra})
        res[name]["weights"] = weights(d)
        h = res[name]["log"]["history"]
        print(
            f"{name:12s}: {res[name]['log']['processes']} x {res[name]['log']['threads']} thr; "
            f"epoch train s {[round(r['train_s'], 1) for r in h]}, "
            f"epoch s {[round(r['epoch_s'], 1) for r in h]}; stage {res[name]['wall']:.1f} s; "
            f"final val loss {h[-1]['val_loss']:.4f} acc {h[-1]['val_accuracy']:.4f} "
            f"macro F1 {h[-1]['val_macro_f1']:.4f}"
        )
    one = res["one"]
    for name in list(runs)[1:]:
        a, b = one["log"]["history"][-1], res[name]["log"]["history"][-1]
        w = float((one["weights"] - res[name]["weights"]).norm() / one["weights"].norm())
        print(
            f"one vs {name}: |d val loss| {abs(a['val_loss'] - b['val_loss']):.4f}, "
            f"|d acc| {abs(a['val_accuracy'] - b['val_accuracy']):.4f}, "
            f"|d macro F1| {abs(a['val_macro_f1'] - b['val_macro_f1']):.4f}, "
            f"|d train loss| {abs(a['train_loss'] - b['train_loss']):.4f}, "
            f"relative parameter distance {w:.4f}"
        )
    for name in runs:
        h, log = res[name]["log"]["history"], res[name]["log"]
        a = one["log"]["history"][-1]
        w = float((one["weights"] - res[name]["weights"]).norm() / one["weights"].norm())
        bench.row(
            run=name,
            layout=f"{log['processes']} x {log['threads']} threads",
            epoch_s=round(sum(r["epoch_s"] for r in h) / len(h), 1),
            stage_s=round(res[name]["wall"], 1),
            val_loss=round(h[-1]["val_loss"], 4),
            d_val_loss=round(abs(a["val_loss"] - h[-1]["val_loss"]), 4),
            weight_distance=round(w, 4),
        )
    bench.finish(
        {
            "run": "run",
            "layout": "processes x threads",
            "epoch_s": "epoch s (mean)",
            "stage_s": "stage s",
            "val_loss": "final val loss",
            "d_val_loss": "|d val loss| vs one",
            "weight_distance": "relative weight distance vs one",
        },
        note=f"{args.epochs} epochs, fp32 eager, windows of {args.root}.",
    )
    print(f"load average {os.getloadavg()}")


if __name__ == "__main__":
    main()
