"""Label review: one recording's labels, predictions, truth and GPS tracks as a Foxglove MCAP.

``write_review`` writes (every time in UTC: header stamps and log times are each return's
``t_utc_ns``, so the clouds, /tf and the GPS tracks share one clock):

- /radar/points (PointCloud2, frame ``radar``): the returns, x, y, z, doppler, power.
- /review/labels (PointCloud2, radar): x, y, z, rgb (class colour), label, source (index in
  schema.LABEL_SOURCES).
- /review/predictions (PointCloud2, radar; with a model): x, y, z, rgb, label, confidence.
- /review/truth (PointCloud2, radar; simulated campaigns): x, y, z, rgb, label.
- /review/disagreement (PointCloud2, radar): returns whose label differs from the prediction
  or whose confidence is below the threshold (without a model: label != truth); rgb is the
  predicted class, plus label, prediction, confidence and ``reason`` (bit flags 1 label !=
  model, 2 low confidence, 4 label != truth).
- /tf_static (tf2_msgs/TFMessage): body -> radar (campaign.yaml radar.mount).
- /tf (tf2_msgs/TFMessage): map (local ENU) -> body (the synchronised host pose), per frame.
- /gps/<drone> (foxglove_msgs/LocationFix): every flight-log row near the recording (Map).
- /pose/<drone> (geometry_msgs/PoseStamped, map): the same rows as poses.
- /review/regions (foxglove_msgs/SceneUpdate, map): regions/*.geojson polygons drawn at their
  min and max height; /review/regions_geojson (foxglove_msgs/GeoJSON) for the Map panel.
- /review/boxes (foxglove_msgs/SceneUpdate): labels/<recording>.boxes.yaml, each box shown
  during its interval.
- /review/rates/labels, /review/rates/predictions (radar_hazard_seg/msg/ClassRates): returns
  per second of each class.

``rgb`` is PCL's packed colour (float32 whose bits are 0x00RRGGBB) from
schema.CLASS_COLOURS, so a colour means one class in every frame. The body frame is FLU
(x forward, y left, z up); ``map`` is ENU about the ground station.

``review_queue`` ranks fixed time intervals by how much the sources disagree.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base import geo, paths
from pipeline.core.base.files import atomic_file, read_table, write_text
from pipeline.core.base.schema import (
    CLASS_COLOURS,
    CLASS_IDS,
    CLASS_NAMES,
    KEY,
    LABEL_SOURCES,
    class_rgb,
)
from pipeline.core.inputs.boxes import Box, box_files, load_boxes
from pipeline.core.inputs.campaign import Campaign, load_campaign
from pipeline.core.inputs.radar_mcap import POINTCLOUD2, pointcloud2_message
from pipeline.core.labelling.label_region import Region, load_regions
from pipeline.core.outputs import foxglove as fx
from pipeline.core.outputs import track_scene as ts

NS = 1_000_000_000
MAP, BODY, RADAR = "map", "body", "radar"
CLASS_RATES = "radar_hazard_seg/msg/ClassRates"
CLASS_RATES_MSGDEF = (
    "# Returns per second of each class over one second\n"
    "builtin_interfaces/Time stamp\n"
    + "".join(f"float64 {c}\n" for c in CLASS_NAMES)
    + fx.SEP
    + "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
)
CLASS_RGB = np.array([class_rgb(c) for c in CLASS_NAMES], np.uint8)
# Disagreement reasons (bit flags in the cloud's `reason` field).
LABEL_VS_MODEL, LOW_CONFIDENCE, LABEL_VS_TRUTH = 1, 2, 4
GPS_MARGIN_S = 5.0  # flight-log rows shown around the recording


class ReviewInputError(ValueError):
    """Missing or inconsistent inputs for a review export."""


@dataclass
class ReviewInputs:
    recording: str
    campaign: Campaign
    # Key-sorted returns: key, t_utc_ns, x, y, z, doppler, power, label, label_source,
    # host_e/n/u/yaw_deg/pitch_deg/roll_deg, e, n, u.
    points: pl.DataFrame
    predictions: pl.DataFrame | None = None  # key + label + confidence
    truth: pl.DataFrame | None = None  # key + truth (int8)
    gps: pl.DataFrame | None = None  # key + label (auto_gps)
    poses: pl.DataFrame | None = None  # processed/ingest/poses (log clock)
    offsets_s: dict[str, float] = field(default_factory=dict)  # drone -> applied offset
    regions: list[Region] = field(default_factory=list)  # pipeline.core.labelling.label_region
    boxes: list[Box] = field(default_factory=list)
    model_name: str | None = None
    frames_in_file: int | None = None  # radar messages in the MCAP (empty/duplicate ones too)
    # a tracks table (stage track / predict --tracks; t_ns on the radar clock) and its
    # obstacle map (e n u voxel centres), shown as /tracks/scene, /tracks/gps, obstacles
    tracks: pl.DataFrame | None = None
    obstacles: pl.DataFrame | None = None
    obstacle_voxel_m: float = 5.0


def _gather(points: pl.DataFrame, table: pl.DataFrame | None, cols: dict[str, str]):
    """``table``'s columns at the rows of ``points`` (left join on the key)."""
    if table is None:
        return None
    sel = table.select(*KEY, *[pl.col(c).alias(a) for c, a in cols.items()])
    return points.select(*KEY).join(sel, on=list(KEY), how="left", maintain_order="left")


