"""The speed paths compute what the plain code computes.

Tolerances: fp32 paths that only reorder float operations (BN folding, compiled kernels,
bias after the max) agree to 1e-4 relative to the logit scale; exact paths (amax vs max,
the labelled CDR bytes, the batches) are compared for equality.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from builders.recordings import FIELDS
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory

from pipeline.core.inputs.radar_mcap import POINTCLOUD2_MSGDEF
from pipeline.core.learning import runtime
from pipeline.core.learning import train_step as TS
from pipeline.core.learning.deploy import InferencePointNet, random_windows
from pipeline.core.learning.model import Arch, PointNetSeg, build, distinct_points
from pipeline.core.outputs.cloud_cdr import LabelledCloudEncoder

FP32_TOL = 1e-4

TINY = Arch(
    input_tnet=True,
    feature_tnet=True,
    local=(16, 32, 32),
    wide=(32, 64),
    tnet_mlp=(16, 32, 64),
    tnet_fc=(32, 32),
    head=32,
)


def _trained_like(model: torch.nn.Module, seed: int = 0) -> torch.nn.Module:
    """Non-trivial BN statistics and TNet outputs, as after training."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.running_mean.normal_(0, 0.5, generator=g)
                m.running_var.uniform_(0.5, 2.0, generator=g)
                m.weight.uniform_(0.5, 1.5, generator=g)
                m.bias.normal_(0, 0.2, generator=g)
        for name, p in model.named_parameters():
            if name.endswith("out.weight") and "tnet" in name:
                p.normal_(0, 0.01, generator=g)
    return model.eval()


def _model_and_windows(variant: str, samples: int, points: int, seed: int):
    """A trained-like `variant` built after torch.manual_seed(seed), and random windows
    (seed + 1) for it."""
    torch.manual_seed(seed)
    model = _trained_like(build(variant))
    return model, torch.from_numpy(random_windows(samples, points, seed=seed + 1))


# ----------------------------------------------------------------------------- model


@pytest.mark.parametrize("variant", ["pointnet", "one_tnet"])
def test_pooling_without_grad_equals_pooling_with_grad(variant):
    """amax (no grad) and max (grad) give the same global feature: identical logits."""
    model, x = _model_and_windows(variant, 2, 32, seed=0)
    with torch.no_grad():
        fast = model(x)
    slow = model(x).detach()  # grad enabled: the max(dim=1) path
    assert torch.equal(fast, slow)


def test_global_half_of_first_head_layer_runs_once_per_sample():
    model = build("one_tnet")
    rows = {}

    def hook(name):
        def fn(module, inputs, output):
            rows[name] = tuple(inputs[0].shape)

        return fn

    model.head_global.register_forward_hook(hook("g"))
    model.head_local.register_forward_hook(hook("l"))
    model.train()
    model(torch.randn(3, 16, 5))
    assert rows["g"] == (3, 2048)  # B rows, not B*P
    assert rows["l"] == (3 * 16, 128)


@pytest.mark.parametrize("variant", ["pointnet", "one_tnet", "no_tnet"])
def test_deployment_forward_equals_module(variant):
    model, x = _model_and_windows(variant, 5, 48, seed=1)
    with torch.inference_mode():
        ref = model(x)
        for chunk in (None, 1, 2):
            got = InferencePointNet(model, torch.float32, chunk_samples=chunk)(x)
            scale = max(1.0, float(ref.abs().max()))
            assert float((got - ref).abs().max()) <= FP32_TOL * scale, chunk


