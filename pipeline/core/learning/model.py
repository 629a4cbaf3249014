"""PointNet segmentation for radar point clouds (Qi et al. 2017, as adapted by Arroyo et al. 2024).

The four variants of the paper's architecture study:

| variant         | input TNet | feature TNet | widths           | paper params |
|-----------------|:----------:|:------------:|------------------|-------------:|
| `pointnet`      | yes        | yes (128x128)| full             | 7.5 M        |
| `one_tnet`      | yes        | no           | full             | 2.3 M        |
| `one_tnet_half` | yes        | no           | wide layers /2   | 1.25 M       |
| `no_tnet`       | no         | no           | full             | 1.5 M        |

Network (widths of the full variants):
  input TNet (5x5 on all input features): shared MLP 64, 128, 1024 -> max -> FC 512, 256 -> 25
  shared MLP 64, 128, 128 -> [feature TNet 128x128, same TNet body] -> shared MLP 512, 2048
  -> max over points = global feature (2048)
  head: [per-point 128 | global 2048] -> 128 -> classes
`one_tnet_half` halves the two widest layers (backbone 2048 -> 1024, TNet 1024 -> 512); halving
every width would give 0.56 M, far from the paper's 1.25 M, so that is not what the paper did.

Speed (the paper rewrote its 1D convolutions as matrix multiplications for the same reason):
every shared MLP is an `nn.Linear` over the point-major (B*P, C) matrix, and the head's first
layer is split into a per-point part and a global part; the global part is computed once per
sample (B rows, not B*P) and broadcast-added.

Distinct points (``PointNetSeg.distinct_points``, on in training): a packed sample repeats its
returns to fill its 256 slots (Algorithm 1; 73 distinct a training sample on paper), and
without a feature TNet every layer is per point, a max over the points (equal over a multiset
and its set) or per sample. So the per-point layers run on each sample's distinct rows only,
each BatchNorm weighted by how many slots a row fills (the same batch statistics, running
statistics included), and the logits are gathered back to every slot: the same function and
the same gradients (to rounding) on 0.29 of the rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from pipeline.core.base.registry import POINTNET_VARIANTS

VARIANTS: tuple[str, ...] = POINTNET_VARIANTS
# Paper's parameter counts (Arroyo et al. 2024, Sec. "PointNet architecture optimization").
PAPER_PARAMS: dict[str, float] = {
    "pointnet": 7.5e6,
    "one_tnet": 2.3e6,
    "one_tnet_half": 1.25e6,
    "no_tnet": 1.5e6,
}
# Weight of the feature-transform orthogonality regulariser (PointNet's 0.001).
ORTHO_WEIGHT = 1e-3


@dataclass(frozen=True)
class Arch:
    input_tnet: bool
    feature_tnet: bool
    local: tuple[int, ...] = (64, 128, 128)  # per-point features fed to the head
    wide: tuple[int, ...] = (512, 2048)  # layers before the max-pool (global feature)
    tnet_mlp: tuple[int, ...] = (64, 128, 1024)
    tnet_fc: tuple[int, ...] = (512, 256)
    head: int = 128


ARCHS: dict[str, Arch] = {
    "pointnet": Arch(input_tnet=True, feature_tnet=True),
    "one_tnet": Arch(input_tnet=True, feature_tnet=False),
    "one_tnet_half": Arch(
        input_tnet=True, feature_tnet=False, wide=(512, 1024), tnet_mlp=(64, 128, 512)
    ),
    "no_tnet": Arch(input_tnet=False, feature_tnet=False),
}


@dataclass(frozen=True)
class DistinctPoints:
    """The distinct rows of a (B, P, C) batch, sample by sample (``distinct_points``)."""

    first: torch.Tensor  # (U,) a slot of the flattened (B*P) batch holding each distinct row
    sample: torch.Tensor  # (U,) the sample of each distinct row
    inverse: torch.Tensor  # (B*P,) the distinct row of each slot
    count: torch.Tensor  # (U,) float: how many slots each distinct row fills
    b: int
    p: int


@torch.compiler.disable  # data-dependent sizes: computed eagerly, the layers around it compiled
def distinct_points(x: torch.Tensor) -> DistinctPoints:
    """Each sample's distinct feature rows (bit for bit, so the layers give them equal outputs)."""
    b, p, c = x.shape
    bits = x.detach().float().reshape(b * p, c).view(torch.int32)
    sample = torch.arange(b, device=x.device, dtype=torch.int32).repeat_interleave(p)
    keys = torch.cat([sample[:, None], bits], dim=1)
    uniq, inverse, count = torch.unique(keys, dim=0, return_inverse=True, return_counts=True)
    slots = torch.arange(b * p, device=x.device)
    first = torch.full((uniq.shape[0],), b * p, device=x.device, dtype=slots.dtype)
    first.scatter_reduce_(0, inverse, slots, reduce="amin")
    return DistinctPoints(first, uniq[:, 0].long(), inverse, count.to(torch.float32), b, p)


