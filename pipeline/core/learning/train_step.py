"""The training step of the PointNet stage, without per-step Python overhead.

- ``EpochBatches``: the whole epoch's permutation drawn once (one ``torch.randperm``, the
  same generator calls as before, so the same batches), every batch gathered with
  ``index_select(out=)`` into two buffers allocated once (pinned when the device is CUDA):
  no per-step allocation, no per-step numpy -> torch conversion.
- ``TrainStep``: forward + loss (cross-entropy + the feature-transform regulariser) under
  ``torch.compile`` (inductor fuses Linear bias + BatchNorm + ReLU and the max-pool into the
  matmuls' neighbours, forward and backward), backward, fused Adam. The compile time is
  measured (``compile_s``) and reported; any compiler failure (at compile or at the first
  backward) falls back to eager for the rest of the run, with the reason in ``error``.
  A batch of another size (the epoch's last, partial batch) runs eagerly instead of
  triggering a second compilation: the same function, no dynamic-shape graph.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator

import torch
from torch import nn

from pipeline.core.learning.model import ORTHO_WEIGHT, orthogonality_loss
from pipeline.core.learning.runtime import autocast


class EpochBatches:
    """Batches of (features, labels) for one epoch after another, from CPU tensors."""

    def __init__(
        self,
        x: torch.Tensor,
        y: torch.Tensor,
        batch_size: int,
        generator: torch.Generator,
        device: torch.device,
        min_batch: int = 2,
    ):
        self.x, self.y, self.bs, self.gen, self.device = x, y, batch_size, generator, device
        self.n = x.shape[0]
        self.min_batch = min_batch if self.n > 1 else 1
        pin = device.type == "cuda"
        # x: a CPU tensor, or a streaming source (core.dataset.shards.ShardedInputs) whose `take`
        # gathers a batch from the shards: the same batches either way
        xdtype = x.dtype if isinstance(x, torch.Tensor) else torch.float32
        self._xb = torch.empty((batch_size, *x.shape[1:]), dtype=xdtype, pin_memory=pin)
        self._yb = torch.empty((batch_size, *y.shape[1:]), dtype=y.dtype, pin_memory=pin)

    def __len__(self) -> int:
        return -(-self.n // self.bs)

    def order(self) -> torch.Tensor:
        """The epoch's sample order (pipeline.core.learning.augment overrides it for sampling)."""
        return torch.randperm(self.n, generator=self.gen)

    def epoch(self) -> Iterator[tuple[torch.Tensor, torch.Tensor]]:
        """One epoch: a fresh permutation; batches smaller than ``min_batch`` are skipped
        (BatchNorm over the TNet's per-sample FC needs 2 samples), as before."""
        order = self.order()
        for b0 in range(0, self.n, self.bs):
            idx = order[b0 : b0 + self.bs]
            k = idx.numel()
            if k < self.min_batch:
                continue
            yield self.batch(idx, k)

    def batch(self, idx: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Samples ``idx`` (``k`` of them) gathered into the buffers, on the device."""
        xb, yb = self._xb[:k], self._yb[:k]
        self.gather(idx, xb, yb)
        if self.device.type != "cpu":
            return xb.to(self.device, non_blocking=True), yb.to(self.device, non_blocking=True)
        return xb, yb

    def gather(self, idx: torch.Tensor, xb: torch.Tensor, yb: torch.Tensor) -> None:
        """Samples ``idx`` into the batch buffers."""
        if isinstance(self.x, torch.Tensor):
            torch.index_select(self.x, 0, idx, out=xb)
        else:
            xb.copy_(torch.from_numpy(self.x.take(idx.numpy())))
        torch.index_select(self.y, 0, idx, out=yb)


def _loss(model: nn.Module, loss_fn: nn.Module, x: torch.Tensor, y: torch.Tensor, prec: str):
    with autocast(x.device, prec):
        logits, t_feat = model.forward_with_transform(x)
    c = logits.shape[-1]
    loss = loss_fn(logits.float().reshape(-1, c), y.reshape(-1))
    return loss + ORTHO_WEIGHT * orthogonality_loss(t_feat)


class TrainStep:
    """``step(x, y) -> loss`` (a detached scalar tensor): zero grads, forward, loss, backward,
    optimiser step; compiled for batches of ``batch_size`` when ``compile`` is on."""

    def __init__(
        self,
        model: nn.Module,
        opt: torch.optim.Optimizer,
        loss_fn: nn.Module,
        precision: str,
        batch_size: int,
        compile: bool = True,
    ):
        self.model, self.opt, self.loss_fn, self.precision = model, opt, loss_fn, precision
        self.batch_size = batch_size
        self.compile = compile
        self.error: str | None = None
        self.compile_s = 0.0
        self._compiled = None
        self._warm = False
        if compile:
            self._compiled = torch.compile(_loss)

    @property
    def compiled(self) -> bool:
        """Whether full batches run the compiled graph (False: eager, off or fallen back)."""
        return self._compiled is not None and self.error is None

    def _eager(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        self.opt.zero_grad(set_to_none=True)
        loss = _loss(self.model, self.loss_fn, x, y, self.precision)
        loss.backward()
        self.opt.step()
        return loss.detach()

    def __call__(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        if not self.compiled or x.shape[0] != self.batch_size:
            return self._eager(x, y)
        if self._warm:
            self.opt.zero_grad(set_to_none=True)
            loss = self._compiled(self.model, self.loss_fn, x, y, self.precision)
            loss.backward()
            self.opt.step()
            return loss.detach()
        # First compiled step: time it (compile of forward and backward graphs) and fall
        # back to eager, with the parameters untouched, if anything in the compiler fails.
        t0 = time.perf_counter()
        try:
            self.opt.zero_grad(set_to_none=True)
            loss = self._compiled(self.model, self.loss_fn, x, y, self.precision)
            loss.backward()
        except Exception as exc:  # noqa: BLE001 - any compiler failure: run eagerly
            self.error = f"{type(exc).__name__}: {str(exc).strip().splitlines()[0][:200]}"
            print(f"torch.compile failed ({self.error}); training eagerly", file=sys.stderr)
            return self._eager(x, y)
        self.opt.step()
        self.compile_s = time.perf_counter() - t0
        self._warm = True
        return loss.detach()


__all__ = ["EpochBatches", "TrainStep"]
