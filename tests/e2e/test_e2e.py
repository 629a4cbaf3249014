"""End to end: the whole `dvc repro` on the tiny simulated campaign in a temporary git copy.

Writes what it measured to .ci-artifacts/ in this repository, which .ci/run prints.
"""

import json
import re
import sys

import polars as pl
import pytest
import yaml
from builders.e2e import ARTIFACTS, dvc, e2e_repo, lock_stages, run

from pipeline.core.base.registry import EVALUATED_MODELS

# One worker runs them all (pytest-xdist): several run dvc in the shared repository.
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("e2e_root")]

# every model evaluate and generalise score, the baselines' paper row too
MODELS = EVALUATED_MODELS
CLASSES = ("ground", "m300", "airplane", "mini", "infrastructure")


@pytest.fixture(scope="module")
def repo(tmp_path_factory):
    return e2e_repo(tmp_path_factory)


def test_repro_writes_every_report(repo):
    root = repo.root
    mj = json.loads((root / "reports/metrics.json").read_text())
    assert set(MODELS) <= set(mj)
    for m in MODELS:
        for key in ("accuracy", "macro_precision", "macro_recall", "macro_f1", "miou"):
            assert mj[m][key] is None or 0 <= mj[m][key] <= 1, (m, key)
            assert key in mj[m]["sampled"]
        assert set(mj[m]["per_class"]) == set(CLASSES)
        assert mj[m]["accuracy"] is not None
        pc = pl.read_csv(root / f"reports/{m}/per_class.csv")
        assert set(pc["protocol"]) == {"all_returns", "sampled"}
        assert pc.filter(pl.col("protocol") == "all_returns")["class"].to_list() == [
            *CLASSES,
            "combined",
        ]
        md = (root / f"reports/{m}/per_class.md").read_text()
        assert "Combined" in md and "DJI Mini" in md
        for fig in (f"confusion_{m}", f"range_recall_{m}"):
            assert (root / f"reports/figures/{fig}.png").stat().st_size > 10_000, fig
        conf = pl.read_csv(root / f"reports/plots/confusion_{m}.csv")
        assert conf.columns == ["actual", "predicted"]
        assert conf.height == mj[m]["returns"]
    assert (root / "reports/figures/model_comparison.png").is_file()
    assert list((root / "reports/figures").glob("bev_*.png"))
    counts = json.loads((root / "reports/data/evaluate.json").read_text())
    assert counts["protocols"]["all_returns"]["scored"] == mj["pointnet"]["returns"]
    report = (root / "reports/report.md").read_text()
    for target in re.findall(r"\]\(([^)#]+)\)", report):
        if target.startswith(("sweep/", "ablation/", "crossval/")):
            continue  # written by the study tools (sweep_report, ablation, crossval)
        assert (root / "reports" / target).exists(), f"report.md links to missing {target}"


def test_repro_scores_the_unseen_flights(repo):
    """Protocol `generalisation`: campaigns simulated with generalise.seeds, every return
    scored once, the pooled numbers in reports/metrics.json and linked from report.md."""
    root = repo.root
    params = yaml.safe_load((root / "params.yaml").read_text())
    seeds = params["generalise"]["seeds"]
    gm = json.loads((root / "reports/generalisation/metrics.json").read_text())
    assert gm["seeds"] == seeds and gm["profile"] == "tiny"
    mj = json.loads((root / "reports/metrics.json").read_text())
    for seed in seeds:
        c = gm["counts"][f"seed{seed}"]
        ingested = json.loads(
            (root / f"processed/generalise/seed{seed}/reports/data/ingest.json").read_text()
        )["totals"]["points"]
        assert c["scored"] == c["unique_returns"] == c["labeled_points"] == ingested > 0
    for m in MODELS:
        g = mj[m]["generalisation"]
        assert g["seeds"] == seeds
        assert g["returns"] == sum(gm["counts"][f"seed{s}"]["scored"] for s in seeds)
        assert g["accuracy"] == gm["models"][m]["pooled"]["accuracy"]
    assert "generalisation/report.md" in (root / "reports/report.md").read_text()


