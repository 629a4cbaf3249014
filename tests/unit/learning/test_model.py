import pytest
import torch

from pipeline.core.learning.model import (
    ORTHO_WEIGHT,
    PAPER_PARAMS,
    VARIANTS,
    build,
    count_params,
    orthogonality_loss,
)


@pytest.mark.parametrize("variant", VARIANTS)
def test_param_count_within_10_percent_of_paper(variant):
    n = count_params(build(variant))
    assert abs(n / PAPER_PARAMS[variant] - 1) < 0.10, (variant, n)


@pytest.mark.parametrize("variant", VARIANTS)
def test_one_training_step_shapes_and_grads(variant):
    torch.manual_seed(0)
    model = build(variant)
    opt = torch.optim.Adam(model.parameters(), lr=1e-3)
    x = torch.randn(4, 16, 5)
    y = torch.randint(0, 5, (4, 16))
    logits, t_feat = model.forward_with_transform(x)
    assert logits.shape == (4, 16, 5)
    assert (t_feat is not None) == (variant == "pointnet")
    if t_feat is not None:
        assert t_feat.shape == (4, 128, 128)
    loss = torch.nn.functional.cross_entropy(logits.reshape(-1, 5), y.reshape(-1))
    loss = loss + ORTHO_WEIGHT * orthogonality_loss(t_feat)
    before = {n: p.detach().clone() for n, p in model.named_parameters()}
    loss.backward()
    assert torch.isfinite(loss)
    assert all(p.grad is not None for p in model.parameters())
    opt.step()
    after = dict(model.named_parameters())
    # the backbone and head learn from the first step (TNet bodies wait: their last layer is 0)
    for name in (
        "local.linears.0.weight",
        "wide.linears.0.weight",
        "head_global.weight",
        "head_out.weight",
    ):
        assert not torch.equal(before[name], after[name]), name


def test_bf16_autocast_forward():
    model = build("one_tnet").eval()
    x = torch.randn(2, 8, 5)
    with torch.no_grad():
        ref = model(x)
        with torch.autocast("cpu", dtype=torch.bfloat16):
            low = model(x).float()
    assert low.shape == (2, 8, 5)
    assert torch.allclose(ref, low, atol=0.1, rtol=0.1)


@pytest.mark.parametrize("variant", VARIANTS)
def test_eval_fast_path_matches_plain_batchnorm(variant):
    # eval mode folds BN into the linears and max-pools before the last ReLU: same function
    torch.manual_seed(3)
    model = build(variant)
    with torch.no_grad():  # non-trivial running statistics and affine parameters
        for mod in model.modules():
            if isinstance(mod, torch.nn.BatchNorm1d):
                mod.running_mean.uniform_(-1, 1)
                mod.running_var.uniform_(0.5, 2)
                mod.weight.uniform_(-1.5, 1.5)
                mod.bias.uniform_(-0.5, 0.5)
    model.eval()
    x = torch.randn(3, 24, 5)
    with torch.no_grad():
        fast = model(x)
        ref = _reference_forward(model, x)
    assert torch.allclose(fast, ref, atol=1e-4), (fast - ref).abs().max()


def _reference_forward(model, x):
    """The textbook network: Linear -> BN(running stats) -> ReLU per layer, concat head."""
    import torch.nn.functional as F

    def bn(mod, z):
        return F.batch_norm(
            z, mod.running_mean, mod.running_var, mod.weight, mod.bias, False, 0.0, mod.eps
        )

    def mlp(m, z, relu_last=True):
        for i, (lin, norm) in enumerate(zip(m.linears, m.norms)):
            z = bn(norm, lin(z))
            if i < len(m.linears) - 1 or relu_last:
                z = torch.relu(z)
        return z

    def tnet(t, z):
        b, p, c = z.shape
        f = mlp(t.mlp, z.reshape(b * p, c)).reshape(b, p, -1).amax(1)
        return (t.out(mlp(t.fc, f)) + torch.eye(t.k).flatten()).reshape(b, t.k, t.k)

    b, p, c = x.shape
    if model.input_tnet is not None:
        x = x @ tnet(model.input_tnet, x)
    h = mlp(model.local, x.reshape(b * p, c))
    if model.feature_tnet is not None:
        h = (h.reshape(b, p, -1) @ tnet(model.feature_tnet, h.reshape(b, p, -1))).reshape(b * p, -1)
    g = mlp(model.wide, h, relu_last=model.wide.last_relu).reshape(b, p, -1).amax(1)
    cat = torch.cat([h.reshape(b, p, -1), g[:, None].expand(b, p, g.shape[1])], -1)
    w = torch.cat([model.head_local.weight, model.head_global.weight], 1)
    z = torch.relu(bn(model.head_bn, F.linear(cat.reshape(b * p, -1), w, model.head_local.bias)))
    return model.head_out(z).reshape(b, p, -1)


@pytest.mark.parametrize("variant", ["pointnet", "no_tnet"])
def test_permuting_points_permutes_logits(variant):
    torch.manual_seed(1)
    model = build(variant).eval()
    x = torch.randn(3, 20, 5)
    perm = torch.randperm(20)
    with torch.no_grad():
        a = model(x)[:, perm]
        b = model(x[:, perm])
    assert torch.allclose(a, b, atol=1e-5)


def test_global_feature_reaches_every_point():
    # changing one point must change the logits of the other points (through the max-pool)
    torch.manual_seed(2)
    model = build("no_tnet").eval()
    x = torch.randn(1, 10, 5)
    x2 = x.clone()
    x2[0, 0] = 50.0
    with torch.no_grad():
        assert not torch.allclose(model(x)[0, 1:], model(x2)[0, 1:])


def test_tnets_start_as_identity():
    model = build("pointnet")
    x = torch.randn(2, 7, 5)
    assert torch.allclose(model.input_tnet(x), torch.eye(5).expand(2, 5, 5))
    assert float(orthogonality_loss(torch.eye(128).expand(2, 128, 128))) == 0.0
    assert float(orthogonality_loss(2 * torch.eye(3).expand(1, 3, 3))) == pytest.approx(27.0)
    assert orthogonality_loss(None) == 0.0


def test_unknown_variant_and_bad_input():
    with pytest.raises(ValueError, match="unknown PointNet variant"):
        build("pointnet2")
    with pytest.raises(ValueError, match="5 input features"):
        build("no_tnet")(torch.randn(1, 4, 3))
