"""Unseen flights: the generalise_* chain on the tiny profile (stage modules in process), the
pooled numbers, the model's scale, every return scored once; and the crossval folds."""

from __future__ import annotations

import importlib
import json
import re
from pathlib import Path

import numpy as np
import polars as pl
import pytest
import yaml
from builders import REPO
from builders.models import save_pointnet_dir
from builders.tiny import LABEL_STAGES
from builders.windows import window_meta

from pipeline.core.base import metrics as M
from pipeline.core.base import paths
from pipeline.core.base.files import check_complete, write_manifest
from pipeline.core.base.params import (
    SITE_FLIGHT_SEED_BASE,
    BaselinesParams,
    ParamsError,
    parse_params,
)
from pipeline.core.base.registry import BASELINE_KIND, EVALUATED_MODELS
from pipeline.core.base.schema import CLASS_NAMES, FEATURES, NUM_CLASSES
from pipeline.core.dataset.points import read_labeled_points
from pipeline.core.dataset.samples import write_window_meta
from pipeline.core.dataset.split import window_table
from pipeline.core.dataset.window import fit_scale
from pipeline.core.evaluation.crossval import (
    assign_folds,
    fold_split,
    missing_training_classes,
    read_groups,
)
from pipeline.core.evaluation.evaluate import generalisation_blocks, headline_json, metrics_json
from pipeline.core.evaluation.generalise import all_returns_windows, coverage
from pipeline.core.learning.model_io import save_baseline
from pipeline.core.learning.train_baselines import FITTERS, baseline_meta

SEEDS = (1, 2)
SITES = (3,)  # an unseen airfield (protocol unseen_site)
# A scale no unseen campaign would fit: the test sees it used, not refitted.
SCALE = (111.0, 55.0, 22.0, 33.0, 7.5)
POINTS = 64


def _main(module: str, *argv) -> None:
    """A stage's main, or a tool's (`tools.crossval`)."""
    name = module if "." in module else f"stages.{module}"
    importlib.import_module(f"pipeline.{name}").main([str(a) for a in argv])


def _models(root: Path) -> None:
    """processed/windows/meta.json and every evaluated model directory, all with SCALE."""
    meta = window_meta(points=POINTS, scale=SCALE)
    wdir = root / paths.WINDOWS_DIR
    wdir.mkdir(parents=True)
    write_window_meta(meta, root / paths.WINDOWS_META)
    write_manifest(wdir, "window")
    d = save_pointnet_dir(root / paths.POINTNET_DIR, "one_tnet", SCALE, POINTS)
    write_manifest(d, "train")
    d = save_pointnet_dir(root / paths.POINTNET_POSE_FREE_DIR, "one_tnet", SCALE, POINTS, seed=1)
    write_manifest(d, "train_pose_free")
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 5)).astype(np.float32)
    y = np.arange(400) % NUM_CLASSES
    bp = BaselinesParams().model_copy(
        update={
            "random_forest": BaselinesParams().random_forest.model_copy(update={"n_estimators": 3}),
            "xgboost": BaselinesParams().xgboost.model_copy(update={"n_estimators": 3}),
        }
    )
    for name, kind in BASELINE_KIND.items():  # both rows (here on the same five inputs)
        sub = getattr(bp, kind)
        save_baseline(
            name,
            FITTERS[kind](x, y, sub),
            baseline_meta(name, meta, sub.model_dump(), {}, kind=kind),
            root / paths.model_dir(name),
        )


