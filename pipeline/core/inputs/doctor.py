"""The campaign doctor: read a campaign without running the pipeline and say what is wrong.

``examine(campaign_dir)`` checks, in order: ``campaign.yaml`` (scaffold placeholders left,
schema); the folders; every radar recording (duration, frames, returns, topic, the layout
found and the mapping used, timestamps); every drone's logs (format, units, time span, rate,
dropped rows by reason; a header-only log, a drone without logs); the overlap of every
recording with each drone's logs; the label and region files (the clock offsets the sync
stage would estimate: pipeline.core.labelling.doctor_offsets, kept apart so that ingest, which runs
these checks, does not depend on the sync code). Each finding is ``ok``,
``warning`` or ``error``. ``preflight`` runs the same checks except reading the recordings
(ingest reads them itself, through the same reader and with the same messages) and raises
``CampaignError`` with the doctor's message on any error: a bad campaign fails at the start
of ``ingest``. ``scaffold`` writes a first ``campaign.yaml`` for a folder of recordings and
logs. The command line is ``python -m pipeline.tools.doctor``.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base.names import name_problem
from pipeline.core.base.schema import CLASS_NAMES
from pipeline.core.base.yaml_safe import YamlError, load_yaml
from pipeline.core.inputs.campaign import Campaign, CampaignError, load_campaign
from pipeline.core.inputs.flightlog import (
    FORMATS,
    FlightLog,
    FlightLogError,
    _match_columns,
    read_flightlog,
)
from pipeline.core.inputs.label_files import (
    LabelFileError,
    RegionError,
    parse_manual_labels,
    read_label_csv,
)
from pipeline.core.inputs.radar_layouts import PRESETS, fitting_presets, suggest
from pipeline.core.inputs.radar_mcap import (
    DEFAULT_MAX_STAMP_SKEW_S,
    POINTCLOUD2,
    RadarFileError,
    RadarRecording,
    read_radar_mcap,
)

PLACEHOLDER = "FILL_ME"
LEVELS = ("ok", "warning", "error")
NS = 1_000_000_000


@dataclass
class Finding:
    level: str  # ok | warning | error
    where: str  # a file, or a campaign.yaml key
    message: str

    def line(self) -> str:
        return f"[{self.level.upper():7s}] {self.where}: {self.message}"


@dataclass
class Examination:
    """What the doctor found; ``logs`` and ``recordings`` keep the parsed data for reuse."""

    campaign_dir: Path
    findings: list[Finding] = field(default_factory=list)
    campaign: Campaign | None = None
    recording_info: dict[str, dict] = field(default_factory=dict)
    log_info: dict[str, dict[str, dict]] = field(default_factory=dict)
    overlaps: dict[str, dict[str, float]] = field(default_factory=dict)
    offsets: dict | None = None
    labels: dict[str, dict] = field(default_factory=dict)
    regions: dict[str, int] = field(default_factory=dict)
    logs: dict[str, list[FlightLog]] = field(default_factory=dict)
    recordings: dict[str, RadarRecording] = field(default_factory=dict)

    def add(self, level: str, where, message: str) -> None:
        self.findings.append(Finding(level, str(where), message))

    @property
    def errors(self) -> list[Finding]:
        return [f for f in self.findings if f.level == "error"]

    @property
    def warnings(self) -> list[Finding]:
        return [f for f in self.findings if f.level == "warning"]

    def to_json(self) -> dict:
        return {
            "campaign": str(self.campaign_dir),
            "status": "error" if self.errors else ("warning" if self.warnings else "ok"),
            "counts": {lv: sum(f.level == lv for f in self.findings) for lv in LEVELS},
            "findings": [f.__dict__ for f in self.findings],
            "recordings": self.recording_info,
            "logs": self.log_info,
            "overlap_s": self.overlaps,
            "offsets": self.offsets,
            "labels": self.labels,
            "regions": self.regions,
        }

    def render(self) -> str:
        """One page of text for a person."""
        out = [f"campaign doctor: {self.campaign_dir}"]
        c = self.campaign
        if c is not None:
            r = c.radar
            out.append(
                f"  radar topic {r.topic}, preset {r.preset or '-'}, fields {r.fields or '-'}, "
                f"power_kind {r.effective_power_kind}, doppler_sign {r.doppler_sign:+d}, "
                f"stamp {r.stamp}"
            )
        if self.recording_info:
            out.append("recordings:")
            for name, i in self.recording_info.items():
                out.append(
                    f"  {name}: {i['duration_s']:.1f} s, {i['frames']} frames, {i['returns']} "
                    f"returns, topic {i['topic']}, preset {i['mapping']['preset'] or '-'}, "
                    f"mapping {i['mapping']['fields']}, power_kind {i['mapping']['power_kind']}"
                )
                for lay in i["layouts"]:
                    out.append(
                        f"    layout point_step {lay['point_step']} ({lay['frames']} frames): "
                        + " ".join(lay["fields"])
                    )
        if self.log_info:
            out.append("flight logs:")
            for drone, logs in self.log_info.items():
                for f, s in logs.items():
                    dropped = {k: v for k, v in s.get("dropped", {}).items() if v}
                    out.append(
                        f"  {drone}/{f}: {s['format']}, {s.get('units', '-')}, "
                        f"{s['rows_kept']}/{s['rows']} rows kept, {s['span']}, "
                        f"{s['rate_hz']} Hz, dropped {dropped or 'none'}"
                    )
        if self.overlaps:
            out.append("overlap of each recording with each drone's logs (s):")
            for rec, per in self.overlaps.items():
                out.append(f"  {rec}: " + ", ".join(f"{d} {v:.1f}" for d, v in per.items()))
        if self.offsets is not None:
            out.append("clock offsets the sync stage would estimate (s, UTC = log + offset):")
            for d, info in self.offsets.items():
                est = info.get("estimate", {})
                out.append(
                    f"  {d}: configured {info.get('configured_s')}, estimate "
                    f"{est.get('offset_s')} ({est.get('reason', 'ok')})"
                )
        if self.labels or self.regions:
            out.append(
                f"labels: {len(self.labels)} file(s) "
                f"({sum(v['labelled'] for v in self.labels.values())} points); "
                f"regions: {sum(self.regions.values())} feature(s) in {len(self.regions)} file(s)"
            )
        out.append("findings:")
        order = {"error": 0, "warning": 1, "ok": 2}
        out += ["  " + f.line() for f in sorted(self.findings, key=lambda f: order[f.level])]
        e, w = len(self.errors), len(self.warnings)
        out.append(f"{e} error(s), {w} warning(s)" + (": fix the errors first" if e else ""))
        return "\n".join(out)


# ---------------------------------------------------------------- checks


def _placeholders(raw, prefix: str = "") -> list[str]:
    if isinstance(raw, dict):
        return [k for key, v in raw.items() for k in _placeholders(v, f"{prefix}{key}.")]
    if isinstance(raw, list):
        return [k for i, v in enumerate(raw) for k in _placeholders(v, f"{prefix}{i}.")]
    return [prefix.rstrip(".")] if isinstance(raw, str) and PLACEHOLDER in raw else []


def check_campaign_yaml(ex: Examination) -> None:
    path = ex.campaign_dir / "campaign.yaml"
    if path.is_file():
        try:
            raw = load_yaml(path)
        except YamlError:
            raw = None  # load_campaign gives the message
        left = _placeholders(raw) if isinstance(raw, dict) else []
        if left:
            ex.add(
                "error",
                path,
                f"key(s) {left} still hold the scaffold's placeholder {PLACEHOLDER}: fill them in",
            )
            return
    try:
        ex.campaign = load_campaign(ex.campaign_dir)
    except CampaignError as exc:
        ex.add("error", path, str(exc).removeprefix(f"{path}: "))
        return
    ex.add("ok", path, f"valid ({len(ex.campaign.drones)} drones, host {ex.campaign.host})")


def _mcaps(ex: Examination) -> list[Path]:
    radar_dir = ex.campaign_dir / "radar"
    mcaps, found = [], sorted(radar_dir.glob("*.mcap"))
    for p in found:
        problem = name_problem(p.stem)
        if problem:  # it would become a stage and file name that readers skip or misplace
            ex.add("error", p, f"recording name {p.stem!r} {problem}: rename the file")
        else:
            mcaps.append(p)
    if not found:
        ex.add("error", radar_dir, "no *.mcap recordings (DATA_FORMATS.md: radar/<recording>.mcap)")
    return mcaps


def check_recordings(ex: Examination, max_stamp_skew_s: float) -> None:
    """Read every recording as ingest will (the same reader, the same errors)."""
    radar = ex.campaign.radar
    for path in _mcaps(ex):
        try:
            rec = read_radar_mcap(path, radar.topic, radar, max_stamp_skew_s=max_stamp_skew_s)
        except RadarFileError as exc:
            ex.add("error", path, str(exc).removeprefix(f"{path}: "))
            continue
        ex.recordings[path.stem] = rec
        st = rec.stamp_ns
        dur = float((st.max() - st.min()) / NS) if len(st) else 0.0
        ex.recording_info[path.stem] = {
            "file": path.name,
            "topic": radar.topic,
            "duration_s": round(dur, 3),
            "frames": int(len(st)),
            "returns": int(rec.n_points.sum()),
            "stamp_first_ns": int(st.min()) if len(st) else None,
            "stamp_last_ns": int(st.max()) if len(st) else None,
            "layouts": rec.layouts_found,
            "mapping": rec.mapping,
        }
        if not len(st):
            ex.add("warning", path, f"no messages on {radar.topic}: the recording is empty")
        else:
            ex.add(
                "ok",
                path,
                f"{len(st)} frames, {int(rec.n_points.sum())} returns, {dur:.1f} s, "
                f"fields {rec.mapping['fields']}",
            )


def _span(t0, t1) -> str:
    if t0 is None:
        return "no rows"
    a = str(np.datetime64(int(t0), "ns").astype("datetime64[ms]"))
    b = str(np.datetime64(int(t1), "ns").astype("datetime64[ms]"))
    return f"{a}Z .. {b}Z"


def check_logs(ex: Examination) -> None:
    """Read every declared drone's logs (kept in ``ex.logs`` for ingest)."""
    c = ex.campaign
    root = ex.campaign_dir / "flightlogs"
    for drone, spec in c.drones.items():
        folder = root / drone
        files = sorted(folder.glob("*.csv"))
        ex.logs[drone] = []
        ex.log_info[drone] = {}
        if not files:
            level = "error" if spec.role == "host" else "warning"
            why = "the host's poses place every return" if spec.role == "host" else "no poses"
            ex.add(
                level, folder, f"declared drone {drone!r} ({spec.role}) has no *.csv logs: {why}"
            )
            continue
        for f in files:
            try:
                log = read_flightlog(f, spec.format, spec.role)
            except FlightLogError as exc:
                ex.add("error", f, str(exc).removeprefix(f"{f}: "))
                continue
            s = log.stats
            ex.logs[drone].append(log)
            t0, t1 = s["t_first_utc_ns"], s["t_last_utc_ns"]
            span_s = (t1 - t0) / NS if t0 is not None else 0.0
            ex.log_info[drone][f.name] = {
                **s,
                "span": _span(t0, t1),
                "span_s": round(span_s, 3),
                "rate_hz": round((s["rows_kept"] - 1) / span_s, 2) if span_s > 0 else None,
            }
            if s["rows"] == 0:
                level = "error" if spec.role == "host" else "warning"
                ex.add(level, f, f"header-only log: no data rows ({spec.role} {drone!r})")
            elif s["rows_kept"] == 0:
                level = "error" if spec.role == "host" else "warning"
                ex.add(level, f, f"no row kept of {s['rows']}: dropped {s['dropped']}")
            else:
                dropped = {k: v for k, v in s["dropped"].items() if v}
                ex.add(
                    "ok",
                    f,
                    f"{spec.format}, {s['rows_kept']}/{s['rows']} rows kept"
                    + (f", dropped {dropped}" if dropped else ""),
                )
            if s["dropped"].get("truncated_last_row"):
                ex.add("warning", f, "the last row is cut mid-way (dropped): an interrupted copy?")
            if spec.role == "host" and s["rows_kept"] and not s["pitch_roll_logged"]:
                ex.add("warning", f, "the host log has no pitch/roll: sync assumes level flight")
    if root.is_dir():
        extra = sorted(p.name for p in root.iterdir() if p.is_dir() and p.name not in c.drones)
        for name in extra:
            ex.add("warning", root / name, "log folder of a drone not declared in campaign.yaml")