def test_repro_scores_another_airfield(repo):
    """Protocol `unseen_site`: a campaign simulated at each site of generalise.sites, pooled
    apart from the unseen flights, in reports/metrics.json with its per-class F1, and the
    shortcut report's memoriser scored on it."""
    root = repo.root
    sites = yaml.safe_load((root / "params.yaml").read_text())["generalise"]["sites"]
    gm = json.loads((root / "reports/generalisation/metrics.json").read_text())
    assert gm["sites"] == sites
    mj = json.loads((root / "reports/metrics.json").read_text())
    for m in MODELS:
        s = mj[m]["unseen_site"]
        assert s["sites"] == sites
        assert s["returns"] == sum(gm["counts"][f"site{x}"]["scored"] for x in sites) > 0
        assert set(s["per_class"]) >= {"ground", "infrastructure"}
    assert "## Other airfields" in (root / "reports/report.md").read_text()
    shortcuts = json.loads((root / "reports/data/shortcuts.json").read_text())
    assert {f"site{x}" for x in sites} <= set(shortcuts["memoriser"])


def test_status_is_clean_after_repro(repo):
    out = dvc("status", cwd=repo.root).stdout
    assert "up to date" in out, out


def test_a_second_clone_pulls_from_a_remote_with_nothing_to_redo(repo, tmp_path):
    """Sharing through a DVC remote (a local directory here; S3 in real use, docs/GUIDE.md): one
    clone pushes, another pulls and has nothing to rerun."""
    remote = tmp_path / "remote"
    # --local: the remote lives in .dvc/config.local (git-ignored), the shared repo stays as is
    dvc("remote", "add", "--local", "-d", "shared", str(remote), cwd=repo.root)
    dvc("push", cwd=repo.root)
    assert any(remote.rglob("*")), "dvc push wrote nothing to the remote"
    clone = tmp_path / "clone"
    run(["git", "clone", "-q", str(repo.root), str(clone)], tmp_path)
    dvc("remote", "add", "--local", "-d", "shared", str(remote), cwd=clone)
    dvc("pull", cwd=clone)
    assert (clone / "models/pointnet/model.pt").is_file()
    status = dvc("status", cwd=clone).stdout
    assert "up to date" in status, status
    proc = dvc("repro", cwd=clone)
    assert "Running stage" not in proc.stdout, proc.stdout[-3000:]


def test_backfill_in_a_fresh_clone_gives_what_dvc_repro_gave(repo, tmp_path):
    """pipeline.tools.backfill runs the stale stages side by side and `dvc commit`s them: a fresh
    clone backfilled up to `window` records the same outputs as the built repo's dvc repro."""
    clone = tmp_path / "clone"
    run(["git", "clone", "-q", str(repo.root), str(clone)], tmp_path)
    proc = run([sys.executable, "-m", "pipeline.tools.backfill", "-j", "2", "window"], clone)
    # label_gps and label_region (and per-recording stages) ran side by side in one round
    assert re.search(r"round \d+: ([2-9]|\d\d+) stage\(s\) at once", proc.stdout), proc.stdout
    assert "up to date" in dvc("status", "window", cwd=clone).stdout
    want, got = lock_stages(repo.root), lock_stages(clone)
    groups = ("ingest", "label", "pack", "window")
    # per-recording stages (`recordings/<rec>/dvc.yaml:label`) and the campaign-wide steps
    # (`ingest_report`, `label_gps_report`, ...)
    names = [s for s in want if s.split(":")[-1] in groups or s.endswith("_report")]
    assert {s.split(":")[-1] for s in names} >= set(groups), names
    assert any(s.startswith("recordings/") for s in names), names
    for stage in names:
        assert got[stage]["outs"] == want[stage]["outs"], stage


def test_plots_show_draws_the_confusion_matrices(repo):
    out = repo.root.parent / "plots_html"  # outside the repo: keep the work tree clean
    dvc("plots", "show", "-o", str(out), cwd=repo.root)
    html = (out / "index.html").read_text()
    assert "confusion_pointnet" in html and "xy_count" in html  # the confusion template


def test_writes_ci_artifacts(repo):
    metrics_md = dvc("metrics", "show", "--md", cwd=repo.root).stdout
    assert "reports/metrics.json" in metrics_md
    ARTIFACTS.mkdir(exist_ok=True)
    (ARTIFACTS / "metrics.md").write_text(
        f"dvc metrics show --md (tiny profile, dvc repro took {repo.repro_s:.0f} s)\n\n"
        + metrics_md
    )
    (ARTIFACTS / "per_class.md").write_text(
        (repo.root / "reports/pointnet/per_class.md").read_text()
        + "\n"
        + (repo.root / "reports/comparison.md").read_text()
    )