@pytest.fixture(scope="module")
def gen(tmp_path_factory):
    """The generalise chain for seeds 1 and 2 and site 3 of the tiny profile, then the
    generalise stage."""
    root = tmp_path_factory.mktemp("generalise")
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["simulate"]["profile"] = "tiny"
    params["generalise"] = {"seeds": list(SEEDS), "sites": list(SITES), "duration_scale": 0.5}
    pfile = root / "params.yaml"
    pfile.write_text(yaml.safe_dump(params, sort_keys=False))
    unseen = [("--seed", s, paths.generalise_campaign(s), paths.generalise_root(s)) for s in SEEDS]
    unseen += [("--site", s, paths.site_campaign(s), paths.site_root(s)) for s in SITES]
    for flag, value, campaign, out_root in unseen:
        _main("generalise_simulate", flag, value, "--params", pfile, "--out-root", root)
        for stage in LABEL_STAGES:
            _main(
                stage,
                "--campaign",
                root / campaign,
                "--out-root",
                root / out_root,
                "--params",
                pfile,
            )
    _models(root)
    _main("generalise", "--params", pfile, "--out-root", root)
    out = root / paths.GENERALISATION
    return root, pfile, json.loads((out / "metrics.json").read_text())


def _points(root: Path, seed: int) -> pl.DataFrame:
    lp = root / paths.generalise_root(seed) / paths.LABELED_POINTS
    return read_labeled_points(lp, ["label", *FEATURES])


def _site_points(root: Path, site: int) -> pl.DataFrame:
    lp = root / paths.site_root(site) / paths.LABELED_POINTS
    return read_labeled_points(lp, ["label", *FEATURES])


def test_unseen_campaigns_are_new_flights_of_the_same_profile(gen):
    root, _, mj = gen
    a, b = (root / paths.generalise_campaign(s) for s in SEEDS)
    recs_a = sorted(p.name for p in (a / "radar").glob("*.mcap"))
    assert recs_a == sorted(p.name for p in (b / "radar").glob("*.mcap"))  # same profile
    assert recs_a == ["tiny01_mixed.mcap", "tiny02_circuit.mcap"]
    assert (a / "radar" / recs_a[0]).read_bytes() != (b / "radar" / recs_a[0]).read_bytes()
    assert mj["seeds"] == list(SEEDS) and mj["profile"] == "tiny" and mj["duration_scale"] == 0.5
    assert mj["sites"] == list(SITES)


def test_an_unseen_site_is_another_airfield_with_new_flights_pooled_apart(gen):
    """The site campaign: the same recordings at another airfield (campaign.yaml's ground
    station and name), flights of their own; pooled as `unseen_site`, never into `pooled`."""
    root, _, mj = gen
    site = root / paths.site_campaign(SITES[0])
    home = root / paths.generalise_campaign(SEEDS[0])
    sim = json.loads((site / "simulation.json").read_text())
    assert sim["site"] == SITES[0] and sim["seed"] == SITE_FLIGHT_SEED_BASE + SITES[0]
    camp = yaml.safe_load((site / "campaign.yaml").read_text())
    assert camp["name"] == f"site{SITES[0]}-sim"
    assert (
        camp["ground_station"]
        != yaml.safe_load((home / "campaign.yaml").read_text())["ground_station"]
    )
    assert sorted(p.name for p in (site / "radar").glob("*.mcap")) == sorted(
        p.name for p in (home / "radar").glob("*.mcap")
    )
    for name, entry in mj["models"].items():
        seeds = sum(entry[f"seed{s}"]["returns"] for s in SEEDS)
        sites = sum(entry[f"site{s}"]["returns"] for s in SITES)
        assert entry["pooled"]["returns"] == seeds, name
        assert entry["unseen_site"]["returns"] == sites, name
        cm = np.sum([entry[f"site{s}"]["confusion"] for s in SITES], axis=0)
        assert entry["unseen_site"]["confusion"] == cm.tolist()
        assert set(entry["unseen_site"]["per_class"]) == set(CLASS_NAMES)


