"""One `dvc repro` of the tiny profile in a temporary git copy of this repository, shared by
tests/e2e/test_e2e.py and tests/e2e/test_sweep.py (built once per pytest session).

The copy holds what a fresh clone would: git-tracked files plus files git does not ignore
(so the test also works before new modules are committed), minus local report outputs.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import yaml

from builders import REPO, repo_files

SRC = REPO  # the repository the tests run in
ARTIFACTS = SRC / ".ci-artifacts"

# The tiny profile and a short training: the point is the plumbing, but enough steps
# (~200 samples = 7 steps an epoch, 12 epochs) that the CI log shows a PointNet that learnt
# something. split keeps its defaults: it shortens its blocks itself when a campaign is this
# short. One unseen campaign per protocol: seed 1 at the training airfield and one other
# airfield (the pooling over several is tests/unit/evaluation/test_generalise.py's).
TINY_PARAMS = {
    ("simulate", "profile"): "tiny",
    ("train", "max_epochs"): 12,
    ("train", "patience"): 5,
    ("baselines", "random_forest", "n_estimators"): 20,
    ("baselines", "random_forest", "max_train_points"): 20000,
    ("baselines", "xgboost", "n_estimators"): 20,
    ("baselines", "xgboost", "max_train_points"): 20000,
    # the unseen campaigns (generalise_*) at the tiny profile's full length: every class
    ("generalise", "duration_scale"): 1.0,
    ("generalise", "seeds"): [1],
    ("generalise", "sites"): [4],
}
REPRO_TIMEOUT_S = 1200


@dataclass
class E2ERepo:
    root: Path
    repro_s: float
    repro_log: str


_CACHE: dict[str, E2ERepo | BaseException] = {}


def env() -> dict:
    e = dict(os.environ)
    bindir = str(Path(sys.executable).parent)
    e["PATH"] = bindir + os.pathsep + e.get("PATH", "")
    e["DVC_NO_ANALYTICS"] = "1"
    e["PYTHONUNBUFFERED"] = "1"
    e.setdefault("GIT_AUTHOR_NAME", "e2e")
    e.setdefault("GIT_AUTHOR_EMAIL", "e2e@example.com")
    e.setdefault("GIT_COMMITTER_NAME", "e2e")
    e.setdefault("GIT_COMMITTER_EMAIL", "e2e@example.com")
    e.pop("VIRTUAL_ENV", None)
    return e


def run(cmd: list[str], cwd: Path, timeout: float = 600, check: bool = True):
    proc = subprocess.run(cmd, cwd=cwd, env=env(), capture_output=True, text=True, timeout=timeout)
    if check and proc.returncode != 0:
        tail = (proc.stdout + "\n" + proc.stderr)[-4000:]
        raise AssertionError(f"`{' '.join(cmd)}` failed with {proc.returncode} in {cwd}:\n{tail}")
    return proc


def dvc(*args: str, cwd: Path, timeout: float = 600, check: bool = True):
    return run([sys.executable, "-m", "dvc", *args], cwd, timeout, check)


def source_files() -> list[str]:
    tracked = set(
        subprocess.run(
            ["git", "ls-files", "-z"], cwd=SRC, capture_output=True, text=True, check=True
        ).stdout.split("\0")
    )
    # untracked reports/ and .ci-artifacts/: local outputs a fresh clone would not have
    return [
        f
        for f in repo_files(SRC)
        if f in tracked or not f.startswith(("reports/", ".ci-artifacts/"))
    ]


REQUIRED = {("simulate", "profile"), ("train", "max_epochs")}


def set_params(path: Path, values: dict) -> None:
    """Set existing keys only (params.py forbids unknown ones); the tiny profile is required."""
    params = yaml.safe_load(path.read_text())
    for keys, value in values.items():
        d = params
        for k in keys[:-1]:
            d = d.get(k) if isinstance(d, dict) else None
        if not isinstance(d, dict) or keys[-1] not in d:
            if keys in REQUIRED:
                raise KeyError(f"{path}: no key {'.'.join(keys)}")
            continue
        d[keys[-1]] = value
    path.write_text(yaml.safe_dump(params, sort_keys=False))


def init_repo(root: Path, params: dict):
    """params set, git init, the campaign simulated and its recordings set in params.yaml
    (`python -m pipeline.tools.recordings --write`: dvc.yaml's per-recording stages iterate over
    data.recordings, the paper's by default), committed. Returns the simulate run."""
    set_params(root / "params.yaml", params)
    run(["git", "init", "-q", "-b", "main"], root)
    sim = dvc("repro", "raw/dvc.yaml:simulate", cwd=root, timeout=REPRO_TIMEOUT_S)
    run([sys.executable, "-m", "pipeline.tools.recordings", "--write"], root)
    run(["git", "add", "-A"], root)
    run(["git", "commit", "-q", "-m", "tiny profile"], root)
    return sim


def build(base: Path) -> E2ERepo:
    import time

    root = base / "repo"
    root.mkdir(parents=True)
    for f in source_files():
        dst = root / f
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(SRC / f, dst)
    t0 = time.monotonic()
    sim = init_repo(root, TINY_PARAMS)
    proc = dvc("repro", cwd=root, timeout=REPRO_TIMEOUT_S)
    repro_s = time.monotonic() - t0
    proc.stdout = sim.stdout + proc.stdout
    proc.stderr = sim.stderr + proc.stderr
    # Commit the results so experiments (test_sweep) have a baseline with a dvc.lock.
    run(["git", "add", "-A"], root)
    run(["git", "commit", "-q", "-m", "e2e: dvc repro"], root)
    return E2ERepo(root, repro_s, proc.stdout + proc.stderr)


def lock_stages(root: Path) -> dict[str, dict]:
    """Every dvc.lock entry of the repository at `root`, by DVC stage address (the root's
    `split`; `recordings/<rec>/dvc.yaml:ingest` for a recording's own dvc.lock)."""
    out = {}
    for lock in sorted(root.glob("**/dvc.lock")):
        rel = lock.parent.relative_to(root)
        for name, entry in (yaml.safe_load(lock.read_text()) or {}).get("stages", {}).items():
            out[name if rel == Path(".") else f"{rel}/dvc.yaml:{name}"] = entry
    return out


def e2e_repo(tmp_path_factory) -> E2ERepo:
    """Build once per session; a failed build fails every test that needs it, once each.

    Under pytest-xdist (pyproject's addopts) each worker is its own process: the first to get
    here builds under a lock in the folder the workers share, the others wait for it and use
    the same repository. Tests read it (or `git clone` it); a test that runs dvc in it works
    on a `private_copy`, except tests/e2e/test_e2e.py's, which share one worker (xdist_group)."""
    if "repo" not in _CACHE:
        try:
            _CACHE["repo"] = _shared_build(tmp_path_factory)
        except BaseException as exc:  # noqa: BLE001 - re-raised for each dependent test
            _CACHE["repo"] = exc
    got = _CACHE["repo"]
    if isinstance(got, BaseException):
        raise got
    return got


def _shared_build(tmp_path_factory) -> E2ERepo:
    import fcntl
    import json

    base = tmp_path_factory.getbasetemp()
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    done, failed = shared / "e2e.json", shared / "e2e.failed"
    with open(shared / "e2e.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if failed.exists():
            raise AssertionError(
                f"the tiny end-to-end build failed (another worker):\n{failed.read_text()[-4000:]}"
            )
        if not done.exists():
            try:
                built = build(shared / "e2e")
            except BaseException as exc:
                failed.write_text(f"{type(exc).__name__}: {exc}")
                raise
            (shared / "e2e.log").write_text(built.repro_log)
            done.write_text(json.dumps({"root": str(built.root), "repro_s": built.repro_s}))
            return built
    info = json.loads(done.read_text())
    return E2ERepo(Path(info["root"]), info["repro_s"], (shared / "e2e.log").read_text())


def private_copy(src: Path, dst: Path) -> Path:
    """A copy of the repository at `src` (git, DVC cache, every output) that a test may run
    dvc in and break; DVC's runtime folder (.dvc/tmp: locks, state database) stays behind."""

    def skip(folder: str, names: list[str]) -> list[str]:
        return ["tmp"] if Path(folder).name == ".dvc" else []

    shutil.copytree(src, dst, symlinks=True, ignore=skip)
    return dst
