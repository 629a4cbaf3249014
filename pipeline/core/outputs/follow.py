"""Follow mode: label a radar recording window by window while it is being written.

    for w in follow_recording(path, model, clean=points_table):
        print(w.window, w.returns, w.latency_ms)

``tail_messages`` reads an MCAP file that another process is still writing: a file object
whose ``read`` waits for the bytes to appear (polling), under mcap's StreamReader, so every
record is seen as soon as the writer flushes it (unchunked recordings, or small chunks);
it ends at the file's footer, or after ``idle_s`` without new bytes.

``FollowLabeller`` buffers the frames of the current 200 ms window; the first frame of a
later window closes it, and the closed window is cleaned as ingest cleans it, packed as
the window stage packs it (same per-window seed, window ids counted from the recording's
first return) and classified: the labels equal batch ``predict``'s for every return.
``latency_ms`` is the time from reading the closing frame (the earliest moment the window
is known to be complete) to its labels being ready: decode, clean, pack, infer.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.dataset.packing import window_length_ns
from pipeline.core.inputs.radar_layouts import wanted_names
from pipeline.core.inputs.radar_mcap import (
    RADAR_FIELDS,
    Layout,
    RadarRecording,
    _FastDecoder,
    _resolve_fields,
    _struct_dtype,
    cloud_header_problem,
)
from pipeline.core.learning.inference import _window_params, predict_returns


class _TailFile:
    """Read-only view of a growing file: ``read(n)`` waits until n bytes are there.

    Deliberately not an io.RawIOBase: mcap's StreamReader wraps those in a BufferedReader,
    whose 8 KiB read-ahead would wait for several frames more (measured: ~200 ms of added
    latency at 20 Hz); a plain object gets each record's exact length asked for."""

    def __init__(self, path: Path, poll_s: float, idle_s: float):
        self._f = open(path, "rb")  # noqa: SIM115 - closed in close()
        self._poll, self._idle = poll_s, idle_s

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0:
            return self._f.read()
        out = bytearray()
        waited = 0.0
        while len(out) < n:
            chunk = self._f.read(n - len(out))
            if chunk:
                out += chunk
                waited = 0.0
                continue
            if waited >= self._idle:
                break  # the writer stopped: a short read ends the stream
            time.sleep(self._poll)
            waited += self._poll
        return bytes(out)

    def close(self) -> None:
        self._f.close()


@dataclass
class Frame:
    stamp_ns: int
    columns: dict[str, np.ndarray]  # RADAR_FIELDS -> (n,) float32
    read_at: float  # time.perf_counter() when its record was read


def tail_messages(
    path: str | Path, topic: str, poll_s: float = 0.002, idle_s: float = 2.0
) -> Iterator[Frame]:
    """Radar frames of ``topic`` from a (possibly still growing) MCAP file, as they appear."""
    from mcap.records import Channel, DataEnd, Footer, Message, Schema
    from mcap.stream_reader import StreamReader

    path = Path(path)
    deadline = time.perf_counter() + idle_s
    while not path.exists():  # the recorder may not have created it yet
        if time.perf_counter() > deadline:
            raise FileNotFoundError(f"{path}: no such recording (waited {idle_s:.1f} s)")
        time.sleep(poll_s)
    fh = _TailFile(path, poll_s, idle_s)
    channel_id = None
    dec = _FastDecoder()
    dtypes: dict[Layout, np.dtype] = {}
    # The contract's default field names and aliases (campaign.yaml's radar preset / field
    # mapping / doppler_sign / stamp mode are not applied in follow mode).
    want = wanted_names(None, None)
    try:
        reader = StreamReader(fh, skip_magic=False)
        try:
            for rec in reader.records:
                if isinstance(rec, Channel) and rec.topic == topic:
                    channel_id = rec.id
                elif isinstance(rec, Message) and rec.channel_id == channel_id:
                    read_at = time.perf_counter()
                    out = dec.decode(rec.data)
                    if out is None:
                        raise ValueError(
                            f"{path}: follow mode reads plain little-endian CDR "
                            f"PointCloud2 only (message at log_time {rec.log_time})"
                        )
                    stamp, height, width, layout, row_step, data = out
                    problem = cloud_header_problem(
                        height, width, layout.point_step, row_step, len(data)
                    )
                    if problem or (height > 1 and row_step != width * layout.point_step):
                        raise ValueError(
                            f"{path}: PointCloud2 at stamp {stamp}: "
                            f"{problem or 'padded rows (follow mode reads unpadded clouds)'}"
                        )
                    dt = dtypes.get(layout)
                    if dt is None:
                        resolved = _resolve_fields(layout, path, stamp, want)
                        dt = dtypes[layout] = _struct_dtype(layout, resolved)
                    n = height * width
                    view = np.frombuffer(data, dt, count=n) if n else np.zeros(0, dt)
                    cols = {k: view[k].astype(np.float32) for k in RADAR_FIELDS}
                    yield Frame(stamp, cols, read_at)
                elif isinstance(rec, (DataEnd, Footer)):
                    return
                elif isinstance(rec, Schema):
                    continue
        except (EOFError, struct.error):
            return  # the writer stopped without a footer (idle_s without new bytes)
        except Exception as exc:  # a short read mid-record from mcap's own parser
            if type(exc).__name__ in ("EndOfFile", "InvalidMagic", "RecordLengthLimitExceeded"):
                return
            raise
    finally:
        fh.close()


