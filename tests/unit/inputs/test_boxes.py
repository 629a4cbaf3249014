"""Manual labels by box (labels/<recording>.boxes.yaml) and merge_labels' manual_box source."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest
from builders.campaign import box as campaign_box

from pipeline.core.base.schema import CLASS_IDS
from pipeline.core.inputs import boxes as B

T0 = 1_781_429_400_000_000_000  # 2026-06-14T09:30:00Z


def box(t_start="2026-06-14T09:30:00Z", t_end="2026-06-14T09:30:10.5Z", **kw) -> dict:
    return campaign_box(t_start, t_end, **kw)


def test_rfc3339_times():
    assert B.parse_utc_ns("2026-06-14T09:30:00Z", "w") == T0
    assert B.parse_utc_ns("2026-06-14T09:30:03.5Z", "w") == T0 + 3_500_000_000
    assert B.parse_utc_ns("2026-06-14T10:30:00.000000001+01:00", "w") == T0 + 1
    import datetime as dt

    unquoted = dt.datetime(2026, 6, 14, 9, 30, 0, 250000, tzinfo=dt.UTC)  # what YAML makes
    assert B.parse_utc_ns(unquoted, "w") == T0 + 250_000_000
    assert B.utc_string(T0 + 3_500_000_000) == "2026-06-14T09:30:03.5Z"
    for bad in ("2026-06-14T09:30:00", "14/06/2026", 5):
        with pytest.raises(B.BoxFileError, match="w: "):
            B.parse_utc_ns(bad, "w")


@pytest.mark.parametrize(
    "change, message",
    [
        ({"class": "drone"}, "box 1: key `class`: unknown class 'drone'"),
        ({"frame": "ned"}, "box 1: key `frame`"),
        ({"size": [1, 0, 1]}, "box 1: key `size`: expected 3 finite numbers > 0"),
        ({"center": [1, 2]}, "box 1: key `center`: expected a list of 3 numbers"),
        ({"t_end": "2026-06-14T09:29:00Z"}, "box 1: t_end .* is before t_start"),
        ({"colour": "red"}, r"box 1: unknown key\(s\) \['colour'\]"),
        ({"yaw_deg": "north"}, "box 1: key `yaw_deg`: expected a finite number"),
    ],
)
def test_parse_errors_name_file_and_box(change, message):
    with pytest.raises(B.BoxFileError, match=f"f.boxes.yaml: {message}"):
        B.parse_boxes([box(), box(**change)], "f.boxes.yaml")


def test_missing_key_and_not_a_list(tmp_path):
    bad = box()
    del bad["yaw_deg"]
    with pytest.raises(B.BoxFileError, match=r"box 0: missing key\(s\) \['yaw_deg'\]"):
        B.parse_boxes([bad], "f")
    p = tmp_path / "r.boxes.yaml"
    p.write_text("class: mini\n")
    with pytest.raises(B.BoxFileError, match=f"{p}: expected a YAML list of boxes"):
        B.load_boxes(p)


def cols(**kw) -> dict[str, np.ndarray]:
    n = len(next(iter(kw.values())))
    base = {c: np.zeros(n) for c in ("x", "y", "z", "e", "n", "u", "doppler")}
    base["t_utc_ns"] = np.full(n, T0 + 1_000_000_000, np.int64)
    base.update({k: np.asarray(v) for k, v in kw.items()})
    return base


def test_inside_enu_compass_yaw_radar_yaw_and_doppler():
    # A 4 m x 2 m box heading east (compass 90): 1.9 m east is inside, 1.9 m north is not.
    (b,) = B.parse_boxes([box(yaw_deg=90.0)], "f")
    c = cols(e=[1.9, 0.0, -1.9, 0.0], n=[0.0, 1.9, 0.0, 0.9])
    assert B.inside(b, c).tolist() == [True, False, True, True]
    # Radar frame: yaw from x towards y; 90 puts the length axis along y.
    (b,) = B.parse_boxes([box(frame="radar", yaw_deg=90.0, center=[10, 0, 0])], "f")
    c = cols(x=[10.0, 11.9, 10.0], y=[1.9, 0.0, -1.9])
    assert B.inside(b, c).tolist() == [True, False, True]
    # Doppler bounds and the interval; no position (NaN) is never inside an enu box.
    (b,) = B.parse_boxes([box(min_abs_doppler_mps=0.5, max_abs_doppler_mps=3.0)], "f")
    c = cols(doppler=[-1.0, 0.2, 4.0, 1.0, 1.0], e=[0, 0, 0, 0, np.nan])
    c["t_utc_ns"][3] = T0 + 11_000_000_000  # after t_end
    assert B.inside(b, c).tolist() == [True, False, False, False, False]


def test_apply_boxes_later_box_wins_and_counts():
    # Two 4 m boxes heading east (compass 90), overlapping between e = -0.5 and 2.
    bx = B.parse_boxes(
        [box(yaw_deg=90.0), box(**{"class": "m300"}, center=[1.5, 0, 0], yaw_deg=90.0)], "f"
    )
    c = cols(e=[-1.5, 0.0, 3.0, 9.0])
    label, stats = B.apply_boxes(c, bx)
    assert label.tolist() == [CLASS_IDS["mini"], CLASS_IDS["m300"], CLASS_IDS["m300"], -1]
    assert [(s["inside"], s["returns"], s["overridden"]) for s in stats] == [(2, 1, 1), (2, 2, 0)]


def test_box_labels_warns_for_an_empty_box_and_rejects_unknown_recordings():
    pts = pl.DataFrame(
        {
            "recording": ["r", "r"],
            "stamp_ns": [1, 1],
            "point": [0, 1],
            "t_utc_ns": [T0 + 10**9] * 2,
            "x": [0.0, 0.0],
            "y": [0.0, 0.0],
            "z": [0.0, 0.0],
            "doppler": [0.0, 0.0],
            "e": [0.0, 50.0],
            "n": [0.0, 0.0],
            "u": [0.0, None],
        }
    )
    bx = B.parse_boxes([box(), box(center=[100, 0, 0])], "r.boxes.yaml")
    labels, stats, warnings = B.box_labels(pts, {"r": bx})
    assert labels["point"].to_list() == [0] and stats["r"]["labelled"] == 1
    assert warnings == ["labels/r.boxes.yaml: box 1 (mini) labels no return"]
    with pytest.raises(B.BoxFileError, match="no ingested recording named 'other'"):
        B.box_labels(pts, {"other": bx})


def two_boxes_from_truth(sync: pl.DataFrame, truth: pl.DataFrame) -> list[dict]:
    """What a reviewer draws: the Mini's track split in two halves, one box around each,
    aligned with the direction of flight, 1 m of margin, moving returns only."""
    mini = sync.join(truth.filter(pl.col("label") == "mini"), on=["stamp_ns", "point"])
    t = mini["t_utc_ns"].to_numpy()
    mid = (int(t.min()) + int(t.max())) // 2
    out = []
    for sel in (t <= mid, t > mid):
        part = mini.filter(pl.Series(sel))
        e, n, u = (part[c].to_numpy() for c in ("e", "n", "u"))
        de, dn = e[-1] - e[0], n[-1] - n[0]
        heading = np.degrees(np.arctan2(de, dn))  # compass heading of the flight
        h = np.radians(heading)
        along = e * np.sin(h) + n * np.cos(h)
        across = e * np.cos(h) - n * np.sin(h)
        ca, cx = (along.min() + along.max()) / 2, (across.min() + across.max()) / 2
        ce = ca * np.sin(h) + cx * np.cos(h)
        cn = ca * np.cos(h) - cx * np.sin(h)
        ts = part["t_utc_ns"].to_numpy()
        out.append(
            {
                "class": "mini",
                "t_start": B.utc_string(int(ts.min()) - 50_000_000),
                "t_end": B.utc_string(int(ts.max()) + 50_000_000),
                "frame": "enu",
                "center": [round(float(v), 2) for v in (ce, cn, (u.min() + u.max()) / 2)],
                "size": [
                    round(float(np.ptp(along)) + 2.0, 2),
                    round(float(np.ptp(across)) + 2.0, 2),
                    round(float(np.ptp(u)) + 2.0, 2),
                ],
                "yaw_deg": round(float(heading), 1),
                "min_abs_doppler_mps": 0.3,
            }
        )
    return out


def test_two_boxes_label_the_mini_through_merge_labels(tiny_run, tmp_path, capsys):
    """Round trip of manual boxes: without the per-point CSV, two boxes drawn on the Mini's track
    reach >= 95 % of the truth's Mini returns through merge_labels."""
    run = tiny_run.copy(tmp_path)
    rec = "tiny01_mixed"
    (run.campaign / "labels" / f"{rec}.csv").unlink()  # no per-point manual labels at all
    sync = pl.read_parquet(run.root / "processed/sync/points" / f"{rec}.parquet")
    truth = pl.read_parquet(run.campaign / "truth" / f"{rec}.parquet")
    drawn = two_boxes_from_truth(sync, truth)
    B.dump_boxes(drawn, run.campaign / "labels" / f"{rec}.boxes.yaml")
    assert len(B.load_boxes(run.campaign / "labels" / f"{rec}.boxes.yaml")) == 2
    run.stage("merge_labels")
    labeled = pl.read_parquet(run.root / "processed/labeled/points" / f"{rec}.parquet")
    j = labeled.join(truth, on=["stamp_ns", "point"], suffix="_truth")
    is_mini = j["label_truth"] == "mini"
    got = (j["label"] == CLASS_IDS["mini"]) & is_mini
    recall = got.sum() / is_mini.sum()
    precision = got.sum() / (j["label"] == CLASS_IDS["mini"]).sum()
    print(f"two boxes: Mini recall {recall:.4f}, precision {precision:.4f}")
    assert recall >= 0.95
    assert set(j.filter(is_mini & got)["label_source"].unique()) == {"manual_box"}
    ds = json.loads((run.root / "reports/labels/dataset.json").read_text())
    per_box = ds["manual_box_files"][rec]["boxes"]
    assert [b["box"] for b in per_box] == [0, 1] and all(b["returns"] > 0 for b in per_box)
    assert sum(b["returns"] for b in per_box) == ds["label_sources"]["manual_box"]
    assert ds["warnings"] == []
    md = (run.root / "reports/labels/dataset.md").read_text()
    assert "## Manual boxes" in md


def test_merge_labels_box_file_errors_and_warnings(tiny_run, tmp_path, capsys):
    run = tiny_run.copy(tmp_path)
    f = run.campaign / "labels" / "tiny02_circuit.boxes.yaml"
    B.dump_boxes([box(center=[5000, 0, 0])], f)
    run.stage("merge_labels")
    assert "box 0 (mini) labels no return" in capsys.readouterr().err
    ds = json.loads((run.root / "reports/labels/dataset.json").read_text())
    assert ds["warnings"] and ds["manual_box_files"]["tiny02_circuit"]["labelled"] == 0
    f.write_text("- class: mini\n  frame: enu\n")
    with pytest.raises(SystemExit) as exc:  # the stage CLI: one line naming file and box
        run.stage("merge_labels")
    assert exc.value.code == 2
    assert f"{f}: box 0: missing key(s) ['t_start'" in capsys.readouterr().err
