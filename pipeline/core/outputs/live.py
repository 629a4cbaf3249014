"""Live serving: labelled points, tracks and alerts of `predict --follow --serve`
over the Foxglove WebSocket protocol (foxglove-sdk), on 127.0.0.1 by default.

Channels (foxglove-sdk's protobuf schemas, so Foxglove's 3D panel shows them as they are):
- `/live/points` (foxglove.PointCloud, frame `radar`): each window's returns, fields x y z
  (float32), label (uint8 class id) and confidence (float32);
- `/live/tracks` (foxglove.SceneUpdate, frame `radar`): one entity per confirmed track (a
  cube in its class colour, a velocity arrow, a text 'class p | range | CPA in TCPA');
- `/live/alerts` (JSON): one message per window, the confirmed tracks' alerts.

`--follow` reads no flight log, so the live tracker works in the radar frame: positions
relative to the host, velocities relative to it, the Doppler as the relative radial
velocity. Closest approach needs only that relative motion; a host that turns fast rotates
the frame under the tracks (the batch `track` stage and `predict --tracks` work in ENU).
"""

from __future__ import annotations

import json
import struct

import numpy as np
import polars as pl

from pipeline.core.base.schema import CLASS_NAMES, class_rgb
from pipeline.core.tracking.cpa import ALERT_LEVELS, alert_text
from pipeline.core.tracking.detections import detect
from pipeline.core.tracking.recording import (
    HostTrack,
    point_proba,
    tracker_config,
    window_rows,
)
from pipeline.core.tracking.tracker import Tracker

POINTS_TOPIC = "/live/points"
TRACKS_TOPIC = "/live/tracks"
ALERTS_TOPIC = "/live/alerts"
FRAME = "radar"
ALERT_SCHEMA = {
    "type": "object",
    "properties": {
        "t_ns": {"type": "integer"},
        "window": {"type": "integer"},
        "alerts": {
            "type": "array",
            "items": {
                "type": "object",
                "properties": {
                    "track_id": {"type": "integer"},
                    "class": {"type": "string"},
                    "level": {"type": "string"},
                    "range_m": {"type": "number"},
                    "cpa_m": {"type": "number"},
                    "tcpa_s": {"type": "number"},
                    "text": {"type": "string"},
                },
            },
        },
    },
}


class LiveTracker:
    """Per window of `--follow` (its returns, radar frame, and their predictions): the
    tracker's confirmed tracks, one dict per track (track_dicts)."""

    def __init__(self, p):
        self.p = p
        self.tracker = Tracker(tracker_config(p))
        self.t0: int | None = None
        self.zero = np.zeros(3)

    def step(self, window: int, t_ns: int, points: pl.DataFrame) -> pl.DataFrame:
        if self.t0 is None:
            self.t0 = int(t_ns)
        t_s = (int(t_ns) - self.t0) / 1e9
        if points.height:
            xyz = points.select("x", "y", "z").to_numpy().astype(np.float64)
            det = detect(
                np.zeros(points.height, np.int64),
                np.full(points.height, t_s),
                xyz,
                points["doppler"].to_numpy().astype(np.float64),
                point_proba(points),
                hazard_classes=self.p.hazard_classes,
                eps_m=self.p.eps_m,
                doppler_scale_s=self.p.doppler_scale_s,
                min_returns=self.p.min_returns,
                min_returns_by_class=self.p.min_returns_by_class,
            )
        else:
            from pipeline.core.tracking.detections import empty_detections

            det = empty_detections()
        st = self.tracker.step(t_s, det, self.zero, self.zero)
        if not st.confirmed.any():
            return []
        host = HostTrack(
            np.array([window]), np.array([int(t_ns)]), np.zeros((1, 3)), np.zeros((1, 3))
        )
        return track_dicts(window_rows(st, st.confirmed, det, host, 0, self.p))


