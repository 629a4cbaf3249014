"""The README's "## Your own campaign" commands, verbatim, on a campaign in a
non-Oculii driver layout built from ../shared/realdata, in a temporary copy of the repository,
through `dvc exp run -S data.campaign=...` and `dvc repro`, to a trained model and reports.

The campaign: the simulator's tiny flights (the only source of radar returns whose truth is
known), written as a user's files would be: the MCAPs in the smartmicro UMRR driver's
PointCloud2 layout (point_step, offsets and names from realdata/radar_layouts.json) on the
driver's topic, the target's log in dji-log-parser's exporter layout (the real 120-column
header of realdata/dji-log-parser, its leading 1970 rows kept), the host's in Airdata's real
header set; no campaign.yaml (the doctor writes it, `$EDITOR` fills it), no truth/, no
simulation.json. Skipped cleanly where ../shared/realdata is absent.
"""

from __future__ import annotations

import csv
import json
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from builders import e2e as _e2e

from pipeline.core.base.registry import EVALUATED_MODELS

pytestmark = pytest.mark.slow

README = _e2e.SRC / "README.md"
SECTION = "## Your own campaign"
NAME = "strathaven-2026"
TOPIC = "/smart_radar/targets_0"
SMALL = {
    ("train", "max_epochs"): 2,
    ("train", "patience"): 2,
    ("train", "compile"): False,
    ("baselines", "random_forest", "n_estimators"): 5,
    ("baselines", "random_forest", "max_train_points"): 5000,
    ("baselines", "xgboost", "n_estimators"): 5,
    ("baselines", "xgboost", "max_train_points"): 5000,
}

EDITOR = textwrap.dedent(
    """\
    import sys, yaml
    ref = yaml.safe_load(open(sys.argv[1] + ".ref"))
    cfg = yaml.safe_load(open(sys.argv[1]))
    cfg["ground_station"] = ref["ground_station"]
    for name, d in cfg["drones"].items():
        r = ref["drones"][name]
        d["role"] = r["role"]
        if r["role"] == "host":
            d.pop("class", None)
            d.pop("dims_m", None)
        else:
            d["class"], d["dims_m"] = r["class"], r["dims_m"]
    yaml.safe_dump(cfg, open(sys.argv[1], "w"), sort_keys=False)
    """
)


def readme_blocks() -> list[str]:
    """The ```bash blocks of the README's own-campaign section, in order."""
    text = README.read_text()
    start = text.index(SECTION + "\n")
    end = text.find("\n## ", start + len(SECTION))
    section = text[start : end if end > 0 else None]
    return re.findall(r"```bash\n(.*?)```", section, flags=re.S)


