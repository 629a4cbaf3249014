"""Checkpoint / resume of the train stage (core.learning.checkpoint): a run killed mid-epoch resumes
from its last checkpoint and ends with the same model directory, bit for bit (one process,
fp32, eager); a checkpoint of other params or data is ignored."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml
from builders import REPO
from builders.windows import write_window_subset

from pipeline.core.base import paths
from pipeline.core.learning.checkpoint import Checkpoint, rng_state, run_key, set_rng_state

TRAIN = {
    "model": "one_tnet",
    "max_epochs": 3,
    "patience": 3,
    "batch_size": 16,
    "precision": "fp32",
    "compile": False,
    "threads": 1,
}


def env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(REPO) + os.pathsep + e.get("PYTHONPATH", "")
    for k in ("RANK", "WORLD_SIZE", "LOCAL_RANK", "LOCAL_WORLD_SIZE", "PIPELINE_WORKERS"):
        e.pop(k, None)
    return e


def setup(root: Path, src: Path, n_train: int = 32, **train) -> Path:
    write_window_subset(root, src, n_train, 16)
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["train"].update({**TRAIN, **train})
    (root / "params.yaml").write_text(yaml.safe_dump(params))
    return root


CMD = [sys.executable, "-m", "pipeline.stages.train", "--params", "params.yaml", "--out-root", "."]


def train(root: Path) -> subprocess.CompletedProcess:
    proc = subprocess.run(CMD, cwd=root, env=env(), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    return proc


def kill_after_first_checkpoint(root: Path) -> int:
    """Start the stage, SIGKILL it as soon as a checkpoint exists (during epoch 2, or while
    it writes epoch 2's checkpoint: atomic, so either epoch's is there); its epoch."""
    proc = subprocess.Popen(
        CMD, cwd=root, env=env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    ckpt = root / paths.TRAIN_CHECKPOINT
    deadline = time.monotonic() + 600
    try:
        while not ckpt.exists():
            assert proc.poll() is None, f"train ended ({proc.returncode}) before a checkpoint"
            assert time.monotonic() < deadline
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    assert not (root / paths.POINTNET_DIR).exists()
    return int(torch.load(ckpt, weights_only=True)["epoch"])


def files(root: Path, rel: str) -> dict[str, bytes]:
    d = root / rel
    return {
        p.relative_to(d).as_posix(): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()
    }


@pytest.mark.slow
def test_killed_run_resumes_to_the_same_model(tiny_windows, tmp_path):
    whole = setup(tmp_path / "whole", tiny_windows)
    train(whole)
    killed = setup(tmp_path / "killed", tiny_windows)
    epoch = kill_after_first_checkpoint(killed)
    saved = (killed / paths.TRAIN_CHECKPOINT).read_bytes()
    assert 1 <= epoch < TRAIN["max_epochs"]
    out = train(killed).stdout
    assert f"resuming after epoch {epoch}" in out
    log = json.loads((killed / paths.TRAIN_LOG).read_text())
    assert "resuming after epoch" in log["checkpoint"]
    assert len(log["history"]) == TRAIN["max_epochs"]
    # the model directory (weights, meta.json, manifest) and dvclive: the same bytes
    assert files(killed, paths.POINTNET_DIR) == files(whole, paths.POINTNET_DIR)
    assert files(killed, paths.TRAIN_LIVE_DIR) == files(whole, paths.TRAIN_LIVE_DIR)
    assert not (killed / paths.TRAIN_CHECKPOINT).exists()  # removed once the model is written
    print(f"killed during epoch {epoch + 1}, resumed: model.pt and dvclive bit-identical")

    # a checkpoint of other data (one sample fewer) or other params is not resumed
    for name, n_train, extra in (("data", 31, {}), ("params", 32, {"max_epochs": 1})):
        other = setup(tmp_path / name, tiny_windows, n_train=n_train, **extra)
        (other / paths.TRAIN_CHECKPOINT).parent.mkdir(parents=True, exist_ok=True)
        (other / paths.TRAIN_CHECKPOINT).write_bytes(saved)
        out = train(other).stdout
        assert "checkpoint of other params, data or code ignored" in out, out
        assert "resuming" not in out


def test_run_key_names_params_data_world_and_code():
    base = run_key({"lr": 1e-3}, "abc", 1)
    assert base == run_key({"lr": 1e-3}, "abc", 1)
    assert (
        len(
            {
                base,
                run_key({"lr": 2e-3}, "abc", 1),
                run_key({"lr": 1e-3}, "abd", 1),
                run_key({"lr": 1e-3}, "abc", 2),
            }
        )
        == 4
    )


def test_checkpoint_round_trip_and_refusals(tmp_path):
    c = Checkpoint(tmp_path / "c.pt", "k1")
    assert c.load() is None and c.note == "no checkpoint"
    c.save({"epoch": 2, "loop": {"history": [{"epoch": 1.0}], "best_loss": float("inf")}})
    got = c.load()
    assert got["epoch"] == 2 and got["loop"]["best_loss"] == float("inf")
    assert "resuming after epoch 2" in c.note
    other = Checkpoint(tmp_path / "c.pt", "k2")
    assert other.load() is None and "ignored" in other.note
    (tmp_path / "c.pt").write_bytes(b"not a checkpoint")
    assert c.load() is None and "unreadable" in c.note
    c.remove()
    assert not (tmp_path / "c.pt").exists()


def test_rng_states_round_trip():
    import random

    import numpy as np

    s = rng_state()
    a = (torch.rand(3), np.random.rand(3), random.random())
    set_rng_state(s)
    b = (torch.rand(3), np.random.rand(3), random.random())
    assert torch.equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]