def check_overlaps(ex: Examination) -> None:
    c = ex.campaign
    radar_off = c.radar.clock_offset_s
    for name, info in ex.recording_info.items():
        if info["stamp_first_ns"] is None:
            continue
        a = info["stamp_first_ns"] / NS + radar_off
        b = info["stamp_last_ns"] / NS + radar_off
        per = {}
        for drone, logs in ex.logs.items():
            off = c.drones[drone].clock_offset_s
            tot = 0.0
            for log in logs:
                s = log.stats
                if s["t_first_utc_ns"] is None:
                    continue
                lo, hi = s["t_first_utc_ns"] / NS + off, s["t_last_utc_ns"] / NS + off
                tot += max(0.0, min(b, hi) - max(a, lo))
            per[drone] = round(tot, 3)
            if tot == 0.0 and drone == c.host and ex.logs.get(drone):
                ex.add(
                    "error",
                    ex.campaign_dir / "radar" / info["file"],
                    f"no overlap with the host {drone!r}'s logs: its returns get no pose "
                    "(check the log dates and clock_offset_s)",
                )
        ex.overlaps[name] = per
    for drone, logs in ex.logs.items():
        if drone != c.host and logs and ex.overlaps:
            if all(per.get(drone, 0.0) == 0.0 for per in ex.overlaps.values()):
                ex.add(
                    "warning",
                    ex.campaign_dir / "flightlogs" / drone,
                    f"target {drone!r}'s logs overlap no recording: it gets no auto labels "
                    "(check the log dates and clock_offset_s)",
                )