def per_return(inp: ReviewInputs, threshold: float) -> dict[str, np.ndarray]:
    """Per return (key order): label, pred, conf, truth, gps (-1/NaN where absent), reason."""
    pts = inp.points
    n = pts.height
    out = {"label": pts["label"].cast(pl.Int8).to_numpy()}
    pred = _gather(pts, inp.predictions, {"label": "pred", "confidence": "conf"})
    truth = _gather(pts, inp.truth, {"truth": "truth"})
    gps = _gather(pts, inp.gps, {"label": "gps"})
    out["pred"] = pred["pred"].fill_null(-1).cast(pl.Int8).to_numpy() if pred is not None else None
    out["conf"] = (
        pred["conf"].cast(pl.Float32).fill_null(np.nan).to_numpy() if pred is not None else None
    )
    if pred is not None and (out["pred"] < 0).any():
        raise ReviewInputError(
            f"{inp.recording}: {int((out['pred'] < 0).sum())} returns have no prediction"
        )
    out["truth"] = (
        truth["truth"].fill_null(-1).cast(pl.Int8).to_numpy() if truth is not None else None
    )
    out["gps"] = gps["gps"].fill_null(-1).cast(pl.Int8).to_numpy() if gps is not None else None
    reason = np.zeros(n, np.uint8)
    if out["pred"] is not None:
        reason |= np.where(out["pred"] != out["label"], LABEL_VS_MODEL, 0).astype(np.uint8)
        reason |= np.where(out["conf"] < threshold, LOW_CONFIDENCE, 0).astype(np.uint8)
    elif out["truth"] is not None:
        has = out["truth"] >= 0
        reason |= np.where(has & (out["truth"] != out["label"]), LABEL_VS_TRUTH, 0).astype(np.uint8)
    out["reason"] = reason
    return out


# --------------------------------------------------------------------------------------
# Review queue
# --------------------------------------------------------------------------------------


def _pairs(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> list[tuple[int, str]]:
    if not mask.any():
        return []
    codes = a[mask].astype(np.int64) * 16 + b[mask].astype(np.int64)
    u, c = np.unique(codes, return_counts=True)
    return [(int(k), f"{CLASS_NAMES[v // 16]}->{CLASS_NAMES[v % 16]}") for v, k in zip(u, c)]


def review_queue(
    t_utc_ns: np.ndarray,
    r: dict[str, np.ndarray],
    interval_s: float,
    gps_classes: tuple[int, ...] = (),
) -> pl.DataFrame:
    """Time intervals ranked by disagreement (most first), only those with any.

    Intervals are ``interval_s`` long and start on multiples of it in UTC; ``t_start_s``
    counts from the first interval's start.

    Counts per interval: ``label_vs_model`` (final label != prediction), ``gps_vs_model``
    (the GPS labeller and the model disagree about a GPS-labelled class: GPS labels it and the
    model says otherwise, or the model says it and GPS does not), ``low_confidence``
    (prediction confidence below the threshold), ``label_vs_truth`` (simulated campaigns);
    ``score`` = the sum of the first three (or label_vs_truth without a model)."""
    n = len(t_utc_ns)
    if n == 0:
        return pl.DataFrame()
    step = int(round(interval_s * NS))
    t0 = int(t_utc_ns.min()) // step * step  # intervals start on multiples of interval_s (UTC)
    b = (t_utc_ns - t0) // step
    nb = int(b.max()) + 1
    label, pred, truth, gps = r["label"], r["pred"], r["truth"], r["gps"]
    cols: dict[str, np.ndarray] = {"returns": np.bincount(b, minlength=nb)}
    masks: dict[str, np.ndarray] = {}
    if pred is not None:
        masks["label_vs_model"] = pred != label
        masks["low_confidence"] = (r["reason"] & LOW_CONFIDENCE) > 0
        if gps is not None:
            gps_pos = gps >= 0
            model_pos = np.isin(pred, np.asarray(gps_classes, np.int8))
            masks["gps_vs_model"] = (gps_pos & (pred != gps)) | (~gps_pos & model_pos)
    if truth is not None:
        masks["label_vs_truth"] = (truth >= 0) & (truth != label)
    for k, m in masks.items():
        cols[k] = np.bincount(b[m], minlength=nb)
    scored = [k for k in ("label_vs_model", "gps_vs_model", "low_confidence") if k in cols]
    if not scored and "label_vs_truth" in cols:
        scored = ["label_vs_truth"]
    score = sum((cols[k] for k in scored), np.zeros(nb, np.int64))
    # Classes involved: the most frequent (source -> other) pairs per interval.
    pair_sets = []
    if pred is not None:
        pair_sets.append((label, pred, masks["label_vs_model"], "label/model"))
        if "gps_vs_model" in masks:
            g = np.where(gps >= 0, gps, CLASS_IDS["ground"]).astype(np.int8)
            pair_sets.append((g, pred, masks["gps_vs_model"], "gps/model"))
    elif truth is not None:
        pair_sets.append((truth, label, masks["label_vs_truth"], "truth/label"))
    classes = []
    for k in range(nb):
        sel = b == k
        items = []
        for a, c, m, kind in pair_sets:
            items += [(cnt, f"{kind} {name}") for cnt, name in _pairs(a[sel], c[sel], m[sel])]
        items.sort(key=lambda kv: (-kv[0], kv[1]))
        classes.append("; ".join(f"{name} {cnt}" for cnt, name in items[:4]))
    starts = t0 + np.arange(nb, dtype=np.int64) * step
    df = pl.DataFrame(
        {
            "t_start_utc": [_utc(t) for t in starts.tolist()],
            "t_end_utc": [_utc(t) for t in (starts + step).tolist()],
            "t_start_s": np.arange(nb) * interval_s,
            **{k: v.astype(np.int64) for k, v in cols.items()},
            "score": score.astype(np.int64),
            "classes": classes,
        }
    )
    df = df.filter(pl.col("score") > 0).sort(["score", "t_start_s"], descending=[True, False])
    return df.with_row_index("rank", offset=1)


def _utc(t_ns: int) -> str:
    from pipeline.core.inputs.boxes import utc_string

    return utc_string(t_ns)


def queue_markdown(recording: str, q: pl.DataFrame, meta: dict, top: int = 25) -> str:
    lines = [
        f"# Review queue: {recording}",
        "",
        f"Intervals of {meta['interval_s']} s ranked by disagreement (score = "
        f"{meta['score']}). Model: {meta.get('model') or 'none'}; low confidence: below "
        f"{meta['threshold']}. Open the review MCAP in Foxglove and seek to a `t_start_utc`.",
        "",
    ]
    if q.height == 0:
        return "\n".join([*lines, "No interval with any disagreement.", ""])
    cols = [c for c in q.columns if c not in ("t_end_utc",)]
    lines += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in q.head(top).iter_rows(named=True):
        lines.append("| " + " | ".join(str(row[c]) for c in cols) + " |")
    if q.height > top:
        lines += ["", f"{q.height - top} more intervals in the CSV."]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------
# The MCAP
# --------------------------------------------------------------------------------------


def _rotation_about_up(angle_deg: float) -> np.ndarray:
    a = np.radians(angle_deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0, 0, 1.0]])


