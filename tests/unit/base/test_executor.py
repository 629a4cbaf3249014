"""Per-recording jobs side by side: local processes, and a local Ray cluster when ray is there."""

from __future__ import annotations

import shlex
import shutil
import sys
from pathlib import Path

import polars as pl
import pytest
from builders import REPO

from pipeline.core.base.executor import Job, run_jobs


def test_local_jobs_share_the_cores_and_report_in_order(tmp_path):
    py = shlex.quote(sys.executable)
    show = "import os; print(os.environ['OMP_NUM_THREADS'], os.environ['POLARS_MAX_THREADS'])"
    jobs = [
        Job(f"job{i}", f"{py} -c {shlex.quote(show)}; exit {i % 2}", str(tmp_path))
        for i in range(4)
    ]
    seen = []
    results = run_jobs(jobs, "local", workers=2, cores=4, on_done=seen.append)
    assert [r.name for r in results] == ["job0", "job1", "job2", "job3"]
    assert [r.returncode for r in results] == [0, 1, 0, 1]
    assert all(r.output_tail == "2 2" for r in results)  # 4 cores / 2 workers
    assert sorted(r.name for r in seen) == [r.name for r in results]


def test_unknown_executor_and_missing_directory_are_refused(tmp_path):
    with pytest.raises(ValueError, match="executor"):
        run_jobs([Job("a", "true", str(tmp_path))], "slurm")
    with pytest.raises(ValueError, match="does not exist"):
        run_jobs([Job("a", "true", str(tmp_path / "nope"))])


def _one_recording_campaign(campaign: Path, recording: str, dst: Path) -> Path:
    shutil.copytree(campaign, dst)
    others = {p.stem for p in (dst / "radar").glob("*.mcap")} - {recording}
    for f in [*(dst / "radar").iterdir(), *(dst / "labels").iterdir()]:
        if f.name.split(".")[0] in others:  # the recording, its label CSV and boxes
            f.unlink()
    return dst


@pytest.mark.slow  # a local Ray instance takes 10-40 s to start on 2 cores
def test_ray_runs_two_recordings_ingest_like_the_campaign_run(tiny_run, tmp_path):
    pytest.importorskip("ray")
    recordings = sorted(p.stem for p in (tiny_run.campaign / "radar").glob("*.mcap"))[:2]
    assert len(recordings) == 2
    jobs = []
    for rec in recordings:
        campaign = _one_recording_campaign(tiny_run.campaign, rec, tmp_path / rec / "campaign")
        cmd = (
            f"{shlex.quote(sys.executable)} -m pipeline.stages.ingest --campaign {campaign} "
            f"--out-root {tmp_path / rec / 'out'} --params {REPO / 'params.yaml'}"
        )
        jobs.append(Job(rec, cmd, str(REPO)))
    results = run_jobs(jobs, "ray", workers=2, cores=2)
    assert [r.returncode for r in results] == [0, 0], [r.output_tail for r in results]
    for rec in recordings:
        got = pl.read_parquet(tmp_path / rec / "out/processed/ingest/points" / f"{rec}.parquet")
        want = pl.read_parquet(tiny_run.root / "processed/ingest/points" / f"{rec}.parquet")
        assert got.equals(want)
