"""Model directories as the train stage writes them, and a loaded-model stand-in."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.core.base.files import write_json, write_manifest
from pipeline.core.base.schema import CLASS_NAMES, FEATURES

POINTS = 16  # small packed samples so that windows overflow and are split

LENGTH_MS = 200.0


def save_pointnet_dir(
    path: Path,
    variant: str,
    scale,
    points: int,
    seed: int = 0,
    precision: str = "fp32",
    length_ms: float = 200.0,
    tnet_head_std: float | None = None,
    features: tuple[str, ...] = FEATURES,
) -> Path:
    """A model directory as the train stage writes it (model.pt, meta.json and the manifest
    every reader checks them against; a test that edits a file rewrites it): random weights
    with non-trivial BatchNorm statistics (and TNet heads moved off the identity if asked),
    taking `features` (one scale each)."""
    import torch

    from pipeline.core.learning.model import build

    torch.manual_seed(seed)
    net = build(variant, in_channels=len(features))
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm1d):
            m.running_mean.normal_(0, 0.1)
            m.running_var.uniform_(0.5, 2.0)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.normal_(0, 0.1)
        if (
            tnet_head_std is not None
            and isinstance(m, torch.nn.Linear)
            and m.out_features in (25, 128 * 128)
        ):
            m.weight.data.normal_(0, tnet_head_std)
    path.mkdir(parents=True)
    torch.save(
        {
            "variant": variant,
            "in_channels": len(features),
            "num_classes": 5,
            "state_dict": net.state_dict(),
        },
        path / "model.pt",
    )
    write_json(
        {
            "name": path.name,
            "kind": variant,
            "class_names": list(CLASS_NAMES),
            "features": list(features),
            "scale": [float(s) for s in scale],
            "window": {"length_ms": length_ms, "points": points, "seed": 0},
            "precision": precision,
        },
        path / "meta.json",
    )
    write_manifest(path, "train")
    return path


class FakeLoadedModel:
    """LoadedModel stand-in whose per-point output depends on the whole sample (like
    PointNet's global feature), so a different packing would give different labels."""

    name, kind = "fake", "one_tnet"
    class_names = list(CLASS_NAMES)
    features = list(FEATURES)

    def __init__(self, scale=(20.0, 20.0, 10.0, 40.0, 5.0), points=POINTS):
        self.scale = np.asarray(scale, np.float32)
        self.window = {"length_ms": LENGTH_MS, "points": points, "seed": 0}
        rng = np.random.default_rng(7)
        self.w_point = rng.normal(size=(5, 5)).astype(np.float32)
        self.w_global = rng.normal(size=(5, 5)).astype(np.float32)
        self.calls = 0

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        self.calls += 1
        z = x @ self.w_point + (x.max(axis=1, keepdims=True) @ self.w_global)
        z = np.exp(z - z.max(axis=-1, keepdims=True))
        return (z / z.sum(axis=-1, keepdims=True)).astype(np.float32)
