"""A campaign that grows flight by flight: after a full `dvc repro` of the
tiny profile, adding one recording reruns only that recording's per-recording stages and the
campaign-wide steps; removing it again gives back the reports of before, byte for byte.

Runs in a copy of the tiny end-to-end repository (tests/builders/e2e.py, built once per session).
There the campaign is made a DVC-tracked folder (`dvc add`), as a real campaign is:
raw/dvc.yaml's `simulate` would otherwise rewrite it. docs/GUIDE.md's "Adding a flight" is the
recipe followed here.
"""

from __future__ import annotations

import re
import resource
import shutil
import sys
import time
from pathlib import Path

import pytest
import yaml
from builders.e2e import REPRO_TIMEOUT_S, dvc, e2e_repo, private_copy, run

pytestmark = pytest.mark.slow

PER_RECORDING = ("ingest", "label", "pack")
# What a new recording may rerun besides its own stages: the checks, the campaign-wide steps
# (cheap: logs, offsets, the reports that sum per-recording counts) and what follows them.
CAMPAIGN_WIDE = {
    "raw/dvc.yaml:check_params",
    "check_inputs",
    "ingest_logs",
    "ingest_report",
    "sync_offsets",
    "sync_report",
    "label_gps_report",
    "label_region_report",
    "merge_labels_report",
    "extra_inputs_report",
    "window",
}
NEW = "tiny03_copy"


def recording_of(address: str) -> str | None:
    """`recordings/<rec>/dvc.yaml:<stage>` -> <rec>; None for a campaign-wide stage."""
    m = re.match(r"^recordings/([^/]+)/dvc\.yaml:", address)
    return m.group(1) if m else None


def ran(log: str) -> list[str]:
    return re.findall(r"Running stage '([^']+)'", log)


def status_stages(root: Path) -> set[str]:
    """The stale stages up to `window` (what this test is about; training is not)."""
    out = dvc("status", "--with-deps", "window", cwd=root).stdout
    return {m.group(1) for m in re.finditer(r"^(\S[^\s:]*(?::\S+)?):\s*$", out, re.M)}


def _timed(root: Path, *args: str) -> tuple[str, float, float]:
    """`dvc <args>`: its stdout, wall seconds, CPU seconds of the processes it ran."""
    r0, t0 = resource.getrusage(resource.RUSAGE_CHILDREN), time.monotonic()
    out = dvc(*args, cwd=root, timeout=REPRO_TIMEOUT_S).stdout
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    return out, time.monotonic() - t0, cpu


@pytest.fixture(scope="module")
def grown(tmp_path_factory):
    root = private_copy(e2e_repo(tmp_path_factory).root, tmp_path_factory.mktemp("inc") / "repo")
    # The campaign as a real one: a dvc-added folder, no simulate stage.
    raw = yaml.safe_load((root / "raw/dvc.yaml").read_text())
    del raw["stages"]["simulate"]
    (root / "raw/dvc.yaml").write_text(yaml.safe_dump(raw, sort_keys=False))
    dvc("add", "raw/simulated", cwd=root)
    assert status_stages(root) == set(), "the same campaign, dvc-added, made a stage stale"
    snap = {p: (root / p).read_bytes() for p in SNAPSHOT}
    # Add a flight: a copy of a recording under a new name (same times: the logs cover it).
    radar = root / "raw/simulated/radar"
    shutil.copy2(radar / "tiny01_mixed.mcap", radar / f"{NEW}.mcap")
    dvc("add", "raw/simulated", cwd=root)
    run([sys.executable, "-m", "pipeline.tools.recordings", "--write"], root)
    status = status_stages(root)
    log, absorb_s, absorb_cpu = _timed(root, "repro", "window")
    print(
        f"\ntiny, dvc repro window: absorbing one new recording {absorb_s:.1f} s wall "
        f"({absorb_cpu:.1f} s CPU)"
    )
    return root, status, ran(log), snap