def body_to_radar(mount: tuple[float, float, float]) -> np.ndarray:
    """Rotation taking radar-frame vectors to body (FLU) vectors for the mount."""
    level = geo.radar_to_enu_matrix(0.0, 0.0, 0.0)  # body FLU -> ENU at yaw 0
    return level.T @ geo.radar_to_enu_matrix(0.0, 0.0, 0.0, mount)


def _transform(t_ns: int, parent: str, child: str, xyz, q) -> dict:
    return {
        "header": {"stamp": fx.stamp(t_ns), "frame_id": parent},
        "child_frame_id": child,
        "transform": {
            "translation": {"x": float(xyz[0]), "y": float(xyz[1]), "z": float(xyz[2])},
            "rotation": {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])},
        },
    }


def _entity(t_ns: int, frame: str, eid: str, **prims) -> dict:
    e = {
        "timestamp": fx.stamp(t_ns),
        "frame_id": frame,
        "id": eid,
        "lifetime": prims.pop("lifetime", {"sec": 0, "nanosec": 0}),
        "frame_locked": prims.pop("frame_locked", False),
        "metadata": prims.pop("metadata", []),
    }
    for k in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[k] = prims.get(k, [])
    return e


def region_entities(regions: list[Region], campaign: Campaign, t_ns: int) -> list[dict]:
    """Each region (pipeline.core.labelling.label_region) as LINE_LOOPs at its min and max height
    (relative
    to the ground station, as label_region tests them) plus vertical edges, and its name."""
    origin = campaign.ground_station.origin
    ident = fx.pose((0, 0, 0), (0, 0, 0, 1))
    out = []
    for reg in regions:
        polys = getattr(reg.polygon, "geoms", [reg.polygon])
        c = fx.colour(tuple(int(v) for v in CLASS_RGB[reg.label]))
        lo, hi = float(reg.min_height_m), float(reg.max_height_m)
        lines, first = [], None
        for poly in polys:
            ring = np.asarray(poly.exterior.coords, np.float64)
            e, n, _ = geo.geodetic_to_enu(
                ring[:, 1], ring[:, 0], np.full(len(ring), origin[2]), origin
            )
            first = first or (float(e[0]), float(n[0]))
            loops = [
                [{"x": float(a), "y": float(b), "z": z} for a, b in zip(e, n)] for z in (lo, hi)
            ]
            verticals = [
                {"x": float(a), "y": float(b), "z": z} for a, b in zip(e, n) for z in (lo, hi)
            ]
            lines += [
                {
                    "type": kind,
                    "pose": ident,
                    "thickness": 2.0,
                    "scale_invariant": True,
                    "points": pts,
                    "color": c,
                    "colors": [],
                    "indices": [],
                }
                for kind, pts in ((1, loops[0]), (1, loops[1]), (2, verticals))
            ]
        text = {
            "pose": fx.pose((*first, hi), (0, 0, 0, 1)),
            "billboard": True,
            "font_size": 14.0,
            "scale_invariant": True,
            "color": c,
            "text": f"{reg.source} ({CLASS_NAMES[reg.label]})",
        }
        out.append(_entity(t_ns, MAP, f"region/{reg.source}", lines=lines, texts=[text]))
    return out