def _djilp_rows(real_csv: Path, log) -> tuple[list[str], list[list[str]]]:
    """The real exporter header and its leading 1970 rows, then one row per row of ``log``."""
    with open(real_csv, newline="") as fh:
        rows = list(csv.reader(fh))
    header, lead = rows[0], [r for r in rows[1:] if r[0].startswith("1970-")][:3]
    col = {h: i for i, h in enumerate(header)}
    lat = "OSD.latitude" if "OSD.latitude" in col else "OSD.lalitude"
    out = []
    t0 = int(log["t_utc_ns"][0])
    for r in log.iter_rows(named=True):
        row = [""] * len(header)
        ns = int(r["t_utc_ns"])
        ms = (ns // 1_000_000) % 1000
        stamp = np.datetime64(ns // 1_000_000_000, "s").astype(str)
        row[col["CUSTOM.dateTime"]] = f"{stamp}.{ms:03d}Z" if ms else f"{stamp}Z"
        row[col["OSD.flyTime"]] = f"{(ns - t0) / 1e9:.1f}"
        row[col[lat]] = repr(r["lat_deg"])
        row[col["OSD.longitude"]] = repr(r["lon_deg"])
        row[col["OSD.altitude"]] = f"{r['alt_m']:.3f}"
        row[col["OSD.height"]] = f"{r['height_m']:.3f}" if r["height_m"] is not None else ""
        for k in ("yaw", "pitch", "roll"):
            v = r[f"{k}_deg"]
            row[col[f"OSD.{k}"]] = f"{v:.2f}" if v is not None else ""
        out.append(row)
    return header, lead + out


def build_campaign(realdata: Path, sim: Path, dst: Path) -> Path:
    """The user's folder, from the simulated campaign ``sim`` (see the module docstring)."""
    from pipeline.core.inputs.campaign import load_campaign
    from pipeline.core.inputs.flightlog import read_flightlog
    from pipeline.core.inputs.radar_mcap import (
        pointcloud2_from_layout,
        read_radar_mcap,
        write_pointcloud2_mcap,
    )

    layout = json.loads((realdata / "radar_layouts.json").read_text())["smartmicro_umrr"]
    fields = [(f["name"], f["offset"], f["datatype"]) for f in layout["fields"]]
    ref = yaml.safe_load((sim / "campaign.yaml").read_text())
    camp = load_campaign(sim)
    (dst / "radar").mkdir(parents=True)
    for mcap in sorted((sim / "radar").glob("*.mcap")):
        rec = read_radar_mcap(mcap, camp.radar.topic, camp.radar)
        ends = np.cumsum(rec.n_points)
        msgs = []
        for stamp, a, b in zip(rec.stamp_ns, ends - rec.n_points, ends):
            c = {k: v[a:b] for k, v in rec.columns.items()}
            vals = {"x": c["x"], "y": c["y"], "z": c["z"], "radial_speed": c["doppler"]}
            vals["power"] = c["power"]
            vals["range"] = np.sqrt(c["x"] ** 2 + c["y"] ** 2 + c["z"] ** 2)
            msgs.append(pointcloud2_from_layout(int(stamp), fields, layout["point_step"], vals))
        write_pointcloud2_mcap(dst / "radar" / mcap.name, msgs, topic=TOPIC)
    djilp = next((realdata / "dji-log-parser").glob("*.csv"))
    for drone, d in ref["drones"].items():
        out = dst / "flightlogs" / drone
        out.mkdir(parents=True)
        for log in sorted((sim / "flightlogs" / drone).glob("*.csv")):
            if d["role"] == "host":  # Airdata, the real 2023 header set (the simulator's)
                shutil.copy2(log, out / log.name)
                continue
            table = read_flightlog(log, "airdata", role="target").table
            header, rows = _djilp_rows(djilp, table)
            with open(out / f"{log.stem}.djilp.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(header)
                w.writerows(rows)
            ref["drones"][drone]["format"] = "dji-log-parser"
    for extra in ("labels", "regions"):
        if (sim / extra).is_dir():
            shutil.copytree(sim / extra, dst / extra)
    (dst / "campaign.yaml.ref").write_text(yaml.safe_dump(ref, sort_keys=False))
    return dst


def _bash(script: str, cwd: Path, env: dict, timeout: float):
    proc = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", script],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return proc


def test_readme_section_has_the_recipe_blocks():
    blocks = readme_blocks()
    assert len(blocks) >= 2
    assert "radar-hazard recordings --write --campaign" in blocks[0]
    assert "dvc exp run -S data.campaign=" in blocks[1] and "dvc repro" in blocks[1]


def test_the_readme_recipe_runs_verbatim_on_a_real_layout_campaign(realdata, tmp_path):
    blocks = readme_blocks()
    prep, run = blocks[0], blocks[1]
    root = tmp_path / "repo"
    root.mkdir()
    for f in _e2e.source_files():
        (root / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(_e2e.SRC / f, root / f)
    # the simulated tiny flights, written by the project's own simulate stage
    sim_params = tmp_path / "sim.yaml"
    sim_params.write_text(
        yaml.safe_dump({"simulate": {"profile": "tiny", "out": str(tmp_path / "sim")}})
    )
    # written outside the repository copy, as a user's card is: that folder is its output root
    simulate = [sys.executable, "-m", "pipeline.stages.simulate", "--params", str(sim_params)]
    _e2e.run([*simulate, "--out-root", str(tmp_path)], root)
    user = build_campaign(realdata, tmp_path / "sim", tmp_path / "card" / NAME)
    _e2e.set_params(root / "params.yaml", SMALL)
    _e2e.run(["git", "init", "-q", "-b", "main"], root)
    _e2e.run(["git", "add", "-A"], root)
    _e2e.run(["git", "commit", "-q", "-m", "clone"], root)

    env = _e2e.env()
    env["PYTHONPATH"] = str(root)
    editor = tmp_path / "editor.py"
    editor.write_text(EDITOR)
    env["EDITOR"] = f"{sys.executable} {editor}"
    (user / "campaign.yaml.ref").rename(tmp_path / "ref.yaml")
    prep = prep.replace("/path/to/strathaven-2026", str(user))
    prep = prep.replace(
        f"$EDITOR raw/{NAME}/campaign.yaml",
        f"cp {tmp_path / 'ref.yaml'} raw/{NAME}/campaign.yaml.ref && "
        f"$EDITOR raw/{NAME}/campaign.yaml && rm raw/{NAME}/campaign.yaml.ref",
    )
    # before the recipe's recordings line: the experiment is refused, and deletes nothing
    checks = sorted(p.name for p in (root / "reports/checks").glob("*.json"))
    upto = prep.index("radar-hazard recordings")
    proc = _bash(prep[:upto], root, env, 600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "smartmicro_umrr" in (root / f"raw/{NAME}/campaign.yaml").read_text()
    refused = _bash(f"dvc exp run -S data.campaign=raw/{NAME}", root, env, 600)
    assert refused.returncode != 0
    assert "recordings --write --campaign" in refused.stdout + refused.stderr
    assert sorted(p.name for p in (root / "reports/checks").glob("*.json")) == checks
    _e2e.run(["git", "checkout", "--", "params.yaml", "reports"], root)
    proc = _bash(prep[upto:], root, env, 600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "generalise.seeds [1, 2] -> []" in proc.stdout
    proc = _bash(run, root, env, 1500)
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log[-6000:]
    (tmp_path / "run.log").write_text(log)
    # a trained model and reports on the user's campaign, the simulated protocol off
    for m in ("pointnet", "random_forest", "xgboost"):
        assert (root / f"models/{m}/meta.json").is_file(), m
    metrics = json.loads((root / "reports/metrics.json").read_text())
    assert set(metrics) >= {"pointnet", "random_forest", "xgboost"}
    assert "generalisation" not in metrics["pointnet"]
    headline = json.loads((root / "reports/headline.json").read_text())
    assert set(headline["f1"]) == set(EVALUATED_MODELS)  # the baselines' paper row too
    resolved = json.loads((root / "reports/train_config.json").read_text())
    assert resolved["model"] and resolved["features"]  # the preset filled in, as it ran
    report = (root / "reports/report.md").read_text()
    assert f"Data: the validation split of `raw/{NAME}`" in report
    g = json.loads((root / "reports/generalisation/metrics.json").read_text())
    assert g["run"] is False and g["models"] == {}
    ingest = json.loads((root / "reports/data/ingest.json").read_text())
    assert {r["mapping"]["preset"] for r in ingest["recordings"].values()} == {"smartmicro_umrr"}
    shown = _e2e.dvc("exp", "show", "--no-pager", "--json", cwd=root, check=False)
    assert shown.returncode == 0 and NAME in shown.stdout
