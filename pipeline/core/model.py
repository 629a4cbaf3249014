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
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from pipeline.core.registry import POINTNET_VARIANTS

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

    def _layer(self, i: int, x: torch.Tensor) -> torch.Tensor:
        lin, bn = self.linears[i], self.norms[i]
        if self.training or not bn.track_running_stats:
            return bn(lin(x))
        s = bn.weight * torch.rsqrt(bn.running_var + bn.eps)
        return F.linear(x, lin.weight * s[:, None], (lin.bias - bn.running_mean) * s + bn.bias)

    def forward(self, x: torch.Tensor, relu_last: bool | None = None) -> torch.Tensor:
        n = len(self.linears)
        for i in range(n):
            x = self._layer(i, x)
            if i < n - 1 or (self.last_relu if relu_last is None else relu_last):
                x = torch.relu(x)
        return x

    def pooled(self, x: torch.Tensor, b: int, p: int) -> torch.Tensor:
        """Max over each sample's points of the MLP output: (B*P, C_in) -> (B, C_out).

        The last ReLU is applied after the max (equal, as ReLU is monotone): one pass fewer
        over the widest activations, forward and backward.
        """
        g = self.forward(x, relu_last=False).reshape(b, p, -1).max(dim=1).values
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

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, p, c = x.shape
        h = self.mlp.pooled(x.reshape(b * p, c), b, p)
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

    def forward_with_transform(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Logits and the feature transform (for the orthogonality regulariser; None without)."""
        b, p, c = x.shape
        if c != self.in_channels:
            raise ValueError(
                f"expected {self.in_channels} input features, got shape {tuple(x.shape)}"
            )
        if self.input_tnet is not None:
            x = torch.bmm(x, self.input_tnet(x).to(x.dtype))
        h = self.local(x.reshape(b * p, c))
        t_feat = None
        if self.feature_tnet is not None:
            t_feat = self.feature_tnet(h.reshape(b, p, -1))
            h = torch.bmm(h.reshape(b, p, -1), t_feat.to(h.dtype)).reshape(b * p, -1)
        g = self.wide.pooled(h, b, p)  # (B, C_global)
        bn = self.head_bn
        if self.training:
            z = self.head_local(h).reshape(b, p, -1) + self.head_global(g).unsqueeze(1)
            z = torch.relu(bn(z.reshape(b * p, -1)))
        else:  # BN folded into both halves of the split first layer
            s = bn.weight * torch.rsqrt(bn.running_var + bn.eps)
            z_local = F.linear(
                h,
                self.head_local.weight * s[:, None],
                (self.head_local.bias - bn.running_mean) * s + bn.bias,
            )
            z_global = F.linear(g, self.head_global.weight * s[:, None])
            z = torch.relu(z_local.reshape(b, p, -1) + z_global.unsqueeze(1)).reshape(b * p, -1)
        return self.head_out(z).reshape(b, p, self.num_classes), t_feat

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
    "PointNetSeg",
    "TNet",
    "build",
    "count_params",
    "orthogonality_loss",
]
