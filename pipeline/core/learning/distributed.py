"""Training on several processes, and several trainings on one machine.

- ``torchrun --nproc-per-node N -m pipeline.stages.train`` (or ``train.devices``/``train.nodes``,
  whose launcher ``relaunch_command`` re-executes the stage under ``torch.distributed.run``)
  runs DistributedDataParallel: gloo on CPU, NCCL on CUDA (one GPU per rank,
  ``cuda:LOCAL_RANK``). ``init`` reads torchrun's environment (``RANK``, ``WORLD_SIZE``,
  ``LOCAL_RANK``, ``LOCAL_WORLD_SIZE``); without it (or with ``WORLD_SIZE=1``) it returns
  None and training runs exactly the one-process code path.
- The data: every rank draws the same seeded permutation per epoch as one process does
  (``ShardedEpochBatches``) and takes its own disjoint slice of each global batch of
  ``train.batch_size`` samples (``batch_size // world`` each), so a step sees the samples a
  one-process step sees; gradients are averaged by DDP. When the epoch's last, partial batch
  does not split evenly, the remainder (< world samples, a different one every epoch) is left
  out and counted (``left_out``). Validation is scored in contiguous shards and the loss sums
  and confusion matrix are all-reduced, so every rank takes the same early-stopping decision.
- BatchNorm statistics: each rank updates its running statistics from its own slice during
  the epoch (DDP's per-forward sync of rank 0's buffers is off); ``sync_buffers``
  averages them over the ranks after each epoch, before validation and the checkpoint. The
  running mean's update is linear, so the average equals the running mean one process keeps
  over whole batches (given the same weights); the running variance misses the spread between
  the slices' means (slightly lower).
- Threads: each rank gets ``train.threads // LOCAL_WORLD_SIZE`` (at least 1), further divided
  by the number of DVC queue workers running at once (``queue_workers``): ``PIPELINE_WORKERS``
  when set, else the live ``dvc exp queue-worker`` processes of the repository that queued the
  experiment (``$DVC_ROOT/.dvc/tmp/exps/celery/dvc-exp-worker-*.pid``; DVC sets ``DVC_ROOT``
  and ``DVC_EXP_NAME`` in queued runs), else 1.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from pipeline.core.learning.train_step import EpochBatches

# torchrun's environment; WORLD_SIZE > 1 means "one rank of a distributed run".
TORCHRUN_ENV = ("RANK", "WORLD_SIZE", "LOCAL_RANK", "LOCAL_WORLD_SIZE")
WORKERS_ENV = "PIPELINE_WORKERS"
# torchrun reads every option from PET_<OPTION> as well; these name the c10d rendezvous.
RDZV_ENDPOINT_ENV = "PET_RDZV_ENDPOINT"
RDZV_ID_ENV = "PET_RDZV_ID"
RDZV_BACKEND_ENV = "PET_RDZV_BACKEND"
NODE_RANK_ENV = "PET_NODE_RANK"
MASTER_ADDR_ENV = "PET_MASTER_ADDR"


@dataclass(frozen=True)
class Replica:
    """This process's place in a distributed run."""

    rank: int
    world: int
    local_rank: int
    local_world: int
    device: torch.device
    backend: str  # gloo | nccl

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def _env_int(env: Mapping[str, str], name: str, default: int) -> int:
    v = env.get(name)
    if v is None or v == "":
        return default
    try:
        return int(v)
    except ValueError:
        raise ValueError(f"environment variable {name}={v!r}: expected an integer") from None


def world_size(env: Mapping[str, str] | None = None) -> int:
    """WORLD_SIZE of torchrun's environment (1 without one)."""
    return _env_int(os.environ if env is None else env, "WORLD_SIZE", 1)


def init() -> Replica | None:
    """Join the process group torchrun set up; None in a one-process run."""
    import torch.distributed as dist

    env = os.environ
    world = world_size(env)
    if world <= 1:
        return None
    rank = _env_int(env, "RANK", 0)
    local_rank = _env_int(env, "LOCAL_RANK", 0)
    local_world = _env_int(env, "LOCAL_WORLD_SIZE", world)
    if torch.cuda.is_available():
        if torch.cuda.device_count() < local_world:
            raise ValueError(
                f"{local_world} processes on this node but {torch.cuda.device_count()} CUDA "
                "device(s): NCCL needs one GPU per process (lower train.devices)"
            )
        device, backend = torch.device("cuda", local_rank), "nccl"
        torch.cuda.set_device(device)
    else:
        device, backend = torch.device("cpu"), "gloo"
    if not dist.is_initialized():
        dist.init_process_group(backend)
    return Replica(rank, world, local_rank, local_world, device, backend)


def shutdown() -> None:
    import torch.distributed as dist

    if dist.is_available() and dist.is_initialized():
        dist.destroy_process_group()


# ----------------------------------------------------------------------------- launching


