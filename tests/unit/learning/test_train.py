import json

import numpy as np
import pytest
import torch
import yaml
from builders.windows import toy_windows, window_meta

from pipeline.core.base import paths
from pipeline.core.base.files import write_manifest
from pipeline.core.base.params import TrainParams
from pipeline.core.base.schema import CLASS_NAMES, FEATURES
from pipeline.core.dataset.samples import Samples, load_samples, write_window_meta
from pipeline.core.dataset.shards import write_split
from pipeline.core.learning.model_io import ModelDirError, load_model, save_pointnet
from pipeline.core.learning.train import class_weights
from pipeline.stages import train as T


def samples(seed=0, n=48, p=32):
    f, y, _ = toy_windows(n, p, seed)
    return Samples(f, y.astype(np.int64))


def test_loss_falls_on_separable_toy_set():
    p = TrainParams(
        model="one_tnet",
        max_epochs=4,
        patience=4,
        batch_size=16,
        precision="fp32",
        lr=3e-3,
        threads=1,
        compile=False,
    )
    r = T.fit(samples(0), samples(1), p, progress=False)
    losses = [h["train_loss"] for h in r.history]
    assert losses[-1] < 0.7 * losses[0], losses
    assert r.history[-1]["val_accuracy"] > 0.6
    assert 1 <= r.best_epoch <= len(r.history)
    assert r.model.runs_distinct_points  # the train stage's per-point layers: distinct rows


def test_training_is_deterministic_and_keeps_best_epoch():
    p = TrainParams(
        model="no_tnet",
        max_epochs=2,
        patience=2,
        batch_size=16,
        precision="bf16",
        threads=1,
        compile=False,
    )
    a = T.fit(samples(0, n=20, p=16), samples(1, n=8, p=16), p, progress=False)
    b = T.fit(samples(0, n=20, p=16), samples(1, n=8, p=16), p, progress=False)
    for k, v in a.model.state_dict().items():
        assert torch.equal(v, b.model.state_dict()[k]), k
    best = min(range(len(a.history)), key=lambda i: a.history[i]["val_loss"]) + 1
    assert a.best_epoch == best


def test_early_stopping_with_patience():
    # lr so high that validation loss cannot keep improving for long
    p = TrainParams(
        model="no_tnet", max_epochs=30, patience=1, batch_size=8, lr=0.5, threads=1, compile=False
    )
    r = T.fit(samples(0, n=16, p=8), samples(1, n=8, p=8), p, progress=False)
    assert r.stopped_early and len(r.history) < 30
    assert len(r.history) - r.best_epoch == 1


def test_class_weights():
    y = np.array([0] * 90 + [1] * 10)
    assert np.allclose(class_weights(y, "none"), 1.0)
    w = class_weights(y, "inverse")
    assert w[1] / w[0] == pytest.approx(9.0)
    assert class_weights(y, "inverse_sqrt")[1] / class_weights(y, "inverse_sqrt")[
        0
    ] == pytest.approx(3.0)
    assert w[:2].mean() == pytest.approx(1.0) and np.allclose(w[2:], 1.0)
    with pytest.raises(ValueError, match="unknown mode"):
        class_weights(y, "balanced")


def write_windows(root, n_train=40, n_val=12, p=32):
    d = root / "processed" / "windows"
    d.mkdir(parents=True)
    for name, n, seed in (("train", n_train, 0), ("val", n_val, 1)):
        f, y, pi = toy_windows(n, p, seed)
        write_split(
            d / name,
            dict(
                features=f,
                labels=y,
                point_index=pi,
                copy=np.zeros(n, np.int32),
                recording=np.array(["r"] * n),
                window=np.arange(n, dtype=np.int64),
            ),
            16,  # several shards: batches gather across them
        )
    write_window_meta(window_meta(p, (50.0, 50.0, 10.0, 30.0, 20.0)), root / paths.WINDOWS_META)
    write_manifest(d, "window")  # what the window stage leaves: a complete folder output


