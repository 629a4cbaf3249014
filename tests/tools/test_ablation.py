"""The ablation runner: queued commands, grouping experiments by row, the report."""

from __future__ import annotations

import json

import polars as pl
import pytest
from builders.tools import exp_show_entry

from pipeline.tools import ablation as A


def test_commands_queue_one_named_experiment_per_row_and_seed():
    cmds = A.commands(["paper", "height", "aug_rotate"], [0, 1], ["train.max_epochs=2"])
    assert len(cmds) == 6
    names = [c[c.index("-n") + 1] for c in cmds]
    assert names[:2] == ["abl-paper-s0", "abl-paper-s1"]
    height = cmds[2]
    assert "train.features=paper+height" in height and "train.seed=0" in height
    assert "train.max_epochs=2" in height and height[-2:] == ["-S", "train.max_epochs=2"]
    assert all(A.row_of(n) for n in names)
    assert A.row_of("exp-1234") is None and A.row_of("abl-nonsense-s0") is None


def test_an_experiment_name_git_would_refuse_is_the_tools_one_line_error(monkeypatch, capsys):
    monkeypatch.setitem(A.ROWS, "a b", ({"train.lr": 0.01}, "a row whose name has a space"))
    monkeypatch.setitem(A.ROWS, "x..y", ({"train.lr": 0.01}, "a row whose name has '..'"))
    for row in ("a b", "x..y"):
        assert A.main(["queue", "--rows", row, "--seeds", "0", "--dry-run"]) == 2
        out, err = capsys.readouterr()
        assert out == ""  # refused before any command is printed or run
        assert err.startswith(
            f"ablation: --rows '{row}', --seeds 0: experiment name 'abl-{row}-s0'"
        )
        assert err.count("\n") == 1


def test_every_row_is_valid_params():
    from pipeline.core.evaluation.sweep import _apply_overrides

    runs = A.direct_runs(list(A.ROWS), [3], ["train.max_epochs=2"])
    assert [r.name for r in runs] == [A.experiment_name(row, 3) for row in A.ROWS]
    for run, (overrides, what) in zip(runs, A.ROWS.values()):
        assert what and A.NAME_RE.match(run.name)
        train, _ = _apply_overrides("params.yaml", run.overrides)
        assert train.seed == 3 and train.max_epochs == 2
        for k, v in overrides.items():  # -S wins over the row, as in `queue`
            if k != "train.max_epochs":
                assert getattr(train, k.split(".", 1)[1]) == v


def test_direct_refuses_overrides_outside_train_and_baselines():
    from pipeline.core.evaluation.sweep import _apply_overrides

    with pytest.raises(ValueError, match="window.points.*cannot run without DVC"):
        _apply_overrides("params.yaml", {"window.points": 128})


def ablation_show():
    rows = [
        exp_show_entry("abl-paper-s0", "one_tnet", 0, 0.90, "2026-01-01T00:00:01"),
        exp_show_entry("abl-paper-s1", "one_tnet", 1, 0.80, "2026-01-01T00:00:02"),
        exp_show_entry(
            "abl-height-s0", "one_tnet", 0, 0.95, "2026-01-01T00:00:03"
        ),  # same model + seed
        exp_show_entry("abl-height-s1", "one_tnet", 1, None, "", state="queued", metrics=False),
        exp_show_entry(
            "other-exp", "no_tnet", 0, 0.5, "2026-01-01T00:00:04"
        ),  # not an ablation run
    ]
    return [{"rev": "b" * 40, "name": "main", "data": {}, "experiments": rows}]


def test_report_groups_by_row_not_by_variant(tmp_path, capsys):
    src = tmp_path / "show.json"
    src.write_text(json.dumps(ablation_show()))
    rc = A.main(["report", "--json", str(src), "--out", str(tmp_path / "abl"), "--note", "tiny"])
    assert rc == 0
    runs = pl.read_csv(tmp_path / "abl/runs.csv")
    assert runs["group"].to_list() == ["paper", "paper", "height"]
    summary = pl.read_csv(tmp_path / "abl/summary.csv")
    assert summary["row"].to_list() == ["paper", "height"]
    assert summary["accuracy_mean"].to_list() == pytest.approx([0.85, 0.95])
    md = (tmp_path / "abl/summary.md").read_text()
    assert "Ablation" in md and "`train.features=paper+height`" in md and "tiny" in md
    assert "other experiments ignored: 1" in md
    assert (tmp_path / "abl/boxplot.png").is_file()


def test_report_without_runs_fails_clearly(tmp_path, capsys):
    src = tmp_path / "show.json"
    src.write_text(json.dumps([{"rev": "b" * 40, "name": "main", "data": {}, "experiments": []}]))
    assert A.main(["report", "--json", str(src), "--out", str(tmp_path / "abl")]) == 1
    assert "pipeline.tools.ablation queue" in capsys.readouterr().err


def test_queue_dry_run_and_unknown_rows(capsys):
    assert A.main(["queue", "--rows", "paper,lr_cosine", "--seeds", "4", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "abl-lr_cosine-s4" in out and "train.lr_schedule=cosine" in out
    assert A.main(["queue", "--rows", "bogus", "--dry-run"]) == 2