@dataclass
class WindowLabels:
    window: int
    frames: int
    returns: int
    labels: pl.DataFrame  # predict_returns' columns for this window's returns
    latency_ms: float  # closing frame read -> labels ready
    label_counts: dict[str, int]
    points: pl.DataFrame | None = None  # the window's cleaned returns (x y z doppler ...)


class FollowLabeller:
    """Frames in, labelled windows out (``add`` returns the windows it closed)."""

    def __init__(
        self,
        model,
        recording: str,
        clean: Callable[[str, RadarRecording], tuple[pl.DataFrame, dict]],
        path: Path | None = None,
    ):
        self.model, self.recording, self.clean = model, recording, clean
        self.path = path or Path(recording)
        length_ms, _, _ = _window_params(model)
        self.win_ns = window_length_ns(length_ms)
        self.origin: int | None = None
        self.current: int | None = None
        self.frames: list[Frame] = []

    def _label(self, closing_read_at: float | None) -> WindowLabels | None:
        frames, self.frames = self.frames, []
        if not frames:
            return None
        counts = np.array([len(f.columns["x"]) for f in frames], np.int64)
        rec = RadarRecording(
            path=self.path,
            stamp_ns=np.array([f.stamp_ns for f in frames], np.int64),
            n_points=counts,
            columns={k: np.concatenate([f.columns[k] for f in frames]) for k in RADAR_FIELDS},
        )
        points, _ = self.clean(self.recording, rec)
        if points.height:
            pred = predict_returns(
                points, self.recording, self.model, progress=False, origin_ns=self.origin
            )
        else:
            pred = pl.DataFrame()
        t_ready = time.perf_counter()
        t0 = closing_read_at if closing_read_at is not None else frames[-1].read_at
        names = list(self.model.class_names)
        lab = pred["label"].to_numpy() if pred.height else np.zeros(0, np.int8)
        return WindowLabels(
            window=int(self.current),
            frames=len(frames),
            returns=int(pred.height),
            labels=pred,
            latency_ms=1e3 * (t_ready - t0),
            label_counts={c: int((lab == i).sum()) for i, c in enumerate(names)},
            points=points,
        )

    def add(self, frame: Frame) -> list[WindowLabels]:
        n = len(frame.columns["x"])
        if self.origin is None:
            if n == 0:
                return []  # window 0 starts at the first return (ingest's origin)
            ok = np.isfinite(np.stack([frame.columns[k] for k in RADAR_FIELDS])).all(axis=0)
            if not ok.any():
                return []
            self.origin = frame.stamp_ns
            self.current = 0
        w = (frame.stamp_ns - self.origin) // self.win_ns
        out = []
        if w > self.current:
            closed = self._label(frame.read_at)
            if closed is not None:
                out.append(closed)
            self.current = int(w)
        self.frames.append(frame)
        return out

    def flush(self) -> list[WindowLabels]:
        """The last window (closed by the end of the recording)."""
        closed = self._label(None)
        return [closed] if closed is not None else []


def follow_recording(
    path: str | Path,
    model,
    clean: Callable[[str, RadarRecording], tuple[pl.DataFrame, dict]],
    topic: str = "/radar/points",
    idle_s: float = 2.0,
) -> Iterator[WindowLabels]:
    """Label ``path`` window by window as it grows (or as fast as it reads, if complete)."""
    path = Path(path)
    lab = FollowLabeller(model, path.stem, clean, path)
    for frame in tail_messages(path, topic, idle_s=idle_s):
        yield from lab.add(frame)
    yield from lab.flush()


__all__ = ["FollowLabeller", "Frame", "WindowLabels", "follow_recording", "tail_messages"]
