"""The per-recording pipeline's pieces that need no DVC run: the recording
list of params.yaml against the campaign, its in-place rewrite, and the campaign-wide reports
assembled from per-recording counts (the same dicts as from the whole campaign's frame)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import yaml
from builders import REPO

from pipeline.core.base import paths
from pipeline.core.base.params import ParamsError
from pipeline.core.base.schema import LABEL_SOURCES, NUM_CLASSES
from pipeline.core.inputs.input_checks import check_against_campaign
from pipeline.core.inputs.recordings import (
    FIX_COMMAND,
    check_recording_stages,
    check_recordings,
    recording_dvcyaml_text,
    set_recordings_text,
    write_recording_stages,
)
from pipeline.core.labelling import label_report

ROOT = REPO


def _campaign(tmp_path: Path, names: list[str]) -> Path:
    c = tmp_path / "camp"
    (c / "radar").mkdir(parents=True)
    for n in names:
        (c / "radar" / f"{n}.mcap").write_bytes(b"")
    return c


def test_a_list_that_disagrees_with_the_campaign_is_refused_naming_both_sides(tmp_path):
    c = _campaign(tmp_path, ["rec_a", "rec_b", "rec_new"])
    assert check_recordings(["rec_a", "rec_b", "rec_new"], c) == ["rec_a", "rec_b", "rec_new"]
    with pytest.raises(ParamsError) as e:
        check_recordings(["rec_a", "rec_b", "rec_gone"], c)
    msg = str(e.value)
    assert "rec_new" in msg and "rec_gone" in msg and FIX_COMMAND in msg
    with pytest.raises(ParamsError, match="sorted"):
        check_recordings(["rec_b", "rec_a", "rec_new"], c)
    with pytest.raises(ParamsError, match="more than once"):
        check_recordings(["rec_a", "rec_a", "rec_b", "rec_new"], c)


def test_a_recording_name_must_be_a_plain_name(tmp_path):
    c = _campaign(tmp_path, ["rec a"])
    with pytest.raises(ParamsError, match="plain names"):
        check_recordings(["rec a"], c)


def test_check_inputs_checks_the_list(tmp_path):
    from builders.campaign import minimal_campaign

    c = minimal_campaign(tmp_path)
    check_against_campaign(c, None, ["rec_a"])
    with pytest.raises(ParamsError, match="rec_b"):
        check_against_campaign(c, None, ["rec_a", "rec_b"])


PARAMS = """\
# a comment that stays
data:
  campaign: raw/x   # where
  recordings:
  - old_1
  - old_2
simulate:
  profile: tiny
  seed: 0
