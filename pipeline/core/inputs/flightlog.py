"""DJI flight logs in the two CSV exports of DATA_FORMATS.md: Airdata and dji-log-parser.

``read_flightlog(path, fmt)`` returns the log normalised to one row per kept log row:
``t_utc_ns`` (the log's own clock; sync applies the campaign's clock_offset_s), ``lat_deg``,
``lon_deg``, ``alt_m``, ``height_m``, ``yaw_deg`` in [0, 360), ``pitch_deg``, ``roll_deg``
(null when the log has no such column), ``speed_mps`` (null when absent), ``log_row``
(0-based data row in the file), sorted by time, with a stats dict of what was dropped.

Airdata's ``datetime(utc)`` has whole-second resolution; the sub-second UTC time of each row
is recovered by fitting one offset t_utc = t0 + time(millisecond) such that floor(t_utc)
equals the ``datetime(utc)`` second on as many rows as possible (interval stabbing over the
per-row feasible intervals, robust to a few inconsistent rows), t0 the middle of the best
interval. Its width (reported) is the remaining uncertainty: with exact 100 ms sampling it
stays ~100 ms, jittered sampling narrows it.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

FEET_TO_M = 0.3048
MPH_TO_MPS = 0.44704
KPH_TO_MPS = 1.0 / 3.6

# Canonical column -> accepted headers (compared after stripping whitespace, case-insensitive),
# each with the factor that converts it to SI units.
AIRDATA_COLUMNS: dict[str, dict[str, float]] = {
    "time_ms": {"time(millisecond)": 1.0},
    "datetime": {"datetime(utc)": 1.0},
    "lat_deg": {"latitude": 1.0},
    "lon_deg": {"longitude": 1.0},
    "alt_m": {"altitude_above_sealevel(meters)": 1.0, "altitude_above_sealevel(feet)": FEET_TO_M},
    "height_m": {"height_above_takeoff(meters)": 1.0, "height_above_takeoff(feet)": FEET_TO_M},
    "yaw_deg": {"compass_heading(degrees)": 1.0},
    "pitch_deg": {"pitch(degrees)": 1.0},
    "roll_deg": {"roll(degrees)": 1.0},
    "speed_mps": {
        "speed(m/s)": 1.0,
        "speed(mph)": MPH_TO_MPS,
        "speed(kph)": KPH_TO_MPS,
        "speed(km/h)": KPH_TO_MPS,
    },
}
AIRDATA_REQUIRED = ("time_ms", "datetime", "lat_deg", "lon_deg", "alt_m")

DJI_COLUMNS: dict[str, dict[str, float]] = {
    "datetime": {"custom.datetime": 1.0},
    "lat_deg": {"osd.latitude": 1.0, "osd.lalitude": 1.0},  # older releases misspelt it
    "lon_deg": {"osd.longitude": 1.0},
    # Unit suffixes as some CSV converters write them; plain names are metres (the contract).
    "alt_m": {"osd.altitude": 1.0, "osd.altitude [m]": 1.0, "osd.altitude [ft]": FEET_TO_M},
    "height_m": {"osd.height": 1.0, "osd.height [m]": 1.0, "osd.height [ft]": FEET_TO_M},
    "yaw_deg": {"osd.yaw": 1.0},
    "pitch_deg": {"osd.pitch": 1.0},
    "roll_deg": {"osd.roll": 1.0},
    # Velocity components (m/s; x north, y east, z down): speed_mps is their horizontal norm,
    # as Airdata's speed column is.
    "vx_mps": {"osd.xspeed": 1.0},
    "vy_mps": {"osd.yspeed": 1.0},
}
DJI_REQUIRED = ("datetime", "lat_deg", "lon_deg", "alt_m")
# Only the host's attitude is used (sync); a target needs time and position only.
HOST_REQUIRED = ("yaw_deg",)

FORMATS = {
    "airdata": (AIRDATA_COLUMNS, AIRDATA_REQUIRED),
    "dji-log-parser": (DJI_COLUMNS, DJI_REQUIRED),
}

NUMERIC = (
    "lat_deg",
    "lon_deg",
    "alt_m",
    "height_m",
    "yaw_deg",
    "pitch_deg",
    "roll_deg",
    "speed_mps",
)
OUTPUT_COLUMNS = ("t_utc_ns", *NUMERIC, "log_row")
DROP_REASONS = (
    "no_time",
    "no_gps_fix",
    "nonfinite",
    "out_of_range",
    "no_altitude",
    "no_heading",
    "duplicate_time",
    "truncated_last_row",
)
# dji-log-parser stamps frames before its first CUSTOM record with its default date (1970);
# any date before this is "no time".
MIN_LOG_TIME_NS = 1_262_304_000 * 1_000_000_000  # 2010-01-01T00:00:00Z

_AIRDATA_DATETIME_FORMATS = (
    "%Y-%m-%d %H:%M:%S",
    "%Y-%m-%dT%H:%M:%S",
    "%Y-%m-%dT%H:%M:%SZ",
    "%Y-%m-%d %H:%M:%S%.f",
    "%m/%d/%Y %I:%M:%S %p",  # the Airdata app's 12-hour form
)
_AIRDATA_FORMATS_SHOWN = "ISO `YYYY-MM-DD HH:MM:SS` or 12-hour `MM/DD/YYYY hh:mm:ss AM/PM`"
_DJI_DATETIME_FORMATS = (
    "%Y-%m-%dT%H:%M:%S%.fZ",
    "%Y-%m-%dT%H:%M:%SZ",
    "%Y-%m-%dT%H:%M:%S%.f",
    "%Y-%m-%d %H:%M:%S%.f",
    "%Y-%m-%dT%H:%M:%S%.f%:z",
)


class FlightLogError(ValueError):
    """A flight log that does not follow DATA_FORMATS.md (the message names the file)."""


@dataclass
class FlightLog:
    path: Path
    format: str
    table: pl.DataFrame
    stats: dict


def _norm(header: str) -> str:
    return header.strip().lstrip("\ufeff").strip().lower()


def _match_columns(
    headers: list[str], fmt: str, path: Path, role: str = "host"
) -> tuple[dict[str, str], dict[str, float]]:
    """Canonical name -> header as written in the file, plus unit factors; loud when unmatched."""
    spec, required = FORMATS[fmt]
    if role == "host":
        required = (*required, *HOST_REQUIRED)
    by_norm = {}
    for h in headers:
        by_norm.setdefault(_norm(h), h)
    found, factors = {}, {}
    for canon, accepted in spec.items():
        for name, factor in accepted.items():
            if name in by_norm:
                found[canon], factors[canon] = by_norm[name], factor
                break
    missing = [c for c in required if c not in found]
    if missing and "yaw_deg" in missing and len(missing) == 1:
        raise FlightLogError(
            f"{path}: the host's log needs its heading {list(spec['yaw_deg'])} (sync turns "
            f"radar returns into the world frame with it); a target needs only time and "
            f"position. Headers present: {[h.strip() for h in headers[:25]]}"
        )
    if missing:
        expected = {c: list(spec[c]) for c in required}
        other = next(f for f in FORMATS if f != fmt)
        o_spec, o_req = FORMATS[other]
        looks_other = all(any(n in by_norm for n in o_spec[c]) for c in o_req)
        hint = (
            f"; it looks like a {other!r} export: check `format` in campaign.yaml"
            if looks_other
            else ""
        )
        shown = [h.strip() for h in headers[:25]] + (["..."] if len(headers) > 25 else [])
        raise FlightLogError(
            f"{path}: not a {fmt!r} flight log: missing {[list(spec[c]) for c in missing]}. "
            f"Expected headers (any spelling listed, whitespace ignored): {expected}{hint}. "
            f"Headers present: {shown}"
        )
    return found, factors


def _to_float(raw: pl.DataFrame, canon: str, header: str, path: Path) -> pl.Series:
    s = raw[canon].str.strip_chars()
    s = s.replace("", None)
    out = s.cast(pl.Float64, strict=False)
    bad = s.is_not_null() & out.is_null()
    if bad.any():
        i = int(bad.arg_true()[0])
        raise FlightLogError(
            f"{path}: column {header.strip()!r} line {i + 2}: {s[i]!r} is not a number"
        )
    return out


def _parse_datetime(
    s: pl.Series, formats: tuple[str, ...], header: str, path: Path, shown: str | None = None
) -> pl.Series:
    s = s.str.strip_chars().replace("", None)
    best, best_n = None, -1
    for f in formats:
        parsed = s.str.to_datetime(f, time_unit="ns", strict=False)
        if parsed.dtype != pl.Datetime("ns"):
            parsed = parsed.dt.convert_time_zone("UTC").dt.replace_time_zone(None)
        n = parsed.is_not_null().sum()
        if n > best_n:
            best, best_n = parsed, n
        if n == s.is_not_null().sum():
            break
    bad = s.is_not_null() & best.is_null()
    if bad.any():
        i = int(bad.arg_true()[0])
        raise FlightLogError(
            f"{path}: column {header.strip()!r} line {i + 2}: {s[i]!r} is not "
            f"a UTC date-time in a known format ({shown or list(formats)})"
        )
    return best.cast(pl.Int64)


def fit_subsecond_offset(datetime_s_ns: np.ndarray, time_ms_ns: np.ndarray) -> tuple[int, dict]:
    """t0 (ns) with floor((t0 + time_ms) / 1 s) == datetime second on the most rows.

    Each row admits t0 in [dt - tms, dt - tms + 1 s); the point covered by most intervals
    (sweep over sorted endpoints, ends before starts at ties) is taken, t0 its middle.
    """
    lo = datetime_s_ns.astype(np.int64) - time_ms_ns.astype(np.int64)
    hi = lo + 1_000_000_000
    coords = np.concatenate([lo, hi])
    delta = np.concatenate([np.ones(len(lo), np.int64), -np.ones(len(hi), np.int64)])
    order = np.lexsort((delta, coords))
    depth = np.cumsum(delta[order])
    k = int(np.argmax(depth))
    a, b = int(coords[order][k]), int(coords[order][k + 1])
    t0 = a + (b - a) // 2
    consistent = (lo <= t0) & (t0 < hi)
    return t0, {
        "uncertainty_ms": (b - a) / 1e6,
        "rows_fitted": int(len(lo)),
        "rows_inconsistent_with_datetime": int((~consistent).sum()),
    }


def _numeric_columns(
    raw: pl.DataFrame, path: Path, columns: dict[str, str], factors: dict[str, float]
) -> dict[str, pl.Series]:
    """The numeric columns in SI units (absent ones null); the speed from vx, vy when the
    log has no speed."""
    n_total = raw.height
    cols: dict[str, pl.Series] = {}
    for canon in NUMERIC:
        if canon in columns:
            cols[canon] = _to_float(raw, canon, columns[canon], path) * factors[canon]
        else:
            cols[canon] = pl.Series(canon, [None] * n_total, dtype=pl.Float64)
    if "speed_mps" not in columns and "vx_mps" in columns and "vy_mps" in columns:
        vx = _to_float(raw, "vx_mps", columns["vx_mps"], path)
        vy = _to_float(raw, "vy_mps", columns["vy_mps"], path)
        cols["speed_mps"] = (vx**2 + vy**2).sqrt().alias("speed_mps")
    return cols


def _log_times(raw: pl.DataFrame, fmt: str, path: Path, columns: dict[str, str]):
    """Each row's datetime (ns), its time_ms (airdata; else None) and whether its time is
    usable."""
    if fmt == "airdata":
        dt_ns = _parse_datetime(
            raw["datetime"],
            _AIRDATA_DATETIME_FORMATS,
            columns["datetime"],
            path,
            _AIRDATA_FORMATS_SHOWN,
        )
        tms = _to_float(raw, "time_ms", columns["time_ms"], path)
        time_ok = (
            dt_ns.is_not_null()
            & (dt_ns >= MIN_LOG_TIME_NS).fill_null(False)
            & tms.is_not_null()
            & tms.is_finite()
        )
    else:
        dt_ns = _parse_datetime(raw["datetime"], _DJI_DATETIME_FORMATS, columns["datetime"], path)
        tms = None
        time_ok = dt_ns.is_not_null() & (dt_ns >= MIN_LOG_TIME_NS).fill_null(False)
    return dt_ns, tms, time_ok


def _drop_reason(role: str) -> pl.Expr:
    """Why a row is dropped (null: kept); the first matching reason wins, in DROP_REASONS
    order."""
    lat, lon = pl.col("lat_deg"), pl.col("lon_deg")
    finite = pl.all_horizontal(
        [
            pl.col(c).is_finite() | pl.col(c).is_null()
            for c in ("lat_deg", "lon_deg", "alt_m", "yaw_deg", "pitch_deg", "roll_deg")
        ]
    )
    return (
        pl.when(~pl.col("_time_ok"))
        .then(pl.lit("no_time"))
        .when(lat.is_null() | lon.is_null() | ((lat == 0) & (lon == 0)))
        .then(pl.lit("no_gps_fix"))
        .when(~finite)
        .then(pl.lit("nonfinite"))
        .when((lat.abs() > 90) | (lon.abs() > 180))
        .then(pl.lit("out_of_range"))
        .when(pl.col("alt_m").is_null())
        .then(pl.lit("no_altitude"))
        .when(pl.col("yaw_deg").is_null() & pl.lit(role == "host"))
        .then(pl.lit("no_heading"))
        .otherwise(pl.lit(None, pl.String))
    )


def _with_utc(kept: pl.DataFrame, fmt: str, stats: dict) -> pl.DataFrame:
    """The kept rows' UTC time: airdata's time_ms on the whole seconds of its datetime (the
    sub-second fit in ``stats``), a DJI log's datetime."""
    if fmt != "airdata":
        return kept.with_columns(t_utc_ns=pl.col("_dt_ns"))
    if not kept.height:
        return kept.with_columns(t_utc_ns=pl.lit(None, pl.Int64))
    # Whole seconds of datetime(utc) as ns; the fit recovers the sub-second part.
    t0, fit = fit_subsecond_offset(kept["_dt_ns"].to_numpy(), kept["_tms_ns"].to_numpy())
    stats["subsecond_fit"] = fit
    return kept.with_columns(t_utc_ns=pl.col("_tms_ns") + t0)