def test_every_return_of_each_unseen_campaign_is_scored_exactly_once(gen):
    root, _, mj = gen
    total = 0
    for seed in SEEDS:
        c = mj["counts"][f"seed{seed}"]
        ingested = json.loads(
            (root / paths.generalise_root(seed) / paths.INGEST_REPORT).read_text()
        )["totals"]["points"]
        n = _points(root, seed).height
        assert c["labeled_points"] == c["ingested_returns"] == ingested == n > 0
        assert c["scored"] == c["unique_returns"] == n
        assert c["never_scored"] == 0 and c["scored_twice_or_more"] == 0
        assert c["slots"] == c["scored"] + c["repeats_not_scored"]
        assert c["samples"] >= c["windows"] > 0
        for name in EVALUATED_MODELS:
            block = mj["models"][name][f"seed{seed}"]
            assert block["returns"] == n == int(np.sum(block["confusion"]))
            # the confusion rows are the labelled classes of every return
            labels = _points(root, seed)["label"].to_numpy()
            np.testing.assert_array_equal(
                np.sum(block["confusion"], axis=1), np.bincount(labels, minlength=NUM_CLASSES)
            )
        total += n
    for name in EVALUATED_MODELS:
        assert mj["models"][name]["pooled"]["returns"] == total


def test_pooled_metrics_equal_the_confusion_summed_over_seeds(gen):
    root, _, mj = gen
    pc = pl.read_csv(root / paths.GENERALISATION / "per_class.csv")
    for name in EVALUATED_MODELS:
        m = mj["models"][name]
        cm = sum(np.asarray(m[f"seed{s}"]["confusion"]) for s in SEEDS)
        np.testing.assert_array_equal(np.asarray(m["pooled"]["confusion"]), cm)
        want = M.class_metrics(cm)
        p = m["pooled"]
        assert p["accuracy"] == pytest.approx(np.trace(cm) / cm.sum(), abs=1e-6)
        assert p["macro_f1"] == pytest.approx(want.macro_f1, abs=1e-6)
        assert p["miou"] == pytest.approx(want.miou, abs=1e-6)
        for i, c in enumerate(CLASS_NAMES):
            f1 = p["per_class"][c]["f1"]
            ok = f1 is None and np.isnan(want.f1[i])
            assert ok or f1 == pytest.approx(want.f1[i], abs=1e-6), (name, c)
        # per_class.csv: the pooled support is the sum of the seeds' supports
        rows = pc.filter(pl.col("model") == name)
        sup = {
            k: rows.filter(pl.col("campaign") == k)["support"].to_numpy()
            for k in ("pooled", *[f"seed{s}" for s in SEEDS])
        }
        np.testing.assert_array_equal(sup["pooled"], sum(sup[f"seed{s}"] for s in SEEDS))
        acc = rows.filter((pl.col("campaign") == "pooled") & (pl.col("class") == "combined"))
        assert acc["accuracy"][0] == pytest.approx(p["accuracy"], abs=1e-6)


def test_the_models_scale_is_used_not_refitted(gen):
    root, _, mj = gen
    assert mj["scale"] == list(SCALE) and mj["window"]["points"] == POINTS
    points = _points(root, SEEDS[0])
    raw = points.select(FEATURES).to_numpy().astype(np.float32)
    assert not np.allclose(fit_scale(raw, 99.0), SCALE, rtol=0.05)  # refitting would differ
    meta = window_meta(points=POINTS, scale=SCALE)
    w = all_returns_windows(points, meta, "seed1")
    counts = coverage(w, points.height, "seed1")
    assert counts["scored"] == points.height
    np.testing.assert_allclose(
        w.features[w.scored] * np.asarray(SCALE, np.float32), raw[w.point_index[w.scored]], 1e-5
    )


def test_a_model_with_another_scale_is_refused(gen, tmp_path):
    root, pfile, _ = gen
    import shutil

    copy = tmp_path / "root"
    shutil.copytree(root, copy, symlinks=True)
    d = copy / paths.POINTNET_DIR
    shutil.rmtree(d)
    write_manifest(save_pointnet_dir(d, "one_tnet", (1.0,) * 5, POINTS), "train")
    with pytest.raises(SystemExit) as e:
        _main("generalise", "--params", pfile, "--out-root", copy)
    assert e.value.code == 2


EXTRA_SCALE = (50.0, 7.0, 100.0, 0.2, 5.0, 50.0)  # extra_meta.json's, one per EXTRA_FEATURES