def regions_geojson(regions: list[Region]) -> str:
    """The regions as one GeoJSON FeatureCollection (lon/lat) for the Map panel."""
    import shapely

    feats = [
        {
            "type": "Feature",
            "geometry": json.loads(shapely.to_geojson(reg.polygon)),
            "properties": {
                "name": reg.source,
                "label": CLASS_NAMES[reg.label],
                "min_height_m": reg.min_height_m,
                "max_height_m": reg.max_height_m,
            },
        }
        for reg in regions
    ]
    return json.dumps({"type": "FeatureCollection", "features": feats}, sort_keys=True)


def box_entity(box: Box, t0_ns: int) -> tuple[int, dict]:
    """A boxes-file box as a translucent cube shown during its interval."""
    if box.frame == "enu":  # compass heading of the length axis -> angle from east
        rot, frame = _rotation_about_up(90.0 - box.yaw_deg), MAP
    else:
        rot, frame = _rotation_about_up(box.yaw_deg), RADAR
    start = max(box.t_start_ns, t0_ns)
    life = max(box.t_end_ns - start, 1)
    cube = {
        "pose": fx.pose(box.center, fx.quaternion(rot)),
        "size": {"x": box.size[0], "y": box.size[1], "z": box.size[2]},
        "color": fx.colour(class_rgb(box.label), 0.3),
    }
    meta = [{"key": "class", "value": box.label}, {"key": "box", "value": str(box.index)}]
    ent = _entity(
        start,
        frame,
        f"box/{box.index}",
        cubes=[cube],
        lifetime=fx.stamp(life),
        frame_locked=box.frame == "radar",
        metadata=meta,
    )
    return start, {"deletions": [], "entities": [ent]}


def _rates(t_utc_ns: np.ndarray, labels: np.ndarray) -> list[tuple[int, dict]]:
    sec = t_utc_ns // NS
    s0 = int(sec.min())
    b = (sec - s0).astype(np.int64)
    nb = int(b.max()) + 1
    counts = np.zeros((nb, len(CLASS_NAMES)), np.int64)
    np.add.at(counts, (b, labels.astype(np.int64)), 1)
    return [
        (
            (s0 + k) * NS,
            {
                "stamp": fx.stamp((s0 + k) * NS),
                **{c: float(counts[k, i]) for i, c in enumerate(CLASS_NAMES)},
            },
        )
        for k in range(nb)
    ]


def _f32(df: pl.DataFrame, c: str) -> np.ndarray:
    return df[c].cast(pl.Float32).fill_null(np.nan).to_numpy()


def _add_tracks(inp: ReviewInputs, stamp: np.ndarray, t_utc: np.ndarray, t0: int, add) -> None:
    """The tracks (their radar-clock times moved to UTC by the returns' own offset) and the
    obstacle map as events of the review MCAP."""
    offset = int(np.median(t_utc - stamp))
    if inp.tracks is not None and inp.tracks.height:
        tracks = inp.tracks.with_columns(pl.col("t_ns") + offset)
        origin = inp.campaign.ground_station.origin
        for topic, msgs in ts.track_messages(tracks, origin).items():
            for t, msg in msgs:
                add(t, topic, msg)
    if inp.obstacles is not None and inp.obstacles.height:
        centres = inp.obstacles.select("e", "n", "u").to_numpy()
        add(t0, ts.OBSTACLE_TOPIC, ts.obstacle_message(centres, inp.obstacle_voxel_m, t0))


@dataclass
class _Layers:
    """The per-return columns of every cloud the review writes, and which clouds it writes."""

    xyz: dict[str, np.ndarray]
    doppler: np.ndarray
    power: np.ndarray
    source: np.ndarray
    label: np.ndarray
    rgb_label: np.ndarray
    pred: np.ndarray | None
    rgb_pred: np.ndarray | None
    conf: np.ndarray | None
    truth: np.ndarray | None
    has_truth: bool
    rgb_truth: np.ndarray | None
    reason: np.ndarray
    dis: np.ndarray
    show_dis: bool
    rgb_dis: np.ndarray | None


def _layers(pts: pl.DataFrame, r: dict[str, np.ndarray]) -> _Layers:
    label = r["label"].astype(np.uint8)
    rgb_label = fx.rgb_float(CLASS_RGB[label])
    pred = r["pred"]
    rgb_pred = fx.rgb_float(CLASS_RGB[pred]) if pred is not None else None
    truth = r["truth"]
    has_truth = truth is not None and bool((truth >= 0).any())
    show_dis = pred is not None or has_truth
    return _Layers(
        xyz={c: _f32(pts, c) for c in ("x", "y", "z")},
        doppler=_f32(pts, "doppler"),
        power=_f32(pts, "power"),
        source=pts["label_source"]
        .replace_strict({s: i for i, s in enumerate(LABEL_SOURCES)}, return_dtype=pl.UInt8)
        .to_numpy(),
        label=label,
        rgb_label=rgb_label,
        pred=pred,
        rgb_pred=rgb_pred,
        conf=r["conf"],
        truth=truth,
        has_truth=has_truth,
        rgb_truth=fx.rgb_float(CLASS_RGB[np.maximum(truth, 0)]) if has_truth else None,
        reason=r["reason"],
        dis=r["reason"] > 0,
        show_dis=show_dis,
        rgb_dis=rgb_pred if pred is not None else (rgb_label if show_dis else None),
    )