def normalise(
    raw: pl.DataFrame,
    fmt: str,
    path: Path,
    columns: dict[str, str],
    factors: dict[str, float],
    role: str = "host",
) -> tuple[pl.DataFrame, dict]:
    """Raw string columns (canonical names) -> the normalised table and its stats. No I/O."""
    n_total = raw.height
    cols = _numeric_columns(raw, path, columns, factors)
    dt_ns, tms, time_ok = _log_times(raw, fmt, path, columns)
    df = pl.DataFrame(cols).with_columns(
        log_row=pl.int_range(n_total, dtype=pl.Int32),
        _time_ok=time_ok,
        _dt_ns=dt_ns,
        _tms_ns=(tms * 1e6).round().cast(pl.Int64, strict=False)
        if tms is not None
        else pl.lit(None, pl.Int64),
    )
    df = df.with_columns(_reason=_drop_reason(role))
    dropped = {r: 0 for r in DROP_REASONS}
    for r, n in df["_reason"].drop_nulls().value_counts().iter_rows():
        dropped[r] = int(n)
    kept = df.filter(pl.col("_reason").is_null())

    stats: dict = {"format": fmt, "rows": n_total}
    stats["units"] = "imperial" if factors.get("alt_m") == FEET_TO_M else "metric"
    kept = _with_utc(kept, fmt, stats)

    t = kept["t_utc_ns"].to_numpy()
    stats["non_monotonic_rows"] = int((np.diff(t) < 0).sum()) if len(t) > 1 else 0
    kept = kept.sort("t_utc_ns", "log_row", maintain_order=True)
    first_of = kept.select(pl.col("t_utc_ns").is_first_distinct()).to_series()
    dropped["duplicate_time"] = int((~first_of).sum())
    kept = kept.filter(first_of)
    kept = kept.with_columns(yaw_deg=pl.col("yaw_deg").mod(360.0))
    table = kept.select(OUTPUT_COLUMNS)
    stats["rows_kept"] = table.height
    stats["dropped"] = dropped
    stats["rows_dropped"] = int(sum(dropped.values()))
    stats["t_first_utc_ns"] = int(t.min()) if len(t) else None
    stats["t_last_utc_ns"] = int(t.max()) if len(t) else None
    stats["pitch_roll_logged"] = "pitch_deg" in columns and "roll_deg" in columns
    return table, stats


