"""Live serving: a real WebSocket client on 127.0.0.1 subscribes to the Foxglove
server of core.outputs.live and decodes the points, tracks (protobuf) and alerts (JSON) it
receives. Bounded: every wait has a timeout; the server listens on 127.0.0.1 only."""

from __future__ import annotations

import asyncio
import base64
import json

import numpy as np
import polars as pl
import pytest

from pipeline.core.base.params import TracksParams
from pipeline.core.base.schema import CLASS_IDS
from pipeline.core.tracking.detections import proba_from_confidence
from pipeline.core.tracking.recording import PROB_COLUMNS

aiohttp = pytest.importorskip("aiohttp")
pytest.importorskip("foxglove")
pytest.importorskip("google.protobuf")

from pipeline.core.outputs import live  # noqa: E402


def window_points(k: int, rng) -> pl.DataFrame:
    """A mini approaching head-on from 60 m at 10 m/s (radar frame), plus ground."""
    t = 0.2 * k
    tgt = np.array([60 - 10 * t, 1.0, 0.0]) + rng.normal(0, 0.3, (6, 3))
    gnd = np.column_stack([rng.uniform(5, 80, 10), rng.uniform(-20, 20, 10), np.full(10, -30)])
    xyz = np.concatenate([tgt, gnd])
    r = np.linalg.norm(xyz, axis=1)
    dop = np.r_[-10 * tgt[:, 0] / r[:6], np.zeros(10)]
    lab = np.r_[np.full(6, CLASS_IDS["mini"]), np.zeros(10, int)]
    proba = proba_from_confidence(lab, np.full(16, 0.9))
    return pl.DataFrame(
        {
            "x": xyz[:, 0], "y": xyz[:, 1], "z": xyz[:, 2], "doppler": dop,
            "label": lab.astype(np.int8), "confidence": np.full(16, 0.9, np.float32),
            **{c: proba[:, i] for i, c in enumerate(PROB_COLUMNS)},
        }
    )  # fmt: skip


def _protobuf_class(schema_b64: str, name: str):
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(schema_b64))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(name))


async def _client(port: int, publish, n_windows: int):
    got = {live.POINTS_TOPIC: [], live.TRACKS_TOPIC: [], live.ALERTS_TOPIC: []}
    async with aiohttp.ClientSession() as s:
        async with s.ws_connect(
            f"ws://127.0.0.1:{port}", protocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]
        ) as ws:
            channels = {}
            while len(channels) < 3:
                msg = await asyncio.wait_for(ws.receive(), 5)
                if msg.type == aiohttp.WSMsgType.TEXT:
                    d = json.loads(msg.data)
                    if d.get("op") == "advertise":
                        for ch in d["channels"]:
                            channels[ch["id"]] = ch
            subs = {i + 1: ch for i, ch in enumerate(channels.values())}
            await ws.send_str(
                json.dumps(
                    {
                        "op": "subscribe",
                        "subscriptions": [
                            {"id": sid, "channelId": ch["id"]} for sid, ch in subs.items()
                        ],
                    }
                )
            )
            await asyncio.sleep(0.3)  # the server registers the subscriptions
            await asyncio.get_running_loop().run_in_executor(None, publish)
            deadline = asyncio.get_running_loop().time() + 10
            while sum(map(len, got.values())) < 3 * n_windows:
                left = deadline - asyncio.get_running_loop().time()
                if left <= 0:
                    break
                msg = await asyncio.wait_for(ws.receive(), left)
                if msg.type == aiohttp.WSMsgType.BINARY:
                    sid, t, payload = live.decode_message_data(msg.data)
                    got[subs[sid]["topic"]].append((t, payload, subs[sid]))
    return got


def test_live_server_serves_points_tracks_and_alerts_to_a_websocket_client():
    server = live.LiveServer(host="127.0.0.1", port=0)
    tracker = live.LiveTracker(TracksParams())
    rng = np.random.default_rng(0)
    n = 12
    t0 = 1_700_000_000_000_000_000

    def publish():
        for k in range(n):
            pts = window_points(k, rng)
            t_ns = t0 + k * 200_000_000
            server.publish(k, t_ns, pts, tracker.step(k, t_ns, pts))

    try:
        got = asyncio.run(asyncio.wait_for(_client(server.port, publish, n), 20))
    finally:
        server.close()
    assert all(len(v) == n for v in got.values()), {k: len(v) for k, v in got.items()}
    # points: protobuf foxglove.PointCloud with 16 returns
    _, payload, ch = got[live.POINTS_TOPIC][0]
    assert ch["encoding"] == "protobuf" and ch["schemaName"] == "foxglove.PointCloud"
    pc = _protobuf_class(ch["schema"], "foxglove.PointCloud").FromString(payload)
    assert len(pc.data) == 16 * pc.point_stride and [f.name for f in pc.fields][3] == "label"
    # tracks: the mini confirmed after 3 windows, a cube, arrow and text per track
    _, payload, ch = got[live.TRACKS_TOPIC][-1]
    su = _protobuf_class(ch["schema"], "foxglove.SceneUpdate").FromString(payload)
    assert len(su.entities) == 1
    e = su.entities[0]
    assert e.id.startswith("track/") and len(e.cubes) == len(e.arrows) == 1
    assert e.texts[0].text.startswith("mini") and "CPA" in e.texts[0].text
    # alerts: JSON; head-on within 60 m: a warning (CPA ~1 m in < 10 s)
    last = json.loads(got[live.ALERTS_TOPIC][-1][1])
    assert last["window"] == n - 1 and last["alerts"][0]["level"] == "warning"
    assert last["alerts"][0]["text"].startswith("warning: mini, CPA")


def test_arrow_quaternion_turns_x_onto_the_velocity():
    from scipy.spatial.transform import Rotation

    for v in ([3.0, 0, 0], [0, 2.0, 0], [1.0, -2.0, 0.5], [-1.0, 0, 0], [0, 0, 0]):
        r = Rotation.from_quat(live.quat_xyzw(v))
        n = np.linalg.norm(v)
        want = np.asarray(v) / n if n else np.array([1.0, 0, 0])
        np.testing.assert_allclose(r.apply([1.0, 0, 0]), want, atol=1e-9)