def test_stage_main_writes_model_dir_and_dvclive_without_touching_dvc_yaml(tmp_path, monkeypatch):
    write_windows(tmp_path)
    params = {
        "window": {"length_ms": 200.0, "points": 32, "seed": 0},
        "train": {
            "model": "one_tnet",
            "max_epochs": 2,
            "patience": 2,
            "batch_size": 16,
            "threads": 1,
        },
    }
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params))
    (tmp_path / "dvc.yaml").write_text("stages: {}\n")
    monkeypatch.chdir(tmp_path)
    T.main([])
    assert (tmp_path / "dvc.yaml").read_text() == "stages: {}\n"
    assert not (tmp_path / "dvclive" / "train" / "dvc.yaml").exists()
    metrics = json.loads((tmp_path / "dvclive/train/metrics.json").read_text())
    assert set(metrics["val"]) >= {"loss", "accuracy", "macro_f1"}
    assert metrics["best"]["epoch"] in (1, 2)
    assert (tmp_path / "dvclive/train/plots/metrics/val/loss.tsv").is_file()

    meta = json.loads((tmp_path / "models/pointnet/meta.json").read_text())
    assert meta["name"] == "pointnet" and meta["kind"] == "one_tnet"
    assert meta["class_names"] == list(CLASS_NAMES) and meta["features"] == list(FEATURES)
    assert meta["scale"] == [50.0, 50.0, 10.0, 30.0, 20.0]
    assert meta["window"] == {"length_ms": 200.0, "points": 32, "seed": 0}

    # model_io round trip: the loaded model predicts like the trained one
    m = load_model(tmp_path / "models/pointnet", precision="fp32")
    assert (m.name, m.kind, m.window["points"]) == ("pointnet", "one_tnet", 32)
    assert m.scale.shape == (5,)
    f, _, _ = toy_windows(5, 32, 7)
    proba = m.predict_proba(f)
    assert proba.shape == (5, 32, 5) and proba.dtype == np.float32
    assert np.allclose(proba.sum(-1), 1.0, atol=1e-5)
    ckpt = torch.load(tmp_path / "models/pointnet/model.pt", weights_only=True)
    from pipeline.core.learning.model import build

    net = build("one_tnet")
    net.load_state_dict(ckpt["state_dict"])
    with torch.no_grad():
        ref = torch.softmax(net.eval()(torch.from_numpy(f)), -1).numpy()
    assert np.allclose(proba, ref, atol=1e-5)
    assert m.predict_proba(np.zeros((0, 32, 5), np.float32)).shape == (0, 32, 5)


def test_load_model_rejects_non_model_dirs(tmp_path):
    with pytest.raises(ModelDirError, match="not a model directory"):
        load_model(tmp_path)
    with pytest.raises(ModelDirError, match="no such directory"):
        load_model(tmp_path / "nope")
    (tmp_path / "meta.json").write_text(json.dumps({"name": "x"}))
    with pytest.raises(ModelDirError, match="no _manifest.json"):
        load_model(tmp_path)
    write_manifest(tmp_path, "train")  # past the manifest: meta.json's own check
    with pytest.raises(ModelDirError, match="missing keys"):
        load_model(tmp_path)


