"""Label a new radar recording with a trained model: ``python -m pipeline.predict``.

    python -m pipeline.predict RECORDING.mcap --model models/pointnet --out OUT.mcap
    python -m pipeline.predict RECORDING.mcap --model models/pointnet --follow
    python -m pipeline.predict RECORDING.mcap --model models/pointnet --follow --serve [--port 8765]

``--follow`` labels the recording while it is being written (or, if complete, as fast as it
reads): one line per 200 ms window as soon as the next window's first frame arrives, with
the end-to-end latency (closing frame read -> labels ready: decode, clean, pack, infer); at
the end a JSON summary with the latency percentiles. Labels equal the batch mode's.
``--serve`` also serves each window's labelled points, tracks and alerts over the Foxglove
WebSocket protocol on 127.0.0.1 (pipeline/core/outputs/live.py; the latency then includes
tracking and publishing): open Foxglove, "Open connection", ws://127.0.0.1:8765.

Reads a radar recording in the contract's format (DATA_FORMATS.md, "Radar"; no flight logs
needed), cuts it into the model's windows, packs every window with the dataset's own packing
(pipeline.window, Algorithm 1, seeded per window exactly as the window stage seeds it, so the
samples equal evaluate's), classifies every return and writes

- OUT.mcap: every input message unchanged (same schemas, channels, bytes, log/publish times)
  plus, per radar frame, a PointCloud2 on ``<topic>/labels`` with the same points and two
  extra fields ``label`` (uint8 class id) and ``confidence`` (float32). Foxglove: 3D panel,
  topic ``<topic>/labels``, "Color by" ``label``.
- OUT.parquet (``--parquet``): key (recording, stamp_ns, point) + window + label (int8)
  + confidence + ``prob_<class>`` per class, sorted by key.
- ``--tracks FILE.parquet`` (needs ``--campaign``: the host's flight log puts the returns in
  ENU): the hazards tracked (pipeline/core/tracking, params.yaml ``tracks:``), one row per
  confirmed track and window (its obstacle map beside it, FILE.obstacles.parquet), and in
  OUT.mcap ``/tracks/scene`` (SceneUpdate: box, velocity
  arrow, text with class, range and CPA), ``/tracks/gps`` (a LocationFix per track) and
  ``/tracks/obstacles`` (the obstacle map's voxels).

Windows with more than ``points`` returns are split over several packed samples
(``pack_all``), so every return is classified; a return that appears more than once
(sampling with repetition) takes its prediction from its first occurrence, the rule the
window stage's ``valid`` mask uses for evaluation.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import polars as pl

from pipeline.core import paths
from pipeline.core.campaign import load_campaign
from pipeline.core.cli import add_debug, debug_enabled, parser, run_guarded
from pipeline.core.inference import (
    PredictInputError,
    Recording,
    agreement,
    evaluate_labels,
    predict_returns,
)
from pipeline.core.io import write_parquet
from pipeline.core.labelled_mcap import labels_in_message_order, write_labelled_mcap
from pipeline.core.model_io import load_model
from pipeline.core.pose_features import PoseNeededError, add_model_inputs
from pipeline.core.radar_layouts import power_kind_mismatch
from pipeline.core.radar_mcap import RadarFileError, read_radar_mcap
from pipeline.core.samples import Model
from pipeline.core.schema import FEATURES

# --------------------------------------------------------------------------------------
# Reading the recording
# --------------------------------------------------------------------------------------


def read_recording(path: str | Path, topic: str = "/radar/points", radar=None) -> Recording:
    """Read and clean a recording exactly as the ingest stage does (same reader, same drops:
    exact duplicate frames and non-finite returns), so windows and packing match the dataset.
    ``radar``: a campaign.yaml radar section (field mapping, see DATA_FORMATS.md), or None.
    Raises RadarFileError naming the file for a recording in the wrong format."""
    from pipeline.core.ingestion import points_table

    path = Path(path)
    if not path.is_file():
        raise RadarFileError(f"{path}: no such recording file")
    rec = read_radar_mcap(path, topic, radar)
    if rec.stamp_ns.size == 0:
        raise RadarFileError(f"{path}: topic {topic!r} has no messages")
    points, stats = points_table(path.stem, rec)
    return Recording(path.stem, path, topic, rec.stamp_ns, rec.n_points, points, stats)


# --------------------------------------------------------------------------------------
# Shell
# --------------------------------------------------------------------------------------


def load_model_checked(model_dir: str | Path) -> Model:
    """pipeline.core.model_io.load_model; ModelDirError (clear, names the path) for a directory
    that is not a model."""
    return load_model(Path(model_dir))


def run(
    recording_path: str | Path,
    model: Model,
    out: str | Path,
    topic: str = "/radar/points",
    label_topic: str | None = None,
    parquet: str | Path | None = None,
    progress: bool = True,
    radar=None,
    campaign_dir: str | Path | None = None,
    tracks: str | Path | None = None,
    tracks_params=None,
) -> dict[str, Any]:
    """Read, classify, write the labelled MCAP and the Parquet; returns the summary.

    ``radar``: the campaign.yaml radar section of the recording's campaign (field mapping and
    power kind), or None for the contract's default layout."""
    recording_path, out = Path(recording_path), Path(out)
    if out.suffix != ".mcap":
        raise PredictInputError(f"{out}: --out must name an .mcap file")
    if out.exists() and out.resolve() == recording_path.resolve():
        raise PredictInputError(f"{out}: --out must differ from the input recording")
    label_topic = label_topic or f"{topic.rstrip('/')}/labels"
    parquet = Path(parquet) if parquet else out.with_suffix(".parquet")
    rec = read_recording(recording_path, topic, radar)
    # a model trained with train.features beyond the paper's: derive them (pose features from
    # the campaign's host flight log, or a PredictInputError saying the model needs one)
    try:
        inputs = add_model_inputs(rec.points, rec.recording, model, campaign_dir)
    except PoseNeededError as exc:
        raise PredictInputError(str(exc)) from None
    pred = predict_returns(inputs, rec.recording, model, progress=progress)
    label, conf, unclassified = labels_in_message_order(rec.stamps_ns, rec.counts, pred)
    summary = {
        "recording": rec.recording,
        "model": model.name,
        "frames": int(rec.counts.size),
        "frames_empty": int((rec.counts == 0).sum()),
        "returns_in_file": int(rec.counts.sum()),
        "returns_classified": pred.height,
        "returns_unclassified_nonfinite": unclassified,
        "returns_in_duplicate_frames": int(rec.stats["dropped"]["duplicate_frame"]),
        "windows": int(pred["window"].n_unique()),
        "label_counts": {
            c: int((pred["label"] == i).sum()) for i, c in enumerate(model.class_names)
        },
    }
    meta = {k: v if isinstance(v, str) else json.dumps(v) for k, v in summary.items()}
    meta["class_names"] = ",".join(model.class_names)
    extra = None
    if tracks is not None:
        extra, summary["tracks"] = track_hazards(
            rec, pred, model, campaign_dir, Path(tracks), tracks_params
        )
    written = write_labelled_mcap(rec, out, label_topic, label, conf, meta, progress, extra)
    write_parquet(pred, parquet)
    return {
        **summary,
        **written,
        "out": str(out),
        "parquet": str(parquet),
        "label_topic": label_topic,
    }


