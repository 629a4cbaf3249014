"""Training options beyond the paper: class-balanced sampling, augmentation, a
learning-rate schedule. Every default reproduces the training before them exactly (the same
generator calls, the same batches, the same weights).

- Sampling (`train.sampling`): ``none`` keeps the epoch's permutation (every sample once).
  ``inverse`` / ``inverse_sqrt``: each epoch draws N samples with replacement
  (``torch.multinomial`` on the batch generator), P(sample) proportional to the mean over its
  returns of the class weights (training.class_weights with that mode): samples holding rare
  classes come more often. This is sampling; `train.class_weights` is the loss weighting.
  Both can be combined (then the rare classes count twice: usually too much).
- Augmentation (own generator, seeded by `train.seed`; applied to each training batch):
  * rotation about the radar's z axis by an angle uniform in +-`aug_rotate_deg`: x and y turn
    (in metres, then rescaled), everything else is kept. Why that is sound: the radar frame is
    FLU (DATA_FORMATS.md) and z is the vertical only while host and mount are level (the
    simulated host hovers level; a tilted host makes the radar's z axis a tilted one, so the
    rotation is then about that axis, not the true vertical: keep the angle small). Doppler is
    the radial velocity, a scalar along the line of sight: rotating the whole scene about an
    axis through the radar keeps every range and every radial velocity, *provided the
    velocities rotate too*. Targets' velocities are unseen, so that holds for them; the host's
    own velocity is what a rotated static scene would need rotated as well, so for a moving
    host the raw `doppler` of static returns stays consistent only because the rotated
    scene is the one the host would see flying in the rotated direction (a multirotor can).
    `ego_doppler`, `range`, `power`, `time_in_window` are rotation invariant; `height` is
    invariant while z is vertical. The radar sees only its field of view (about +-60 deg in
    azimuth in the simulator): a large angle moves returns where the radar never sees any, so
    the useful range is small (we measure 15 deg).
  * jitter: Gaussian noise of `aug_jitter_m` metres on x, y, z (`range` recomputed from them
    when it is an input).
  * return dropout: each return is replaced, with probability `aug_dropout`, by a copy of a
    kept return of the same sample (features and label together, as Algorithm 1 cycles
    returns to fill a sample), so samples keep `window.points` returns and labels stay
    aligned with their returns.
- Learning-rate schedule (`train.lr_schedule`, per step over max_epochs x steps/epoch):
  ``constant``; ``cosine`` (lr x 0.5 (1 + cos(pi t / T))); ``onecycle`` (torch OneCycleLR,
  peak `train.lr`, 30 % warm-up, cosine annealing).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from pipeline.core.learning.train_step import EpochBatches

AUG_SEED_TAG = 0xA06


class BalancedEpochBatches(EpochBatches):
    """EpochBatches whose epoch order is a weighted draw with replacement."""

    def __init__(self, *args, sample_weight: np.ndarray, **kwargs):
        super().__init__(*args, **kwargs)
        self.w = torch.as_tensor(sample_weight, dtype=torch.float64)

    def order(self) -> torch.Tensor:
        return torch.multinomial(self.w, self.n, replacement=True, generator=self.gen)


def sample_weights(labels: np.ndarray, class_w: np.ndarray) -> np.ndarray:
    """(N,) mean class weight of each sample's returns."""
    return np.asarray(class_w, np.float64)[labels].mean(axis=1)


def make_batches(p, x: torch.Tensor, y: torch.Tensor, labels: np.ndarray, gen, device):
    """The epoch batches `train.sampling` asks for."""
    if p.sampling == "none":
        return EpochBatches(x, y, p.batch_size, gen, device)
    from pipeline.core.learning.train import class_weights

    w = sample_weights(labels, class_weights(labels, p.sampling))
    return BalancedEpochBatches(x, y, p.batch_size, gen, device, sample_weight=w)


class Augment:
    """Batch augmentation for scaled inputs (features in `features` order, scales `scale`)."""

    def __init__(self, p, features, scale, seed: int):
        self.rot = math.radians(p.aug_rotate_deg)
        self.jit = float(p.aug_jitter_m)
        self.drop = float(p.aug_dropout)
        f = list(features)
        self.ix = {k: f.index(k) for k in ("x", "y", "z", "range") if k in f}
        self.scale = torch.as_tensor(np.asarray(scale, np.float32))
        self.gen = torch.Generator().manual_seed(int(seed) * 65536 + AUG_SEED_TAG)

    def state_dict(self) -> dict:
        return {"generator": self.gen.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self.gen.set_state(state["generator"])

    @property
    def active(self) -> bool:
        return self.rot > 0 or self.jit > 0 or self.drop > 0

    def __call__(self, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if not self.active:
            return x, y
        dev = x.device
        x, y = x.detach().cpu().clone(), y.detach().cpu().clone()
        b, n, _ = x.shape
        g, ix, s = self.gen, self.ix, self.scale
        xyz = [k for k in ("x", "y", "z") if k in ix]
        raw = {k: x[:, :, ix[k]] * s[ix[k]] for k in xyz}
        if self.rot > 0 and "x" in raw and "y" in raw:
            a = (torch.rand(b, 1, generator=g) * 2 - 1) * self.rot
            c, si = torch.cos(a), torch.sin(a)
            raw["x"], raw["y"] = c * raw["x"] - si * raw["y"], si * raw["x"] + c * raw["y"]
        if self.jit > 0:
            for k in xyz:
                raw[k] = raw[k] + self.jit * torch.randn(b, n, generator=g)
        for k in xyz:
            x[:, :, ix[k]] = raw[k] / s[ix[k]]
        if self.jit > 0 and "range" in ix and len(raw) == 3:
            r = torch.sqrt(raw["x"] ** 2 + raw["y"] ** 2 + raw["z"] ** 2)
            x[:, :, ix["range"]] = r / s[ix["range"]]
        if self.drop > 0:
            x, y = dropout(x, y, self.drop, g)
        return x.to(dev), y.to(dev)


def dropout(x: torch.Tensor, y: torch.Tensor, rate: float, g: torch.Generator):
    """Replace each return with probability `rate` by a kept return of its sample."""
    b, n = y.shape
    drop = torch.rand(b, n, generator=g) < rate
    drop[:, 0] &= drop.all(dim=1).logical_not()  # at least one return is kept
    # kept returns first (random order within), then the dropped ones
    key = drop.float() + torch.rand(b, n, generator=g) * 0.5
    order = key.argsort(dim=1)
    kept = (~drop).sum(dim=1, keepdim=True)
    pick = (torch.rand(b, n, generator=g) * kept).long().clamp_max(n - 1)
    src = torch.gather(order, 1, pick)  # a kept return for every slot
    idx = torch.where(drop, src, torch.arange(n).expand(b, n))
    x = torch.gather(x, 1, idx[:, :, None].expand_as(x))
    y = torch.gather(y, 1, idx)
    return x, y


def make_scheduler(p, opt: torch.optim.Optimizer, total_steps: int):
    """The `train.lr_schedule` scheduler (stepped once per optimiser step), None if constant."""
    total_steps = max(int(total_steps), 1)
    if p.lr_schedule == "constant":
        return None
    if p.lr_schedule == "cosine":
        return torch.optim.lr_scheduler.LambdaLR(
            opt, lambda t: 0.5 * (1.0 + math.cos(math.pi * min(t, total_steps) / total_steps))
        )
    return torch.optim.lr_scheduler.OneCycleLR(
        opt, max_lr=p.lr, total_steps=total_steps + 1, pct_start=0.3
    )