@dataclass
class _Frames:
    """The radar frames (runs of one stamp in the key-sorted returns) and the host pose at
    each (sync's interpolation, from processed/sync/points)."""

    starts: np.ndarray
    ends: np.ndarray
    t_utc: np.ndarray  # the first return's UTC time
    host: dict[str, np.ndarray]
    valid: np.ndarray  # a host position and yaw at this frame
    q_host: np.ndarray


def _frames(pts: pl.DataFrame, stamp: np.ndarray, t_utc: np.ndarray) -> _Frames:
    starts = np.flatnonzero(np.r_[True, stamp[1:] != stamp[:-1]])
    host = {
        c: pts[f"host_{c}"].cast(pl.Float64).to_numpy()[starts]
        for c in ("e", "n", "u", "yaw_deg", "pitch_deg", "roll_deg")
    }
    rot = geo.radar_to_enu_matrix(
        np.nan_to_num(host["yaw_deg"]),
        np.nan_to_num(host["pitch_deg"]),
        np.nan_to_num(host["roll_deg"]),
    )
    return _Frames(
        starts=starts,
        ends=np.r_[starts[1:], len(stamp)],
        t_utc=t_utc[starts],
        host=host,
        valid=np.isfinite(host["e"]) & np.isfinite(host["yaw_deg"]),
        q_host=fx.quaternion(rot),
    )


class _Events:
    """Everything that is not per radar frame, kept in time order (ties in the order added)
    to be merged into the frame loop."""

    def __init__(self) -> None:
        self.items: list[tuple[int, int, str, dict]] = []

    def add(self, t: int, topic: str, msg: dict) -> None:
        self.items.append((int(t), len(self.items), topic, msg))

    def sorted(self) -> list[tuple[int, int, str, dict]]:
        return sorted(self.items, key=lambda ev: (ev[0], ev[1]))


def _add_gps(inp: ReviewInputs, t0: int, t1: int, add) -> list[str]:
    """Every flight-log row near the recording as /gps/<drone> and /pose/<drone>, on UTC by
    the drone's applied offset; returns the drones shown."""
    drones: list[str] = []
    if inp.poses is None or not inp.poses.height:
        return drones
    for drone in sorted(inp.poses["drone"].unique().to_list()):
        p = inp.poses.filter(pl.col("drone") == drone).sort("t_utc_ns")
        off = int(round(inp.offsets_s.get(drone, 0.0) * NS))
        t = p["t_utc_ns"].to_numpy().astype(np.int64) + off
        keep = (t >= t0 - GPS_MARGIN_S * NS) & (t <= t1 + GPS_MARGIN_S * NS)
        if not keep.any():
            continue
        p, t = p.filter(pl.Series(keep)), t[keep]
        drones.append(drone)
        yaw, pitch, roll = (
            p[c].cast(pl.Float64).fill_null(0.0).to_numpy()
            for c in ("yaw_deg", "pitch_deg", "roll_deg")
        )
        q = fx.quaternion(geo.radar_to_enu_matrix(yaw, pitch, roll))
        lat, lon, alt = (p[c].to_numpy() for c in ("lat_deg", "lon_deg", "alt_m"))
        e, n, u = (p[c].to_numpy() for c in ("e", "n", "u"))
        for k in range(p.height):
            add(
                int(t[k]),
                f"/gps/{drone}",
                {
                    "timestamp": fx.stamp(int(t[k])),
                    "frame_id": drone,
                    "latitude": float(lat[k]),
                    "longitude": float(lon[k]),
                    "altitude": float(alt[k]),
                    "position_covariance": [0.0] * 9,
                    "position_covariance_type": 0,
                },
            )
            add(
                int(t[k]),
                f"/pose/{drone}",
                {
                    "header": {"stamp": fx.stamp(int(t[k])), "frame_id": MAP},
                    "pose": fx.pose((e[k], n[k], u[k]), q[k]),
                },
            )
    return drones