"""


@pytest.mark.parametrize(
    "text",
    [
        PARAMS,
        PARAMS.replace("  recordings:\n  - old_1\n  - old_2\n", ""),
        PARAMS.replace("  recordings:\n  - old_1\n  - old_2\n", "  recordings: [old_1]\n"),
        PARAMS.replace("  - old_1\n  - old_2\n", "    - old_1\n    - old_2\n"),
        "simulate:\n  profile: tiny\n",
    ],
    ids=["block", "absent", "flow", "indented-items", "no-data-section"],
)
def test_the_list_is_rewritten_in_place_leaving_every_other_line(text):
    out = set_recordings_text(text, ["a", "b"])
    assert yaml.safe_load(out)["data"]["recordings"] == ["a", "b"]
    keep = [ln for ln in text.splitlines() if "old_" not in ln and "recordings" not in ln]
    got = [ln for ln in out.splitlines() if ln.strip() not in ("- a", "- b", "recordings:")]
    if "data:" not in text:
        got = [ln for ln in got if ln != "data:"]
    assert got == keep
    assert set_recordings_text(out, ["a", "b"]) == out


def _repo_with_template(tmp_path: Path) -> Path:
    """A folder holding the per-recording template, as the repository does."""
    (tmp_path / "recordings").mkdir()
    shutil.copy2(ROOT / paths.RECORDING_STAGES_TEMPLATE, tmp_path / "recordings")
    return tmp_path


def test_the_command_writes_the_campaigns_list_and_each_recordings_dvc_yaml(tmp_path):
    root = _repo_with_template(tmp_path)
    c = _campaign(tmp_path, ["rec_b", "rec_a"])
    params = tmp_path / "params.yaml"
    params.write_text(f"data:\n  campaign: {c}\n  recordings: []\n")
    env = {"PYTHONPATH": str(ROOT), "PATH": str(Path(sys.executable).parent)}
    cmd = [sys.executable, "-m", "pipeline.tools.recordings", "--params", str(params)]

    def go(*extra):
        return subprocess.run([*cmd, *extra], capture_output=True, text=True, env=env, cwd=root)

    proc = go()
    assert proc.returncode == 1 and "+ rec_a" in proc.stdout
    proc = go("--write")
    assert proc.returncode == 0, proc.stderr
    # not a simulated campaign: the simulated unseen-flight protocol is turned off, saying so
    assert params.read_text() == (
        f"data:\n  campaign: {c}\n  recordings:\n  - rec_a\n  - rec_b\ngeneralise:\n  seeds: []\n"
        "  sites: []\n"
    )
    assert "generalise.seeds [1, 2] -> []" in proc.stdout
    assert "wrote recordings/<rec>/dvc.yaml for ['rec_a', 'rec_b']" in proc.stdout
    assert go().returncode == 0
    # A recording taken away: its folder goes; a template edit: every file is out of date.
    (c / "radar/rec_b.mcap").unlink()
    (root / "recordings/rec_b/dvc.lock").write_text("schema: '2.0'\n")
    assert go().returncode == 1
    assert go("--write").returncode == 0
    assert sorted(p.name for p in (root / "recordings").iterdir()) == [
        "rec_a",
        "stages.template.yaml",
    ]
    tmpl = root / paths.RECORDING_STAGES_TEMPLATE
    tmpl.write_text(
        tmpl.read_text().replace("--recording ${recording}", "--recording=${recording}")
    )
    proc = go()
    assert proc.returncode == 1 and "out of date recordings/<rec>/dvc.yaml for ['rec_a']" in (
        proc.stdout
    )
    with pytest.raises(ParamsError, match=r"stale: \['rec_a'\].*pipeline.tools.recordings --write"):
        check_recording_stages(root, ["rec_a"], str(c))
    go("--write")
    assert "--recording=rec_a" in (root / "recordings/rec_a/dvc.yaml").read_text()
    check_recording_stages(root, ["rec_a"], str(c))
    # Another campaign: the files hold the campaign folder, written out, so they are stale.
    with pytest.raises(ParamsError, match=r"`data.campaign`.*stale: \[.rec_a.\]"):
        check_recording_stages(root, ["rec_a"], "raw/other")


def test_each_recordings_dvc_yaml_is_the_template_with_its_name_and_campaign(tmp_path):
    template = (ROOT / paths.RECORDING_STAGES_TEMPLATE).read_text()
    for name in ("rec01_m300_zigzag", "0001", "true", "s01_rec02.b-3"):
        want = yaml.safe_load(
            template.replace("${data.campaign}", "raw/camp").replace("${recording}", name)
        )["stages"]
        text = recording_dvcyaml_text(template, name, "raw/camp/")
        doc = yaml.safe_load(text)
        assert set(doc) == {"stages"}  # nothing for DVC to fill in: no `vars:`, no `${...}`
        assert doc["stages"] == want
        assert "${" not in text
        assert text.startswith("# Written by `python -m pipeline.tools.recordings --write`")
        outs = [o for st in doc["stages"].values() for o in st["outs"]]
        assert all(isinstance(o, str) and name in o for o in outs)  # 0001, true: still text
    for bad in ("../x", "a b", "-rec", ""):
        with pytest.raises(ParamsError, match="are not plain names"):
            recording_dvcyaml_text(template, bad, "raw/camp")
    with pytest.raises(ParamsError, match="plain path"):
        recording_dvcyaml_text(template, "rec", "raw/my campaign: 2")
    with pytest.raises(ParamsError, match=r"not \['window.points'\]"):
        recording_dvcyaml_text(template + "      - ${window.points}\n", "rec", "raw/camp")


def test_check_inputs_refuses_per_recording_files_out_of_step(tmp_path):
    root = _repo_with_template(tmp_path)
    with pytest.raises(ParamsError, match=r"missing: \['rec_a'\]"):
        check_recording_stages(root, ["rec_a"], "raw/camp")
    write_recording_stages(root, ["rec_a", "rec_b"], "raw/camp")
    with pytest.raises(ParamsError, match=r"extra: \['rec_b'\]"):
        check_recording_stages(root, ["rec_a"], "raw/camp")
    check_recording_stages(
        tmp_path / "elsewhere", ["rec_a"], "raw/camp"
    )  # no template: not the DAG's root


def _frame(n: int, seed: int, recs=("r1", "r2", "r3")) -> pl.DataFrame:
    rng = np.random.default_rng(seed)

    def maybe(p):
        v = rng.integers(0, NUM_CLASSES, n)
        return pl.Series(np.where(rng.random(n) < p, v, -1)).cast(pl.Int8).replace(-1, None)

    df = pl.DataFrame(
        {
            "recording": rng.choice(list(recs), n),
            "label": rng.integers(0, NUM_CLASSES, n).astype(np.int8),
            "label_source": rng.choice(list(LABEL_SOURCES[:-1]), n),
            "truth": maybe(0.9),
            **{
                f"label_{s}": maybe(0.3 if s != "manual_box" else 0.0)
                for s in label_report.LABELLERS
            },
        }
    )
    return df.sort("recording")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reports_from_summed_counts_equal_the_whole_campaigns(seed):
    df = _frame(5000, seed)
    parts = [df.filter(pl.col("recording") == r) for r in ("r1", "r2", "r3")]
    dc = {"recordings": {}, "label_sources": {s: [0] * NUM_CLASSES for s in LABEL_SOURCES}}
    qc = None
    for p in parts:
        dc = label_report.add_counts(dc, label_report.dataset_counts(p))
        c = label_report.quality_counts(p)
        qc = c if qc is None else label_report.add_counts(qc, c)
    assert label_report.dataset_from_counts(dc) == label_report.dataset_summary(df)
    assert label_report.quality_from_counts(qc) == label_report.quality_summary(df)
    q = label_report.quality_from_counts(qc)
    assert label_report.quality_markdown(q) == label_report.quality_markdown(
        label_report.quality_summary(df)
    )


def test_write_with_campaign_switches_data_campaign_and_check_inputs_then_passes(tmp_path):
    """`--write --campaign DIR` sets data.campaign, data.recordings,
    generalise.seeds: [] and generalise.sites: [] in place (every other line kept), writes the
    stages for DIR, and
    the input check (what `dvc repro` / `dvc exp run -S data.campaign=DIR` run first) passes."""
    from pipeline.core.base.params import load_params
    from pipeline.core.inputs.recordings import check_generalise_fits, check_recordings

    root = _repo_with_template(tmp_path)
    c = _campaign(tmp_path, ["rec_a"])
    (c / "campaign.yaml").write_text("{}\n")
    params = tmp_path / "params.yaml"
    text = (ROOT / "params.yaml").read_text()
    params.write_text(text)
    env = {"PYTHONPATH": str(ROOT), "PATH": str(Path(sys.executable).parent)}
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline.tools.recordings", "--params", str(params), "--write"]
        + ["--campaign", str(c)],
        capture_output=True,
        text=True,
        env=env,
        cwd=root,
    )
    assert proc.returncode == 0, proc.stderr
    assert f"data.campaign raw/simulated -> {c}" in proc.stdout
    p = load_params(params)
    assert p.data.campaign == str(c) and list(p.data.recordings) == ["rec_a"]
    assert list(p.generalise.seeds) == [] and p.generalise.duration_scale == 0.25
    assert list(p.generalise.sites) == []
    check_recordings(list(p.data.recordings), c)
    check_recording_stages(root, ["rec_a"], str(c))
    check_generalise_fits(c, p.generalise, p.simulate.out)
    # the comments of params.yaml stay
    assert params.read_text().count("#") == text.count("#")
    # the simulated protocol with a real campaign is refused, naming the fix
    with pytest.raises(ParamsError, match=r"generalise.seeds.*--campaign"):
        check_generalise_fits(c, load_params(ROOT / "params.yaml").generalise, "raw/simulated")
