"""Load any trained model directory (PointNet or a point-wise baseline) behind one interface.

    m = load_model("models/pointnet")
    proba = m.predict_proba(features_scaled)   # (N, P, 5) float32 -> (N, P, C) float32

Every model directory holds meta.json (name, kind, class_names, features, scale, window) and
its weights: model.pt (PointNet variants, loaded weights-only), model.skops (random_forest,
loaded with an explicit type allowlist) or model.ubj (xgboost). Loading a directory someone
else wrote runs none of their code: no pickle anywhere.
"""

from __future__ import annotations

import re
import zipfile
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.core.base.files import (
    MANIFEST,
    atomic_file,
    check_complete,
    output_dir,
    stage_for,
    write_json,
)
from pipeline.core.base.names import name_problem
from pipeline.core.base.params import TrainParams, train_params_dump
from pipeline.core.base.paths import INPUT_RANGES_FILE
from pipeline.core.base.registry import BASELINE_KIND, POINTNET_VARIANTS, WEIGHTS_FILE
from pipeline.core.base.schema import CLASS_NAMES, FEATURES
from pipeline.core.base.yaml_safe import loads_json
from pipeline.core.dataset.features import inputs_needed, resolve_features
from pipeline.core.dataset.samples import WindowMeta

# The only types a Random Forest file may hold beyond skops' defaults.
RANDOM_FOREST_TYPES = ["sklearn.tree._tree.Tree"]
META_KEYS = ("name", "kind", "class_names", "features", "scale", "window")


class ModelDirError(ValueError):
    """The path is not a model directory written by train / train_baselines."""


@dataclass
class LoadedModel:
    name: str
    kind: str
    class_names: list[str]
    features: list[str]
    scale: np.ndarray
    window: dict
    meta: dict
    _predict: Callable[[np.ndarray], np.ndarray] = field(repr=False)
    # PointNet only: the torch module (eval, fp32, forward (B, P, 5) -> logits (B, P, C))
    module: object | None = field(default=None, repr=False)
    path: Path | None = field(default=None, repr=False)  # the model directory

    def predict_proba(self, features_scaled: np.ndarray) -> np.ndarray:
        """Class probabilities (N, P, C) float32 for scaled features (N, P, 5)."""
        x = np.asarray(features_scaled, dtype=np.float32)
        if x.ndim != 3 or x.shape[2] != len(self.features):
            raise ValueError(
                f"model {self.name!r}: features must be (N, P, {len(self.features)}), got {x.shape}"
            )
        n, p, _ = x.shape
        if n == 0:
            return np.zeros((0, p, len(self.class_names)), np.float32)
        proba = self._predict(x)
        return proba.reshape(n, p, len(self.class_names)).astype(np.float32, copy=False)


def _remake_hint(path: Path) -> str:
    stage = stage_for(path) or "train` or `train_baselines"
    return (
        f"retrain it (`dvc repro {stage}`) or put back the trained one "
        "(`python -m pipeline.tools.restore_outputs`)"
    )


