import pytest
import torch

from pipeline.model import (PAPER_PARAMS, VARIANTS, build, count_params, orthogonality_loss,
                            ORTHO_WEIGHT)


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
    for name in ("local.net.0.weight", "wide.net.0.weight", "head_global.weight",
                 "head_out.weight"):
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