def track_hazards(rec: Recording, pred: pl.DataFrame, model: Model, campaign_dir, tracks: Path, p):
    """--tracks: the recording's returns in ENU (its campaign's host flight log, as sync
    computes them), tracked; writes the tracks table and returns the MCAP topics and counts."""
    from pipeline.core.foxglove import MSGDEFS
    from pipeline.core.outputs.track_scene import (
        OBSTACLE_TOPIC,
        TOPIC_TYPES,
        obstacle_message,
        track_messages,
    )
    from pipeline.core.params import TracksParams
    from pipeline.core.pose_features import host_pose_columns
    from pipeline.core.tracking.recording import track_recording

    if campaign_dir is None:
        raise PredictInputError(
            "--tracks needs --campaign DIR: the host's flight log puts the returns in ENU"
        )
    try:
        posed = host_pose_columns(rec.points, campaign_dir, rec.recording)
    except PoseNeededError as exc:
        raise PredictInputError(str(exc)) from None
    cols = ["stamp_ns", "point", "e", "n", "u", "host_e", "host_n", "host_u", "doppler"]
    df = pred.join(posed.select(cols), on=["stamp_ns", "point"], how="inner")
    without_pose = df.filter(pl.col("e").is_null() | pl.col("host_e").is_null()).height
    df = df.drop_nulls(["e", "host_e"])
    res = track_recording(df, p or TracksParams(), float(model.window["length_ms"]))
    write_parquet(res.tracks, tracks)
    c = res.obstacles.centres
    obstacles = pl.DataFrame(
        {"e": c[:, 0], "n": c[:, 1], "u": c[:, 2], "returns": res.obstacles.count}
    )
    write_parquet(obstacles, tracks.with_suffix(".obstacles.parquet"))
    origin = load_campaign(campaign_dir).ground_station.origin
    msgs = track_messages(res.tracks, origin, float(model.window["length_ms"]))
    t0 = int(df["stamp_ns"].min())
    msgs[OBSTACLE_TOPIC] = [
        (t0, obstacle_message(res.obstacles.centres, res.obstacles.voxel_m, t0))
    ]
    extra = {t: (TOPIC_TYPES[t], MSGDEFS[TOPIC_TYPES[t]], m) for t, m in msgs.items()}
    counts = {
        "file": str(tracks),
        "returns_without_pose": without_pose,
        "detections": len(res.detections),
        "confirmed_tracks": int(res.tracks["track_id"].n_unique()),
        "track_rows": res.tracks.height,
        "obstacle_voxels": len(res.obstacles),
        "alerts": {
            a: int((res.tracks["alert"] == a).sum()) for a in ("advisory", "caution", "warning")
        },
    }
    return extra, counts


