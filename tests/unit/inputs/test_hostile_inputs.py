"""Hostile and broken input: no write escapes its folder, no tiny file exhausts
the machine, no edit or full disk goes unnoticed. The seeded suite over every reader is
tests/unit/inputs/test_fuzz_readers.py; these are the issue's own cases, one by one."""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from builders import REPO
from builders.campaign import BOXES_YAML, CAMPAIGN_YAML, T0, TOPIC, random_frames, yaml_bomb

from pipeline.core.base import files
from pipeline.core.base.cli import run_guarded
from pipeline.core.base.names import NameError_, check_name, name_problem
from pipeline.core.base.params import ParamsError, load_params
from pipeline.core.base.yaml_safe import YamlError, load_yaml, loads_json, loads_yaml
from pipeline.core.inputs.boxes import BoxFileError, load_boxes
from pipeline.core.inputs.campaign import CampaignError, load_campaign
from pipeline.core.inputs.radar_mcap import (
    RadarFileError,
    pointcloud2_message,
    read_radar_mcap,
    write_pointcloud2_mcap,
)
from pipeline.core.learning.model_io import ModelDirError, read_meta

# ------------------------------------------------------------------ bounded YAML


@pytest.mark.parametrize("kind", ["campaign", "params", "boxes"])
def test_a_1kb_alias_bomb_is_refused_at_once(kind, tmp_path):
    if kind == "boxes":
        f, text = tmp_path / "labels" / "r.boxes.yaml", BOXES_YAML + yaml_bomb(True).decode()
    elif kind == "params":
        f, text = tmp_path / "params.yaml", (REPO / "params.yaml").read_text()
        text += yaml_bomb(False).decode()
    else:
        f, text = tmp_path / "campaign.yaml", CAMPAIGN_YAML + yaml_bomb(False).decode()
    f.parent.mkdir(parents=True, exist_ok=True)
    f.write_text(text)
    t = time.perf_counter()
    err = {"campaign": CampaignError, "params": ParamsError, "boxes": BoxFileError}[kind]
    with pytest.raises(err, match=r"anchors and aliases .* not allowed"):
        {"campaign": lambda: load_campaign(tmp_path), "params": lambda: load_params(f)}.get(
            kind, lambda: load_boxes(f)
        )()
    assert time.perf_counter() - t < 2.0


@pytest.mark.parametrize(
    "text, where",
    [
        ("a: 1\nb: {c: .nan}\n", r"`b\.c` \(line 2\): '\.nan' is not a finite number"),
        ("a: [1, 1e999]\n", r"`a\.1`.*'1e999' is not a finite number"),
        ("a: inf\n", r"`a`.*'inf' is not a finite number"),
        ("a: -Infinity\n", r"`a`.*not a finite number"),
        ("a: 1\nb: 2\na: 3\n", r"`a`: given twice \(lines 1 and 3\)"),
        ("x: &k 1\ny: *k\n", r"line 1: YAML anchors and aliases"),
        ("x: !!python/object/apply:os.system [ls]\n", r"not valid YAML"),
        ("x: " + "[" * 500 + "]" * 500 + "\n", r"nested (deeper than 64|too deeply)"),
    ],
)
def test_yaml_refusals_name_the_file_the_key_and_the_line(text, where):
    with pytest.raises(YamlError, match=r"^f\.yaml: " + where):
        loads_yaml(text, "f.yaml")


def test_plain_yaml_and_json_still_load():
    assert loads_yaml("a: 1.5\nb: [x, 2]\nname: inf-pass\n", "f") == {
        "a": 1.5,
        "b": ["x", 2],
        "name": "inf-pass",
    }
    assert load_yaml(REPO / "params.yaml")["data"]
    assert loads_json('{"a": [1.5, 2]}') == {"a": [1.5, 2]}
    for bad in ('{"a": 1, "a": 2}', '{"a": NaN}', '{"a": Infinity}'):
        with pytest.raises(YamlError):
            loads_json(bad, "m.json")