def track_dicts(c: dict[str, np.ndarray]) -> list[dict]:
    """window_rows' columns as one dict per track (the tracks table's names, no cov): the
    live path builds its messages from these, no DataFrame per window."""
    x = c["x"].tolist()
    return [
        {
            "track_id": tid,
            "window": w,
            "t_ns": t,
            "class": CLASS_NAMES[k],
            "probability": pr,
            "e": xi[0],
            "n": xi[1],
            "u": xi[2],
            "ve": xi[3],
            "vn": xi[4],
            "vu": xi[5],
            "updated": up,
            "n_returns": nr,
            "range_m": rg,
            "bearing_deg": b,
            "elevation_deg": el,
            "closing_mps": cl,
            "cpa_m": cp,
            "tcpa_s": tc,
            "alert": ALERT_LEVELS[a],
        }
        for tid, w, t, k, pr, xi, up, nr, rg, b, el, cl, cp, tc, a in zip(
            c["track_id"].tolist(),
            c["window"].tolist(),
            c["t_ns"].tolist(),
            c["class_id"].tolist(),
            c["probability"].tolist(),
            x,
            c["updated"].tolist(),
            c["n_returns"].tolist(),
            c["range_m"].tolist(),
            c["bearing_deg"].tolist(),
            c["elevation_deg"].tolist(),
            c["closing_mps"].tolist(),
            c["cpa_m"].tolist(),
            c["tcpa_s"].tolist(),
            c["alert_level"].tolist(),
        )
    ]


def _ts(t_ns: int):
    from foxglove.messages import Timestamp

    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return Timestamp(sec=sec, nsec=nsec)


def _colour(name: str, a: float):
    from foxglove.messages import Color

    r, g, b = class_rgb(name)
    return Color(r=r / 255, g=g / 255, b=b / 255, a=a)


def quat_xyzw(v) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) turning +x onto the direction of v, identity for 0
    (scalar arithmetic: this runs per track and window): the rotation about x cross v,
    axis (0, -dz, dy), w = 1 + dx, normalised."""
    vx, vy, vz = (float(a) for a in v)
    s = (vx * vx + vy * vy + vz * vz) ** 0.5
    if s < 1e-9:
        return 0.0, 0.0, 0.0, 1.0
    dx, dy, dz = vx / s, vy / s, vz / s
    w = 1.0 + dx
    if w < 1e-9:
        return 0.0, 0.0, 1.0, 0.0
    norm = (dz * dz + dy * dy + w * w) ** 0.5
    return 0.0, -dz / norm, dy / norm, w / norm


def _quat(v):
    from foxglove.messages import Quaternion

    x, y, z, w = quat_xyzw(v)
    return Quaternion(x=x, y=y, z=z, w=w)


def point_cloud(t_ns: int, points: pl.DataFrame):
    """The window's returns as foxglove.PointCloud: x y z float32, label uint8, confidence."""
    from foxglove.messages import (
        PackedElementField,
        PackedElementFieldNumericType,
        PointCloud,
        Pose,
        Quaternion,
        Vector3,
    )

    n = points.height
    rec = np.zeros(n, np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("label", "u1"),
                                ("confidence", "<f4")], align=False))  # fmt: skip
    for c in ("x", "y", "z", "confidence"):
        if n:
            rec[c] = points[c].to_numpy()
    if n:
        rec["label"] = points["label"].to_numpy()
    f32, u8 = PackedElementFieldNumericType.Float32, PackedElementFieldNumericType.Uint8
    fields = [
        PackedElementField(name="x", offset=0, type=f32),
        PackedElementField(name="y", offset=4, type=f32),
        PackedElementField(name="z", offset=8, type=f32),
        PackedElementField(name="label", offset=12, type=u8),
        PackedElementField(name="confidence", offset=13, type=f32),
    ]
    return PointCloud(
        timestamp=_ts(t_ns),
        frame_id=FRAME,
        pose=Pose(
            position=Vector3(x=0.0, y=0.0, z=0.0), orientation=Quaternion(x=0, y=0, z=0, w=1)
        ),
        point_stride=rec.dtype.itemsize,
        fields=fields,
        data=rec.tobytes(),
    )


