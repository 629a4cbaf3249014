"""Latency of the live path: predict --follow --serve on a recording that grows in real time.

    python bench/bench_serve.py [--recording raw/simulated/radar/rec08_mixed.mcap]
        [--model models/pointnet_pose_free] [--seconds 60] [--speed 1.0] [--threads 0]

A recorder thread copies the recording's radar messages, in order, into a new MCAP
(unchunked, flushed after every message) at the pace of their log times (``--speed`` times
real time), while pipeline.tools.predict.follow labels it window by window, tracks the
hazards and serves the points, tracks and alerts over the Foxglove WebSocket protocol on
127.0.0.1. A WebSocket client (aiohttp) subscribes to every channel before the first frame
is written and counts what it receives, so every window is published to a subscriber as in
a real session. Printed: per window, p50 / p90 / p99 / max of follow's latency (from the
read of the frame that closes the window to its messages published), and p50 / p99 of the
share that tracking and publishing add; the messages the client received per channel.
Target: p99 under 50 ms. Needs a trained model: follow reads no flight log, so it labels
with the model on the paper's five inputs (`dvc repro` writes models/pointnet_pose_free).
Writes bench/results/bench_serve.json.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
import socket
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import _common  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
TOPIC = "/radar/points"


def record(src: Path, dst: Path, seconds: float, speed: float, start: threading.Event) -> dict:
    """Copy ``src``'s radar messages of the first ``seconds`` into ``dst`` at their pace."""
    from mcap.reader import make_reader

    start.wait()
    with src.open("rb") as fin:
        it = make_reader(fin).iter_messages(topics=[TOPIC])
        schema, ch, first = next(it)

        def messages():
            yield first.log_time, first.data
            for _, _, msg in it:
                if (msg.log_time - first.log_time) / 1e9 > seconds:
                    return
                yield msg.log_time, msg.data

        return _common.paced_mcap(
            dst,
            (schema.name, schema.encoding, schema.data),
            (ch.topic, ch.message_encoding),
            messages(),
            speed,
            library="bench_serve",
        )


async def _subscribe_and_count(port: int, subscribed: threading.Event, stop: threading.Event):
    import aiohttp

    from pipeline.core.outputs.live import decode_message_data

    got: dict[str, int] = {}
    async with aiohttp.ClientSession() as s:
        deadline = time.perf_counter() + 30
        while True:  # the server starts inside follow, in another thread
            try:
                ws = await s.ws_connect(
                    f"ws://127.0.0.1:{port}",
                    protocols=["foxglove.sdk.v1", "foxglove.websocket.v1"],
                )
                break
            except aiohttp.ClientError:
                if time.perf_counter() > deadline:
                    raise
                await asyncio.sleep(0.05)
        async with ws:
            channels: dict[int, dict] = {}
            while len(channels) < 3:
                msg = await asyncio.wait_for(ws.receive(), 10)
                if msg.type == aiohttp.WSMsgType.TEXT:
                    d = json.loads(msg.data)
                    if d.get("op") == "advertise":
                        channels |= {c["id"]: c for c in d["channels"]}
            subs = {i + 1: c["topic"] for i, c in enumerate(channels.values())}
            got = dict.fromkeys(subs.values(), 0)
            subscriptions = [{"id": i, "channelId": c} for i, c in zip(subs, channels)]
            await ws.send_str(json.dumps({"op": "subscribe", "subscriptions": subscriptions}))
            await asyncio.sleep(0.3)  # the server registers the subscriptions
            subscribed.set()
            while not stop.is_set():
                try:
                    msg = await asyncio.wait_for(ws.receive(), 0.2)
                except TimeoutError:
                    continue
                if msg.type == aiohttp.WSMsgType.BINARY:
                    sid, _, _ = decode_message_data(msg.data)
                    got[subs[sid]] += 1
                elif msg.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED):
                    break
    return got


def main(argv=None) -> int:
    ap = _common.parser("bench_serve", __doc__)
    ap.add_argument("--recording", type=Path, default=REPO / "raw/simulated/radar/rec08_mixed.mcap")
    ap.add_argument("--model", type=Path, default=REPO / "models/pointnet_pose_free")
    ap.add_argument("--seconds", type=float, default=60.0, help="recording time to replay")
    ap.add_argument("--speed", type=float, default=1.0, help="times real time")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    args = ap.parse_args(argv)
    for what, p in (("--recording", args.recording), ("--model", args.model)):
        if not p.exists():
            raise SystemExit(f"bench_serve: {what} {p} does not exist (run `dvc repro` first)")
    import tempfile

    import torch

    from pipeline.tools import predict as P

    if args.threads:
        torch.set_num_threads(args.threads)
    run = _common.Run("bench_serve", args)
    model = P.load_model_checked(args.model)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    subscribed, stop, result = threading.Event(), threading.Event(), {}

    def client():
        result["received"] = asyncio.run(_subscribe_and_count(port, subscribed, stop))

    with tempfile.TemporaryDirectory() as tmp:
        dst = Path(tmp) / args.recording.name
        rec_info: dict = {}
        rec = threading.Thread(
            target=lambda: rec_info.update(
                record(args.recording, dst, args.seconds, args.speed, subscribed)
            )
        )
        cl = threading.Thread(target=client)
        lines = io.StringIO()
        rec.start()
        cl.start()
        with contextlib.redirect_stdout(lines):  # follow's line per window
            summary = P.follow(dst, model, TOPIC, idle_s=30.0, serve=port)
        rec.join()
        time.sleep(0.5)  # the last messages reach the client
        stop.set()
        cl.join()
    lat, served = summary["latency_ms"], summary["served"]["track_and_publish_ms"]
    received = result.get("received", {})
    print(
        f"{summary['windows']} windows ({rec_info['frames']} frames, {args.seconds:.0f} s of "
        f"{args.recording.stem} at {args.speed:g}x, {torch.get_num_threads()} torch threads): "
        f"latency p50 {lat['p50']:.2f} ms, p90 {lat['p90']:.2f}, p99 {lat['p99']:.2f}, "
        f"max {lat['max']:.2f}; tracking + publishing p50 {served['p50']:.2f}, "
        f"p99 {served['p99']:.2f}; client received {received}"
    )
    run.row(
        part="window labelled, tracked, published",
        windows=summary["windows"],
        p50_ms=lat["p50"],
        p90_ms=lat["p90"],
        p99_ms=lat["p99"],
        max_ms=lat["max"],
        received=sum(received.values()),
    )
    run.row(
        part="of which tracking + publishing",
        windows=summary["windows"],
        p50_ms=served["p50"],
        p99_ms=served["p99"],
    )
    run.finish(
        {
            "part": "per window",
            "windows": "windows",
            "p50_ms": "p50 ms",
            "p90_ms": "p90 ms",
            "p99_ms": "p99 ms",
            "max_ms": "max ms",
            "received": "messages received",
        },
        note=f"{args.recording.stem}, {args.seconds:.0f} s replayed at {args.speed:g}x real "
        f"time, model {args.model.name} ({model.name}), {torch.get_num_threads()} torch "
        f"threads; target p99 < 50 ms",
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
