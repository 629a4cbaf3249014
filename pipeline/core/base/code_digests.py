"""The code and the parameters each per-recording stage runs with, one small file per stage.

A per-recording stage (recordings/<rec>/dvc.yaml) depends on processed/code/<stage>.json
instead of on each of the 10-20 project modules it imports and on params.yaml's sections it
reads. With a hundred recordings those entries made up most of every recording's dvc.lock,
DVC parses every lock of the campaign before it runs anything, and it parses params.yaml
again for every stage's `params:` while it checks the stages (about 8 s of a 21 s no-op
`dvc repro window` on the x10 profile). The `code_digests` stage (which depends on all of
pipeline/ and tracks, as `params:`, the union of the template stages' parameters) writes,
for each stage of recordings/stages.template.yaml, the sha256 of every file in the import
closure of the module its command runs (`python -m pipeline.<stage>`) and the values of the
params.yaml keys the stage lists under `meta: params:` (DVC ignores `meta`). Editing a
module, or a parameter, rewrites only the digests of the stages that use it, so DVC reruns
exactly those stages, for every recording, and no other: the same true dependencies as DVC's
own lists, read from the imports and from one list per stage.
"""

from __future__ import annotations

import ast
import hashlib
import re
from pathlib import Path

from pipeline.core.base.yaml_safe import load_yaml

# The repository (or source tree) this package runs from: the code that is digested is the
# code that runs.
CODE_ROOT = Path(__file__).resolve().parents[3]
PACKAGE = "pipeline"
_COMMAND = re.compile(r"python -m (pipeline(?:\.[A-Za-z_][A-Za-z0-9_]*)+)")


def _module_file(root: Path, name: str) -> Path | None:
    base = root.joinpath(*name.split("."))
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return None


def _imports(root: Path, name: str, path: Path) -> set[str]:
    """Project modules a module imports anywhere (in functions too)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            # `from pipeline.core import paths` imports the module pipeline.core.base.paths
            targets = [mod] + [f"{mod}.{a.name}" for a in node.names]
        else:
            continue
        found |= {
            t
            for t in targets
            if (t == PACKAGE or t.startswith(PACKAGE + ".")) and _module_file(root, t)
        }
    return found


def import_closure(module: str, root: Path = CODE_ROOT) -> list[str]:
    """Files (relative to ``root``, sorted) of ``module`` and every project module it imports,
    directly or not. A package's __init__.py is left out: they hold no code (a test checks)."""
    path = _module_file(root, module)
    if path is None:
        raise ValueError(f"{root}: no module {module} (a stage command runs `python -m` it)")
    seen: dict[str, Path] = {}
    todo = [module]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen[name] = p = _module_file(root, name)
        todo.extend(_imports(root, name, p))
    return sorted(
        str(p.relative_to(root)) for p in seen.values() if p is not None and p.name != "__init__.py"
    )


def stage_modules(template: Path) -> dict[str, list[str]]:
    """{stage: the modules its command(s) run} for each stage of a dvc.yaml-shaped file."""
    try:
        stages = load_yaml(template)["stages"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{template}: not a dvc.yaml-shaped file with `stages:` ({e})") from e
    out = {}
    for name, st in stages.items():
        cmd = st.get("cmd", "")
        commands = [cmd] if isinstance(cmd, str) else list(cmd)
        found = [m.group(1) for m in map(_COMMAND.search, commands) if m]
        if not found or len(found) != len(commands):
            raise ValueError(
                f"{template}: stage {name}: each command must be `python -m pipeline.<stage> ...`"
                f", got {cmd!r}"
            )
        out[name] = found
    return out


def stage_params(template: Path) -> dict[str, list[str]]:
    """{stage: the params.yaml keys it reads} for each stage of the template: its
    `meta: params:` list, in DVC's `params:` notation (a section, or a dotted key)."""
    stages = load_yaml(template)["stages"]
    out = {}
    for name, st in stages.items():
        keys = (st.get("meta") or {}).get("params")
        if not isinstance(keys, list) or not all(isinstance(k, str) and k for k in keys):
            raise ValueError(
                f"{template}: stage {name}: `meta: params:` must list the params.yaml keys the "
                f"stage reads (its processed/code/{name}.json holds their values), got {keys!r}"
            )
        if "params" in st:
            raise ValueError(
                f"{template}: stage {name}: list its params under `meta: params:`, not "
                "`params:` (DVC would parse params.yaml once per recording and stage)"
            )
        out[name] = list(keys)
    return out


def param_values(params: dict, keys: list[str], source: str | Path) -> dict:
    """{key: value} of each dotted key of ``params`` (params.yaml as loaded), as DVC's
    `params:` would record them."""
    out = {}
    for key in keys:
        value = params
        for part in key.split("."):
            if not isinstance(value, dict) or part not in value:
                raise ValueError(f"{source}: no key `{key}` (a per-recording stage reads it)")
            value = value[part]
        out[key] = value
    return out


def stage_digest(modules: list[str], root: Path = CODE_ROOT, params: dict | None = None) -> dict:
    """What processed/code/<stage>.json holds: the modules, the sha256 of each file they run
    (the union of their import closures) and the values of the parameters the stage reads."""
    files = sorted({f for m in modules for f in import_closure(m, root)})
    return {
        "modules": list(modules),
        "files": {f: hashlib.sha256((root / f).read_bytes()).hexdigest() for f in files},
        "params": dict(params or {}),
    }
