"""Extra inputs per recording (stage extra_inputs) and their reading by the window stage.

core.dataset.features derives the extra inputs of a table of returns; here they are derived one
recording at a time (its labelled points joined with its own sync file: the derived features
never look across recordings, so memory follows the largest recording, not the campaign),
written as stage extra_inputs' per-recording files, and read back, checked, in point_index
order. Unseen campaigns (core.evaluation.generalise) derive them on the fly (extras_by_recording).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.files import check_complete
from pipeline.core.base.schema import KEY
from pipeline.core.dataset.features import EXTRA_FEATURES, POSE_COLUMNS, derived_features
from pipeline.core.dataset.points import recording_slices


def join_pose(points: pl.DataFrame, pose: pl.DataFrame, where: str) -> pl.DataFrame:
    """Labelled points (point_index order kept) with the sync stage's pose columns."""
    with_pose = points.with_row_index("_row").join(pose, on=list(KEY), how="left").sort("_row")
    if with_pose.height != points.height:
        raise ValueError(f"{where}: keys repeat; rerun the sync stage")
    return with_pose.drop("_row")


def extra_raw(points: pl.DataFrame, length_ms: float) -> tuple[np.ndarray, dict]:
    """(n, len(EXTRA_FEATURES)) float32 raw extra inputs of every row, and the counts
    (`returns`, `without_pose`, `without_terrain`) of core.dataset.features.derived_features."""
    cols, report = derived_features(points, length_ms)
    missing = [f for f in EXTRA_FEATURES if f not in cols]
    if missing:
        raise ValueError(f"extra inputs: pose columns {list(POSE_COLUMNS)} missing for {missing}")
    return np.column_stack([cols[f] for f in EXTRA_FEATURES]).astype(np.float32), report


def recording_extras(
    points: pl.DataFrame, pose_path: str | Path, length_ms: float
) -> tuple[np.ndarray, dict]:
    """extra_raw of one recording's labelled points (row order kept), joined with that
    recording's sync file (processed/sync/points/<recording>.parquet)."""
    pose_path = Path(pose_path)
    if not pose_path.is_file():
        raise FileNotFoundError(f"{pose_path}: missing; rerun the sync stage")
    pose = pl.read_parquet(pose_path, columns=[*KEY, *POSE_COLUMNS])
    return extra_raw(join_pose(points, pose, str(pose_path)), length_ms)


def extras_by_recording(
    points: pl.DataFrame, sync_dir: str | Path, length_ms: float
) -> tuple[np.ndarray, dict]:
    """extra_raw of every row of ``points`` (labelled points in point_index order, sorted by
    recording), one recording at a time (recording_extras). The derived features never look
    across recordings, so this equals the whole-campaign join row for row, and memory
    follows the largest recording, not the campaign."""
    sync_dir = Path(sync_dir)
    check_complete(sync_dir, "sync")

    def one(name: str, rows: pl.DataFrame) -> tuple[np.ndarray, dict]:
        f = sync_dir / Path(paths.per_recording(paths.SYNC_POINTS_FILE, name)).name
        return recording_extras(rows, f, length_ms)

    return _by_recording(points, one)


# The counts of core.dataset.features.derived_features, summed over recordings.
EXTRA_COUNTS = ("returns", "without_pose", "without_terrain")


def _by_recording(points: pl.DataFrame, one) -> tuple[np.ndarray, dict]:
    """``one(recording, its rows of points)`` -> (raw, counts) for each recording's contiguous
    rows, concatenated in point_index order, counts summed."""
    if points.height == 0:
        raise ValueError("no labelled returns to derive or read extra inputs for")
    parts, report = [], dict.fromkeys(EXTRA_COUNTS, 0)
    for name, a, b in recording_slices(points):
        raw, counts = one(name, points.slice(a, b - a))
        parts.append(raw)
        for k in report:
            report[k] += int(counts[k])
    return np.concatenate(parts), report


# The stage extra_inputs' file keeps the key columns beside the inputs, so that the window
# stage can prove the file was derived from the labelled points it packs.
EXTRA_KEY = ("stamp_ns", "point")


def extras_table(points: pl.DataFrame, raw: np.ndarray) -> pl.DataFrame:
    """One recording's extra inputs as stage extra_inputs writes them: EXTRA_KEY of its
    labelled points, then one float32 column per EXTRA_FEATURES, same rows."""
    return points.select(*EXTRA_KEY).with_columns(
        pl.Series(f, raw[:, j], dtype=pl.Float32) for j, f in enumerate(EXTRA_FEATURES)
    )


def read_extras(
    folder: str | Path, stats_folder: str | Path, points: pl.DataFrame
) -> tuple[np.ndarray, dict]:
    """The extra inputs of every row of ``points`` (labelled points in point_index order, with
    EXTRA_KEY) from stage extra_inputs' per-recording files, and their summed counts (as
    extras_by_recording returns them). A file whose keys are not its recording's labelled
    points, row for row, is refused: it was derived from other (stale) labels."""
    folder, stats_folder = Path(folder), Path(stats_folder)
    check_complete(folder, "extra_inputs_report")

    def one(name: str, rows: pl.DataFrame) -> tuple[np.ndarray, dict]:
        f = folder / Path(paths.per_recording(paths.EXTRA_INPUTS_FILE, name)).name
        s = stats_folder / Path(paths.per_recording(paths.EXTRA_INPUTS_STATS_FILE, name)).name
        return read_recording_extras(f, s, rows, name)

    return _by_recording(points, one)


def read_recording_extras(
    f: str | Path, s: str | Path, rows: pl.DataFrame, name: str
) -> tuple[np.ndarray, dict]:
    """One recording's extra inputs (stage extra_inputs' file ``f`` and stats ``s``) for its
    labelled rows ``rows`` (with EXTRA_KEY), refused unless the file's keys are those rows."""
    f, s = Path(f), Path(s)
    rerun = f"rerun `dvc repro {paths.recording_stage('extra_inputs', name)}`"
    if not f.is_file() or not s.is_file():
        raise FileNotFoundError(f"{f if not f.is_file() else s}: missing; {rerun}")
    want = [*EXTRA_KEY, *EXTRA_FEATURES]
    tab = pl.read_parquet(f)
    if tab.columns != want:
        raise ValueError(f"{f}: columns {tab.columns}, expected {want}; {rerun}")
    own = rows.select(*EXTRA_KEY)
    if tab.height != own.height or not tab.select(*EXTRA_KEY).equals(own):
        raise ValueError(
            f"{f}: {tab.height} rows whose keys are not the {own.height} labelled returns "
            f"of recording {name!r} (derived from other labels); {rerun}"
        )
    stats = json.loads(s.read_text())
    if stats["returns"] != own.height:
        raise ValueError(f"{s}: {stats['returns']} returns, the file has {own.height}; {rerun}")
    return tab.select(EXTRA_FEATURES).to_numpy().astype(np.float32, copy=False), stats