def check_labels(ex: Examination) -> None:
    recordings = {p.stem for p in (ex.campaign_dir / "radar").glob("*.mcap")}
    for path in sorted((ex.campaign_dir / "labels").glob("*.csv")):
        try:
            raw = read_label_csv(path)
            _, stats = parse_manual_labels(raw, path.stem, str(path))
        except LabelFileError as exc:
            ex.add("error", path, str(exc).removeprefix(f"{path}: "))
            continue
        if path.stem not in recordings:
            ex.add(
                "error",
                path,
                f"no recording radar/{path.stem}.mcap (the file stem must be the MCAP stem)",
            )
            continue
        ex.labels[path.stem] = stats
        ex.add("ok", path, f"{stats['labelled']} labelled points")
    for path in sorted((ex.campaign_dir / "regions").glob("*.geojson")):
        try:
            regions = load_regions_file(path)
        except RegionError as exc:
            ex.add("error", path, str(exc).removeprefix(f"{path}: "))
            continue
        ex.regions[path.name] = len(regions)
        ex.add("ok", path, f"{len(regions)} region feature(s)")
    check_box_files(ex, recordings)


def check_box_files(ex: Examination, recordings: set[str]) -> None:
    """labels/<recording>.boxes.yaml as merge_labels reads them (pipeline.core.inputs.boxes), each
    box's interval against its recording's span (a box outside it labels nothing)."""
    from pipeline.core.inputs.boxes import BoxFileError, box_files, load_boxes

    off = ex.campaign.radar.clock_offset_s
    for rec, path in box_files(ex.campaign_dir).items():
        try:
            boxes = load_boxes(path)
        except BoxFileError as exc:
            ex.add("error", path, str(exc).removeprefix(f"{path}: "))
            continue
        if rec not in recordings:
            ex.add(
                "error",
                path,
                f"no recording radar/{rec}.mcap (the file is labels/<MCAP stem>.boxes.yaml)",
            )
            continue
        info = ex.recording_info.get(rec)
        if info and info["stamp_first_ns"] is not None:
            a = info["stamp_first_ns"] + int(round(off * NS))
            b = info["stamp_last_ns"] + int(round(off * NS))
            for box in boxes:
                if box.t_end_ns < a or box.t_start_ns > b:
                    ex.add(
                        "warning",
                        path,
                        f"box {box.index}{f' ({box.name})' if box.name else ''}: "
                        f"{_span(box.t_start_ns, box.t_end_ns)} lies outside the recording "
                        f"({_span(a, b)} UTC): it labels no return; check t_start / t_end "
                        "and their zone (UTC, `Z`)",
                    )
        ex.add("ok", path, f"{len(boxes)} box(es)")


