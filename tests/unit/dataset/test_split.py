"""Leak-free split: whole blocks, stratified validation shares, guard gap, determinism."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from pipeline.core.base.params import SplitParams
from pipeline.core.base.schema import CLASS_NAMES
from pipeline.core.dataset.split import split_windows, window_table


def make_points(seed: int = 0, n_rec: int = 3, seconds: float = 120.0) -> pl.DataFrame:
    """Points whose classes come in scenes (runs of seconds), like real flights."""
    rng = np.random.default_rng(seed)
    parts = []
    for r in range(n_rec):
        n_frames = int(seconds * 10)
        stamps = 5 * 10**17 + r * 10**13 + np.arange(n_frames) * 100_000_000
        counts = rng.poisson(np.repeat(rng.choice([0, 5, 30], n_frames // 50 + 1), 50)[:n_frames])
        scene = np.repeat(rng.integers(0, 5, n_frames // 80 + 1), 80)[:n_frames]
        f = np.repeat(np.arange(n_frames), counts)
        label = np.where(rng.random(f.size) < 0.4, scene[f], 0).astype(np.int8)
        parts.append(
            pl.DataFrame(
                {
                    "recording": [f"flight_{r}"] * f.size,
                    "stamp_ns": stamps[f],
                    "point": (
                        np.arange(f.size) - np.repeat(np.cumsum(counts) - counts, counts)
                    ).astype(np.int32),
                    "label": label,
                }
            )
        )
    return pl.concat(parts)


PARAMS = SplitParams(block_s=2.0, val_fraction=0.25, seed=3, search_candidates=1024)


@pytest.fixture(scope="module")
def result():
    pts = make_points()
    return pts, *split_windows(window_table(pts, 200.0), PARAMS, 200.0)


def test_window_table_counts(result):
    pts, out, _ = result
    assert int(out["n_returns"].sum()) == pts.height
    assert (
        out.select([f"n_{c}" for c in CLASS_NAMES]).sum_horizontal().to_list()
        == out["n_returns"].to_list()
    )
    first = pts.group_by("recording").agg(pl.col("stamp_ns").min().alias("t0"))
    chk = out.join(first, on="recording")
    assert ((chk["start_ns"] - chk["t0"]) == chk["window"] * 200_000_000).all()
    # row_start points at the window's first row in point_index order
    rows = (
        pts.with_row_index("row")
        .with_columns(
            (
                (pl.col("stamp_ns") - pl.col("stamp_ns").min().over("recording")) // 200_000_000
            ).alias("window")
        )
        .group_by(["recording", "window"])
        .agg(pl.col("row").min())
    )
    j = out.join(rows, on=["recording", "window"])
    assert (j["row"].cast(pl.Int64) == j["row_start"]).all()


def test_blocks_are_whole_and_every_class_is_stratified(result):
    _, out, report = result
    per_block = (
        out.filter(pl.col("split") != "guard")
        .group_by(["recording", "block"])
        .agg(pl.col("split").n_unique())
    )
    assert (per_block["split"] == 1).all()  # a block never mixes train and val
    for c in CLASS_NAMES:
        share = report["val_share_per_class"][c]
        assert PARAMS.class_val_min <= share <= PARAMS.class_val_max, (c, share)
        assert report["train"]["returns_per_class"][c] > 0
        assert report["val"]["returns_per_class"][c] > 0
    assert abs(report["val_share_returns"] - 0.25) < 0.05
    assert report["search"]["stratified"]


def test_guard_gap_between_train_and_val(result):
    _, out, report = result
    g = PARAMS.guard_windows
    for (rec,), part in out.partition_by("recording", as_dict=True).items():
        tr = part.filter(pl.col("split") == "train")["window"].to_numpy()
        va = part.filter(pl.col("split") == "val")["window"].to_numpy()
        gap = np.abs(tr[:, None] - va[None, :]).min()
        assert gap > g, rec  # at least g windows between any train and any val window
    guard = out.filter(pl.col("split") == "guard")
    assert guard.height == report["guard"]["windows"] > 0
    assert int(guard["n_returns"].sum()) == report["guard"]["returns"]
    total = sum(report[s]["returns"] for s in ("train", "val", "guard"))
    assert total == int(out["n_returns"].sum())  # nothing dropped uncounted


def test_deterministic_from_seed(result):
    pts, out, _ = result
    again, _ = split_windows(window_table(pts, 200.0), PARAMS, 200.0)
    assert again.equals(out)
    other, _ = split_windows(window_table(pts, 200.0), PARAMS.model_copy(update={"seed": 4}), 200.0)
    assert not other["split"].equals(out["split"])


def test_unreachable_stratification_is_loud_or_reported():
    pts = make_points(n_rec=1, seconds=20.0)
    wins = window_table(pts, 200.0)
    p = SplitParams(block_s=10.0, min_block_s=10.0, search_candidates=64)  # 2 blocks only
    with pytest.raises(ValueError, match="validation share"):
        split_windows(wins, p, 200.0)
    out, report = split_windows(wins, p.model_copy(update={"require_stratified": False}), 200.0)
    assert not report["search"]["stratified"]
    assert set(out["split"].unique()) >= {"train", "val"}


def test_block_must_be_whole_windows():
    wins = window_table(make_points(n_rec=1, seconds=5.0), 200.0)
    with pytest.raises(ValueError, match="whole number"):
        split_windows(wins, SplitParams(block_s=1.1), 200.0)


def test_short_campaign_falls_back_to_shorter_blocks(result):
    pts = make_points(n_rec=2, seconds=30.0)
    out, report = split_windows(
        window_table(pts, 200.0), SplitParams(block_s=10.0, search_candidates=512), 200.0
    )
    assert report["search"]["stratified"]
    for recording, r in report["recordings"].items():
        assert 1.0 <= r["block_s"] < 10.0
        assert r["tried_block_s"][0] == 10.0
        part = out.filter(pl.col("recording") == recording)
        assert part["block"].max() == part["window"].max() // r["windows_per_block"]
    # a recording that can be stratified with the configured block length keeps it
    long_report = result[2]
    kept = [r for r in long_report["recordings"].values() if r["tried_block_s"] == [PARAMS.block_s]]
    assert kept and all(r["block_s"] == PARAMS.block_s and r["stratified"] for r in kept)


def test_adding_or_removing_a_recording_moves_no_other_window(result):
    """The split is stable as a campaign grows: each recording's assignment is seeded by a
    hash of split.seed and its name and depends only on its own windows."""
    pts, out, _ = result
    more = pl.concat([pts, make_points(seed=7, n_rec=1).with_columns(recording=pl.lit("new"))])
    grown, report = split_windows(window_table(more, 200.0), PARAMS, 200.0)
    assert "new" in report["recordings"]
    old = grown.filter(pl.col("recording") != "new")
    assert old.select("recording", "window", "split").equals(
        out.select("recording", "window", "split")
    )
    fewer = pts.filter(pl.col("recording") != "flight_0")
    shrunk, _ = split_windows(window_table(fewer, 200.0), PARAMS, 200.0)
    assert shrunk.select("recording", "window", "split").equals(
        out.filter(pl.col("recording") != "flight_0").select("recording", "window", "split")
    )
