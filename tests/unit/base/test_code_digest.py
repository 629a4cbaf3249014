"""The digests that stand for the per-recording stages' modules and parameters (stage
code_digests): each names exactly the import closure of its stage's command and the values
of the parameters it lists, and editing a module or a parameter changes the digest of the
stages that use it and of no other."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from builders import REPO

from pipeline.core.base.code_digests import (
    import_closure,
    param_values,
    stage_digest,
    stage_modules,
    stage_params,
)


def _package(root: Path) -> Path:
    """pipeline/{a,b}.py over pipeline/core/{shared,only_a,unused}.py."""
    core = root / "pipeline" / "core"
    core.mkdir(parents=True)
    (root / "pipeline" / "__init__.py").write_text('"""pkg"""\n')
    (core / "__init__.py").write_text('"""core"""\n')
    (core / "shared.py").write_text("X = 1\n")
    (core / "only_a.py").write_text("from pipeline.core import shared\n")
    (core / "unused.py").write_text("Y = 2\n")
    (root / "pipeline" / "a.py").write_text(
        "from pipeline.core.only_a import shared\n\ndef f():\n    from .core import shared\n"
    )
    (root / "pipeline" / "b.py").write_text("import pipeline.core.shared\nimport json\n")
    return root


def test_the_closure_follows_every_import_and_skips_package_inits(tmp_path):
    root = _package(tmp_path)
    assert import_closure("pipeline.a", root) == [
        "pipeline/a.py",
        "pipeline/core/only_a.py",
        "pipeline/core/shared.py",
    ]
    assert import_closure("pipeline.b", root) == ["pipeline/b.py", "pipeline/core/shared.py"]
    with pytest.raises(ValueError, match="no module pipeline.c"):
        import_closure("pipeline.c", root)


def test_an_edit_changes_the_digest_of_the_stages_that_import_it_only(tmp_path):
    root = _package(tmp_path)
    a, b = stage_digest(["pipeline.a"], root), stage_digest(["pipeline.b"], root)
    (root / "pipeline/core/only_a.py").write_text("from pipeline.core import shared  # edit\n")
    assert stage_digest(["pipeline.a"], root) != a
    assert stage_digest(["pipeline.b"], root) == b
    (root / "pipeline/core/unused.py").write_text("Y = 3\n")
    assert stage_digest(["pipeline.b"], root) == b
    (root / "pipeline/core/shared.py").write_text("X = 2\n")
    assert stage_digest(["pipeline.b"], root) != b
    both = stage_digest(["pipeline.a", "pipeline.b"], root)  # a stage of two commands
    assert set(both["files"]) == {*import_closure("pipeline.a", root), "pipeline/b.py"}


def test_stage_modules_reads_each_commands_module_and_refuses_other_commands(tmp_path):
    got = stage_modules(REPO / "recordings/stages.template.yaml")
    assert got["ingest"] == ["pipeline.stages.ingest"]
    assert got["pack"] == [
        "pipeline.stages.split",
        "pipeline.stages.pack",
    ]  # a stage of two commands
    bad = tmp_path / "t.yaml"
    bad.write_text("stages:\n  x:\n    cmd: bash run.sh\n")
    with pytest.raises(ValueError, match=r"t.yaml: stage x: each command must be"):
        stage_modules(bad)


def test_the_stage_writes_one_digest_per_template_stage(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline.stages.code_digests", "--out-root", str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stderr
    stages = stage_modules(REPO / "recordings/stages.template.yaml")
    files = sorted(p.stem for p in (tmp_path / "processed/code").glob("*.json"))
    assert files == sorted(stages)
    pack = json.loads((tmp_path / "processed/code/pack.json").read_text())
    assert pack["modules"] == ["pipeline.stages.split", "pipeline.stages.pack"]
    assert {
        "pipeline/core/dataset/shards.py",
        "pipeline/stages/pack.py",
        "pipeline/stages/split.py",
    } <= set(pack["files"])


def _digests(tmp_path: Path, name: str, params: dict) -> dict[str, dict]:
    """The stage's digests (processed/code/*.json) with ``params`` as its params file."""
    out = tmp_path / name
    (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump(params))
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline.stages.code_digests", "--out-root", str(out)]
        + ["--params", str(tmp_path / f"{name}.yaml")],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stderr
    return {p.stem: json.loads(p.read_text()) for p in (out / "processed/code").glob("*.json")}


def test_a_parameter_change_changes_the_digest_of_the_stages_that_read_it_only(tmp_path):
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    base = _digests(tmp_path, "base", params)
    listed = stage_params(REPO / "recordings/stages.template.yaml")
    for stage, d in base.items():  # the values DVC's `params:` would have recorded
        assert d["params"] == param_values(params, listed[stage], "params.yaml")
    assert base["label"]["params"]["gate"] == params["gate"]
    assert base["pack"]["params"]["window.points"] == params["window"]["points"]

    def changed(name: str, section: str, key: str, value) -> set[str]:
        edited = yaml.safe_load((REPO / "params.yaml").read_text())
        edited[section][key] = value
        got = _digests(tmp_path, name, edited)
        return {s for s in base if got[s] != base[s]}

    assert changed("gate", "gate", "epsilon_m", params["gate"]["epsilon_m"] + 0.5) == {"label"}
    assert changed("split", "split", "seed", params["split"]["seed"] + 1) == {"pack"}
    assert changed("length", "window", "length_ms", 150.0) == {"label", "pack"}
    assert changed("skew", "ingest", "max_stamp_skew_s", 9.0) == {"ingest"}
    # a key no per-recording stage reads changes no digest
    assert changed("lr", "train", "lr", 0.5) == set()


def test_the_template_lists_params_under_meta_and_a_missing_key_is_named(tmp_path):
    got = stage_params(REPO / "recordings/stages.template.yaml")
    assert set(got) == {"ingest", "label", "pack"} and "sync" in got["label"]
    bad = tmp_path / "t.yaml"
    bad.write_text("stages:\n  x:\n    cmd: python -m pipeline.x\n    params: [sync]\n")
    with pytest.raises(ValueError, match=r"t.yaml: stage x: `meta: params:` must list"):
        stage_params(bad)
    bad.write_text(
        "stages:\n  x:\n    cmd: python -m pipeline.x\n    params: [sync]\n"
        "    meta: {params: [sync]}\n"
    )
    with pytest.raises(ValueError, match=r"stage x: list its params under `meta: params:`"):
        stage_params(bad)
    with pytest.raises(ValueError, match=r"p.yaml: no key `window.points`"):
        param_values({"window": {"seed": 0}}, ["window.points"], "p.yaml")
    assert param_values({"a": {"b": [1, 2]}, "c": 3}, ["a.b", "c"], "p") == {"a.b": [1, 2], "c": 3}
