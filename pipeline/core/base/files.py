"""Small I/O helpers shared by the stages: atomic, deterministic writes and table reads.

Outputs are complete or absent. A file is written beside its final name and renamed into
place; a folder output is written into a temporary sibling (`output_dir`) that gets a
manifest (`_manifest.json`: files, rows, content hash) last and is then renamed into place.
Readers of a folder output (`read_table`, `check_complete`) refuse a folder whose manifest is
missing or does not match, naming the stage to rerun. Temporary names start with a dot and
end in `.tmp` / `.old` (ignored by git and DVC, see .gitignore and .dvcignore).
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import polars as pl
import pyarrow.dataset as pads

from pipeline.core.base import paths
from pipeline.core.base.registry import EVALUATED_MODELS


def _tmp_beside(path: Path) -> Path:
    """A new empty file beside `path`, created with the umask's mode (not mkstemp's 0600)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        tmp = path.parent / f".{path.name}.{secrets.token_hex(4)}.tmp"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return tmp
        except FileExistsError:
            continue


@contextmanager
def atomic_file(path: str | Path) -> Iterator[Path]:
    """Write a file atomically: yields a temporary path beside `path` (the umask's mode) that
    replaces `path` when the block ends without an error; removed otherwise. Every writer of
    the pipeline goes through this, so a killed writer never leaves a half-written file."""
    path = Path(path)
    tmp = _tmp_beside(path)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def write_parquet(df: pl.DataFrame, path: str | Path) -> None:
    """Write a Parquet file atomically; identical frames give identical bytes."""
    with atomic_file(path) as tmp:
        df.write_parquet(tmp, compression="zstd", compression_level=3, statistics=True)


def write_json(obj: Any, path: str | Path) -> None:
    """Write JSON atomically with sorted keys (stable diffs, byte-identical reruns)."""
    with atomic_file(path) as tmp:
        tmp.write_text(json.dumps(_jsonable(obj), indent=2, sort_keys=True) + "\n")


def write_text(text: str, path: str | Path) -> None:
    with atomic_file(path) as tmp:
        tmp.write_text(text)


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


MANIFEST = "_manifest.json"
MANIFEST_VERSION = 1

# The stage that writes each folder output (path relative to the output root): named in the
# message when a reader finds the folder incomplete. tests/test_io_atomic.py checks it
# against dvc.yaml.
# A folder of per-recording files (recordings/<rec>/dvc.yaml's stages) is complete once its *_report
# stage wrote the manifest: that stage is named.
OUTPUT_STAGES: dict[str, str] = {
    paths.INGEST_POINTS: "ingest_report",
    paths.INGEST_POSES: "ingest_logs",
    paths.SYNC_POINTS: "sync_report",
    paths.LABELED_POINTS: "merge_labels_report",
    paths.EXTRA_INPUTS: "extra_inputs_report",
    paths.SPLIT_DIR: "window",
    paths.WINDOWS_DIR: "window",
    paths.POINTNET_DIR: "train",
    paths.RANDOM_FOREST_DIR: "train_baselines",
    paths.XGBOOST_DIR: "train_baselines",
    "raw/simulated": "simulate",
    paths.CHARACTERISATION: "characterise",
    paths.FIGURES: "evaluate",
    paths.PLOTS: "evaluate",
    **{paths.model_report_dir(m): "evaluate" for m in EVALUATED_MODELS},
}


class IncompleteOutputError(ValueError):
    """A folder output without a valid manifest: its stage was killed or never finished."""


def stage_for(path: str | Path) -> str | None:
    """The stage that writes folder output `path` (matched on its last components)."""
    parts = Path(path).parts
    for key, stage in OUTPUT_STAGES.items():
        k = Path(key).parts
        if tuple(parts[-len(k) :]) == k:
            return stage
    return None


def _rerun_hint(path: Path, stage: str | None) -> str:
    stage = stage or stage_for(path)
    if stage is None:
        return "rerun the stage that writes it"
    return f"rerun the `{stage}` stage (`dvc repro {stage}`)"