def test_a_model_on_pose_inputs_gets_them_from_the_unseen_flight_log(gen, tmp_path):
    """A PointNet on paper+ego_doppler+height: the unseen campaign's extras come from its
    own synchronised poses, scaled by the training extra scale; without extra_meta it stops."""
    import shutil

    from pipeline.core.base.schema import KEY
    from pipeline.core.dataset.extra_inputs import join_pose
    from pipeline.core.dataset.features import EXTRA_FEATURES, POSE_COLUMNS, derived_features
    from pipeline.core.dataset.points import read_point_table
    from pipeline.core.learning.model_io import load_model

    root, pfile, _ = gen
    copy = tmp_path / "root"
    shutil.copytree(root, copy, symlinks=True)
    d = copy / paths.POINTNET_DIR
    shutil.rmtree(d)
    feats = (*FEATURES, "ego_doppler", "height")
    scale = (*SCALE, EXTRA_SCALE[1], EXTRA_SCALE[0])
    write_manifest(save_pointnet_dir(d, "one_tnet", scale, POINTS, features=feats), "train")
    with pytest.raises(SystemExit) as e:  # no extra_meta.json: it names what it needs
        _main("generalise", "--params", pfile, "--out-root", copy)
    assert e.value.code == 2
    (copy / paths.WINDOWS_EXTRA_META).write_text(
        json.dumps({"features": list(EXTRA_FEATURES), "scale": list(EXTRA_SCALE)})
    )
    write_manifest(copy / paths.WINDOWS_DIR, "window")
    _main("generalise", "--params", pfile, "--out-root", copy)
    mj = json.loads((copy / paths.GENERALISATION_METRICS).read_text())
    model = load_model(d)
    for seed in SEEDS:
        sroot = copy / paths.generalise_root(seed)
        points = read_labeled_points(sroot / paths.LABELED_POINTS, ["label", "point", *FEATURES])
        with_pose = join_pose(
            points,
            read_point_table(sroot / paths.SYNC_POINTS, [*KEY, *POSE_COLUMNS], "sync"),
            "test",
        )
        cols, report = derived_features(with_pose, 200.0)
        assert report["without_pose"] == mj["counts"][f"seed{seed}"]["without_pose"]
        # a static return read from a moving host: ego_doppler ~ 0 where doppler is not
        assert np.abs(cols["ego_doppler"]).mean() < np.abs(with_pose["doppler"]).mean()
        extra = np.column_stack([cols[f] for f in EXTRA_FEATURES]) / np.float32(EXTRA_SCALE)
        w = all_returns_windows(points, window_meta(points=POINTS, scale=SCALE), "t", extra)
        x = w.inputs(feats)
        np.testing.assert_allclose(
            x[..., 5][w.scored] * EXTRA_SCALE[1],
            cols["ego_doppler"][w.point_index[w.scored]],
            rtol=1e-5,
            atol=1e-5,
        )
        pred = model.predict_proba(x).argmax(-1)
        cm = M.confusion_matrix(w.labels[w.scored], pred[w.scored], NUM_CLASSES)
        np.testing.assert_array_equal(cm, mj["models"]["pointnet"][f"seed{seed}"]["confusion"])
    # the paper-input models still score the same returns
    assert (
        mj["models"]["xgboost"]["pooled"]["returns"]
        == mj["models"]["pointnet"]["pooled"]["returns"]
    )


