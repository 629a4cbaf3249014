"""Export a trained model for deployment: ``python -m pipeline.export``.

    python -m pipeline.export --model models/pointnet --format onnx [--out exports/pointnet.onnx]

Writes an ONNX model (opset 18) of the deployment forward (InferencePointNet: eval-mode
BatchNorm folded into the Linear layers, biases of max-pooled layers applied after the max;
checked equal to the trained module) that takes ``features`` (batch, points, 5) float32, already
scaled (raw / scale, order x, y, z, power, doppler) and returns ``logits`` (batch, points,
classes); the batch axis is dynamic. Beside it, ``<out>.json`` holds what an onboard runtime
needs to feed it (features, scale, window, class names) plus the check against PyTorch that
the export ran (max |logit difference|, argmax agreement) on random windows.

Only PointNet variants export. The point-wise baselines (random forest, XGBoost) would need
skl2onnx / onnxmltools, which this project does not install: they are refused with a clear
error rather than exported half-way.
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from pipeline.core.cli import add_debug, debug_enabled, parser, run_guarded
from pipeline.core.io import write_json
from pipeline.core.registry import BASELINES

OPSET = 18
INPUT_NAME, OUTPUT_NAME = "features", "logits"


class ExportError(ValueError):
    """The model directory cannot be exported in the requested format."""


def torch_module(model_dir: str | Path) -> tuple[torch.nn.Module, dict[str, Any]]:
    """The fp32 PointNet of a model directory (model.pt as train writes it), in eval mode,
    and its meta.json; a clear error for a baseline or a directory that is not a model."""
    from pipeline.core.model import build
    from pipeline.core.model_io import read_meta

    model_dir = Path(model_dir)
    meta = read_meta(model_dir)  # ModelDirError (a ValueError) names what is wrong
    kind = str(meta["kind"])
    if kind in BASELINES:
        raise ExportError(
            f"{model_dir}: {kind!r} is a point-wise baseline; ONNX export is supported for "
            f"PointNet variants only (a tree ensemble would need skl2onnx/onnxmltools, which "
            f"this project does not install)"
        )
    ckpt = torch.load(model_dir / "model.pt", map_location="cpu", weights_only=True)
    module = build(ckpt["variant"], ckpt["in_channels"], ckpt["num_classes"])
    module.load_state_dict(ckpt["state_dict"])
    return module.float().eval(), meta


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
    """[(W, b, ReLU follows)] of a PointMLP, BatchNorm folded (both layouts pipeline.core.model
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
                z = torch.mm(h, w.t()).reshape(-1, pool_points, w.shape[0]).amax(dim=1) + b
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
                    f"{diff:.3g} (> {tol:.3g}): pipeline.core.model's layout changed?"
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


def export_onnx(
    module: torch.nn.Module,
    out: str | Path,
    points: int,
    in_channels: int = 5,
    opset: int = OPSET,
    quiet: bool = True,
) -> Path:
    """Write ``module`` as ONNX with a dynamic batch axis; returns the path written."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    example = torch.zeros(2, points, in_channels)
    sink = io.StringIO()
    # The dynamo exporter narrates every step on stdout and warns about torchvision ops this
    # model does not use; keep the CLI's output readable.
    logging.getLogger("torch.onnx").setLevel(logging.ERROR if quiet else logging.WARNING)
    with (
        contextlib.redirect_stdout(sink) if quiet else contextlib.nullcontext(),
        warnings.catch_warnings(),
    ):
        if quiet:
            warnings.simplefilter("ignore", FutureWarning)
        program = torch.onnx.export(
            module.float().eval(),
            (example,),
            dynamo=True,
            opset_version=opset,
            input_names=[INPUT_NAME],
            output_names=[OUTPUT_NAME],
            dynamic_shapes=({0: torch.export.Dim("batch", min=1)},),
            external_data=False,
        )
        tmp = out.with_name(f".{out.name}.tmp")
        program.save(str(tmp), external_data=False)
    tmp.replace(out)
    return out


def onnx_session(path: str | Path, threads: int = 2):
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def torch_logits(module: torch.nn.Module, features: np.ndarray) -> np.ndarray:
    with torch.inference_mode():
        return module(torch.from_numpy(np.ascontiguousarray(features, np.float32))).numpy()


def compare(module: torch.nn.Module, session: Any, features: np.ndarray) -> dict[str, Any]:
    """PyTorch fp32 vs onnxruntime on the same (N, P, C) scaled windows."""
    ref = torch_logits(module, features)
    got = session.run([OUTPUT_NAME], {INPUT_NAME: np.ascontiguousarray(features, np.float32)})[0]
    return {
        "samples": int(features.shape[0]),
        "max_abs_logit_diff": float(np.abs(got - ref).max()) if ref.size else 0.0,
        "argmax_equal_fraction": float((got.argmax(-1) == ref.argmax(-1)).mean())
        if ref.size
        else 1.0,
    }


def random_windows(n: int, points: int, in_channels: int = 5, seed: int = 0) -> np.ndarray:
    """Scaled-feature-like windows: unit-scale positions/power, doppler mostly exactly 0."""
    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 1.0, (n, points, in_channels)).astype(np.float32)
    if in_channels >= 5:
        x[..., 4] *= rng.random((n, points)) < 0.2
    return x


def run(
    model_dir: str | Path, fmt: str = "onnx", out: str | Path | None = None, opset: int = OPSET
) -> dict[str, Any]:
    if fmt != "onnx":
        raise ExportError(f"--format {fmt!r}: only 'onnx' is supported")
    module, meta = torch_module(model_dir)
    name = str(meta.get("name", Path(model_dir).name))
    points = int(meta["window"]["points"])
    in_channels = len(meta.get("features", [])) or 5
    out = Path(out) if out else Path("exports") / f"{name}.onnx"
    # The deployment forward (BatchNorm folded, pooled biases after the max), fp32.
    export_onnx(
        InferencePointNet(module, torch.float32, chunk_samples=None),
        out,
        points,
        in_channels,
        opset,
    )
    check = compare(module, onnx_session(out), random_windows(16, points, in_channels))
    info = {
        "model": name,
        "kind": meta.get("kind"),
        "onnx": str(out),
        "opset": opset,
        "input": {
            "name": INPUT_NAME,
            "shape": ["batch", points, in_channels],
            "dtype": "float32",
            "scaled": "raw / scale",
        },
        "output": {
            "name": OUTPUT_NAME,
            "shape": ["batch", points, len(meta.get("class_names", []))],
        },
        "features": meta.get("features"),
        "scale": meta.get("scale"),
        "window": meta.get("window"),
        "class_names": meta.get("class_names"),
        "check_random_windows": check,
    }
    write_json(info, out.with_suffix(".json"))
    return info


def main(argv: list[str] | None = None) -> int:
    ap = parser("export", __doc__)
    ap.add_argument("--model", required=True, help="model directory, e.g. models/pointnet")
    ap.add_argument("--format", default="onnx", choices=["onnx"])
    ap.add_argument("--out", default=None, help="output file (default exports/<name>.onnx)")
    ap.add_argument("--opset", type=int, default=OPSET)
    add_debug(ap)
    args = ap.parse_args(argv)

    def go() -> None:
        info = run(args.model, args.format, args.out, args.opset)
        print(json.dumps(info, indent=2, sort_keys=True))

    return run_guarded("export", go, debug_enabled(args))


if __name__ == "__main__":
    raise SystemExit(main())
