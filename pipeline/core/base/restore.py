"""Put every stage output back as dvc.lock records it, byte for byte.

DVC removes a stage's outputs before it runs the stage's command, so `dvc repro -s STAGE`
(which skips check_params) with a bad parameter loses them before the stage refuses the
value; a git-tracked `cache: false` output (reports/metrics.json) is not in DVC's cache and
`dvc checkout` cannot bring it back. The failed run leaves dvc.lock as it was, so:

- outputs in DVC's cache: `dvc checkout --force` (of the named stages, or all);
- outputs tracked by git: the HEAD blob, written back only when its md5 is the lock's;

and then every file output is checked against the lock's md5. `python -m
pipeline.tools.restore_outputs [STAGE ...]` is the command (docs/DESIGN.md).
"""

from __future__ import annotations

import hashlib
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.core.base.yaml_safe import load_yaml


@dataclass
class Out:
    stage: str  # the DVC target: `train`, `raw/dvc.yaml:check_params`, ...
    path: Path  # absolute
    rel: str  # relative to the repository
    md5: str  # "<md5>" of a file, "<md5>.dir" of a folder


@dataclass
class Restored:
    from_cache: list[str] = field(default_factory=list)
    from_git: list[str] = field(default_factory=list)
    unchanged: int = 0
    failed: list[str] = field(default_factory=list)  # "path: why"


def _md5(data: bytes) -> str:
    return hashlib.md5(data, usedforsecurity=False).hexdigest()


def lock_outputs(repo: Path) -> list[Out]:
    """Every output of every dvc.lock of the project (root, raw/, recordings/*/)."""
    repo = repo.resolve()
    locks = [repo / "dvc.lock", repo / "raw" / "dvc.lock"]
    locks += sorted((repo / "recordings").glob("*/dvc.lock"))
    outs = []
    for lock in locks:
        if not lock.is_file():
            continue
        dvcfile = lock.with_name("dvc.yaml")
        spec = (load_yaml(dvcfile) or {}).get("stages", {}) if dvcfile.is_file() else {}
        prefix = "" if lock.parent == repo else f"{lock.parent.relative_to(repo)}/dvc.yaml:"
        for name, st in ((load_yaml(lock) or {}).get("stages") or {}).items():
            wdir = (spec.get(name.split("@")[0]) or {}).get("wdir", ".")
            base = (lock.parent / wdir).resolve()
            for o in st.get("outs") or []:
                p = (base / o["path"]).resolve()
                outs.append(Out(prefix + name, p, p.relative_to(repo).as_posix(), o["md5"]))
    return outs


def _git(repo: Path, *args: str) -> bytes:
    return subprocess.run(["git", *args], cwd=repo, capture_output=True, check=True).stdout


def restore_outputs(repo: str | Path = ".", stages: list[str] | None = None) -> Restored:
    repo = Path(repo).resolve()
    outs = [o for o in lock_outputs(repo) if not stages or o.stage in stages]
    tracked = set(_git(repo, "ls-files", "-z").decode().split("\0"))
    res = Restored()
    cached = [o for o in outs if o.rel not in tracked]
    targets = sorted({o.stage for o in cached})
    if targets:
        proc = subprocess.run(
            ["dvc", "checkout", "--force", *(targets if stages else [])],
            cwd=repo,
            capture_output=True,
            text=True,
        )
        if proc.returncode != 0:
            tail = " ".join((proc.stdout + proc.stderr).split())[-300:]
            res.failed.append(f"dvc checkout: {tail}")
    for o in outs:
        if o.md5.endswith(".dir"):
            if o.rel in tracked or not o.path.is_dir():
                res.failed.append(f"{o.rel}: folder not restored")
            else:
                res.from_cache.append(o.rel)  # dvc checkout checked its .dir listing
            continue
        now = _md5(o.path.read_bytes()) if o.path.is_file() else None
        if now == o.md5:
            if o.rel in tracked:
                res.unchanged += 1
            else:
                res.from_cache.append(o.rel)
            continue
        if o.rel not in tracked:
            res.failed.append(f"{o.rel}: not in DVC's cache as dvc.lock records it")
            continue
        try:
            blob = _git(repo, "show", f"HEAD:{o.rel}")
        except subprocess.CalledProcessError:
            res.failed.append(f"{o.rel}: not in git HEAD")
            continue
        if _md5(blob) != o.md5:
            res.failed.append(f"{o.rel}: git HEAD holds other bytes than dvc.lock records")
            continue
        o.path.parent.mkdir(parents=True, exist_ok=True)
        with open(o.path.parent / f".{o.path.name}.restore.tmp", "wb") as fh:
            fh.write(blob)
        Path(fh.name).replace(o.path)
        res.from_git.append(o.rel)
    return res


__all__ = ["Out", "Restored", "lock_outputs", "restore_outputs"]
