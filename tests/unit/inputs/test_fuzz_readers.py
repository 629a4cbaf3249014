"""The standing hostile-input suite: seeded corruptions of small valid
files, and hostile values (alias bombs, duplicate keys, non-finite numbers, names that leave
their folder, PointCloud2 headers that claim billions of points), over every reader and entry
point: MCAP, the two flight-log formats, GeoJSON, label CSV, boxes YAML, campaign.yaml,
params.yaml and model directories.

Every case must end in the correct result (`same`), a changed result whose rows are all
accounted for (`changed`: handled and counted), or a domain error naming the file (`error`);
never an unhandled exception, never fewer rows without a count, never a case past
CASE_TIME_S, a write outside the case's folder or memory beyond MEMORY_LIMIT_B.
`pytest tests/unit/inputs/test_fuzz_readers.py -s` prints the counts by outcome.
"""

from __future__ import annotations

import json
import os
import re
import resource
import signal
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from builders import REPO
from builders.campaign import (
    BOXES_YAML,
    CAMPAIGN_YAML,
    T0,
    TOPIC,
    airdata_csv,
    dji_csv,
    random_frames,
    yaml_bomb,
)

from pipeline.core.base.params import ParamsError, load_params
from pipeline.core.base.yaml_safe import YamlError
from pipeline.core.inputs.boxes import BoxFileError, load_boxes
from pipeline.core.inputs.campaign import CampaignError, load_campaign
from pipeline.core.inputs.flightlog import FlightLogError, read_flightlog
from pipeline.core.inputs.radar_mcap import (
    RadarFileError,
    read_radar_mcap,
    write_pointcloud2_mcap,
)
from pipeline.core.labelling.label_region import RegionError, load_regions
from pipeline.core.labelling.merge_labels import KeyIndex, LabelFileError, load_manual_labels
from pipeline.core.learning.model_io import ModelDirError, load_model
from pipeline.core.simulator.simulation import region_features
from pipeline.core.simulator.site import STRATHAVEN
from pipeline.core.simulator.writers import write_geojson

N_PER_READER = 120  # 11 readers x 120 = 1320 cases
CASE_TIME_S = 10  # one case past this is a hang
MEMORY_LIMIT_B = 3 << 30  # address space a case may add (RLIMIT_AS while the cases run)
# Outcomes to print without failing the test (a reader's known gap while it is being fixed);
# empty: a ragged last row of a flight log is dropped and counted like any other bad row.
KNOWN_OPEN: set[str] = set()  # every outcome must be a result or a domain error
DOMAIN_ERRORS = (
    RadarFileError,
    FlightLogError,
    RegionError,
    LabelFileError,
    BoxFileError,
    CampaignError,
    ParamsError,
    ModelDirError,
    YamlError,
)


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
    # hostile values (an attacker's, not bad luck's): a share of the cases use these
    hostile: Callable[[bytes, np.random.Generator], tuple[str, bytes]] | None = None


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
    msgs, _ = random_frames(12, seed=3)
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
    airdata_csv(path, T0, n=30, seed=1)


def _dji_make(path: Path) -> None:
    rows = [
        (T0 + i * 100_000_000, 55.68 + i * 1e-6, -4.10, 230.0 + i, (i * 7) % 360) for i in range(30)
    ]
    dji_csv(path, rows)


def _geojson_make(path: Path) -> None:
    write_geojson(path, region_features(STRATHAVEN))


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


# ------------------------------------------------------------------------ hostile values

_NUMBER = re.compile(rb"(?<![\w.\"])-?\d+\.\d+(?![\w.])")
NONFINITE = [b".nan", b".inf", b"-.inf", b"1e999", b"nan", b"inf", b"-Infinity", b"NaN"]
ESCAPES = ["../../ESCAPE", "/tmp/ESCAPE", "_hidden", ".hidden", "a/b", "..", "x\\\\y", ""]


def hostile_yaml(data: bytes, rng: np.random.Generator) -> tuple[str, bytes]:
    """A hostile value in a YAML config: what an attacker writes, not what bad luck does."""
    op = str(rng.choice(["alias_bomb", "nonfinite", "dup_key", "python_tag", "deep_nest"]))
    lines = _lines(data)
    is_list = any(x.lstrip().startswith(b"- ") for x in lines[:3] if not x.startswith(b"#"))
    if op == "alias_bomb":
        return op, data.rstrip(b"\n") + yaml_bomb(is_list)
    if op == "nonfinite":
        nums = list(_NUMBER.finditer(data))
        if nums:
            m = nums[int(rng.integers(0, len(nums)))]
            v = NONFINITE[int(rng.integers(0, len(NONFINITE)))]
            return f"{op}:{v.decode()}", data[: m.start()] + v + data[m.end() :]
        return op, data
    keyed = [i for i, x in enumerate(lines) if re.match(rb"^\s*(- )?[A-Za-z_]+:", x)]
    i = int(rng.choice(keyed)) if keyed else 0
    if op == "dup_key":  # the same key again, right below, with its indentation
        m = re.match(rb"^(\s*)(- )?([A-Za-z_]+):", lines[i])
        if m:
            pad = m.group(1) + (b"  " if m.group(2) else b"")
            lines.insert(i + 1, pad + m.group(3) + b": 1")
        return op, b"\n".join(lines)
    if op == "python_tag":
        cmd = b' !!python/object/apply:os.system ["touch PWNED"]'
        lines[i] = re.sub(rb":.*$", b":" + cmd, lines[i], count=1)
        return op, b"\n".join(lines)
    lines[i] = re.sub(rb":.*$", b": " + b"[" * 3000 + b"]" * 3000, lines[i], count=1)
    return op, b"\n".join(lines)