def _events(
    inp: ReviewInputs, r: dict, stamp: np.ndarray, t_utc: np.ndarray, t0: int
) -> tuple[list[tuple[int, int, str, dict]], list[str]]:
    """The mount, regions, boxes, class rates, GPS tracks and tracks, in time order; and the
    drones whose tracks are shown."""
    t1 = int(t_utc[-1])
    ev = _Events()
    q_mount = fx.quaternion(body_to_radar(inp.campaign.radar.mount.ypr))
    ev.add(t0, "/tf_static", {"transforms": [_transform(t0, BODY, RADAR, (0, 0, 0), q_mount)]})
    if inp.regions:
        ev.add(
            t0,
            "/review/regions",
            {"deletions": [], "entities": region_entities(inp.regions, inp.campaign, t0)},
        )
        ev.add(t0, "/review/regions_geojson", {"geojson": regions_geojson(inp.regions)})
    for box in inp.boxes:
        if box.t_end_ns >= t0 and box.t_start_ns <= t1:
            t, msg = box_entity(box, t0)
            ev.add(t, "/review/boxes", msg)
    for t, msg in _rates(t_utc, r["label"]):
        ev.add(t, "/review/rates/labels", msg)
    if r["pred"] is not None:
        for t, msg in _rates(t_utc, r["pred"]):
            ev.add(t, "/review/rates/predictions", msg)
    gps_drones = _add_gps(inp, t0, t1, ev.add)
    if inp.tracks is not None or inp.obstacles is not None:
        _add_tracks(inp, stamp, t_utc, t0, ev.add)
    return ev.sorted(), gps_drones


def _open_channels(w: fx.Ros2McapWriter, lay: _Layers, event_topics: set[str]) -> None:
    w.channel("/radar/points", POINTCLOUD2)
    w.channel("/review/labels", POINTCLOUD2)
    if lay.pred is not None:
        w.channel("/review/predictions", POINTCLOUD2)
    if lay.has_truth:
        w.channel("/review/truth", POINTCLOUD2)
    if lay.show_dis:
        w.channel("/review/disagreement", POINTCLOUD2)
    w.channel("/tf", fx.TF_MESSAGE, fx.qos_profiles(depth=100))
    w.channel("/tf_static", fx.TF_MESSAGE, fx.qos_profiles("transient_local", 1))
    for topic in sorted(event_topics - {"/tf_static"}):
        if topic.startswith("/gps/"):
            w.channel(topic, fx.LOCATION_FIX)
        elif topic.startswith("/pose/"):
            w.channel(topic, fx.POSE_STAMPED)
        elif topic.startswith("/review/rates/"):
            w.channel(topic, CLASS_RATES, msgdef=CLASS_RATES_MSGDEF)
        elif topic == ts.GPS_TOPIC:
            w.channel(topic, fx.LOCATION_FIX)
        elif topic == ts.SCENE_TOPIC:
            w.channel(topic, fx.SCENE_UPDATE)
        elif topic == "/review/regions_geojson":
            w.channel(topic, fx.GEOJSON, fx.qos_profiles("transient_local", 1))
        else:
            w.channel(topic, fx.SCENE_UPDATE, fx.qos_profiles("transient_local", 1))


def _frame_clouds(lay: _Layers, tf: int, a: int, b: int):
    """One radar frame's clouds, (topic, PointCloud2 message), in the order they are written."""
    base = {c: lay.xyz[c][a:b] for c in ("x", "y", "z")}
    yield (
        "/radar/points",
        pointcloud2_message(
            tf, {**base, "doppler": lay.doppler[a:b], "power": lay.power[a:b]}, frame_id=RADAR
        ),
    )
    yield (
        "/review/labels",
        pointcloud2_message(
            tf,
            {
                **base,
                "rgb": lay.rgb_label[a:b],
                "label": lay.label[a:b],
                "source": lay.source[a:b],
            },
            frame_id=RADAR,
        ),
    )
    if lay.pred is not None:
        yield (
            "/review/predictions",
            pointcloud2_message(
                tf,
                {
                    **base,
                    "rgb": lay.rgb_pred[a:b],
                    "label": lay.pred[a:b].astype(np.uint8),
                    "confidence": lay.conf[a:b],
                },
                frame_id=RADAR,
            ),
        )
    if lay.has_truth:
        yield (
            "/review/truth",
            pointcloud2_message(
                tf,
                {
                    **base,
                    "rgb": lay.rgb_truth[a:b],
                    "label": np.maximum(lay.truth[a:b], 0).astype(np.uint8),
                },
                frame_id=RADAR,
            ),
        )
    if lay.show_dis:
        m = lay.dis[a:b]
        cols = {c: v[m] for c, v in base.items()}
        cols["rgb"] = lay.rgb_dis[a:b][m]
        cols["label"] = lay.label[a:b][m]
        if lay.pred is not None:
            cols["prediction"] = lay.pred[a:b][m].astype(np.uint8)
            cols["confidence"] = lay.conf[a:b][m]
        cols["reason"] = lay.reason[a:b][m]
        yield "/review/disagreement", pointcloud2_message(tf, cols, frame_id=RADAR)


def _write_messages(lay: _Layers, fr: _Frames, events: list, emit) -> None:
    """The frames in order, each preceded by the events up to its time, then the events after
    the last frame."""
    k_ev = 0
    for f, (a, b) in enumerate(zip(fr.starts.tolist(), fr.ends.tolist())):
        tf = int(fr.t_utc[f])
        while k_ev < len(events) and events[k_ev][0] <= tf:
            emit(events[k_ev][2], events[k_ev][3], events[k_ev][0])
            k_ev += 1
        if fr.valid[f]:
            pos = (fr.host["e"][f], fr.host["n"][f], fr.host["u"][f])
            emit("/tf", {"transforms": [_transform(tf, MAP, BODY, pos, fr.q_host[f])]}, tf)
        for topic, msg in _frame_clouds(lay, tf, a, b):
            emit(topic, msg, tf)
    for t, _, topic, msg in events[k_ev:]:
        emit(topic, msg, t)


