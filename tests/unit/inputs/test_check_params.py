"""params.yaml values that used to pass but must not, and the check_params stage."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import yaml
from builders import REPO
from builders.campaign import minimal_campaign

from pipeline.core.base import paths
from pipeline.core.base.params import ParamsError, parse_params
from pipeline.core.inputs.input_checks import check_against_campaign

ROOT = REPO


def _params(**sections) -> dict:
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    for dotted, value in sections.items():
        keys = dotted.split("__")
        d = raw
        for k in keys[:-1]:
            d = d.setdefault(k, {})
        d[keys[-1]] = value
    return raw


def _fails(match: str, **sections) -> str:
    with pytest.raises(ParamsError, match=match) as exc:
        parse_params(_params(**sections))
    return str(exc.value)


def test_the_repository_params_pass():
    parse_params(_params())


def test_unknown_top_level_section_fails():
    raw = _params()
    raw["trian"] = {"max_epochs": 1}
    with pytest.raises(ParamsError, match="trian"):
        parse_params(raw)


def test_unknown_key_in_a_section_fails():
    _fails("lerning_rate", train__lerning_rate=0.01)


def test_class_val_min_above_max_fails():
    _fails("class_val_min.*class_val_max", split__class_val_min=0.4, split__class_val_max=0.3)


def test_simulate_latency_min_above_max_fails():
    _fails("min .* must be <= max", simulate__target_log_latency_s=[0.3, 0.1])


def test_simulate_latency_refuses_booleans():
    _fails("two numbers", simulate__target_log_latency_s=[True, 0.2])


def test_range_bins_out_of_order_fail():
    msg = _fails("strictly increasing", evaluate__range_bins_m=[0, 20, 10, 30])
    assert "edge 2 (10" in msg


def test_range_bins_repeated_edge_fails():
    _fails("strictly increasing", evaluate__range_bins_m=[0, 10, 10, 30])


def test_range_bins_need_two_edges():
    _fails("at least 2", evaluate__range_bins_m=[10])


def test_negative_tree_depth_fails():
    _fails("max_depth", baselines__random_forest__max_depth=-5)
    _fails("max_depth", baselines__xgboost__max_depth=0)


def test_null_random_forest_depth_passes():
    p = parse_params(_params(baselines__random_forest__max_depth=None))
    assert p.baselines.random_forest.max_depth is None


@pytest.mark.parametrize(
    "key, value",
    [
        ("window__points", True),
        ("train__max_epochs", "4"),
        ("train__batch_size", 32.0),
        ("split__require_stratified", 1),
        ("split__require_stratified", "yes"),
        ("train__compile", 0),
        ("train__lr", True),
        ("sync__estimate_offset", "false"),
    ],
)
def test_strict_integers_and_booleans(key, value):
    _fails(key.split("__")[-1], **{key: value})


def test_a_float_field_still_takes_an_int():
    assert parse_params(_params(train__lr=1)).train.lr == 1.0


def test_min_block_s_above_block_s_fails_with_the_right_hint():
    msg = _fails("min_block_s", split__min_block_s=20.0, split__block_s=10.0)
    assert "lower min_block_s or raise block_s" in msg
    assert "require_stratified" not in msg


def test_val_fraction_out_of_range_fails():
    _fails("val_fraction", split__val_fraction=1.5)


def test_train_model_names_the_model_variants():
    from typing import get_args

    from pipeline.core.base.params import TrainParams
    from pipeline.core.learning.model import VARIANTS

    assert set(get_args(TrainParams.model_fields["model"].annotation)) == set(VARIANTS)
    _fails("model", train__model="pointnet2")


def test_the_preset_fills_the_keys_params_yaml_leaves_null(tmp_path):
    from pipeline.core.base.params import TRAIN_PRESETS, TrainParams, train_preset_value
    from pipeline.core.evaluation.sweep import _apply_overrides

    tuned, paper = TRAIN_PRESETS["tuned"], TRAIN_PRESETS["paper"]
    assert tuned != paper and set(tuned) == set(paper)
    default = parse_params(_params()).train
    assert default.preset == "tuned"
    assert {k: getattr(default, k) for k in tuned} == tuned
    # one -S to the paper's configuration; a key set explicitly wins over the preset
    as_paper = parse_params(_params(train__preset="paper")).train
    assert {k: getattr(as_paper, k) for k in paper} == paper
    mixed = parse_params(_params(train__preset="paper", train__model="no_tnet")).train
    assert (mixed.model, mixed.max_epochs, mixed.features) == ("no_tnet", 4, "paper")
    # without a preset key (an older params.yaml) every key keeps the paper's default
    assert TrainParams() == TrainParams(preset="paper")
    assert {k: getattr(TrainParams(), k) for k in paper} == paper
    msg = _fails("preset", train__preset="fast")
    assert "paper" in msg and "tuned" in msg
    # readers of `dvc exp show` params see what the stage ran
    raw = _params()["train"]
    assert raw["model"] is None and train_preset_value(raw, "model") == tuned["model"]
    assert train_preset_value({**raw, "preset": "paper"}, "max_epochs") == 4
    assert train_preset_value({**raw, "model": "pointnet"}, "model") == "pointnet"
    # direct runs apply -S as dvc exp run does: onto the file's keys, nulls included
    f = tmp_path / "params.yaml"
    f.write_text(yaml.safe_dump(_params()))
    train, _ = _apply_overrides(f, {"train.preset": "paper", "train.seed": 2})
    assert {k: getattr(train, k) for k in paper} == paper and train.seed == 2
    # and `dvc exp run -S` itself (DVC's override of params.yaml) gives the same params
    from dvc.utils.hydra import apply_overrides

    apply_overrides(str(f), ["train.preset=paper", "train.seed=2"])
    assert parse_params(yaml.safe_load(f.read_text())).train == train
    pinned = _params(train__max_epochs=7)
    f.write_text(yaml.safe_dump(pinned))
    train, _ = _apply_overrides(f, {"train.preset": "paper"})
    assert (train.max_epochs, train.model) == (7, "one_tnet")


def test_a_model_meta_dump_is_the_resolved_keys():
    from pipeline.core.base.params import TRAIN_PRESETS, train_params_dump

    dump = train_params_dump(parse_params(_params()).train)
    assert "preset" not in dump
    assert {k: dump[k] for k in TRAIN_PRESETS["tuned"]} == TRAIN_PRESETS["tuned"]


def test_bev_recording_must_name_a_recording(tmp_path):
    c = minimal_campaign(tmp_path)
    assert check_against_campaign(c, "rec_a")["recordings"] == 1
    assert check_against_campaign(c, None)["campaign"] == "t"
    with pytest.raises(ParamsError, match="rec_b.*rec_a"):
        check_against_campaign(c, "rec_b")
    with pytest.raises(ParamsError, match="data.campaign"):
        check_against_campaign(tmp_path / "nope")


def test_bad_campaign_yaml_fails(tmp_path):
    from pipeline.core.inputs.campaign import CampaignError

    c = minimal_campaign(tmp_path)
    (c / "campaign.yaml").write_text("name: t\n")
    with pytest.raises(CampaignError, match="campaign.yaml"):
        check_against_campaign(c)


def _check(tmp_path, *args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "pipeline.stages.check_params", "--out-root", str(tmp_path), *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )


def test_stage_output_is_constant_while_params_are_valid(tmp_path):
    p1, p2 = tmp_path / "a.yaml", tmp_path / "b.yaml"
    p1.write_text(yaml.safe_dump(_params()))
    p2.write_text(yaml.safe_dump(_params(train__lr=0.5, split__seed=3)))
    out = tmp_path / "reports/checks/params.json"
    assert _check(tmp_path, "--no-campaign", "--params", str(p1)).returncode == 0
    first = out.read_bytes()
    assert _check(tmp_path, "--no-campaign", "--params", str(p2)).returncode == 0
    assert out.read_bytes() == first
    assert json.loads(first)["ok"] is True


def test_stage_fails_with_one_line_and_exit_2(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(_params(train__lerning_rate=0.1)))
    proc = _check(tmp_path, "--no-campaign", "--params", str(bad))
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert proc.stderr.startswith("check_params: ") and "lerning_rate" in proc.stderr
    assert not (tmp_path / "reports/checks/params.json").exists()


def test_every_stage_depends_on_the_checks():
    root = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    per_recording = yaml.safe_load((ROOT / "recordings/stages.template.yaml").read_text())
    for name, stage in [*root.items(), *per_recording["stages"].items()]:
        if name != "check_inputs":
            stage = stage.get("do", stage)  # a foreach stage (generalise_*)
            assert "reports/checks/inputs.json" in stage["deps"], name
    assert "reports/checks/params.json" in root["check_inputs"]["deps"]
    raw = yaml.safe_load((ROOT / "raw/dvc.yaml").read_text())["stages"]
    assert raw["check_params"]["params"] == [{"params.yaml": None}]
    assert "reports/checks/params.json" in raw["simulate"]["deps"]


def test_a_refused_check_deletes_nothing():
    """DVC deletes a stage's outputs before it runs it; the check records are
    `persist` outputs, so a refused check leaves the tracked reports/checks/*.json in place
    (tests/e2e/test_own_campaign.py refuses one through `dvc exp run` and looks)."""
    root = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    raw = yaml.safe_load((ROOT / "raw/dvc.yaml").read_text())["stages"]
    checks = ((root["check_inputs"], paths.CHECK_INPUTS), (raw["check_params"], paths.CHECK_PARAMS))
    for stage, out in checks:
        (entry,) = [o[out] for o in stage["outs"] if isinstance(o, dict) and out in o]
        assert entry == {"cache": False, "persist": True}
