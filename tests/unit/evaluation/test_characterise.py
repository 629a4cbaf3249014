"""Coverage computation on hand-built returns, and the four stages of labelling and
characterisation end to end on a small synthetic campaign (no simulator needed)."""

import json
import re

import numpy as np
import polars as pl
import pytest
import yaml
from builders.campaign import airdata_campaign, write_circuit_region, write_ingest_poses

from pipeline.core.base.files import write_manifest
from pipeline.core.base.geo import cartesian_to_polar, enu_to_radar
from pipeline.core.base.params import CharacteriseParams
from pipeline.core.evaluation.characterise import (
    boundary,
    classes_to_characterise,
    coverage,
    extent_by_range,
    track_range,
)
from pipeline.stages import characterise, label_gps, label_region, merge_labels

P = CharacteriseParams(min_returns=5, range_bin_m=5.0, angle_bin_deg=5.0)


def fan(r_max_at_0=80.0, half_width=40):
    """Returns on a 1 deg x 1 m grid filling r <= r_max_at_0 - |angle|."""
    ang, rng = [], []
    for a in range(-half_width, half_width + 1):
        rs = np.arange(1.0, r_max_at_0 - abs(a) + 0.5)
        ang.append(np.full(rs.size, float(a)))
        rng.append(rs)
    return np.concatenate(ang), np.concatenate(rng)


def test_boundary_is_max_range_per_angle_bin():
    ang, rng = fan()
    b = boundary(ang, rng, 5.0)
    centres = b["centre_deg"]
    for c, m in zip(centres, b["max_range_m"]):
        in_bin = np.arange(-40, 41)[
            (np.arange(-40, 41) >= c - 2.5) & (np.arange(-40, 41) < c + 2.5)
        ]
        if in_bin.size == 0:
            assert np.isnan(m)
        else:
            assert m == 80.0 - np.abs(in_bin).min()
    assert b["max_range_m"][list(centres).index(2.5)] == 80.0  # bin [0, 5) holds angle 0
    assert b["max_range_m"][list(centres).index(-2.5)] == 79.0  # bin [-5, 0): -1 deg best
    assert np.isnan(b["max_range_m"][0])  # [-90, -85): nothing seen


def test_extent_by_range_narrows_with_range():
    ang, rng = fan()
    x = extent_by_range(rng, ang, 5.0)
    lo = list(x["range_lo_m"])
    assert x["max_abs_angle_deg"][lo.index(0.0)] == 40.0
    assert x["max_abs_angle_deg"][lo.index(75.0)] == 5.0  # r >= 75 only where |a| <= 5
    assert x["max_abs_angle_deg"][lo.index(80.0)] == 0.0


def test_coverage_numbers():
    ang, rng = fan()
    el = ang / 4.0
    cov = coverage(rng, ang, el, np.full(ang.size, 20.0), P)
    assert cov["returns"] == ang.size
    assert cov["max_range_m"] == 80.0
    assert cov["azimuth_extent_deg"] == 40.0 and cov["azimuth_min_deg"] == -40.0
    assert cov["elevation_extent_deg"] == 10.0
    assert cov["azimuth_extent_short_range_deg"] == 40.0
    assert cov["power_db"]["median"] == 20.0
    by_angle = {b["angle_deg"]: b["max_range_m"] for b in cov["azimuth_boundary"]}
    assert by_angle[2.5] == 80.0 and by_angle[-37.5] == 80.0 - 36.0  # [-40, -35): -36 best
    json.dumps(cov)
    assert coverage(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), P) == {"returns": 0}


def test_classes_to_characterise_skips_ground_and_small_classes():
    labels = np.array([0] * 100 + [1] * 10 + [3] * 4)
    assert classes_to_characterise(labels, 5) == ["m300"]