def test_report_links_and_evaluate_takes_the_pooled_block(gen):
    root, _, mj = gen
    out = root / paths.GENERALISATION
    check_complete(out, "generalise")
    report = (out / "report.md").read_text()
    for target in re.findall(r"\]\(([^)#]+)\)", report):
        assert (out / target).is_file(), target
    for name in EVALUATED_MODELS:
        keys = ("pooled", "unseen_site", *[f"seed{s}" for s in SEEDS], *[f"site{s}" for s in SITES])
        for key in keys:
            assert (out / f"figures/confusion_{name}_{key}.png").stat().st_size > 10_000
    assert "## Headline: other airfields" in report
    hashes = {n: check_complete(root / paths.model_dir(n))["content_sha256"] for n in mj["models"]}
    blocks = generalisation_blocks(root / paths.GENERALISATION_METRICS, hashes)
    assert blocks["pointnet"]["accuracy"] == mj["models"]["pointnet"]["pooled"]["accuracy"]
    assert blocks["pointnet"]["seeds"] == list(SEEDS)
    with pytest.raises(ValueError, match="rerun `generalise`"):
        generalisation_blocks(root / paths.GENERALISATION_METRICS, {**hashes, "xgboost": "0" * 64})
    assert generalisation_blocks(root / "nowhere.json", hashes) is None

    class _R:  # the shape metrics_json reads
        def __init__(self, m):
            self.protocols = {"all_returns": type("S", (), {"metrics": m})()}

    m = M.class_metrics(np.eye(NUM_CLASSES, dtype=np.int64))
    results = type("Res", (), {"models": {n: _R(m) for n in EVALUATED_MODELS}})()
    sites = generalisation_blocks(root / paths.GENERALISATION_METRICS, hashes, "unseen_site")
    assert sites["pointnet"]["sites"] == list(SITES)
    assert sites["pointnet"]["per_class"] == mj["models"]["pointnet"]["unseen_site"]["per_class"]
    mj2 = metrics_json(results, blocks, sites)
    assert (
        mj2["pointnet"]["generalisation"]["returns"]
        == mj["models"]["pointnet"]["pooled"]["returns"]
    )
    assert mj2["pointnet"]["unseen_site"]["per_class"]["ground"]["f1"] is not None
    assert headline_json(mj2)["site_f1"]["pointnet"] == sites["pointnet"]["macro_f1"]


def test_rerun_gives_the_same_bytes(gen):
    root, pfile, _ = gen
    out = root / paths.GENERALISATION
    before = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    _main("generalise", "--params", pfile, "--out-root", root)
    after = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    assert before.keys() == after.keys()
    assert [str(p) for p in before if before[p] != after[p]] == []


def test_params_refuse_the_training_seed_and_duplicates():
    with pytest.raises(ParamsError, match="simulate.seed"):
        parse_params({"simulate": {"seed": 1}, "generalise": {"seeds": [1, 2]}})
    with pytest.raises(ParamsError, match="distinct"):
        parse_params({"generalise": {"seeds": [1, 1]}})
    with pytest.raises(ParamsError, match="duration_scale"):
        parse_params({"generalise": {"duration_scale": 0}})
    assert parse_params({}).generalise.seeds == [1, 2]
    assert parse_params({}).generalise.sites == [1, 2]
    with pytest.raises(ParamsError, match="simulate.site"):
        parse_params({"simulate": {"site": 2}, "generalise": {"sites": [1, 2]}})
    with pytest.raises(ParamsError, match="distinct site"):
        parse_params({"generalise": {"sites": [3, 3]}})


def test_simulate_refuses_a_seed_not_in_the_params(tmp_path):
    for flag in ("--seed", "--site"):
        with pytest.raises(SystemExit) as e:
            _main("generalise_simulate", flag, 7, "--out-root", tmp_path)
        assert e.value.code == 2
        assert not (tmp_path / "raw").exists()


# --------------------------------------------------------------------------- crossval folds


def _windows(counts: dict[str, list[int]]) -> pl.DataFrame:
    rows = []
    for rec, c in counts.items():
        rows.append({"recording": rec, **{f"n_{k}": v for k, v in zip(CLASS_NAMES, c)}})
    return pl.DataFrame(rows)


