"""pipeline.tools.export: ONNX with a dynamic batch axis, checked against PyTorch with
onnxruntime."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch
from builders.models import save_pointnet_dir

from pipeline.core.base.files import write_manifest
from pipeline.core.base.schema import CLASS_NAMES, FEATURES
from pipeline.core.dataset.shards import ShardedInputs, SplitShards
from pipeline.core.learning.model import build
from pipeline.tools import export as E

POINTS = 256
SCALE = [60.0, 40.0, 15.0, 45.0, 8.0]
REAL_WINDOWS = Path("processed/windows/val")


def save_model_dir(path: Path, variant: str, seed: int = 0) -> Path:
    """A model directory as the train stage writes it, TNet heads away from the identity."""
    return save_pointnet_dir(path, variant, SCALE, POINTS, seed=seed, tnet_head_std=1e-3)


def windows_to_check(n: int = 48) -> tuple[str, np.ndarray]:
    """Real validation windows when the dataset exists, else synthetic packed-like windows
    (few distinct returns repeated by Algorithm 1's cycle, doppler mostly exactly 0)."""
    if (REAL_WINDOWS / "index.json").is_file():
        return "real", ShardedInputs(SplitShards(REAL_WINDOWS))[:n]
    rng = np.random.default_rng(5)
    base = E.random_windows(n, 7, seed=6)
    counts = rng.integers(1, 8, n)
    idx = np.arange(POINTS)[None, :] % counts[:, None]
    return "synthetic", np.take_along_axis(base, idx[:, :, None], axis=1)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("export")
    model_dir = save_model_dir(root / "models" / "one_tnet", "one_tnet")
    rc = E.main(["--model", str(model_dir), "--format", "onnx", "--out", str(root / "m.onnx")])
    assert rc == 0
    module, _ = E.torch_module(model_dir)
    return root / "m.onnx", module


def test_onnx_has_a_dynamic_batch_axis(exported):
    path, _ = exported
    graph = onnx.load(str(path)).graph
    (inp,), (out,) = graph.input, graph.output
    dims = [d.dim_param or d.dim_value for d in inp.type.tensor_type.shape.dim]
    assert (inp.name, out.name) == (E.INPUT_NAME, E.OUTPUT_NAME)
    assert isinstance(dims[0], str) and dims[1:] == [POINTS, 5]
    info = json.loads(path.with_suffix(".json").read_text())
    assert info["scale"] == SCALE and info["class_names"] == list(CLASS_NAMES)
    assert info["check_random_windows"]["max_abs_logit_diff"] <= 1e-4


def test_export_writes_the_input_contract_with_a_reference_implementation(exported):
    """names, order, scales and how to compute each input, beside the model."""
    from pipeline.core.dataset.features import FEATURE_HOW, input_contract

    path, _ = exported
    c = json.loads(path.with_suffix(".json").read_text())["input_contract"]
    assert c["order"] == list(FEATURES) and [i["index"] for i in c["inputs"]] == list(range(5))
    assert [i["scale"] for i in c["inputs"]] == SCALE and not c["needs_pose"]
    assert "derived_features" in c["reference_implementation"]
    seven = input_contract(list(FEATURES) + ["height", "revisits"], [1.0] * 7)
    assert seven["needs_pose"] and [i["name"] for i in seven["inputs"]][5:] == [
        "height",
        "revisits",
    ]
    assert all(i["how"] != "?" for i in seven["inputs"]) and set(FEATURE_HOW) >= set(seven["order"])


@pytest.mark.parametrize("batch", [1, 5, 64])
def test_onnxruntime_matches_pytorch_on_random_windows(exported, batch):
    path, module = exported
    got = E.compare(module, E.onnx_session(path), E.random_windows(batch, POINTS, seed=batch))
    assert got["max_abs_logit_diff"] <= 1e-4
    assert got["argmax_equal_fraction"] == 1.0


def test_onnxruntime_matches_pytorch_on_dataset_windows(exported):
    path, module = exported
    kind, x = windows_to_check()
    got = E.compare(module, E.onnx_session(path), x)
    assert got["samples"] == x.shape[0], kind
    assert got["max_abs_logit_diff"] <= 1e-4, kind
    assert got["argmax_equal_fraction"] == 1.0, kind


@pytest.mark.parametrize("variant", ["pointnet", "no_tnet"])
def test_inference_forward_is_the_same_function(variant):
    torch.manual_seed(1)
    net = build(variant).eval()
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.normal_(0, 0.5)
            m.running_var.uniform_(0.3, 3.0)
    x = torch.from_numpy(E.random_windows(6, 64, seed=2))
    with torch.inference_mode():
        ref = net(x)
        for chunk in (None, 4):
            fast = E.InferencePointNet(net, torch.float32, chunk_samples=chunk)
            assert torch.allclose(fast(x), ref, atol=1e-4)
        bf16 = E.InferencePointNet(net, torch.bfloat16)(x)
    assert (bf16.argmax(-1) == ref.argmax(-1)).float().mean() > 0.95
    assert float((bf16 - ref).abs().max()) < 0.05 * max(1.0, float(ref.abs().max()))


def test_baselines_and_non_models_are_refused_clearly(tmp_path, capsys):
    rf = tmp_path / "random_forest"
    rf.mkdir()
    (rf / "model.skops").write_bytes(b"")
    (rf / "meta.json").write_text(
        json.dumps(
            {
                "name": "random_forest",
                "kind": "random_forest",
                "class_names": list(CLASS_NAMES),
                "features": list(FEATURES),
                "scale": SCALE,
                "window": {"length_ms": 200.0, "points": POINTS, "seed": 0},
            }
        )
    )
    write_manifest(rf, "train_baselines")
    with pytest.raises(E.ExportError, match="PointNet variants only"):
        E.run(rf)
    assert E.main(["--model", str(tmp_path / "nowhere")]) == 2
    assert "not a model directory" in capsys.readouterr().err
    assert not list(tmp_path.glob("**/*.onnx"))