def _decode(path: Path, data: bytes) -> str:
    """The file as text (UTF-8, BOM accepted); a binary or mis-encoded file is a domain error."""
    if b"\x00" in data[:65536]:
        raise FlightLogError(
            f"{path}: holds NUL bytes: a binary file, not a CSV flight log (every *.csv in a "
            "drone's log folder is read as its export; move other files out)"
        )
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise FlightLogError(
            f"{path}: line {line}: byte 0x{data[exc.start]:02x} at offset {exc.start} is not "
            "UTF-8: not a text CSV export (binary, or saved in another encoding: re-export "
            "or save it as UTF-8)"
        ) from None


def _cut_ragged_last_row(text: str, n_fields: int) -> tuple[str, int]:
    """Drop a last row with fewer fields than the header (a log cut mid-row, with or without
    a final newline); returns the text and the number of rows dropped (0 or 1)."""
    body = text.rstrip("\r\n")
    start = max(body.rfind("\n"), body.rfind("\r")) + 1
    if not body or start == 0:  # empty, or the header itself is the last line
        return text, 0
    last = next(csv.reader([body[start:]]), [])
    if len(last) < n_fields:
        return text[:start], 1
    return text, 0


def read_flightlog(path: str | Path, fmt: str, role: str = "host") -> FlightLog:
    """Read one CSV export (``fmt`` airdata or dji-log-parser); see the module doc.

    ``role`` host requires the heading; a target needs only time and position. A last row
    cut mid-way (a log whose copy was interrupted) is dropped and counted as
    ``truncated_last_row``; a header-only file gives an empty table (``stats["rows"]`` 0:
    the caller warns, or refuses it for the host).
    """
    path = Path(path)
    if fmt not in FORMATS:
        raise FlightLogError(
            f"{path}: unknown flight-log format {fmt!r}; expected one of {list(FORMATS)}"
        )
    text = _decode(path, path.read_bytes())
    headers = next(csv.reader(io.StringIO(text)), None)
    if not headers:
        raise FlightLogError(f"{path}: empty file; expected a {fmt!r} CSV with a header row")
    columns, factors = _match_columns(headers, fmt, path, role)
    text, cut = _cut_ragged_last_row(text, len(headers))
    index = {h: i for i, h in reversed(list(enumerate(headers)))}
    try:
        raw = pl.read_csv(
            io.BytesIO(text.encode("utf-8")),
            infer_schema=False,
            columns=[index[h] for h in columns.values()],
            new_columns=None,
            truncate_ragged_lines=False,
        )
    except pl.exceptions.PolarsError as exc:
        raise FlightLogError(f"{path}: unreadable CSV: {exc}") from None
    # Columns come back in file order: rename them by header back to canonical names.
    rename = {h: c for c, h in columns.items()}
    raw = raw.rename(
        {h: rename[h.lstrip("\ufeff")] if h.lstrip("\ufeff") in rename else h for h in raw.columns}
    )
    table, stats = normalise(raw, fmt, path, columns, factors, role)
    if cut:
        stats["rows"] += cut
        stats["dropped"]["truncated_last_row"] = cut
        stats["rows_dropped"] += cut
    return FlightLog(path=path, format=fmt, table=table, stats=stats)
