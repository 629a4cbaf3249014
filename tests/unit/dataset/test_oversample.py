"""Airplane oversampling: training only, fewest copies reaching the target, loud when impossible."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from pipeline.core.base.params import OversampleParams
from pipeline.core.base.schema import CLASS_NAMES
from pipeline.core.dataset.oversample import oversample


def make_windows(seed: int = 0, n: int = 400) -> pl.DataFrame:
    rng = np.random.default_rng(seed)
    counts = {f"n_{c}": rng.poisson(20, n).astype(np.int32) for c in CLASS_NAMES}
    counts["n_airplane"] = np.where(rng.random(n) < 0.05, rng.integers(1, 6, n), 0).astype(np.int32)
    df = pl.DataFrame(
        {
            "recording": ["r"] * n,
            "window": np.arange(n, dtype=np.int64),
            "split": rng.choice(["train", "val", "guard"], n, p=[0.7, 0.25, 0.05]),
            **counts,
        }
    )
    return df.with_columns(
        pl.sum_horizontal([f"n_{c}" for c in CLASS_NAMES]).cast(pl.Int32).alias("n_returns")
    )


P = OversampleParams(airplane_fraction=0.02, seed=0, jitter_m=0.05, power_jitter_db=0.3)


def fraction(df: pl.DataFrame) -> float:
    return df["n_airplane"].sum() / df["n_returns"].sum()


def test_reaches_target_with_fewest_copies_and_reports():
    wins = make_windows()
    samples, report = oversample(wins, P)
    assert fraction(samples) >= 0.02
    assert report["airplane_fraction_after"] == pytest.approx(fraction(samples))
    assert report["airplane_fraction_before"] < 0.02
    copies = samples.filter(pl.col("copy") > 0)
    assert copies.height == report["copies_added"] > 0
    assert (copies["n_airplane"] > 0.02 * copies["n_returns"]).all()  # only raising copies
    # stops at the first copy that crosses the target: overshoot below one copy's increment
    a_max = int(copies["n_airplane"].max())
    assert fraction(samples) < 0.02 + a_max / samples["n_returns"].sum()
    k = report["copies_per_airplane_window"]
    assert k["max"] - k["min"] <= 1  # round-robin: spread evenly


def test_validation_is_never_touched():
    wins = make_windows()
    samples, report = oversample(wins, P)
    keys = set(samples.select("recording", "window").unique().iter_rows())
    train = set(wins.filter(pl.col("split") == "train").select("recording", "window").iter_rows())
    assert keys == train  # every training window once or more, nothing else
    assert samples.filter(pl.col("copy") == 0).height == len(train)
    assert report["val_windows_untouched"] == wins.filter(pl.col("split") == "val").height


def test_copies_numbered_and_augmented_only():
    samples, _ = oversample(make_windows(), P)
    per = samples.group_by("recording", "window").agg(pl.col("copy").sort())
    for copies in per["copy"]:
        assert copies.to_list() == list(range(len(copies)))
    assert (samples.filter(pl.col("copy") == 0)["jitter_m"] == 0).all()
    np.testing.assert_allclose(
        samples.filter(pl.col("copy") > 0)["jitter_m"].to_numpy(), 0.05, rtol=1e-6
    )


def test_deterministic_and_seeded():
    a, _ = oversample(make_windows(), P)
    b, _ = oversample(make_windows(), P)
    assert a.equals(b)


def test_no_copies_when_already_above_target():
    samples, report = oversample(make_windows(), P.model_copy(update={"airplane_fraction": 0.0}))
    assert report["copies_added"] == 0 and (samples["copy"] == 0).all()


def test_impossible_target_is_loud():
    wins = make_windows()
    with pytest.raises(ValueError, match="cannot reach"):
        oversample(wins, P.model_copy(update={"airplane_fraction": 0.5}))


def test_a_campaign_without_airplanes_is_not_oversampled_and_says_why():
    """a class the campaign does not have is absent, not a failure of `window`."""
    no_air = make_windows().with_columns(pl.lit(0, pl.Int32).alias("n_airplane"))
    samples, report = oversample(no_air, P)
    assert report["airplane_present"] is False and report["copies_added"] == 0
    assert "not present" in report["decision"] and "airplane_fraction" in report["decision"]
    assert samples.height == no_air.filter(pl.col("split") == "train").height
    assert (samples["copy"] == 0).all()
