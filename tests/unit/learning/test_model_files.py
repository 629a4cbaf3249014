"""Model directories from someone else run none of their code when loaded."""

import pickle

import numpy as np
import pytest
from builders.models import save_pointnet_dir
from builders.windows import window_meta

from pipeline.core.base.files import MANIFEST, write_manifest
from pipeline.core.base.params import RandomForestParams
from pipeline.core.learning.model_io import LazyModels, ModelDirError, load_model, save_baseline
from pipeline.core.learning.train_baselines import baseline_meta, fit_random_forest


class Payload:
    """Unpickling this object would run a command that leaves a marker file."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        import os

        return (os.system, (f"touch {self.marker}",))


def _rf_dir(tmp_path):
    rng = np.random.default_rng(0)
    rf = fit_random_forest(
        rng.standard_normal((200, 5)).astype(np.float32),
        rng.integers(0, 5, 200),
        RandomForestParams(n_estimators=3, max_depth=3),
    )
    d = tmp_path / "random_forest"
    save_baseline("random_forest", rf, baseline_meta("random_forest", window_meta(8), {}, {}), d)
    return d


def test_random_forest_round_trips_through_skops(tmp_path):
    d = _rf_dir(tmp_path)
    assert (d / "model.skops").is_file()
    proba = load_model(d).predict_proba(np.zeros((2, 8, 5), np.float32))
    assert proba.shape == (2, 8, 5) and np.allclose(proba.sum(-1), 1.0)


def test_lazy_models_check_every_directory_first_and_load_on_each_access(tmp_path):
    d = _rf_dir(tmp_path)
    models = LazyModels({"random_forest": d})
    assert list(models) == ["random_forest"] and len(models) == 1
    a, b = models["random_forest"], models["random_forest"]
    assert a is not b  # nothing kept: the caller decides how long a model lives
    x = np.zeros((1, 8, 5), np.float32)
    assert np.array_equal(a.predict_proba(x), b.predict_proba(x))
    (tmp_path / "empty").mkdir()
    with pytest.raises(ModelDirError, match="no meta.json"):
        LazyModels({"random_forest": d, "xgboost": tmp_path / "empty"})


def test_the_same_forest_gives_the_same_skops_bytes(tmp_path):
    """skops names files and tags objects by id(): two fits of the same forest, both alive
    (so their ids differ), dump to different bytes; saved, they are byte-identical."""
    import skops.io as sio

    rng = np.random.default_rng(1)
    x = rng.standard_normal((300, 5)).astype(np.float32)
    y = rng.integers(0, 5, 300)
    forests = [fit_random_forest(x, y, RandomForestParams(n_estimators=4)) for _ in range(2)]
    raw = [tmp_path / f"raw{i}.skops" for i in range(2)]
    for rf, path in zip(forests, raw):
        sio.dump(rf, path)
    assert raw[0].read_bytes() != raw[1].read_bytes()
    meta = baseline_meta("random_forest", window_meta(8), {}, {})
    dirs = [tmp_path / f"rf{i}" for i in range(2)]
    for rf, d in zip(forests, dirs):
        save_baseline("random_forest", rf, meta, d)
    assert (dirs[0] / "model.skops").read_bytes() == (dirs[1] / "model.skops").read_bytes()
    windows = rng.standard_normal((3, 8, 5)).astype(np.float32)
    got = load_model(dirs[0]).predict_proba(windows)
    want = forests[0].predict_proba(windows.reshape(-1, 5)).reshape(3, 8, -1)
    assert np.array_equal(got, want)


def test_pickle_payload_in_a_random_forest_file_is_refused_and_not_run(tmp_path):
    d = _rf_dir(tmp_path)
    marker = tmp_path / "ran"
    (d / "model.skops").write_bytes(pickle.dumps(Payload(marker)))
    with pytest.raises(ModelDirError, match=r"changed: \['model.skops'\]"):
        load_model(d)  # the manifest's sha256 refuses it first
    write_manifest(d, "train_baselines")  # a manifest that matches: the loader still refuses
    with pytest.raises(ModelDirError, match="not a skops model file"):
        load_model(d)
    assert not marker.exists()


def test_skops_file_with_an_unexpected_type_is_refused(tmp_path):
    import skops.io as sio

    d = _rf_dir(tmp_path)
    sio.dump({"model": Payload(tmp_path / "ran")}, d / "model.skops")
    write_manifest(d, "train_baselines")  # past the manifest: the loader's own allowlist
    with pytest.raises(ModelDirError, match="refuses to load types"):
        load_model(d)
    assert not (tmp_path / "ran").exists()


def test_pickle_payload_in_a_pointnet_checkpoint_is_refused_and_not_run(tmp_path):
    d = save_pointnet_dir(tmp_path / "pointnet", "no_tnet", [1.0] * 5, 8)
    marker = tmp_path / "ran"
    (d / "model.pt").write_bytes(pickle.dumps(Payload(marker)))
    write_manifest(d, "train")  # past the manifest: the weights-only load refuses it
    with pytest.raises(ModelDirError, match="weights-only load refused"):
        load_model(d)
    assert not marker.exists()


@pytest.mark.parametrize("kind", ["pointnet", "random_forest"])
def test_a_same_size_edit_of_the_weights_or_no_manifest_is_refused(tmp_path, kind):
    from pipeline.core.learning.model_io import read_meta

    if kind == "pointnet":
        d, weights = (
            save_pointnet_dir(tmp_path / "models" / "pointnet", "no_tnet", [1.0] * 5, 8),
            "model.pt",
        )
    else:
        d, weights = _rf_dir(tmp_path), "model.skops"
    f = d / weights
    b = bytearray(f.read_bytes())
    b[len(b) // 2] ^= 0x01  # one bit, the same size
    f.write_bytes(bytes(b))
    with pytest.raises(ModelDirError, match=rf"{d}: does not match .*changed: \['{weights}'\]"):
        load_model(d)
    with pytest.raises(ModelDirError, match=rf"changed: \['{weights}'\].*restore_outputs"):
        read_meta(d)  # export and LazyModels (evaluate) read through it
    (d / MANIFEST).unlink()
    with pytest.raises(ModelDirError) as e:
        load_model(d)
    msg = str(e.value)
    assert msg.startswith(f"{d}: no {MANIFEST}") and "\n" not in msg
    assert "dvc repro" in msg and "restore_outputs" in msg
    if kind == "pointnet":
        assert "`dvc repro train`" in msg  # models/pointnet: its stage named