def write_review(
    inp: ReviewInputs, out: Path, threshold: float = 0.6, library: str = "radar-hazard-seg"
) -> dict:
    """Write the review MCAP; returns counts per topic and the per-return arrays' summary."""
    pts = inp.points
    if pts.height == 0:
        raise ReviewInputError(f"{inp.recording}: no returns to review")
    r = per_return(inp, threshold)
    stamp = pts["stamp_ns"].to_numpy()
    t_utc = pts["t_utc_ns"].to_numpy().astype(np.int64)
    lay = _layers(pts, r)
    fr = _frames(pts, stamp, t_utc)
    events, gps_drones = _events(inp, r, stamp, t_utc, int(fr.t_utc[0]))

    counts: dict[str, int] = {}
    with atomic_file(out) as tmp:
        with tmp.open("wb") as fh:
            w = fx.Ros2McapWriter(fh, library)
            _open_channels(w, lay, {ev[2] for ev in events})

            def emit(topic: str, msg: dict, t: int) -> None:
                w.write(topic, msg, t)
                counts[topic] = counts.get(topic, 0) + 1

            _write_messages(lay, fr, events, emit)
            w.add_metadata(
                "radar-hazard-seg/review",
                {
                    "recording": inp.recording,
                    "model": inp.model_name or "",
                    "confidence_threshold": str(threshold),
                    "class_names": ",".join(CLASS_NAMES),
                    "class_colours": ",".join(f"{c}={CLASS_COLOURS[c]}" for c in CLASS_NAMES),
                },
            )
            w.finish()
    return {
        "recording": inp.recording,
        "frames": int(len(fr.starts)),
        "frames_in_file": inp.frames_in_file,
        "frames_without_host_pose": int((~fr.valid).sum()),
        "returns": int(pts.height),
        "labels_per_class": {c: int((lay.label == i).sum()) for i, c in enumerate(CLASS_NAMES)},
        "disagreements": int(lay.dis.sum()),
        "messages": dict(sorted(counts.items())),
        "gps_drones": gps_drones,
        "out": str(out),
    }


def review_layout(summary: dict, campaign: Campaign, has_pred: bool, has_truth: bool) -> dict:
    topics = summary["messages"]
    three_d = {"/review/labels": fx.cloud_settings()}
    if "/review/disagreement" in topics:
        three_d["/review/disagreement"] = fx.cloud_settings(point_size=9.0)
    if has_pred:
        three_d["/review/predictions"] = fx.cloud_settings(visible=False)
    if has_truth:
        three_d["/review/truth"] = fx.cloud_settings(visible=False)
    three_d["/radar/points"] = {
        "visible": False,
        "colorMode": "colormap",
        "colorMap": "turbo",
        "colorField": "power",
        "pointSize": 4.0,
        "pointShape": "circle",
        "decayTime": 1.0,
    }
    for t in ("/review/regions", "/review/boxes"):
        if t in topics:
            three_d[t] = {"visible": True}
    for d in summary["gps_drones"]:
        three_d[f"/pose/{d}"] = {"visible": True, "type": "axis", "axisScale": 2.0}
    series = [(f"/review/rates/labels.{c}", f"label {c}", CLASS_COLOURS[c]) for c in CLASS_NAMES]
    if has_pred:
        series += [
            (f"/review/rates/predictions.{c}", f"model {c}", CLASS_COLOURS[c]) for c in CLASS_NAMES
        ]
    gs = campaign.ground_station
    map_topics = [f"/gps/{d}" for d in summary["gps_drones"]]
    if "/review/regions_geojson" in topics:
        map_topics.append("/review/regions_geojson")
    classes = {d: spec.class_ for d, spec in campaign.targets.items()}
    colours = {
        f"/gps/{d}": CLASS_COLOURS[classes[d]] if classes.get(d) else "#ffffff"
        for d in summary["gps_drones"]
    }
    return fx.layout(
        three_d, BODY, map_topics, (gs.lat_deg, gs.lon_deg), series, map_colours=colours
    )


# --------------------------------------------------------------------------------------
# Inputs from a pipeline run
# --------------------------------------------------------------------------------------

LABELED = paths.LABELED_POINTS
SYNC = paths.SYNC_POINTS
GPS_LABELS = paths.GPS_LABELS
POSES = paths.INGEST_POSES
SYNC_REPORT = paths.SYNC_REPORT
REVIEW_DIR = "reports/review"  # the review queue (not a DVC output)
HOST_COLUMNS = ("host_e", "host_n", "host_u", "host_yaw_deg", "host_pitch_deg", "host_roll_deg")


