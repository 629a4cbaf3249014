"""Training on several processes (core.learning.distributed): sharding, launcher, thread shares, and
two gloo processes on the tiny profile against one process."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from builders import REPO
from builders.tools import stage_command, write_train_params
from builders.windows import write_window_subset

from pipeline.core.base import paths
from pipeline.core.base.params import ParamsError, parse_params
from pipeline.core.learning import distributed as D
from pipeline.core.learning.train_step import EpochBatches


def replica(rank: int, world: int) -> D.Replica:
    return D.Replica(rank, world, rank, world, torch.device("cpu"), "gloo")


@pytest.mark.parametrize("n,bs,world", [(23, 6, 2), (23, 6, 3), (40, 8, 2), (5, 4, 2)])
def test_ranks_split_every_one_process_batch_disjointly(n, bs, world):
    x = torch.arange(n, dtype=torch.float32).reshape(n, 1)
    y = torch.arange(n, dtype=torch.int64).reshape(n, 1)
    one = EpochBatches(x, y, bs, torch.Generator().manual_seed(3), torch.device("cpu"))
    ranks = [
        D.ShardedEpochBatches(
            x, y, bs, torch.Generator().manual_seed(3), torch.device("cpu"), replica(r, world)
        )
        for r in range(world)
    ]
    for _ in range(2):  # two epochs: the generators stay in step
        single = [xb[:, 0].clone() for xb, _ in one.epoch()]
        shards = [[xb[:, 0].clone() for xb, _ in b.epoch()] for b in ranks]
        assert all(len(s) == len(shards[0]) for s in shards)
        trained = []
        for step, parts in enumerate(zip(*shards, strict=True)):
            merged = torch.cat(parts)
            assert len(set(merged.tolist())) == merged.numel()  # disjoint
            # rank r holds the r-th slice of the one-process batch of this step
            assert torch.equal(merged, single[step][: merged.numel()])
            trained += merged.tolist()
        assert ranks[0].left_out == n - len(trained) < n
        assert len(ranks[0]) == len(one)


def test_batch_size_must_split_over_the_processes():
    with pytest.raises(ValueError, match="does not split over 3"):
        D.ShardedEpochBatches(
            torch.zeros(8, 1),
            torch.zeros(8, 1),
            8,
            torch.Generator(),
            torch.device("cpu"),
            replica(0, 3),
        )
    ok = parse_params({"train": {"devices": 2, "batch_size": 32}})
    assert ok.train.devices == 2 and ok.train.nodes == 1
    for bad in ({"devices": 2, "batch_size": 31}, {"devices": 2, "nodes": 2, "batch_size": 4}):
        with pytest.raises(ParamsError, match="global batch"):
            parse_params({"train": bad})
    for bad in ({"devices": 0}, {"nodes": 0}, {"devices": True}):
        with pytest.raises(ParamsError, match="train"):
            parse_params({"train": bad})
    assert parse_params({"train": {"batch_size": 1}}).train.batch_size == 1  # one process


def test_relaunch_command_and_launch_checks():
    argv = ["--params", "p.yaml", "--out-root", "."]
    assert D.relaunch_command(1, 1, argv, env={}) is None
    assert D.relaunch_command(2, 1, argv, env={"WORLD_SIZE": "2"}) is None  # already a rank
    cmd = D.relaunch_command(2, 1, argv, env={})
    assert cmd[:3] == [sys.executable, "-m", "torch.distributed.run"]
    assert "--nproc-per-node=2" in cmd and "--nnodes=1" in cmd and "--standalone" in cmd
    assert cmd[-6:] == ["-m", "pipeline.stages.train", *argv]
    with pytest.raises(ValueError, match="PET_RDZV_ENDPOINT"):
        D.relaunch_command(1, 2, argv, env={})
    cmd = D.relaunch_command(1, 2, argv, env={"PET_RDZV_ENDPOINT": "node0:29400"})
    assert "--rdzv-backend=c10d" in cmd and "--nnodes=2" in cmd and "--standalone" not in cmd
    assert not any("node0" in c for c in cmd)  # torchrun reads it from the environment
    static = {"PET_RDZV_BACKEND": "static", "PET_MASTER_ADDR": "node0"}
    with pytest.raises(ValueError, match="PET_NODE_RANK"):
        D.relaunch_command(1, 2, argv, env=static)
    cmd = D.relaunch_command(1, 2, argv, env={**static, "PET_NODE_RANK": "1"})
    assert not any(c.startswith("--rdzv-backend") for c in cmd)
    with pytest.raises(ValueError, match="2 CUDA device"):
        D.check_launch(4, 1, {}, cuda_devices=2)
    D.check_launch(2, 1, {}, cuda_devices=2)


def test_thread_share_per_rank_and_queue_worker(tmp_path):
    assert D.thread_share(2, env={}) == 2  # a lone run: train.threads as it is
    ranks = {"WORLD_SIZE": "2", "LOCAL_WORLD_SIZE": "2"}
    assert D.thread_share(2, env=ranks) == 1 and D.thread_share(8, env=ranks) == 4
    assert D.thread_share(1, env=ranks) == 1
    assert D.thread_share(4, env={"PIPELINE_WORKERS": "2"}) == 2
    assert D.thread_share(2, env={**ranks, "PIPELINE_WORKERS": "2"}) == 1
    with pytest.raises(ValueError, match="PIPELINE_WORKERS"):
        D.thread_share(2, env={"PIPELINE_WORKERS": "two"})
    # a queued DVC experiment: count the repository's live `dvc exp queue-worker` processes
    celery = tmp_path / ".dvc/tmp/exps/celery"
    celery.mkdir(parents=True)
    queued = {"DVC_EXP_NAME": "exp-1", "DVC_ROOT": str(tmp_path)}
    assert D.queue_workers(queued) == 1
    workers = [
        subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", "queue-worker"])
        for _ in range(2)
    ]
    try:
        for i, w in enumerate(workers, 1):
            (celery / f"dvc-exp-worker-{i}.pid").write_text(str(w.pid))
            deadline = time.monotonic() + 30  # until the child has exec'ed its command line
            while b"queue-worker" not in Path(f"/proc/{w.pid}/cmdline").read_bytes():
                assert time.monotonic() < deadline
                time.sleep(0.01)
        (celery / "dvc-exp-worker-3.pid").write_text(str(os.getpid()))  # not a worker
        (celery / "dvc-exp-worker-4.pid").write_text("999999999")  # gone
        assert D.queue_workers(queued) == 2
        assert D.thread_share(2, env=queued) == 1
        assert D.thread_share(2, env={"DVC_ROOT": str(tmp_path)}) == 2  # not a queued run
    finally:
        for w in workers:
            w.kill()
            w.wait()


# ----------------------------------------------------------------------------- two processes


def env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = str(REPO) + os.pathsep + e.get("PYTHONPATH", "")
    for k in (*D.TORCHRUN_ENV, D.WORKERS_ENV, "DVC_EXP_NAME"):
        e.pop(k, None)
    return e


def train_in(root: Path, train: dict) -> float:
    write_train_params(root, train)
    t0 = time.monotonic()
    proc = subprocess.run(
        stage_command("train", "--params", "params.yaml", "--out-root", "."),
        cwd=root,
        env=env(),
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    return time.monotonic() - t0


def weights(root: Path) -> dict[str, torch.Tensor]:
    return torch.load(root / paths.POINTNET_DIR / "model.pt", weights_only=True)["state_dict"]


# The configuration the tolerances below were measured on (the paper's model and inputs; the
# default's half-width model on 6 inputs differs by more after 4 steps: train loss 0.032).
SMALL = {
    "max_epochs": 1,
    "batch_size": 16,
    "precision": "fp32",
    "compile": False,
    "threads": 2,
    "model": "one_tnet",
    "features": "paper",
}


@pytest.mark.slow
def test_two_gloo_processes_match_one_process(tiny_windows, tmp_path):
    """One epoch on 64 tiny-profile samples (slow: ~50-100 s on the loaded 2-core machine):
    one process vs two gloo processes (1 thread each) started by the stage's own launcher
    (train.devices: 2)."""
    roots = {}
    for name, extra in (("one", {}), ("two", {"devices": 2})):
        roots[name] = tmp_path / name
        write_window_subset(roots[name], tiny_windows, 64, 24)
        wall = train_in(roots[name], {**SMALL, **extra})
        log = json.loads((roots[name] / paths.TRAIN_LOG).read_text())
        print(
            f"{name}: {log['processes']} process(es) x {log['threads']} thread(s): epoch "
            f"{log['history'][0]['epoch_s']:.1f} s (train {log['history'][0]['train_s']:.1f} s), "
            f"stage {wall:.1f} s"
        )
    one, two = (json.loads((roots[n] / paths.TRAIN_METRICS).read_text()) for n in ("one", "two"))
    log2 = json.loads((roots["two"] / paths.TRAIN_LOG).read_text())
    assert log2["processes"] == 2 and log2["threads"] == 1
    # rank 0 alone wrote the outputs; no checkpoint is left behind
    assert sorted(p.name for p in (roots["two"] / paths.POINTNET_DIR).iterdir()) == [
        "_manifest.json",
        "input_ranges.json",
        "meta.json",
        "model.pt",
    ]
    assert not (roots["two"] / paths.TRAIN_CHECKPOINT).exists()
    diffs = {k: abs(one["val"][k] - two["val"][k]) for k in ("loss", "accuracy", "macro_f1")}
    diffs["train_loss"] = abs(one["train"]["loss"] - two["train"]["loss"])
    w1, w2 = weights(roots["one"]), weights(roots["two"])
    assert w1.keys() == w2.keys()
    keys = [k for k in w1 if w1[k].is_floating_point() and "running_" not in k]  # parameters
    flat1 = torch.cat([w1[k].double().ravel() for k in keys])
    flat2 = torch.cat([w2[k].double().ravel() for k in keys])
    rel = float((flat1 - flat2).norm() / flat1.norm())
    print(f"one vs two processes: |diff| {diffs}; relative parameter difference {rel:.3g}")
    # Not bit-equal: each rank's BatchNorm normalises half a batch and the running statistics
    # are averaged over the ranks (one sample of an epoch's last batch is left out when it does
    # not split). Measured on this set (64 samples, 4 steps, BatchNorm statistics averaged):
    # |train loss diff| 0.0015, |val loss diff| 0.043 (of ~1.4), parameters 4.2 % apart.
    # Accuracy and macro F1 are printed, not asserted: after 4 steps the argmax of a barely
    # trained model flips between classes (|accuracy diff| 0.25 at that val loss diff; 0.03
    # with rank 0's statistics broadcast instead of averaged).
    assert diffs["train_loss"] < 0.02
    assert diffs["loss"] < 0.1 * one["val"]["loss"]
    assert rel < 0.15
    assert np.isfinite(list(diffs.values())).all()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_nodes_meet_by_c10d_rendezvous_and_train_the_two_process_model(tiny_windows, tmp_path):
    """train.nodes: 2, two launchers on this machine as two nodes (each its own copy of the
    windows, as two machines after `dvc pull`), meeting through torchrun's c10d rendezvous at
    PET_RDZV_ENDPOINT. Global rank 0's node writes the model, the other node nothing; the
    model is bit for bit the one of two processes on one node (each rank 1 thread in both)."""
    small = {**SMALL, "threads": 2}
    ref = tmp_path / "one_node"
    write_window_subset(ref, tiny_windows, 64, 24)
    train_in(ref, {**small, "devices": 2})
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["train"].update({**small, "threads": 1, "nodes": 2, "devices": 1})
    e = {**env(), "PET_RDZV_ENDPOINT": f"127.0.0.1:{_free_port()}", "PET_RDZV_ID": "nodes"}
    nodes = [tmp_path / f"node{i}" for i in range(2)]
    procs = []
    for root in nodes:
        write_window_subset(root, tiny_windows, 64, 24)
        (root / "params.yaml").write_text(yaml.safe_dump(params))
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", "pipeline.stages.train", "--params", "params.yaml"],
                cwd=root,
                env=e,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                text=True,
            )
        )
    outs = [p.communicate(timeout=600)[0] for p in procs]
    for p, out in zip(procs, outs):
        assert p.returncode == 0, out[-4000:]
    written = [r for r in nodes if (r / paths.POINTNET_DIR / "model.pt").is_file()]
    assert len(written) == 1, outs
    other = next(r for r in nodes if r not in written)
    assert not (other / paths.POINTNET_DIR).exists() and not (other / paths.TRAIN_METRICS).exists()
    log = json.loads((written[0] / paths.TRAIN_LOG).read_text())
    assert log["processes"] == 2 and log["threads"] == 1
    w_ref, w_nodes = weights(ref), weights(written[0])
    assert w_ref.keys() == w_nodes.keys()
    assert all(torch.equal(w_ref[k], w_nodes[k]) for k in w_ref)
    m_ref, m_nodes = (json.loads((r / paths.TRAIN_METRICS).read_text()) for r in (ref, written[0]))
    assert m_ref == m_nodes