def scene_update(t_ns: int, tracks: list[dict], lifetime_ns: int = 400_000_000):
    from foxglove.messages import (
        ArrowPrimitive,
        CubePrimitive,
        Duration,
        KeyValuePair,
        Pose,
        Quaternion,
        SceneEntity,
        SceneUpdate,
        TextPrimitive,
        Vector3,
    )

    from pipeline.core.outputs.track_scene import label_text

    ents = []
    for r in tracks:
        p = Vector3(x=r["e"], y=r["n"], z=r["u"])
        ident = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        v = (r["ve"], r["vn"], r["vu"])
        col = _colour(r["class"], 0.6)
        ents.append(
            SceneEntity(
                timestamp=_ts(t_ns),
                frame_id=FRAME,
                id=f"track/{r['track_id']}",
                lifetime=Duration(sec=0, nsec=lifetime_ns),
                cubes=[
                    CubePrimitive(
                        pose=Pose(position=p, orientation=ident),
                        size=Vector3(x=2.0, y=2.0, z=2.0),
                        color=col,
                    )
                ],
                arrows=[
                    ArrowPrimitive(
                        pose=Pose(position=p, orientation=_quat(v)),
                        shaft_length=max(sum(a * a for a in v) ** 0.5, 0.1),
                        shaft_diameter=0.3,
                        head_length=0.8,
                        head_diameter=0.8,
                        color=col,
                    )
                ],
                texts=[
                    TextPrimitive(
                        pose=Pose(
                            position=Vector3(x=r["e"], y=r["n"], z=r["u"] + 2.0), orientation=ident
                        ),  # fmt: skip
                        billboard=True,
                        font_size=14.0,
                        scale_invariant=True,
                        color=_colour(r["class"], 1.0),
                        text=label_text(r),
                    )
                ],
                metadata=[KeyValuePair(key="alert", value=r["alert"])],
            )
        )
    return SceneUpdate(entities=ents)


def alerts_message(window: int, t_ns: int, tracks: list[dict]) -> dict:
    out = []
    for r in (r for r in tracks if r["alert"] != "none"):
        out.append(
            {
                "track_id": int(r["track_id"]),
                "class": r["class"],
                "level": r["alert"],
                "range_m": float(r["range_m"]),
                "cpa_m": float(r["cpa_m"]),
                "tcpa_s": float(r["tcpa_s"]),
                "text": alert_text(
                    r["class"],
                    ALERT_LEVELS.index(r["alert"]),
                    r["cpa_m"],
                    r["tcpa_s"],
                    r["range_m"],
                ),  # fmt: skip
            }
        )
    return {"t_ns": int(t_ns), "window": int(window), "alerts": out}


class LiveServer:
    """A Foxglove WebSocket server with the three channels; `publish` one window."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, name: str = "radar-hazard"):
        import foxglove
        from foxglove.channels import PointCloudChannel, SceneUpdateChannel

        self.context = foxglove.Context()
        self.server = foxglove.start_server(name=name, host=host, port=port, context=self.context)
        self.points = PointCloudChannel(POINTS_TOPIC, context=self.context)
        self.tracks = SceneUpdateChannel(TRACKS_TOPIC, context=self.context)
        self.alerts = foxglove.Channel(
            ALERTS_TOPIC, schema=ALERT_SCHEMA, message_encoding="json", context=self.context
        )

    @property
    def port(self) -> int:
        return int(self.server.port)

    def publish(self, window: int, t_ns: int, points: pl.DataFrame, tracks: list[dict]):
        self.points.log(point_cloud(t_ns, points), log_time=int(t_ns))
        self.tracks.log(scene_update(t_ns, tracks), log_time=int(t_ns))
        self.alerts.log(json.dumps(alerts_message(window, t_ns, tracks)).encode(),
                        log_time=int(t_ns))  # fmt: skip

    def close(self) -> None:
        self.server.stop()


def decode_message_data(frame: bytes) -> tuple[int, int, bytes]:
    """A Foxglove WebSocket binary MessageData frame: (subscription id, log time, payload)."""
    if not frame or frame[0] != 1:
        raise ValueError(f"not a MessageData frame (opcode {frame[:1]!r})")
    sub, t = struct.unpack_from("<IQ", frame, 1)
    return sub, t, bytes(frame[13:])


__all__ = [
    "ALERTS_TOPIC",
    "CLASS_NAMES",
    "LiveServer",
    "LiveTracker",
    "POINTS_TOPIC",
    "TRACKS_TOPIC",
    "decode_message_data",
]
