"""The user tools run as a user runs them, and the outputs they parse."""

from __future__ import annotations

import os
import subprocess
import sys

from builders import REPO


def run_doctor(*args):
    """The campaign doctor run as a user runs it (python -m pipeline.tools.doctor)."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run(
        [sys.executable, "-m", "pipeline.tools.doctor", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        cwd=REPO,
    )


def exp_show_entry(name, model, seed, acc, ts, state="success", metrics=True):
    """One experiment as `dvc exp show --json` lists it."""
    data = {
        "rev": name * 4,
        "timestamp": ts,
        "params": {"params.yaml": {"data": {"train": {"model": model, "seed": seed}}}},
        "metrics": {},
    }
    if metrics:
        data["metrics"] = {
            "reports/metrics.json": {
                "data": {
                    "pointnet": {
                        "accuracy": acc,
                        "macro_precision": acc - 0.1,
                        "macro_recall": acc - 0.2,
                        "macro_f1": acc - 0.15,
                        "miou": acc - 0.3,
                    }
                }
            }
        }
    return {
        "revs": [{"rev": name * 4, "name": name, "data": data, "error": None}],
        "executor": {"state": state},
        "name": name,
    }