def test_nan_inf_and_duplicate_keys_in_campaign_yaml_are_refused(tmp_path):
    for old, new, want in [
        ("clock_offset_s: 1.5", "clock_offset_s: .inf", r"drones\.m300\.clock_offset_s"),
        ("clock_offset_s: 1.5", "clock_offset_s: 1e999", r"drones\.m300\.clock_offset_s"),
        ("h: 0.43", "h: nan", r"dims_m\.h"),
        ("  clock_offset_s: 0.25", "  clock_offset_s: 0.25\n  clock_offset_s: 9", "given twice"),
    ]:
        (tmp_path / "campaign.yaml").write_text(CAMPAIGN_YAML.replace(old, new, 1))
        with pytest.raises(CampaignError, match=want) as e:
            load_campaign(tmp_path)
        assert "campaign.yaml" in str(e.value)


def test_params_window_points_0_and_a_string_lr_are_one_clear_error(tmp_path):
    import yaml

    for section, key, value, want in [
        ("window", "points", 0, r"`window\.points`"),
        ("train", "lr", "fast", r"`train\.lr`"),
        ("train", "lr", float("nan"), r"`train\.lr`.*not a finite number"),
    ]:
        raw = load_yaml(REPO / "params.yaml")
        raw[section][key] = value
        f = tmp_path / "params.yaml"
        f.write_text(yaml.safe_dump(raw))
        with pytest.raises(ParamsError, match=r"params\.yaml: .*" + want):
            load_params(f)


# ------------------------------------------------------------------ names and paths


@pytest.mark.parametrize(
    "name",
    ["../../../../ESCAPE_m300", "/abs/path", "a/b", "..", ".", ".x", "_x", "", "a b", "x\0y"],
)
def test_names_that_would_leave_their_folder_are_refused(name):
    assert name_problem(name)
    with pytest.raises(NameError_, match=r"campaign\.yaml: `drones`: drone name"):
        check_name(name, "drone", "campaign.yaml", "drones")


def test_plain_names_pass():
    for name in ("rec_01", "m300", "flight-2026.06.14", "pointnet", "A1"):
        assert name_problem(name) is None
    assert name_problem("_x", leading_underscore=True) is None


@pytest.mark.parametrize(
    "name",
    ["a/b", "a\\b", ".hidden", "abl run", "abl\tx", "a..b", "x.", "x.lock", "a~1", "a^b",
     "a:b", "a?b", "a*b", "a[b", "@{1}", "-n", "", "\u00e9t\u00e9"],
)  # fmt: skip
def test_experiment_names_that_git_or_a_path_would_refuse_are_refused(name):
    from pipeline.core.base.names import experiment_problem

    assert experiment_problem(name)
    with pytest.raises(NameError_, match=r"^direct run: experiment name "):
        from pipeline.core.evaluation.sweep import DirectRun

        DirectRun(name)
    for ok in ("abl-paper-s0", "sweep-one_tnet-s2", "baselines-s1", "v1.2"):
        assert experiment_problem(ok) is None


def test_a_drone_name_with_dots_is_refused_with_the_file(tmp_path):
    text = CAMPAIGN_YAML.replace("  m300:\n", "  ../../../../ESCAPE_m300:\n")
    (tmp_path / "campaign.yaml").write_text(text)
    with pytest.raises(CampaignError, match=r"campaign\.yaml.*drone name '\.\./"):
        load_campaign(tmp_path)


def test_a_recording_named_with_a_leading_dot_or_underscore_is_a_doctor_error(tmp_path):
    from pipeline.core.inputs.doctor import examine

    (tmp_path / "campaign.yaml").write_text(CAMPAIGN_YAML)
    (tmp_path / "radar").mkdir()
    msgs, _ = random_frames(3)
    for n in ("_x", ".x", "good"):
        write_pointcloud2_mcap(tmp_path / "radar" / f"{n}.mcap", msgs)
    ex = examine(tmp_path, read_recordings=False)
    errs = [f for f in ex.findings if f.level == "error" and "recording name" in f.message]
    assert sorted(Path(f.where).name for f in errs) == [".x.mcap", "_x.mcap"]