def read_meta(path: Path) -> dict:
    """The checked meta.json of model directory ``path``; refused (ModelDirError naming the
    file) unless its manifest lists every file with its sha256."""
    if not path.is_dir():
        raise ModelDirError(f"{path}: not a model directory (no such directory)")
    mp = path / "meta.json"
    if not mp.is_file():
        raise ModelDirError(
            f"{path}: not a model directory (no meta.json; expected the output "
            "of the train or train_baselines stage, e.g. models/pointnet)"
        )
    # Only the manifest proves the weights are the ones the stage wrote (sha256 of every
    # file): a folder without one (interrupted, hand-made, copied without it) is refused.
    if not (path / MANIFEST).is_file():
        raise ModelDirError(
            f"{path}: no {MANIFEST}, so its weights cannot be checked: not a complete model "
            f"directory; {_remake_hint(path)}"
        )
    try:
        check_complete(path)
    except ValueError as exc:
        raise ModelDirError(
            f"{exc}, or put back the trained one (`python -m pipeline.tools.restore_outputs`)"
        ) from None
    try:
        meta = loads_json(mp.read_bytes(), str(mp))
    except ValueError as exc:
        raise ModelDirError(str(exc)) from None
    if not isinstance(meta, dict):
        raise ModelDirError(f"{mp}: expected a JSON object")
    missing = [k for k in META_KEYS if k not in meta]
    if missing:
        raise ModelDirError(f"{mp}: missing keys {missing}")
    if list(meta["class_names"]) != list(CLASS_NAMES):
        raise ModelDirError(
            f"{mp}: `class_names`: expected {list(CLASS_NAMES)}, got {meta['class_names']!r}"
        )
    problem = name_problem(meta["name"])  # names exports/<name>.onnx, reports/<name>/
    if problem:
        raise ModelDirError(f"{mp}: `name`: model name {meta['name']!r} {problem}")
    try:
        feats = resolve_features(list(meta["features"]))
    except ValueError as exc:
        raise ModelDirError(f"{mp}: features: {exc}") from None
    if len(meta["scale"]) != len(feats):
        raise ModelDirError(f"{mp}: scale must have {len(feats)} values (one per feature)")
    if not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v > 0
        for v in meta["scale"]
    ):
        raise ModelDirError(f"{mp}: `scale`: every value must be a finite number > 0")
    w = meta["window"]
    if not (
        isinstance(w, dict)
        and type(w.get("points")) is int
        and w["points"] >= 1
        and isinstance(w.get("length_ms"), (int, float))
        and np.isfinite(w["length_ms"])
        and w["length_ms"] > 0
    ):
        raise ModelDirError(
            f"{mp}: `window`: expected points (an integer >= 1) and length_ms (a finite "
            f"number > 0), got {w!r}"
        )
    if meta["kind"] not in WEIGHTS_FILE:
        raise ModelDirError(
            f"{mp}: unknown kind {meta['kind']!r}; expected one of {list(WEIGHTS_FILE)}"
        )
    weights = path / WEIGHTS_FILE[meta["kind"]]
    if not weights.is_file():
        raise ModelDirError(
            f"{path}: meta.json says kind {meta['kind']!r} but {weights.name} is missing"
        )
    return meta


def load_random_forest(path: Path):
    """A Random Forest from a skops file; any type outside the allowlist is refused."""
    import skops.io as sio

    try:
        untrusted = sio.get_untrusted_types(file=path)
    except Exception as exc:  # noqa: BLE001 - skops raises zip, JSON and key errors alike
        raise ModelDirError(f"{path}: not a skops model file ({exc})") from None
    unexpected = sorted(set(untrusted) - set(RANDOM_FOREST_TYPES))
    if unexpected:
        raise ModelDirError(
            f"{path}: refuses to load types {unexpected} (a Random Forest holds only "
            f"scikit-learn trees); the file was not written by train_baselines"
        )
    return sio.load(path, trusted=RANDOM_FOREST_TYPES)


# skops names each array file, and tags each object (`__id__`), with the object's id() (a
# memory address), and stamps the zip with the time: the same forest gave other bytes on
# every run, so a fresh clone's `dvc repro` changed dvc.lock and the reports that hash it.
_SKOPS_ID = re.compile(rb'"__id__": (\d+)|"(\d+)\.npy"')


