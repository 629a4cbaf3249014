"""The labelled points table (processed/labeled/points), read in point_index order.

point_index is the global row number over the sorted per-recording files: windows, models and
reports refer to returns by it, so every reader goes through `read_labeled_points`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.dataset as pads

from pipeline.core.base.files import check_complete
from pipeline.core.base.schema import CLASS_NAMES, FEATURES, NUM_CLASSES


def labeled_point_files(path: str | Path) -> list[str]:
    """The labeled-points files in the order that defines point_index (sorted)."""
    path = Path(path)
    check_complete(path)  # refuses a missing or incomplete folder, naming merge_labels_report
    ds = pads.dataset(str(path), format="parquet")
    files = list(ds.files)
    if files != sorted(files):
        raise ValueError(
            f"{path}: pyarrow lists the files out of sorted order; point_index would be ambiguous"
        )
    return files


def labelled_recordings(path: str | Path, only: str | None = None) -> list[str]:
    """`[only]` when given, else the recordings of processed/labeled/points by its manifest, in
    file-name order: the names only (each recording's stage reads its own file)."""
    if only:
        return [only]
    files = check_complete(path, "merge_labels_report", verify_hashes=False)["files"]
    return [f.rsplit("/", 1)[-1].removesuffix(".parquet") for f in sorted(files)]


def read_labeled_points(path: str | Path, columns: list[str]) -> pl.DataFrame:
    """Read processed/labeled/points (global row order = point_index) and check its order."""
    files = labeled_point_files(path)
    cols = list(dict.fromkeys(["recording", "stamp_ns", *columns]))
    # polars' own reader: half the resident memory of a pyarrow table converted to polars
    # (measured on x10: 0.59 against 1.40 GB for the same 11.6 M rows), same rows and types
    df = pl.read_parquet(files, columns=cols, hive_partitioning=False)
    return check_points(df, path, cols)


def read_recording_points(path: str | Path, recording: str, columns: list[str]) -> pl.DataFrame:
    """One recording's file of processed/labeled/points (its rows in point_index order),
    checked like read_labeled_points and for holding that recording only."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing; rerun its merge_labels stage")
    cols = list(dict.fromkeys(["recording", "stamp_ns", *columns]))
    df = check_points(pl.read_parquet(path, columns=cols), path, cols)
    others = df.filter(pl.col("recording") != recording).height
    if others:
        raise ValueError(f"{path}: {others} returns of another recording than {recording!r}")
    return df


def check_points(df: pl.DataFrame, path: str | Path, cols: list[str]) -> pl.DataFrame:
    """Labelled points as read: sorted by (recording, stamp_ns), labels and features valid."""
    if df.height == 0:
        raise ValueError(f"{path}: no returns")
    rec = df["recording"]
    if rec.null_count() or df["stamp_ns"].null_count():
        raise ValueError(f"{path}: null recording or stamp_ns")
    bad = df.select(
        (
            (pl.col("recording") < pl.col("recording").shift(1))
            | (
                (pl.col("recording") == pl.col("recording").shift(1))
                & (pl.col("stamp_ns") < pl.col("stamp_ns").shift(1))
            )
        )
        .fill_null(False)
        .arg_true()
    )
    if bad.height:
        i = int(bad.item(0, 0))
        raise ValueError(
            f"{path}: rows not sorted by (recording, stamp_ns) at point_index {i}: "
            f"{df.row(i - 1, named=True)} then {df.row(i, named=True)}"
        )
    if "label" in cols:
        lab = df["label"]
        if lab.null_count() or lab.min() < 0 or lab.max() >= NUM_CLASSES:
            i = int(
                df.select(
                    (
                        (pl.col("label") < 0)
                        | (pl.col("label") >= NUM_CLASSES)
                        | pl.col("label").is_null()
                    ).arg_true()
                ).item(0, 0)
            )
            raise ValueError(
                f"{path}: label at point_index {i} is {lab[i]!r}; expected a class "
                f"id 0..{NUM_CLASSES - 1} ({', '.join(CLASS_NAMES)})"
            )
    for c in FEATURES:
        if c in cols:
            s = df[c]
            nonfinite = s.is_null() | ~s.cast(pl.Float64).is_finite().fill_null(False)
            if nonfinite.any():
                i = int(nonfinite.arg_true()[0])
                raise ValueError(
                    f"{path}: {c} at point_index {i} ({df.row(i, named=True)}) is "
                    "null or not finite"
                )
    return df


def recording_slices(points: pl.DataFrame) -> list[tuple[str, int, int]]:
    """(recording, first row, end row) of each recording's contiguous rows (labelled points
    are sorted by recording). Run lengths in polars: a numpy copy of the column would be one
    Python string per return (about 0.7 GB on x10)."""
    runs = points.select(pl.col("recording").rle()).unnest("recording")
    ends = np.cumsum(runs["len"].to_numpy().astype(np.int64))
    starts = ends - runs["len"].to_numpy().astype(np.int64)
    names = runs["value"].to_list()
    if len(set(names)) != len(names):
        raise ValueError("labelled points: a recording's rows are not contiguous (unsorted?)")
    return [(str(n), int(a), int(b)) for n, a, b in zip(names, starts, ends)]


def read_point_table(path: str | Path, columns: list[str], stage: str) -> pl.DataFrame:
    """A complete per-recording folder of Parquet files (processed/sync/points, ...) in file
    order, through polars' own reader (see read_labeled_points)."""
    path = Path(path)
    check_complete(path, stage)
    return pl.read_parquet(sorted(path.glob("*.parquet")), columns=columns, hive_partitioning=False)