def test_track_range_nan_in_gaps():
    host = pl.DataFrame(
        {"t_utc_ns": [0, 10**8, 2 * 10**8], "e": [0.0] * 3, "n": [0.0] * 3, "u": [0.0] * 3}
    )
    tgt = pl.DataFrame(
        {"t_utc_ns": [0, 10**8, 5 * 10**9], "e": [3.0] * 3, "n": [4.0] * 3, "u": [0.0] * 3}
    )
    r = track_range(np.array([5 * 10**7, 1.5 * 10**8, 3 * 10**9]), host, tgt)
    assert r[0] == pytest.approx(5.0)
    assert np.isnan(r[1]) and np.isnan(r[2])  # target log gap > 1 s; beyond the host log


# ------------------------------------------------------------------ end to end

T0 = 1_781_438_400_000_000_000


def build_campaign(root, with_target_logs=True):
    camp = root / "raw" / "c"
    (camp / "labels").mkdir(parents=True)
    (camp / "truth").mkdir()
    (camp / "campaign.yaml").write_text(yaml.safe_dump(airdata_campaign("t")))
    rng = np.random.default_rng(0)
    nf = 100  # 10 s at 10 Hz
    t = T0 + np.arange(nf, dtype=np.int64) * 100_000_000
    host = np.array([0.0, 0.0, 30.0])
    m300 = np.stack([np.linspace(-20, 20, nf), np.linspace(30, 60, nf), np.full(nf, 30.0)], 1)
    plane = np.stack([np.linspace(-300, 300, nf), np.full(nf, 400.0), np.full(nf, 80.0)], 1)
    rows = []
    for i in range(nf):
        pts = [
            m300[i] + rng.normal(0, 0.3, (3, 3)),
            np.c_[rng.uniform(-40, 40, (6, 2)) + [0, 50], np.zeros(6)],
            plane[i] + rng.normal(0, 1.0, (1, 3)),
        ]
        truth = ["m300"] * 3 + ["ground"] * 6 + ["airplane"]
        if i % 10 == 0:
            pts.append(np.array([[5.0, 20.0, 25.0]]))
            truth.append("mini")
        p = np.concatenate(pts)
        dop = np.r_[np.full(3, 1.0), np.zeros(6), [-30.0], np.zeros(len(truth) - 10)]
        rows.append(
            pl.DataFrame(
                {
                    "stamp_ns": np.full(len(p), t[i]),
                    "point": np.arange(len(p), dtype=np.int32),
                    "e": p[:, 0],
                    "n": p[:, 1],
                    "u": p[:, 2],
                    "doppler": dop,
                    "truth": truth,
                }
            )
        )
    pts = pl.concat(rows).with_columns(pl.lit("rec1").alias("recording"))
    x, y, z = enu_to_radar(pts["e"], pts["n"], pts["u"], *host, 0.0)
    r, az, el = cartesian_to_polar(x, y, z)
    f32 = pl.Float32
    ingest = pts.select("recording", "stamp_ns", "point").with_columns(
        pl.Series("x", x, f32),
        pl.Series("y", y, f32),
        pl.Series("z", z, f32),
        pl.col("stamp_ns").cast(f32).alias("doppler") * 0 + pl.Series(pts["doppler"]).cast(f32),
        pl.Series("power", rng.uniform(0, 30, pts.height), f32),
        pl.Series("range_m", r, f32),
        pl.Series("azimuth_deg", az, f32),
        pl.Series("elevation_deg", el, f32),
    )
    (root / "processed" / "ingest" / "points").mkdir(parents=True)
    ingest.write_parquet(root / "processed/ingest/points/rec1.parquet")
    write_manifest(root / "processed/ingest/points", "ingest")
    m300_at = pl.DataFrame(
        {"stamp_ns": t, "m300_e": m300[:, 0], "m300_n": m300[:, 1], "m300_u": m300[:, 2]}
    )
    sync = (
        pts.select("recording", "stamp_ns", "point", "e", "n", "u", "doppler")
        .with_columns(
            pl.col("stamp_ns").alias("t_utc_ns"),
            pl.lit(0.0).alias("host_e"),
            pl.lit(0.0).alias("host_n"),
            pl.lit(30.0).alias("host_u"),
            pl.lit(0.0).alias("host_yaw_deg"),
            pl.lit(0.0).alias("host_pitch_deg"),
            pl.lit(0.0).alias("host_roll_deg"),
            pl.Series("range_m", r),
        )
        .join(m300_at, on="stamp_ns", how="left")
    )
    (root / "processed" / "sync" / "points").mkdir(parents=True)
    sync.write_parquet(root / "processed/sync/points/rec1.parquet")
    write_manifest(root / "processed/sync/points", "sync")
    poses = [pl.DataFrame({"drone": "host", "t_utc_ns": t, "e": 0.0, "n": 0.0, "u": 30.0})]
    if with_target_logs:
        poses.append(
            pl.DataFrame(
                {"drone": "m300", "t_utc_ns": t, "e": m300[:, 0], "n": m300[:, 1], "u": m300[:, 2]}
            )
        )
    write_ingest_poses(root, pl.concat(poses), stage="ingest")
    # the airplane circuit: a box around the plane's straight pass, above 50 m, moving
    write_circuit_region(camp, e=(-350, 350), n=(350, 450), heights_m=(50, 300))
    mini = pts.filter(pl.col("truth") == "mini")
    (camp / "labels" / "rec1.csv").write_text(
        "stamp_ns,point,label\n"
        + "".join(f"{s},{p},mini\n" for s, p in zip(mini["stamp_ns"], mini["point"]))
    )
    pts.select(
        "stamp_ns", "point", pl.col("truth").alias("label"), pl.col("truth").alias("object")
    ).write_parquet(camp / "truth" / "rec1.parquet")
    (root / "params.yaml").write_text(
        yaml.safe_dump({"data": {"campaign": "raw/c"}, "characterise": {"min_returns": 5}})
    )
    return pts


