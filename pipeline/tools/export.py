"""Export a trained model for deployment: ``python -m pipeline.tools.export``.

    python -m pipeline.tools.export --model models/pointnet --format onnx [--out
    exports/pointnet.onnx]

Writes an ONNX model (opset 18) of the deployment forward (InferencePointNet: eval-mode
BatchNorm folded into the Linear layers, biases of max-pooled layers applied after the max;
checked equal to the trained module) that takes ``features`` (batch, points, C) float32, C the
model's inputs (meta.json ``features``: the paper's x, y, z, power, doppler, then any derived
ones such as ``revisits``: 6 for the default), already scaled (raw / scale),
and returns ``logits`` (batch, points, classes); the batch axis is dynamic. Beside it,
``<out>.json`` holds what an onboard runtime needs to feed it: ``input_contract`` (every
input's name, index, scale, unit, whether it needs the host's pose and how to compute it;
the reference implementation to call on board is
``pipeline.core.dataset.features.derived_features``), window, class names, plus the check against
PyTorch that the export ran (max |logit difference|, argmax agreement) on random windows.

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

from pipeline.core.base.cli import add_debug, debug_enabled, parser, run_guarded
from pipeline.core.base.files import atomic_file, write_json
from pipeline.core.base.registry import BASELINES
from pipeline.core.base.schema import FEATURES
from pipeline.core.dataset.features import input_contract
from pipeline.core.learning.deploy import (  # noqa: F401  (re-exported: export's public names)
    InferencePointNet,
    _folded,
    _Layers,
    mlp_layers,
    onnx_session,
    random_windows,
)

OPSET = 18
INPUT_NAME, OUTPUT_NAME = "features", "logits"


class ExportError(ValueError):
    """The model directory cannot be exported in the requested format."""


def torch_module(model_dir: str | Path) -> tuple[torch.nn.Module, dict[str, Any]]:
    """The fp32 PointNet of a model directory (model.pt as train writes it), in eval mode,
    and its meta.json; a clear error for a baseline or a directory that is not a model."""
    from pipeline.core.learning.model import build
    from pipeline.core.learning.model_io import read_meta

    model_dir = Path(model_dir)
    meta = read_meta(model_dir)  # ModelDirError (a ValueError) names what is wrong
    kind = str(meta["kind"])
    if kind in BASELINES:
        raise ExportError(
            f"{model_dir}: {kind!r} is a point-wise baseline; ONNX export is supported for "
            f"PointNet variants only (a tree ensemble would need skl2onnx/onnxmltools, which "
            f"this project does not install)"
        )
    try:
        ckpt = torch.load(model_dir / "model.pt", map_location="cpu", weights_only=True)
        module = build(ckpt["variant"], ckpt["in_channels"], ckpt["num_classes"])
        module.load_state_dict(ckpt["state_dict"])
    except Exception as exc:  # noqa: BLE001 - a pickled or foreign file: refuse, never run it
        import pickle

        why = (
            "it holds pickled objects besides tensors: refused, not run"
            if isinstance(exc, pickle.UnpicklingError)
            else f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}"
        )
        raise ExportError(
            f"{model_dir / 'model.pt'}: not a weights-only checkpoint of the train stage ({why})"
        ) from None
    return module.float().eval(), meta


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
        with atomic_file(out) as tmp:
            program.save(str(tmp), external_data=False)
    return out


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
        "input_contract": input_contract(
            meta.get("features") or list(FEATURES), meta.get("scale") or [1.0] * in_channels
        ),
        "window": meta.get("window"),
        "class_names": meta.get("class_names"),
        "check_random_windows": check,
    }
    write_json(info, out.with_suffix(".json"))
    return info


def main(argv: list[str] | None = None) -> int:
    ap = parser("pipeline.tools.export", __doc__)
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