def _packed_like(b: int, p: int, c: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Samples that repeat their returns to fill the slots, as Algorithm 1 packs them: each
    sample a few distinct rows (features and label together), one sample all distinct."""
    g = torch.Generator().manual_seed(seed)
    xs, ys = [], []
    for i in range(b):
        n = p if i == 0 else int(torch.randint(1, p // 2, (1,), generator=g))
        rows = torch.randn(n, c, generator=g)
        labels = torch.randint(0, 5, (n,), generator=g)
        take = torch.arange(p) % n
        xs.append(rows[take])
        ys.append(labels[take])
    return torch.stack(xs), torch.stack(ys)


ONE_TNET_TINY = dataclasses.replace(TINY, feature_tnet=False)
NO_TNET_TINY = dataclasses.replace(TINY, input_tnet=False, feature_tnet=False)


@pytest.mark.parametrize("arch", [ONE_TNET_TINY, NO_TNET_TINY], ids=["one_tnet", "no_tnet"])
def test_distinct_points_give_the_full_batch_loss_gradients_and_statistics(arch):
    """Training on each sample's distinct rows, BatchNorm weighted by their counts: the same
    loss, gradients, running statistics and logits as every slot (fp32 rounding apart), on
    the distinct rows only."""
    torch.manual_seed(0)
    full = PointNetSeg(arch, in_channels=6)
    fast = PointNetSeg(arch, in_channels=6)
    fast.load_state_dict(full.state_dict())
    fast.distinct_points = True
    x, y = _packed_like(6, 32, 6, seed=3)
    n_distinct = distinct_points(x).first.numel()
    assert n_distinct < x.shape[0] * x.shape[1]
    rows = []
    fast.local.linears[0].register_forward_hook(lambda m, i, o: rows.append(i[0].shape[0]))
    loss_fn = torch.nn.CrossEntropyLoss(weight=torch.tensor([0.5, 1.0, 2.0, 1.5, 0.8]))
    for step in range(2):  # twice: the running statistics' update on top of the first
        losses = []
        for model in (full, fast):
            model.train()
            model.zero_grad()
            loss = loss_fn(model(x).reshape(-1, 5), y.reshape(-1))
            loss.backward()
            losses.append(float(loss.detach()))
        assert abs(losses[0] - losses[1]) <= FP32_TOL * max(1.0, abs(losses[0])), step
        for (name, a), b in zip(full.named_parameters(), fast.parameters()):
            scale = max(1.0, float(a.grad.abs().max()))
            assert float((a.grad - b.grad).abs().max()) <= FP32_TOL * scale, (step, name)
    assert rows == [n_distinct, n_distinct]
    for (name, a), b in zip(full.named_buffers(), fast.buffers()):
        assert float((a.double() - b.double()).abs().max()) <= FP32_TOL, name
    full.eval(), fast.eval()
    with torch.no_grad():
        ref, got = full(x), fast(x)
    assert float((ref - got).abs().max()) <= FP32_TOL * max(1.0, float(ref.abs().max()))


def test_full_variant_runs_every_slot_with_distinct_points_on():
    """The feature TNet transforms every row by its sample's 128x128 matrix: no distinct path."""
    model = PointNetSeg(TINY)
    model.distinct_points = True
    rows = []
    model.local.linears[0].register_forward_hook(lambda m, i, o: rows.append(i[0].shape[0]))
    x, _ = _packed_like(3, 16, 5, seed=1)
    model.train()
    model(x)
    assert not model.runs_distinct_points and rows == [3 * 16]


def test_compiled_distinct_step_equals_eager_full_step():
    """The train stage's step (compiled, distinct rows, batches of other distinct counts
    in turn) against the plain eager step on every slot: same losses and weights."""
    torch.manual_seed(0)
    model_c, model_e = PointNetSeg(ONE_TNET_TINY), PointNetSeg(ONE_TNET_TINY)
    model_e.load_state_dict(model_c.state_dict())
    model_c.distinct_points = True
    loss_fn = torch.nn.CrossEntropyLoss()
    comp = TS.TrainStep(
        model_c, torch.optim.SGD(model_c.parameters(), lr=0.1), loss_fn, "fp32", 4, compile=True
    )
    eager = TS.TrainStep(
        model_e, torch.optim.SGD(model_e.parameters(), lr=0.1), loss_fn, "fp32", 4, compile=False
    )
    model_c.train(), model_e.train()
    for i in range(3):
        x, y = _packed_like(4, 16, 5, seed=10 + i)
        lc, le = comp(x, y), eager(x, y)
        assert abs(float(lc) - float(le)) <= FP32_TOL * max(1.0, abs(float(le))), i
    assert comp.compiled
    for (name, a), b in zip(model_c.named_parameters(), model_e.parameters()):
        assert float((a - b).abs().max()) <= FP32_TOL, name


# ----------------------------------------------------------------------------- precision


def test_precision_auto_follows_native_bf16(monkeypatch):
    monkeypatch.setenv("RADAR_NATIVE_BF16", "1")
    assert runtime.resolve_precision("auto") == "bf16"
    monkeypatch.setenv("RADAR_NATIVE_BF16", "0")
    assert runtime.resolve_precision("auto") == "fp32"
    assert runtime.resolve_precision("bf16") == "bf16"
    assert runtime.resolve_precision("fp32") == "fp32"
    with pytest.raises(ValueError, match="precision"):
        runtime.resolve_precision("fp16")


# ----------------------------------------------------------------------------- training


def _step_fixture(seed: int = 0):
    """SGD, not Adam: Adam divides by the gradient's own scale, so it turns the rounding
    noise of a gradient that is zero in exact arithmetic (a Linear bias before a training
    BatchNorm; the TNet body while its zero-initialised last layer is ~0) into ~lr-sized
    steps, and compiled vs eager weights would differ by ~lr whatever the kernels. SGD keeps
    a rounding difference a rounding difference."""
    torch.manual_seed(seed)
    model = PointNetSeg(TINY)
    opt = torch.optim.SGD(model.parameters(), lr=0.1)
    loss_fn = torch.nn.CrossEntropyLoss()
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(4, 16, 5, generator=g)
    y = torch.randint(0, 5, (4, 16), generator=g)
    return model, opt, loss_fn, x, y


def test_epoch_batches_are_the_old_indexing():
    x = torch.arange(11 * 2 * 5, dtype=torch.float32).reshape(11, 2, 5)
    y = torch.arange(11 * 2).reshape(11, 2)
    b = TS.EpochBatches(x, y, 4, torch.Generator().manual_seed(3), torch.device("cpu"))
    ref_gen = torch.Generator().manual_seed(3)
    for _ in range(2):  # two epochs: the generator advances the same way
        order = torch.randperm(11, generator=ref_gen)
        want = [order[i : i + 4] for i in range(0, 11, 4)]
        got = [(xb.clone(), yb.clone()) for xb, yb in b.epoch()]
        assert len(got) == len(want) == len(b)
        for (xb, yb), idx in zip(got, want):
            assert torch.equal(xb, x[idx]) and torch.equal(yb, y[idx])


def test_epoch_batches_skip_a_last_batch_of_one():
    x, y = torch.zeros(9, 2, 5), torch.zeros(9, 2, dtype=torch.long)
    b = TS.EpochBatches(x, y, 4, torch.Generator().manual_seed(0), torch.device("cpu"))
    assert [xb.shape[0] for xb, _ in b.epoch()] == [4, 4]


def test_compile_failure_falls_back_to_eager(monkeypatch, capsys):
    def broken(fn, **kw):
        def run(*a, **k):
            raise RuntimeError("inductor exploded")

        return run

    monkeypatch.setattr(TS.torch, "compile", broken)
    model, opt, loss_fn, x, y = _step_fixture()
    step = TS.TrainStep(model, opt, loss_fn, "fp32", batch_size=4, compile=True)
    ref_model, ref_opt, _, _, _ = _step_fixture()
    ref = TS.TrainStep(ref_model, ref_opt, loss_fn, "fp32", batch_size=4, compile=False)
    assert torch.equal(step(x, y), ref(x, y))
    assert not step.compiled and "inductor exploded" in step.error
    assert "training eagerly" in capsys.readouterr().err
    for a, b in zip(model.parameters(), ref_model.parameters()):
        assert torch.equal(a, b)


def test_compiled_step_equals_eager_step():
    """Three optimiser steps, compiled vs eager, fp32: same losses, weights and outputs
    within 1e-4 (inductor reorders float sums; nothing else differs). Partial batches run
    eagerly."""
    model_c, opt_c, loss_fn, x, y = _step_fixture()
    model_e, opt_e, _, _, _ = _step_fixture()
    comp = TS.TrainStep(model_c, opt_c, loss_fn, "fp32", batch_size=4, compile=True)
    eager = TS.TrainStep(model_e, opt_e, loss_fn, "fp32", batch_size=4, compile=False)
    model_c.train(), model_e.train()
    for i in range(3):
        lc, le = comp(x, y), eager(x, y)
        assert abs(float(lc) - float(le)) <= FP32_TOL * max(1.0, abs(float(le))), i
    assert comp.compiled and comp.compile_s > 0
    lc, le = comp(x[:3], y[:3]), eager(x[:3], y[:3])  # partial batch: eager, no recompile
    assert abs(float(lc) - float(le)) <= FP32_TOL * max(1.0, abs(float(le)))
    for (name, a), b in zip(model_c.named_parameters(), model_e.parameters()):
        assert float((a - b).abs().max()) <= FP32_TOL, name
    with torch.no_grad():
        for mode in ("train", "eval"):
            getattr(model_c, mode)(), getattr(model_e, mode)()
            oc, oe = model_c(x), model_e(x)
            assert float((oc - oe).abs().max()) <= FP32_TOL * max(1.0, float(oe.abs().max()))


# ----------------------------------------------------------------------------- predict I/O


@pytest.mark.parametrize("n,frame_id,step", [(5, "radar", 32), (0, "radar", 32), (3, "r", 26)])
def test_labelled_cloud_cdr_equals_mcap_ros2_encoding(n, frame_id, step):
    from pipeline.core.outputs import labelled_mcap

    enc = serialize_dynamic("sensor_msgs/msg/PointCloud2", POINTCLOUD2_MSGDEF)[
        "sensor_msgs/msg/PointCloud2"
    ]
    rng = np.random.default_rng(n)
    data = rng.integers(0, 255, n * step, dtype=np.uint8).tobytes()
    msg = {
        "header": {"stamp": {"sec": 1686744000, "nanosec": 12345}, "frame_id": frame_id},
        "height": 1,
        "width": n,
        "fields": FIELDS,
        "is_bigendian": False,
        "point_step": step,
        "row_step": step * n,
        "data": data,
        "is_dense": True,
    }
    raw = enc(msg)
    label = rng.integers(0, 5, n).astype(np.uint8)
    conf = rng.random(n).astype(np.float32)

    class _Schema:
        id, name, encoding = 1, "sensor_msgs/msg/PointCloud2", "ros2msg"
        data = POINTCLOUD2_MSGDEF.encode()

    decoded = DecoderFactory().decoder_for("cdr", _Schema())(raw)
    want = enc(labelled_mcap.labelled_cloud(decoded, label, conf))
    got = LabelledCloudEncoder(labelled_mcap.labelled_layout).encode(raw, label, conf)
    assert got == want


@pytest.mark.parametrize("variant", ["pointnet", "one_tnet"])
def test_model_io_on_distinct_points_equals_the_module_on_the_packed_sample(tmp_path, variant):
    """model_io runs each packed sample on its distinct points (Algorithm 1 repeats returns
    to fill 256): the probabilities of every point equal the plain module's on the whole
    packed sample (fp32, 1e-5), for repeated and all-distinct samples alike."""
    from builders.models import save_pointnet_dir

    from pipeline.core.learning.model_io import load_model, load_pointnet_module

    d = save_pointnet_dir(tmp_path / "m", variant, (1.0,) * 5, 32, tnet_head_std=0.01)
    m = load_model(d, precision="fp32")
    _, module = load_pointnet_module(d)
    rng = np.random.default_rng(0)
    distinct = random_windows(3, 32, seed=4)
    repeated = distinct.copy()  # 10 distinct returns, then repeats of them (Algorithm 1)
    repeated[:, 10:] = distinct[np.arange(3)[:, None], rng.integers(0, 10, (3, 22))]
    for x in (distinct, repeated):
        with torch.inference_mode():
            ref = torch.softmax(module(torch.from_numpy(x)), -1).numpy()
        got = m.predict_proba(x)
        assert np.abs(got - ref).max() <= 1e-5


@pytest.mark.parametrize("name", ["random_forest", "xgboost"])
def test_baseline_predicts_each_distinct_row_once_with_the_same_probabilities(tmp_path, name):
    """The point-wise baselines predict each distinct row of a packed batch once and gather
    the result back: the same probabilities, bit for bit, as the model on every slot."""
    from builders.windows import window_meta

    from pipeline.core.base.params import BaselinesParams
    from pipeline.core.learning.model_io import load_model, save_baseline
    from pipeline.core.learning.train_baselines import FITTERS, baseline_meta

    rng = np.random.default_rng(0)
    x = rng.normal(size=(600, 5)).astype(np.float32)
    y = (x[:, 0] > 0).astype(np.int64) + 2 * (x[:, 1] > 0.5)
    sub = getattr(BaselinesParams(), name).model_copy(update={"n_estimators": 5})
    fitted = FITTERS[name](x, y, sub)
    meta = baseline_meta(name, window_meta(points=32, scale=(1.0,) * 5), sub.model_dump(), {})
    save_baseline(name, fitted, meta, tmp_path / name)
    m = load_model(tmp_path / name)
    packed = random_windows(4, 32, seed=5)
    packed[:, 12:] = packed[np.arange(4)[:, None], rng.integers(0, 12, (4, 20))]  # repeats
    packed[3, 0] = -0.0 * packed[3, 0]  # a signed zero is a row of its own, same result
    got = m.predict_proba(packed)
    flat = packed.reshape(-1, 5)
    if name == "random_forest":
        ref = np.zeros((flat.shape[0], got.shape[-1]), np.float32)
        ref[:, fitted.classes_.astype(int)] = fitted.predict_proba(flat)
    else:
        ref = fitted.inplace_predict(flat).astype(np.float32).reshape(flat.shape[0], -1)
    assert got.shape == (4, 32, ref.shape[1])
    assert np.array_equal(got.reshape(-1, ref.shape[1]), ref)
