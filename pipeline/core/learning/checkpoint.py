"""Resumable training: the train stage's state after every epoch, in one file.

A checkpoint holds everything the next epoch depends on: the network's and the optimiser's
state (and those of any other object ``fit`` tracks, e.g. an LR schedule), the batch
generator's state, every rank's RNG states (torch, CUDA, numpy, Python), the epoch, the
history, and the early-stopping state (best loss, best epoch, the best epoch's weights,
epochs without improvement, whether it stopped). Resuming from it and running the remaining
epochs gives the same weights as an uninterrupted run (tested bit for bit, one process, fp32).

It is keyed (``run_key``): the train params, the windows' content hash (their manifest), the
world size, the torch version and the source of the modules that train. A checkpoint with
another key (other params, data or code) is ignored, with a line saying so, and overwritten.
It lives outside every DVC output (``paths.TRAIN_CHECKPOINT``, git-ignored like models/),
so DVC neither removes it when the stage starts nor caches it; the stage deletes it once the
model directory is written, so a finished run never leaves one behind and never resumes
from one.

Written by rank 0 only, atomically (a kill while writing leaves the previous checkpoint).
On resume rank 0 reads it and broadcasts it, so other nodes need no copy.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import random
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pipeline.core.base.files import atomic_file

VERSION = 1
# The modules whose code decides the weights an epoch produces.
CODE_MODULES = (
    "pipeline.core.learning.checkpoint",
    "pipeline.core.learning.distributed",
    "pipeline.core.base.metrics",
    "pipeline.core.learning.model",
    "pipeline.core.learning.runtime",
    "pipeline.core.dataset.samples",
    "pipeline.core.learning.train_step",
    "pipeline.core.learning.train",
)


def code_hash(modules: tuple[str, ...] = CODE_MODULES) -> str:
    h = hashlib.sha256()
    for name in modules:
        spec = importlib.util.find_spec(name)
        origin = spec.origin if spec else None
        h.update(name.encode() + b"\0")
        if origin:
            h.update(Path(origin).read_bytes())
    return h.hexdigest()


def run_key(params: Mapping[str, Any], inputs_sha256: str, world: int) -> str:
    """What a checkpoint must match to be resumed."""
    blob = json.dumps(
        {
            "version": VERSION,
            "params": dict(params),
            "inputs": inputs_sha256,
            "world": world,
            "torch": torch.__version__,
            "code": code_hash(),
        },
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(blob.encode()).hexdigest()


def rng_state() -> dict[str, Any]:
    """This process's RNG states, as tensors and plain values (loadable with weights_only)."""
    kind, keys, pos, has_gauss, cached = np.random.get_state()
    py_version, py_state, py_gauss = random.getstate()
    return {
        "torch": torch.get_rng_state(),
        "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else [],
        "numpy": [kind, torch.from_numpy(keys.astype(np.int64)), pos, has_gauss, cached],
        "python": [py_version, list(py_state), py_gauss],
    }


def set_rng_state(s: Mapping[str, Any]) -> None:
    torch.set_rng_state(s["torch"])
    if s["cuda"] and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(s["cuda"])
    kind, keys, pos, has_gauss, cached = s["numpy"]
    np.random.set_state((kind, keys.numpy().astype(np.uint32), pos, has_gauss, cached))
    py_version, py_state, py_gauss = s["python"]
    random.setstate((py_version, tuple(py_state), py_gauss))


class Checkpoint:
    """One run's checkpoint file: ``load`` (None unless present, readable and of this key),
    ``save`` (atomic), ``remove``. ``note`` says what ``load`` found."""

    def __init__(self, path: str | Path, key: str):
        self.path, self.key = Path(path), key
        self.note = "no checkpoint"

    def load(self) -> dict[str, Any] | None:
        if not self.path.is_file():
            self.note = "no checkpoint"
            return None
        try:
            state = torch.load(self.path, map_location="cpu", weights_only=True)
        except Exception as exc:  # noqa: BLE001 - unreadable: start afresh, say so
            self.note = f"{self.path}: unreadable checkpoint ignored ({type(exc).__name__})"
            return None
        if not isinstance(state, dict) or state.get("key") != self.key:
            self.note = (
                f"{self.path}: checkpoint of other params, data or code ignored "
                "(it is overwritten after the first epoch)"
            )
            return None
        self.note = f"{self.path}: resuming after epoch {state['epoch']}"
        return state

    def save(self, state: dict[str, Any]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_file(self.path) as tmp:
            torch.save({**state, "key": self.key, "version": VERSION}, tmp)

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def _all_rng(replica) -> list[dict[str, Any]]:
    if replica is None:
        return [rng_state()]
    import torch.distributed as dist

    out: list[Any] = [None] * replica.world
    dist.all_gather_object(out, rng_state())
    return out


def save_epoch(
    ckpt: Checkpoint | None,
    replica,
    epoch: int,
    stateful: Mapping[str, Any],
    generator: torch.Generator,
    loop: Mapping[str, Any],
) -> None:
    """After epoch ``epoch``: every rank's RNG states gathered, rank 0 writes."""
    if ckpt is None:
        return
    rngs = _all_rng(replica)
    if replica is not None and not replica.is_main:
        return
    ckpt.save(
        {
            "epoch": epoch,
            "state": {k: v.state_dict() for k, v in stateful.items()},
            "generator": generator.get_state(),
            "rng": rngs,
            "loop": dict(loop),
        }
    )


def resume(
    ckpt: Checkpoint | None, replica, stateful: Mapping[str, Any], generator: torch.Generator
) -> dict[str, Any] | None:
    """Restore the tracked objects, the generator and this rank's RNG states from the
    checkpoint; returns its loop state (history, early stopping) or None (start afresh)."""
    if ckpt is None:
        return None
    state = ckpt.load() if replica is None or replica.is_main else None
    if replica is not None:
        import torch.distributed as dist

        box = [state]
        dist.broadcast_object_list(box, src=0)
        state = box[0]
    if state is None:
        return None
    if set(state["state"]) != set(stateful):
        ckpt.note = f"{ckpt.path}: checkpoint tracks {sorted(state['state'])}, ignored"
        return None
    for k, obj in stateful.items():
        obj.load_state_dict(state["state"][k])
    generator.set_state(state["generator"])
    rank = 0 if replica is None else replica.rank
    set_rng_state(state["rng"][rank])
    return state["loop"]


__all__ = [
    "CODE_MODULES",
    "Checkpoint",
    "code_hash",
    "resume",
    "rng_state",
    "run_key",
    "save_epoch",
    "set_rng_state",
]
