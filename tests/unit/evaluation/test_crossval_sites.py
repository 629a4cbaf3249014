"""Leave-sites-out cross-validation (`crossval --sites`): the tiny campaign (site 0) pooled with
the tiny profile simulated and labelled at site 1, one fold per site, names unique and mapped
back to their site, every return of the left-out site scored once; the refusals."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest
import yaml
from builders import REPO
from builders.tiny import labelled_tiny

from pipeline.core.base import paths
from pipeline.core.base.files import check_complete
from pipeline.core.base.registry import EVALUATED_MODELS
from pipeline.core.dataset.extra_inputs import read_extras
from pipeline.core.dataset.points import read_labeled_points
from pipeline.core.dataset.split import window_table
from pipeline.core.evaluation.crossval import (
    fold_split,
    missing_training_classes,
    pool_sites,
    site_folds,
    site_recording,
)
from pipeline.tools import crossval

SITES = [0, 1]  # simulate.site, then generalise.sites


@pytest.fixture(scope="module")
def sites(tiny_run, tmp_path_factory):
    """An --out-root holding the tiny campaign (site 0) and site 1's labelled campaign under
    paths.site_root(1), and a params file naming them."""
    base = tmp_path_factory.mktemp("crossval_sites")
    run = tiny_run.copy(base)
    labelled_tiny(base / "site1_campaign", run.root / paths.site_root(1), site=1)
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["simulate"].update(profile="tiny", site=0)
    params["generalise"]["sites"] = SITES[1:]
    pfile = base / "params.yaml"
    pfile.write_text(yaml.safe_dump(params, sort_keys=False))
    return run.root, pfile


def _labelled(root):
    return read_labeled_points(root / paths.LABELED_POINTS, ["label", "point"])


def test_pooled_sites_one_fold_each_names_unique_every_return_once(sites, tmp_path):
    root, _ = sites
    roots = {0: root, 1: root / paths.site_root(1)}
    site_of = pool_sites(roots, tmp_path, 200.0)
    pooled = _labelled(tmp_path)
    assert sorted(site_of) == sorted(pooled["recording"].unique())
    for site, r in roots.items():
        own = _labelled(r)
        names = sorted(site_recording(site, x) for x in own["recording"].unique())
        assert names == sorted(n for n, s in site_of.items() if s == site)
        # the same returns, labels and keys, row for row, under the new names
        mine = pooled.filter(pl.col("recording").is_in(names))
        back = mine.with_columns(pl.col("recording").str.strip_prefix(f"site{site}_"))
        assert back.equals(own)
    assert len(site_of) == 4 and len({s for s in site_of.values()}) == 2
    # the extra inputs are the stage's: site 0's equal stage extra_inputs' own files
    extra, _ = read_extras(
        tmp_path / paths.EXTRA_INPUTS, tmp_path / paths.EXTRA_INPUTS_STATS, pooled
    )
    own, _ = read_extras(
        root / paths.EXTRA_INPUTS, root / paths.EXTRA_INPUTS_STATS, _labelled(root)
    )
    site0 = pooled["recording"].str.starts_with("site0_").to_numpy()
    np.testing.assert_array_equal(extra[site0], own)
    assert json.loads((tmp_path / paths.INGEST_REPORT).read_text())["power_kind"] == "power_db"

    windows = window_table(pooled, 200.0)
    folds = site_folds(site_of, SITES)
    assert folds == site_folds(site_of, SITES)  # deterministic
    for fold, site in enumerate(SITES):
        assert {site_of[r] for r, f in folds.items() if f == fold} == {site}
        val = fold_split(windows, folds, fold).filter(pl.col("split") == "val")
        assert set(val["recording"]) == {r for r, s in site_of.items() if s == site}
        want = pooled.filter(pl.col("recording").is_in(list(val["recording"].unique()))).height
        assert val["n_returns"].sum() == want == _labelled(roots[site]).height
    assert all(not c for c in missing_training_classes(windows, folds).values())


def test_sites_refused_when_a_site_campaign_is_missing(sites, tmp_path, capsys):
    root, pfile = sites
    params = yaml.safe_load(pfile.read_text())
    other = tmp_path / "params.yaml"
    other.write_text(yaml.safe_dump(params, sort_keys=False))
    work = tmp_path / "work"
    base = ["--params", other, "--out-root", root, "--work", work, "--out", tmp_path / "out"]
    for extra, params["generalise"]["sites"], says in (
        (["--sites"], [1, 2], "site 2's labelled campaign lacks"),
        (["--sites"], [1, 2], "`dvc repro generalise_site_merge_labels@2` makes it"),
        (["--sites", "--folds", "2"], [1], "drop --folds"),
        (["--sites"], [], "generalise.sites is empty"),
    ):
        other.write_text(yaml.safe_dump(params, sort_keys=False))
        with pytest.raises(SystemExit) as e:
            crossval.main([str(a) for a in [*base, *extra]])
        err = capsys.readouterr().err.strip()
        assert e.value.code == 2 and len(err.splitlines()) == 1 and says in err, err
        assert not work.exists()


@pytest.mark.slow
def test_crossval_sites_runs_one_fold_per_site(sites, tmp_path):
    root, pfile = sites
    work, out = tmp_path / "work", tmp_path / "crossval"
    argv = ["--sites", "--params", pfile, "--out-root", root, "--work", work, "--out", out]
    for s in (
        "train.max_epochs=1",
        "train.threads=1",
        "train.compile=false",
        "baselines.random_forest.n_estimators=5",
        "baselines.xgboost.n_estimators=5",
        "oversample.airplane_fraction=0.0",
    ):
        argv += ["--set", s]
    crossval.main([str(a) for a in argv])
    check_complete(out, "crossval")
    runs = pl.read_csv(out / "runs.csv")
    assert runs.height == len(SITES) * len(EVALUATED_MODELS)
    info = json.loads((out / "folds.json").read_text())
    for fold, site in enumerate(SITES):
        assert info["sites"][str(site)]["fold"] == fold
        got = runs.filter((pl.col("fold") == fold) & (pl.col("model") == "pointnet"))
        assert got["val_site"][0] == site
        # every return of the left-out site scored, once
        site_root = root if site == 0 else root / paths.site_root(site)
        assert got["returns"][0] == _labelled(site_root).height
        rep = json.loads((work / f"fold{fold}" / paths.SPLIT_REPORT).read_text())
        assert rep["method"] == "leave_sites_out" and rep["site"] == site
        assert rep["val"]["recordings"] == info["sites"][str(site)]["recordings"]
        assert {info["groups"][r] for r in rep["val"]["recordings"]} == {f"site{site}"}
    md = (out / "summary.md").read_text()
    assert "# Leave-sites-out cross-validation" in md and "| Fold | Left-out site |" in md
