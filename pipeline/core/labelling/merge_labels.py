"""Label merging (stage `merge_labels`): one final label per ingested return.

Sources: ``manual`` (``<campaign>/labels/<recording>.csv``, validated per the contract),
``auto_gps`` (label_gps) and ``region`` (label_region); ``merge_labels.precedence`` says
which wins; a return no source labels keeps the default class ``ground`` with source
``default``. A source left out of the precedence list is not used (its labels are counted).
Two sources disagreeing on a return is a conflict, counted per pair of sources.

Every table is matched to the ingested returns through ``KeyIndex`` (row numbers by binary
search on the sorted keys) rather than hash joins: the stage handles a million returns in
about a second.

Outputs: processed/labeled/points/<recording>.parquet (every ingested return once, sorted
by key), reports/labels/dataset.{md,json} and, where ``<campaign>/truth/`` exists,
reports/labels/quality.{md,json} (pipeline/core/labelling/label_report.py).
"""

from __future__ import annotations

from itertools import combinations
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.params import MergeLabelsParams
from pipeline.core.base.schema import (
    CLASS_IDS,
    CLASS_NAMES,
    DEFAULT_CLASS,
    GHOST_KINDS,
    KEY,
    KEY_DTYPES,
    LABEL_SOURCES,
)
from pipeline.core.inputs.label_files import (  # noqa: F401 - the label readers live there
    MAX_ROWS_SHOWN,
    LabelFileError,
    _rows,
    parse_manual_labels,
    read_label_csv,
)

CARRIED = ("x", "y", "z", "doppler", "power", "range_m", "azimuth_deg", "elevation_deg")
SOURCES = tuple(s for s in LABEL_SOURCES if s != "default")  # auto_gps, region, manual


class KeyIndex:
    """Row numbers of keys in a key-sorted table of returns, by binary search.

    Within a recording, (stamp_ns - first stamp) * M + point is strictly increasing in key
    order (M = 1 + the largest point index), so one ``np.searchsorted`` per recording
    finds every key.
    """

    def __init__(self, keys: pl.DataFrame):
        rec = keys["recording"]
        self.n = keys.height
        self.stamp = keys["stamp_ns"].cast(pl.Int64).to_numpy()
        self.point = keys["point"].cast(pl.Int64).to_numpy()
        change = np.flatnonzero(rec.ne(rec.shift(1)).fill_null(True).to_numpy())
        ends = np.r_[change[1:], self.n]
        self.recordings = rec.gather(change).to_list()
        if self.recordings != sorted(set(self.recordings)):
            raise ValueError("KeyIndex needs a table sorted by key (recording, stamp_ns, point)")
        self.bounds = {r: (int(a), int(b)) for r, a, b in zip(self.recordings, change, ends)}
        self.mult = int(self.point.max()) + 1 if self.n else 1
        self.codes = {}
        for r, (a, b) in self.bounds.items():
            code = self._code(self.stamp[a:b], self.point[a:b], int(self.stamp[a]), self.mult)
            if code.size > 1 and not (np.diff(code) > 0).all():
                raise ValueError(
                    f"KeyIndex: recording {r!r} is not sorted by (stamp_ns, point) "
                    f"or holds duplicate keys"
                )
            self.codes[r] = code

    @staticmethod
    def _code(stamp: np.ndarray, point: np.ndarray, s0: int, mult: int) -> np.ndarray:
        rel = stamp - s0
        if rel.size and int(rel.max()) >= (2**62) // mult:
            raise ValueError("KeyIndex: recording too long for the packed key")
        return rel * mult + point

    def rows(self, other: pl.DataFrame) -> np.ndarray:
        """Row number of each key of ``other`` (-1 where no return has that key)."""
        out = np.full(other.height, -1, dtype=np.int64)
        if other.height == 0:
            return out
        stamp = other["stamp_ns"].cast(pl.Int64).to_numpy()
        point = other["point"].cast(pl.Int64).to_numpy()
        rec = other["recording"]
        for r in rec.unique().to_list():
            if r not in self.bounds:
                continue
            idx = np.flatnonzero((rec == r).to_numpy())
            a, b = self.bounds[r]
            s, p = stamp[idx], point[idx]
            ok = (s >= self.stamp[a]) & (s <= self.stamp[b - 1]) & (p >= 0) & (p < self.mult)
            code = self._code(
                np.where(ok, s, self.stamp[a]), np.where(ok, p, 0), int(self.stamp[a]), self.mult
            )
            table = self.codes[r]
            pos = np.clip(np.searchsorted(table, code), 0, table.size - 1)
            hit = ok & (table[pos] == code)
            out[idx[hit]] = a + pos[hit]
        return out