def relaunch_command(
    devices: int, nodes: int, stage_argv: Sequence[str], env: Mapping[str, str] | None = None
) -> list[str] | None:
    """The torchrun command that runs the train stage on devices x nodes processes, or None
    when one process is asked for or this process already is a rank of torchrun's.

    One node: ``--standalone`` (a free local port). Several: c10d rendezvous at
    ``PET_RDZV_ENDPOINT`` (host:port of a node every node reaches; optional ``PET_RDZV_ID``,
    ``PET_NODE_RANK``), read by torchrun itself from the environment of every node.
    """
    env = os.environ if env is None else env
    if devices * nodes <= 1 or "WORLD_SIZE" in env:
        return None
    cmd = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        f"--nproc-per-node={devices}",
        f"--nnodes={nodes}",
    ]
    check_launch(devices, nodes, env)
    if nodes == 1:
        cmd.append("--standalone")
    elif not env.get(RDZV_BACKEND_ENV):
        cmd.append("--rdzv-backend=c10d")  # PET_RDZV_BACKEND=static picks node ranks by hand
    return [*cmd, "-m", "pipeline.stages.train", *stage_argv]


def check_launch(
    devices: int, nodes: int, env: Mapping[str, str], cuda_devices: int | None = None
) -> None:
    """What `train.devices` / `train.nodes` need beyond params.yaml (checked when the stage
    starts, on the machine that runs it; a ValueError names the key and the fix)."""
    if cuda_devices is None:
        cuda_devices = torch.cuda.device_count() if torch.cuda.is_available() else 0
    if cuda_devices and devices > cuda_devices:
        raise ValueError(
            f"params.yaml: `train.devices` is {devices} but this node has {cuda_devices} CUDA "
            "device(s): NCCL runs one process per GPU (lower train.devices)"
        )
    if not cuda_devices and devices > (os.cpu_count() or 1):
        raise ValueError(
            f"params.yaml: `train.devices` is {devices} but this machine has "
            f"{os.cpu_count()} CPU cores (one gloo process per core at most)"
        )
    if nodes > 1 and env.get(RDZV_BACKEND_ENV) == "static":
        missing = [k for k in (MASTER_ADDR_ENV, NODE_RANK_ENV) if not env.get(k)]
        if missing:
            raise ValueError(
                f"params.yaml: `train.nodes` is {nodes} with {RDZV_BACKEND_ENV}=static: set "
                f"{' and '.join(missing)} on every node (node rank 0 writes the outputs)"
            )
    elif nodes > 1 and not env.get(RDZV_ENDPOINT_ENV):
        raise ValueError(
            f"params.yaml: `train.nodes` is {nodes}: set {RDZV_ENDPOINT_ENV}=host:port (a "
            f"node every node reaches; optionally {RDZV_ID_ENV}=<job id>) on every node "
            "before starting the train stage there (torchrun's c10d rendezvous)"
        )


# ----------------------------------------------------------------------------- threads


def queue_workers(env: Mapping[str, str] | None = None) -> int:
    """How many DVC queue workers train at once on this machine (see the module doc)."""
    env = os.environ if env is None else env
    explicit = env.get(WORKERS_ENV)
    if explicit not in (None, ""):
        n = _env_int(env, WORKERS_ENV, 1)
        if n < 1:
            raise ValueError(f"environment variable {WORKERS_ENV}={explicit!r}: expected >= 1")
        return n
    if not env.get("DVC_EXP_NAME") or not env.get("DVC_ROOT"):
        return 1
    alive = 0
    for pidfile in (Path(env["DVC_ROOT"]) / ".dvc/tmp/exps/celery").glob("dvc-exp-worker-*.pid"):
        try:
            pid = int(pidfile.read_text().strip())
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes()
        except (OSError, ValueError):
            continue
        if b"queue-worker" in cmdline:
            alive += 1
    return max(alive, 1)