def hostile_json(data: bytes, rng: np.random.Generator) -> tuple[str, bytes]:
    """A hostile value in a model's meta.json."""
    op = str(rng.choice(["nonfinite", "dup_key", "name", "window_points", "scale", "deep_nest"]))
    doc = json.loads(data)
    if op == "nonfinite":
        text = json.dumps(doc).encode()
        nums = list(_NUMBER.finditer(text))
        m = nums[int(rng.integers(0, len(nums)))]
        v = [b"NaN", b"Infinity", b"-Infinity", b"1e999"][int(rng.integers(0, 4))]
        return f"{op}:{v.decode()}", text[: m.start()] + v + text[m.end() :]
    if op == "dup_key":
        text = json.dumps(doc)
        return op, ('{"name": "other", ' + text[1:]).encode()
    if op == "name":
        doc["name"] = ESCAPES[int(rng.integers(0, len(ESCAPES)))]
    elif op == "window_points":
        doc["window"]["points"] = [0, -1, 2**40, 1.5, None, "256"][int(rng.integers(0, 6))]
    elif op == "scale":
        doc["scale"][int(rng.integers(0, len(doc["scale"])))] = [0, -1.0, None, "x"][
            int(rng.integers(0, 4))
        ]
    else:
        return op, b'{"a": ' + b"[" * 100_000 + b"]" * 100_000 + b"}"
    return f"{op}", json.dumps(doc).encode()


def hostile_mcap(data: bytes, rng: np.random.Generator) -> tuple[str, bytes]:
    """A PointCloud2 whose header claims what its data does not hold (2^32-1 rows ...)."""
    big = [0, 1, 2, 3, 7, 2**16, 2**31 - 1, 2**32 - 1]
    msgs, _ = random_frames(12, seed=3)  # the valid recording's frames, one of them lying
    k = int(rng.integers(0, len(msgs)))
    m = dict(msgs[k])
    which = str(rng.choice(["height", "width", "row_step", "data", "point_step", "all"]))
    for key in ("height", "width", "row_step") if which == "all" else (which,):
        if key == "data":
            n = len(m["data"])
            m["data"] = m["data"][: int(rng.integers(0, n + 1))] + bytes(int(rng.integers(0, 9)))
        elif key == "point_step":
            m["point_step"] = int(rng.choice([0, 1, 2**16, 2**32 - 1]))
        else:
            m[key] = int(rng.choice(big))
    msgs[k] = m
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        write_pointcloud2_mcap(Path(d) / "h.mcap", msgs)
        out = (Path(d) / "h.mcap").read_bytes()
    return f"header:{which}", out


# ------------------------------------------------------------------------ more readers


def _campaign_make(path: Path) -> None:
    path.write_text(CAMPAIGN_YAML)


def _boxes_make(path: Path) -> None:
    path.write_text(BOXES_YAML)


def _params_make(path: Path) -> None:
    path.write_bytes((REPO / "params.yaml").read_bytes())


def _dump(obj) -> object:
    return obj.model_dump() if hasattr(obj, "model_dump") else obj


PROBE = np.random.default_rng(5).normal(size=(2, 8, 5)).astype(np.float32)


def _model_make(path: Path) -> None:
    from builders.models import save_pointnet_dir

    path.parent.rmdir()  # save_pointnet_dir makes the folder
    save_pointnet_dir(path.parent, "no_tnet", [20.0, 20.0, 10.0, 40.0, 5.0], 8)


def _model_sealed_make(path: Path) -> None:
    from pipeline.core.base.files import write_manifest

    _model_make(path)
    write_manifest(path.parent, "train")  # as the train stage leaves it


def _model_read(path: Path):
    m = load_model(path.parent)
    return m.name, dict(m.window), m.predict_proba(PROBE).tobytes()


def _model_resealed_read(path: Path):
    """The loader's own checks: the edit comes with a manifest rewritten to match it (what
    an attacker who edits the folder can do; a reader refuses a folder without one)."""
    from pipeline.core.base.files import write_manifest

    write_manifest(path.parent, "train")
    return _model_read(path)


