"""Window shards: one split's packed samples as memory-mapped .npy files, read a shard or a
batch at a time (bounded memory; nothing downstream loads a whole split's inputs).

On disk (docs/DATA_FORMATS.md): a split's folder holds ``index.json`` and, per shard, one
``<shard>.<array>.npy`` per array (``features`` (n, P, 5) float32, ``extra`` (n, P, 6) float32,
``labels`` (n, P) int8, ``point_index``, ``recording``, ...). A shard is one recording's samples,
at most ``window.shard_samples`` of them. The per-recording `window` stage writes each
recording's splits so (processed/packed/<recording>/<split>/: raw inputs, the recording's own
row numbers); the campaign-wide `window` stage writes ``processed/windows/<split>/index.json``,
which lists those shards where they lie (``dir``) with what the reader applies to them:

- ``scale``: the campaign's feature scale (fitted on its training returns), divided out of
  ``features`` and ``extra`` as they are read, so a new recording never rewrites another's
  shards (the scale moves with every recording added);
- ``point_offset`` per shard: added to ``point_index`` (the recording's first row in
  processed/labeled/points), so point_index reads as the campaign's row as before;
- ``order`` (train): the split's sample order over the shards (by recording, window, copy:
  the oversampled copies live in shards of their own).

- `write_split` / `SplitShards`: the writer and the reader (memory-mapped, validated).
- `ShardedInputs`: a split's model inputs (`train.features` channels, chosen per batch from
  ``features`` and ``extra``): a map-style torch Dataset (``len`` and ``[i]``; torch's
  DataLoader takes any such object) that also gathers whole batches (`take`) and walks shard
  by shard (`iter_shards`). Pages come from the files on demand; the OS can drop them again.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from pipeline.core.base.files import write_json
from pipeline.core.base.schema import FEATURES

INDEX = "index.json"
FORMAT = "window-shards/2"
ORDER = "order.npy"  # a split's sample order over its shards (index.json `order`)
SCALED = ("features", "extra")  # divided by index.json `scale` as read


def shard_bounds(recording: np.ndarray, shard_samples: int) -> list[tuple[int, int]]:
    """[lo, hi) sample ranges: each run of one recording cut into pieces of at most
    ``shard_samples``."""
    n = int(recording.shape[0])
    if n == 0:
        return []
    starts = np.flatnonzero(np.r_[True, recording[1:] != recording[:-1]])
    ends = np.r_[starts[1:], n]
    out = []
    for lo, hi in zip(starts.tolist(), ends.tolist()):
        out.extend((a, min(a + shard_samples, hi)) for a in range(lo, hi, shard_samples))
    return out


def write_split(folder: str | Path, arrays: dict[str, np.ndarray], shard_samples: int) -> dict:
    """Write one split's arrays (all with the same first axis, `recording` among them or not)
    as shards under ``folder`` with its index.json; returns the index."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if shard_samples < 1:
        raise ValueError(f"shard_samples must be >= 1, got {shard_samples}")
    n = {k: int(np.shape(a)[0]) for k, a in arrays.items()}
    if len(set(n.values())) != 1:
        raise ValueError(f"{folder}: arrays of different lengths {n}")
    total = next(iter(n.values()))
    recording = np.asarray(arrays.get("recording", np.full(total, "", dtype=str))).astype(str)
    shards = []
    for i, (lo, hi) in enumerate(shard_bounds(recording, shard_samples)):
        rec = str(recording[lo])
        # the name says which recording it holds; the running number keeps names unique
        stem = f"{i:05d}-{rec}" if rec else f"{i:05d}"
        for key in sorted(arrays):
            np.save(folder / f"{stem}.{key}.npy", np.ascontiguousarray(arrays[key][lo:hi]))
        shards.append({"name": stem, "recording": rec, "samples": hi - lo})
    index = {
        "format": FORMAT,
        "samples": total,
        "arrays": {
            k: {"dtype": np.asarray(a).dtype.str, "shape": list(np.shape(a)[1:])}
            for k, a in sorted(arrays.items())
        },
        "shards": shards,
    }
    write_json(index, folder / INDEX)
    return index


