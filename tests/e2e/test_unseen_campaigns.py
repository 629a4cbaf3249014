"""A campaign the user names (`generalise.campaigns`), through DVC: labelled by the
generalise_campaign_* stages, scored by `generalise` beside the simulated unseen flights.

The user's "other day" here is the simulated unseen seed's raw campaign copied to
raw/other-day, so the pipeline must label and score it exactly as it did that seed.
"""

from __future__ import annotations

import json
import shutil

import pytest
import yaml
from builders.e2e import dvc, e2e_repo, private_copy

from pipeline.core.base.registry import EVALUATED_MODELS

pytestmark = pytest.mark.slow

CAMPAIGN = "raw/other-day"


@pytest.fixture(scope="module")
def named(tmp_path_factory):
    built = e2e_repo(tmp_path_factory).root
    root = private_copy(built, tmp_path_factory.mktemp("named") / "repo")
    params = yaml.safe_load((root / "params.yaml").read_text())
    seed = params["generalise"]["seeds"][0]
    shutil.copytree(root / f"raw/generalise/seed{seed}", root / CAMPAIGN)
    params["generalise"]["campaigns"] = [CAMPAIGN]
    (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    # generalise and what reads it; `shortcuts` (the memoriser over every unseen campaign,
    # the slowest step here) is left to the shared e2e run
    proc = dvc("repro", "generalise", "evaluate", cwd=root, timeout=1200)
    return root, seed, proc.stdout


def test_its_labelling_chain_runs_as_dvc_stages(named):
    root, _, log = named
    for stage in ("ingest", "sync", "label_gps", "label_region", "merge_labels"):
        assert f"generalise_campaign_{stage}@{CAMPAIGN}" in log, stage
    assert (root / f"processed/generalise/{CAMPAIGN}/processed/labeled/points").is_dir()
    # what is left is what `dvc repro` would run next: the shortcut report over the campaigns
    stale = [ln for ln in dvc("status", cwd=root).stdout.splitlines() if ln[:1].isalnum()]
    assert stale == ["shortcuts:"], stale


def test_it_is_scored_like_the_seed_it_was_copied_from(named):
    root, seed, _ = named
    gm = json.loads((root / "reports/generalisation/metrics.json").read_text())
    assert gm["campaigns"] == [CAMPAIGN]
    assert gm["counts"][CAMPAIGN] == gm["counts"][f"seed{seed}"]
    assert gm["counts"][CAMPAIGN]["scored"] == gm["counts"][CAMPAIGN]["labeled_points"] > 0
    for m in EVALUATED_MODELS:
        got, want = gm["models"][m][CAMPAIGN], gm["models"][m][f"seed{seed}"]
        assert got["confusion"] == want["confusion"], m
        # pooled over the unseen flights and the user's campaigns: the seed counted twice
        assert gm["models"][m]["pooled"]["returns"] == 2 * want["returns"]
    mj = json.loads((root / "reports/metrics.json").read_text())
    assert CAMPAIGN in json.dumps(mj["pointnet"]["generalisation"])
    assert CAMPAIGN in (root / "reports/generalisation/report.md").read_text()