def weighted_batch_norm(bn: nn.BatchNorm1d, x: torch.Tensor, count: torch.Tensor) -> torch.Tensor:
    """``bn(x_full)`` in training mode, where x_full repeats row i of x count[i] times: the
    batch statistics of the full rows (biased variance to normalise, unbiased for the running
    variance, as nn.BatchNorm1d), computed in fp32 (x may be bf16 under autocast)."""
    xf = x.float()
    n = count.sum()
    w = (count / n)[:, None]
    mean = (w * xf).sum(0)
    d = xf - mean
    var = (w * d * d).sum(0)
    if bn.track_running_stats:
        with torch.no_grad():
            bn.num_batches_tracked.add_(1)
            m = bn.momentum if bn.momentum is not None else 1.0 / float(bn.num_batches_tracked)
            bn.running_mean.mul_(1 - m).add_(mean.detach(), alpha=m)
            bn.running_var.mul_(1 - m).add_(var.detach() * (n / (n - 1)), alpha=m)
    y = d * torch.rsqrt(var + bn.eps)
    if bn.affine:
        y = y * bn.weight + bn.bias
    return y.to(x.dtype)


class PointMLP(nn.Module):
    """Shared per-point MLP as plain matmuls: (N, C_in) -> (N, C_out), Linear + BN + ReLU.

    In eval mode each BatchNorm is folded into its Linear (one addmm per layer, no separate
    normalisation pass over the (N, C) activations).
    """

    def __init__(self, widths: tuple[int, ...], in_channels: int, last_relu: bool = True):
        super().__init__()
        self.linears = nn.ModuleList()
        self.norms = nn.ModuleList()
        c = in_channels
        for w in widths:
            self.linears.append(nn.Linear(c, w))
            self.norms.append(nn.BatchNorm1d(w))
            c = w
        self.last_relu = last_relu
        self.out_channels = c

    def _layer(self, i: int, x: torch.Tensor, count: torch.Tensor | None = None) -> torch.Tensor:
        lin, bn = self.linears[i], self.norms[i]
        if self.training or not bn.track_running_stats:
            return bn(lin(x)) if count is None else weighted_batch_norm(bn, lin(x), count)
        s = bn.weight * torch.rsqrt(bn.running_var + bn.eps)
        return F.linear(x, lin.weight * s[:, None], (lin.bias - bn.running_mean) * s + bn.bias)

    def forward(
        self, x: torch.Tensor, relu_last: bool | None = None, count: torch.Tensor | None = None
    ) -> torch.Tensor:
        """count: the rows' multiplicities (DistinctPoints.count) for the training statistics."""
        n = len(self.linears)
        for i in range(n):
            x = self._layer(i, x, count)
            if i < n - 1 or (self.last_relu if relu_last is None else relu_last):
                x = torch.relu(x)
        return x

    def pooled(
        self, x: torch.Tensor, b: int, p: int, distinct: DistinctPoints | None = None
    ) -> torch.Tensor:
        """Max over each sample's points of the MLP output: (B*P, C_in) -> (B, C_out), or
        (U, C_in) distinct rows -> (B, C_out) with ``distinct``.

        The last ReLU is applied after the max (equal, as ReLU is monotone): one pass fewer
        over the widest activations, forward and backward.
        """
        count = None if distinct is None else distinct.count
        z = self.forward(x, relu_last=False, count=count)
        if distinct is not None:  # every slot's row again: a gather, no matmul
            z = z.index_select(0, distinct.inverse)
        z = z.reshape(b, p, -1)
        # amax: 3x faster than max(dim=1), which also finds the argmax (needed only for the
        # gradient); the same values. With grad, max's backward (one row per column) is used.
        g = z.max(dim=1).values if torch.is_grad_enabled() and z.requires_grad else z.amax(1)
        return torch.relu(g) if self.last_relu else g


class TNet(nn.Module):
    """Predicts a (k x k) transform per sample from its points; starts as the identity."""

    def __init__(self, in_channels: int, k: int, mlp: tuple[int, ...], fc: tuple[int, ...]):
        super().__init__()
        self.k = k
        self.mlp = PointMLP(mlp, in_channels)
        self.fc = PointMLP(fc, self.mlp.out_channels)
        self.out = nn.Linear(self.fc.out_channels, k * k)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)
        self.register_buffer("eye", torch.eye(k).flatten(), persistent=False)

    def forward(self, x: torch.Tensor, distinct: DistinctPoints | None = None) -> torch.Tensor:
        """x: (B, P, C), or the (U, C) distinct rows with ``distinct``."""
        if distinct is None:
            b, p, c = x.shape
            h = self.mlp.pooled(x.reshape(b * p, c), b, p)
        else:
            b = distinct.b
            h = self.mlp.pooled(x, b, distinct.p, distinct)
        t = self.out(self.fc(h)) + self.eye
        return t.reshape(b, self.k, self.k)