def _no_rows(got, raw: bytes) -> str | None:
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
        hostile=hostile_mcap,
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
    Case(
        "boxes-yaml",
        "labels/rec1.boxes.yaml",
        True,
        _boxes_make,
        load_boxes,
        lambda boxes: [repr(b) for b in boxes],
        _no_rows,
        hostile=hostile_yaml,
    ),
    Case(
        "campaign-yaml",
        "campaign.yaml",
        True,
        _campaign_make,
        lambda p: load_campaign(p.parent),
        _dump,
        _no_rows,
        hostile=hostile_yaml,
    ),
    Case(
        "params-yaml",
        "params.yaml",
        True,
        _params_make,
        load_params,
        _dump,
        _no_rows,
        hostile=hostile_yaml,
    ),
    Case(
        "model-meta",
        "models/pointnet/meta.json",
        True,
        _model_make,
        _model_resealed_read,
        lambda got: got,
        _no_rows,
        hostile=hostile_json,
    ),
    Case(
        "model-weights",
        "models/pointnet/model.pt",
        False,
        _model_make,
        _model_resealed_read,
        lambda got: got,
        _no_rows,
    ),
    Case(  # as the train stage leaves it: any edit is refused by the manifest's sha256
        "model-sealed",
        "models/pointnet/model.pt",
        False,
        _model_sealed_make,
        _model_read,
        lambda got: got,
        _no_rows,
    ),
]
HOSTILE_SHARE = 0.4


class CaseTimeout(Exception):
    pass


def _on_alarm(signum, frame):
    raise CaseTimeout(f"past {CASE_TIME_S} s")


def _vm_size() -> int:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmSize:"):
            return int(line.split()[1]) * 1024
    return 0


def _tree(root: Path, skip: Path) -> set[str]:
    return {
        str(p)
        for p in root.rglob("*")
        if not (p == skip or skip in p.parents) and p.name != "__pycache__"
    }


def classify(case: Case, path: Path, expected: object, op: str = "") -> tuple[str, str]:
    """(outcome, detail): outcome 'same', 'changed', 'error' or 'BUG:...'."""
    signal.alarm(CASE_TIME_S)
    try:
        got = case.read(path)
    except CaseTimeout as exc:
        return "BUG:hang", str(exc)
    except MemoryError:
        return "BUG:memory", f"over {MEMORY_LIMIT_B >> 20} MB"
    except DOMAIN_ERRORS as exc:
        msg = str(exc)
        if path.name not in msg and str(path.parent) not in msg:
            return "BUG:error-without-file-name", f"{type(exc).__name__}: {msg[:200]}"
        return "error", type(exc).__name__
    except Exception as exc:  # noqa: BLE001 - what the fuzzer looks for
        return "BUG:unhandled", f"{type(exc).__name__}: {str(exc)[:200]}"
    finally:
        signal.alarm(0)
    if case.summary(got) == expected:
        return "same", ""
    if op.startswith("header:"):  # a consistent header that claims fewer points is obeyed
        return "changed", ""
    lost = case.lost_rows_uncounted(got, path.read_bytes())
    if lost:
        return "BUG:rows-lost-uncounted", lost
    ragged = case.ragged_kept(got, path.read_bytes())
    if ragged:
        return "BUG:ragged-row-kept", ragged
    return "changed", ""


def test_the_suite_has_at_least_a_thousand_cases():
    assert len(CASES) * N_PER_READER >= 1000
    covered = {c.name for c in CASES}
    assert covered >= {"mcap", "airdata", "dji-log-parser", "geojson", "labels", "boxes-yaml"}
    assert covered >= {"campaign-yaml", "params-yaml", "model-meta", "model-weights"}


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_fuzz_reader(case: Case, tmp_path, monkeypatch):
    root = tmp_path / "root"
    path = root / case.filename
    path.parent.mkdir(parents=True)
    monkeypatch.chdir(root)  # a relative write (`touch PWNED`) would land in the root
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
    outside_before = _tree(tmp_path, root) | set(os.listdir(REPO))
    old_alarm = signal.signal(signal.SIGALRM, _on_alarm)
    cases = []
    for _ in range(N_PER_READER):
        if case.hostile is not None and rng.random() < HOSTILE_SHARE:
            cases.append(case.hostile(valid, rng))
        else:
            cases.append(corrupt(valid, rng, case.text))
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    limit = _vm_size() + MEMORY_LIMIT_B
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    try:
        results = []
        for op, data in cases:
            path.write_bytes(data)
            results.append((op, *classify(case, path, expected, op)))
    finally:
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
        signal.signal(signal.SIGALRM, old_alarm)
    outside = (_tree(tmp_path, root) | set(os.listdir(REPO))) - outside_before
    assert not outside, f"written outside the case's folder: {sorted(outside)[:5]}"
    for k, (op, outcome, detail) in enumerate(results):
        outcomes[outcome] += 1
        outcomes[f"  {op.split(':')[0]}->{outcome}"] += 1
        if outcome.startswith("BUG"):
            (known if outcome in KNOWN_OPEN else bugs).append(f"#{k} {op}: {outcome}: {detail}")
    summary = {k: v for k, v in sorted(outcomes.items()) if not k.startswith("  ")}
    hostile = Counter(o.split("->")[0].strip() for o in outcomes.elements() if "->" in o)
    print(f"\nfuzz {case.name}: {N_PER_READER} cases -> {summary}; by operation {dict(hostile)}")
    for line in known:
        print(f"  known open: {line}")
    assert not bugs, f"{len(bugs)} of {N_PER_READER}:\n" + "\n".join(bugs[:25])