def sort_by_key(df: pl.DataFrame) -> tuple[pl.DataFrame, KeyIndex]:
    """``df`` sorted by key (no work when it already is) and its KeyIndex."""
    try:
        return df, KeyIndex(df.select(KEY))
    except ValueError:
        df = df.sort(list(KEY))
        return df, KeyIndex(df.select(KEY))


def load_manual_labels(
    campaign_dir: str | Path, index: KeyIndex, only: set[str] | None = None
) -> tuple[pl.DataFrame, dict]:
    """Every labels/*.csv of the campaign (of the recordings in ``only`` when given),
    validated, as key + label + row (in ``index``)."""
    frames, stats = [], {}
    for path in sorted(Path(campaign_dir, "labels").glob("*.csv")):
        recording = path.stem
        if only is not None and recording not in only:
            continue
        raw = read_label_csv(path)
        if raw.height and recording not in index.bounds:
            raise LabelFileError(
                f"{path}: line(s) 2..{raw.height + 1}: no ingested recording "
                f"named {recording!r} (the file stem must be the MCAP stem)"
            )
        df, s = parse_manual_labels(raw, recording, str(path))
        rows = index.rows(df)
        if (rows < 0).any():
            bad = df.filter(pl.Series(rows < 0)).sort("line")
            first = bad.row(0, named=True)
            raise LabelFileError(
                f"{path}: line(s) {_rows(bad['line'].to_numpy())}: key(s) match no ingested "
                f"return of recording {recording!r} (first: stamp_ns={first['stamp_ns']}, "
                f"point={first['point']})"
            )
        frames.append(df.with_columns(pl.Series("row", rows)))
        stats[recording] = s
    if not frames:
        return pl.DataFrame(schema={**KEY_DTYPES, "label": pl.Int8, "row": pl.Int64}), stats
    return pl.concat(frames, how="vertical_relaxed").drop("line"), stats


# Kinds of simulated ghost return the truth's `object` names (ghost-<kind>-...; the
# simulator's docs/SIMULATOR.md): they carry the class a real labelling would give them.


def truth_files(campaign_dir: str | Path) -> list[Path]:
    folder = Path(campaign_dir, "truth")
    return sorted(folder.glob("*.parquet")) if folder.is_dir() else []