class PointNetSeg(nn.Module):
    """(B, P, in_channels) -> per-point logits (B, P, num_classes)."""

    def __init__(self, arch: Arch, in_channels: int = 5, num_classes: int = 5):
        super().__init__()
        self.arch = arch
        self.in_channels = in_channels
        self.num_classes = num_classes
        self.input_tnet = (
            TNet(in_channels, in_channels, arch.tnet_mlp, arch.tnet_fc) if arch.input_tnet else None
        )
        self.local = PointMLP(arch.local, in_channels)
        c_local = self.local.out_channels
        self.feature_tnet = (
            TNet(c_local, c_local, arch.tnet_mlp, arch.tnet_fc) if arch.feature_tnet else None
        )
        # No ReLU after the last wide layer (as pointnet.pytorch): max-pool of the BN output.
        self.wide = PointMLP(arch.wide, c_local, last_relu=False)
        # First head layer on concat(local, global), split so the global half runs per sample.
        self.head_local = nn.Linear(c_local, arch.head)
        self.head_global = nn.Linear(self.wide.out_channels, arch.head, bias=False)
        self.head_bn = nn.BatchNorm1d(arch.head)
        self.head_out = nn.Linear(arch.head, num_classes)
        # Run the per-point layers on each sample's distinct rows (module docstring); exact
        # only without the feature TNet (its per-sample 128x128 transform would have to be
        # applied to every row), so the full variant always runs every slot.
        self.distinct_points = False

    @property
    def runs_distinct_points(self) -> bool:
        return self.distinct_points and self.feature_tnet is None

    def forward_with_transform(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Logits and the feature transform (for the orthogonality regulariser; None without)."""
        b, p, c = x.shape
        if c != self.in_channels:
            raise ValueError(
                f"expected {self.in_channels} input features, got shape {tuple(x.shape)}"
            )
        if self.runs_distinct_points:
            return self._forward_distinct(x), None
        if self.input_tnet is not None:
            x = torch.bmm(x, self.input_tnet(x).to(x.dtype))
        h = self.local(x.reshape(b * p, c))
        t_feat = None
        if self.feature_tnet is not None:
            t_feat = self.feature_tnet(h.reshape(b, p, -1))
            h = torch.bmm(h.reshape(b, p, -1), t_feat.to(h.dtype)).reshape(b * p, -1)
        g = self.wide.pooled(h, b, p)  # (B, C_global)
        logits = self._head(h, g, lambda t: t.unsqueeze(1).expand(b, p, -1).reshape(b * p, -1))
        return logits.reshape(b, p, self.num_classes), t_feat

    def _head(self, h, g, to_rows, count: torch.Tensor | None = None) -> torch.Tensor:
        """Logits of the rows of h (per-point features) from them and each sample's global
        feature g (B, C_global): the head's first layer split, its global half run on the B
        rows and spread to h's rows by ``to_rows``; BatchNorm (weighted by ``count``, the
        rows' multiplicities, in training; folded into both halves in eval)."""
        bn = self.head_bn
        if self.training:
            z = self.head_local(h) + to_rows(self.head_global(g))
            z = bn(z) if count is None else weighted_batch_norm(bn, z, count)
        else:
            s = bn.weight * torch.rsqrt(bn.running_var + bn.eps)
            z_local = F.linear(
                h,
                self.head_local.weight * s[:, None],
                (self.head_local.bias - bn.running_mean) * s + bn.bias,
            )
            z = z_local + to_rows(F.linear(g, self.head_global.weight * s[:, None]))
        return self.head_out(torch.relu(z))

    def _forward_distinct(self, x: torch.Tensor) -> torch.Tensor:
        """forward_with_transform's logits, the per-point layers on the distinct rows only."""
        b, p, c = x.shape
        d = distinct_points(x)
        xu = x.reshape(b * p, c).index_select(0, d.first)  # (U, C)
        if self.input_tnet is not None:  # each row times its own sample's transform
            t = self.input_tnet(xu, d).to(xu.dtype).index_select(0, d.sample)  # (U, C, C)
            xu = torch.bmm(xu.unsqueeze(1), t).squeeze(1)
        h = self.local(xu, count=d.count)
        g = self.wide.pooled(h, b, p, d)  # (B, C_global)
        logits = self._head(h, g, lambda t: t.index_select(0, d.sample), d.count)
        return logits.index_select(0, d.inverse).reshape(b, p, self.num_classes)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_with_transform(x)[0]


def orthogonality_loss(t: torch.Tensor | None) -> torch.Tensor | float:
    """Mean over the batch of ||I - T T^T||_F^2 (PointNet's feature-transform regulariser)."""
    if t is None:
        return 0.0
    t = t.float()
    eye = torch.eye(t.shape[-1], device=t.device)
    return ((eye - t @ t.transpose(1, 2)) ** 2).sum(dim=(1, 2)).mean()


def build(variant: str, in_channels: int = 5, num_classes: int = 5) -> PointNetSeg:
    if variant not in ARCHS:
        raise ValueError(f"unknown PointNet variant {variant!r}; expected one of {list(VARIANTS)}")
    return PointNetSeg(ARCHS[variant], in_channels, num_classes)


def count_params(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


__all__ = [
    "VARIANTS",
    "PAPER_PARAMS",
    "ORTHO_WEIGHT",
    "ARCHS",
    "Arch",
    "DistinctPoints",
    "distinct_points",
    "weighted_batch_norm",
    "PointNetSeg",
    "TNet",
    "build",
    "count_params",
    "orthogonality_loss",
]
