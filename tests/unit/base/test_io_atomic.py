"""Outputs complete or absent: core.base.files's atomic folder writer, manifests, readers."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import polars as pl
import pytest
import yaml
from builders import REPO

from pipeline.core.base import files
from pipeline.core.base.files import (
    MANIFEST,
    IncompleteOutputError,
    check_complete,
    output_dir,
    read_table,
    write_json,
    write_parquet,
)

ROOT = REPO


def _frame(n: int) -> pl.DataFrame:
    return pl.DataFrame({"recording": ["r"] * n, "stamp_ns": list(range(n))})


def _write(path: Path, n_files: int, stage: str = "merge_labels") -> None:
    with output_dir(path, stage) as tmp:
        for i in range(n_files):
            write_parquet(_frame(i + 1), tmp / f"rec{i:02d}.parquet")


def test_output_dir_writes_manifest_last_and_renames(tmp_path):
    out = tmp_path / "processed/labeled/points"
    _write(out, 3)
    m = json.loads((out / MANIFEST).read_text())
    assert m["stage"] == "merge_labels" and m["rows"] == 1 + 2 + 3
    assert sorted(m["files"]) == ["rec00.parquet", "rec01.parquet", "rec02.parquet"]
    assert check_complete(out)["content_sha256"] == m["content_sha256"]
    assert read_table(out).height == 6
    assert sorted(p.name for p in out.parent.iterdir()) == ["points"]  # no stray sibling


def test_manifest_is_deterministic(tmp_path):
    _write(tmp_path / "a", 2)
    _write(tmp_path / "b", 2)
    assert (tmp_path / "a" / MANIFEST).read_bytes() == (tmp_path / "b" / MANIFEST).read_bytes()


def test_modes_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        out = tmp_path / "o"
        _write(out, 1)
        write_parquet(_frame(2), tmp_path / "single.parquet")
        write_json({"a": 1}, tmp_path / "x.json")
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o755
    for f in (out / "rec00.parquet", out / MANIFEST, tmp_path / "single.parquet"):
        assert stat.S_IMODE(f.stat().st_mode) == 0o644, f
    assert stat.S_IMODE((tmp_path / "x.json").stat().st_mode) == 0o644


def test_an_error_keeps_the_old_output(tmp_path):
    out = tmp_path / "processed/labeled/points"
    _write(out, 2)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(RuntimeError), output_dir(out, "merge_labels") as tmp:
        write_parquet(_frame(9), tmp / "rec00.parquet")
        raise RuntimeError("killed")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in out.parent.iterdir()) == ["points"]


_KILL = """
import os, signal, sys
import polars as pl
from pipeline.core.base.files import output_dir, write_parquet
with output_dir(sys.argv[1], "merge_labels") as tmp:
    for i in range(12):
        if i == 3:
            os.kill(os.getpid(), signal.SIGKILL)
        write_parquet(pl.DataFrame({"x": [i]}), tmp / f"rec{i:02d}.parquet")
"""


@pytest.mark.parametrize("had_old", [True, False])
def test_a_kill_leaves_the_old_output_or_none(tmp_path, had_old):
    out = tmp_path / "processed/labeled/points"
    if had_old:
        _write(out, 2)
    proc = subprocess.run(
        [sys.executable, "-c", _KILL, str(out)],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert proc.returncode == -9
    if had_old:
        assert check_complete(out)["rows"] == 3
    else:
        assert not out.exists()
        with pytest.raises(FileNotFoundError, match="merge_labels"):
            read_table(out)
    assert (out.parent / ".points.tmp").is_dir()  # the killed run's sibling, ignored ...
    _write(out, 4)  # ... and cleared by the next run
    assert sorted(p.name for p in out.parent.iterdir()) == ["points"]


@pytest.mark.parametrize("damage", ["no-manifest", "missing", "extra", "truncated"])
def test_readers_refuse_an_incomplete_folder_naming_the_stage(tmp_path, damage):
    out = tmp_path / "processed/labeled/points"
    _write(out, 3)
    if damage == "no-manifest":
        (out / MANIFEST).unlink()
    elif damage == "missing":
        (out / "rec02.parquet").unlink()
    elif damage == "extra":
        write_parquet(_frame(1), out / "stray.parquet")
    else:
        f = out / "rec01.parquet"
        f.write_bytes(f.read_bytes()[:-10])
    with pytest.raises(IncompleteOutputError, match=r"`merge_labels_report` stage \(`dvc repro"):
        read_table(out)


def test_verify_hashes_finds_a_same_size_change(tmp_path):
    out = tmp_path / "o"
    _write(out, 1)
    f = out / "rec00.parquet"
    b = bytearray(f.read_bytes())
    b[10] ^= 0xFF
    f.write_bytes(bytes(b))
    check_complete(out, verify_hashes=False)  # sizes match: only a name listing passes
    with pytest.raises(IncompleteOutputError, match=r"changed: \['rec00.parquet'\]"):
        check_complete(out)  # every reader verifies the sha256
    with pytest.raises(IncompleteOutputError, match="rec00.parquet"):
        read_table(out)


def test_output_stages_match_dvc_yaml():
    outs: dict[str, str] = {}
    for dvcfile in (ROOT / "dvc.yaml", ROOT / "raw/dvc.yaml"):
        for name, stage in yaml.safe_load(dvcfile.read_text())["stages"].items():
            for o in stage.get("outs", []):
                outs[o if isinstance(o, str) else next(iter(o))] = name
    for path, stage in files.OUTPUT_STAGES.items():
        # a folder of per-recording files: the stage that writes its manifest (its *_report)
        assert outs.get(path, outs.get(f"{path}/{files.MANIFEST}")) == stage, path


def test_ingest_on_a_truncated_mcap_leaves_the_old_points_or_none(tmp_path):
    from builders.campaign import random_frames, write_campaign

    from pipeline.core.inputs.radar_mcap import RadarFileError, write_pointcloud2_mcap
    from pipeline.stages.ingest import run_ingest

    camp = write_campaign(tmp_path)
    out = tmp_path / "out"
    run_ingest(camp, out)
    points = out / "processed/ingest/points"
    before = {p.name: p.read_bytes() for p in points.iterdir()}
    assert "_manifest.json" in before and (out / "processed/ingest/poses" / MANIFEST).is_file()
    write_pointcloud2_mcap(camp / "radar/rec_c.mcap", random_frames(8, seed=12)[0])
    data = (camp / "radar/rec_c.mcap").read_bytes()
    (camp / "radar/rec_c.mcap").write_bytes(data[: len(data) // 2])
    with pytest.raises(RadarFileError, match="rec_c.mcap"):
        run_ingest(camp, out)
    assert {p.name: p.read_bytes() for p in points.iterdir()} == before  # rec_a, rec_b: old
    fresh = tmp_path / "fresh"
    with pytest.raises(RadarFileError):
        run_ingest(camp, fresh)
    assert not (fresh / "processed/ingest/points").exists()  # none, not the ones before it
