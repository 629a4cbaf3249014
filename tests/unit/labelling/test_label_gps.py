import numpy as np
import polars as pl
import pytest

from pipeline.core.base.params import GateParams
from pipeline.core.labelling.gate import gate_radius_m
from pipeline.core.labelling.label_gps import LabelGpsError, Target, check_target_logs, label_gps

M300 = Target("m300", 1, (0.81, 0.67, 0.43))
OTHER = Target("other", 3, (0.25, 0.29, 0.06))
P = GateParams(
    range_accuracy_m=0.3, azimuth_accuracy_deg=1.0, elevation_accuracy_deg=1.0, epsilon_m=1.5
)


def frame(offsets_m, range_m=30.0, target_cols=("m300",), pose_null=()):
    """Returns at `offsets_m` east of a target hovering at (0, 30, 10)."""
    n = len(offsets_m)
    df = pl.DataFrame(
        {
            "recording": ["r"] * n,
            "stamp_ns": np.arange(n, dtype=np.int64) * 1000,
            "point": np.zeros(n, dtype=np.int32),
            "e": np.asarray(offsets_m, dtype=np.float32),
            "n": np.full(n, 30.0, np.float32),
            "u": np.full(n, 10.0, np.float32),
            "range_m": np.full(n, range_m, np.float32),
        }
    )
    for d in target_cols:
        te = [None if i in pose_null else 0.0 for i in range(n)]
        df = df.with_columns(
            pl.Series(f"{d}_e", te, dtype=pl.Float64),
            pl.lit(30.0).alias(f"{d}_n"),
            pl.lit(10.0).alias(f"{d}_u"),
        )
    return df


def test_gate_boundary_inside_and_outside():
    r = gate_radius_m(30.0, M300.dims_lwh_m, 0.3, 1.0, 1.0, 1.5)
    df = frame([0.0, r - 0.01, r + 0.01, -(r - 0.01), 10.0])
    out, stats = label_gps(df, [M300], P)
    assert out["stamp_ns"].to_list() == [0, 1000, 3000]
    assert out["label"].dtype == pl.Int8 and set(out["label"].to_list()) == {1}
    assert stats["targets"]["m300"]["labelled"] == 3


def test_epsilon_widens_gate():
    df = frame([3.5])
    assert label_gps(df, [M300], P)[0].height == 0
    wide = GateParams(epsilon_m=3.0)
    assert label_gps(df, [M300], wide)[0].height == 1


def test_gate_grows_with_range():
    # same 3 m offset: outside the gate at 10 m range, inside at 150 m (R sin(a_ac) terms)
    assert label_gps(frame([3.0], range_m=10.0), [M300], P)[0].height == 0
    assert label_gps(frame([3.0], range_m=150.0), [M300], P)[0].height == 1


def test_returns_without_pose_never_labelled():
    df = frame([0.0, 0.0, 0.0], pose_null=(1,))
    out, stats = label_gps(df, [M300], P)
    assert out["stamp_ns"].to_list() == [0, 2000]
    assert stats["targets"]["m300"]["returns_without_pose"] == 1


def test_two_targets_nearest_relative_wins():
    df = frame([0.0, 1.0], target_cols=("m300", "other"))
    # move `other` to 1 m east: the second return sits on it
    df = df.with_columns(pl.lit(1.0).alias("other_e"))
    out, stats = label_gps(df, [M300, OTHER], P)
    assert out["label"].to_list() == [1, 3]
    assert stats["in_several_gates"] == 2


def test_missing_target_columns_is_an_error():
    with pytest.raises(LabelGpsError, match="other_e"):
        label_gps(frame([0.0]), [M300, OTHER], P)


def test_target_without_logs_names_it():
    with pytest.raises(LabelGpsError, match=r"\['other'\].*raw/x/flightlogs/other/"):
        check_target_logs([M300, OTHER], {"host", "m300"}, "raw/x")
    check_target_logs([M300], {"host", "m300"}, "raw/x")


def test_a_target_overlapping_a_recording_without_a_label_is_reported():
    """a declared target whose log covers a recording's returns but labels none."""
    far = frame([50.0, 60.0])  # the target has a pose at every return, none is within its gate
    near = frame([0.0]).with_columns(pl.lit("s").alias("recording"))
    _, stats = label_gps(pl.concat([far, near]), [M300], P)
    assert stats["targets"]["m300"]["unlabelled_recordings"] == ["r"]
    (w,) = stats["warnings"]
    assert "target 'm300' overlaps recording 'r' in time but receives no GPS label" in w
    assert "clock_offset_s" in w and "pipeline.tools.doctor" in w
    # no pose at all (the log does not cover the recording): not this warning
    _, stats = label_gps(frame([50.0], pose_null=(0,)), [M300], P)
    assert stats["warnings"] == [] and stats["targets"]["m300"]["unlabelled_recordings"] == []


def test_label_gps_report_names_unlabelled_targets(tiny_run, tmp_path, capsys):
    """The stage, whole-campaign and per recording (summed as label_gps_report sums them): the
    same warnings in reports/labels/gps.json and on stderr."""
    import json

    import yaml
    from builders.campaign import campaign_params

    from pipeline.core.base import paths
    from pipeline.stages import label_gps as stage

    run = tiny_run.copy(tmp_path)
    params_path = campaign_params(tmp_path, run.campaign)
    params = yaml.safe_load(params_path.read_text())
    params["gate"] = dict.fromkeys(params["gate"], 0.0)  # with a tiny drone: a gate of ~0 m
    params_path.write_text(yaml.safe_dump(params, sort_keys=False))
    doc = yaml.safe_load((run.campaign / "campaign.yaml").read_text())
    for spec in doc["drones"].values():
        if spec["role"] == "target":
            spec["dims_m"] = {"l": 1e-6, "w": 1e-6, "h": 1e-6}
    (run.campaign / "campaign.yaml").write_text(yaml.safe_dump(doc))
    args = ["--campaign", str(run.campaign), "--params", str(params_path)]
    args += ["--out-root", str(run.root)]
    per = {}
    for rec in params["data"]["recordings"]:
        stage.main([*args, "--recording", rec])
        per[rec] = json.loads(
            run.root.joinpath(paths.per_recording(paths.GPS_STATS_FILE, rec)).read_text()
        )
    stage.main(args)
    whole = json.loads((run.root / paths.GPS_REPORT).read_text())
    assert stage.sum_stats(list(per.values())) == whole
    assert whole["labelled"] == 0
    targets = whole["targets"]
    assert (
        {d for d, t in targets.items() if t["unlabelled_recordings"]}
        == {d for d, t in targets.items() if t["returns_with_pose"]}
        != set()
    )
    assert len(whole["warnings"]) == sum(len(t["unlabelled_recordings"]) for t in targets.values())
    assert all("receives no GPS label" in w for w in whole["warnings"])
    assert "label_gps: warning: target" in capsys.readouterr().err
