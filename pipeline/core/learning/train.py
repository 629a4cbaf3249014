"""Training PointNet on packed samples: the train stage's core (no file I/O).

Adam (lr `train.lr`), batches of `train.batch_size` samples, up to `train.max_epochs` epochs,
early stopping when the validation loss has not improved for `train.patience` epochs; the
best epoch's weights are kept. `train.precision` auto: bf16 autocast where the CPU has AMX
or AVX512-BF16 (or CUDA), else fp32; `train.compile`: the step under torch.compile;
CUDA when present. Per-epoch metrics go to dvclive (dvclive/train); dvc.yaml declares them.

Outputs: models/pointnet/{model.pt, meta.json}; dvclive/train/{metrics.json, plots/}.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from pipeline.core.base.metrics import class_metrics, confusion_matrix
from pipeline.core.base.params import TrainParams
from pipeline.core.base.schema import NUM_CLASSES
from pipeline.core.dataset.samples import Samples
from pipeline.core.learning import distributed
from pipeline.core.learning.augment import Augment, make_batches, make_scheduler
from pipeline.core.learning.checkpoint import Checkpoint, resume, save_epoch
from pipeline.core.learning.model import build
from pipeline.core.learning.runtime import autocast, resolve_precision, select_device, setup_torch
from pipeline.core.learning.train_step import TrainStep

# torch.compile costs 30-70 s on 2 cores (measured; more under load) and saves ~25 % (fp32,
# no AMX) to ~50 % (bf16 on AMX) of a ~0.2-0.8 s step: it pays off after a few hundred steps.
COMPILE_MIN_STEPS = 500

# ----------------------------------------------------------------------------- inputs


# ----------------------------------------------------------------------------- core


def class_weights(labels: np.ndarray, mode: str) -> np.ndarray:
    """Per-class loss weights from training label counts, mean 1 over present classes."""
    if mode not in ("none", "inverse", "inverse_sqrt"):
        raise ValueError(f"train.class_weights: unknown mode {mode!r}")
    if mode == "none":
        return np.ones(NUM_CLASSES)
    counts = np.bincount(labels.ravel(), minlength=NUM_CLASSES).astype(np.float64)
    present = counts > 0
    inv = counts.sum() / np.where(present, counts, 1.0)
    w = np.where(present, inv if mode == "inverse" else np.sqrt(inv), 1.0)
    return np.where(present, w / w[present].mean(), 1.0)


@torch.no_grad()
def predict_logits(
    model: nn.Module,
    features: np.ndarray,
    device: torch.device,
    precision: str,
    batch_size: int = 128,
) -> torch.Tensor:
    """Logits (N, P, C) float32 on the CPU, in eval mode, batched (sharded inputs are read
    a batch at a time).

    The result is allocated once and filled: a list of per-batch outputs left small live
    blocks between the freed activations, and with runtime.keep_freed_memory the heap then
    grew at every validation (measured on paper: +0.1-1.2 GB per pass, flat once filled)."""
    model.eval()
    n = features.shape[0]
    out = None
    for i in range(0, n, batch_size):
        x = torch.from_numpy(np.ascontiguousarray(features[i : i + batch_size])).to(device)
        with autocast(device, precision):
            y = model(x).float()
        if out is None:
            out = torch.empty((n, *y.shape[1:]), dtype=torch.float32)
        out[i : i + y.shape[0]] = y
    if out is None:
        raise ValueError("predict_logits: no samples")
    return out


def evaluate_split(
    model: nn.Module,
    s: Samples,
    loss_fn: nn.Module,
    device: torch.device,
    precision: str,
    batch_size: int = 128,
) -> dict[str, float]:
    logits = predict_logits(model, s.features, device, precision, batch_size)
    y = torch.from_numpy(s.labels)
    loss = float(loss_fn(logits.reshape(-1, NUM_CLASSES), y.reshape(-1)))
    pred = logits.argmax(-1).numpy()
    m = class_metrics(confusion_matrix(s.labels, pred, NUM_CLASSES))
    return {"loss": loss, "accuracy": m.overall_accuracy, "macro_f1": m.macro_f1}


@dataclass
class TrainResult:
    model: nn.Module  # with the best epoch's weights
    history: list[dict[str, float]]
    best_epoch: int  # 1-based
    stopped_early: bool


@dataclass
class _Run:
    """Everything one training run holds from its setup to its last epoch."""

    model: nn.Module
    opt: torch.optim.Optimizer
    weight: torch.Tensor
    val_loss_fn: nn.Module
    gen: torch.Generator
    batches: object  # augment.make_batches or distributed.ShardedEpochBatches
    augment: Augment
    scheduler: object | None
    step: TrainStep
    device: torch.device
    stateful: dict  # everything with a state_dict a checkpoint saves


@dataclass
class _Loop:
    """The early-stopping state carried from epoch to epoch (and through a checkpoint)."""

    history: list[dict[str, float]]
    best_loss: float = math.inf
    best_epoch: int = 0
    best_state: dict | None = None
    bad_epochs: int = 0
    stop: bool = False
    stopped_early: bool = False

    def as_dict(self) -> dict:
        return {
            "history": self.history,
            "best_loss": self.best_loss,
            "best_epoch": self.best_epoch,
            "best_state": self.best_state,
            "bad_epochs": self.bad_epochs,
            "stop": self.stop,
            "stopped_early": self.stopped_early,
        }

    def update(self, model: nn.Module, epoch: int, val_loss: float, p: TrainParams) -> None:
        """Keep the best epoch's weights; stop after ``p.patience`` epochs without a better
        validation loss."""
        if val_loss < self.best_loss:
            self.best_loss, self.best_epoch, self.bad_epochs = val_loss, epoch, 0
            self.best_state = copy.deepcopy(model.state_dict())
        else:
            self.bad_epochs += 1
        self.stop = self.bad_epochs >= p.patience
        self.stopped_early = self.stop and epoch < p.max_epochs


def _setup(
    train: Samples,
    p: TrainParams,
    device: torch.device,
    progress: bool,
    replica: distributed.Replica | None,
) -> _Run:
    """The model, optimiser, loss, batches, augmentation, schedule and step of a run (in this
    order: each draws from the seeded generators)."""
    setup_torch(distributed.thread_share(p.threads), p.seed)
    precision = resolve_precision(p.precision, device)
    model = build(p.model, in_channels=train.features.shape[2], num_classes=NUM_CLASSES).to(device)
    # per-point layers on each sample's distinct returns (core.learning.model: the same function and
    # gradients, 0.29 of the rows on paper); ignored by the full variant
    model.distinct_points = True
    opt = torch.optim.Adam(model.parameters(), lr=p.lr, fused=True)
    weight = torch.tensor(class_weights(train.labels, p.class_weights), dtype=torch.float32)
    loss_fn = nn.CrossEntropyLoss(weight=weight.to(device))
    val_loss_fn = nn.CrossEntropyLoss(weight=weight)  # logits come back on the CPU
    gen = torch.Generator().manual_seed(p.seed)
    # train.sampling / aug_* / lr_schedule (pipeline.core.learning.augment; defaults: as before)
    # the inputs stream from the window shards (core.dataset.shards) batch by batch; labels in
    # memory
    x = train.features
    tensors = (
        x if not isinstance(x, np.ndarray) else torch.from_numpy(x),
        torch.from_numpy(train.labels),
    )
    if replica is None:
        batches = make_batches(p, *tensors, train.labels, gen, device)
    else:  # this rank's share of every global batch; DDP all-reduces the gradients
        batches = distributed.ShardedEpochBatches(*tensors, p.batch_size, gen, device, replica)
    augment = Augment(p, train.names, train.scale or [1.0] * len(train.names), p.seed)
    scheduler = make_scheduler(p, opt, len(batches) * p.max_epochs)
    # forward + loss compiled (fallback: eager), backward, fused Adam
    # (pipeline.core.learning.train_step);
    # a run too short to earn the compile time back stays eager
    use_compile = p.compile and len(batches) * p.max_epochs >= COMPILE_MIN_STEPS
    if use_compile and replica is not None:
        # a compiler failure on one rank only would leave the others waiting in an all-reduce
        use_compile = False
        if progress:
            print("train: several processes: the step runs eagerly (no torch.compile)")
    if p.compile and len(batches) * p.max_epochs < COMPILE_MIN_STEPS and progress:
        print(
            f"train: {len(batches) * p.max_epochs} steps at most < {COMPILE_MIN_STEPS}: "
            f"not worth a torch.compile, running eagerly"
        )
    net = model if replica is None else distributed.DataParallelNet(model, replica)
    step = TrainStep(net, opt, loss_fn, precision, batches.bs, compile=use_compile)
    stateful = {"model": model, "optimizer": opt}  # everything else with a state_dict too
    if scheduler is not None:
        stateful["scheduler"] = scheduler
    if augment.active:
        stateful["augment"] = augment  # its generator: a resumed run draws what it would have
    return _Run(
        model=model,
        opt=opt,
        weight=weight,
        val_loss_fn=val_loss_fn,
        gen=gen,
        batches=batches,
        augment=augment,
        scheduler=scheduler,
        step=step,
        device=device,
        stateful=stateful,
    )


def _resume(
    run: _Run,
    checkpoint: Checkpoint | None,
    replica: distributed.Replica | None,
    on_epoch: Callable[[dict[str, float]], None] | None,
    progress: bool,
) -> _Loop:
    """The loop state a matching checkpoint restores (its epochs replayed to ``on_epoch``), or
    a fresh one."""
    state = resume(checkpoint, replica, run.stateful, run.gen)
    if state is None:
        if checkpoint is not None and progress:
            print(f"train: {checkpoint.note}")
        return _Loop(history=[])
    loop = _Loop(**{k: state[k] for k in _Loop(history=[]).as_dict()})
    if progress:
        print(f"train: {checkpoint.note}")
    for row in loop.history:
        if on_epoch:
            on_epoch(row)
    return loop


def _train_epoch(run: _Run, epoch: int, p: TrainParams, progress: bool):
    """One pass over the training batches; returns the summed loss (float64 tensor, weighted
    by batch size) and the samples seen."""
    from pipeline.core.base.progress import progress as progress_bar

    run.model.train()
    total = torch.zeros((), dtype=torch.float64)
    seen = 0
    bar = progress_bar(
        run.batches.epoch(),
        total=len(run.batches),
        desc=f"epoch {epoch}/{p.max_epochs}",
        unit="batch",
        enabled=progress,
        leave=False,
    )
    for i, (x, y) in enumerate(bar):
        x, y = run.augment(x, y)
        loss = run.step(x, y)
        if run.scheduler is not None:
            run.scheduler.step()
        total += loss.double() * x.shape[0]
        seen += x.shape[0]
        if progress and i % 20 == 0:
            bar.set_postfix(loss=f"{float(total) / seen:.4f}")
    return total, seen


def _validate(
    run: _Run,
    val: Samples,
    p: TrainParams,
    replica: distributed.Replica | None,
    total: torch.Tensor,
    seen: int,
    t0: float,
):
    """The epoch's train loss over all ranks, its training time and the validation metrics."""
    if replica is None:
        total = float(total)
        train_s = time.perf_counter() - t0
        # in training-sized batches: runtime.keep_freed_memory keeps the heap the step
        # grew, and larger validation batches would grow it further (measured +0.7 GB
        # on paper at 128), never handed back
        v = evaluate_split(run.model, val, run.val_loss_fn, run.device, p.precision, p.batch_size)
    else:  # global train loss; BatchNorm statistics averaged; validation in shards
        total, seen = distributed.all_sum([float(total), seen], replica)
        train_s = time.perf_counter() - t0
        distributed.sync_buffers(run.model, replica)
        v = distributed.evaluate_sharded(
            run.model,
            val.features,
            val.labels,
            run.weight,
            replica,
            p.precision,
            predict_logits,
            NUM_CLASSES,
            run.batches.bs,  # this rank's training batch (see evaluate_split above)
        )
    return total / max(seen, 1), train_s, v