def test_params_recordings_must_be_plain_names(tmp_path):
    text = (REPO / "params.yaml").read_text()
    f = tmp_path / "params.yaml"
    f.write_text(text.replace("data:\n", "data:\n  recordings: ['../../x']\n", 1))
    if "recordings:" in text:  # the file lists them already: replace that list
        raw = load_yaml(REPO / "params.yaml")
        raw["data"]["recordings"] = ["../../x"]
        import yaml

        f.write_text(yaml.safe_dump(raw))
    with pytest.raises(ParamsError, match=r"data\.recordings.*not plain file names"):
        load_params(f)


def test_stage_flag_recording_outside_the_campaign_is_one_line_exit_2(tmp_path, capsys):
    from pipeline.stages import ingest

    with pytest.raises(SystemExit) as e:
        ingest.main(["--recording", "../../../../X", "--out-root", str(tmp_path)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ingest: --recording: recording name '../../../../X'")
    assert "\n" not in err


def test_a_model_name_that_escapes_exports_is_refused(tmp_path):
    from builders.models import save_pointnet_dir

    d = save_pointnet_dir(tmp_path / "m", "no_tnet", [1.0] * 5, 8)
    meta = json.loads((d / "meta.json").read_text())
    meta["name"] = "../../ESCAPED_export"
    (d / "meta.json").write_text(json.dumps(meta))
    files.write_manifest(d, "train")  # past the manifest: meta.json's own checks
    with pytest.raises(ModelDirError, match=r"meta\.json: `name`: model name '\.\./\.\./ESC"):
        read_meta(d)
    meta["name"], meta["window"]["points"] = "m", 0
    (d / "meta.json").write_text(json.dumps(meta))
    files.write_manifest(d, "train")
    with pytest.raises(ModelDirError, match=r"`window`: expected points"):
        read_meta(d)


def test_export_of_a_pickled_model_is_one_line_exit_2(tmp_path, capsys):
    import pickle

    from builders.models import save_pointnet_dir

    from pipeline.tools import export

    d = save_pointnet_dir(tmp_path / "m", "no_tnet", [1.0] * 5, 8)
    (d / "model.pt").write_bytes(pickle.dumps({"x": print}))
    files.write_manifest(d, "train")  # past the manifest: the weights-only load refuses it
    assert export.main(["--model", str(d), "--out", str(tmp_path / "o.onnx")]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]  # after torch's own warning
    assert err.startswith("export: ") and "model.pt" in err and "not run" in err
    assert not (tmp_path / "o.onnx").exists()


def test_a_link_out_of_the_campaign_is_refused(tmp_path):
    camp = tmp_path / "c"
    (camp / "radar").mkdir(parents=True)
    (camp / "campaign.yaml").write_text(CAMPAIGN_YAML)
    load_campaign(camp)
    (tmp_path / "secret.mcap").write_bytes(b"x")
    (camp / "radar" / "r.mcap").symlink_to(tmp_path / "secret.mcap")
    with pytest.raises(CampaignError, match=r"r\.mcap: a symbolic link .* outside the campaign"):
        load_campaign(camp)
    (camp / "radar" / "r.mcap").unlink()
    (camp / "inside.mcap").write_bytes(b"x")
    (camp / "radar" / "r.mcap").symlink_to(camp / "inside.mcap")
    load_campaign(camp)  # inside it: followed


def test_writes_stay_under_the_output_root(tmp_path):
    files.set_output_roots(tmp_path / "out")
    try:
        files.write_json({"a": 1}, tmp_path / "out" / "x" / "ok.json")
        with pytest.raises(ValueError, match="outside the output root"):
            files.write_json({"a": 1}, tmp_path / "out" / ".." / "ESCAPE.json")
        with pytest.raises(ValueError, match="outside the output root"):
            files.begin_output(tmp_path / "elsewhere" / "points")
    finally:
        files.set_output_roots()
    assert not (tmp_path / "ESCAPE.json").exists()


def _recording(tmp_path: Path) -> Path:
    msgs, _ = random_frames(6, seed=2)
    p = tmp_path / "r.mcap"
    write_pointcloud2_mcap(p, msgs)
    return p


def test_predict_refuses_an_output_that_is_its_input(tmp_path):
    from builders.models import FakeLoadedModel

    from pipeline.core.learning.inference import PredictInputError
    from pipeline.tools import predict as P

    rec = _recording(tmp_path)
    before = rec.read_bytes()
    with pytest.raises(PredictInputError, match=r"--parquet must differ from the input"):
        P.run(rec, FakeLoadedModel(), tmp_path / "o.mcap", topic=TOPIC, parquet=rec, progress=False)
    with pytest.raises(PredictInputError, match=r"--parquet must differ from --out"):
        P.run(
            rec, FakeLoadedModel(), tmp_path / "o.mcap", parquet=tmp_path / "o.mcap", progress=False
        )
    assert rec.read_bytes() == before


def test_predict_labels_an_mcap_without_an_index(tmp_path):
    from builders.models import FakeLoadedModel
    from mcap.writer import IndexType, Writer
    from mcap_ros2._dynamic import serialize_dynamic

    from pipeline.core.inputs.radar_mcap import POINTCLOUD2, POINTCLOUD2_MSGDEF
    from pipeline.tools import predict as P

    enc = serialize_dynamic(POINTCLOUD2, POINTCLOUD2_MSGDEF)[POINTCLOUD2]
    msgs, _ = random_frames(6, seed=4)
    p = tmp_path / "noindex.mcap"
    with open(p, "wb") as fh:
        w = Writer(fh, index_types=IndexType.NONE, use_chunking=False, use_statistics=False)
        w.start()
        sid = w.register_schema(POINTCLOUD2, "ros2msg", POINTCLOUD2_MSGDEF.encode())
        cid = w.register_channel(TOPIC, "cdr", sid)
        for m in msgs:
            t = m["header"]["stamp"]["sec"] * 10**9 + m["header"]["stamp"]["nanosec"]
            w.add_message(cid, t, enc(m), t)
        w.finish()
    out = P.run(p, FakeLoadedModel(), tmp_path / "o.mcap", topic=TOPIC, progress=False)
    assert out["frames"] == 6 and (tmp_path / "o.mcap").is_file()


# ------------------------------------------------------------------ header claims


def _cloud(height, width, row_step=None, data=None, point_step=None):
    pts = {k: np.zeros(2, np.float32) for k in ("x", "y", "z", "doppler", "power")}
    m = pointcloud2_message(T0, pts)
    m.update(height=height, width=width)
    if row_step is not None:
        m["row_step"] = row_step
    if data is not None:
        m["data"] = data
    if point_step is not None:
        m["point_step"] = point_step
    return m


@pytest.mark.parametrize(
    "kw, want",
    [
        (dict(height=2**32 - 1, width=0, row_step=0), "over the limit"),
        (dict(height=2**32 - 1, width=0), "over the limit"),
        (dict(height=1, width=2**31), "over the limit"),
        (dict(height=1, width=3), r"height x row_step|row_step shorter"),
        (dict(height=2, width=2), r"height x row_step = \d+ != the data's length"),
        (dict(height=1, width=2, row_step=4), "row_step shorter than width x point_step"),
        (dict(height=1, width=2, point_step=1 << 20), "point_step"),
    ],
)
def test_a_header_that_lies_about_its_data_is_refused_before_allocating(tmp_path, kw, want):
    p = tmp_path / "h.mcap"
    write_pointcloud2_mcap(p, [_cloud(**kw)])
    t = time.perf_counter()
    with pytest.raises(RadarFileError, match=r"h\.mcap: PointCloud2 0 .*" + want):
        read_radar_mcap(p, TOPIC)
    assert time.perf_counter() - t < 2.0


def test_the_per_recording_limit_on_returns(tmp_path, monkeypatch):
    from pipeline.core.inputs import radar_mcap

    p = _recording(tmp_path)
    monkeypatch.setattr(radar_mcap, "MAX_RETURNS_PER_RECORDING", 3)
    with pytest.raises(RadarFileError, match=r"r\.mcap: more than 3 returns"):
        read_radar_mcap(p, TOPIC)


# ------------------------------------------------------------------ outputs prove content


def test_a_same_size_edit_is_refused_naming_the_file_and_the_stage(tmp_path):
    out = tmp_path / "processed" / "sync" / "points"
    with files.output_dir(out, "sync_report") as d:
        files.write_parquet(pl.DataFrame({"a": [1.0, 2.0, 3.0]}), d / "rec1.parquet")
    f = out / "rec1.parquet"
    b = bytearray(f.read_bytes())
    b[len(b) // 2] ^= 0x01
    f.write_bytes(bytes(b))
    with pytest.raises(files.IncompleteOutputError) as e:
        files.read_table(out)
    assert "changed: ['rec1.parquet']" in str(e.value) and "`sync_report`" in str(e.value)


def test_restore_outputs_puts_back_every_output_after_a_failed_repro_s(tmp_path):
    if shutil.which("dvc") is None or shutil.which("git") is None:
        pytest.skip("dvc or git not installed")
    env = dict(os.environ, DVC_NO_ANALYTICS="1", PYTHONPATH=str(REPO))

    def sh(*cmd, check=True):
        return subprocess.run(
            cmd, cwd=tmp_path, env=env, capture_output=True, text=True, check=check
        )

    (tmp_path / "params.yaml").write_text("train:\n  lr: 0.1\n")
    (tmp_path / "s.py").write_text(
        "import yaml, os, sys\n"
        "lr = yaml.safe_load(open('params.yaml'))['train']['lr']\n"
        "if not isinstance(lr, float): sys.exit('bad lr')\n"
        "os.makedirs('models', exist_ok=True)\n"
        "open('models/m.bin', 'w').write(str(lr) * 100)\n"
        "open('metrics.json', 'w').write('{\"f1\": %s}' % lr)\n"
    )
    (tmp_path / "dvc.yaml").write_text(
        "stages:\n  train:\n    cmd: python s.py\n    deps: [s.py]\n    params: [train]\n"
        "    outs: [models]\n    metrics:\n      - metrics.json:\n          cache: false\n"
    )
    sh("git", "init", "-q")
    sh("git", "config", "user.email", "t@t")
    sh("git", "config", "user.name", "t")
    sh("dvc", "init", "-q")
    sh("dvc", "repro", "-q")
    sh("git", "add", "-A")
    sh("git", "commit", "-qm", "x")
    want = {p: (tmp_path / p).read_bytes() for p in ("metrics.json", "models/m.bin")}
    (tmp_path / "params.yaml").write_text('train:\n  lr: "fast"\n')
    assert sh("dvc", "repro", "-s", "train", check=False).returncode != 0
    assert not (tmp_path / "metrics.json").exists()  # what DVC does: outputs gone
    r = sh(sys.executable, "-m", "pipeline.tools.restore_outputs", check=False)
    assert r.returncode == 0, r.stderr
    assert {p: (tmp_path / p).read_bytes() for p in want} == want
    assert (tmp_path / "params.yaml").read_text() == 'train:\n  lr: "fast"\n'  # kept


# ------------------------------------------------------------------ faults end cleanly


def _enospc(*a, **k):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_full_disk_is_one_line_naming_the_path_and_no_tmp_is_left(tmp_path, monkeypatch):
    monkeypatch.setattr(pl.DataFrame, "write_parquet", _enospc)
    target = tmp_path / "out" / "x.parquet"
    with pytest.raises(
        files.DiskFaultError, match=r"no space left on device.*MB free.*MB needed"
    ) as e:
        files.write_parquet(pl.DataFrame({"a": [1]}), target)
    assert str(target) in str(e.value)
    assert not [p for p in target.parent.iterdir()]  # no temporary left
    folder = tmp_path / "processed" / "ingest" / "points"
    with pytest.raises(files.DiskFaultError):
        with files.output_dir(folder, "ingest_report") as d:
            files.write_parquet(pl.DataFrame({"a": [1]}), d / "r.parquet")
    assert not list(folder.parent.iterdir())  # the .points.tmp sibling removed


def test_a_polars_wrapped_enospc_and_a_read_only_folder_end_as_exit_2(tmp_path, capsys):
    from polars.exceptions import ComputeError

    def full():
        raise ComputeError("parquet: underlying IO error: No space left on device (os error 28)")

    assert run_guarded("ingest", full, False) == 2
    err = capsys.readouterr().err
    assert err.startswith("ingest: ") and "no space left" in err and err.count("\n") == 1

    def ro():
        raise OSError(errno.EROFS, os.strerror(errno.EROFS), str(tmp_path / "o"))

    assert run_guarded("sync", ro, False) == 2
    assert "read-only" in capsys.readouterr().err


def test_a_full_disk_names_the_output_being_written_not_its_temporary(
    tmp_path, monkeypatch, capsys
):
    from polars.exceptions import ComputeError

    monkeypatch.chdir(tmp_path)
    points = Path("processed") / "ingest" / "points"

    def library_write():  # ingest's begin/commit pair; the library's error names no file
        d = files.begin_output(points)
        (d / "r1.parquet").write_bytes(b"\0" * 1000)
        raise ComputeError("parquet: underlying IO error: No space left on device (os error 28)")

    assert run_guarded("ingest", library_write, False) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"ingest: {points}: no space left on device") and err.count("\n") == 1
    assert "MB free there" in err and "0.0 MB written before the fault" in err
    assert not list(points.parent.iterdir())  # the .points.tmp sibling removed

    monkeypatch.setattr(pl.DataFrame, "write_parquet", _enospc)

    def file_in_folder():
        d = files.begin_output(points)
        files.write_parquet(pl.DataFrame({"a": [1.0]}), d / "r1.parquet")

    assert run_guarded("ingest", file_in_folder, False) == 2
    err = capsys.readouterr().err
    assert f"ingest: {points / 'r1.parquet'}: no space left" in err and ".tmp" not in err
    assert "MB free there" in err and "MB needed" in err
    assert not list(points.parent.iterdir())


def test_a_full_tmpfs_during_ingest_is_one_line_naming_the_output(tmp_path):
    """For real: a 300 KB tmpfs (in a user namespace, where the kernel allows one)."""
    if shutil.which("unshare") is None:
        pytest.skip("no unshare")
    disk = tmp_path / "disk"
    disk.mkdir()
    mount = [
        "unshare",
        "-rm",
        "sh",
        "-c",
        f'mount -t tmpfs -o size=300k tmpfs {disk} && exec "$0" "$@"',
    ]
    if subprocess.run([*mount, "true"], capture_output=True).returncode:
        pytest.skip("no user namespace or tmpfs mount here")
    campaign = tmp_path / "campaign"
    (campaign / "radar").mkdir(parents=True)
    (campaign / "campaign.yaml").write_text(CAMPAIGN_YAML)
    rng = np.random.default_rng(0)
    msgs = [
        pointcloud2_message(
            T0 + i * 50_000_000,
            {
                k: rng.normal(size=2000).astype(np.float32)
                for k in ("x", "y", "z", "doppler", "power")
            },
        )
        for i in range(20)
    ]  # about 0.8 MB of points: more than the disk holds
    write_pointcloud2_mcap(campaign / "radar" / "r1.mcap", msgs)
    code = (
        "import sys; from pathlib import Path; from pipeline.core.base.cli import run_guarded;"
        "from pipeline.core.inputs.ingest import ingest_one;"
        "sys.exit(run_guarded('ingest', lambda: ingest_one("
        f"Path({str(campaign)!r}), Path({str(disk)!r}), 'r1', 1.0) and None, False))"
    )
    r = subprocess.run(
        [*mount, sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONPATH=str(REPO)),
    )
    want = disk / "processed" / "ingest" / "points" / "r1.parquet"
    assert r.returncode == 2, r.stderr
    assert r.stderr.startswith(f"ingest: {want}: no space left on device"), r.stderr
    assert r.stderr.count("\n") == 1 and "MB free there" in r.stderr


def test_begun_outputs_are_abandoned_on_every_exit_path(tmp_path):
    folder = tmp_path / "processed" / "sync" / "points"

    def killed_midway():
        files.begin_output(folder)  # ingest's begin/commit pair, interrupted
        raise ValueError("bad input")

    assert run_guarded("sync", killed_midway, False) == 2
    assert not (folder.parent / ".points.tmp").exists()


def test_a_stale_temporary_of_a_killed_writer_is_cleaned_by_the_next(tmp_path):
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()
    stale = tmp_path / f".x.json.{dead}-0123abcd.tmp"
    stale.write_bytes(b"\0" * 1000)
    live = tmp_path / f".y.json.{os.getpid()}-0123abcd.tmp"
    live.write_bytes(b"")
    files.write_json({"a": 1}, tmp_path / "z.json")
    assert not stale.exists() and live.exists()
