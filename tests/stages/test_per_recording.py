"""The per-recording parts of the data stages (dvc.yaml's foreach stages and their *_report
stages) give the same bytes as the whole-campaign runs, on the tiny
simulated campaign; with sync.estimate_offset too. No DVC here: tests/e2e/test_incremental.py
runs the same through `dvc repro`."""

from __future__ import annotations

import hashlib
import importlib
from pathlib import Path

import pytest
import yaml
from builders.campaign import campaign_params

from pipeline.core.inputs.recordings import campaign_recordings

PARTS = {  # stage -> the commands of dvc.yaml, in DAG order (`{}`: each recording)
    "ingest": [["--logs"], ["--recording", "{}"], ["--report"]],
    "sync": [["--offsets"], ["--recording", "{}"], ["--report"]],
    "label_gps": [["--recording", "{}"], ["--report"]],
    "label_region": [["--recording", "{}"], ["--report"]],
    "merge_labels": [["--recording", "{}"], ["--report"]],
    "extra_inputs": [["--recording", "{}"], ["--report"]],
}
# Written only by the per-recording parts (their inputs to the *_report stages).
PER_RECORDING_ONLY = (
    "processed/stats/",
    "processed/ingest/inputs/",
    "processed/ingest/logs.json",
    "processed/sync/offsets.json",
    "processed/sync/poses/",
    "processed/labels/gps/",
    "processed/labels/region/",
)


def _run(stage: str, args: list[str], campaign: Path, root: Path, params: Path) -> None:
    mod = importlib.import_module(f"pipeline.stages.{stage}")
    if stage != "extra_inputs":  # it reads processed/ only
        args = [*args, "--campaign", str(campaign)]
    mod.main([*args, "--out-root", str(root), "--params", str(params)])


def _per_recording(campaign: Path, root: Path, params: Path, stages=tuple(PARTS)) -> None:
    for stage in stages:
        for part in PARTS[stage]:
            recs = campaign_recordings(campaign) if "{}" in part else [None]
            for rec in recs:
                _run(stage, [a.format(rec) for a in part], campaign, root, params)


def _digests(root: Path) -> dict[str, str]:
    out = {}
    for top in ("processed", "reports"):
        for f in sorted((root / top).rglob("*")):
            rel = f.relative_to(root).as_posix()
            if f.is_file() and not rel.startswith(PER_RECORDING_ONLY):
                out[rel] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


def test_per_recording_parts_give_the_whole_campaigns_bytes(tiny_run, tmp_path):
    params = campaign_params(tmp_path, tiny_run.campaign)
    root = tmp_path / "out"
    _per_recording(tiny_run.campaign, root, params)
    want, got = _digests(tiny_run.root), _digests(root)
    assert sorted(got) == sorted(want)
    assert [f for f in want if want[f] != got[f]] == []
    # each recording's stats carry the manifest entry of its file
    assert (root / "processed/stats/ingest").is_dir()


@pytest.mark.parametrize("estimate", [True])
def test_sync_with_estimated_offsets_matches_the_whole_campaign(tiny_run, tmp_path, estimate):
    params = campaign_params(tmp_path, tiny_run.campaign, estimate_offset=estimate)
    whole, parts = tmp_path / "whole", tmp_path / "parts"
    _run("ingest", [], tiny_run.campaign, whole, params)
    _run("sync", [], tiny_run.campaign, whole, params)
    _per_recording(tiny_run.campaign, parts, params, ("ingest", "sync"))
    for rel in (
        "reports/data/sync.json",
        *(f"processed/sync/points/{r}.parquet" for r in campaign_recordings(tiny_run.campaign)),
        "processed/sync/points/_manifest.json",
    ):
        assert (whole / rel).read_bytes() == (parts / rel).read_bytes(), rel


def test_a_recording_taken_off_the_list_is_pruned_from_the_folders(tiny_run, tmp_path):
    params = campaign_params(tmp_path, tiny_run.campaign)
    root = tmp_path / "out"
    _per_recording(tiny_run.campaign, root, params)
    recs = campaign_recordings(tiny_run.campaign)
    camp = tmp_path / "camp"
    import shutil

    shutil.copytree(tiny_run.campaign, camp)
    (camp / "radar" / f"{recs[-1]}.mcap").unlink()
    params = campaign_params(tmp_path, camp)
    for stage in PARTS:
        _run(stage, ["--report"], camp, root, params)
    for folder in (
        "processed/ingest/points",
        "processed/sync/points",
        "processed/labeled/points",
        "processed/extra_inputs",
    ):
        names = sorted(p.name for p in (root / folder).iterdir())
        assert names == ["_manifest.json", *(f"{r}.parquet" for r in recs[:-1])], folder
    ingest = yaml.safe_load((root / "reports/data/ingest.json").read_text())
    assert sorted(ingest["recordings"]) == recs[:-1]


def test_a_later_flight_log_leaves_an_earlier_recordings_pose_slice_unchanged(tiny_run):
    """The slice a recording's sync reads (sync_offsets) is cut to its span: rows appended
    after it (a new flight later in the day) do not change its bytes, so DVC reruns nothing."""
    import json

    import numpy as np

    from pipeline.core.base.files import read_table
    from pipeline.core.inputs.campaign import load_campaign
    from pipeline.core.labelling.sync import Track, pose_slice

    campaign = load_campaign(tiny_run.campaign)
    root = tiny_run.root
    tracks = {
        d: Track.from_poses(read_table(root / f"processed/ingest/poses/{d}.parquet"))
        for d in campaign.drones
    }
    head = json.loads((root / "reports/data/sync.json").read_text())
    ingest = json.loads((root / "reports/data/ingest.json").read_text())["recordings"]
    first = min(ingest, key=lambda r: ingest[r]["stamp_last_ns"])
    span = ingest[first]["stamp_first_ns"], ingest[first]["stamp_last_ns"]
    before = pose_slice(campaign, tracks, head["offsets"], *span)
    assert 0 < before.height < sum(len(t) for t in tracks.values())

    def later(t: Track) -> Track:  # one hour more of the same flight, an hour later
        shift = int(t.t_ns[-1] - t.t_ns[0]) + 3_600_000_000_000
        cat = lambda a, b: np.concatenate([a, b])  # noqa: E731
        return Track(
            cat(t.t_ns, t.t_ns + shift),
            *(cat(getattr(t, c), getattr(t, c)) for c in ("e", "n", "u", "yaw", "pitch", "roll")),
            t.pitch_roll_logged,
        )

    grown = {d: later(t) for d, t in tracks.items()}
    assert pose_slice(campaign, grown, head["offsets"], *span).equals(before)
