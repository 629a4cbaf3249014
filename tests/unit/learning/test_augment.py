"""Training options: augmentation keeps labels aligned and is seeded, class-balanced
sampling, learning-rate schedules, fit with every option deterministic; defaults unchanged."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pipeline.core.base.params import TrainParams
from pipeline.core.base.schema import FEATURES
from pipeline.core.dataset.samples import Samples
from pipeline.core.learning.augment import (
    Augment,
    BalancedEpochBatches,
    dropout,
    make_batches,
    make_scheduler,
    sample_weights,
)
from pipeline.core.learning.train_step import EpochBatches

SCALE = (20.0, 30.0, 10.0, 40.0, 5.0)
NAMES = FEATURES + ("range",)
SCALE6 = SCALE + (50.0,)


def batch(b=4, n=64, seed=0):
    g = np.random.default_rng(seed)
    raw = np.column_stack(
        [g.uniform(5, 60, b * n), g.uniform(-20, 20, b * n), g.uniform(-5, 5, b * n)]
    )
    power, dop = g.uniform(0, 40, b * n), g.normal(0, 3, b * n)
    rng_ = np.linalg.norm(raw, axis=1)
    x = np.column_stack([raw, power, dop, rng_]) / np.asarray(SCALE6)
    y = g.integers(0, 5, (b, n))
    return torch.from_numpy(x.reshape(b, n, 6).astype(np.float32)), torch.from_numpy(y)


def unscale(x):
    return x.numpy() * np.asarray(SCALE6, np.float32)


def test_rotation_turns_xy_about_z_and_keeps_everything_else():
    x, y = batch()
    aug = Augment(TrainParams(aug_rotate_deg=30.0), NAMES, SCALE6, seed=0)
    x2, y2 = aug(x, y)
    a, b = unscale(x), unscale(x2)
    assert torch.equal(y2, y)  # labels stay with their returns (same slots)
    np.testing.assert_allclose(b[..., 2:], a[..., 2:], rtol=1e-5)  # z, power, doppler, range
    np.testing.assert_allclose(
        np.hypot(b[..., 0], b[..., 1]), np.hypot(a[..., 0], a[..., 1]), rtol=1e-4
    )
    turn = np.degrees(np.arctan2(b[..., 1], b[..., 0]) - np.arctan2(a[..., 1], a[..., 0]))
    turn = (turn + 180) % 360 - 180
    assert np.allclose(turn, turn[:, :1], atol=1e-2)  # one angle per sample
    assert np.all(np.abs(turn) <= 30.0 + 1e-3) and np.ptp(turn[:, 0]) > 0


def test_jitter_moves_xyz_only_and_recomputes_range():
    x, y = batch()
    x2, y2 = Augment(TrainParams(aug_jitter_m=0.2), NAMES, SCALE6, seed=0)(x, y)
    a, b = unscale(x), unscale(x2)
    d = b[..., :3] - a[..., :3]
    assert 0.1 < d.std() < 0.3
    np.testing.assert_allclose(b[..., 3:5], a[..., 3:5], rtol=1e-6)
    np.testing.assert_allclose(b[..., 5], np.linalg.norm(b[..., :3], axis=-1), rtol=1e-4)
    assert torch.equal(y2, y)


def test_dropout_replaces_returns_by_kept_returns_of_the_same_sample_labels_aligned():
    x, y = batch(b=6, n=50)
    g = torch.Generator().manual_seed(3)
    x2, y2 = dropout(x, y, 0.3, g)
    assert x2.shape == x.shape and y2.shape == y.shape
    changed = 0
    for s in range(x.shape[0]):
        rows = {tuple(r) + (int(lab),) for r, lab in zip(x[s].tolist(), y[s].tolist())}
        out = [tuple(r) + (int(lab),) for r, lab in zip(x2[s].tolist(), y2[s].tolist())]
        assert all(o in rows for o in out)  # every (features, label) pair is a real return
        changed += sum(o != tuple(r) + (int(lab),) for o, r, lab in zip(out, x[s].tolist(), y[s]))
    assert 0.15 * x.shape[0] * 50 < changed < 0.45 * x.shape[0] * 50


def test_augmentation_is_deterministic_under_the_seed():
    p = TrainParams(aug_rotate_deg=15.0, aug_jitter_m=0.1, aug_dropout=0.1)
    x, y = batch()
    a1, a2, a3 = (Augment(p, NAMES, SCALE6, seed=s) for s in (0, 0, 1))
    r1 = [a1(x, y) for _ in range(3)]
    r2 = [a2(x, y) for _ in range(3)]
    for (u, v), (w, z) in zip(r1, r2):
        assert torch.equal(u, w) and torch.equal(v, z)
    assert not torch.equal(a3(x, y)[0], r1[0][0])
    assert not Augment(TrainParams(), NAMES, SCALE6, seed=0).active


def test_balanced_sampling_draws_rare_class_samples_more_often():
    labels = np.zeros((100, 8), np.int64)
    labels[:5, :4] = 3  # 5 samples hold the rare class
    w = sample_weights(labels, np.array([1.0, 1, 1, 20.0, 1]))
    assert w[0] > w[50]
    x = torch.zeros(100, 8, 5)
    p = TrainParams(sampling="inverse", batch_size=10)
    gen = torch.Generator().manual_seed(0)
    b = make_batches(p, x, torch.from_numpy(labels), labels, gen, torch.device("cpu"))
    assert isinstance(b, BalancedEpochBatches)
    order = torch.cat([b.order() for _ in range(20)]).numpy()
    assert np.isin(order, np.arange(5)).mean() > 0.2  # 5 % of the samples, drawn far more
    # the default stays the plain permutation (same generator calls as before)
    d = make_batches(TrainParams(), x, torch.from_numpy(labels), labels, gen, torch.device("cpu"))
    assert type(d) is EpochBatches
    g1, g2 = torch.Generator().manual_seed(5), torch.Generator().manual_seed(5)
    e1 = EpochBatches(x, torch.from_numpy(labels), 10, g1, torch.device("cpu"))
    assert torch.equal(e1.order(), torch.randperm(100, generator=g2))


@pytest.mark.parametrize("schedule", ["cosine", "onecycle"])
def test_lr_schedules(schedule):
    w = torch.nn.Parameter(torch.zeros(1))
    opt = torch.optim.Adam([w], lr=0.01)
    sched = make_scheduler(TrainParams(lr=0.01, lr_schedule=schedule), opt, 100)
    lrs = []
    for _ in range(100):
        opt.step()
        sched.step()
        lrs.append(opt.param_groups[0]["lr"])
    assert max(lrs) <= 0.01 + 1e-9 and lrs[-1] < 0.002
    if schedule == "onecycle":
        assert lrs[0] < lrs[30]  # warm-up
    assert make_scheduler(TrainParams(), opt, 100) is None


def _samples(n=24, p=32, seed=0, channels=5):
    g = np.random.default_rng(seed)
    y = g.integers(0, 5, (n, p))
    x = g.normal(0, 1, (n, p, channels)).astype(np.float32)
    x[..., 0] += y  # learnable
    return Samples(x, y)


def test_fit_with_every_option_is_deterministic():
    from pipeline.core.learning.train import fit

    p = TrainParams(
        model="no_tnet", max_epochs=2, batch_size=8, threads=1, compile=False, precision="fp32",
        sampling="inverse_sqrt", aug_rotate_deg=15.0, aug_jitter_m=0.05, aug_dropout=0.1,
        lr_schedule="onecycle",
    )  # fmt: skip
    runs = []
    for _ in range(2):
        tr, va = _samples(), _samples(seed=1)
        tr.names, tr.scale = FEATURES, SCALE
        runs.append(fit(tr, va, p, progress=False))
    a, b = (r.model.state_dict() for r in runs)
    assert all(torch.equal(a[k], b[k]) for k in a)
    keys = ("train_loss", "val_loss", "val_accuracy")
    assert [[h[k] for k in keys] for h in runs[0].history] == [
        [h[k] for k in keys] for h in runs[1].history
    ]
