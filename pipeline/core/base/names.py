"""One validator for every name that becomes a path component.

A recording (radar/<name>.mcap, `data.recordings`, `--recording`), a drone (campaign.yaml
`drones:` keys: flightlogs/<drone>/), a model (meta.json `name`: exports/<name>.onnx), an
experiment or a campaign sub-folder is a plain file-name component: letters, digits and
`. _ -`, at most `MAX_LEN` characters, not starting with `.` (hidden: git, DVC and the
outputs' temporary siblings use those) nor with `_` (pyarrow datasets and the manifest
`_manifest.json` skip those), unless the caller's contract allows the underscore. Anything
else (a separator, `..`, an absolute path, a control character, a space) is refused with the
file and key that named it, before it reaches a path.

An experiment's name is also a git ref (`experiment_problem`: no `..`, no trailing `.` or
`.lock`).

`inside(path, root)` checks a path resolved (symlinks followed) stays under its root.
"""

from __future__ import annotations

import re
from pathlib import Path

MAX_LEN = 128
_PLAIN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")


class NameError_(ValueError):  # noqa: N801 - `NameError` is a builtin
    """A name that cannot be a plain file-name component (the message says who named it)."""


def name_problem(name: object, *, leading_underscore: bool = False) -> str | None:
    """Why ``name`` is not a plain file-name component (None: it is one)."""
    if not isinstance(name, str):
        return f"expected a string, got {type(name).__name__}"
    if not name:
        return "empty"
    if len(name) > MAX_LEN:
        return f"{len(name)} characters, over {MAX_LEN}"
    if name in (".", ".."):
        return "not a name (a relative folder)"
    if "/" in name or "\\" in name:
        return "contains a path separator (a name is one file-name component)"
    if name.startswith("."):
        return "starts with '.' (hidden files are not read)"
    body = name[1:] if leading_underscore and name.startswith("_") else name
    if name.startswith("_") and not leading_underscore:
        return "starts with '_' (files starting with '_' are skipped by the readers)"
    if not _PLAIN.fullmatch(body):
        bad = sorted({c for c in name if not (c.isascii() and (c.isalnum() or c in "._-"))})
        return f"holds {''.join(bad)!r}: use letters, digits and . _ - only"
    return None


def experiment_problem(name: object) -> str | None:
    """Why ``name`` cannot name an experiment (None: it can). An experiment's name becomes a
    git ref (`dvc exp run -n`: refs/exps/...) and a results key: a plain name that
    `git check-ref-format` also accepts (no `..`, not ending in `.` or `.lock`)."""
    problem = name_problem(name)
    if problem is None and ".." in name:  # type: ignore[operator]
        problem = "contains '..' (not allowed in a git ref)"
    if problem is None and name.endswith((".", ".lock")):  # type: ignore[union-attr]
        problem = "ends in '.' or '.lock' (not allowed in a git ref)"
    return problem


def check_name(name: object, what: str, source: str | Path, key: str | None = None, **kw) -> str:
    """``name`` if it is a plain file-name component; NameError_ naming the source otherwise.

    ``what`` says what it names ("recording", "drone", ...; "experiment" adds the git-ref
    rules of `experiment_problem`), ``source`` the file (or flag) and ``key`` the key that
    gave it."""
    problem = experiment_problem(name) if what == "experiment" else name_problem(name, **kw)
    if problem:
        where = f"{source}" + (f": `{key}`" if key else "")
        raise NameError_(f"{where}: {what} name {name!r} {problem}")
    return name  # type: ignore[return-value]


def inside(path: str | Path, root: str | Path) -> bool:
    """Whether ``path`` (resolved, symlinks followed) lies under ``root`` (resolved)."""
    try:
        Path(path).resolve().relative_to(Path(root).resolve())
    except ValueError:
        return False
    return True


def check_inside(path: str | Path, root: str | Path, what: str = "path") -> Path:
    """``path`` if it stays under ``root`` once resolved; a ValueError otherwise."""
    if not inside(path, root):
        raise NameError_(
            f"{path}: {what} resolves to {Path(path).resolve()}, outside {Path(root).resolve()}"
        )
    return Path(path)


__all__ = [
    "MAX_LEN",
    "NameError_",
    "check_inside",
    "check_name",
    "experiment_problem",
    "inside",
    "name_problem",
]
