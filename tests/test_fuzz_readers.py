"""Fuzzing the input readers: seeded corruptions of small valid files.

Every corruption must end in the correct result, a changed result whose rows are all
accounted for, or a domain error naming the file; never an unhandled exception, never fewer
rows without a count. `pytest tests/test_fuzz_readers.py -s` prints the counts by outcome.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from test_ingest import T0, TOPIC, _airdata_csv, _dji_csv, _frames

from pipeline.core.inputs.flightlog import FlightLogError, read_flightlog
from pipeline.core.inputs.radar_mcap import RadarFileError, read_radar_mcap, write_pointcloud2_mcap
from pipeline.core.labelling.label_region import RegionError, load_regions
from pipeline.core.labelling.merge_labels import KeyIndex, LabelFileError, load_manual_labels
from pipeline.core.simulator.simulation import region_features
from pipeline.core.simulator.writers import write_geojson

N_PER_READER = 150  # 5 readers x 150 = 750 corruptions
# Outcomes to print without failing the test (a reader's known gap while it is being fixed);
# empty: a ragged last row of a flight log is dropped and counted like any other bad row.
KNOWN_OPEN: set[str] = set()  # every outcome must be a result or a domain error
ORIGIN = (55.6806, -4.1040, 190.0)
DOMAIN_ERRORS = (RadarFileError, FlightLogError, RegionError, LabelFileError)


# ------------------------------------------------------------------------ corruptions


def _lines(b: bytes) -> list[bytes]:
    return b.split(b"\n")


def corrupt(data: bytes, rng: np.random.Generator, text: bool) -> tuple[str, bytes]:
    ops = ["truncate", "flip", "delete_span", "duplicate_span"]
    if text:
        ops += ["delete_line", "duplicate_line", "swap_columns", "swap_fields", "encoding"]
    op = str(rng.choice(ops))
    n = len(data)
    if op == "truncate":
        return op, data[: int(rng.integers(0, n))]
    if op == "flip":
        b = bytearray(data)
        for i in rng.integers(0, n, int(rng.integers(1, 9))):
            b[i] ^= int(rng.integers(1, 256))
        return op, bytes(b)
    if op in ("delete_span", "duplicate_span"):
        a = int(rng.integers(0, n))
        z = min(n, a + int(rng.integers(1, 64)))
        return op, data[:a] + (data[a:z] * 2 if op == "duplicate_span" else b"") + data[z:]
    lines = _lines(data)
    body = [i for i, x in enumerate(lines) if x.strip()]
    if op in ("delete_line", "duplicate_line"):
        i = int(rng.choice(body))
        lines[i : i + 1] = [] if op == "delete_line" else [lines[i], lines[i]]
        return op, b"\n".join(lines)
    if op in ("swap_columns", "swap_fields"):
        # swap_columns: two CSV columns in every line (header too); swap_fields: in one line.
        ncol = len(lines[0].split(b","))
        i, j = (int(v) for v in rng.choice(max(ncol, 2), 2, replace=False))
        targets = body if op == "swap_columns" else [int(rng.choice(body))]
        for k in targets:
            f = lines[k].split(b",")
            if max(i, j) < len(f):
                f[i], f[j] = f[j], f[i]
                lines[k] = b",".join(f)
        return op, b"\n".join(lines)
    enc = str(rng.choice(["utf-16", "latin-1-accent", "bom", "cp1252-binary"]))
    s = data.decode("utf-8")
    if enc == "utf-16":
        return f"{op}:{enc}", s.encode("utf-16")
    if enc == "bom":
        return f"{op}:{enc}", b"\xef\xbb\xbf" + data
    if enc == "latin-1-accent":  # a non-ASCII character in latin-1 in a random line
        k = int(rng.choice(body))
        lines[k] = lines[k] + " caf\u00e9".encode("latin-1")
        return f"{op}:{enc}", b"\n".join(lines)
    a = int(rng.integers(0, n))
    return f"{op}:{enc}", data[:a] + bytes(rng.integers(128, 256, 16).tolist()) + data[a:]


# ------------------------------------------------------------------------ readers


@dataclass
class Case:
    name: str
    filename: str
    text: bool
    make: Callable[[Path], None]  # writes the valid file at the path
    read: Callable[[Path], object]  # reads it (the real reader's entry point)
    summary: Callable[[object], object]  # comparable digest of a result
    lost_rows_uncounted: Callable[[object, bytes], str | None]  # None: every row accounted
    ragged_kept: Callable[[object, bytes], str | None] = lambda got, raw: None


def _data_lines(raw: bytes) -> int:
    text = raw.decode("utf-8", errors="replace").lstrip("\ufeff")
    return max(0, sum(1 for x in text.splitlines() if x.strip()) - 1)


def _counted(stats: dict) -> int:
    """Rows a reader reports having skipped before they reached `rows` (ragged, unparsed)."""
    extra = 0
    for k, v in stats.items():
        if isinstance(v, int) and not isinstance(v, bool) and k != "rows":
            if any(w in k for w in ("ragged", "unparsed", "malformed", "skipped")):
                extra += v
    return extra


def _mcap_make(path: Path) -> None:
    msgs, _ = _frames(12, seed=3)
    write_pointcloud2_mcap(path, msgs)


def _mcap_summary(rec) -> object:
    return (
        rec.stamp_ns.tolist(),
        rec.n_points.tolist(),
        {k: v.tobytes() for k, v in rec.columns.items()},
    )


VALID_MCAP: dict = {}


def _mcap_lost(rec, raw: bytes) -> str | None:
    want = VALID_MCAP["n_points"]
    got = int(rec.n_points.sum())
    if got < want or len(rec.stamp_ns) < VALID_MCAP["messages"]:
        return f"{got} of {want} points, {len(rec.stamp_ns)} messages, no error"
    return None


def _log_lost(log, raw: bytes) -> str | None:
    s = log.stats
    if s["rows_kept"] != log.table.height:
        return f"rows_kept {s['rows_kept']} != table {log.table.height}"
    if s["rows_kept"] + sum(s["dropped"].values()) != s["rows"]:
        return f"rows {s['rows']} != kept {s['rows_kept']} + dropped {s['dropped']}"
    lines = _data_lines(raw)
    if s["rows"] + _counted(s) < lines:
        return f"{lines} data lines but {s['rows']} rows read and none counted as skipped"
    return None


def _log_ragged_kept(log, raw: bytes) -> str | None:
    """A last row with fewer fields than the header (a log cut mid-row) must not be kept."""
    text = raw.decode("utf-8", errors="replace").lstrip("\ufeff")
    lines = [x for x in text.splitlines() if x.strip()]
    if len(lines) < 2 or not log.table.height:
        return None
    n_head, n_last = len(lines[0].split(",")), len(lines[-1].split(","))
    if n_last < n_head and int(log.table["log_row"].max()) == len(lines) - 2:
        return f"last row has {n_last} of {n_head} fields and was kept"
    return None


def _log_summary(log) -> object:
    return log.table.to_dicts()


def _airdata_make(path: Path) -> None:
    _airdata_csv(path, T0, n=30, seed=1)


def _dji_make(path: Path) -> None:
    rows = [
        (T0 + i * 100_000_000, 55.68 + i * 1e-6, -4.10, 230.0 + i, (i * 7) % 360) for i in range(30)
    ]
    _dji_csv(path, rows)


def _geojson_make(path: Path) -> None:
    write_geojson(path, region_features(ORIGIN))


def _geojson_read(path: Path):
    return load_regions(path.parent.parent)


def _geojson_summary(regions) -> object:
    return [(r.source, r.label, r.polygon.wkb, r.min_height_m, r.max_height_m) for r in regions]


def _geojson_lost(regions, raw: bytes) -> str | None:
    try:
        doc = json.loads(raw.decode("utf-8"))
        n = len(doc["features"])
    except Exception:  # noqa: BLE001 - the reader accepted what Python's json did not
        return None if regions else "unparseable file read as no regions"
    if len(regions) < n:
        return f"{n} features but {len(regions)} regions, no error"
    return None


LABEL_KEYS = pl.DataFrame(
    {
        "recording": ["rec1"] * 40,
        "stamp_ns": np.repeat(np.arange(10, dtype=np.int64) * 50_000_000 + T0, 4),
        "point": np.tile(np.arange(4, dtype=np.int32), 10),
    }
)
LABEL_INDEX = KeyIndex(LABEL_KEYS)


def _labels_make(path: Path) -> None:
    rows = LABEL_KEYS.slice(0, 30)
    labels = ["mini", "infrastructure", "ground"] * 10
    lines = ["stamp_ns,point,label"] + [
        f"{s},{p},{lab}" for (s, p), lab in zip(rows.select("stamp_ns", "point").rows(), labels)
    ]
    path.write_text("\n".join(lines) + "\n")


def _labels_read(path: Path):
    return load_manual_labels(path.parent.parent, LABEL_INDEX)


def _labels_summary(res) -> object:
    df, _ = res
    return df.sort("row").to_dicts()


def _labels_lost(res, raw: bytes) -> str | None:
    df, stats = res
    s = stats.get("rec1")
    lines = _data_lines(raw)
    if s is None:
        return None if lines == 0 else f"{lines} data lines but no rows read"
    if s["labelled"] + s["duplicate_rows_same_class"] != s["rows"] or df.height != s["labelled"]:
        return f"counts do not add up: {s}, {df.height} rows"
    if s["rows"] + _counted(s) < lines:
        return f"{lines} data lines but {s['rows']} rows read and none counted as skipped"
    return None


CASES = [
    Case(
        "mcap",
        "radar/rec1.mcap",
        False,
        _mcap_make,
        lambda p: read_radar_mcap(p, TOPIC),
        _mcap_summary,
        _mcap_lost,
    ),
    Case(
        "airdata",
        "flightlogs/host/log.csv",
        True,
        _airdata_make,
        lambda p: read_flightlog(p, "airdata"),
        _log_summary,
        _log_lost,
        _log_ragged_kept,
    ),
    Case(
        "dji-log-parser",
        "flightlogs/m300/log.csv",
        True,
        _dji_make,
        lambda p: read_flightlog(p, "dji-log-parser"),
        _log_summary,
        _log_lost,
        _log_ragged_kept,
    ),
    Case(
        "geojson",
        "regions/circuit.geojson",
        True,
        _geojson_make,
        _geojson_read,
        _geojson_summary,
        _geojson_lost,
    ),
    Case(
        "labels",
        "labels/rec1.csv",
        True,
        _labels_make,
        _labels_read,
        _labels_summary,
        _labels_lost,
    ),
]


def classify(case: Case, path: Path, expected: object) -> tuple[str, str]:
    """(outcome, detail): outcome 'same', 'changed', 'error' or 'BUG:...'."""
    try:
        got = case.read(path)
    except DOMAIN_ERRORS as exc:
        msg = str(exc)
        if path.name not in msg:
            return "BUG:error-without-file-name", f"{type(exc).__name__}: {msg[:200]}"
        return "error", type(exc).__name__
    except Exception as exc:  # noqa: BLE001 - what the fuzzer looks for
        return "BUG:unhandled", f"{type(exc).__name__}: {str(exc)[:200]}"
    if case.summary(got) == expected:
        return "same", ""
    lost = case.lost_rows_uncounted(got, path.read_bytes())
    if lost:
        return "BUG:rows-lost-uncounted", lost
    ragged = case.ragged_kept(got, path.read_bytes())
    if ragged:
        return "BUG:ragged-row-kept", ragged
    return "changed", ""


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_fuzz_reader(case: Case, tmp_path):
    path = tmp_path / case.filename
    path.parent.mkdir(parents=True)
    case.make(path)
    valid = path.read_bytes()
    expected = case.summary(case.read(path))
    if case.name == "mcap":
        rec = case.read(path)
        VALID_MCAP.update(n_points=int(rec.n_points.sum()), messages=len(rec.stamp_ns))
    rng = np.random.default_rng(17)
    outcomes: Counter = Counter()
    bugs: list[str] = []
    known: list[str] = []
    for k in range(N_PER_READER):
        op, data = corrupt(valid, rng, case.text)
        path.write_bytes(data)
        outcome, detail = classify(case, path, expected)
        outcomes[outcome] += 1
        outcomes[f"  {op.split(':')[0]}->{outcome}"] += 1
        if outcome.startswith("BUG"):
            (known if outcome in KNOWN_OPEN else bugs).append(f"#{k} {op}: {outcome}: {detail}")
    summary = {k: v for k, v in sorted(outcomes.items()) if not k.startswith("  ")}
    print(f"\nfuzz {case.name}: {N_PER_READER} corruptions -> {summary}")
    for line in known:
        print(f"  known open: {line}")
    assert not bugs, f"{len(bugs)} of {N_PER_READER}:\n" + "\n".join(bugs[:25])