def test_label_stages_and_characterise_end_to_end(tmp_path, monkeypatch):
    pts = build_campaign(tmp_path)
    monkeypatch.chdir(tmp_path)
    label_gps.main([])
    label_region.main([])
    merge_labels.main([])
    out = pl.read_parquet("processed/labeled/points/rec1.parquet")
    assert out.height == pts.height
    truth = pts.sort("stamp_ns", "point")["truth"].to_list()
    names = ["ground", "m300", "airplane", "mini", "infrastructure"]
    assert [names[v] for v in out["label"]] == truth
    assert set(out["label_source"]) == {"default", "auto_gps", "region", "manual"}
    assert out.columns[-2:] == ["label", "label_source"] and "elevation_deg" in out.columns
    q = json.loads(open("reports/labels/quality.json").read())
    assert q["auto_gps"]["m300"]["precision"] == 1.0 and q["auto_gps"]["m300"]["recall"] == 1.0
    assert q["final"]["accuracy"] == 1.0
    ds = json.loads(open("reports/labels/dataset.json").read())
    assert ds["total"]["classes"]["mini"]["returns"] == 10
    assert "| Airplane | 2 | 100 |" in open("reports/labels/dataset.md").read()

    characterise.main([])
    cov = json.loads(open("reports/characterisation/coverage.json").read())
    assert set(cov["classes"]) == {"m300", "airplane", "mini"}
    assert 30 < cov["classes"]["m300"]["max_range_m"] < 70
    for f in ["detection_areas.png", "power_rose_m300.png", "recording_rec1.png", "README.md"]:
        assert (tmp_path / "reports/characterisation" / f).stat().st_size > 1000
    assert "recording_rec1.png" in open("reports/characterisation/README.md").read()


def test_label_gps_target_without_logs_fails_naming_it(tmp_path, monkeypatch, capsys):
    build_campaign(tmp_path, with_target_logs=False)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        label_gps.main([])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("label_gps: ") and "Traceback" not in err
    assert re.search(r"\['m300'\].*raw/c/flightlogs/m300/", err), err