def thread_share(threads: int, env: Mapping[str, str] | None = None) -> int:
    """Intra-op threads for this process: train.threads split over the ranks on this node
    and the DVC queue workers training at once (at least 1; unchanged in a lone run)."""
    env = os.environ if env is None else env
    local = _env_int(env, "LOCAL_WORLD_SIZE", 1) if world_size(env) > 1 else 1
    return max(1, threads // (local * queue_workers(env)))


# ----------------------------------------------------------------------------- data


class ShardedEpochBatches(EpochBatches):
    """This rank's slice of every global batch of ``batch_size`` samples (see module doc)."""

    def __init__(
        self,
        x: torch.Tensor,
        y: torch.Tensor,
        batch_size: int,
        generator: torch.Generator,
        device: torch.device,
        replica: Replica,
        min_batch: int = 2,
    ):
        if batch_size % replica.world:
            raise ValueError(
                f"train.batch_size {batch_size} does not split over {replica.world} processes "
                "(it is the global batch: use a multiple of train.devices x train.nodes)"
            )
        super().__init__(x, y, batch_size // replica.world, generator, device, min_batch)
        self.global_bs, self.replica = batch_size, replica
        self.left_out = 0  # samples of the last epoch no rank trained on

    def __len__(self) -> int:
        return -(-self.n // self.global_bs)

    def epoch(self) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        order = torch.randperm(self.n, generator=self.gen)  # the same draw on every rank
        r, w = self.replica.rank, self.replica.world
        self.left_out = 0
        for b0 in range(0, self.n, self.global_bs):
            k = min(self.global_bs, self.n - b0)
            per = k // w
            if per < self.min_batch:
                self.left_out += k
                continue
            self.left_out += k - per * w
            idx = order[b0 + r * per : b0 + (r + 1) * per]
            yield self.batch(idx, per)


# ----------------------------------------------------------------------------- model


class _WithTransform(nn.Module):
    """DDP calls ``forward``; the training loss needs the feature transform too."""

    def __init__(self, net: nn.Module):
        super().__init__()
        self.net = net

    def forward(self, x: torch.Tensor):
        return self.net.forward_with_transform(x)


class DataParallelNet:
    """What ``TrainStep`` trains in a distributed run: the network under DDP (gradients
    all-reduced during backward), with the network's ``forward_with_transform``."""

    def __init__(self, net: nn.Module, replica: Replica):
        from torch.nn.parallel import DistributedDataParallel

        ids = [replica.device.index] if replica.device.type == "cuda" else None
        self.ddp = DistributedDataParallel(
            _WithTransform(net), device_ids=ids, forward_sync_buffers=False
        )

    def forward_with_transform(self, x: torch.Tensor):
        return self.ddp(x)


def sync_buffers(net: nn.Module, replica: Replica) -> None:
    """Average the floating-point buffers (BatchNorm running statistics) over the ranks;
    integer ones (batches tracked) are the same on every rank and are broadcast from rank 0."""
    import torch.distributed as dist

    for b in net.buffers():
        if b.is_floating_point():
            dist.all_reduce(b)
            b.div_(replica.world)
        else:
            dist.broadcast(b, 0)


def all_sum(values: Sequence[float], replica: Replica) -> list[float]:
    """Sum floats over the ranks (float64)."""
    import torch.distributed as dist

    t = torch.tensor(list(values), dtype=torch.float64, device=_comm_device(replica))
    dist.all_reduce(t)
    return [float(v) for v in t.cpu()]


def _comm_device(replica: Replica) -> torch.device:
    return replica.device if replica.backend == "nccl" else torch.device("cpu")


def evaluate_sharded(
    net: nn.Module,
    features: np.ndarray,
    labels: np.ndarray,
    weight: torch.Tensor,
    replica: Replica,
    precision: str,
    logits_fn: Callable[..., torch.Tensor],
    num_classes: int,
    batch_size: int = 128,
) -> dict[str, float]:
    """Validation loss (class-weighted mean cross-entropy), accuracy and macro F1 of the
    whole set, each rank scoring a contiguous shard (the same figures as one process's up to
    float summation order)."""
    import torch.distributed as dist
    import torch.nn.functional as F

    from pipeline.core.base.metrics import class_metrics, confusion_matrix

    n = features.shape[0]
    lo, hi = n * replica.rank // replica.world, n * (replica.rank + 1) // replica.world
    cm = np.zeros((num_classes, num_classes), np.int64)
    num = den = 0.0
    if hi > lo:
        logits = logits_fn(net, features[lo:hi], replica.device, precision, batch_size)
        y = torch.from_numpy(labels[lo:hi]).reshape(-1).long()
        flat = logits.reshape(-1, num_classes)
        num = float(F.cross_entropy(flat, y, weight=weight, reduction="sum").double())
        den = float(weight[y].double().sum())
        cm = confusion_matrix(labels[lo:hi], logits.argmax(-1).numpy(), num_classes)
    dev = _comm_device(replica)
    sums = torch.tensor([num, den], dtype=torch.float64, device=dev)
    cmt = torch.from_numpy(np.ascontiguousarray(cm, dtype=np.int64)).to(dev)
    dist.all_reduce(sums)
    dist.all_reduce(cmt)
    m = class_metrics(cmt.cpu().numpy())
    num, den = (float(v) for v in sums.cpu())
    return {
        "loss": num / den if den else float("nan"),
        "accuracy": m.overall_accuracy,
        "macro_f1": m.macro_f1,
    }


__all__ = [
    "DataParallelNet",
    "Replica",
    "ShardedEpochBatches",
    "all_sum",
    "check_launch",
    "evaluate_sharded",
    "init",
    "queue_workers",
    "relaunch_command",
    "shutdown",
    "sync_buffers",
    "thread_share",
    "world_size",
]
