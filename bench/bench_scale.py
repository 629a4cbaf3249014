"""Cost of the data stages as the campaign grows: `paper` against `x10` in one run.

    .venv/bin/python bench/bench_scale.py                       # paper and x10 (about 1 h here)
    .venv/bin/python bench/bench_scale.py --profiles tiny,paper # a quick look
    .venv/bin/python bench/bench_scale.py --no-absorb           # skip the new-recording run
    .venv/bin/python bench/bench_scale.py --absorb-only         # x10 in one dvc repro, then
                                                                # only the new-recording run

For each profile, in a temporary git copy of this repository: `dvc repro` of every stage up to
`window` (raw/dvc.yaml:simulate included), one stage at a time (`dvc repro -s`), each measured
as a child process with os.wait4: wall time, CPU time (user + system) and peak resident
memory (the largest of dvc and the stage command it runs). Per-recording stages
(`recordings/rec01/dvc.yaml:label`, ...)
are summed per stage (peak: the largest item). Then the ratio of the last profile to the
first, against the targets (time at most 11x; peak RSS at most 3 GB on x10, 1.5 GB on paper).

Absorbing a new recording (last profile): its last recording is held out of the first run
(its MCAP and label files moved aside), then put back: the timed `dvc repro window` that
follows is compared with the same stages on a campaign of that recording alone (target: at
most 1.5x).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common
import yaml
from builders import repo_files

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
LAST_DATA_STAGE = "window"
GB = 1024**3


def env() -> dict:
    e = dict(os.environ)
    e["PATH"] = f"{BIN}{os.pathsep}{e.get('PATH', '')}"
    e["DVC_NO_ANALYTICS"] = "1"
    e["PYTHONUNBUFFERED"] = "1"  # dvc's lines as they happen: stage_times reads their times
    for k, v in (("GIT_AUTHOR_NAME", "bench"), ("GIT_AUTHOR_EMAIL", "bench@example.com")):
        e.setdefault(k, v)
        e.setdefault(k.replace("AUTHOR", "COMMITTER"), v)
    return e


def measured(
    cmd: list[str], cwd: Path, stamps: list | None = None
) -> tuple[float, float, int, str]:
    """(wall s, CPU s, peak RSS bytes, output) of cmd and the children it waited for. With
    ``stamps``, each output line is appended to it as (seconds since the start, line)."""
    t0 = time.monotonic()
    proc = subprocess.Popen(
        cmd, cwd=cwd, env=env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    lines = []
    for line in proc.stdout:  # read as it comes: the time of each line is the point
        lines.append(line)
        if stamps is not None:
            stamps.append((time.monotonic() - t0, line.rstrip("\n")))
    proc.stdout.close()
    _, status, ru = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.monotonic() - t0
    text = "".join(lines)
    if proc.returncode != 0:
        raise SystemExit(f"`{' '.join(cmd)}` failed in {cwd}:\n{text[-3000:]}")
    return wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss * 1024, text


STAGE_LINE = re.compile(r"Running stage '([^']+)'")


def stage_times(stamps: list, wall: float) -> dict[str, float]:
    """Where a `dvc repro`'s wall time went, from its timed output: `dvc before the first
    stage` (reading and checking every stage), each stage that ran (its command and dvc's
    work on its outputs, to the next stage's line) and `dvc after the last stage`."""
    starts = [(t, m.group(1)) for t, line in stamps if (m := STAGE_LINE.search(line))]
    if not starts:
        return {"dvc (nothing ran)": wall}
    out = {"dvc before the first stage": starts[0][0]}
    ends = [t for t, _ in starts[1:]]
    # the last stage ends where dvc prints that the lock is updated for it, else at exit
    last_t = starts[-1][0]
    lock = [t for t, line in stamps if t > last_t and "Updating lock file" in line]
    ends.append(lock[-1] if lock else wall)
    for (t, name), end in zip(starts, ends):
        out[name] = end - t
    out["dvc after the last stage"] = wall - ends[-1]
    return out


def print_stage_times(title: str, times: dict[str, float]) -> None:
    print(f"{title}:")
    for name, t in times.items():
        print(f"  {t:8.1f} s  {name}")


def run(cmd: list[str], cwd: Path) -> str:
    return measured(cmd, cwd)[3]


def dvc(*args: str) -> list[str]:
    return [sys.executable, "-m", "dvc", *args]


def copy_repo(dst: Path) -> Path:
    for f in repo_files(REPO):
        if not f.startswith(("reports/", ".ci-artifacts/")):
            (dst / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / f, dst / f)
    return dst


def set_param(root: Path, dotted: str, value) -> None:
    path = root / "params.yaml"
    params = yaml.safe_load(path.read_text())
    d = params
    *head, last = dotted.split(".")
    for k in head:
        d = d[k]
    d[last] = value
    path.write_text(yaml.safe_dump(params, sort_keys=False))


def refresh_recording_list(root: Path) -> None:
    """Per-recording stages iterate over params.yaml's recording list: set it from the
    campaign (each profile names its recordings differently)."""
    run([sys.executable, "-m", "pipeline.tools.recordings", "--write"], root)


def commit(root: Path, message: str) -> None:
    run(["git", "add", "-A"], root)
    run(["git", "commit", "-q", "--allow-empty", "-m", message], root)


def stage_order(root: Path) -> list[str]:
    """The stages `window` needs, each after what it depends on (DVC's graph)."""
    import networkx as nx
    from dvc.repo import Repo

    with contextlib.chdir(root), Repo(".") as repo:  # addresses are relative to the cwd
        graph = repo.index.graph  # an edge from each stage to the stages it depends on
        target = next(s for s in graph.nodes if s.addressing == LAST_DATA_STAGE)
        needed = nx.descendants(graph, target) | {target}
        return [s.addressing for s in reversed(list(nx.topological_sort(graph))) if s in needed]


def group(address: str) -> str:
    return address.split(":")[-1].split("@")[0]


def repro_each(root: Path, stages: list[str]) -> dict[str, dict]:
    per: dict[str, dict] = {}
    for s in stages:
        wall, cpu, rss, _ = measured(dvc("repro", "-s", s), root)
        g = per.setdefault(group(s), {"wall": 0.0, "cpu": 0.0, "rss": 0, "items": 0})
        g["wall"] += wall
        g["cpu"] += cpu
        g["rss"] = max(g["rss"], rss)
        g["items"] += 1
        print(f"  {s}: {wall:.1f} s wall, {cpu:.1f} s CPU, {rss / GB:.2f} GB", flush=True)
    return per


def recording_files(campaign: Path, recording: str) -> list[Path]:
    return [
        f
        for d in ("radar", "labels")
        if (campaign / d).is_dir()
        for f in (campaign / d).iterdir()
        if f.name.split(".")[0] == recording
    ]


def bench_profile(profile: str, base: Path, absorb: bool, per_stage: bool = True) -> dict:
    root = copy_repo(base / profile / "repo")
    set_param(root, "simulate.profile", profile)
    run(["git", "init", "-q", "-b", "main"], root)
    commit(root, f"bench: {profile}")
    print(f"[{profile}] simulate", flush=True)
    sim = measured(dvc("repro", "raw/dvc.yaml:simulate"), root)
    campaign = root / "raw" / "simulated"
    held: list[Path] = []
    held_out = None
    if absorb:
        held_out = sorted(p.stem for p in (campaign / "radar").glob("*.mcap"))[-1]
        aside = base / profile / "held_out"
        aside.mkdir()
        for f in recording_files(campaign, held_out):
            held.append(f)
            shutil.move(f, aside / f.name)
        # the campaign folder is simulate's output: stop DVC from restoring the held-out file
        run(dvc("commit", "-f", "raw/dvc.yaml:simulate"), root)
    refresh_recording_list(root)
    commit(root, "bench: recordings")
    stages = [s for s in stage_order(root) if not s.endswith("simulate")]
    print(f"[{profile}] {len(stages)} stages to {LAST_DATA_STAGE}", flush=True)
    per = {"simulate": {"wall": sim[0], "cpu": sim[1], "rss": sim[2], "items": 1}}
    if per_stage:
        per.update(repro_each(root, stages))
    else:  # --absorb-only: the campaign in one `dvc repro` (no per-stage figures)
        wall, cpu, rss, _ = measured(dvc("repro", LAST_DATA_STAGE), root)
        per["all data stages"] = {"wall": wall, "cpu": cpu, "rss": rss, "items": len(stages)}
        print(f"  dvc repro {LAST_DATA_STAGE}: {wall:.1f} s wall, {cpu:.1f} s CPU", flush=True)
    result = {"per_stage": per}
    if absorb and held:
        aside = base / profile / "held_out"
        for f in held:
            shutil.move(aside / f.name, f)
        run(dvc("commit", "-f", "raw/dvc.yaml:simulate"), root)
        refresh_recording_list(root)
        commit(root, f"bench: add {held_out}")
        stamps: list = []
        wall, cpu, rss, text = measured(dvc("repro", LAST_DATA_STAGE), root, stamps)
        ran = STAGE_LINE.findall(text)
        alone, alone_times = bench_alone(base / profile, campaign, held_out)
        result["absorb"] = {
            "recording": held_out,
            "wall": wall,
            "cpu": cpu,
            "rss": rss,
            "stages_run": ran,
            "times": stage_times(stamps, wall),
            "alone_wall": alone,
            "alone_times": alone_times,
        }
    return result


def bench_alone(base: Path, campaign: Path, recording: str) -> tuple[float, dict]:
    """Wall time of the data stages on a campaign of that one recording (no simulate), and
    where it went (stage_times)."""
    root = copy_repo(base / "alone")
    single = root / "raw" / "single"
    shutil.copytree(campaign, single, ignore=shutil.ignore_patterns("radar", "labels"))
    for d in ("radar", "labels"):
        (single / d).mkdir(exist_ok=True)
        for f in recording_files(campaign, recording):
            if f.parent.name == d:
                shutil.copy2(f, single / d / f.name)
    set_param(root, "data.campaign", "raw/single")
    run(["git", "init", "-q", "-b", "main"], root)
    refresh_recording_list(root)
    commit(root, "bench: one recording")
    stamps: list = []
    wall = measured(dvc("repro", LAST_DATA_STAGE), root, stamps)[0]
    return wall, stage_times(stamps, wall)


def main() -> None:
    ap = _common.parser("bench_scale", __doc__)
    ap.add_argument("--profiles", default="paper,x10")
    ap.add_argument("--no-absorb", action="store_true")
    ap.add_argument(
        "--absorb-only",
        action="store_true",
        help="only the last profile, built in one `dvc repro`, then the new-recording run",
    )
    ap.add_argument("--keep", type=Path, default=None, help="work here and keep the copies")
    a = ap.parse_args()
    bench = _common.Run("bench_scale", a)
    profiles = a.profiles.split(",")
    if a.absorb_only:
        profiles = profiles[-1:]
    base = a.keep or Path(tempfile.mkdtemp(prefix="bench_scale_"))
    base.mkdir(parents=True, exist_ok=True)
    try:
        results = {
            p: bench_profile(
                p, base, absorb=not a.no_absorb and p == profiles[-1], per_stage=not a.absorb_only
            )
            for p in profiles
        }
    finally:
        if a.keep is None:
            shutil.rmtree(base, ignore_errors=True)
    first, last = profiles[0], profiles[-1]
    print(f"\nper stage: wall s / CPU s / peak RSS GB; ratio {last}/{first}")
    print(f"{'stage':<16}" + "".join(f"{p:>24}" for p in profiles) + f"{'ratio (time, RSS)':>20}")
    for s in results[last]["per_stage"]:
        row = f"{s:<16}"
        for p in profiles:
            r = results[p]["per_stage"].get(s)
            row += f"{r['wall']:>9.1f}{r['cpu']:>8.1f}{r['rss'] / GB:>7.2f}" if r else f"{'-':>24}"
        a0, a1 = results[first]["per_stage"].get(s), results[last]["per_stage"][s]
        if a0:
            row += f"{a1['wall'] / max(a0['wall'], 1e-9):>12.1f}x{a1['rss'] / a0['rss']:>7.1f}x"
        print(row)
    tot = {p: sum(r["wall"] for r in results[p]["per_stage"].values()) for p in profiles}
    peak = {p: max(r["rss"] for r in results[p]["per_stage"].values()) for p in profiles}
    print(
        "total wall: "
        + ", ".join(f"{p} {tot[p]:.0f} s" for p in profiles)
        + f"; ratio {tot[last] / tot[first]:.1f}x (target <= 11x)"
    )
    print("peak RSS: " + ", ".join(f"{p} {peak[p] / GB:.2f} GB" for p in profiles))
    ab = results[last].get("absorb")
    if ab:
        print(
            f"absorbing {ab['recording']} into {last}: {ab['wall']:.1f} s wall "
            f"({len(ab['stages_run'])} stages ran: {', '.join(ab['stages_run'])}); that "
            f"recording alone: {ab['alone_wall']:.1f} s; ratio "
            f"{ab['wall'] / ab['alone_wall']:.2f}x (target <= 1.5x)"
        )
        print_stage_times(f"where the absorb's {ab['wall']:.1f} s went", ab["times"])
        print_stage_times(f"where the alone run's {ab['alone_wall']:.1f} s went", ab["alone_times"])
    for p in profiles:
        bench.row(run=f"{p}: every data stage", wall_s=round(tot[p]), peak_rss_gb=peak[p] / GB)
    if ab:
        bench.row(
            run=f"absorb {ab['recording']} into {last}",
            wall_s=round(ab["wall"], 1),
            ratio=round(ab["wall"] / ab["alone_wall"], 2),
        )
    bench.finish(
        {"run": "run", "wall_s": "wall s", "peak_rss_gb": "peak RSS GB", "ratio": "vs alone"},
        note="`dvc repro` of every stage up to window in a temporary git copy. Targets: "
        "x10 <= 11x paper; absorbing one recording <= 1.5x that recording alone.",
    )


if __name__ == "__main__":
    main()
