"""The house rules, checked: stages sit above the core and never import each other, and every
DVC stage depends on exactly the project modules it runs (so `dvc status` cannot say "up to
date" while an output is stale), on exactly the params sections it reads, and names its
paths as pipeline.core.base.paths does.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
import yaml
from builders import REPO

from pipeline.core.base import paths
from pipeline.core.base.code_digests import _imports, import_closure
from pipeline.core.base.registry import EVALUATED_MODELS

PKG = REPO / "pipeline"
CORE = PKG / "core"


def module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


MODULES = {module_name(p): p for p in PKG.rglob("*.py")}
STAGES = sorted(
    n for n, p in MODULES.items() if p.parent == PKG / "stages" and p.name != "__init__.py"
)
TOOLS = sorted(
    n for n, p in MODULES.items() if p.parent == PKG / "tools" and p.name != "__init__.py"
)


def imports_of(name: str) -> set[str]:
    """Project modules imported anywhere in a module (functions included)."""
    # the walker that stage code_digests digests by, so that these rules and the digests
    # read the same imports
    return _imports(REPO, name, MODULES[name]) - {name}


def closure_files(modules: list[str]) -> set[str]:
    """Files of the modules and of every project module they import, directly or not; a
    package's __init__ holds no code (checked below)."""
    return {f for m in modules for f in import_closure(m, REPO)}


# pipeline/__init__.py holds numpy's dispatch cap, which must run before a stage imports
# numpy. The check stages (every stage depends on their output) list it as a dep and record
# numpy's dispatch in that output, so a change to it reruns every stage.
TRACKED_INIT = "pipeline/__init__.py"
CHECK_STAGES = ("check_params", "check_inputs")


def test_package_inits_hold_no_code():
    for path in MODULES.values():
        if path.name != "__init__.py" or str(path.relative_to(REPO)) == TRACKED_INIT:
            continue
        body = ast.parse(path.read_text()).body
        code = [
            n
            for n in body
            if not (isinstance(n, (ast.Expr, ast.Assign)) and isinstance(n.value, ast.Constant))
        ]
        assert not code, f"{path}: an __init__ holds only a docstring and constants (deps skip it)"


def test_the_code_in_the_package_init_is_tracked_by_the_check_stages():
    for stage in CHECK_STAGES:
        assert TRACKED_INIT in DVC_STAGES[stage]["deps"], f"{stage}: does not track it"
    assert "pipeline/core/base/cpu_dispatch.py" in closure_files(["pipeline.stages.check_params"])


def test_core_never_imports_a_stage():
    for name in MODULES:
        if name.startswith("pipeline.core"):
            stages = {m for m in imports_of(name) if m in STAGES}
            assert not stages, f"{name} (core) imports stage module(s) {sorted(stages)}"


def test_no_stage_imports_another_stage():
    for name in STAGES:
        sideways = {m for m in imports_of(name) if m in STAGES}
        assert not sideways, f"stage {name} imports stage module(s) {sorted(sideways)}"


def _dvc_stages() -> dict[str, dict]:
    """Every stage of dvc.yaml, raw/dvc.yaml and the per-recording template (each template
    stage once, for all its recordings/<rec>/dvc.yaml copies, marked `per_recording`); a
    `foreach` stage as its `do` body, with `foreach` kept beside it."""
    stages = {}
    for f in (REPO / "dvc.yaml", REPO / "raw" / "dvc.yaml", REPO / paths.RECORDING_STAGES_TEMPLATE):
        per_recording = f.name == Path(paths.RECORDING_STAGES_TEMPLATE).name
        for name, st in yaml.safe_load(f.read_text())["stages"].items():
            if "foreach" in st:
                st = {**st["do"], "foreach": st["foreach"]}
            stages[name] = {**st, "per_recording": per_recording}
    return stages


DVC_STAGES = _dvc_stages()
PER_RECORDING = sorted(n for n, st in DVC_STAGES.items() if st["per_recording"])


def test_per_recording_stages_are_the_template_and_read_one_recording():
    # A per-recording stage must not track the whole `data` section, which holds the list:
    # a new recording would rerun all.
    assert PER_RECORDING == ["ingest", "label", "pack"]
    for name in PER_RECORDING:
        st = DVC_STAGES[name]
        assert st["wdir"] == "../..", f"{name}: runs in the repository root"
        cmds = [st["cmd"]] if isinstance(st["cmd"], str) else st["cmd"]
        assert all(c.endswith(" --recording ${recording}") for c in cmds), name
        shells = [m.removeprefix("pipeline.stages.") for m in _stage_modules(st)]
        assert all(paths.RECORDING_STAGE_OF_SHELL[s] == name for s in shells), (
            f"{name}: paths.RECORDING_STAGE_OF_SHELL does not map {shells} to it"
        )
        # its params are values in its code digest (stage code_digests), not a `params:`
        # list that DVC would read params.yaml for, per recording and stage
        assert "params" not in st, f"{name}: lists `params:` (put them under `meta: params:`)"
        assert "data" not in st["meta"]["params"], f"{name}: tracks the recording list"
        assert all("${recording}" in o for o in st["outs"]), f"{name}: an output not per recording"
        own = [d for d in st["deps"] if "${recording}" in d]
        assert own, f"{name}: depends on no per-recording input"
        # No whole-folder dependency on a folder the per-recording stages fill.
        per_rec_dirs = {
            o.rsplit("/", 1)[0] for other in PER_RECORDING for o in DVC_STAGES[other]["outs"]
        }
        assert not per_rec_dirs & set(st["deps"]), f"{name}: depends on a whole folder"


