"""The `radar-hazard` command: one subcommand per user tool, each answering --help."""

from __future__ import annotations

import subprocess
import sys

import pytest
from builders import REPO

from pipeline.tools import main as command

TOOL_MODULES = sorted(
    p.stem for p in (REPO / "pipeline" / "tools").glob("*.py") if p.stem not in ("__init__", "main")
)


def test_every_tool_module_has_a_subcommand():
    assert sorted(command.TOOLS.values()) == TOOL_MODULES


def test_the_console_script_is_declared():
    text = (REPO / "pyproject.toml").read_text()
    assert 'radar-hazard = "pipeline.tools.main:main"' in text


@pytest.mark.parametrize("name", sorted(command.TOOLS))
def test_each_subcommand_answers_help_with_its_own_options(name, capsys):
    with pytest.raises(SystemExit) as exit_:
        command.main([name, "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: ")
    assert f"pipeline.tools.{command.TOOLS[name]}" in out.splitlines()[0]


def test_the_top_level_help_lists_every_tool_with_its_summary():
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline.tools.main", "--help"],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert proc.returncode == 0
    for name, module in command.TOOLS.items():
        assert name in proc.stdout
        assert command.summary(module)[:30] in " ".join(proc.stdout.split())


def test_an_unknown_tool_is_refused_naming_the_choices(capsys):
    with pytest.raises(SystemExit) as exit_:
        command.main(["bogus"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'bogus'" in err and "doctor" in err
