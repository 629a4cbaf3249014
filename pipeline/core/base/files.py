"""Small I/O helpers shared by the stages: atomic, deterministic writes and table reads.

Outputs are complete or absent. A file is written beside its final name and renamed into
place; a folder output is written into a temporary sibling (`output_dir`) that gets a
manifest (`_manifest.json`: files, rows, content hash) last and is then renamed into place.
Readers of a folder output (`read_table`, `check_complete`) refuse a folder whose manifest is
missing or does not match, naming the stage to rerun. Temporary names start with a dot and
end in `.tmp` / `.old` (ignored by git and DVC, see .gitignore and .dvcignore).
"""

from __future__ import annotations

import atexit
import errno
import hashlib
import json
import os
import re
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
from pipeline.core.base.registry import BASELINE_KIND, EVALUATED_MODELS

# Disk faults: one line naming the path and the free space, exit 2 (core.base.cli).
FAULT_ERRNOS = frozenset(
    {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM, errno.EFBIG}
)


class DiskFaultError(ValueError):
    """A write refused by the file system (full, read-only, no permission): the message
    names the path and the free space left there."""

    def __init__(self, message: str, error: OSError | None = None, path: Path | None = None):
        super().__init__(message)
        self.error = error  # what the file system said, to restate it with more detail
        self.path = path


def free_bytes(path: str | Path) -> int | None:
    """Free bytes on the file system that holds ``path`` (its nearest existing parent)."""
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    try:
        return shutil.disk_usage(p).free
    except OSError:
        return None


# A temporary name (a folder output's `.<name>.tmp` sibling, a file's `.<name>.<pid>-<hex>.tmp`)
# and the output it becomes: a fault names the output, not the temporary.
_TMP_PART = re.compile(r"^\.(?P<name>.+?)(?:\.\d+-[0-9a-f]{8})?\.tmp$")


def output_path(path: str | Path) -> Path:
    """``path`` with each temporary component replaced by the output it is written for."""
    parts = [m["name"] if (m := _TMP_PART.match(part)) else part for part in Path(path).parts]
    return Path(*parts) if parts else Path(path)


def _tree_bytes(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    total = 0
    for p in path.rglob("*") if path.is_dir() else ():
        try:
            total += p.stat().st_size if p.is_file() else 0
        except OSError:
            pass
    return total


def disk_fault(
    exc: OSError, path: str | Path, need: int | None = None, written: int | None = None
) -> DiskFaultError:
    """The one-line error of a disk fault ``exc`` while writing ``path``: it names the
    output (not its temporary), the free space there and what was needed: ``need`` bytes,
    or more than the ``written`` bytes the output held when the fault came."""
    where = Path(path)
    free = free_bytes(where)
    what = (os.strerror(exc.errno) if exc.errno else str(exc)).lower()
    if exc.filename and output_path(exc.filename) != output_path(where):
        what += f" at {output_path(exc.filename)}"
    extra = f"; {free / 1e6:.1f} MB free there" if free is not None else ""
    if need is not None:
        extra += f", {need / 1e6:.1f} MB needed"
    elif written:
        extra += f", {written / 1e6:.1f} MB written before the fault (more needed)"
    hint = {
        errno.ENOSPC: "free some space (or point --out-root elsewhere) and rerun",
        errno.EDQUOT: "free some of your quota and rerun",
        errno.EROFS: "the folder is read-only: write to another --out-root",
        errno.EACCES: "no permission to write there",
        errno.EPERM: "no permission to write there",
    }.get(exc.errno, "rerun once fixed")
    return DiskFaultError(
        f"{output_path(where)}: {what} while writing it{extra}; {hint}", exc, where
    )


def as_disk_fault(
    exc: BaseException, path: str | Path, written: int | None = None
) -> DiskFaultError | None:
    """``exc`` as a DiskFaultError when it is a disk fault: an OSError with a fault errno,
    or a library's wrapper of one (polars: `ComputeError: ... (os error 28)`)."""
    if isinstance(exc, DiskFaultError):
        return exc
    if isinstance(exc, OSError) and exc.errno in FAULT_ERRNOS:
        return disk_fault(exc, path, written=written)
    msg = str(exc)
    m = re.search(r"os error (\d+)|\[Errno (\d+)\]", msg)
    code = int(m.group(1) or m.group(2)) if m else None
    if code is None:
        code = next((e for e in FAULT_ERRNOS if os.strerror(e) in msg), None)
    if code in FAULT_ERRNOS:
        return disk_fault(OSError(code, os.strerror(code)), path, written=written)
    return None


# Where this process may write (core.base.cli sets the stage's out-root and the working folder):
# every write of this module is resolved and checked to stay under one of them. Empty: no
# check (library use, the tests).
_ROOTS: list[Path] = []


def set_output_roots(*roots: str | Path) -> None:
    """Confine this module's writes to ``roots`` (resolved); no roots: no confinement."""
    resolved = [Path(r).resolve() for r in roots]
    # a folder output named as a root is written into its temporary sibling first
    _ROOTS[:] = resolved + [s for r in resolved for s in _siblings(r)]


def check_under_root(path: str | Path) -> Path:
    """``path`` if it resolves under an output root; a ValueError naming it otherwise."""
    path = Path(path)
    if _ROOTS:
        real = path.parent.resolve() / path.name
        if not any(real == r or r in real.parents for r in _ROOTS):
            raise ValueError(
                f"{path}: resolves to {real}, outside the output root(s) "
                f"{[str(r) for r in _ROOTS]}: refused (a name with '..' or a link?)"
            )
    return path


_STALE_TMP = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)-[0-9a-f]{8}\.tmp$")


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, not ours
        return True
    return True