SNAPSHOT = (
    "reports/data/ingest.json",
    "reports/data/sync.json",
    "reports/labels/gps.json",
    "reports/labels/region.json",
    "reports/labels/dataset.json",
    "reports/labels/dataset.md",
    "reports/labels/quality.json",
    "processed/ingest/points/_manifest.json",
    "processed/sync/points/_manifest.json",
    "processed/labeled/points/_manifest.json",
    "processed/labels/gps.parquet",
    "processed/extra_inputs/_manifest.json",
    "reports/data/extra_inputs.json",
    "reports/data/window.json",
    "processed/windows/meta.json",
    "processed/windows/extra_meta.json",
)


def test_status_names_only_the_new_recordings_stages(grown):
    _, status, _, _ = grown
    per_rec = {s for s in status if recording_of(s)}
    assert per_rec, status
    assert {recording_of(s) for s in per_rec} == {NEW}, status
    assert status - per_rec <= CAMPAIGN_WIDE, status


def test_repro_runs_the_new_recordings_share_and_the_campaign_wide_steps(grown):
    _, _, stages, _ = grown
    mine = sorted(f"recordings/{NEW}/dvc.yaml:{s}" for s in PER_RECORDING)
    assert sorted(s for s in stages if recording_of(s)) == mine, stages
    assert set(s for s in stages if not recording_of(s)) <= CAMPAIGN_WIDE, stages


def test_the_new_recording_is_in_the_reports(grown):
    import json

    root, _, _, _ = grown
    ingest = json.loads((root / "reports/data/ingest.json").read_text())
    assert NEW in ingest["recordings"]
    same = ingest["recordings"][NEW]
    assert same["points"] == ingest["recordings"]["tiny01_mixed"]["points"]
    dataset = json.loads((root / "reports/labels/dataset.json").read_text())
    assert NEW in dataset["recordings"]
    assert (root / f"processed/labeled/points/{NEW}.parquet").is_file()


def test_removing_it_again_gives_back_the_reports_of_before(grown):
    root, _, _, snap = grown
    (root / f"raw/simulated/radar/{NEW}.mcap").unlink()
    dvc("add", "raw/simulated", cwd=root)
    run([sys.executable, "-m", "pipeline.tools.recordings", "--write"], root)
    stages = ran(dvc("repro", "window", cwd=root).stdout)
    assert [s for s in stages if recording_of(s)] == [], stages
    assert not (root / f"recordings/{NEW}").exists()  # its dvc.yaml and dvc.lock are gone
    for p, data in snap.items():
        assert (root / p).read_bytes() == data, p
    assert not (root / f"processed/labeled/points/{NEW}.parquet").exists()
    assert not (root / f"processed/stats/ingest/{NEW}.json").exists()
    assert not (root / f"processed/extra_inputs/{NEW}.parquet").exists()
    assert not (root / f"processed/packed/{NEW}").exists()
    assert not (root / f"processed/split/{NEW}.parquet").exists()


def test_a_per_recording_parameter_reruns_those_stages_through_their_digest(tmp_path_factory):
    # The per-recording stages list no `params:` (DVC would parse params.yaml once per
    # recording and stage): their parameters are values in processed/code/<stage>.json, which
    # code_digests writes and DVC tracks through it. A change must still make them stale.
    root = private_copy(e2e_repo(tmp_path_factory).root, tmp_path_factory.mktemp("par") / "repo")
    assert status_stages(root) == set()
    params = yaml.safe_load((root / "params.yaml").read_text())
    params["gate"]["epsilon_m"] += 0.5  # the M300 gate's margin: label reads it, not ingest
    (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    out = dvc("status", "--with-deps", "window", cwd=root).stdout
    assert "code_digests" in status_stages(root) and re.search(r"modified:\s+gate\b", out), out
    stages = ran(dvc("repro", "window", cwd=root, timeout=REPRO_TIMEOUT_S).stdout)
    recordings = params["data"]["recordings"]
    assert {f"recordings/{r}/dvc.yaml:label" for r in recordings} <= set(stages), stages
    assert not [s for s in stages if s.endswith(":ingest")], stages
    assert status_stages(root) == set()