def _report_epoch(row: dict[str, float], step: TrainStep) -> None:
    from pipeline.core.base.progress import write as progress_write

    epoch = row["epoch"]
    progress_write(
        f"epoch {epoch}: loss {row['train_loss']:.4f} val_loss {row['val_loss']:.4f} "
        f"val_acc {row['val_accuracy']:.4f} val_macro_f1 {row['val_macro_f1']:.4f} "
        f"({row['epoch_s']:.1f} s"
        + (f", compile {step.compile_s:.1f} s" if epoch == 1 and step.compiled else "")
        + ")"
    )


def fit(
    train: Samples,
    val: Samples,
    p: TrainParams,
    on_epoch: Callable[[dict[str, float]], None] | None = None,
    device: torch.device | None = None,
    progress: bool = True,
    checkpoint: Checkpoint | None = None,
    replica: distributed.Replica | None = None,
) -> TrainResult:
    """Pure core: train p.model on `train`, early-stop on `val` loss; no file I/O but the
    checkpoint's (core.learning.checkpoint: resumed from when it matches, written every epoch).

    `replica`: this rank of a distributed run (core.learning.distributed), None for one process;
    `on_epoch` is called for every epoch, restored ones included."""
    device = device or (replica.device if replica else select_device())
    progress = progress and (replica is None or replica.is_main)
    run = _setup(train, p, device, progress, replica)
    loop = _resume(run, checkpoint, replica, on_epoch, progress)
    for epoch in range(len(loop.history) + 1, p.max_epochs + 1):
        if loop.stop:
            break
        t0 = time.perf_counter()
        total, seen = _train_epoch(run, epoch, p, progress)
        train_loss, train_s, v = _validate(run, val, p, replica, total, seen, t0)
        row = {
            "epoch": epoch,
            "train_loss": train_loss,
            "val_loss": v["loss"],
            "val_accuracy": v["accuracy"],
            "val_macro_f1": v["macro_f1"],
            "epoch_s": time.perf_counter() - t0,
            "train_s": train_s,
            "compile_s": run.step.compile_s if epoch == 1 else 0.0,  # included in epoch_s
            "compiled": float(run.step.compiled),
        }
        loop.history.append(row)
        if progress:
            _report_epoch(row, run.step)
        if on_epoch:
            on_epoch(row)
        loop.update(run.model, epoch, v["loss"], p)
        save_epoch(checkpoint, replica, epoch, run.stateful, run.gen, loop.as_dict())
    model = run.model
    if loop.best_state is not None:
        model.load_state_dict(loop.best_state)
    model.eval()
    return TrainResult(model.cpu(), loop.history, loop.best_epoch, loop.stopped_early)