def clean_stale_tmp(folder: str | Path) -> list[Path]:
    """Remove the temporary files a killed writer left in ``folder`` (their writer's process
    is gone); returns what was removed."""
    gone = []
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return gone
    for e in entries:
        m = _STALE_TMP.match(e.name)
        if m and e.is_file(follow_symlinks=False) and not _alive(int(m["pid"])):
            try:
                os.unlink(e.path)
                gone.append(Path(e.path))
            except OSError:
                pass
    return gone


def _tmp_beside(path: Path) -> Path:
    """A new empty file beside `path`, created with the umask's mode (not mkstemp's 0600).
    Its name carries this process's id, so that a later writer removes it once this process
    is gone (a SIGKILL leaves it behind)."""
    check_under_root(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        if exc.errno in FAULT_ERRNOS:
            raise disk_fault(exc, path) from None
        raise
    clean_stale_tmp(path.parent)
    while True:
        tmp = path.parent / f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp"
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return tmp
        except FileExistsError:
            continue
        except OSError as exc:
            if exc.errno in FAULT_ERRNOS:
                raise disk_fault(exc, path) from None
            raise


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
    except Exception as exc:
        fault = as_disk_fault(exc, path)
        if fault is not None:
            raise fault from None
        raise
    finally:
        tmp.unlink(missing_ok=True)


def write_parquet(df: pl.DataFrame, path: str | Path) -> None:
    """Write a Parquet file atomically; identical frames give identical bytes."""
    try:
        with atomic_file(path) as tmp:
            df.write_parquet(tmp, compression="zstd", compression_level=3, statistics=True)
    except DiskFaultError as exc:  # the table's size in memory bounds what the file needs
        if exc.error is None or exc.path is None:
            raise
        raise disk_fault(exc.error, exc.path, need=df.estimated_size()) from None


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
# message when a reader finds the folder incomplete. tests/unit/base/test_io_atomic.py checks it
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
    paths.POINTNET_POSE_FREE_DIR: "train_pose_free",
    **{paths.model_dir(m): "train_baselines" for m in BASELINE_KIND},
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


def finish_recordings(
    out_root: Path, folder: str, stats_folder: str, template: str, recordings: list[str], stage: str
) -> dict:
    """A per-recording stage's report side: each recording's stats (read_stats), then its
    folder finished (finish_folder) with the file entries those stats hold."""
    per = read_stats(out_root, template, recordings, stage)
    finish_folder(
        out_root, folder, stats_folder, recordings, stage, {r: s["file"] for r, s in per.items()}
    )
    return per


# sha256 of the files this process has verified, keyed on what an edit changes (size, inode,
# mtime and ctime: `touch -r` can restore an mtime, not a ctime): each file is hashed once a
# process however many readers check it. sha256 (SHA-NI) ran at 1.06 GB/s on this project's
# VM against 0.67 GB/s for hashlib's blake2b (xxhash / BLAKE3 are not dependencies), so the
# manifest's own sha256 is the content digest that readers verify.
_VERIFIED: dict[str, tuple] = {}


def _stat_key(p: Path) -> tuple:
    st = p.stat()
    return (st.st_size, st.st_ino, st.st_mtime_ns, st.st_ctime_ns)


def file_matches(p: Path, entry: dict) -> bool:
    """Whether file ``p`` has the size and sha256 of its manifest ``entry`` (cached)."""
    key = _stat_key(p)
    if key[0] != entry.get("bytes"):
        return False
    real = str(p.resolve())
    hit = _VERIFIED.get(real)
    if hit is not None and hit[0] == key:
        return hit[1] == entry.get("sha256")
    sha = _file_entry(p)["sha256"]
    _VERIFIED[real] = (key, sha)
    return sha == entry.get("sha256")


def check_complete(
    folder: str | Path, stage: str | None = None, verify_hashes: bool = True
) -> dict:
    """Return the manifest of a complete folder output; raise IncompleteOutputError otherwise.

    Checks that the manifest exists and lists exactly the folder's files with their sizes
    and, unless `verify_hashes=False` (a caller that reads only the file names), their
    sha256: a same-size edit is refused, naming the file and the stage to rerun.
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
        wrong = sorted(n for n in listed if not file_matches(present[n], listed[n]))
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
    check_complete(path.parent, stage, verify_hashes=False)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: missing; {_rerun_hint(path.parent, stage)}")
    verify_member(path, stage)
    return path


def verify_member(path: str | Path, stage: str | None = None) -> None:
    """A file of a folder output that has a manifest: refuse it unless it matches its entry
    (size and sha256). A file outside any manifest passes (a plain file output)."""
    path = Path(path)
    mpath = path.parent / MANIFEST
    if path.name == MANIFEST or not mpath.is_file():
        return
    try:
        entry = json.loads(mpath.read_text())["files"].get(path.name)
    except (ValueError, KeyError, TypeError, AttributeError):
        raise IncompleteOutputError(
            f"{mpath}: unreadable manifest; {_rerun_hint(path.parent, stage)}"
        ) from None
    if entry is None:
        return  # written by this very stage (a per-recording file before its report)
    if not file_matches(path, entry):
        raise IncompleteOutputError(
            f"{path}: does not match its entry in {mpath} (changed after it was written: "
            f"size or sha256); {_rerun_hint(path.parent, stage)}"
        )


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
    check_under_root(path)
    tmp, old = _siblings(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        _clear(tmp)
        _clear(old)
        clean_stale_tmp(path.parent)
        tmp.mkdir()  # the umask's mode (mkdtemp would give 0700)
    except OSError as exc:
        if exc.errno in FAULT_ERRNOS:
            raise disk_fault(exc, path) from None
        raise
    _OPEN_OUTPUTS.pop(path, None)
    _OPEN_OUTPUTS[path] = None  # last begun last: the one a fault without a file name hit
    return tmp


def commit_output(path: str | Path, stage: str, manifest: bool = True) -> None:
    """Finish `begin_output(path)`: write the manifest last, then rename into place.

    The old output (if any) is moved aside first and removed after: a kill at any moment
    leaves the old complete output or (between the two renames) none, never a partial one.
    `manifest=False` only for folders DVC renders as plots (a JSON file there is a plot).
    """
    path = Path(path)
    tmp, old = _siblings(path)
    try:
        if manifest:
            write_manifest(tmp, stage)
        if path.exists() or path.is_symlink():
            os.replace(path, old)
        os.replace(tmp, path)
        _clear(old)
    except OSError as exc:
        if exc.errno in FAULT_ERRNOS:
            raise disk_fault(exc, path) from None
        raise
    _OPEN_OUTPUTS.pop(path, None)


def abandon_output(path: str | Path) -> None:
    """Remove the temporary sibling of `path` (the old output stays)."""
    _OPEN_OUTPUTS.pop(Path(path), None)
    _clear(_siblings(Path(path))[0])


# Folder outputs begun and neither committed nor abandoned: core.base.cli abandons them on every
# exit path of a stage (an error, Ctrl-C), and at interpreter exit, so no `.tmp` folder is
# left to fill the disk; a SIGKILLed run's is cleared by the next `begin_output`.
_OPEN_OUTPUTS: dict[Path, None] = {}


def fault_of_run(exc: BaseException) -> DiskFaultError | None:
    """``exc`` as the disk fault of a stage's run, or None. A fault that names no file (a
    library's write, `ComputeError ... (os error 28)`) is put on the folder output begun
    last and not committed: the one being written."""
    filename = getattr(exc, "filename", None)
    if filename:
        return as_disk_fault(exc, filename)
    if _OPEN_OUTPUTS:
        path = next(reversed(_OPEN_OUTPUTS))
        return as_disk_fault(exc, path, written=_tree_bytes(_siblings(path)[0]))
    return as_disk_fault(exc, ".")


def abandon_open_outputs() -> list[Path]:
    """Abandon every folder output this process began and did not commit."""
    gone = sorted(_OPEN_OUTPUTS)
    for p in gone:
        try:
            abandon_output(p)
        except OSError:
            pass
    return gone


atexit.register(abandon_open_outputs)


@contextmanager
def output_dir(path: str | Path, stage: str, manifest: bool = True) -> Iterator[Path]:
    """Write a folder output atomically: yields an empty temporary sibling to fill, commits
    it on success (`commit_output`), removes it on any error (the old output stays)."""
    tmp = begin_output(path)
    try:
        yield tmp
        commit_output(path, stage, manifest)
    except BaseException as exc:
        fault = None
        if isinstance(exc, Exception):  # measured before the temporary goes
            fault = as_disk_fault(exc, path, written=_tree_bytes(tmp))
        abandon_output(path)
        if fault is not None and fault is not exc:
            raise fault from None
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
