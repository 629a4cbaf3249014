"""The user tools and the stages run as a user and `dvc repro` run them, and the outputs
they parse."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import yaml

from builders import REPO


def stage_command(stage: str, *args) -> list[str]:
    """`python -m pipeline.stages.<stage> ARGS` with this interpreter, as dvc.yaml runs it."""
    return [sys.executable, "-m", f"pipeline.stages.{stage}", *map(str, args)]


def _run_in_repo(cmd: list[str]) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=REPO)


def run_doctor(*args):
    """The campaign doctor run as a user runs it (python -m pipeline.tools.doctor)."""
    return _run_in_repo([sys.executable, "-m", "pipeline.tools.doctor", *map(str, args)])


def run_ingest_stage(campaign: Path, out_root: Path) -> subprocess.CompletedProcess:
    """The ingest stage's command on `campaign`, its outputs under `out_root`."""
    return _run_in_repo(stage_command("ingest", "--campaign", campaign, "--out-root", out_root))


def write_train_params(root: Path, train: dict) -> Path:
    """root/params.yaml: the repository's params.yaml with `train` changed as given."""
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["train"].update(train)
    out = root / "params.yaml"
    out.write_text(yaml.safe_dump(params))
    return out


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