def test_load_samples_is_loud(tmp_path):
    write_split(
        tmp_path / "bad",
        {"features": np.zeros((2, 4, 3), np.float32), "labels": np.zeros((2, 4), np.int8)},
        8,
    )
    with pytest.raises(ValueError, match=r"bad: features must be \(N, P, 5\)"):
        load_samples(tmp_path / "bad")
    write_split(
        tmp_path / "lab",
        {"features": np.zeros((2, 4, 5), np.float32), "labels": np.full((2, 4), 7, np.int8)},
        8,
    )
    with pytest.raises(ValueError, match="labels outside"):
        load_samples(tmp_path / "lab")
    f = np.zeros((3, 4, 5), np.float32)
    f[2, 1, 4] = np.nan
    write_split(tmp_path / "nan", {"features": f, "labels": np.zeros((3, 4), np.int8)}, 2)
    with pytest.raises(
        ValueError, match="non-finite feature at sample 2, point 1, feature doppler"
    ):
        load_samples(tmp_path / "nan")
    with pytest.raises(FileNotFoundError, match="index.json: missing"):
        load_samples(tmp_path)


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_predict_proba_does_not_depend_on_batching(tmp_path, precision):
    r = T.fit(
        samples(0, n=8, p=16),
        samples(1, n=4, p=16),
        TrainParams(model="no_tnet", max_epochs=1, batch_size=4, threads=1, compile=False),
        progress=False,
    )
    save_pointnet(
        r.model,
        TrainParams(model="no_tnet", precision=precision),
        window_meta(16),
        tmp_path / "m",
        {"train_samples": 8, "val_samples": 4},
    )
    m = load_model(tmp_path / "m", precision=precision, batch_size=8)
    assert m.module is not None and m.meta["precision"] == precision
    assert m._predict.precision == precision
    f, _, _ = toy_windows(11, 16, 3)
    whole = m.predict_proba(f)
    parts = np.concatenate([m.predict_proba(f[i : i + 3]) for i in range(0, 11, 3)])
    assert np.array_equal(whole, parts)


def test_short_runs_are_not_compiled(capsys):
    """compile: true, but 2 epochs x 2 batches cannot earn a compilation back: eager."""
    from pipeline.core.learning.train import COMPILE_MIN_STEPS

    p = TrainParams(model="no_tnet", max_epochs=2, batch_size=8, threads=1, compile=True)
    r = T.fit(samples(0, n=16, p=8), samples(1, n=8, p=8), p, progress=True)
    assert 2 * 2 < COMPILE_MIN_STEPS
    assert all(h["compiled"] == 0.0 and h["compile_s"] == 0.0 for h in r.history)
    assert "running eagerly" in capsys.readouterr().out


@pytest.mark.parametrize("sampling", ["none", "inverse"])
def test_training_streamed_from_shards_equals_training_in_memory(tmp_path, sampling):
    """The streaming source (core.dataset.shards.ShardedInputs, batches gathered across several
    shards, extra channels picked per batch) trains the very same model as the arrays."""
    from pipeline.core.dataset.features import select_inputs
    from pipeline.core.dataset.samples import load_samples

    feats = ("x", "y", "z", "power", "doppler", "height")
    sets = {}
    for name, n, seed in (("train", 40, 0), ("val", 12, 1)):
        f, y, pi = toy_windows(n, 16, seed)
        extra = np.random.default_rng(seed + 7).standard_normal((n, 16, 4)).astype(np.float32)
        rec = np.array(["a"] * (n // 2) + ["b"] * (n - n // 2))
        write_split(
            tmp_path / name,
            {"features": f, "extra": extra, "labels": y, "point_index": pi, "recording": rec},
            6,
        )
        sets[name] = Samples(select_inputs(f, extra, feats), y.astype(np.int64), names=feats)
    p = TrainParams(
        model="one_tnet", max_epochs=2, batch_size=8, threads=1, compile=False, sampling=sampling
    )
    streamed = {n: load_samples(tmp_path / n) for n in ("train", "val")}
    for s in streamed.values():
        s.select(feats, (1.0,) * len(feats))
        assert len(s.shards.names) >= 2 and s.features.shape == (s.labels.shape[0], 16, 6)
    a = T.fit(sets["train"], sets["val"], p, progress=False)
    b = T.fit(streamed["train"], streamed["val"], p, progress=False)
    assert [r["val_loss"] for r in a.history] == [r["val_loss"] for r in b.history]
    sa, sb = a.model.state_dict(), b.model.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
