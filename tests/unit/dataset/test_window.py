"""Algorithm 1 packing, per-window RNG, val_all coverage, scaling, shard determinism."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from builders import REPO
from builders.windows import labeled_points

from pipeline.core.base.files import write_manifest
from pipeline.core.base.params import OversampleParams, SplitParams
from pipeline.core.dataset.oversample import oversample
from pipeline.core.dataset.packing import (
    first_occurrence,
    pack_all,
    pack_many,
    pack_window,
    shuffle_order,
    window_index,
    window_rng,
)
from pipeline.core.dataset.points import read_labeled_points
from pipeline.core.dataset.shards import ShardedInputs, SplitShards, shard_bounds, write_split
from pipeline.core.dataset.split import split_windows, window_table
from pipeline.core.dataset.window import build_windows

P = 256


def moving_mask(n: int, m: int, seed: int = 0) -> np.ndarray:
    mask = np.zeros(n, dtype=bool)
    mask[np.random.default_rng(seed).choice(n, m, replace=False)] = True
    return mask


# --------------------------------------------------------------------------- Algorithm 1


@pytest.mark.parametrize("n,m", [(300, 40), (1000, 0), (400, 400), (600, 300)])
def test_large_window_keeps_distinct_returns_moving_first(n, m):
    mask = moving_mask(n, m)
    idx = pack_window(mask, P, window_rng(0, "rec", 3))
    assert idx.shape == (P,) and np.unique(idx).size == P
    k = min(m, P)
    assert mask[idx[:k]].all() and not mask[idx[k:]].any()
    if m <= P:  # every moving return is kept
        assert set(np.flatnonzero(mask)) <= set(idx.tolist())


@pytest.mark.parametrize("n,m", [(1, 0), (1, 1), (3, 1), (100, 7), (255, 200), (256, 10), (17, 0)])
def test_small_window_cycles_with_floor_or_ceil_multiplicity(n, m):
    mask = moving_mask(n, m)
    idx = pack_window(mask, P, window_rng(1, "rec", 0))
    counts = np.bincount(idx, minlength=n)
    assert set(counts.tolist()) <= {P // n, -(-P // n)} and counts.min() >= 1
    # take(P, cycle(order)): the first n entries are the order, then it repeats
    assert np.array_equal(idx, idx[np.arange(P) % n])
    assert mask[idx[:m]].all() and not mask[idx[m:n]].any()


def test_shuffle_is_uniformish_and_moving_first():
    mask = moving_mask(10, 3)
    firsts = [shuffle_order(mask, window_rng(0, "r", w))[0] for w in range(300)]
    assert set(firsts) == set(np.flatnonzero(mask))  # each moving return can come first


def test_exact_determinism_per_seed_window_copy():
    mask = moving_mask(500, 60)
    a = pack_window(mask, P, window_rng(7, "rec_a", 12, 0))
    assert np.array_equal(a, pack_window(mask, P, window_rng(7, "rec_a", 12, 0)))
    for other in (
        window_rng(8, "rec_a", 12, 0),
        window_rng(7, "rec_b", 12, 0),
        window_rng(7, "rec_a", 13, 0),
        window_rng(7, "rec_a", 12, 1),
    ):
        assert not np.array_equal(a, pack_window(mask, P, other))
    # pinned: the RNG is default_rng([seed, crc32(recording), window, copy])
    import zlib

    ref = np.random.default_rng([7, zlib.crc32(b"rec_a"), 12, 0])
    assert np.array_equal(a, pack_window(mask, P, ref))


@pytest.mark.parametrize("n,m", [(100, 10), (256, 3), (257, 0), (700, 50), (900, 300), (1000, 256)])
def test_pack_all_covers_every_return_once(n, m):
    mask = moving_mask(n, m)
    chunks = pack_all(mask, P, window_rng(0, "r", 5))
    assert np.array_equal(chunks[0], pack_window(mask, P, window_rng(0, "r", 5)))
    valid = first_occurrence(chunks)
    assert np.array_equal(np.sort(chunks[valid]), np.arange(n))
    if n > P and m < P:  # every chunk carries all moving returns first (like training)
        s = P - m
        assert chunks.shape[0] == -(-(n - m) // s)
        for c in chunks:
            assert set(c[:m].tolist()) == set(np.flatnonzero(mask).tolist())
            assert np.unique(c).size == P
    else:
        assert chunks.shape[0] == max(1, -(-n // P))


def test_pack_many_equals_per_window_packing():
    rng = np.random.default_rng(0)
    n = np.array([5, 300, 1, 256, 800, 40])
    starts = np.cumsum(n) - n
    moving = rng.random(n.sum()) < 0.2
    keys = np.concatenate([window_rng(3, "rec", w, 0).random(k) for w, k in enumerate(n)])
    win, rows, valid, chunk = pack_many(starts, n, moving, keys, P, chunked=True)
    for w, (s, k) in enumerate(zip(starts, n)):
        expected = pack_all(moving[s : s + k], P, window_rng(3, "rec", w, 0)) + s
        assert np.array_equal(rows[win == w], expected)
        assert np.array_equal(valid[win == w], first_occurrence(expected))
    _, rows0, _, _ = pack_many(starts, n, moving, keys, P, chunked=False)
    assert np.array_equal(rows0, rows[chunk == 0])


def test_window_index_per_recording():
    stamps = np.array([1_000, 199_999_999 + 1_000, 200_000_000 + 1_000, 1_000_000_001_000])
    assert window_index(stamps, 200.0).tolist() == [0, 0, 1, 5000]
    assert window_index(stamps, 200.0, origin_ns=0).tolist() == [0, 1, 1, 5000]


# --------------------------------------------------------------------------- the stage core


@pytest.fixture(scope="module")
def dataset():
    pts = labeled_points()
    sp = SplitParams(block_s=4.0, seed=0, search_candidates=512)
    wins, _ = split_windows(window_table(pts, 200.0), sp, 200.0)
    op = OversampleParams(airplane_fraction=0.03, seed=0, jitter_m=0.1, power_jitter_db=0.5)
    samples, _ = oversample(wins, op)
    arrays, scaling, report = build_windows(pts, wins, samples, 200.0, P, 0, 99.0)
    return pts, wins, samples, arrays, scaling, report


def test_stage_shapes_metadata_and_no_leak(dataset):
    pts, wins, samples, arrays, _, report = dataset
    tr, va, va_all = arrays["train"], arrays["val"], arrays["val_all"]
    assert tr["features"].shape == (samples.height, P, 5) and tr["features"].dtype == np.float32
    assert tr["labels"].dtype == np.int8 and tr["point_index"].dtype == np.int64
    assert np.array_equal(pts["label"].to_numpy()[tr["point_index"]], tr["labels"])
    n_val = wins.filter(pl.col("split") == "val")
    assert va["labels"].shape[0] == n_val.height
    assert not np.isin(va_all["point_index"], tr["point_index"]).any()
    assert report["leaked_val_point_index_in_train"] == 0
    # val_all: every validation return scored exactly once
    scored = va_all["point_index"][va_all["valid"]]
    assert scored.size == np.unique(scored).size == int(n_val["n_returns"].sum())
    assert report["samples"]["train"] == samples.height


def test_scaling_has_no_shift_and_is_fitted_on_train(dataset):
    pts, wins, _, arrays, scaling, _ = dataset
    scale = np.array(scaling["scale"], dtype=np.float32)
    va = arrays["val"]
    raw = np.column_stack([pts[c].to_numpy() for c in ("x", "y", "z", "power", "doppler")])
    np.testing.assert_allclose(va["features"], raw[va["point_index"]] / scale, rtol=1e-6)
    assert (va["features"][..., 4][raw[va["point_index"], 4] == 0] == 0).all()  # zero stays zero
    train_rows = np.concatenate(
        [
            np.arange(s, s + n)
            for s, n in wins.filter(pl.col("split") == "train")
            .select("row_start", "n_returns")
            .iter_rows()
        ]
    )
    expected = np.percentile(np.abs(raw[train_rows].astype(np.float64)), 99.0, axis=0)
    np.testing.assert_allclose(scale, expected, rtol=1e-6)


def test_copies_are_repacked_and_jittered(dataset):
    pts, _, _, arrays, scaling, _ = dataset
    tr = arrays["train"]
    copies = tr["copy"] > 0
    assert copies.any()
    scale = np.array(scaling["scale"], dtype=np.float32)
    raw = np.column_stack([pts[c].to_numpy() for c in ("x", "y", "z", "power", "doppler")])
    diff = tr["features"] * scale - raw[tr["point_index"]]
    assert np.abs(diff[~copies]).max() < 1e-3  # originals untouched
    assert np.abs(diff[copies][..., :4]).max() > 0.01  # copies jittered (x, y, z, power)
    assert np.abs(diff[copies][..., 4]).max() < 1e-3  # Doppler kept: moving stays moving


def _tree(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*")}


def test_shards_are_deterministic_and_read_back_exactly(tmp_path, dataset):
    arrays = dataset[3]["val_all"]
    ia = write_split(tmp_path / "a", arrays, 3)
    write_split(tmp_path / "b", arrays, 3)
    assert _tree(tmp_path / "a") == _tree(tmp_path / "b")  # byte-identical reruns
    # one recording per shard, at most 3 samples each, in the split's sample order
    rec = arrays["recording"]
    assert [s["samples"] for s in ia["shards"]] == [
        hi - lo for lo, hi in shard_bounds(rec, 3)
    ] and max(s["samples"] for s in ia["shards"]) <= 3
    assert all(len(set(rec[lo:hi])) == 1 for lo, hi in shard_bounds(rec, 3))
    s = SplitShards(tmp_path / "a")
    assert s.n == rec.size and len(s.names) > len(set(rec))
    for k, a in arrays.items():
        assert np.array_equal(s.column(k), a), k
    assert s.column("recording").dtype.kind == "U"
    # batches gathered across shards equal the in-memory rows, in the order asked
    x = ShardedInputs(s)
    idx = np.random.default_rng(0).permutation(s.n)[:7]
    assert np.array_equal(x.take(idx), arrays["features"][idx])
    assert np.array_equal(x[2:9], arrays["features"][2:9])
    assert np.array_equal(np.asarray(x), arrays["features"])
    mask = arrays["valid"]
    assert np.array_equal(x[mask], arrays["features"][mask])
    with pytest.raises(IndexError, match="outside"):
        x.take([s.n])
    # a map-style torch Dataset: torch's own DataLoader batches it
    from torch.utils.data import DataLoader

    batch = next(iter(DataLoader(x, batch_size=4, shuffle=False)))
    assert np.array_equal(batch.numpy(), arrays["features"][:4])


def test_a_damaged_shard_is_named(tmp_path, dataset):
    arrays = dataset[3]["val_all"]
    index = write_split(tmp_path / "a", arrays, 4)
    victim = tmp_path / "a" / f"{index['shards'][1]['name']}.features.npy"
    np.save(victim, np.zeros((1, 2, 5), np.float32))
    with pytest.raises(ValueError, match=rf"{victim.name}: float32 \(1, 2, 5\), index.json says"):
        SplitShards(tmp_path / "a").column("features")
    victim.unlink()
    with pytest.raises(FileNotFoundError, match=f"{victim.name}: missing"):
        ShardedInputs(SplitShards(tmp_path / "a")).take(np.arange(arrays["labels"].shape[0]))
    with pytest.raises(ValueError, match="need the window stage's extra inputs"):
        ShardedInputs(SplitShards(tmp_path / "a"), ("x", "height"))


def test_rebuild_is_identical(dataset):
    pts, wins, samples, arrays, _, _ = dataset
    again, _, _ = build_windows(pts, wins, samples, 200.0, P, 0, 99.0)
    for split in arrays:
        for k in arrays[split]:
            assert np.array_equal(arrays[split][k], again[split][k]), (split, k)
    other, _, _ = build_windows(pts, wins, samples, 200.0, P, 1, 99.0)
    assert not np.array_equal(other["train"]["point_index"], arrays["train"]["point_index"])


def test_read_labeled_points_checks_order_and_labels(tmp_path):
    pts = labeled_points(n_rec=2, seconds=2.0)
    d = tmp_path / "points"
    d.mkdir()
    for rec, part in pts.partition_by("recording", as_dict=True).items():
        part.write_parquet(d / f"{rec[0]}.parquet")
    write_manifest(d, "merge_labels")
    back = read_labeled_points(d, ["label", "x"])
    assert back["stamp_ns"].to_list() == pts["stamp_ns"].to_list()
    bad = pts.filter(pl.col("recording") == "rec_0").reverse()
    bad.write_parquet(d / "rec_0.parquet")
    write_manifest(d, "merge_labels")
    with pytest.raises(ValueError, match="not sorted"):
        read_labeled_points(d, ["label"])
    pts.filter(pl.col("recording") == "rec_0").with_columns(
        pl.lit(9, pl.Int8).alias("label")
    ).write_parquet(d / "rec_0.parquet")
    write_manifest(d, "merge_labels")
    with pytest.raises(ValueError, match="class id"):
        read_labeled_points(d, ["label"])


def test_extras_by_recording_equal_the_whole_campaign_join(tiny_run, tmp_path):
    """The window stage derives the pose inputs one recording at a time (bounded memory):
    bit for bit what the join of the whole campaign gives; a missing sync file is named."""
    import shutil

    from pipeline.core.base import paths
    from pipeline.core.base.schema import FEATURES, KEY
    from pipeline.core.dataset.extra_inputs import extra_raw, extras_by_recording, join_pose
    from pipeline.core.dataset.features import POSE_COLUMNS
    from pipeline.core.dataset.points import read_point_table

    points = read_labeled_points(tiny_run.root / paths.LABELED_POINTS, ["point", *FEATURES])
    assert points["recording"].n_unique() >= 2
    sync = tiny_run.root / paths.SYNC_POINTS
    whole, whole_report = extra_raw(
        join_pose(points, read_point_table(sync, [*KEY, *POSE_COLUMNS], "sync"), "test"),
        200.0,
    )
    per, per_report = extras_by_recording(points, sync, 200.0)
    np.testing.assert_array_equal(per, whole)
    assert per_report == whole_report and per_report["returns"] == points.height
    copy = tmp_path / "sync"
    shutil.copytree(sync, copy)
    rec = points["recording"][-1]
    (copy / f"{rec}.parquet").unlink()
    write_manifest(copy, "sync")
    with pytest.raises(FileNotFoundError, match=f"{rec}.parquet.*rerun the sync stage"):
        extras_by_recording(points, copy, 200.0)


def test_stage_extra_inputs_files_are_what_the_window_stage_derived_and_stale_ones_refused(
    tiny_run, tmp_path
):
    """Stage extra_inputs writes each recording's derived inputs; read back for the window
    stage they are bit for bit extras_by_recording's (what window derived itself before), with
    the same counts. A file derived from other labels (a key off, a row missing), a missing
    file and an incomplete folder are refused, naming the file and the stage to rerun."""
    import shutil

    from pipeline.core.base import paths
    from pipeline.core.base.schema import FEATURES
    from pipeline.core.dataset.extra_inputs import extras_by_recording, read_extras

    root = tiny_run.root
    points = read_labeled_points(root / paths.LABELED_POINTS, ["point", *FEATURES])
    folder, stats = root / paths.EXTRA_INPUTS, root / paths.EXTRA_INPUTS_STATS
    got, got_report = read_extras(folder, stats, points)
    want, want_report = extras_by_recording(points, root / paths.SYNC_POINTS, 200.0)
    np.testing.assert_array_equal(got, want)
    assert got.dtype == np.float32 and got_report == want_report
    report = json.loads((root / paths.EXTRA_INPUTS_REPORT).read_text())
    assert report["returns"] == points.height
    assert sorted(report["recordings"]) == sorted(points["recording"].unique().to_list())

    rec = points["recording"][-1]
    name = f"{rec}.parquet"

    def broken(edit) -> Path:
        copy = tmp_path / f"extra{len(list(tmp_path.iterdir()))}"
        shutil.copytree(folder, copy)
        tab = pl.read_parquet(copy / name)
        edit(tab).write_parquet(copy / name)
        write_manifest(copy, "extra_inputs")
        return copy

    first_point_off = pl.col("point") + (pl.col("point") == 0)
    off = broken(lambda t: t.with_columns(first_point_off.alias("point")))
    with pytest.raises(ValueError, match=f"{name}.*not the .* labelled returns.*dvc.yaml:label`"):
        read_extras(off, stats, points)
    short = broken(lambda t: t.head(t.height - 1))
    with pytest.raises(ValueError, match=f"{name}.*derived from other labels"):
        read_extras(short, stats, points)
    gone = tmp_path / "gone"
    shutil.copytree(folder, gone)
    (gone / name).unlink()
    write_manifest(gone, "extra_inputs")
    with pytest.raises(FileNotFoundError, match=f"{name}: missing; rerun `dvc repro recordings"):
        read_extras(gone, stats, points)
    (gone / "_manifest.json").unlink()
    with pytest.raises(ValueError, match="extra_inputs_report"):
        read_extras(gone, stats, points)


def test_the_stages_read_back_as_the_whole_campaign_packed_at_once(tiny_windows):
    """split and pack per recording, then window: read through processed/windows' index
    (scale, point offsets, training order applied as read) they are build_windows' samples of
    the whole campaign in memory, array for array."""
    from pipeline.core.base import paths
    from pipeline.core.base.params import load_params
    from pipeline.core.base.schema import FEATURES
    from pipeline.core.dataset.samples import load_window_meta

    root = tiny_windows
    params = load_params(REPO / "params.yaml")
    pts = read_labeled_points(root / paths.LABELED_POINTS, ["label", *FEATURES])
    wins, _ = split_windows(window_table(pts, 200.0), params.split, 200.0)
    samples, _ = oversample(wins, params.oversample)
    w = params.window
    want, scaling, report = build_windows(
        pts, wins, samples, w.length_ms, w.points, w.seed, w.scale_percentile
    )
    meta = load_window_meta(root / paths.WINDOWS_META)
    assert list(meta.scale) == scaling["scale"]
    assert (samples["copy"] > 0).any(), "the tiny campaign has copies to interleave"
    for name in ("train", "val", "val_all"):
        got = SplitShards(root / paths.WINDOWS_DIR / name)
        for key, arr in want[name].items():
            col = got.column(key)
            assert col.dtype.kind == arr.dtype.kind, (name, key)
            assert np.array_equal(col, arr), (name, key)
    stage_report = json.loads((root / paths.WINDOW_REPORT).read_text())
    assert {k: v for k, v in stage_report.items() if k not in ("shards", "extra_features")} == {
        k: v for k, v in report.items()
    }


def test_a_composed_split_reads_scaled_offset_and_in_order(tmp_path, dataset):
    """compose_split over two recordings' raw shards: read back, the inputs are divided by
    the scale, point_index gains each recording's offset and the samples come in `order`,
    through column, rows, take and the pieces of iter_shards alike."""
    from pipeline.core.dataset.shards import compose_split

    arrays = dataset[3]["val_all"]
    recs = np.unique(arrays["recording"])[:2]
    parts, raw = [], []
    for r in recs:
        sel = arrays["recording"] == r
        part = {k: v[sel] for k, v in arrays.items()}
        write_split(tmp_path / "packed" / str(r), part, 3)
        parts.append(tmp_path / "packed" / str(r))
        raw.append(part)
    whole = {k: np.concatenate([p[k] for p in raw]) for k in raw[0]}
    n = whole["labels"].shape[0]
    scale = np.asarray([2.0, 4.0, 0.5, 8.0, 16.0], np.float32)
    offsets = {str(recs[0]): 0, str(recs[1]): 1000}
    order = np.random.default_rng(1).permutation(n)
    compose_split(tmp_path / "split", parts, offsets, {"features": scale.tolist()}, order)
    s = SplitShards(tmp_path / "split")
    want_pi = whole["point_index"] + np.where(whole["recording"] == recs[1], 1000, 0)[:, None]
    assert np.array_equal(s.column("point_index"), want_pi[order])
    assert np.array_equal(s.column("labels"), whole["labels"][order])
    feats = whole["features"][order] / scale
    x = ShardedInputs(s)
    assert np.array_equal(s.column("features"), feats)
    idx = np.asarray([5, 0, n - 1, 3])
    assert np.array_equal(s.rows("point_index", idx), want_pi[order][idx])
    assert np.array_equal(x.take(idx), feats[idx])
    assert np.array_equal(np.asarray(x), feats)  # iter_shards: pieces in the split's order
    assert [lo for lo, _, _ in x.iter_shards()] == [lo for lo, _ in s.pieces()]
    with pytest.raises(ValueError, match="not a permutation"):
        compose_split(tmp_path / "bad", parts, offsets, {}, order[:-1])
    with pytest.raises(ValueError, match="unknown recording"):
        compose_split(tmp_path / "bad", parts, {str(recs[0]): 0}, {})


def test_window_refuses_a_recording_packed_from_another_split(tiny_windows, tmp_path, capsys):
    import shutil

    from pipeline.core.base import paths
    from pipeline.stages import window

    root = tmp_path / "out"
    shutil.copytree(tiny_windows, root)
    stats = sorted((root / paths.WINDOW_STATS).glob("*.json"))[0]
    d = json.loads(stats.read_text())
    d["split_sha256"] = "0" * 64
    stats.write_text(json.dumps(d))
    with pytest.raises(SystemExit) as exc:
        window.main(["--out-root", str(root), "--params", str(REPO / "params.yaml")])
    assert exc.value.code == 2
    assert "packed from another split" in capsys.readouterr().err