def canonical_skops(path: str | Path) -> None:
    """Rewrite a skops file so the same model gives the same bytes: the ids renumbered in the
    order schema.json first names them (equal ids stay equal: skops' sharing is kept), the
    files in that order, fixed timestamps. The loader finds every file through schema.json."""
    path = Path(path)
    with zipfile.ZipFile(path) as src:
        schema = src.read("schema.json")
        order: dict[bytes, int] = {}
        for m in _SKOPS_ID.finditer(schema):
            order.setdefault(m.group(1) or m.group(2), len(order))

        def renumber(m: re.Match) -> bytes:
            if m.group(1) is not None:
                return b'"__id__": %d' % order[m.group(1)]
            return b'"%d.npy"' % order[m.group(2)]

        files = {n for n in src.namelist() if n != "schema.json"}
        named = {f"{k.decode()}.npy" for k in order} & files
        if named != files:
            raise ModelDirError(
                f"{path}: skops files {sorted(files - named)[:3]} not in schema.json"
            )
        arrays = sorted(files, key=lambda n: order[n[:-4].encode()])
        with atomic_file(path) as tmp, zipfile.ZipFile(tmp, "w", allowZip64=True) as dst:
            for old in ["schema.json", *arrays]:
                new = old if old == "schema.json" else f"{order[old[:-4].encode()]}.npy"
                info = zipfile.ZipInfo(new, date_time=(1980, 1, 1, 0, 0, 0))
                info.external_attr = 0o644 << 16
                info.compress_type = src.getinfo(old).compress_type
                data = _SKOPS_ID.sub(renumber, schema) if old == "schema.json" else src.read(old)
                dst.writestr(info, data)


def save_baseline(
    name: str, model, meta: dict, out_dir: str | Path, input_ranges: dict | None = None
) -> None:
    """Write models/<baseline>: the weights (skops or UBJSON: no pickle) and meta.json (with
    `needs`, the inputs it needs), and input_ranges.json (core.learning.input_ranges) when given.
    The weights' format follows meta.json's `kind` (random_forest_paper is a random_forest)."""
    if name not in BASELINE_KIND:
        raise ValueError(f"unknown baseline {name!r}; expected one of {list(BASELINE_KIND)}")
    kind = meta.get("kind", name)
    if kind != BASELINE_KIND[name]:
        raise ValueError(f"baseline {name!r} is a {BASELINE_KIND[name]!r}, meta.json says {kind!r}")
    with output_dir(out_dir, "train_baselines") as out:
        weights = out / WEIGHTS_FILE[kind]
        if kind == "random_forest":
            import skops.io as sio

            sio.dump(model, weights)
            canonical_skops(weights)
        else:
            model.save_model(weights)
        write_json({**meta, "needs": inputs_needed(meta["features"])}, out / "meta.json")
        if input_ranges is not None:
            write_json(input_ranges, out / INPUT_RANGES_FILE)


def load_pointnet_module(path: str | Path):
    """The trained torch module of a PointNet model dir (eval mode, fp32, on the CPU)."""
    import torch

    from pipeline.core.learning.model import build

    path = Path(path)
    try:  # weights only: a pickled object in the file is refused, never run
        ckpt = torch.load(path / "model.pt", map_location="cpu", weights_only=True)
        variant, in_ch, n_cls = ckpt["variant"], ckpt["in_channels"], ckpt["num_classes"]
    except Exception as exc:  # noqa: BLE001 - UnpicklingError, zip and key errors alike
        raise ModelDirError(
            f"{path / 'model.pt'}: not a PointNet checkpoint written by train "
            f"(weights-only load refused it: {str(exc).splitlines()[0]})"
        ) from None
    try:
        model = build(variant, in_ch, n_cls)
        model.load_state_dict(ckpt["state_dict"])
    except Exception as exc:  # noqa: BLE001 - an unknown variant, a state dict of other shapes
        raise ModelDirError(
            f"{path / 'model.pt'}: not a PointNet checkpoint written by train "
            f"({type(exc).__name__}: {' '.join(str(exc).split())[:200]})"
        ) from None
    return ckpt["variant"], model.eval()