def test_every_per_recording_shell_is_run_by_the_stage_paths_names():
    run_by = {
        m.removeprefix("pipeline.stages."): name
        for name in PER_RECORDING
        for m in _stage_modules(DVC_STAGES[name])
    }
    assert run_by == paths.RECORDING_STAGE_OF_SHELL


def test_the_committed_per_recording_files_are_the_template_for_the_listed_recordings():
    from pipeline.core.inputs.recordings import recording_stages_diff

    data = yaml.safe_load((REPO / "params.yaml").read_text())["data"]
    diff = recording_stages_diff(REPO, data["recordings"], data["campaign"])
    assert not any(diff.values()), f"run `python -m pipeline.tools.recordings --write`: {diff}"


def _stage_modules(st: dict) -> list[str]:
    """The modules a stage's command runs (a per-recording stage may run several in turn)."""
    cmds = [st["cmd"]] if isinstance(st["cmd"], str) else st["cmd"]
    out = []
    for c in cmds:
        m = re.match(r"python -m (pipeline\.stages\.[a-z_]+)", c)
        assert m, f"stage command {c!r} does not run `python -m pipeline.stages.<stage>`"
        out.append(m.group(1))
    return out


def _expand(deps: list[str]) -> set[str]:
    out = set()
    for d in deps:
        p = REPO / d
        if p.is_dir():
            out |= {str(f.relative_to(REPO)) for f in p.rglob("*.py") if f.name != "__init__.py"}
        else:
            out.add(d)
    return out


@pytest.mark.parametrize("stage", sorted(DVC_STAGES))
def test_dvc_deps_list_exactly_the_stage_import_closure(stage):
    st = DVC_STAGES[stage]
    want = closure_files(_stage_modules(st))
    if st["per_recording"]:
        # its code is its digest (stage code_digests), which must name exactly the closure
        from pipeline.core.base.code_digests import stage_digest

        assert paths.code_digest(stage) in st["deps"], f"{stage}: no code digest dependency"
        assert not [d for d in st["deps"] if d.startswith("pipeline")], (
            f"{stage}: lists modules besides its digest"
        )
        assert set(stage_digest(_stage_modules(st), REPO)["files"]) == want
        assert "code_digests" in DVC_STAGES and "pipeline" in DVC_STAGES["code_digests"]["deps"]
        return
    if stage == "code_digests":  # it reads every module as data: all of pipeline/
        assert "pipeline" in st["deps"] and paths.RECORDING_STAGES_TEMPLATE in st["deps"]
        return
    if stage in CHECK_STAGES:
        want |= {TRACKED_INIT}
    listed = _expand([d for d in st.get("deps", []) if d.startswith("pipeline/")])
    missing, extra = sorted(want - listed), sorted(listed - want)
    assert not missing and not extra, (
        f"dvc.yaml stage {stage}: code deps out of step with its imports.\n"
        f"missing: {missing}\nnot used: {extra}\nthe list:\n"
        + "\n".join(f"      - {f}" for f in sorted(want))
    )


PATH_VALUES = {v for k, v in vars(paths).items() if k.isupper() and isinstance(v, str)}
PATH_VALUES |= {f(m) for m in EVALUATED_MODELS for f in (paths.model_dir, paths.model_report_dir)}
# the generalise_* foreach stages (over generalise.seeds): the unseen campaign, and the paths
# above under its root (`${item}` reads as `{recording}` in the check below)
# (and the generalise_site_* ones over generalise.sites)
_SIMULATED = [paths.generalise_campaign("{recording}"), paths.site_campaign("{recording}")]
PATH_VALUES |= set(_SIMULATED) | {f"{c}/campaign.yaml" for c in _SIMULATED}
_UNSEEN = {paths.unseen_root("{recording}")}  # generalise_campaign_*: generalise.campaigns
_ROOTS = [paths.generalise_root("{recording}"), paths.site_root("{recording}"), *_UNSEEN]
PATH_VALUES |= {f"{root}/{v}" for root in _ROOTS for v in PATH_VALUES}
PATH_VALUES |= {"{recording}", "{recording}/campaign.yaml"}  # the unseen campaign itself
PATH_VALUES |= {paths.code_digest(s) for s in PER_RECORDING}


