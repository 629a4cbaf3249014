"""DVC-level reliability on a copy of the tiny end-to-end repository: a bad
params.yaml stops `dvc repro` before any stage's outputs are removed."""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
import yaml
from builders.e2e import dvc, e2e_repo, private_copy

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    """A git copy of the repository with every output built and committed: the tiny
    end-to-end repository (tests/builders/e2e.py, built once per session; tests copy it).

    RADAR_RELIABILITY_REPO=<such a repository> uses that one instead."""
    import os

    reuse = os.environ.get("RADAR_RELIABILITY_REPO")
    return Path(reuse) if reuse else e2e_repo(tmp_path_factory).root


@pytest.fixture()
def repo(built, tmp_path) -> Path:
    """A private copy (git, DVC cache and every output) that a test may break."""
    return private_copy(built, tmp_path / "repo")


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
        (lambda p: p["split"].update(val_fraction=1.5), ["processed/windows"], "val_fraction"),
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
        line.split("'")[1] for line in proc.stdout.splitlines() if line.startswith("Running stage")
    }
    assert "evaluate" in ran and "train" not in ran and "simulate" not in ran, proc.stdout


_KILL_MERGE = """
import os, signal, sys
import pipeline.stages.merge_labels as m
real, n = m.write_parquet, [0]
def write_then_die(df, path):
    if n[0] == 1:  # after the first recording's file (the tiny campaign has 2)
        os.kill(os.getpid(), signal.SIGKILL)  # no cleanup: what a kill -9 or an OOM does
    n[0] += 1
    real(df, path)
m.write_parquet = write_then_die
m.main([])
"""


def _python(repo: Path, code: str):
    import subprocess
    import sys

    from builders.e2e import env

    return subprocess.run(
        [sys.executable, "-c", code], cwd=repo, env=env(), capture_output=True, text=True
    )


def test_killed_merge_labels_leaves_the_old_output_or_none(repo):
    out = repo / "processed/labeled/points"
    before = _digest(out)
    assert len(before) >= 3  # 2 recordings + _manifest.json
    # 1. With an old output: the kill leaves it complete and untouched.
    proc = _python(repo, _KILL_MERGE)
    assert proc.returncode == -9, proc.stderr
    assert _digest(out) == before
    assert (out.parent / ".points.tmp").is_dir()  # the killed run's temporary sibling
    # 2. Without one (a first run): the kill leaves none, and split refuses naming the stage.
    shutil.rmtree(out)
    proc = _python(repo, _KILL_MERGE)
    assert proc.returncode == -9, proc.stderr
    assert not out.exists()
    proc = _python(repo, "import pipeline.stages.split as s; s.main()")
    assert proc.returncode != 0
    assert "processed/labeled/points" in proc.stderr and "merge_labels" in proc.stderr
    # 3. DVC recovers without --force; the stray sibling is ignored.
    dvc("checkout", cwd=repo)
    assert _digest(out) == before
    assert "up to date" in dvc("status", cwd=repo).stdout.lower()


def test_a_partial_folder_without_manifest_is_refused(repo):
    """What the pre-manifest writer left after a kill: some of the files and no manifest."""
    out = repo / "processed/labeled/points"
    files = sorted(p for p in out.iterdir() if p.suffix == ".parquet")
    (out / "_manifest.json").unlink()
    for f in files[1:]:
        f.unlink()
    proc = _python(repo, "import pipeline.stages.split as s; s.main()")
    assert proc.returncode != 0
    assert "incomplete output" in proc.stderr and "`merge_labels_report` stage" in proc.stderr
    dvc("checkout", cwd=repo)  # no --force needed
    assert (out / "_manifest.json").is_file()