def follow(
    recording_path: str | Path,
    model: Model,
    topic: str = "/radar/points",
    idle_s: float = 2.0,
    serve: int | None = None,
    tracks_params=None,
) -> dict[str, Any]:
    """--follow: print one line per window as it closes; returns the latency summary.
    With ``serve`` (a port): the window's points, tracks and alerts are served over the
    Foxglove WebSocket protocol on 127.0.0.1 (core.outputs.live); the latency then runs to
    the window's messages published."""
    import time

    import numpy as np

    from pipeline.core.follow import follow_recording
    from pipeline.core.ingestion import points_table

    server = tracker = None
    if serve is not None:
        from pipeline.core.outputs.live import LiveServer, LiveTracker
        from pipeline.core.params import TracksParams

        server = LiveServer(port=serve)
        tracker = LiveTracker(tracks_params or TracksParams())
        served_port = server.port
        print(f"serving on ws://127.0.0.1:{served_port} (Foxglove: open a connection)", flush=True)
    lat, returns, n, alerts, served_ms = [], 0, 0, 0, []
    try:
        for w in follow_recording(recording_path, model, points_table, topic, idle_s):
            t_start = time.perf_counter()
            extra = ""
            if server is not None:
                pts = _window_returns(w)
                t_ns = int(pts["stamp_ns"].max()) if pts.height else 0
                tracks = tracker.step(w.window, t_ns, pts)
                server.publish(w.window, t_ns, pts, tracks)
                k = sum(r["alert"] != "none" for r in tracks)
                alerts += k
                extra = f"  tracks={len(tracks)} alerts={k}"
            serve_ms = 1e3 * (time.perf_counter() - t_start)
            latency = w.latency_ms + serve_ms
            if server is not None:
                served_ms.append(serve_ms)
            counts = " ".join(f"{c}={k}" for c, k in w.label_counts.items() if k)
            print(
                f"window {w.window:5d}: {w.returns:4d} returns in {w.frames} frames, "
                f"{latency:6.2f} ms  {counts}{extra}",
                flush=True,
            )
            lat.append(latency)
            returns += w.returns
            n += 1
    finally:
        if server is not None:
            server.close()
    q = np.percentile(lat, [50, 90, 99]) if lat else [float("nan")] * 3
    out = {
        "recording": Path(recording_path).stem,
        "windows": n,
        "returns_classified": returns,
        "latency_ms": {
            "p50": float(q[0]),
            "p90": float(q[1]),
            "p99": float(q[2]),
            "max": float(max(lat)) if lat else float("nan"),
        },
    }
    if server is not None:
        sq = np.percentile(served_ms, [50, 99]) if served_ms else [float("nan")] * 2
        # the share of the latency that tracking, CPA and publishing add per window
        out["served"] = {
            "port": served_port,
            "alerts": alerts,
            "track_and_publish_ms": {"p50": float(sq[0]), "p99": float(sq[1])},
        }
    return out


def _window_returns(w) -> pl.DataFrame:
    """A --follow window's returns with their predictions (x y z doppler + label ...)."""
    if w.points is None or not w.returns:
        return pl.DataFrame(
            schema={"stamp_ns": pl.Int64, "x": pl.Float32, "y": pl.Float32, "z": pl.Float32,
                    "doppler": pl.Float32, "label": pl.Int8, "confidence": pl.Float32}
        )  # fmt: skip
    cols = ["stamp_ns", "point", "x", "y", "z", "doppler"]
    return w.labels.join(w.points.select(cols), on=["stamp_ns", "point"], how="inner")


