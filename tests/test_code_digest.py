"""The code digests that stand for the per-recording stages' modules (stage code_digests):
each names exactly the import closure of its stage's command, and editing a module changes
the digest of the stages that import it and of no other."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.core.code_digest import import_closure, stage_digest, stage_modules

REPO = Path(__file__).resolve().parents[1]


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
    assert got["ingest"] == ["pipeline.ingest"]
    assert got["pack"] == ["pipeline.split", "pipeline.pack"]  # a stage of two commands
    bad = tmp_path / "t.yaml"
    bad.write_text("stages:\n  x:\n    cmd: bash run.sh\n")
    with pytest.raises(ValueError, match=r"t.yaml: stage x: each command must be"):
        stage_modules(bad)


def test_the_stage_writes_one_digest_per_template_stage(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline.code_digests", "--out-root", str(tmp_path)],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert proc.returncode == 0, proc.stderr
    stages = stage_modules(REPO / "recordings/stages.template.yaml")
    files = sorted(p.stem for p in (tmp_path / "processed/code").glob("*.json"))
    assert files == sorted(stages)
    pack = json.loads((tmp_path / "processed/code/pack.json").read_text())
    assert pack["modules"] == ["pipeline.split", "pipeline.pack"]
    assert {"pipeline/core/shards.py", "pipeline/pack.py", "pipeline/split.py"} <= set(
        pack["files"]
    )