def radar_frames_in_file(path: Path, topic: str) -> int | None:
    """Messages on the radar topic by the MCAP's summary (None without statistics); a clear
    error for a file that is not an MCAP or has no such topic."""
    from mcap.reader import make_reader

    try:
        with path.open("rb") as fh:
            summary = make_reader(fh).get_summary()
    except Exception as exc:  # noqa: BLE001 - any reader failure: not a usable MCAP
        raise ReviewInputError(
            f"{path}: not a readable MCAP ({type(exc).__name__}: {exc})"
        ) from None
    if summary is None:
        return None
    chans = {c.topic: c.id for c in summary.channels.values()}
    if topic not in chans:
        raise ReviewInputError(
            f"{path}: no topic {topic!r} (campaign.yaml radar.topic); topics: {sorted(chans)}"
        )
    stats = summary.statistics
    return None if stats is None else int(stats.channel_message_counts.get(chans[topic], 0))


def load_inputs(
    recording_path: str | Path,
    campaign_dir: str | Path,
    root: str | Path = ".",
    predictions: pl.DataFrame | None = None,
    model_name: str | None = None,
) -> ReviewInputs:
    """Everything a review of one recording shows, from a pipeline run under ``root``.

    The returns and labels come from processed/labeled/points (ingest's cleaned returns, the
    same as the MCAP's minus what ingest dropped and counted), UTC times and host poses from
    processed/sync/points, GPS labels from processed/labels/gps.parquet, flight-log rows from
    processed/ingest/poses (clock offsets as sync applied them: reports/data/sync.json)."""
    recording_path, root, campaign_dir = Path(recording_path), Path(root), Path(campaign_dir)
    if not recording_path.is_file():
        raise ReviewInputError(f"{recording_path}: no such recording file")
    rec = recording_path.stem
    campaign = load_campaign(campaign_dir)
    frames_in_file = radar_frames_in_file(recording_path, campaign.radar.topic)
    files = {"labels": root / LABELED / f"{rec}.parquet", "sync": root / SYNC / f"{rec}.parquet"}
    for what, f in files.items():
        if not f.is_file():
            raise ReviewInputError(
                f"{f}: missing; the review reads the pipeline's {what} of recording {rec!r} "
                f"(run `dvc repro merge_labels`, or pass --root to the run that has them)"
            )
    labeled = pl.read_parquet(files["labels"])
    sync = pl.read_parquet(files["sync"], columns=[*KEY, "t_utc_ns", *HOST_COLUMNS])
    points = labeled.sort(list(KEY)).join(sync, on=list(KEY), how="left", maintain_order="left")
    missing = int(points["t_utc_ns"].null_count())
    if missing:
        raise ReviewInputError(
            f"{files['sync']}: {missing} returns of {files['labels']} have no sync row "
            f"(stale outputs? rerun sync and merge_labels)"
        )
    truth = None
    tf = campaign_dir / "truth" / f"{rec}.parquet"
    if tf.is_file():
        t = pl.read_parquet(tf, columns=["stamp_ns", "point", "label"])
        truth = t.select(
            pl.lit(rec).alias("recording"),
            pl.col("stamp_ns").cast(pl.Int64),
            pl.col("point").cast(pl.Int32),
            pl.col("label").replace_strict(CLASS_IDS, return_dtype=pl.Int8).alias("truth"),
        )
    gps = None
    if (root / GPS_LABELS).is_file():
        gps = read_table(root / GPS_LABELS).filter(pl.col("recording") == rec)
    poses = read_table(root / POSES) if (root / POSES).exists() else None
    offsets = {d: spec.clock_offset_s for d, spec in campaign.drones.items()}
    if (root / SYNC_REPORT).is_file():
        applied = json.loads((root / SYNC_REPORT).read_text()).get("offsets", {})
        offsets.update({d: float(o["applied_s"]) for d, o in applied.items() if "applied_s" in o})
    regions = load_regions(campaign_dir)
    boxes = []
    bf = box_files(campaign_dir).get(rec)
    if bf is not None:
        boxes = load_boxes(bf)
    if predictions is not None:
        predictions = predictions.filter(pl.col("recording") == rec)
    return ReviewInputs(
        recording=rec,
        campaign=campaign,
        points=points,
        predictions=predictions,
        truth=truth,
        gps=gps,
        poses=poses,
        offsets_s=offsets,
        regions=regions,
        boxes=boxes,
        model_name=model_name,
        frames_in_file=frames_in_file,
    )


def write_queue(
    inp: ReviewInputs, out_dir: Path, threshold: float, interval_s: float
) -> tuple[Path, Path, int]:
    """reports/review/<recording>.md|csv."""
    r = per_return(inp, threshold)
    gps_classes = tuple(
        sorted({CLASS_IDS[d.class_] for d in inp.campaign.targets.values() if d.class_})
    )
    q = review_queue(inp.points["t_utc_ns"].to_numpy(), r, interval_s, gps_classes)
    scored = [k for k in ("label_vs_model", "gps_vs_model", "low_confidence") if k in q.columns]
    meta = {
        "interval_s": interval_s,
        "threshold": threshold,
        "model": inp.model_name,
        "score": " + ".join(scored) if scored else "label_vs_truth",
    }
    md, csv = out_dir / f"{inp.recording}.md", out_dir / f"{inp.recording}.csv"
    write_text(queue_markdown(inp.recording, q, meta), md)
    with atomic_file(csv) as tmp:
        q.write_csv(tmp, line_terminator="\n")
    return md, csv, q.height
