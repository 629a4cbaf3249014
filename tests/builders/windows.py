"""processed/windows as the window stage writes it, and labeled points to cut windows from."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.files import write_manifest
from pipeline.core.base.schema import FEATURES
from pipeline.core.dataset.samples import WindowMeta, write_window_meta

# a fixed linear map of the 5 features: a toy point's class is the argmax of its image
TOY_MIX = np.random.default_rng(123).standard_normal((5, 5))


def toy_windows(n: int, p: int = 32, seed: int = 0):
    """Point-wise separable toy samples, n of p points with 5 features each: (features,
    labels (int8), point_index (each point its own return))."""
    rng = np.random.default_rng(seed)
    f = rng.standard_normal((n, p, 5)).astype(np.float32)
    y = (f @ TOY_MIX).argmax(-1).astype(np.int8)
    pi = np.arange(n * p, dtype=np.int64).reshape(n, p)
    return f, y, pi


def window_meta(points: int = 32, scale=(1.0,) * 5, length_ms: float = 200.0) -> WindowMeta:
    """The meta.json the window stage writes, for samples cut with these settings."""
    return WindowMeta(
        length_ms=length_ms,
        points=points,
        seed=0,
        features=tuple(FEATURES),
        scale=tuple(float(s) for s in scale),
        scale_percentile=99.0,
        fitted_on_returns=0,
    )


def write_windows_dir(
    root: Path, arrays: dict[str, dict], meta: WindowMeta, shard_samples: int = 2048
) -> Path:
    """processed/windows under `root`: one split (shards, core.dataset.shards) per entry of `arrays`
    plus meta.json."""
    from pipeline.core.dataset.shards import write_split

    d = root / paths.WINDOWS_DIR
    d.mkdir(parents=True, exist_ok=True)
    for name, arr in arrays.items():
        write_split(d / name, arr, shard_samples)
    write_window_meta(meta, root / paths.WINDOWS_META)
    write_manifest(d, "window")  # complete, as the window stage leaves it
    return d


def write_window_subset(root: Path, src_root: Path, n_train: int, n_val: int) -> Path:
    """processed/windows under `root`: the first n_train / n_val samples of `src_root`'s."""
    from pipeline.core.dataset.samples import load_window_meta
    from pipeline.core.dataset.shards import SplitShards

    arrays = {}
    for name, n in (("train", n_train), ("val", n_val)):
        s = SplitShards(src_root / paths.WINDOWS_DIR / name)
        arrays[name] = {k: s.column(k)[:n] for k in s.arrays}
    d = write_windows_dir(root, arrays, load_window_meta(src_root / paths.WINDOWS_META))
    # the derived inputs' names and scale (train.features beyond the paper's, the default)
    extra_meta = src_root / paths.WINDOWS_EXTRA_META
    if extra_meta.is_file():
        shutil.copyfile(extra_meta, root / paths.WINDOWS_EXTRA_META)
        write_manifest(d, "window")  # the manifest covers every file of the folder
    return d


def labeled_points(n_rec: int = 2, seconds: float = 60.0, seed: int = 0) -> pl.DataFrame:
    """Labeled points: 20 Hz frames, variable counts, every class, sorted by key."""
    rng = np.random.default_rng(seed)
    frames = []
    for r in range(n_rec):
        n_frames = int(seconds * 20)
        stamps = 10**18 + r * 10**12 + np.arange(n_frames) * 50_000_000
        lam = np.repeat(
            rng.choice([0, 3, 40, 150], n_frames // 10 + 1, p=[0.3, 0.3, 0.3, 0.1]), 10
        )[:n_frames]  # scenes of 0.5 s
        counts = rng.poisson(lam)
        f = np.repeat(np.arange(n_frames), counts)
        k = f.size
        label = rng.choice([0, 1, 3, 4], k, p=[0.6, 0.15, 0.1, 0.15]).astype(np.int8)
        label[(lam[f] == 3) & (rng.random(k) < 0.1)] = 2  # airplane: sparse frames only
        frames.append(
            pl.DataFrame(
                {
                    "recording": [f"rec_{r}"] * k,
                    "stamp_ns": stamps[f],
                    "point": (np.arange(k) - np.repeat(np.cumsum(counts) - counts, counts)).astype(
                        np.int32
                    ),
                    "x": rng.normal(30, 10, k).astype(np.float32),
                    "y": rng.normal(0, 10, k).astype(np.float32),
                    "z": rng.normal(0, 3, k).astype(np.float32),
                    "doppler": np.where(rng.random(k) < 0.3, rng.normal(0, 4, k), 0).astype(
                        np.float32
                    ),
                    "power": rng.normal(15, 5, k).astype(np.float32),
                    "label": label,
                }
            )
        )
    return pl.concat(frames)