def test_folds_are_whole_flights_balanced_and_deterministic():
    w = _windows(
        {
            "a": [100, 50, 0, 0, 10],
            "b": [100, 0, 5, 0, 10],
            "c": [100, 50, 0, 8, 10],
            "d": [100, 0, 5, 8, 10],
            "e": [100, 50, 0, 0, 10],
        }
    )
    f = assign_folds(w, 2)
    assert f == assign_folds(w, 2) and set(f) == set("abcde") and set(f.values()) == {0, 1}
    # the rare classes (airplane in b, d; mini in c, d) end up on both sides where they can
    assert f["b"] != f["d"] or f["c"] != f["d"]
    for k in (2, 3, 5):
        assert set(assign_folds(w, k).values()) == set(range(k))
    with pytest.raises(ValueError, match="folds"):
        assign_folds(w, 6)
    assert all(not c for c in missing_training_classes(w, f).values())
    # b, d hold the airplane, a, c, e the M300: either side alone lacks the other's class
    assert missing_training_classes(w, {"a": 0, "b": 1, "c": 0, "d": 1, "e": 0}) == {
        0: ["m300"],
        1: ["airplane"],
    }
    split = fold_split(w, f, 0)
    val = set(split.filter(pl.col("split") == "val")["recording"])
    assert val == {r for r, k in f.items() if k == 0}


def test_groups_file_keeps_a_group_in_one_fold(tmp_path):
    w = _windows({r: [10, 1, 1, 1, 1] for r in "abcd"})
    g = tmp_path / "groups.yaml"
    g.write_text("day1: [a, b]\nday2: [c]\nday3: [d]\n")
    groups = read_groups(g, list("abcd"))
    f = assign_folds(w, 3, groups)
    assert f["a"] == f["b"] and len(set(f.values())) == 3
    g.write_text("day1: [a, b]\nday2: [c]\n")
    with pytest.raises(ValueError, match="in no group"):
        read_groups(g, list("abcd"))


@pytest.mark.slow
def test_crossval_runs_two_folds_on_tiny(tiny_run, tmp_path):
    params = yaml.safe_load((REPO / "params.yaml").read_text())
    params["simulate"]["profile"] = "tiny"
    pfile = tmp_path / "params.yaml"
    pfile.write_text(yaml.safe_dump(params, sort_keys=False))
    work, out = tmp_path / "work", tmp_path / "crossval"
    sets = [
        "train.max_epochs=1",
        "baselines.random_forest.n_estimators=5",
        "baselines.xgboost.n_estimators=5",
        "oversample.airplane_fraction=0.0",
    ]
    argv = ["--folds", 2, "--params", pfile, "--out-root", tiny_run.root]
    argv += ["--work", work, "--out", out]
    for s in sets:
        argv += ["--set", s]
    # tiny has two flights; only the circuit holds the airplane: refused before any training
    with pytest.raises(SystemExit) as e:
        _main("tools.crossval", *argv)
    assert e.value.code == 2 and not work.exists()
    _main("tools.crossval", *argv, "--allow-missing-classes")
    check_complete(out, "crossval")
    runs = pl.read_csv(out / "runs.csv")
    assert runs.height == 2 * len(EVALUATED_MODELS)
    assert sorted(set(runs["fold"])) == [0, 1]
    folds = json.loads((out / "folds.json").read_text())["folds"]
    labeled = read_labeled_points(tiny_run.root / paths.LABELED_POINTS, ["label"])
    assert set(folds) == set(window_table(labeled, 200.0)["recording"])
    # each fold scores every return of its validation recordings, once
    per_rec = labeled.group_by("recording").len()
    for fold in (0, 1):
        recs = [r for r, k in folds.items() if k == fold]
        want = int(per_rec.filter(pl.col("recording").is_in(recs))["len"].sum())
        got = runs.filter((pl.col("fold") == fold) & (pl.col("model") == "pointnet"))
        assert got["returns"][0] == want
    summary = (out / "summary.md").read_text()
    assert "| pointnet | accuracy | 2 |" in summary
    s = pl.read_csv(out / "summary.csv")
    acc = s.filter((pl.col("model") == "pointnet") & (pl.col("metric") == "accuracy"))
    v = runs.filter(pl.col("model") == "pointnet")["accuracy"].to_numpy()
    assert acc["mean"][0] == pytest.approx(v.mean(), abs=1e-6)
    assert acc["std"][0] == pytest.approx(v.std(ddof=1), abs=1e-6)