def _pointnet_predict(
    path: Path, meta: dict, precision: str | None, batch_size: int, threads: int | None
):
    """The deployment forward (pipeline.core.learning.deploy.InferencePointNet) of a model dir.

    Every sample runs on its own, on its distinct points only (the same kernels and
    summation order whatever the caller's batching), so its probabilities do not depend on
    which other samples share the call and no padding or repeated point is computed.
    Precision: fp32 unless ``precision`` asks for ``bf16`` or ``auto`` (bf16 only on
    native-bf16 hardware). ``batch_size`` is kept for the interface (no longer used).
    """
    import torch

    from pipeline.core.learning.deploy import InferencePointNet
    from pipeline.core.learning.runtime import keep_freed_memory, resolve_precision, set_threads

    keep_freed_memory()
    set_threads(threads)
    variant, model = load_pointnet_module(path)
    if variant != meta["kind"]:
        raise ModelDirError(
            f"{path}: model.pt holds variant {variant!r}, meta.json says {meta['kind']!r}"
        )
    if model.in_channels != len(meta["features"]):
        raise ModelDirError(
            f"{path}: model.pt takes {model.in_channels} inputs, meta.json lists "
            f"{len(meta['features'])} features"
        )
    # fp32 unless asked, whatever the training precision (the weights are fp32 either way):
    # each sample runs on its own few dozen distinct points, where bf16's AMX kernels are
    # slower and oneDNN builds and caches one for every new row count. Measured on paper's
    # bf16-trained model on an AMX CPU: 1.9-2.0 against 2.7-3.0 ms a sample, and +0.005
    # against +0.9 GB resident over the first 13 validation shards.
    prec = resolve_precision(precision or "fp32")
    dtype = torch.bfloat16 if prec == "bf16" else torch.float32
    deploy = InferencePointNet(model, dtype, chunk_samples=1)

    def predict(x: np.ndarray) -> np.ndarray:
        n = x.shape[0]
        out = np.empty((n, x.shape[1], model.num_classes), np.float32)
        with torch.inference_mode():
            for i in range(n):
                # A packed window repeats returns to fill its points (Algorithm 1: ~94 distinct
                # of 256 in a typical window). PointNet's outputs are per point plus a max over
                # the points, and a max over a multiset equals the max over its set, so the
                # distinct points give every point's logits exactly: the same function on a
                # ~2.7x smaller matrix (tests/unit/learning/test_fast_paths.py checks it).
                u, inv = np.unique(x[i], axis=0, return_inverse=True)
                logits = deploy(torch.from_numpy(np.ascontiguousarray(u))[None])[0]
                out[i] = torch.softmax(logits, dim=-1).numpy()[inv.reshape(-1)]
        return out

    predict.precision = prec  # type: ignore[attr-defined]
    return predict, model


def _baseline_predict(
    path: Path, kind: str, n_classes: int, chunk: int = 1 << 20
) -> Callable[[np.ndarray], np.ndarray]:
    if kind == "random_forest":
        rf = load_random_forest(path / WEIGHTS_FILE[kind])

        def point_proba(x2: np.ndarray) -> np.ndarray:
            # columns of classes seen in training, mapped into the full class list
            out = np.zeros((x2.shape[0], n_classes), np.float32)
            out[:, rf.classes_.astype(int)] = rf.predict_proba(x2)
            return out
    else:
        import xgboost as xgb

        booster = xgb.Booster()
        booster.load_model(path / WEIGHTS_FILE[kind])

        def point_proba(x2: np.ndarray) -> np.ndarray:
            return booster.inplace_predict(x2).astype(np.float32).reshape(x2.shape[0], n_classes)

    def predict(x: np.ndarray) -> np.ndarray:
        # A point-wise model gives a row the same probabilities wherever it stands, and a
        # packed window repeats its returns to fill the slots (Algorithm 1): each distinct
        # row (bytes) is predicted once and the result gathered back, about 2.7x fewer rows.
        x2 = np.ascontiguousarray(x.reshape(-1, x.shape[2]))
        rows = x2.view(np.dtype((np.void, x2.dtype.itemsize * x2.shape[1]))).ravel()
        _, first, inv = np.unique(rows, return_index=True, return_inverse=True)
        u = x2[first]
        proba = np.concatenate([point_proba(u[i : i + chunk]) for i in range(0, u.shape[0], chunk)])
        return proba[inv.reshape(-1)]

    return predict


