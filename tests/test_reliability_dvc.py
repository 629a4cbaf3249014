"""DVC-level reliability (issue 17) on a copy of the tiny end-to-end repository: a bad
params.yaml stops `dvc repro` before any stage's outputs are removed."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
import yaml
from _e2e import dvc, e2e_repo

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    return e2e_repo(tmp_path_factory)


@pytest.fixture()
def repo(built, tmp_path) -> Path:
    """A private copy (git, DVC cache and every output) that a test may break."""
    dst = tmp_path / "repo"
    shutil.copytree(built.root, dst, symlinks=True)
    return dst


def _digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _edit(root: Path, edit) -> None:
    path = root / "params.yaml"
    params = yaml.safe_load(path.read_text())
    edit(params)
    path.write_text(yaml.safe_dump(params, sort_keys=False))


@pytest.mark.parametrize(
    "edit, keeps, message",
    [
        (lambda p: p["train"].update(lerning_rate=0.01), ["models", "dvclive"], "lerning_rate"),
        (lambda p: p["split"].update(val_fraction=1.5), ["processed/oversample"], "val_fraction"),
        (lambda p: p.update(trian={"max_epochs": 1}), ["models", "dvclive"], "trian"),
        (
            lambda p: p["evaluate"].update(bev_recording="no_such_recording"),
            ["models", "reports/pointnet"],
            "no_such_recording",
        ),
    ],
    ids=["train-typo", "val-fraction", "top-level-typo", "bev-recording"],
)
def test_bad_params_stop_repro_before_outputs_are_removed(repo, edit, keeps, message):
    before = {k: _digest(repo / k) for k in keeps}
    assert all(before.values())
    _edit(repo, edit)
    proc = dvc("repro", cwd=repo, check=False)
    log = proc.stdout + proc.stderr
    assert proc.returncode != 0, log
    assert message in log
    for k in keeps:
        assert _digest(repo / k) == before[k], f"{k} changed:\n{log[-3000:]}"


def test_valid_params_change_reruns_only_what_depends_on_them(repo):
    _edit(repo, lambda p: p["evaluate"].update(range_min_support=21))
    proc = dvc("repro", "--dry", cwd=repo)
    ran = {
        line.split("'")[1]
        for line in proc.stdout.splitlines()
        if line.startswith("Running stage")
    }
    assert "evaluate" in ran and "train" not in ran and "simulate" not in ran, proc.stdout
