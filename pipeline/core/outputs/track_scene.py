"""Tracks and the obstacle map as Foxglove messages (foxglove_msgs, ROS 2 dicts for
core.outputs.foxglove's writers): per window one SceneUpdate on /tracks/scene with one
entity per confirmed track (a cube in its class colour, a velocity arrow, a text
'class p | range | CPA in TCPA | alert'), one LocationFix per track and window on /tracks/gps
(frame_id `track/<id>`), and the obstacle map as one SceneUpdate of voxel cubes on
/tracks/obstacles (frame `map`, ENU about the ground station)."""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline.core.base.geo import enu_to_geodetic
from pipeline.core.base.schema import class_rgb
from pipeline.core.outputs import foxglove as fx

SCENE_TOPIC = "/tracks/scene"
GPS_TOPIC = "/tracks/gps"
OBSTACLE_TOPIC = "/tracks/obstacles"
MAP = "map"
TRACK_BOX_M = 2.0
ALERT_RGB = {"warning": (220, 0, 0), "caution": (255, 160, 0)}


def _entity(t_ns: int, eid: str, lifetime_ns: int, **prims) -> dict:
    e = {
        "timestamp": fx.stamp(t_ns),
        "frame_id": MAP,
        "id": eid,
        "lifetime": fx.stamp(lifetime_ns),
        "frame_locked": False,
        "metadata": prims.pop("metadata", []),
    }
    for k in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        e[k] = prims.get(k, [])
    return e


def _arrow_quaternion(v: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) turning +x onto the direction of v (identity for 0)."""
    s = float(np.linalg.norm(v))
    if s < 1e-9:
        return np.array([0.0, 0.0, 0.0, 1.0])
    d = v / s
    axis = np.cross([1.0, 0.0, 0.0], d)
    w = 1.0 + d[0]
    if w < 1e-9:  # opposite: half turn about z
        return np.array([0.0, 0.0, 1.0, 0.0])
    q = np.r_[axis, w]
    return q / np.linalg.norm(q)


def label_text(row: dict) -> str:
    txt = (
        f"{row['class']} {row['probability']:.2f} | {row['range_m']:.0f} m | "
        f"CPA {row['cpa_m']:.0f} m in {row['tcpa_s']:.0f} s"
    )
    return txt if row["alert"] == "none" else f"{txt} | {row['alert'].upper()}"


def track_entities(rows: list[dict], t_ns: int, lifetime_ns: int) -> list[dict]:
    out = []
    for r in rows:
        p = np.array([r["e"], r["n"], r["u"]])
        v = np.array([r["ve"], r["vn"], r["vu"]])
        rgb = ALERT_RGB.get(r["alert"], class_rgb(r["class"]))
        col = fx.colour(class_rgb(r["class"]), 0.6)
        speed = float(np.linalg.norm(v))
        ident = fx.pose(p, [0.0, 0.0, 0.0, 1.0])
        out.append(
            _entity(
                t_ns,
                f"track/{r['track_id']}",
                lifetime_ns,
                cubes=[
                    {
                        "pose": ident,
                        "size": {"x": TRACK_BOX_M, "y": TRACK_BOX_M, "z": TRACK_BOX_M},
                        "color": col,
                    }
                ],
                arrows=[
                    {
                        "pose": fx.pose(p, _arrow_quaternion(v)),
                        "shaft_length": max(speed, 0.1),  # 1 s of motion
                        "shaft_diameter": 0.3,
                        "head_length": 0.8,
                        "head_diameter": 0.8,
                        "color": col,
                    }
                ],
                texts=[
                    {
                        "pose": fx.pose(p + [0.0, 0.0, TRACK_BOX_M], [0.0, 0.0, 0.0, 1.0]),
                        "billboard": True,
                        "font_size": 14.0,
                        "scale_invariant": True,
                        "color": fx.colour(rgb, 1.0),
                        "text": label_text(r),
                    }
                ],
                metadata=[
                    {"key": "class", "value": r["class"]},
                    {"key": "alert", "value": r["alert"]},
                    {"key": "cpa_m", "value": f"{r['cpa_m']:.1f}"},
                    {"key": "tcpa_s", "value": f"{r['tcpa_s']:.1f}"},
                ],
            )
        )
    return out


def track_messages(
    tracks: pl.DataFrame, origin: tuple[float, float, float] | None, window_ms: float = 200.0
) -> dict[str, list[tuple[int, dict]]]:
    """topic -> [(log time ns, message)] for the tracks table: a SceneUpdate per window and,
    with the ground station's `origin` (lat, lon, alt), a LocationFix per track and window."""
    life = int(2 * window_ms * 1e6)  # an entity lives two windows unless refreshed
    scene, gps = [], []
    if tracks.height:
        lat = lon = alt = None
        if origin is not None:
            lat, lon, alt = enu_to_geodetic(
                tracks["e"].to_numpy(), tracks["n"].to_numpy(), tracks["u"].to_numpy(), origin
            )
        rows = tracks.to_dicts()
        t = tracks["t_ns"].to_numpy()
        starts = np.flatnonzero(np.r_[True, t[1:] != t[:-1]])
        ends = np.r_[starts[1:], t.size]
        for a, b in zip(starts, ends):
            tn = int(t[a])
            scene.append((tn, {"deletions": [], "entities": track_entities(rows[a:b], tn, life)}))
            if lat is None:
                continue
            for k in range(a, b):
                # the state's position covariance, ENU (m^2), as LocationFix's KNOWN type
                cov = np.asarray(rows[k]["cov"], dtype=np.float64).reshape(6, 6)[:3, :3]
                gps.append(
                    (
                        tn,
                        {
                            "timestamp": fx.stamp(tn),
                            "frame_id": f"track/{rows[k]['track_id']}",
                            "latitude": float(lat[k]),
                            "longitude": float(lon[k]),
                            "altitude": float(alt[k]),
                            "position_covariance": [float(x) for x in cov.ravel()],
                            "position_covariance_type": 3,
                        },
                    )
                )
    out = {SCENE_TOPIC: scene}
    if origin is not None:
        out[GPS_TOPIC] = gps
    return out


def obstacle_message(centres: np.ndarray, voxel_m: float, t_ns: int) -> dict:
    """The obstacle map as one SceneUpdate entity of voxel cubes (lives forever)."""
    col = fx.colour(class_rgb("infrastructure"), 0.35)
    cubes = [
        {
            "pose": fx.pose(c, [0.0, 0.0, 0.0, 1.0]),
            "size": {"x": voxel_m, "y": voxel_m, "z": voxel_m},
            "color": col,
        }
        for c in np.asarray(centres, dtype=np.float64)
    ]
    ent = _entity(t_ns, "obstacles", 0, cubes=cubes)
    return {"deletions": [], "entities": [ent]}


TOPIC_TYPES = {
    SCENE_TOPIC: fx.SCENE_UPDATE,
    GPS_TOPIC: fx.LOCATION_FIX,
    OBSTACLE_TOPIC: fx.SCENE_UPDATE,
}