def _file_entry(f: Path) -> dict:
    h = hashlib.sha256()
    with open(f, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    entry: dict[str, Any] = {"bytes": f.stat().st_size, "sha256": h.hexdigest()}
    if f.suffix == ".parquet":
        import pyarrow.parquet as pq

        entry["rows"] = pq.read_metadata(f).num_rows
    return entry


def _listing(folder: Path) -> list[Path]:
    """The folder's data files: not the manifest, not hidden files (DVC writes a .gitignore
    into a folder whose files are outputs of per-recording stages)."""
    return sorted(
        p
        for p in folder.rglob("*")
        if p.is_file()
        and p.relative_to(folder).as_posix() != MANIFEST
        and not any(part.startswith(".") for part in p.relative_to(folder).parts)
    )


def file_entry(path: str | Path) -> dict:
    """A file's manifest entry (bytes, sha256, Parquet rows): per-recording stages record the
    entry of the file they wrote, their campaign-wide report stage assembles the manifest."""
    return _file_entry(Path(path))


def write_manifest(folder: str | Path, stage: str, entries: dict[str, dict] | None = None) -> dict:
    """Write `folder/_manifest.json` describing every file in it (deterministic bytes).

    ``entries`` (name -> file_entry, written by per-recording stages) saves rehashing: each
    must describe a file present with that size, and no other file may be present."""
    folder = Path(folder)
    if entries is None:
        files = {p.relative_to(folder).as_posix(): _file_entry(p) for p in _listing(folder)}
    else:
        present = {p.relative_to(folder).as_posix(): p for p in _listing(folder)}
        bad = sorted(
            n
            for n, e in entries.items()
            if n not in present or present[n].stat().st_size != e["bytes"]
        )
        extra = sorted(set(present) - set(entries))
        if bad or extra:
            raise IncompleteOutputError(
                f"{folder}: per-recording files out of step with their stats (changed or "
                f"missing: {bad[:5]}; unexpected: {extra[:5]}); rerun `dvc repro`"
            )
        files = {n: entries[n] for n in sorted(entries)}
    content = hashlib.sha256()
    for name, e in files.items():
        content.update(f"{name}\0{e['sha256']}\n".encode())
    manifest = {
        "manifest_version": MANIFEST_VERSION,
        "stage": stage,
        "files": files,
        "rows": sum(e.get("rows", 0) for e in files.values()),
        "content_sha256": content.hexdigest(),
    }
    write_json(manifest, folder / MANIFEST)
    return manifest


def prune_folder(folder: str | Path, keep: set[str], suffix: str) -> list[str]:
    """Remove `folder/<name><suffix>` files whose name is not in ``keep``: the per-recording
    files of a recording taken off `data.recordings` (DVC leaves a removed stage's outputs
    behind). Returns the names removed."""
    folder = Path(folder)
    gone = []
    if folder.is_dir():
        for f in sorted(folder.glob(f"*{suffix}")):
            name = f.name[: -len(suffix)]
            if f.is_file() and f.name != MANIFEST and name not in keep:
                f.unlink()
                gone.append(name)
    return gone


def read_stats(out_root: Path, template: str, recordings: list[str], stage: str) -> dict:
    """Each recording's stats JSON of a per-recording stage (in name order)."""
    out = {}
    for rec in sorted(recordings):
        f = out_root / paths.per_recording(template, rec)
        if not f.is_file():
            raise FileNotFoundError(
                f"{f}: missing; rerun `dvc repro {paths.recording_stage(stage, rec)}`"
            )
        out[rec] = json.loads(f.read_text())
    return out


def finish_folder(
    out_root: Path, folder: str, stats_folder: str, recordings: list[str], stage: str, entries
) -> None:
    """Prune a per-recording folder (and its stats) to `recordings`, write its manifest."""
    keep = set(recordings)
    for name in prune_folder(out_root / folder, keep, ".parquet"):
        print(f"{stage}: removed {folder}/{name}.parquet (not in data.recordings)")
    prune_folder(out_root / stats_folder, keep, ".json")
    (out_root / folder).mkdir(parents=True, exist_ok=True)
    write_manifest(out_root / folder, stage, {f"{r}.parquet": e for r, e in entries.items()})


def check_complete(
    folder: str | Path, stage: str | None = None, verify_hashes: bool = False
) -> dict:
    """Return the manifest of a complete folder output; raise IncompleteOutputError otherwise.

    Checks that the manifest exists and lists exactly the folder's files with their sizes
    (cheap); `verify_hashes` also rehashes every file.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: missing; {_rerun_hint(folder, stage)}")
    mpath = folder / MANIFEST
    if not mpath.is_file():
        raise IncompleteOutputError(
            f"{folder}: incomplete output (no {MANIFEST}: its stage was interrupted or "
            f"predates manifests); {_rerun_hint(folder, stage)}"
        )
    try:
        manifest = json.loads(mpath.read_text())
        listed = manifest["files"]
    except (ValueError, KeyError, TypeError) as exc:
        raise IncompleteOutputError(
            f"{mpath}: unreadable manifest ({exc}); {_rerun_hint(folder, stage)}"
        ) from None
    present = {p.relative_to(folder).as_posix(): p for p in _listing(folder)}
    missing = sorted(set(listed) - set(present))
    extra = sorted(set(present) - set(listed))
    wrong = sorted(
        n for n in set(listed) & set(present) if present[n].stat().st_size != listed[n]["bytes"]
    )
    if verify_hashes and not (missing or wrong):
        wrong = sorted(
            n for n in listed if _file_entry(present[n])["sha256"] != listed[n]["sha256"]
        )
    if missing or extra or wrong:
        what = "; ".join(
            f"{label}: {names[:5]}{' ...' if len(names) > 5 else ''}"
            for label, names in (("missing", missing), ("not listed", extra), ("changed", wrong))
            if names
        )
        raise IncompleteOutputError(
            f"{folder}: does not match its {MANIFEST} ({what}); {_rerun_hint(folder, stage)}"
        )
    return manifest


def output_file(path: str | Path, stage: str | None = None) -> Path:
    """`path`, a file inside a folder output, once that folder is checked complete."""
    path = Path(path)
    check_complete(path.parent, stage)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing; {_rerun_hint(path.parent, stage)}")
    return path


def _clear(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()


def _siblings(path: Path) -> tuple[Path, Path]:
    return path.parent / f".{path.name}.tmp", path.parent / f".{path.name}.old"


def begin_output(path: str | Path) -> Path:
    """Start writing folder output `path`: returns its empty temporary sibling to fill.

    The old output stays untouched until `commit_output`. Leftovers of a killed run are
    cleared here. Prefer the `output_dir` context manager; this pair is for stages whose
    writes are spread over a long function.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp, old = _siblings(path)
    _clear(tmp)
    _clear(old)
    tmp.mkdir()  # the umask's mode (mkdtemp would give 0700)
    return tmp


def commit_output(path: str | Path, stage: str, manifest: bool = True) -> None:
    """Finish `begin_output(path)`: write the manifest last, then rename into place.

    The old output (if any) is moved aside first and removed after: a kill at any moment
    leaves the old complete output or (between the two renames) none, never a partial one.
    `manifest=False` only for folders DVC renders as plots (a JSON file there is a plot).
    """
    path = Path(path)
    tmp, old = _siblings(path)
    if manifest:
        write_manifest(tmp, stage)
    if path.exists() or path.is_symlink():
        os.replace(path, old)
    os.replace(tmp, path)
    _clear(old)


def abandon_output(path: str | Path) -> None:
    """Remove the temporary sibling of `path` (the old output stays)."""
    _clear(_siblings(Path(path))[0])


@contextmanager
def output_dir(path: str | Path, stage: str, manifest: bool = True) -> Iterator[Path]:
    """Write a folder output atomically: yields an empty temporary sibling to fill, commits
    it on success (`commit_output`), removes it on any error (the old output stays)."""
    tmp = begin_output(path)
    try:
        yield tmp
        commit_output(path, stage, manifest)
    except BaseException:
        abandon_output(path)
        raise


def read_table(
    path: str | Path, columns: list[str] | None = None, stage: str | None = None
) -> pl.DataFrame:
    """Read a Parquet file or a complete folder output of Parquet files into polars."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such table; {_rerun_hint(path, stage)}")
    if path.is_dir():
        check_complete(path, stage)
    ds = pads.dataset(str(path), format="parquet")
    return pl.from_arrow(ds.to_table(columns=columns))


def reset_dir(path: str | Path) -> Path:
    """Empty (or create) an output folder: DVC outs must hold only this run's files."""
    path = Path(path)
    if path.exists():
        shutil.rmtree(path)
    path.mkdir(parents=True)
    return path
