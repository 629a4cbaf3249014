"""Small I/O helpers shared by the stages: atomic, deterministic writes and table reads."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pyarrow.dataset as pads


def _tmp_beside(path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    return Path(tmp)


def write_parquet(df: pl.DataFrame, path: str | Path) -> None:
    """Write a Parquet file atomically; identical frames give identical bytes."""
    path = Path(path)
    tmp = _tmp_beside(path)
    try:
        df.write_parquet(tmp, compression="zstd", compression_level=3, statistics=True)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_json(obj: Any, path: str | Path) -> None:
    """Write JSON atomically with sorted keys (stable diffs, byte-identical reruns)."""
    path = Path(path)
    tmp = _tmp_beside(path)
    try:
        tmp.write_text(json.dumps(_jsonable(obj), indent=2, sort_keys=True) + "\n")
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_text(text: str, path: str | Path) -> None:
    path = Path(path)
    tmp = _tmp_beside(path)
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def read_table(path: str | Path, columns: list[str] | None = None) -> pl.DataFrame:
    """Read a Parquet file or a folder of Parquet files (pyarrow dataset) into polars."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such table (run the stage that writes it first)")
    ds = pads.dataset(str(path), format="parquet")
    return pl.from_arrow(ds.to_table(columns=columns))


def reset_dir(path: str | Path) -> Path:
    """Empty (or create) an output folder: DVC outs must hold only this run's files."""
    path = Path(path)
    if path.exists():
        shutil.rmtree(path)
    path.mkdir(parents=True)
    return path


def write_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """Uncompressed .npz (np.load-able) with fixed zip timestamps: byte-identical reruns."""
    path = Path(path)
    tmp = _tmp_beside(path)
    try:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
            for name in sorted(arrays):
                info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
                info.external_attr = 0o644 << 16
                with zf.open(info, "w", force_zip64=True) as fh:
                    np.lib.format.write_array(
                        fh, np.ascontiguousarray(arrays[name]), allow_pickle=False
                    )
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