def test_direct_runs_score_the_unseen_campaigns_as_the_stage(gen, tiny_windows, tmp_path, capsys):
    """sweep_report --direct --unseen: each trained model is also scored on every return of
    the unseen campaigns (the generalise protocol, pooled over generalise.seeds), from its
    saved files; the summary gets the unseen columns."""
    from pipeline.tools import sweep_report

    gen_root, pfile, _ = gen
    root = tmp_path / "root"
    (root / "processed").mkdir(parents=True)
    (root / paths.WINDOWS_DIR).symlink_to(tiny_windows / paths.WINDOWS_DIR)
    (root / "processed/generalise").symlink_to(gen_root / "processed/generalise")
    out_json = tmp_path / "direct.json"
    argv = [
        "--direct", "--root", root, "--params", pfile, "--models", "no_tnet", "--seeds", "0",
        "-S", "train.max_epochs=1", "-S", "train.compile=false", "-S", "train.threads=1",
        "--unseen", "--json", out_json, "--out", tmp_path / "sweep",
    ]  # fmt: skip
    assert sweep_report.main([str(a) for a in argv]) == 0
    exps = json.loads(out_json.read_text())[0]["experiments"]
    n_unseen = sum(_points(gen_root, s).height for s in SEEDS)
    for e in exps:
        data = e["revs"][0]["data"]
        for name, block in data["metrics"]["reports/metrics.json"]["data"].items():
            g = block["generalisation"]
            cm = np.asarray(g["confusion"])
            assert g["returns"] == cm.sum() == n_unseen, (e["name"], name)
            assert g["accuracy"] == pytest.approx(cm.trace() / cm.sum(), abs=1e-6)
            per_seed = [k for k in data["direct"]["unseen_accuracy"] if k.startswith(name)]
            assert per_seed == [f"{name}/seed{s}" for s in SEEDS] + [
                f"{name}/site{s}" for s in SITES
            ]
            s = block["unseen_site"]
            assert s["returns"] == sum(np.asarray(s["confusion"]).ravel())
            assert s["returns"] == sum(_site_points(gen_root, x).height for x in SITES)
    runs = pl.read_csv(tmp_path / "sweep/runs.csv")
    assert runs["unseen_accuracy"].is_not_null().all() and runs["f1_ground"].is_not_null().all()
    assert runs["site_accuracy"].is_not_null().all()
    md = (tmp_path / "sweep/summary.md").read_text()
    assert "unseen accuracy" in md and "F1 infrastructure" in md
    (root / "processed/generalise").unlink()
    argv[argv.index("--json") + 1] = tmp_path / "other.json"
    capsys.readouterr()
    assert sweep_report.main([str(a) for a in argv]) == 2  # no labelled unseen campaign
    assert "generalise_merge_labels" in capsys.readouterr().err


def test_generalise_can_be_turned_off_and_names_the_users_unseen_campaigns(tmp_path):
    """`generalise.seeds: []` (with no campaigns) is accepted and the stage writes
    a report saying it did not run; evaluate then copies nothing into metrics.json."""
    from pipeline.core.evaluation.evaluate import generalisation_blocks
    from pipeline.stages import generalise as stage

    off = parse_params({"generalise": {"seeds": [], "sites": []}})
    assert off.generalise.seeds == [] and off.generalise.campaigns == []
    got = parse_params({"generalise": {"campaigns": ["raw/other-day/"]}}).generalise.campaigns
    assert got == ["raw/other-day"]
    for bad in (["../x"], ["raw/a", "raw/a"], ["raw/a b"]):
        with pytest.raises(ParamsError, match="campaign folders"):
            parse_params({"generalise": {"campaigns": bad}})
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump({"generalise": {"seeds": [], "sites": []}}))
    stage.main(["--params", str(params), "--out-root", str(tmp_path)])
    out = tmp_path / "reports/generalisation"
    mj = json.loads((out / "metrics.json").read_text())
    assert mj["run"] is False and mj["models"] == {} and "off" in mj["why"]
    assert "Not run" in (out / "report.md").read_text()
    assert generalisation_blocks(out / "metrics.json", {"pointnet": "x"}) == {}
