"""pytest's closing "N passed" line stays in CI's log: addopts holds one -q at most
(-qq drops the line) and .ci/run calls pytest without adding another."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib

from builders import REPO

ROOT = REPO


def test_ci_runs_pytest_without_extra_quiet_flags():
    addopts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"][
        "addopts"
    ]
    quiet = addopts.split().count("-q") + addopts.count("-qq") * 2
    run = (ROOT / ".ci/run").read_text()
    calls = [line for line in run.splitlines() if re.search(r"\bpytest\b", line)]
    assert calls, ".ci/run no longer runs pytest"
    extra = sum(len(re.findall(r"(?<!\S)-q+\b", c)) for c in calls)
    assert quiet + extra <= 1, (addopts, calls)


def test_the_summary_line_is_printed_with_the_project_config(tmp_path):
    (tmp_path / "test_one.py").write_text("def test_one():\n    assert True\n")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-c",
            str(ROOT / "pyproject.toml"),
            "--rootdir",
            str(tmp_path),
            "-p",
            "no:cacheprovider",
            str(tmp_path / "test_one.py"),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert re.search(r"^1 passed in [\d.]+s", proc.stdout, re.M), proc.stdout
