"""Which DVC stages are stale and which of them can run side by side (for pipeline.tools.backfill).

DVC's graph has an edge from a stage to each stage it depends on. A stale stage is *ready*
when nothing upstream of it is stale: every ready set is independent (one ready stage is
never upstream of another), so its stages can run at once. After they ran and were
committed (`dvc commit`, which records their deps and outputs in dvc.lock exactly as
`dvc repro` would), the next round's ready set is computed from a fresh status.
"""

from __future__ import annotations

from dataclasses import dataclass

from pipeline.core.base import paths

PER_RECORDING = f"{paths.RECORDINGS_DIR}/"  # recordings/<rec>/dvc.yaml:<stage>


@dataclass(frozen=True)
class PlannedStage:
    address: str  # "split", "recordings/rec01/dvc.yaml:sync", "raw/dvc.yaml:simulate"
    cmd: str
    wdir: str


def _stage_cmd(stage) -> str:
    cmd = stage.cmd
    return " && ".join(cmd) if isinstance(cmd, list) else str(cmd)


def in_scope(repo, targets: list[str] | None) -> set[str]:
    """Addresses of the targets and everything upstream of them. No targets: every
    per-recording stage (recordings/<rec>/dvc.yaml; a foreach item `name@item` too) and what
    it depends on."""
    import networkx as nx

    graph = repo.index.graph
    by_address = {s.addressing: s for s in graph.nodes}
    if targets:
        unknown = [
            t
            for t in targets
            if t not in by_address and not any(_group(a) == t for a in by_address)
        ]
        if unknown:
            raise ValueError(
                f"backfill: no stage {', '.join(unknown)} in this repository's dvc.yaml files "
                f"(stages: {', '.join(sorted(by_address))[:600]})"
            )
        roots = [s for a, s in by_address.items() if a in targets or _group(a) in targets]
    else:
        roots = [s for a, s in by_address.items() if "@" in a or a.startswith(PER_RECORDING)]
    scope = set()
    for s in roots:
        scope.add(s.addressing)
        scope |= {d.addressing for d in nx.descendants(graph, s)}
    return scope


def _group(address: str) -> str:
    """The stage's name without its recording or foreach item: `sync` for every recording's."""
    return address.split(":")[-1].split("@")[0]


def ready_stages(repo, scope: set[str]) -> tuple[list[PlannedStage], set[str]]:
    """(the stale stages in scope with nothing stale upstream, every stale stage in scope)."""
    import networkx as nx

    graph = repo.index.graph
    # Only the stages in scope (what `dvc status` does for each): a backfill of the data
    # stages never hashes the training stages' inputs, round after round.
    with repo.lock:  # as `repo.status()` takes it: a stage's status reads under the lock
        stale = {s.addressing for s in graph.nodes if s.addressing in scope and s.status(True)}
    ready = []
    for s in graph.nodes:
        if s.addressing not in stale:
            continue
        upstream = {d.addressing for d in nx.descendants(graph, s)}
        if upstream & stale:
            continue
        ready.append(PlannedStage(s.addressing, _stage_cmd(s), s.wdir))
    return sorted(ready, key=lambda p: p.address), stale
