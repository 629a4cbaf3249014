"""The deployment forward of a trained PointNetSeg (library code; export, model_io and the
benchmarks use it).

``InferencePointNet(net, dtype)`` is the same function as ``net.eval()`` (checked on random
windows at construction) with fewer passes over memory: BatchNorm folded once, the bias and
ReLU of the max-pooled layers after the max, weights stored once in ``dtype``, the
global-feature half of the head's first layer on (B, C) rows. ``onnx_session`` opens an
ONNX export of it in onnxruntime with the settings measured fastest on a shared 2-core CPU.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch


@torch.no_grad()
def _folded(lin: torch.nn.Linear, bn: torch.nn.Module | None) -> tuple[torch.Tensor, torch.Tensor]:
    """(W, b) of Linear followed by eval-mode BatchNorm1d (or nothing) as one affine map."""
    w = lin.weight.detach().float()
    b = lin.bias.detach().float() if lin.bias is not None else torch.zeros(w.shape[0])
    if bn is None:
        return w.clone(), b.clone()
    a = bn.weight.float() * torch.rsqrt(bn.running_var.float() + bn.eps)
    return w * a[:, None], (b - bn.running_mean.float()) * a + bn.bias.float()


def mlp_layers(mlp: torch.nn.Module) -> list[tuple[torch.Tensor, torch.Tensor, bool]]:
    """[(W, b, ReLU follows)] of a PointMLP, BatchNorm folded (both layouts
    pipeline.core.learning.model
    has used: linears/norms/last_relu, and one nn.Sequential of Linear, BN, ReLU)."""
    if hasattr(mlp, "linears") and hasattr(mlp, "norms"):
        n = len(mlp.linears)
        return [
            (*_folded(lin, bn), i < n - 1 or bool(mlp.last_relu))
            for i, (lin, bn) in enumerate(zip(mlp.linears, mlp.norms))
        ]
    mods = [
        m
        for m in mlp.modules()
        if isinstance(m, (torch.nn.Linear, torch.nn.BatchNorm1d, torch.nn.ReLU))
    ]
    out = []
    for i, m in enumerate(mods):
        if isinstance(m, torch.nn.Linear):
            bn = (
                mods[i + 1]
                if i + 1 < len(mods) and isinstance(mods[i + 1], torch.nn.BatchNorm1d)
                else None
            )
            j = i + 1 + (bn is not None)
            out.append((*_folded(m, bn), j < len(mods) and isinstance(mods[j], torch.nn.ReLU)))
    return out


class _Layers(torch.nn.Module):
    """A shared per-point MLP. When its last layer feeds a max over points, that layer's
    bias (and ReLU) commute with the max and run on (B, C) instead of (B*P, C)."""

    def __init__(self, layers: list[tuple[torch.Tensor, torch.Tensor, bool]], dtype: torch.dtype):
        super().__init__()
        for i, (w, b, _) in enumerate(layers):
            self.register_buffer(f"w{i}", w.to(dtype).contiguous())
            self.register_buffer(f"b{i}", b.to(dtype).contiguous())
        self.relu = [r for _, _, r in layers]

    def forward(self, h: torch.Tensor, pool_points: int | None = None) -> torch.Tensor:
        n = len(self.relu)
        for i, r in enumerate(self.relu):
            w, b = getattr(self, f"w{i}"), getattr(self, f"b{i}")
            if pool_points is not None and i == n - 1:
                z = (
                    torch.nn.functional.linear(h, w)
                    .reshape(-1, pool_points, w.shape[0])
                    .amax(dim=1)
                    + b
                )
                return torch.relu(z) if r else z
            h = torch.nn.functional.linear(h, w, b)
            if r:
                h = torch.relu(h)
        return h


class InferencePointNet(torch.nn.Module):
    """Deployment forward of a trained PointNetSeg: the same function (checked on random
    windows at construction), fewer passes over memory.

    - BatchNorm folded into the Linear layers once (not per call);
    - bias and ReLU of the max-pooled layers applied after the max, on (B, C);
    - weights stored once in ``dtype`` (bf16: no per-call weight casts as under autocast);
    - ``chunk_samples``: the batch runs a few samples at a time so that the (points, 2048)
      activations stay in cache instead of streaming through DRAM (a Python loop: use
      None for ONNX export, where the batch axis must stay symbolic).
    The TNet regressions and the input transform stay in fp32 (tiny, precision-sensitive).
    """

    def __init__(
        self,
        net: torch.nn.Module,
        dtype: torch.dtype = torch.float32,
        chunk_samples: int | None = 4,
        check: bool = True,
    ):
        super().__init__()
        net = net.float().eval()
        self.dtype, self.chunk = dtype, chunk_samples
        self.num_classes, self.in_channels = net.num_classes, net.in_channels
        self.tnet_k: dict[str, int] = {}
        self.tnets = torch.nn.ModuleDict()
        for name in ("input_tnet", "feature_tnet"):
            t = getattr(net, name, None)
            if t is not None:
                self.tnet_k[name] = int(t.k)
                self.tnets[name] = torch.nn.ModuleList(
                    [
                        _Layers(mlp_layers(t.mlp), dtype),
                        _Layers(mlp_layers(t.fc) + [(*_folded(t.out, None), False)], torch.float32),
                    ]
                )
        self.local = _Layers(mlp_layers(net.local), dtype)
        self.wide = _Layers(mlp_layers(net.wide), dtype)
        # BN(head_local(h) + head_global(g)) folded into both halves; ReLU after the sum.
        wl, bl = _folded(net.head_local, net.head_bn)
        wg, _ = _folded(net.head_global, net.head_bn)
        self.head_local = _Layers([(wl, bl, False)], dtype)
        self.register_buffer("head_global", wg.to(dtype).contiguous())
        self.head_out = _Layers([(*_folded(net.head_out, None), False)], dtype)
        if check:
            x = torch.from_numpy(random_windows(3, 64, self.in_channels, seed=321))
            with torch.inference_mode():
                ref, got = net(x), self(x)
            tol = (1e-4 if dtype == torch.float32 else 5e-2) * max(1.0, float(ref.abs().max()))
            diff = float((ref - got).abs().max())
            if not diff <= tol:
                raise RuntimeError(
                    f"InferencePointNet differs from the trained module by "
                    f"{diff:.3g} (> {tol:.3g}): pipeline.core.learning.model's layout changed?"
                )

    def _transform(self, name: str, x: torch.Tensor) -> torch.Tensor:
        mlp, fc = self.tnets[name]
        k = self.tnet_k[name]
        b, p, c = x.shape
        g = mlp(x.reshape(b * p, c).to(self.dtype), pool_points=p)
        m = fc(g.float()).reshape(b, k, k)
        return m + torch.eye(k, dtype=m.dtype, device=m.device)

    def _forward(self, x: torch.Tensor) -> torch.Tensor:
        b, p, c = x.shape
        x = x.float()
        if "input_tnet" in self.tnets:
            x = torch.bmm(x, self._transform("input_tnet", x))
        h = self.local(x.reshape(b * p, c).to(self.dtype))
        if "feature_tnet" in self.tnets:
            t = self._transform("feature_tnet", h.reshape(b, p, -1))
            h = torch.bmm(h.reshape(b, p, -1), t.to(self.dtype)).reshape(b * p, -1)
        g = self.wide(h, pool_points=p)  # (B, C_global)
        z = self.head_local(h).reshape(b, p, -1) + (g @ self.head_global.t()).unsqueeze(1)
        z = torch.relu(z).reshape(b * p, -1)
        return self.head_out(z).reshape(b, p, self.num_classes).float()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.chunk or x.shape[0] <= self.chunk:
            return self._forward(x)
        return torch.cat(
            [self._forward(x[i : i + self.chunk]) for i in range(0, x.shape[0], self.chunk)]
        )


def random_windows(n: int, points: int, in_channels: int = 5, seed: int = 0) -> np.ndarray:
    """Scaled-feature-like windows: unit-scale positions/power, doppler mostly exactly 0."""
    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 1.0, (n, points, in_channels)).astype(np.float32)
    if in_channels >= 5:
        x[..., 4] *= rng.random((n, points)) < 0.2
    return x


def onnx_session(path: str | Path, threads: int = 2, spinning: bool = False):
    """onnxruntime CPU session: all graph optimisations (Gemm+ReLU fusion, constant
    folding), ``threads`` intra-op threads, one inter-op thread, sequential execution.

    ``spinning=False``: worker threads sleep between ops instead of busy-waiting; on a CPU
    shared with other jobs (or with PyTorch in the same process) spinning threads steal the
    cores the compute needs (measured: batch-1 latency about 2x lower without spinning on 2
    loaded cores). Set True on an otherwise idle machine for the lowest latency."""
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    opts.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
    opts.add_session_config_entry("session.inter_op.allow_spinning", "1" if spinning else "0")
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


__all__ = ["InferencePointNet", "mlp_layers", "onnx_session", "random_windows"]