def load_truth(campaign_dir: str | Path, only: set[str] | None = None) -> pl.DataFrame | None:
    """truth/<recording>.parquet as key + truth (int8), or None when the campaign has none;
    with ``only``, the files of those recordings (an empty table when the campaign has truth
    but not for them)."""
    files = truth_files(campaign_dir)
    if not files:
        return None
    if only is not None:
        files = [f for f in files if f.stem in only]
        if not files:
            return pl.DataFrame(schema={**KEY_DTYPES, "truth": pl.Int8, "truth_ghost": pl.Int8})
    frames = []
    for path in files:
        cols = pl.read_parquet_schema(path)
        t = pl.read_parquet(path, columns=["stamp_ns", "point", "label"])
        # a simulator's ghosts (object `ghost-<kind>-...`): GHOST_KINDS index + 1, else 0
        obj = (
            pl.read_parquet(path, columns=["object"])["object"]
            if "object" in cols
            else pl.Series("object", [""] * t.height)
        )
        ghost = np.zeros(t.height, np.int8)
        for i, kind in enumerate(GHOST_KINDS):
            ghost[obj.str.starts_with(f"ghost-{kind}").to_numpy()] = i + 1
        t = t.with_columns(pl.Series("truth_ghost", ghost, dtype=pl.Int8))
        bad = np.flatnonzero(~t["label"].is_in(list(CLASS_NAMES)).to_numpy())
        if bad.size:
            raise LabelFileError(
                f"{path}: rows {_rows(bad)}: unknown class {t['label'][int(bad[0])]!r}; "
                f"expected one of {list(CLASS_NAMES)}"
            )
        frames.append(
            t.select(
                pl.lit(path.stem).alias("recording"),
                "stamp_ns",
                "point",
                pl.col("label").replace_strict(CLASS_IDS, return_dtype=pl.Int8).alias("truth"),
                "truth_ghost",
            ).cast(KEY_DTYPES)
        )
    return pl.concat(frames)


def _scatter(index: KeyIndex, table: pl.DataFrame, column: str, name: str) -> np.ndarray:
    """``table[column]`` placed at its keys' rows (-1 elsewhere); every key must be a return."""
    rows = table["row"].to_numpy() if "row" in table.columns else index.rows(table)
    if (rows < 0).any():
        first = table.filter(pl.Series(rows < 0)).select(KEY).row(0)
        raise LabelFileError(
            f"{name}: {int((rows < 0).sum())} key(s) match no ingested return (first: {first})"
        )
    if np.bincount(rows, minlength=index.n).max(initial=0) > 1:
        raise LabelFileError(f"{name}: duplicated keys")
    out = np.full(index.n, -1, dtype=np.int8)
    out[rows] = table[column].cast(pl.Int8).to_numpy()
    return out


def _nullable(name: str, values: np.ndarray) -> pl.Series:
    s = pl.Series(name, values, dtype=pl.Int8)
    return pl.select(pl.when(s >= 0).then(s).alias(name)).to_series()


def merge_labels(
    points: pl.DataFrame,
    sources: dict[str, pl.DataFrame],
    p: MergeLabelsParams,
    truth: pl.DataFrame | None = None,
    index: KeyIndex | None = None,
) -> tuple[pl.DataFrame, dict]:
    """Final label per return of ``points`` (sorted by key on output).

    ``sources`` maps source name -> key + label (+ optional ``row`` from load_manual_labels).
    Returns the frame with ``label``, ``label_source``, the per-source columns
    ``label_<source>`` (null where the source says nothing; ``truth`` when given), and the
    conflict counts. ``index``: the KeyIndex of ``points`` when they are already key-sorted.
    """
    df, index = (points, index) if index is not None else sort_by_key(points)
    per_source = {}
    for name in SOURCES:
        src = sources.get(name)
        if src is None or src.height == 0:
            per_source[name] = np.full(df.height, -1, dtype=np.int8)
        else:
            per_source[name] = _scatter(index, src, "label", f"{name} labels")
    final = np.full(df.height, CLASS_IDS[DEFAULT_CLASS], dtype=np.int8)
    source_code = np.zeros(df.height, dtype=np.int8)  # index into LABEL_SOURCES
    for s in reversed(p.precedence):  # highest precedence last
        has = per_source[s] >= 0
        final[has] = per_source[s][has]
        source_code[has] = LABEL_SOURCES.index(s)
    cols = [_nullable(f"label_{s}", per_source[s]) for s in SOURCES]
    cols += [
        pl.Series("label", final, dtype=pl.Int8),
        pl.Series("label_source", source_code).replace_strict(
            dict(enumerate(LABEL_SOURCES)), return_dtype=pl.String
        ),
    ]
    if truth is not None:
        rows = index.rows(truth)
        t = np.full(df.height, -1, dtype=np.int8)
        t[rows[rows >= 0]] = truth["truth"].to_numpy()[rows >= 0]
        cols.append(_nullable("truth", t))
        if "truth_ghost" in truth.columns:  # not an output column: the quality report's
            g = np.zeros(df.height, dtype=np.int8)
            g[rows[rows >= 0]] = truth["truth_ghost"].to_numpy()[rows >= 0]
            cols.append(pl.Series("truth_ghost", g, dtype=pl.Int8))
    df = df.with_columns(cols)

    conflicts, agreements = {}, {}
    for a, b in combinations(SOURCES, 2):
        la, lb = per_source[a], per_source[b]
        both = (la >= 0) & (lb >= 0)
        conflicts[f"{a}|{b}"] = int((both & (la != lb)).sum())
        agreements[f"{a}|{b}"] = int((both & (la == lb)).sum())
    unused = {s: int((per_source[s] >= 0).sum()) for s in SOURCES if s not in p.precedence}
    stats = {
        "conflicts": conflicts,
        "agreements": agreements,
        "labels_of_unused_sources": unused,
        "precedence": list(p.precedence),
    }
    if truth is not None:
        stats["truth_rows_matching_no_return"] = int((rows < 0).sum())
    return df, stats