def load_regions_file(path: Path):
    from pipeline.core.inputs.label_files import parse_regions

    try:
        doc = json.loads(path.read_text(encoding="utf-8-sig"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RegionError(f"{path}: not valid JSON: {exc}") from None
    return parse_regions(doc, str(path))


def examine(
    campaign_dir: str | Path,
    *,
    max_stamp_skew_s: float = DEFAULT_MAX_STAMP_SKEW_S,
    read_recordings: bool = True,
) -> Examination:
    """Every check (the clock offsets: pipeline.core.labelling.doctor_offsets.estimate_offsets)."""
    ex = Examination(Path(campaign_dir))
    if not ex.campaign_dir.is_dir():
        ex.add("error", ex.campaign_dir, "no such campaign folder")
        return ex
    check_campaign_yaml(ex)
    if ex.campaign is None:
        return ex
    if read_recordings:
        check_recordings(ex, max_stamp_skew_s)
    else:
        _mcaps(ex)
    check_logs(ex)
    check_overlaps(ex)
    check_plausibility(ex)
    check_labels(ex)
    return ex


def preflight(campaign_dir: str | Path) -> Examination:
    """The doctor's checks that come before reading the recordings; raises on any error."""
    ex = examine(campaign_dir, read_recordings=False)
    if ex.errors:
        lines = "\n  ".join(f.line() for f in ex.errors)
        raise CampaignError(
            f"{campaign_dir}: the campaign doctor found {len(ex.errors)} error(s) "
            f"(`python -m pipeline.tools.doctor {campaign_dir}` prints the whole page):\n  {lines}"
        )
    return ex


# ---------------------------------------------------------------- scaffold


def probe_mcap(path: Path) -> dict[str, list[str]]:
    """PointCloud2 topics of one MCAP and the field names of each topic's first message."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list[str]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        topics = [
            ch.topic
            for ch in (summary.channels.values() if summary else [])
            if summary.schemas.get(ch.schema_id) is not None
            and summary.schemas[ch.schema_id].name in (POINTCLOUD2, "sensor_msgs/PointCloud2")
        ]
        for topic in topics:
            for _, _, _, msg in reader.iter_decoded_messages(topics=[topic]):
                out[topic] = [f.name for f in msg.fields]
                break
            else:
                out[topic] = []
    return out


def detect_log_format(path: Path) -> str | None:
    import csv

    try:
        head = path.read_bytes()[:65536].decode("utf-8-sig", errors="replace")
    except OSError:
        return None
    headers = next(csv.reader(io.StringIO(head)), [])
    for fmt in FORMATS:
        try:
            _match_columns(headers, fmt, path, role="target")
        except FlightLogError:
            continue
        return fmt
    return None


def scaffold(campaign_dir: str | Path, force: bool = False) -> tuple[Path, list[str]]:
    """Write ``campaign.yaml`` for a folder with radar/*.mcap and flightlogs/<drone>/*.csv.

    Returns the file and the notes printed for the user. Topic and preset come from the
    recordings, each log folder's format from its headers; what cannot be detected (ground
    station, roles, classes, sizes) is the placeholder FILL_ME, which the doctor refuses.
    """
    root = Path(campaign_dir)
    out = root / "campaign.yaml"
    if out.exists() and not force:
        raise CampaignError(f"{out}: exists; not overwritten (pass --force to replace it)")
    notes: list[str] = []
    mcaps = sorted((root / "radar").glob("*.mcap"))
    if not mcaps:
        raise CampaignError(f"{root / 'radar'}: no *.mcap recordings to scaffold from")
    topics: dict[str, list[str]] = {}
    for m in mcaps:
        try:
            for t, names in probe_mcap(m).items():
                topics.setdefault(t, names)
        except Exception as exc:  # noqa: BLE001 - a broken file is the doctor's to report
            notes.append(f"{m}: not readable ({type(exc).__name__}); the doctor will say more")
    if not topics:
        raise CampaignError(f"{root / 'radar'}: no sensor_msgs/msg/PointCloud2 topic found")
    topic = next((t for t, n in topics.items() if fitting_presets(set(n))), next(iter(topics)))
    names = topics[topic]
    fit = fitting_presets(set(names))
    radar_lines = [f"  topic: {topic}"]
    if len(topics) > 1:
        radar_lines[0] += f"   # other PointCloud2 topics: {sorted(set(topics) - {topic})}"
    if fit:
        radar_lines.append(f"  preset: {fit[0]}   # {PRESETS[fit[0]].radar}")
        notes.append(f"radar: topic {topic}, preset {fit[0]} (fields {names})")
    else:
        radar_lines.append(f"  # fields present: {names}; {suggest(names)}")
        radar_lines.append(f"  fields: {{doppler: {PLACEHOLDER}, power: {PLACEHOLDER}}}")
        notes.append(f"radar: topic {topic}; no preset fits fields {names}: map them by hand")
    radar_lines += [
        "  # power_kind: power_db   # power_db | rcs_dbsm | snr_db (default: the preset's)",
        "  doppler_sign: 1          # -1 where the driver's positive Doppler means approaching",
        "  stamp: header            # header | log_time (where each frame's time comes from)",
        "  mount: {yaw_deg: 0.0, pitch_deg: 0.0, roll_deg: 0.0}",
        "  clock_offset_s: 0.0",
    ]
    drone_lines = []
    logs_root = root / "flightlogs"
    folders = sorted(p for p in logs_root.iterdir() if p.is_dir()) if logs_root.is_dir() else []
    if not folders:
        notes.append(f"{logs_root}: no drone folders; add flightlogs/<drone>/*.csv")
    for folder in folders:
        files = sorted(folder.glob("*.csv"))
        fmts = {detect_log_format(f) for f in files}
        fmts.discard(None)
        fmt = sorted(fmts)[0] if fmts else PLACEHOLDER
        if len(fmts) > 1:
            notes.append(f"{folder}: logs of several formats {sorted(fmts)}; one per drone")
        drone_lines += [
            f"  {folder.name}:",
            f"    role: {PLACEHOLDER}        # host (carries the radar; exactly one) | target",
            f"    format: {fmt}" + ("" if fmts else "   # airdata | dji-log-parser"),
            "    clock_offset_s: 0.0",
            f"    class: {PLACEHOLDER}   # targets only: {', '.join(CLASS_NAMES)}; delete for host",
            f"    dims_m: {{l: {PLACEHOLDER}, w: {PLACEHOLDER}, h: {PLACEHOLDER}}}  # targets only",
        ]
        notes.append(f"drone {folder.name}: {len(files)} log(s), format {fmt}")
    text = "\n".join(
        [
            f"# campaign.yaml scaffolded by `python -m pipeline.tools.doctor --init {root}`.",
            f"# Replace every {PLACEHOLDER}, then run `python -m pipeline.tools.doctor {root}`.",
            f"name: {root.resolve().name}",
            "ground_station:   # the radar's position (WGS84), altitude per altitude_datum",
            f"  lat_deg: {PLACEHOLDER}",
            f"  lon_deg: {PLACEHOLDER}",
            f"  alt_m: {PLACEHOLDER}",
            "altitude_datum: msl",
            "radar:",
            *radar_lines,
            "drones:" + ("" if drone_lines else " {}"),
            *drone_lines,
            "",
        ]
    )
    out.write_text(text)
    return out, notes


# ---------------------------------------------------------------- plausibility

# Limits of what a drone's flight log can say (DJI M300 RTK: 23 m/s, 7 000 m service ceiling;
# the legal and DJI default height limit is 120-500 m above take-off).
MAX_SPEED_MPS = 35.0  # faster between two rows: a GPS jump, or rows of two flights mixed
MAX_VSPEED_MPS = 20.0
JUMP_ERROR_M = 1000.0  # one jump this long places returns far away: an error, not a glitch
CEILING_MSL_M = 7000.0
MAX_HEIGHT_ABOVE_STATION_M = 500.0
LOWEST_LAND_M = -430.0  # the Dead Sea shore: nothing flies below it
BELOW_STATION_WARN_M = 100.0
FAR_WARN_M = 1000.0  # a ground station this far from every flight-log position
FAR_ERROR_M = 20_000.0
SWAP_KM = 20.0  # a log this far from the station that swapped lat/lon would bring near
SAME_TRACK_M = 2.0  # a target whose median distance to the host is below this is the host
FEET_TOL_M = 30.0
EARTH_R_M = 6_371_000.0


def _dist_m(lat1, lon1, lat2, lon2) -> np.ndarray:
    """Great-circle distance (haversine), metres."""
    p1, p2 = np.radians(lat1), np.radians(lat2)
    dp, dl = p2 - p1, np.radians(np.asarray(lon2) - np.asarray(lon1))
    a = np.sin(dp / 2) ** 2 + np.cos(p1) * np.cos(p2) * np.sin(dl / 2) ** 2
    return 2 * EARTH_R_M * np.arcsin(np.sqrt(np.clip(a, 0.0, 1.0)))


def _row(log: FlightLog, i: int) -> str:
    r = int(log.table["log_row"][int(i)])
    return f"data row {r} (line {r + 2})"


def _arr(log: FlightLog, col: str) -> np.ndarray:
    return log.table[col].cast(pl.Float64).fill_null(np.nan).to_numpy()


def _takeoff_alt(log: FlightLog) -> float | None:
    """The log's take-off altitude: median of altitude - height above take-off."""
    alt, hgt = _arr(log, "alt_m"), _arr(log, "height_m")
    ok = np.isfinite(alt) & np.isfinite(hgt)
    return float(np.median(alt[ok] - hgt[ok])) if ok.sum() >= 3 else None


def _looks_like_feet(value_m: float, reference_m: float) -> bool:
    """`value_m` is a figure in feet read as metres, where the truth is near `reference_m`."""
    off = abs(value_m - reference_m)
    off_ft = abs(value_m * 0.3048 - reference_m)
    return off > 50.0 and off_ft < max(FEET_TOL_M, 0.1 * abs(reference_m)) and off > 3 * off_ft


def ground_known(takeoffs: dict, logs: list, host: str) -> bool:
    return any(takeoffs[k] is not None for k, (d, _) in enumerate(logs) if d == host)


def check_plausibility(ex: Examination) -> None:
    """Altitudes in feet, a ground station far from the flights, swapped latitude and longitude,
    a target log that is the host's, jumps faster than a drone flies, altitudes below any
    terrain or above the ceiling. Each finding names the file, the row and the likely fix."""
    logs = [(d, log) for d, ls in ex.logs.items() for log in ls if log.table.height]
    if not logs:
        return
    swapped = _check_swapped(ex, logs)
    feet = _check_feet_slope(ex, logs)
    feet, feet_logs = _check_feet_levels(ex, logs, feet)
    _check_station_near_flights(ex, logs, swapped)
    for k, (_, log) in enumerate(logs):
        _check_jumps(ex, log)
        if not (feet or k in feet_logs):
            _check_altitudes(ex, log)
    _check_targets_are_not_the_host(ex, logs)


def _check_swapped(ex: Examination, logs) -> dict[int, str]:
    """Latitude and longitude swapped, in the ground station (every log far from it and near
    it swapped) or in a log; returns the swapped logs (index -> why)."""
    gs = ex.campaign.ground_station
    swapped: dict[int, str] = {}
    for k, (_, log) in enumerate(logs):
        lat, lon = _arr(log, "lat_deg"), _arr(log, "lon_deg")
        mlat, mlon = float(np.median(lat)), float(np.median(lon))
        d = float(_dist_m(gs.lat_deg, gs.lon_deg, mlat, mlon))
        d_sw = float(_dist_m(gs.lat_deg, gs.lon_deg, mlon, mlat))
        if d > SWAP_KM * 1000 and d_sw < SWAP_KM * 1000:
            swapped[k] = (
                f"lat {mlat:.5f}, lon {mlon:.5f} lies {d / 1000:.0f} km from the ground "
                f"station, swapped {d_sw:.0f} m"
            )
    if len(logs) > 1 and len(swapped) == len(logs):  # every log: the station is swapped
        ex.add(
            "error",
            f"{ex.campaign_dir / 'campaign.yaml'} ground_station",
            f"latitude and longitude look swapped: every flight log lies far from lat_deg "
            f"{gs.lat_deg:g}, lon_deg {gs.lon_deg:g} and near it swapped ({swapped[0]} in "
            f"{logs[0][1].path.name}): swap ground_station lat_deg and lon_deg",
        )
    else:
        for k, why in swapped.items():
            log = logs[k][1]
            ex.add(
                "error",
                log.path,
                f"latitude and longitude look swapped ({_row(log, 0)} on: {why}): swap the "
                "two columns of this log",
            )
    return swapped


def _check_feet_slope(ex: Examination, logs) -> bool:
    """A log's altitude or height above take-off in feet: altitude grows 1/0.3048 (or 0.3048)
    m per metre of height. True when one is."""
    feet = False
    for _, log in logs:
        alt, hgt = _arr(log, "alt_m"), _arr(log, "height_m")
        ok = np.isfinite(alt) & np.isfinite(hgt)
        if ok.sum() >= 10 and np.ptp(hgt[ok]) > 10.0:
            slope = float(np.polyfit(hgt[ok], alt[ok], 1)[0])
            for col, want in (("altitude", 1 / 0.3048), ("height above take-off", 0.3048)):
                if abs(slope - want) < 0.15 * want:
                    feet = True
                    ex.add(
                        "error",
                        log.path,
                        f"the {col} looks like feet read as metres: altitude grows {slope:.2f} "
                        f"m per metre of height ({_row(log, 0)} on); export the log in metric "
                        "units, or name the unit in its header (`(feet)`, DATA_FORMATS.md)",
                    )
    return feet


def _check_feet_levels(ex: Examination, logs, feet: bool) -> tuple[bool, set[int]]:
    """The ground station's altitude in feet against the host's ground level, else a log's
    ground level in feet against the station's; returns whether any is in feet (``feet``
    included) and the logs that are."""
    c = ex.campaign
    gs = c.ground_station
    takeoffs = {k: _takeoff_alt(log) for k, (_, log) in enumerate(logs)}

    def level_of(k: int, drone: str, log: FlightLog) -> float | None:
        """The log's ground level: its take-off altitude, else the host's lowest altitude."""
        if takeoffs[k] is not None:
            return takeoffs[k]
        return float(np.nanmin(_arr(log, "alt_m"))) if drone == c.host else None

    levels = {k: level_of(k, d, log) for k, (d, log) in enumerate(logs)}
    host_levels = [v for k, v in levels.items() if v is not None and logs[k][0] == c.host]
    ref = float(np.median(host_levels)) if host_levels else None
    feet_logs: set[int] = set()
    if not feet and ref is not None and _looks_like_feet(gs.alt_m, ref):
        feet = True
        what = (
            "the host's take-off altitude"
            if ground_known(takeoffs, logs, c.host)
            else ("the host's lowest logged altitude")
        )
        ex.add(
            "error",
            f"{ex.campaign_dir / 'campaign.yaml'} ground_station.alt_m",
            f"{gs.alt_m:g} looks like feet: {what} is {ref:.1f} m and {gs.alt_m:g} ft = "
            f"{gs.alt_m * 0.3048:.1f} m; write the altitude in metres (every height above the "
            "station and every region's heights depend on it)",
        )
    for k, (_, log) in enumerate(logs):
        if feet or levels[k] is None or not _looks_like_feet(levels[k], gs.alt_m):
            continue
        feet_logs.add(k)
        ex.add(
            "error",
            log.path,
            f"the altitudes look like feet read as metres: the log's ground level is "
            f"{levels[k]:.1f} ({levels[k] * 0.3048:.1f} m if feet) against the ground "
            f"station's {gs.alt_m:g} m ({_row(log, 0)} on); export the log in metric units or "
            "name the unit in its header (`(feet)`, DATA_FORMATS.md)",
        )
    return feet, feet_logs


def _check_station_near_flights(ex: Examination, logs, swapped: dict[int, str]) -> None:
    """The ground station far from every flight-log position (the swapped logs aside)."""
    gs = ex.campaign.ground_station
    best = None
    for k, (drone, log) in enumerate(logs):
        if k in swapped:
            continue
        d = _dist_m(gs.lat_deg, gs.lon_deg, _arr(log, "lat_deg"), _arr(log, "lon_deg"))
        i = int(np.nanargmin(d))
        if best is None or d[i] < best[0]:
            best = (float(d[i]), drone, log, i)
    if best is not None and best[0] > FAR_WARN_M:
        dist, drone, log, i = best
        ex.add(
            "error" if dist > FAR_ERROR_M else "warning",
            f"{ex.campaign_dir / 'campaign.yaml'} ground_station",
            f"{dist / 1000:.1f} km from the nearest flight-log position ({drone} "
            f"{log.path.name} {_row(log, i)}): the station is the origin of the ENU frame and "
            "of every height; check lat_deg / lon_deg (a typo, a swapped pair, the wrong site)",
        )


def _check_jumps(ex: Examination, log: FlightLog) -> None:
    """Position or altitude jumps faster than a drone flies."""
    t = log.table["t_utc_ns"].to_numpy().astype(np.float64) / NS
    if t.size < 2:
        return
    lat, lon, alt = _arr(log, "lat_deg"), _arr(log, "lon_deg"), _arr(log, "alt_m")
    dh = _dist_m(lat[:-1], lon[:-1], lat[1:], lon[1:])
    dt = np.maximum(np.diff(t), 0.1)
    fast = (dh / dt > MAX_SPEED_MPS) & (dh > 5.0)
    vfast = (np.abs(np.diff(alt)) / dt > MAX_VSPEED_MPS) & (np.abs(np.diff(alt)) > 5.0)
    if fast.any():
        i = int(np.argmax(fast))
        big = float(np.nanmax(np.where(fast, dh, 0.0)))
        ex.add(
            "error" if big > JUMP_ERROR_M else "warning",
            log.path,
            f"{int(fast.sum())} position jump(s) faster than {MAX_SPEED_MPS:g} m/s, the "
            f"first {dh[i]:.0f} m in {np.diff(t)[i]:.2f} s at {_row(log, i + 1)}, the "
            f"largest {big:.0f} m: remove the bad rows (GPS glitch, an edited or "
            "merged log)",
        )
    if vfast.any():
        i = int(np.argmax(vfast))
        ex.add(
            "warning",
            log.path,
            f"{int(vfast.sum())} altitude jump(s) faster than {MAX_VSPEED_MPS:g} m/s, "
            f"the first {np.diff(alt)[i]:+.0f} m at {_row(log, i + 1)}: remove the bad "
            "rows or check the altitude column",
        )


def _check_altitudes(ex: Examination, log: FlightLog) -> None:
    """Altitudes below any land or above the ceiling (errors), far below or above the ground
    station (warnings)."""
    c = ex.campaign
    alt = _arr(log, "alt_m")
    rel = alt - c.ground_station.alt_m
    checks = (
        ("error", alt < LOWEST_LAND_M, f"below {LOWEST_LAND_M:g} m, lower than any land"),
        (
            "warning",
            (alt >= LOWEST_LAND_M) & (rel < -BELOW_STATION_WARN_M),
            f"more than {BELOW_STATION_WARN_M:g} m below the ground station",
        ),
        ("error", alt > CEILING_MSL_M, f"above the drone's {CEILING_MSL_M:g} m ceiling"),
        (
            "warning",
            (alt <= CEILING_MSL_M) & (rel > MAX_HEIGHT_ABOVE_STATION_M),
            f"more than {MAX_HEIGHT_ABOVE_STATION_M:g} m above the ground station",
        ),
    )
    for level, bad, why in checks:
        if bad.any():
            i = int(np.argmax(bad))
            ex.add(
                level,
                log.path,
                f"{int(bad.sum())} row(s) with an altitude {why}, the first {alt[i]:.1f} m "
                f"at {_row(log, i)}: check the altitude column and its datum "
                f"(altitude_datum {c.altitude_datum}), the units, and ground_station.alt_m",
            )


def _check_targets_are_not_the_host(ex: Examination, logs) -> None:
    c = ex.campaign
    host = [log for d, log in logs if d == c.host]
    if not host:
        return
    h_off = c.drones[c.host].clock_offset_s
    for drone, log in logs:
        if drone == c.host:
            continue
        off = c.drones[drone].clock_offset_s
        same = next((h for h in host if h.path.read_bytes() == log.path.read_bytes()), None)
        if same is not None:
            ex.add(
                "error",
                log.path,
                f"identical to the host's log {same.path}: target {drone!r} would fly where "
                "the radar is and get no GPS label; put the target's own log here",
            )
            continue
        t = log.table["t_utc_ns"].to_numpy().astype(np.float64) / NS + off
        for h in host:
            th = h.table["t_utc_ns"].to_numpy().astype(np.float64) / NS + h_off
            inside = (t >= th[0]) & (t <= th[-1])
            if inside.sum() < 5:
                continue
            ti = t[inside]
            hl = [np.interp(ti, th, _arr(h, col)) for col in ("lat_deg", "lon_deg", "alt_m")]
            tl = [_arr(log, col)[inside] for col in ("lat_deg", "lon_deg", "alt_m")]
            dh = _dist_m(hl[0], hl[1], tl[0], tl[1])
            d = np.sqrt(dh**2 + (hl[2] - tl[2]) ** 2)
            med = float(np.nanmedian(d))
            if med < SAME_TRACK_M:
                i = int(np.flatnonzero(inside)[0])
                ex.add(
                    "error",
                    log.path,
                    f"follows the host's track ({h.path.name}): median distance {med:.2f} m "
                    f"over {ti[-1] - ti[0]:.1f} s of overlap from {_row(log, i)}: the radar "
                    f"cannot see target {drone!r} where it is; is this the host's log copied "
                    "as the target's?",
                )
            elif (near := d < SAME_TRACK_M).sum() >= 10:
                i = int(np.flatnonzero(inside)[int(np.argmax(near))])
                ex.add(
                    "warning",
                    log.path,
                    f"within {SAME_TRACK_M:g} m of the host ({h.path.name}) for "
                    f"{int(near.sum())} of {near.size} overlapping rows, the first at "
                    f"{_row(log, i)}: part of the host's log in the target's, or a target "
                    "flying into the host? The radar sees nothing there; check both logs",
                )