def load_model(
    path: str | Path, precision: str | None = None, batch_size: int = 64, threads: int | None = None
) -> LoadedModel:
    """Load models/<name>/ (PointNet variant, random_forest or xgboost).

    precision: PointNet inference precision (auto|bf16|fp32); default fp32, also for a model
    trained in bf16 (per-sample inference is faster and flat in memory in fp32, measured).
    batch_size: kept for compatibility; each PointNet sample runs on its own (its distinct
    points), so a sample's probabilities do not depend on the caller's batching.
    """
    path = Path(path)
    meta = read_meta(path)
    kind = meta["kind"]
    module = None
    if kind in POINTNET_VARIANTS:
        predict, module = _pointnet_predict(path, meta, precision, batch_size, threads)
    else:
        predict = _baseline_predict(path, kind, len(meta["class_names"]))
    return LoadedModel(
        name=meta["name"],
        kind=kind,
        class_names=list(meta["class_names"]),
        features=list(meta["features"]),
        scale=np.asarray(meta["scale"], dtype=np.float64),
        window=dict(meta["window"]),
        meta=meta,
        _predict=predict,
        module=module,
        path=path,
    )


class LazyModels(Mapping):
    """Model directories by name (meta.json checked now), each model loaded when it is asked
    for and not kept: a caller that scores one model at a time holds one in memory (x10's
    Random Forest alone is ~0.6 GB resident)."""

    def __init__(self, dirs: dict[str, Path]) -> None:
        self.dirs = {name: Path(d) for name, d in dirs.items()}
        for d in self.dirs.values():
            read_meta(d)

    def __getitem__(self, name: str) -> LoadedModel:
        return load_model(self.dirs[name])

    def __iter__(self) -> Iterator[str]:
        return iter(self.dirs)

    def __len__(self) -> int:
        return len(self.dirs)


__all__ = [
    "LazyModels",
    "LoadedModel",
    "ModelDirError",
    "load_model",
    "load_pointnet_module",
    "read_meta",
]


def save_pointnet(
    model,
    p: TrainParams,
    meta: WindowMeta,
    out_dir: str | Path,
    summary: dict,
    features: tuple[str, ...] = FEATURES,
    scale: list[float] | None = None,
    name: str = "pointnet",
    input_ranges: dict | None = None,
    fallback: str | None = None,
) -> None:
    """Write models/<name> (models/pointnet): model.pt (weights only), meta.json (what it needs
    to run: `needs`, and `fallback`, the sibling model directory on the pose-free inputs that
    predict uses for a recording without a flight log) and input_ranges.json
    (core.learning.input_ranges).
    """
    import torch

    from pipeline.core.learning.model import count_params

    with output_dir(out_dir, "train") as out:
        torch.save(
            {
                "variant": p.model,
                "in_channels": model.in_channels,
                "num_classes": model.num_classes,
                "state_dict": {
                    k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()
                },
            },
            out / "model.pt",
        )
        write_json(
            {
                "name": name,
                "kind": p.model,
                "class_names": list(CLASS_NAMES),
                "features": list(features),
                "scale": [float(s) for s in (meta.scale if scale is None else scale)],
                "window": meta.window(),
                "power_kind": meta.power_kind,
                "precision": p.precision,
                "parameters": count_params(model),
                **summary,
                "train_params": train_params_dump(p),
                "needs": inputs_needed(features),
                **({"fallback": fallback} if fallback else {}),
            },
            out / "meta.json",
        )
        if input_ranges is not None:
            write_json(input_ranges, out / INPUT_RANGES_FILE)