def read_index(folder: str | Path) -> dict:
    """A split folder's index.json (the per-recording `window` stage's, or the campaign's)."""
    index = Path(folder) / INDEX
    if not index.is_file():
        raise FileNotFoundError(f"{index}: missing (run the `window` stage first)")
    try:
        d = json.loads(index.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{index}: not a window shard index ({exc}; rerun `window`)") from None
    if d.get("format") != FORMAT:
        raise ValueError(
            f"{index}: format {d.get('format')!r}, expected {FORMAT!r} (rerun `window`)"
        )
    return d


def _spec_key(arrays: dict) -> dict:
    """An index's arrays with string lengths left out (each recording's names differ)."""
    return {
        k: (v["dtype"] if np.dtype(v["dtype"]).kind != "U" else "U", v["shape"])
        for k, v in arrays.items()
    }


def compose_split(
    folder: str | Path,
    parts: list[str | Path],
    point_offsets: dict[str, int],
    scale: dict[str, list[float]],
    order: np.ndarray | None = None,
) -> dict:
    """Write ``folder``/index.json: the shards of the split folders ``parts`` (in sample
    order), each shard's point_index offset by ``point_offsets`` of its recording, the inputs
    read through ``scale`` ({array: per-channel scale}) and, when given, in ``order``
    (sample of the split -> sample of the shards in file order). Every part's arrays must
    agree. Returns the index."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    shards, arrays, total, first = [], None, 0, None
    for part in parts:
        d = read_index(part)
        first = first if first is not None else d["arrays"]
        if not d["samples"]:
            continue
        if arrays is None:
            arrays = dict(d["arrays"])
        elif _spec_key(d["arrays"]) != _spec_key(arrays):
            raise ValueError(
                f"{Path(part) / INDEX}: arrays {d['arrays']} differ from the split's {arrays}"
            )
        for k, v in d["arrays"].items():  # strings: the longest
            if np.dtype(v["dtype"]).itemsize > np.dtype(arrays[k]["dtype"]).itemsize:
                arrays[k] = v
        rel = os.path.relpath(Path(part), folder)
        for sh in d["shards"]:
            if sh["recording"] not in point_offsets:
                raise ValueError(
                    f"{Path(part) / INDEX}: shard of unknown recording {sh['recording']!r}"
                )
            shards.append({**sh, "dir": rel, "point_offset": int(point_offsets[sh["recording"]])})
        total += int(d["samples"])
    arrays = arrays if arrays is not None else (first or {})
    for key, per_channel in scale.items():
        want = arrays.get(key, {}).get("shape", [])
        if key in arrays and len(per_channel) != want[-1]:
            raise ValueError(f"{folder}: {len(per_channel)} scales for `{key}` of shape {want}")
    index = {
        "format": FORMAT,
        "samples": total,
        "arrays": arrays,
        "scale": {k: [float(v) for v in s] for k, s in sorted(scale.items())},
        "shards": shards,
    }
    if order is not None:
        order = np.asarray(order, dtype=np.int64)
        if order.shape != (total,) or not np.array_equal(np.sort(order), np.arange(total)):
            raise ValueError(f"{folder}: `order` is not a permutation of its {total} samples")
        np.save(folder / ORDER, order)
        index["order"] = ORDER
    write_json(index, folder / INDEX)
    return index


class SplitShards:
    """One split's shards, memory-mapped on first use; every array checked against index.json.

    What index.json says is applied as arrays are read: ``scale`` divided out of the inputs,
    each shard's ``point_offset`` added to point_index, ``order`` for the sample order."""

    def __init__(self, folder: str | Path):
        self.folder = folder = Path(folder)
        index = folder / INDEX
        d = read_index(folder)
        try:
            self.arrays = {
                k: (np.dtype(v["dtype"]), tuple(int(s) for s in v["shape"]))
                for k, v in d["arrays"].items()
            }
            self.names = [str(s["name"]) for s in d["shards"]]
            self.dirs = [folder / str(s.get("dir", ".")) for s in d["shards"]]
            self.point_offsets = [int(s.get("point_offset", 0)) for s in d["shards"]]
            self.sizes = np.asarray([int(s["samples"]) for s in d["shards"]], dtype=np.int64)
            total = int(d["samples"])
            self.scale = {k: np.asarray(v, dtype=np.float32) for k, v in d.get("scale", {}).items()}
            order_file = d.get("order")
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{index}: not a window shard index ({exc}; rerun `window`)") from None
        self.offsets = np.r_[0, np.cumsum(self.sizes)].astype(np.int64)
        if int(self.offsets[-1]) != total:
            raise ValueError(
                f"{index}: shards hold {int(self.offsets[-1])} samples, index says {total}"
            )
        for key, s in self.scale.items():
            if key in self.arrays and s.shape != self.arrays[key][1][-1:]:
                raise ValueError(
                    f"{index}: scale of `{key}` {s.shape}, arrays say {self.arrays[key]}"
                )
        self.order = None
        if order_file is not None:
            f = folder / str(order_file)
            if not f.is_file():
                raise FileNotFoundError(f"{f}: missing (listed in {INDEX}; rerun `window`)")
            order = np.load(f, allow_pickle=False)
            if order.shape != (total,) or order.dtype.kind not in "iu":
                raise ValueError(f"{f}: {order.dtype} {order.shape}, expected ({total},) ints")
            self.order = order.astype(np.int64)
        self.n = total
        self._open: dict[tuple[int, str], np.ndarray] = {}

    def __repr__(self) -> str:
        return f"SplitShards({str(self.folder)!r}: {self.n} samples in {len(self.names)} shards)"

    def has(self, key: str) -> bool:
        return key in self.arrays

    def tail(self, key: str) -> tuple[int, ...]:
        """The per-sample shape of array ``key`` (e.g. (P, 5) for features)."""
        return self.arrays[key][1]

    def _spec(self, key: str) -> tuple[np.dtype, tuple[int, ...]]:
        if key not in self.arrays:
            raise KeyError(f"{self.folder}: no `{key}` array (has {sorted(self.arrays)})")
        return self.arrays[key]

    def _read(self, k: int, key: str, a: np.ndarray) -> np.ndarray:
        """What index.json says to apply to rows ``a`` of shard ``k``'s array ``key``."""
        if key in SCALED and key in self.scale:
            return a / self.scale[key]
        if key == "point_index" and self.point_offsets[k]:
            return a + a.dtype.type(self.point_offsets[k])
        return a

    def shard(self, k: int, key: str) -> np.ndarray:
        """Array ``key`` of shard ``k`` as the split reads (scaled, offset): memory-mapped
        (read-only) where nothing is applied, a fresh array where something is. Shard ``k``
        is the k-th of the files: with an ``order``, not the k-th piece of the split."""
        return self._read(k, key, self._raw(k, key))

    def _raw(self, k: int, key: str) -> np.ndarray:
        got = self._open.get((k, key))
        if got is not None:
            return got
        dtype, tail = self._spec(key)
        path = self.dirs[k] / f"{self.names[k]}.{key}.npy"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: missing (listed in {INDEX}; rerun `window`)")
        a = np.load(path, mmap_mode="r", allow_pickle=False)
        same = a.dtype == dtype or (dtype.kind == "U" and a.dtype.kind == "U")  # names' lengths
        if not same or a.shape != (int(self.sizes[k]), *tail):
            raise ValueError(
                f"{path}: {a.dtype} {a.shape}, {INDEX} says {dtype} "
                f"{(int(self.sizes[k]), *tail)} (rerun `window`)"
            )
        self._open[(k, key)] = a
        return a

    def column(self, key: str) -> np.ndarray:
        """Array ``key`` of the whole split in sample order, in memory (for the small
        per-sample arrays)."""
        dtype, tail = self._spec(key)
        if not self.names:
            return np.empty((0, *tail), dtype=dtype)
        whole = np.concatenate([self.shard(k, key) for k in range(len(self.names))])
        return whole if self.order is None else whole[self.order]

    def locate(self, idx: np.ndarray) -> np.ndarray:
        """The shard of each sample of the shards in file order (bounds checked)."""
        if idx.size and (idx.min() < 0 or idx.max() >= self.n):
            raise IndexError(f"{self.folder}: sample index outside 0..{self.n - 1}")
        return np.searchsorted(self.offsets, idx, side="right") - 1

    def rows(self, key: str, idx: np.ndarray) -> np.ndarray:
        """Array ``key`` at sample indices ``idx`` of the split, in that order (one read per
        shard touched)."""
        idx = np.asarray(idx, dtype=np.int64).ravel()
        if idx.size and (idx.min() < 0 or idx.max() >= self.n):
            raise IndexError(f"{self.folder}: sample index outside 0..{self.n - 1}")
        phys = idx if self.order is None else self.order[idx]
        dtype, tail = self._spec(key)
        out = np.empty((idx.size, *tail), dtype=np.float32 if key in self.scale else dtype)
        where = self.locate(phys)
        for k in np.unique(where).tolist():
            sel = where == k
            out[sel] = self._read(k, key, self._raw(k, key)[phys[sel] - self.offsets[k]])
        return out

    def pieces(self) -> list[tuple[int, int]]:
        """[lo, hi) sample ranges of the split, in order, each read at once: the shards
        where the files are in sample order, pieces of at most the largest shard's size
        where an ``order`` interleaves them."""
        if self.order is None:
            return [(int(a), int(b)) for a, b in zip(self.offsets[:-1], self.offsets[1:])]
        step = max(1, int(self.sizes.max(initial=1)))
        return [(a, min(a + step, self.n)) for a in range(0, self.n, step)]


class ShardedInputs:
    """A split's model inputs, channels ``features`` (paper and extra ones, core.dataset.features),
    read from its shards on demand: shape (N, P, C) float32 like the in-memory array."""

    ndim = 3
    dtype = np.dtype(np.float32)

    def __init__(self, shards: SplitShards, features=FEATURES):
        self.shards, self.features = shards, tuple(features)
        if "features" not in shards.arrays:
            raise ValueError(f"{shards.folder}: no `features` array (rerun `window`)")
        tail = shards.tail("features")
        if len(tail) != 2 or tail[1] != len(FEATURES):
            raise ValueError(
                f"{shards.folder}: features must be (N, P, {len(FEATURES)}), got (N, *{tail})"
            )
        self.needs_extra = any(f not in FEATURES for f in self.features)
        if self.needs_extra and not shards.has("extra"):
            raise ValueError(
                f"{shards.folder}: features {list(self.features)} need the window stage's "
                "extra inputs (`extra` arrays); rerun `window`"
            )
        self.shape = (shards.n, tail[0], len(self.features))

    def __repr__(self) -> str:
        return f"ShardedInputs({self.shards!r}, features={list(self.features)})"

    def select(self, features) -> ShardedInputs:
        """The same samples with other input channels."""
        return ShardedInputs(self.shards, features)

    def __len__(self) -> int:
        return self.shape[0]

    def _inputs(self, paper: np.ndarray, extra: np.ndarray | None) -> np.ndarray:
        from pipeline.core.dataset.features import select_inputs

        return select_inputs(paper, extra, self.features, str(self.shards.folder))

    def iter_shards(self) -> Iterator[tuple[int, int, np.ndarray]]:
        """(lo, hi, inputs of samples lo..hi) piece after piece (SplitShards.pieces)."""
        for lo, hi in self.shards.pieces():
            yield lo, hi, self.take(np.arange(lo, hi))

    def take(self, idx) -> np.ndarray:
        """Inputs of global samples ``idx`` (len(idx), P, C), a fresh array."""
        idx = np.asarray(idx, dtype=np.int64).ravel()
        s = self.shards
        paper = s.rows("features", idx)
        out = self._inputs(paper, s.rows("extra", idx) if self.needs_extra else None)
        return np.ascontiguousarray(out, dtype=np.float32)

    def __getitem__(self, key) -> np.ndarray:
        if isinstance(key, (int, np.integer)):
            return self.take([int(key)])[0]
        if isinstance(key, slice):
            return self.take(np.arange(*key.indices(len(self))))
        key = np.asarray(key)
        if key.dtype == bool and key.ndim == 1:
            return self.take(np.flatnonzero(key))
        if key.dtype == bool and key.shape == self.shape[:2]:
            # per-return rows (M, C) of the returns the mask marks, shard by shard
            parts = [x[key[lo:hi]] for lo, hi, x in self.iter_shards()]
            return np.concatenate(parts) if parts else np.empty((0, self.shape[2]), np.float32)
        if key.dtype.kind in "iu":
            return self.take(key)
        raise TypeError(f"ShardedInputs: cannot index with {key.dtype} {key.shape}")

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        """The whole split in memory (small sets, tests; the stages read shard by shard)."""
        parts = [np.asarray(x) for _, _, x in self.iter_shards()]
        out = np.concatenate(parts) if parts else np.empty((0, *self.shape[1:]), np.float32)
        return out if dtype is None else out.astype(dtype)


def iter_input_shards(x) -> Iterator[tuple[int, int, np.ndarray]]:
    """(lo, hi, inputs) of an in-memory array (one piece) or of ShardedInputs (shard by shard)."""
    if isinstance(x, ShardedInputs):
        yield from x.iter_shards()
    else:
        yield 0, int(x.shape[0]), x