def _tracks_params(path: Path):
    from pipeline.core.params import TracksParams, load_params

    return load_params(path).tracks if path.is_file() else TracksParams()


def main(argv: list[str] | None = None) -> int:
    ap = parser("predict", __doc__)
    ap.add_argument("recording", help="radar recording (.mcap, PointCloud2 in CDR)")
    ap.add_argument("--model", required=True, help="model directory, e.g. models/pointnet")
    ap.add_argument("--out", default=None, help="output MCAP (required unless --follow)")
    ap.add_argument(
        "--follow",
        action="store_true",
        help="label the recording window by window as it grows; print per-window latency",
    )
    ap.add_argument(
        "--idle-s",
        type=float,
        default=2.0,
        help="--follow: stop after this many seconds without new bytes (default %(default)s)",
    )
    ap.add_argument(
        "--campaign",
        type=Path,
        default=None,
        help="campaign folder of the recording: its campaign.yaml radar section (topic, field "
        "mapping, power_kind) is used (default: the contract's default layout); a model "
        "with pose features (height, ego_doppler) needs it for the host's flight log",
    )
    ap.add_argument("--topic", default=None, help="radar topic (default: the campaign's)")
    ap.add_argument("--label-topic", default=None, help="new topic (default <topic>/labels)")
    ap.add_argument("--parquet", default=None, help="predictions table (default OUT.parquet)")
    ap.add_argument(
        "--check-evaluate",
        action="store_true",
        help="also compare with evaluate's labels on this recording's validation "
        "returns (needs processed/windows/val_all, processed/labeled/points)",
    )
    ap.add_argument("--val-all", default=paths.WINDOWS_VAL_ALL)
    ap.add_argument("--labeled-points", default=paths.LABELED_POINTS)
    ap.add_argument(
        "--tracks",
        default=None,
        help="also track the hazards into this Parquet file and add them to OUT.mcap "
        "(needs --campaign; parameters: the `tracks:` section of --params)",
    )
    ap.add_argument(
        "--serve",
        action="store_true",
        help="--follow: serve points, tracks and alerts over the Foxglove WebSocket protocol "
        "on 127.0.0.1",
    )
    ap.add_argument("--port", type=int, default=8765, help="--serve: port (default 8765)")
    ap.add_argument("--params", type=Path, default=Path("params.yaml"))
    ap.add_argument("--no-progress", action="store_true")
    add_debug(ap)
    args = ap.parse_args(argv)

    def go() -> None:
        model = load_model_checked(args.model)
        radar = load_campaign(args.campaign).radar if args.campaign else None
        topic = args.topic or (radar.topic if radar else "/radar/points")
        data_kind = radar.effective_power_kind if radar else "power_db"
        warning = power_kind_mismatch(getattr(model, "meta", {}).get("power_kind"), data_kind)
        if warning:
            print(f"predict: warning: {warning}", file=sys.stderr)
        if args.follow:
            if list(model.features) != list(FEATURES):
                raise PredictInputError(
                    f"--follow supports models on the paper's features {list(FEATURES)}; "
                    f"this one uses {list(model.features)} (drop --follow)"
                )
            if radar is not None and (radar.preset or radar.fields):
                raise PredictInputError(
                    "--follow reads the contract's default field names; a campaign with a "
                    "radar preset or field mapping needs the batch mode (drop --follow)"
                )
            summary = follow(
                args.recording,
                model,
                topic,
                args.idle_s,
                serve=args.port if args.serve else None,
                tracks_params=_tracks_params(args.params) if args.serve else None,
            )
            print(json.dumps(summary, indent=2))
            return
        if args.serve:
            raise PredictInputError("--serve needs --follow")
        if not args.out:
            raise PredictInputError("--out is required (or pass --follow)")
        summary = run(
            args.recording,
            model,
            args.out,
            topic,
            args.label_topic,
            args.parquet,
            progress=not args.no_progress,
            radar=radar,
            campaign_dir=args.campaign,
            tracks=args.tracks,
            tracks_params=_tracks_params(args.params) if args.tracks else None,
        )
        if args.check_evaluate:
            ref = evaluate_labels(model, args.val_all, args.labeled_points, summary["recording"])
            summary["agreement_with_evaluate"] = agreement(pl.read_parquet(summary["parquet"]), ref)
        print(json.dumps(summary, indent=2, sort_keys=True))

    return run_guarded("predict", go, debug_enabled(args))


if __name__ == "__main__":
    raise SystemExit(main())
