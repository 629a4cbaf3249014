"""Training PointNet on packed samples: the train stage's core (no file I/O).

Adam (lr `train.lr`), batches of `train.batch_size` samples, up to `train.max_epochs` epochs,
early stopping when the validation loss has not improved for `train.patience` epochs; the
best epoch's weights are kept. bf16 autocast on CPU (AMX) or fp32 (`train.precision`);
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

from pipeline.core.metrics import class_metrics, confusion_matrix
from pipeline.core.model import ORTHO_WEIGHT, build, orthogonality_loss
from pipeline.core.params import TrainParams
from pipeline.core.runtime import autocast, select_device, setup_torch
from pipeline.core.samples import Samples
from pipeline.core.schema import NUM_CLASSES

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
    """Logits (N, P, C) float32 on the CPU, in eval mode, batched."""
    model.eval()
    out = []
    for i in range(0, features.shape[0], batch_size):
        x = torch.from_numpy(features[i : i + batch_size]).to(device)
        with autocast(device, precision):
            out.append(model(x).float().cpu())
    return torch.cat(out)


def evaluate_split(
    model: nn.Module, s: Samples, loss_fn: nn.Module, device: torch.device, precision: str
) -> dict[str, float]:
    logits = predict_logits(model, s.features, device, precision)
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


def fit(
    train: Samples,
    val: Samples,
    p: TrainParams,
    on_epoch: Callable[[dict[str, float]], None] | None = None,
    device: torch.device | None = None,
    progress: bool = True,
) -> TrainResult:
    """Pure core: train p.model on `train`, early-stop on `val` loss; no file I/O."""
    from tqdm import tqdm

    device = device or select_device()
    setup_torch(p.threads, p.seed)
    model = build(p.model, in_channels=train.features.shape[2], num_classes=NUM_CLASSES).to(device)
    forward = model.forward_with_transform
    if p.compile:
        forward = torch.compile(forward)
    opt = torch.optim.Adam(model.parameters(), lr=p.lr, fused=True)
    weight = torch.tensor(class_weights(train.labels, p.class_weights), dtype=torch.float32)
    loss_fn = nn.CrossEntropyLoss(weight=weight.to(device))
    val_loss_fn = nn.CrossEntropyLoss(weight=weight)  # logits come back on the CPU

    x_all = torch.from_numpy(train.features)
    y_all = torch.from_numpy(train.labels)
    n = x_all.shape[0]
    gen = torch.Generator().manual_seed(p.seed)
    history: list[dict[str, float]] = []
    best_loss, best_epoch, best_state, bad_epochs = math.inf, 0, None, 0
    stopped_early = False
    for epoch in range(1, p.max_epochs + 1):
        model.train()
        t0 = time.perf_counter()
        order = torch.randperm(n, generator=gen)
        n_batches = math.ceil(n / p.batch_size)
        total, seen = 0.0, 0
        bar = tqdm(
            range(n_batches),
            desc=f"epoch {epoch}/{p.max_epochs}",
            unit="batch",
            disable=not progress,
            leave=False,
        )
        for b in bar:
            idx = order[b * p.batch_size : (b + 1) * p.batch_size]
            if idx.numel() < 2 and n > 1:  # BatchNorm over the TNet's per-sample FC needs 2
                continue
            x, y = x_all[idx].to(device), y_all[idx].to(device)
            opt.zero_grad(set_to_none=True)
            with autocast(device, p.precision):
                logits, t_feat = forward(x)
            loss = loss_fn(logits.float().reshape(-1, NUM_CLASSES), y.reshape(-1))
            loss = loss + ORTHO_WEIGHT * orthogonality_loss(t_feat)
            loss.backward()
            opt.step()
            total += float(loss.detach()) * idx.numel()
            seen += idx.numel()
            bar.set_postfix(loss=f"{total / seen:.4f}")
        train_s = time.perf_counter() - t0
        v = evaluate_split(model, val, val_loss_fn, device, p.precision)
        row = {
            "epoch": epoch,
            "train_loss": total / max(seen, 1),
            "val_loss": v["loss"],
            "val_accuracy": v["accuracy"],
            "val_macro_f1": v["macro_f1"],
            "epoch_s": time.perf_counter() - t0,
            "train_s": train_s,
        }
        history.append(row)
        if progress:
            tqdm.write(
                f"epoch {epoch}: loss {row['train_loss']:.4f} val_loss {v['loss']:.4f} "
                f"val_acc {v['accuracy']:.4f} val_macro_f1 {v['macro_f1']:.4f} "
                f"({row['epoch_s']:.1f} s)"
            )
        if on_epoch:
            on_epoch(row)
        if v["loss"] < best_loss:
            best_loss, best_epoch, bad_epochs = v["loss"], epoch, 0
            best_state = copy.deepcopy(model.state_dict())
        else:
            bad_epochs += 1
            if bad_epochs >= p.patience:
                stopped_early = epoch < p.max_epochs
                break
    if best_state is not None:
        model.load_state_dict(best_state)
    model.eval()
    return TrainResult(model.cpu(), history, best_epoch, stopped_early)