def attach_positions(
    points: pl.DataFrame, sync: pl.DataFrame, index: KeyIndex | None = None
) -> pl.DataFrame:
    """Add sync's e, n, u to the (key-sorted) ingested returns; null where sync has no row."""
    keys = list(KEY)
    if sync.height == points.height and sync.select(keys).equals(points.select(keys)):
        return points.with_columns(sync.select("e", "n", "u"))  # the usual case: same rows
    rows = (index or KeyIndex(points.select(keys))).rows(sync)
    if (rows < 0).any():
        raise LabelFileError(
            f"{paths.SYNC_POINTS}: {int((rows < 0).sum())} rows with keys that match no "
            f"ingested return (first: {sync.filter(pl.Series(rows < 0)).select(keys).row(0)})"
        )
    out = {}
    for c in ("e", "n", "u"):
        v = np.full(points.height, np.nan)
        v[rows] = sync[c].cast(pl.Float64).fill_null(np.nan).to_numpy()
        out[c] = pl.Series(c, v).fill_nan(None).cast(sync.schema[c])
    return points.with_columns(**out)


def output_columns() -> list[str]:
    return [*KEY, *CARRIED, "e", "n", "u", "label", "label_source"]


def unlisted_label_files(campaign_dir: str | Path, recordings: list[str]) -> dict:
    """The checks merge_labels makes of label files naming no ingested recording, for the
    campaign-wide report of the per-recording stages: a labels/<name>.csv with rows or a
    boxes file with boxes is an error; an empty one is counted (manual stats); each truth
    file's rows count as matching no return."""
    from pipeline.core.inputs.boxes import BOX_SUFFIX, BoxFileError, load_campaign_boxes

    listed = set(recordings)
    manual = {}
    for path in sorted(Path(campaign_dir, "labels").glob("*.csv")):
        if path.stem in listed:
            continue
        raw = read_label_csv(path)
        if raw.height:
            raise LabelFileError(
                f"{path}: line(s) 2..{raw.height + 1}: no ingested recording "
                f"named {path.stem!r} (the file stem must be the MCAP stem)"
            )
        manual[path.stem] = parse_manual_labels(raw, path.stem, str(path))[1]
    boxes, files = load_campaign_boxes(campaign_dir)
    for rec, bx in sorted(boxes.items()):
        if rec not in listed and bx:
            where = str(files.get(rec, f"labels/{rec}{BOX_SUFFIX}"))
            raise BoxFileError(
                f"{where}: no ingested recording named {rec!r} (the file name must be "
                f"<MCAP stem>{BOX_SUFFIX}); recordings: {sorted(listed)}"
            )
    truth_rows = sum(
        pl.read_parquet(f, columns=["label"]).height
        for f in truth_files(campaign_dir)
        if f.stem not in listed
    )
    return {"manual": manual, "truth_rows": truth_rows}
