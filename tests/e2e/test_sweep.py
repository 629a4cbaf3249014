"""sweep_report: parsing `dvc exp show --json`, and a real two-experiment queue (slow)."""

import json
import subprocess
import sys
import time

import polars as pl
import pytest
from builders import REPO
from builders.e2e import E2ERepo, dvc, e2e_repo, private_copy
from builders.tools import exp_show_entry

from pipeline.tools import sweep_report as S


def test_a_running_experiment_shows_its_baselines_metrics_and_is_not_a_run():
    """`dvc exp show` gives a running experiment its baseline commit's metrics; counting them
    would add the baseline's numbers as that (variant, seed)'s result."""
    data = [
        {
            "rev": "b" * 40,
            "name": "main",
            "data": {},
            "experiments": [
                exp_show_entry("a", "one_tnet", 0, 0.9, "2026-01-01T00:00:01"),
                exp_show_entry("r", "one_tnet", 1, 0.99, "2026-01-01T00:00:02", state="running"),
            ],
        }
    ]
    runs, counts = S.collect_with_baselines(data, "pointnet", include_baseline=False)
    assert runs["name"].to_list() == ["a"]
    assert counts["without_metrics"] == 1 and counts["states"]["running"] == 1


def exp_show():
    base = {
        "rev": "b" * 40,
        "name": "main",
        "data": {"params": {}, "metrics": {}},
        "experiments": [
            exp_show_entry("a", "one_tnet", 0, 0.9, "2026-01-01T00:00:01"),
            exp_show_entry("b", "one_tnet", 1, 0.8, "2026-01-01T00:00:02"),
            exp_show_entry("c", "no_tnet", 0, 0.7, "2026-01-01T00:00:03"),
            exp_show_entry(
                "d", "no_tnet", 0, 0.75, "2026-01-01T00:00:04"
            ),  # rerun of c: newest wins
            exp_show_entry("e", "pointnet", 0, 0.6, "2026-01-01T00:00:05"),
            exp_show_entry("f", "pointnet", 1, None, "", state="queued", metrics=False),
        ],
    }
    return [{"rev": "workspace", "name": None, "data": {}, "experiments": None}, base]


def test_collect_runs_groups_variants_in_paper_order_and_counts_the_rest():
    runs, counts = S.collect_runs(exp_show())
    assert runs["variant"].to_list() == ["pointnet", "one_tnet", "one_tnet", "no_tnet"]
    assert runs.filter(pl.col("variant") == "no_tnet")["accuracy"].to_list() == [0.75]
    assert counts["experiments"] == 6 and counts["without_metrics"] == 1
    assert counts["duplicates_dropped"] == 1 and counts["states"]["queued"] == 1
    summary = S.summarise(runs)
    one = summary.filter(pl.col("variant") == "one_tnet").row(0, named=True)
    assert one["runs"] == 2 and one["seeds"] == "0,1"
    assert one["accuracy_mean"] == pytest.approx(0.85)


def test_main_writes_box_plot_and_summary(tmp_path):
    src = tmp_path / "exp.json"
    src.write_text(json.dumps(exp_show()))
    assert S.main(["--json", str(src), "--out", str(tmp_path / "sweep")]) == 0
    md = (tmp_path / "sweep/summary.md").read_text()
    assert "One TNet (`one_tnet`) | 2 | 0,1 | 0.850" in md
    assert (tmp_path / "sweep/boxplot.png").read_bytes()[:4] == b"\x89PNG"
    assert pl.read_csv(tmp_path / "sweep/runs.csv").height == 4


def test_main_fails_clearly_without_finished_experiments(tmp_path, capsys):
    src = tmp_path / "exp.json"
    src.write_text(json.dumps([{"rev": "b" * 40, "name": "main", "data": {}, "experiments": None}]))
    assert S.main(["--json", str(src), "--out", str(tmp_path / "sweep")]) == 1
    assert "no finished experiments" in capsys.readouterr().err


def test_baseline_runs_are_grouped_per_model_with_their_own_seed(tmp_path):
    data = exp_show()
    for seed, acc in ((0, 0.5), (1, 0.6)):
        e = exp_show_entry(f"baselines-s{seed}", "one_tnet", 0, 0.95, f"2026-01-02T00:00:0{seed}")
        d = e["revs"][0]["data"]
        d["params"]["params.yaml"]["data"]["baselines"] = {
            b: {"seed": seed} for b in ("random_forest", "xgboost")
        }
        block = d["metrics"]["reports/metrics.json"]["data"]
        block["random_forest"] = {**block["pointnet"], "accuracy": acc}
        block["xgboost"] = {**block["pointnet"], "accuracy": acc + 0.01}
        data[1]["experiments"].append(e)
    runs, counts = S.collect_with_baselines(data, "pointnet", False)
    # the baselines' experiments are not one_tnet runs (their PointNet is the commit's)
    assert runs.filter(pl.col("group") == "one_tnet")["accuracy"].to_list() == [0.9, 0.8]
    rf = runs.filter(pl.col("group") == "random_forest")
    assert rf["seed"].to_list() == [0, 1] and rf["accuracy"].to_list() == [0.5, 0.6]
    assert rf["variant"].to_list() == ["random_forest"] * 2
    assert counts["baseline_runs"] == {"random_forest": 2, "xgboost": 2}
    src = tmp_path / "exp.json"
    src.write_text(json.dumps(data))
    assert S.main(["--json", str(src), "--out", str(tmp_path / "sweep"), "--note", "N"]) == 0
    md = (tmp_path / "sweep/summary.md").read_text()
    assert "| Random Forest (`random_forest`) | 2 | 0,1 | 0.550" in md and "\nN\n" in md