@pytest.mark.parametrize("stage", sorted(set(DVC_STAGES) - {"simulate"}))
def test_dvc_paths_are_the_ones_core_paths_names(stage):
    st = DVC_STAGES[stage]
    outs = []
    for key in ("outs", "metrics", "plots"):
        for o in st.get(key, []):
            outs.append(next(iter(o)) if isinstance(o, dict) else o)
    data_deps = [
        d
        for d in st.get("deps", [])
        if d != "pipeline" and not d.startswith(("pipeline/", "${data.campaign}"))
    ]
    # a per-recording path is a *_FILE template of paths.py, `${recording}` as `{recording}`
    # (a generalise_* stage's `${item}` too: its seed's root)
    unknown = sorted(
        p
        for p in outs + data_deps
        if p.replace("${item}", "{recording}").replace("${recording}", "{recording}")
        not in PATH_VALUES
    )
    assert not unknown, (
        f"dvc.yaml stage {stage}: paths not named in pipeline/core/base/paths.py: {unknown}"
    )


def _sections_read(name: str) -> set[str]:
    """Top-level params sections a stage shell reads: `<...>.params.<section>`."""
    tree = ast.parse(MODULES[name].read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute):
            v = node.value
            if (isinstance(v, ast.Attribute) and v.attr == "params") or (
                isinstance(v, ast.Name) and v.id == "params"
            ):
                found.add(node.attr)
        if isinstance(node, ast.keyword) and node.arg == "uses_campaign":
            if isinstance(node.value, ast.Constant) and node.value.value:
                found.add("data")
    return found


# raw/dvc.yaml's check_params tracks every key of params.yaml (`- params.yaml:`): its job is
# to fail on any bad or unknown key before a stage runs (tests/unit/inputs/test_check_params.py).
@pytest.mark.parametrize("stage", sorted(set(DVC_STAGES) - {"simulate", "check_params"}))
def test_dvc_params_are_the_sections_the_stage_reads(stage):
    st = DVC_STAGES[stage]
    if stage == "code_digests":  # DVC tracks the per-recording stages' params here, for them
        want = {k for s in PER_RECORDING for k in DVC_STAGES[s]["meta"]["params"]}
        assert sorted(st["params"]) == sorted(want)
        return
    # a per-recording stage's params are in its digest: the template's `meta: params:`
    declared = st["meta"]["params"] if st["per_recording"] else st.get("params", [])
    listed = {p.split(".")[0] for p in declared}
    read = set().union(*(_sections_read(m) for m in _stage_modules(st)))
    assert listed == read, f"dvc.yaml stage {stage}: params {sorted(listed)}, reads {sorted(read)}"


# The core's domains, lowest first: a package imports only packages below it (and itself).
# base: names, params, paths, files; inputs: the campaign as it comes; labelling; dataset;
# learning and tracking; evaluation; figures and outputs (recordings out, review, live) at
# the top. The simulator writes a campaign in the input formats and sits beside labelling.
CORE_LAYERS = {
    "base": 0,
    "inputs": 1,
    "labelling": 2,
    "simulator": 2,
    "dataset": 3,
    "learning": 4,
    "tracking": 4,
    "evaluation": 5,
    "figures": 6,
    "outputs": 6,
}


def _core_package(module: str) -> str | None:
    parts = module.split(".")
    return parts[2] if len(parts) > 2 and parts[:2] == ["pipeline", "core"] else None


def test_every_core_module_sits_in_a_domain_package():
    loose = [
        n
        for n, p in MODULES.items()
        if n.startswith("pipeline.core.") and _core_package(n) not in CORE_LAYERS
    ]
    assert not loose, f"core modules outside the domain packages {sorted(CORE_LAYERS)}: {loose}"


def test_core_packages_import_only_the_layers_below_them():
    for name in MODULES:
        own = _core_package(name)
        if own is None:
            continue
        upward = sorted(
            m
            for m in imports_of(name)
            if (pkg := _core_package(m)) not in (None, own) and CORE_LAYERS[pkg] >= CORE_LAYERS[own]
        )
        assert not upward, f"{name} ({own}) imports from its layer or above: {upward}"


def test_stages_and_tools_stay_apart():
    for name in STAGES:
        tools = sorted(m for m in imports_of(name) if m in TOOLS)
        assert not tools, f"stage {name} imports tool(s) {tools}"
    for name in TOOLS:
        stages = sorted(m for m in imports_of(name) if m in STAGES)
        assert not stages, f"tool {name} imports stage module(s) {stages}: share them via core"
