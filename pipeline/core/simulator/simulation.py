"""Simulate a whole campaign: scenes -> radar returns, flight logs, labels, regions, truth.

``simulate(params, out_dir)`` is the stage's work; the stage shell ``python -m
pipeline.stages.simulate``
reads params.yaml, validates everything first, then calls it.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np

from pipeline.core.base.files import begin_output, commit_output, write_json
from pipeline.core.base.geo import enu_to_geodetic
from pipeline.core.base.params import SimulateParams
from pipeline.core.base.progress import progress as progress_lines
from pipeline.core.base.schema import CLASS_NAMES
from pipeline.core.simulator import scenario as sc
from pipeline.core.simulator import writers
from pipeline.core.simulator.profiles import PROFILES, RecordingPlan, build_scene
from pipeline.core.simulator.radar import FramePoses, Radar, RadarModel, Returns, frame_poses
from pipeline.core.simulator.site import Site, parked_vehicles, site_for_number

TOPIC = "/radar/points"
CAMPAIGN_START = dt.datetime(2026, 6, 14, 9, 30, 0, tzinfo=dt.UTC)
GAP_S = 300.0  # between recordings: battery swap, re-positioning
M300_DIMS = {"l": 0.81, "w": 0.67, "h": 0.43}
# The region labeller's polygon for the circuit (in the runway frame, site.Site): the
# runway's length and the approach and climb-out beyond it, from 45 m short of the
# centreline to 28 m past it.
AIRPLANE_REGION = dict(
    along=(-1500.0, 1500.0),
    across=(-45.0, 28.0),
    min_height_m=-5.0,
    max_height_m=250.0,
    min_abs_doppler_mps=0.5,
)


class SimulateError(ValueError):
    """Bad simulate params (reported before anything is written)."""


def report_stat(x) -> float:
    """A summary statistic for simulation.json, rounded to 1e-6: its float64 inputs (ranges,
    powers) differ in the last bits between BLAS kernels (OpenBLAS picks one per CPU), the
    float32 values the files hold do not, and the file must be the same bytes on every CPU
    (measured: median power -19.96563842958425 here, -19.965638429584253 with the Sapphire
    Rapids kernel)."""
    return round(float(x), 6)


def check_params(p: SimulateParams) -> tuple[RecordingPlan, ...]:
    if p.profile not in PROFILES:
        raise SimulateError(
            f"simulate.profile: unknown profile {p.profile!r}; expected one of {sorted(PROFILES)}"
        )
    if not p.duration_scale > 0:
        raise SimulateError(f"simulate.duration_scale: must be > 0, got {p.duration_scale!r}")
    plans = PROFILES[p.profile]
    return plans


def _utc_ns(t: dt.datetime) -> int:
    return int(round(t.timestamp())) * 1_000_000_000


def _airdata_name(start_ns: int) -> str:
    t = dt.datetime.fromtimestamp(start_ns / 1e9, dt.UTC)
    d = t.day
    suf = "th" if 11 <= d <= 13 else {1: "st", 2: "nd", 3: "rd"}.get(d % 10, "th")
    h12 = t.hour % 12 or 12
    ampm = "AM" if t.hour < 12 else "PM"
    return (
        f"{t:%b}-{d}{suf}-{t.year}-{h12:02d}-{t.minute:02d}-{t.second:02d}{ampm}-Flight-Airdata.csv"
    )


def flight_log(
    track: sc.Track,
    rec_start_ns: int,
    t0: float,
    t1: float,
    rng: np.random.Generator,
    origin,
    clock_offset_s: float,
    battery0: float,
    site: Site,
    latency_range_s: tuple[float, float] = (0.0, 0.0),
) -> dict:
    """Airdata CSV columns of one flight: 10 Hz, RTK, compass noise, dropouts, pre-lock rows.

    The steps draw from `rng` in a fixed order (log times, latency, pose noise, lock, the
    columns' own noise, the pre-lock satellites): the simulated files depend on it."""
    t = _log_times(rng, t0, t1)
    # The logged fix lags the true position by an unknown, per-flight latency (GNSS solution
    # age plus OSD pipeline): the error the paper's epsilon margin absorbs.
    latency_s = float(rng.uniform(*latency_range_s))
    st = track.at(t - latency_s)
    pose = _logged_pose(st, t, rng, origin)
    lock = int(rng.integers(25, 45))  # rows before GPS lock
    cols = _airdata_columns(st, t, t0, pose, rng, rec_start_ns, clock_offset_s, battery0, site)
    cols.update(_airdata_constants(t.size, cols["voltage(v)"]))
    _before_gps_lock(cols, lock, rng)
    return cols, latency_s


def _log_times(rng: np.random.Generator, t0: float, t1: float) -> np.ndarray:
    """The log's sample times in [t0, t1), with a few short dropouts of the stream."""
    # DJI OSD frames come about every 100 ms but the intervals wander (90-110 ms), so the
    # sample phase drifts across each second: that is what lets a reader pin the sub-second
    # UTC from time(millisecond) and the whole-second datetime(utc) to a few ms. A fixed 100 ms
    # grid would leave up to 100 ms of ambiguity.
    steps = rng.uniform(0.09, 0.11, int((t1 - t0) / 0.09) + 2)
    t = t0 + np.concatenate([[0.0], np.cumsum(steps)])
    t = t[t < t1]
    n = t.size
    keep = np.ones(n, bool)
    for _ in range(int(rng.integers(0, 3))):
        a = int(rng.integers(int(n * 0.1), int(n * 0.95)))
        keep[a : a + int(rng.integers(2, 6))] = False
    return t[keep]


def _logged_pose(st: dict, t: np.ndarray, rng: np.random.Generator, origin) -> dict:
    """The pose the log records: RTK position noise, geodetic coordinates, compass heading
    (slow drift plus noise), pitch and roll."""
    e = st["e"] + 0.012 * rng.standard_normal(t.size)
    nn = st["n"] + 0.012 * rng.standard_normal(t.size)
    u = st["u"] + 0.02 * rng.standard_normal(t.size)
    lat, lon, alt = enu_to_geodetic(e, nn, u, origin)
    heading = np.mod(
        st["yaw"] + sc._noise_series(rng, t.size, 0.2, 3.0) + 0.08 * rng.standard_normal(t.size),
        360.0,
    )
    pitch = st["pitch"] + 0.08 * rng.standard_normal(t.size)
    roll = st["roll"] + 0.08 * rng.standard_normal(t.size)
    return {
        "u": u,
        "lat": lat,
        "lon": lon,
        "alt": alt,
        "heading": heading,
        "pitch": pitch,
        "roll": roll,
        "origin": origin,
    }


def _airdata_columns(
    st: dict,
    t: np.ndarray,
    t0: float,
    pose: dict,
    rng: np.random.Generator,
    rec_start_ns: int,
    clock_offset_s: float,
    battery0: float,
    site: Site,
) -> dict:
    """The columns that follow the flight: times on the log's own clock, position, motion,
    battery (draws the satellites, then the current)."""
    u, heading, origin = pose["u"], pose["heading"], pose["origin"]
    # the log's own clock: UTC = log clock + clock_offset_s
    utc_ns = rec_start_ns + np.round(t * 1e9).astype(np.int64)
    log_ns = utc_ns - int(round(clock_offset_s * 1e9))
    ms = np.round((t - t0) * 1000.0).astype(np.int64)
    secs = log_ns // 1_000_000_000
    dts = [dt.datetime.fromtimestamp(int(s), dt.UTC).strftime("%Y-%m-%d %H:%M:%S") for s in secs]
    takeoff_u = float(st["u"][0])
    height = u - takeoff_u
    ground = site.terrain_u(st["e"], st["n"])
    speed = np.sqrt(st["ve"] ** 2 + st["vn"] ** 2)
    dist = np.hypot(st["e"] - st["e"][0], st["n"] - st["n"][0])
    step = np.hypot(np.diff(st["e"], prepend=st["e"][0]), np.diff(st["n"], prepend=st["n"][0]))
    mileage = np.cumsum(step)
    frac = np.arange(t.size) / max(t.size - 1, 1)
    batt = np.round(battery0 - 35.0 * frac).astype(np.int64)
    volt = np.round(52.0 - 6.0 * frac, 2)
    return {
        "time(millisecond)": ms,
        "datetime(utc)": dts,
        "latitude": np.round(pose["lat"], 9),
        "longitude": np.round(pose["lon"], 9),
        "height_above_takeoff(meters)": np.round(height, 3),
        "height_above_ground_at_drone_location(meters)": np.round(u - ground, 2),
        "ground_elevation_at_drone_location(meters)": np.round(origin[2] + ground, 2),
        "altitude_above_seaLevel(meters)": np.round(pose["alt"], 3),
        "height_sonar(meters)": np.where(u - ground < 10, np.round(u - ground, 1), 0.0),
        "speed(m/s)": np.round(speed, 2),
        "distance(meters)": np.round(dist, 2),
        "mileage(meters)": np.round(mileage, 2),
        "satellites": rng.integers(22, 31, t.size),
        "gpslevel": np.full(t.size, 5),
        "voltage(v)": volt,
        "max_altitude(meters)": np.round(np.maximum.accumulate(height), 3),
        "max_ascent(meters)": np.round(np.maximum.accumulate(height), 3),
        "max_speed(m/s)": np.round(np.maximum.accumulate(speed), 2),
        "max_distance(meters)": np.round(np.maximum.accumulate(dist), 2),
        " xSpeed(m/s)": np.round(st["vn"], 2),
        " ySpeed(m/s)": np.round(st["ve"], 2),
        " zSpeed(m/s)": np.round(-st["vu"], 2),
        " compass_heading(degrees)": np.mod(np.round(heading, 2), 360.0),
        " pitch(degrees)": np.round(pose["pitch"], 2),
        " roll(degrees)": np.round(pose["roll"], 2),
        "isPhoto": np.zeros(t.size, np.int64),
        "isVideo": np.ones(t.size, np.int64),
        "gimbal_heading(degrees)": np.round(heading, 1),
        "gimbal_pitch(degrees)": np.zeros(t.size),
        "gimbal_roll(degrees)": np.zeros(t.size),
        "battery_percent": batt,
        "current(A)": np.round(18.0 + 2.0 * rng.standard_normal(t.size), 2),
        "battery_temperature(c)": np.round(28.0 + 8.0 * frac, 1),
        "altitude(meters)": np.round(height, 3),
        "ascent(meters)": np.round(height, 3),
        "flycStateRaw": np.full(t.size, 6),
        "flycState": ["P-GPS"] * t.size,
    }


def _airdata_constants(n: int, volt: np.ndarray) -> dict:
    """The columns a hovering log leaves flat: sticks centred, cells sharing the voltage."""
    cols: dict = {}
    for c in ("rc_elevator", "rc_aileron", "rc_throttle", "rc_rudder"):
        cols[c] = np.full(n, 1024)
        cols[c + "(percent)"] = np.zeros(n)
    for i in range(6):
        cols[f"voltageCell{i + 1}"] = np.round(volt / 12.0, 3)
    return cols


def _before_gps_lock(cols: dict, lock: int, rng: np.random.Generator) -> None:
    """The first `lock` rows as before GPS lock: blank position, then a few zeros, few
    satellites, Atti mode."""
    for c in ("latitude", "longitude", "altitude_above_seaLevel(meters)"):
        v = cols[c].astype(object)
        v[:lock] = None
        v[lock : lock + 5] = 0.0
        cols[c] = [None if x is None else float(x) + 0.0 for x in v.tolist()]
    cols["satellites"][:lock] = rng.integers(4, 9, lock)
    cols["gpslevel"][:lock] = 0
    cols["flycState"] = ["Atti"] * lock + ["P-GPS"] * (cols["satellites"].size - lock)


def simulate_recording(
    plan: RecordingPlan,
    index: int,
    p: SimulateParams,
    radar_model: RadarModel,
    rec_start_ns: int,
    out: Path,
    site: Site,
) -> dict:
    """One recording's files (radar MCAP, truth, manual labels, flight logs) and its report.

    One RNG per recording, drawn in a fixed order (scene, frame jitter, returns, labeller's
    misses, flight logs): the simulated files depend on it."""
    rng = np.random.default_rng([p.seed, index])
    duration = plan.duration_s * p.duration_scale
    scene = build_scene(plan, duration, rng, site)
    period = 1.0 / radar_model.frame_hz
    t = np.arange(0.0, duration, period)
    t = t + rng.uniform(-0.0008, 0.0008, t.size)  # radar frame jitter
    ret, objects = _scene_returns(scene, t, radar_model, rng, site)
    utc_ns = rec_start_ns + np.round(t * 1e9).astype(np.int64)
    stamp_frames = utc_ns - int(round(p.radar_clock_offset_s * 1e9))
    stamp, point, label_names = _write_radar_and_truth(
        out, plan.name, ret, objects, t.size, stamp_frames
    )
    # manual labels: what a careful labeller marks for the Mini and infrastructure, minus misses
    manual = np.isin(label_names, ["mini", "infrastructure"])
    hit = manual & (rng.random(manual.size) >= p.manual_miss_rate)
    if hit.any():  # labels are optional per recording: no file rather than a header-only one
        writers.write_labels_csv(
            out / "labels" / f"{plan.name}.csv", stamp[hit], point[hit], label_names[hit]
        )
    log_rows, log_latency = _write_flight_logs(out, scene, duration, p, rng, rec_start_ns, site)
    samples = {
        c: (ret.range_m[label_names == c], ret.power[label_names == c]) for c in ("m300", "mini")
    }
    report = {
        "recording": plan.name,
        "kind": plan.kind,
        "duration_s": duration,
        "frames": int(t.size),
        "returns": int(ret.frame.size),
        **_return_stats(ret, objects, label_names, stamp, stamp_frames),
        "manual_rows": int(hit.sum()),
        "manual_missed": int(manual.sum()) - int(hit.sum()),
        "range_p99_m": _range_p99(ret, label_names),
        "median_power_db": _median_power(ret, label_names),
        "log_rows": log_rows,
        "log_latency_s": log_latency,
        "start_utc": dt.datetime.fromtimestamp(rec_start_ns / 1e9, dt.UTC).isoformat(),
    }
    return samples, report


def _scene_returns(
    scene, t: np.ndarray, radar_model: RadarModel, rng: np.random.Generator, site: Site
) -> tuple[Returns, list[str]]:
    """Every return of the recording, sorted by frame then range, and the object names its
    `obj` indexes."""
    host_at = scene.host.at(t)
    fp: FramePoses = frame_poses(host_at, t)
    radar = Radar(radar_model, rng, site)
    # objects (truth's `object`): the ground, false alarms, the static objects, the
    # targets, and the ghosts (`ghost-*`: label ground, docs/SIMULATOR.md)
    static = site.airfield + parked_vehicles(site, rng)
    objects = ["ground", "clutter"] + [o.name for o in static]
    veg0 = len(objects)
    objects += [o.name for o in site.vegetation]
    parts = [
        radar.ground(fp, 0),
        radar.ground_discretes(fp, 0),
        radar.infrastructure(fp, 2, static),
        radar.vegetation(fp, veg0),
        radar.false_alarms(fp, 1),
    ]
    for tg in scene.targets:
        if tg.obj not in objects:
            objects.append(tg.obj)
        ghost = f"ghost-multipath-{tg.obj}"
        if ghost not in objects:
            objects.append(ghost)
        parts.append(radar.target(fp, tg, objects.index(tg.obj), objects.index(ghost)))
    objects.append("ghost-sidelobe")
    real = Returns.concat(parts)
    ret: Returns = Returns.concat([real, radar.sidelobes(real, len(objects) - 1)])
    order = np.lexsort((ret.range_m, ret.frame))
    return ret.take(order), objects


def _write_radar_and_truth(
    out: Path,
    name: str,
    ret: Returns,
    objects: list[str],
    n_frames: int,
    stamp_frames: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """radar/<name>.mcap and truth/<name>.parquet; each return's stamp, point number within
    its frame and class name."""
    bounds = np.searchsorted(ret.frame, np.arange(n_frames + 1))
    point = (np.arange(ret.frame.size) - bounds[ret.frame]).astype(np.int32)
    stamp = stamp_frames[ret.frame]
    cols = {
        "x": ret.x,
        "y": ret.y,
        "z": ret.z,
        "doppler": ret.doppler,
        "power": ret.power,
        "range": ret.range_m,
        "alpha": ret.az_deg,
        "beta": ret.el_deg,
    }
    writers.write_radar_mcap(out / "radar" / f"{name}.mcap", TOPIC, stamp_frames, ret.frame, cols)
    label_names = np.array(CLASS_NAMES, dtype=object)[ret.label]
    obj_names = np.array(objects, dtype=object)[ret.obj]
    writers.write_truth(
        out / "truth" / f"{name}.parquet",
        stamp,
        point,
        label_names.tolist(),
        obj_names.tolist(),
    )
    return stamp, point, label_names


def _write_flight_logs(
    out: Path,
    scene,
    duration: float,
    p: SimulateParams,
    rng: np.random.Generator,
    rec_start_ns: int,
    site: Site,
) -> tuple[dict[str, int], dict[str, float]]:
    """flightlogs/<drone>/: the host always, a target when it flies logged (with the injected
    clock offset); each log's rows and latency."""
    t0, t1 = -scene.log_pre_s, duration + scene.log_post_s
    logs = {"host": (scene.host, 0.0)}
    for tg in scene.targets:
        if tg.logged:
            logs[tg.obj] = (tg.track, p.target_clock_offset_s)
    log_rows = {}
    log_latency = {}
    for drone, (track, off) in logs.items():
        # the host's log feeds the radar pose and the target's log the gate: both lag a little
        lat = (0.0, 0.03) if drone == "host" else tuple(p.target_log_latency_s)
        cols_log, latency_s = flight_log(
            track,
            rec_start_ns,
            t0,
            t1,
            rng,
            site.ground_station,
            off,
            float(rng.uniform(90, 100)),
            site,
            latency_range_s=lat,
        )
        log_latency[drone] = latency_s
        log_start_ns = rec_start_ns + int(round(t0 * 1e9)) - int(round(off * 1e9))
        writers.write_airdata_csv(
            out / "flightlogs" / drone / _airdata_name(log_start_ns), cols_log
        )
        log_rows[drone] = len(cols_log["time(millisecond)"])
    return log_rows, log_latency


def _return_stats(
    ret: Returns,
    objects: list[str],
    label_names: np.ndarray,
    stamp: np.ndarray,
    stamp_frames: np.ndarray,
) -> dict:
    """The report's counts per class and per ghost kind, and the non-empty 200 ms windows."""
    counts = {c: int((ret.label == i).sum()) for i, c in enumerate(CLASS_NAMES)}
    kind_of = np.array(
        [o.split("-")[1] if o.startswith("ghost-") else "" for o in objects], dtype=object
    )
    ghosts = {g: int((kind_of[ret.obj] == g).sum()) for g in ("multipath", "sidelobe")}
    win = (stamp - stamp_frames[0]) // 200_000_000
    return {"counts": counts, "ghosts": ghosts, "windows_nonempty": int(np.unique(win).size)}


def _range_p99(ret: Returns, label_names: np.ndarray) -> dict:
    true_range = {}
    for c in ("m300", "mini", "airplane"):
        m = label_names == c
        if m.any():
            true_range[c] = report_stat(np.percentile(ret.range_m[m], 99))
    return true_range


def _median_power(ret: Returns, label_names: np.ndarray) -> dict:
    return {
        c: report_stat(np.median(ret.power[label_names == c]))
        for c in CLASS_NAMES
        if (label_names == c).any()
    }


def region_features(site: Site) -> list[dict]:
    (a0, a1), (c0, c1) = AIRPLANE_REGION["along"], AIRPLANE_REGION["across"]
    c0, c1 = site.runway_across_m + c0, site.runway_across_m + c1
    ce, cn = site.to_enu(np.array([a0, a1, a1, a0, a0]), np.array([c0, c0, c1, c1, c0]))
    lat, lon, _ = enu_to_geodetic(ce, cn, np.zeros(5), site.ground_station)
    ring = [[round(float(a), 8), round(float(b), 8)] for a, b in zip(lon, lat)]
    # runway designators: the magnetic-ish heading in tens of degrees, 36 for north
    ends = [int(round(((site.runway_heading_deg + d) % 360.0) / 10.0)) or 36 for d in (180.0, 0.0)]
    return [
        {
            "type": "Feature",
            "properties": {
                "name": f"circuit-runway-{ends[0]:02d}-{ends[1]:02d}",
                "label": "airplane",
                "min_height_m": AIRPLANE_REGION["min_height_m"],
                "max_height_m": AIRPLANE_REGION["max_height_m"],
                "min_abs_doppler_mps": AIRPLANE_REGION["min_abs_doppler_mps"],
            },
            "geometry": {"type": "Polygon", "coordinates": [ring]},
        }
    ]


def campaign_dict(p: SimulateParams, site: Site) -> dict:
    lat, lon, alt = site.ground_station
    return {
        "name": site.name,
        "ground_station": {"lat_deg": lat, "lon_deg": lon, "alt_m": alt},
        "altitude_datum": "msl",
        "radar": {
            "topic": TOPIC,
            "mount": {"yaw_deg": 0.0, "pitch_deg": 0.0, "roll_deg": 0.0},
            "clock_offset_s": float(p.radar_clock_offset_s),
        },
        "drones": {
            "host": {"role": "host", "format": "airdata", "clock_offset_s": 0.0},
            # the injected target clock offset is deliberately not written here
            "m300": {
                "role": "target",
                "class": "m300",
                "format": "airdata",
                "clock_offset_s": 0.0,
                "dims_m": dict(M300_DIMS),
            },
        },
    }


def simulate(p: SimulateParams, out: Path, progress: bool = True) -> dict:
    plans = check_params(p)
    final = out
    # Written beside its final name, renamed into place once complete (core.base.files). No
    # manifest:
    # the campaign folder follows DATA_FORMATS.md byte for byte, as a real campaign does.
    out = begin_output(final)
    for d in ("radar", "flightlogs/host", "flightlogs/m300", "labels", "regions", "truth"):
        (out / d).mkdir(parents=True, exist_ok=True)
    site = site_for_number(p.site)
    writers.write_campaign_yaml(out / "campaign.yaml", campaign_dict(p, site))
    writers.write_geojson(out / "regions" / "airfield_circuit.geojson", region_features(site))
    model = RadarModel()
    start_ns = _utc_ns(CAMPAIGN_START) + 370_000_000
    recs = []
    samples = {"m300": ([], []), "mini": ([], [])}
    for i, plan in enumerate(progress_lines(plans, desc="simulate", unit="rec", enabled=progress)):
        smp, rec = simulate_recording(plan, i, p, model, start_ns, out, site)
        recs.append(rec)
        for c, (r, pw) in smp.items():
            samples[c][0].append(r)
            samples[c][1].append(pw)
        start_ns += int(round((plan.duration_s * p.duration_scale + GAP_S) * 1e9)) + 137_000_000 * (
            i + 1
        )
    total = sum(r["returns"] for r in recs)
    counts = {c: sum(r["counts"][c] for r in recs) for c in CLASS_NAMES}
    report = {
        "profile": p.profile,
        "seed": p.seed,
        "site": p.site,
        "site_name": site.name,
        "recordings": recs,
        "returns": total,
        "counts": counts,
        "ghosts": {g: sum(r["ghosts"][g] for r in recs) for g in ("multipath", "sidelobe")},
        "shares_pct": {c: 100.0 * v / max(total, 1) for c, v in counts.items()},
        "flight_s": sum(r["duration_s"] for r in recs),
        "windows_nonempty": sum(r["windows_nonempty"] for r in recs),
        "range_p99_m": {},
        "median_power_db": {},
    }
    for c, (r, pw) in samples.items():
        r, pw = np.concatenate(r), np.concatenate(pw)
        if r.size:
            report["range_p99_m"][c] = report_stat(np.percentile(r, 99))
            report["median_power_db"][c] = report_stat(np.median(pw))
    write_json(report, out / "simulation.json")
    commit_output(final, "simulate", manifest=False)
    return report