def test_direct_sweep_trains_scores_and_resumes(tiny_windows, tmp_path, capsys):
    """--direct trains each variant x seed and the baselines per seed on one workspace's
    windows, scores all_returns as evaluate does, and a second call trains nothing."""
    out_json = tmp_path / "direct.json"
    argv = [
        "--direct", "--root", str(tiny_windows), "--models", "no_tnet", "--seeds", "0",
        "-S", "train.max_epochs=1", "-S", "train.compile=false", "-S", "train.threads=1",
        "--json", str(out_json), "--out", str(tmp_path / "sweep"),
    ]  # fmt: skip
    assert S.main(argv) == 0
    first = json.loads(out_json.read_text())
    names = [e["name"] for e in first[0]["experiments"]]
    assert names == ["sweep-no_tnet-s0", "baselines-s0"]
    run = first[0]["experiments"][0]["revs"][0]["data"]
    assert run["params"]["params.yaml"]["data"]["train"]["max_epochs"] == 1
    assert run["direct"]["epochs_run"] == 1 and run["direct"]["wall_s"] > 0
    acc = run["metrics"]["reports/metrics.json"]["data"]["pointnet"]["accuracy"]
    assert 0.0 < acc <= 1.0
    runs = pl.read_csv(tmp_path / "sweep/runs.csv")
    assert runs["group"].to_list() == ["no_tnet", "random_forest", "xgboost"]
    md = (tmp_path / "sweep/summary.md").read_text()
    assert "3 results (one per finished run and model) from direct runs without DVC" in md
    capsys.readouterr()
    assert S.main(argv) == 0  # resumed: nothing trains again
    assert "sweep-no_tnet-s0: already in" in capsys.readouterr().out
    assert json.loads(out_json.read_text()) == first
    argv[argv.index("train.max_epochs=1")] = "train.max_epochs=2"
    assert S.main(argv) == 2  # the same run name with other settings: refused, named
    err = capsys.readouterr().err
    assert "sweep-no_tnet-s0" in err and "is there with overrides" in err and "--json" in err


@pytest.fixture(scope="module")
def repo(tmp_path_factory):
    """A private copy of the tiny end-to-end repository: the experiments' refs and queue
    stay in it."""
    src = e2e_repo(tmp_path_factory)
    return E2ERepo(private_copy(src.root, tmp_path_factory.mktemp("sweep") / "repo"), 0, "")


@pytest.mark.slow
def test_two_experiment_queue_is_found_by_sweep_report(repo):
    """Two experiments queued and run at once (`dvc queue start -j 2`): both finish, each
    training with its share of train.threads (2 threads / 2 queue workers = 1)."""
    root = repo.root
    # Only train and evaluate rerun in each experiment (the rest comes from the cache).
    dvc(
        "exp",
        "run",
        "--queue",
        "-S",
        "train.model=one_tnet,no_tnet",
        "-S",
        "train.seed=1",
        "-S",
        "train.max_epochs=1",
        cwd=root,
    )
    dvc("queue", "start", "-j", "2", cwd=root)
    deadline = time.monotonic() + 900
    while True:
        status = dvc("queue", "status", cwd=root).stdout
        if not any(s in status for s in ("Queued", "Running")):
            break
        if time.monotonic() > deadline:
            dvc("queue", "kill", "--all", cwd=root, check=False)
            raise AssertionError(f"queue did not finish in 900 s:\n{status}")
        time.sleep(3)
    assert status.count("Success") == 2, status
    names = [line.split()[1] for line in status.splitlines() if "Success" in line]
    for name in names:  # the train stage says how many threads it got
        log = dvc("queue", "logs", name, cwd=root).stdout
        assert "1 threads" in log, log[-3000:]
    table = dvc("exp", "show", "--md", cwd=root).stdout
    assert "one_tnet" in table and "no_tnet" in table
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline.tools.sweep_report", "--out", str(root.parent / "sweep")],
        cwd=root,
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    runs = pl.read_csv(root.parent / "sweep/runs.csv")
    assert sorted(runs["variant"].to_list()) == ["no_tnet", "one_tnet"]
    assert runs["seed"].to_list() == [1, 1]
    assert (root.parent / "sweep/boxplot.png").is_file()
    # metrics diff against an experiment with other params names the headline metric
    name = runs["name"][0]
    diff = dvc("metrics", "diff", "HEAD", name, "--md", cwd=root).stdout
    params = dvc("params", "diff", "HEAD", name, "--md", cwd=root).stdout
    assert "train.seed" in params
    base = json.loads((root / "reports/metrics.json").read_text())["pointnet"]["accuracy"]
    if runs["accuracy"][0] != pytest.approx(base, abs=1e-6):
        assert "pointnet.accuracy" in diff, diff


def test_the_committed_study_is_what_its_experiments_give(tmp_path):
    """reports/studies/architecture/ is built from the `dvc exp show --json` committed beside
    it: the four variants and both baselines over seeds 0-2, each a finished queued
    experiment."""
    sweep = REPO / "reports/studies/architecture"
    assert S.main(["--json", str(sweep / "exp_show.json"), "--out", str(tmp_path)]) == 0
    for f in ("runs.csv", "summary.csv"):
        assert (tmp_path / f).read_bytes() == (sweep / f).read_bytes(), f
    runs = pl.read_csv(sweep / "runs.csv")
    assert set(runs["state"]) == {"success"}
    groups = runs.group_by("group").agg(pl.col("seed").sort()).sort("group")
    assert groups["group"].to_list() == sorted(
        ["pointnet", "one_tnet", "one_tnet_half", "no_tnet", "random_forest", "xgboost"]
    )
    assert all(seeds == [0, 1, 2] for seeds in groups["seed"].to_list())
