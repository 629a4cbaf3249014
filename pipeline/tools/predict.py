"""Label a new radar recording with a trained model: ``python -m pipeline.tools.predict``.

    radar-hazard predict RECORDING.mcap --model models/pointnet --out OUT.mcap
    radar-hazard predict RECORDING.mcap --model models/pointnet --follow
    radar-hazard predict RECORDING.mcap --model models/pointnet --follow --serve [--port 8765]
    radar-hazard predict R.mcap --preset smartmicro_umrr --model models/pointnet --out O.mcap

A bare recording needs no campaign.yaml: ``--preset`` / ``--fields`` / ``--power-kind`` give
its layout (DATA_FORMATS.md, "Radar field mapping"). A model with pose inputs (the default's
revisits) needs the host's flight log (``--campaign``); without one, predict says so
in one line and labels with the pose-free model the model's meta.json ``fallback`` names
(models/pointnet_pose_free, stage train_pose_free), or ``--fallback-model``. The recording's
inputs are checked against the model's training ranges (input_ranges.json): a feature outside
them is a warning naming it and the likely cause (another radar, another power_kind), printed
and written into the summary and the MCAP's metadata (``input_warnings``).

``--follow`` labels the recording while it is being written (or, if complete, as fast as it
reads): one line per 200 ms window as soon as the next window's first frame arrives, with
the end-to-end latency (closing frame read -> labels ready: decode, clean, pack, infer); at
the end a JSON summary with the latency percentiles. Labels equal the batch mode's.
``--serve`` also serves each window's labelled points, tracks and alerts over the Foxglove
WebSocket protocol on 127.0.0.1 (pipeline/core/outputs/live.py; the latency then includes
tracking and publishing): open Foxglove, "Open connection", ws://127.0.0.1:8765.

Reads a radar recording in the contract's format (DATA_FORMATS.md, "Radar"; no flight logs
needed), cuts it into the model's windows, packs every window with the dataset's own packing
(pipeline.stages.window, Algorithm 1, seeded per window exactly as the window stage seeds it, so the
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
import time
from pathlib import Path
from typing import Any

import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.cli import add_debug, debug_enabled, parser, run_guarded
from pipeline.core.base.files import write_parquet
from pipeline.core.base.progress import eta
from pipeline.core.base.progress import write as write_line
from pipeline.core.base.schema import FEATURES
from pipeline.core.dataset.features import needs_pose
from pipeline.core.dataset.pose_features import PoseNeededError, add_model_inputs
from pipeline.core.dataset.samples import Model
from pipeline.core.inputs.campaign import load_campaign
from pipeline.core.inputs.radar_layouts import power_kind_mismatch
from pipeline.core.inputs.radar_mcap import RadarFileError, read_radar_mcap
from pipeline.core.learning.inference import (
    PredictInputError,
    Recording,
    agreement,
    evaluate_labels,
    predict_returns,
)
from pipeline.core.learning.input_ranges import check_inputs, read_input_ranges
from pipeline.core.learning.model_io import load_model
from pipeline.core.outputs.labelled_mcap import labels_in_message_order, write_labelled_mcap

# --------------------------------------------------------------------------------------
# Reading the recording
# --------------------------------------------------------------------------------------


def read_recording(path: str | Path, topic: str = "/radar/points", radar=None) -> Recording:
    """Read and clean a recording exactly as the ingest stage does (same reader, same drops:
    exact duplicate frames and non-finite returns), so windows and packing match the dataset.
    ``radar``: a campaign.yaml radar section (field mapping, see DATA_FORMATS.md), or None.
    Raises RadarFileError naming the file for a recording in the wrong format."""
    from pipeline.core.inputs.ingest import points_table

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


def radar_mapping(radar, preset=None, fields=None, power_kind=None, topic=None):
    """The radar section predict reads with: the campaign's (or None), with --preset,
    --fields (``doppler=v,power=RCS``) and --power-kind applied; a bare recording needs no
    campaign.yaml. PredictInputError naming the option for a bad value."""
    if preset is None and fields is None and power_kind is None:
        return radar
    from pydantic import ValidationError

    from pipeline.core.inputs.campaign import Radar

    update: dict[str, Any] = {}
    if preset is not None:
        update["preset"] = preset
    if fields is not None:
        pairs = [p.split("=", 1) for p in fields.split(",") if p.strip()]
        if any(len(p) != 2 or not p[0].strip() or not p[1].strip() for p in pairs):
            raise PredictInputError(
                f"--fields {fields!r}: expected contract=recording pairs, e.g. doppler=v,power=RCS"
            )
        update["fields"] = {k.strip(): v.strip() for k, v in pairs}
    if power_kind is not None:
        update["power_kind"] = power_kind
    base = radar.model_dump() if radar is not None else {"topic": topic or "/radar/points"}
    try:
        return Radar(**{**base, **update})
    except ValidationError as exc:
        msg = "; ".join(e["msg"].removeprefix("Value error, ") for e in exc.errors())
        raise PredictInputError(f"--preset/--fields/--power-kind: {msg}") from None


def fallback_dir(model_dir, model: Model, given=None) -> Path | None:
    """--fallback-model, else the sibling directory the model's meta.json `fallback` names."""
    if given:
        return Path(given)
    name = getattr(model, "meta", {}).get("fallback")
    return Path(model_dir).parent / name if name else None


def load_model_checked(model_dir: str | Path) -> Model:
    """pipeline.core.learning.model_io.load_model; ModelDirError (clear, names the path) for a
    directory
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
    fallback: str | Path | None = None,
    tracks: str | Path | None = None,
    tracks_params=None,
) -> dict[str, Any]:
    """Read, classify, write the labelled MCAP and the Parquet; returns the summary.

    ``radar``: the campaign.yaml radar section of the recording's campaign (field mapping and
    power kind), or None for the contract's default layout. ``fallback``: the model directory
    used, with one line saying so, when ``model`` needs a flight log the recording does not
    have (its pose inputs; meta.json `fallback`: the pose-free model of the default run).
    The recording's inputs are checked against the model's training ranges
    (input_ranges.json, pipeline.core.learning.input_ranges): warnings go to stderr, the summary and
    the MCAP's metadata (`input_warnings`)."""
    t_start = time.monotonic()
    recording_path, out = Path(recording_path), Path(out)
    label_topic = label_topic or f"{topic.rstrip('/')}/labels"
    parquet = _check_outputs(recording_path, out, parquet)
    rec = read_recording(recording_path, topic, radar)
    _say(
        progress,
        f"predict: read {rec.recording}: {int(rec.counts.size)} frames, "
        f"{rec.points.height} returns ({eta(time.monotonic() - t_start, 0, None)})",
    )
    inputs, model, fallback_from = _model_inputs(rec, model, campaign_dir, fallback)
    pred = predict_returns(inputs, rec.recording, model, batch_samples=256, progress=progress)
    data_kind = radar.effective_power_kind if radar else "power_db"
    input_warnings = guard_inputs(inputs, model, pred["label"].to_numpy(), data_kind)
    for w in input_warnings:
        print(f"predict: warning: {w}", file=sys.stderr, flush=True)
    label, conf, unclassified = labels_in_message_order(rec.stamps_ns, rec.counts, pred)
    summary = _summary(rec, model, pred, unclassified, input_warnings)
    if fallback_from is not None:
        summary["fallback_from"] = fallback_from
    meta = {k: v if isinstance(v, str) else json.dumps(v) for k, v in summary.items()}
    meta["class_names"] = ",".join(model.class_names)
    extra = None
    if tracks is not None:
        extra, summary["tracks"] = track_hazards(
            rec, pred, model, campaign_dir, Path(tracks), tracks_params
        )
    written = write_labelled_mcap(rec, out, label_topic, label, conf, meta, progress, extra)
    write_parquet(pred, parquet)
    _say(progress, f"predict: wrote {out} ({eta(time.monotonic() - t_start, 0, None)})")
    return {
        **summary,
        **written,
        "out": str(out),
        "parquet": str(parquet),
        "label_topic": label_topic,
    }


def _check_outputs(recording_path: Path, out: Path, parquet: str | Path | None) -> Path:
    """The Parquet path (default: beside ``out``); loud when an output would overwrite the
    recording or the two outputs are one file."""
    if out.suffix != ".mcap":
        raise PredictInputError(f"{out}: --out must name an .mcap file")
    if out.exists() and out.resolve() == recording_path.resolve():
        raise PredictInputError(f"{out}: --out must differ from the input recording")
    parquet = Path(parquet) if parquet else out.with_suffix(".parquet")
    for name, p in (("--parquet", parquet),):
        same = p.resolve() == recording_path.resolve() or (
            p.exists() and recording_path.exists() and p.samefile(recording_path)
        )
        if same:
            raise PredictInputError(f"{p}: {name} must differ from the input recording")
    if parquet.resolve() == out.resolve():
        raise PredictInputError(f"{parquet}: --parquet must differ from --out")
    return parquet


def _model_inputs(rec: Recording, model: Model, campaign_dir, fallback):
    """The model's inputs for the recording, the model that labels it, and why it is the
    fallback (None when it is ``model``).

    A model trained with train.features beyond the paper's: derive them (pose features from
    the campaign's host flight log; without one, the pose-free fallback model, or a
    PredictInputError saying the model needs one)."""
    try:
        return add_model_inputs(rec.points, rec.recording, model, campaign_dir), model, None
    except PoseNeededError as exc:
        if fallback is None or not Path(fallback).is_dir():
            hint = f" (its fallback {fallback} is missing: run `dvc repro`)" if fallback else ""
            raise PredictInputError(f"{exc}{hint}") from None
        pose = needs_pose(model.features)
        fallback_from = {"model": model.name, "pose_inputs": pose, "reason": str(exc)}
        model = load_model_checked(fallback)
        print(
            f"predict: {fallback_from['model']} needs the host's flight log for its inputs "
            f"{pose}, which this recording does not have; "
            f"labelling with {fallback} (trained on the inputs that need no pose: "
            f"{list(model.features)})",
            file=sys.stderr,
            flush=True,
        )
        inputs = add_model_inputs(rec.points, rec.recording, model, campaign_dir)
        return inputs, model, fallback_from


def _summary(
    rec: Recording, model: Model, pred: pl.DataFrame, unclassified: int, input_warnings: list
) -> dict[str, Any]:
    return {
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
        "model_features": list(model.features),
        "input_warnings": input_warnings,
    }


def _say(enabled: bool, line: str) -> None:
    if enabled:
        write_line(line)


def guard_inputs(inputs: pl.DataFrame, model: Model, predicted, data_kind: str) -> list[str]:
    """The out-of-distribution guard: the recording's inputs against the model's training
    ranges (input_ranges.json of its directory) and power kinds; warning lines."""
    out = []
    kind_warning = power_kind_mismatch(getattr(model, "meta", {}).get("power_kind"), data_kind)
    if kind_warning:
        out.append(kind_warning)
    path = getattr(model, "path", None)
    ranges = read_input_ranges(path) if path is not None else None
    if ranges is None:
        return out
    feats = list(model.features)
    x = inputs.select(feats).cast(pl.Float64).fill_null(float("nan")).to_numpy()
    kinds = (getattr(model, "meta", {}).get("power_kind") or "power_db", data_kind)
    found = check_inputs(x, feats, ranges, predicted, list(model.class_names), kinds)
    return out + [w["message"] for w in found]


def track_hazards(rec: Recording, pred: pl.DataFrame, model: Model, campaign_dir, tracks: Path, p):
    """--tracks: the recording's returns in ENU (its campaign's host flight log, as sync
    computes them), tracked; writes the tracks table and returns the MCAP topics and counts."""
    from pipeline.core.base.params import TracksParams
    from pipeline.core.dataset.pose_features import host_pose_columns
    from pipeline.core.outputs.foxglove import MSGDEFS
    from pipeline.core.outputs.track_scene import (
        OBSTACLE_TOPIC,
        TOPIC_TYPES,
        obstacle_message,
        track_messages,
    )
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

    from pipeline.core.inputs.ingest import points_table
    from pipeline.core.outputs.follow import follow_recording

    server = tracker = None
    if serve is not None:
        from pipeline.core.base.params import TracksParams
        from pipeline.core.outputs.live import LiveServer, LiveTracker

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
    from pipeline.core.base.params import TracksParams, load_params

    return load_params(path).tracks if path.is_file() else TracksParams()


def _parser():
    ap = parser("pipeline.tools.predict", __doc__)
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
    ap.add_argument(
        "--preset",
        default=None,
        help="driver layout of a bare recording (no campaign.yaml needed; DATA_FORMATS.md "
        "'Radar field mapping', e.g. smartmicro_umrr); overrides the campaign's",
    )
    ap.add_argument(
        "--fields",
        default=None,
        help="the recording's field names for contract fields, e.g. doppler=v,power=RCS "
        "(overrides --preset and the campaign's)",
    )
    ap.add_argument(
        "--power-kind",
        default=None,
        choices=("power_db", "rcs_dbsm", "snr_db"),
        help="what the power field measures (default: the preset's, else power_db)",
    )
    ap.add_argument(
        "--fallback-model",
        default=None,
        help="model used when --model needs a flight log the recording lacks (default: the "
        "`fallback` its meta.json names, models/pointnet_pose_free for the default model)",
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
    return ap


def _follow(args, model: Model, radar, topic: str) -> None:
    """--follow: the checks of what it supports, then one line per window and the summary."""
    data_kind = radar.effective_power_kind if radar else "power_db"
    fb = fallback_dir(args.model, model, args.fallback_model)
    if needs_pose(model.features) and fb is not None and fb.is_dir():
        print(
            f"predict: --follow reads no flight log and {model.name} needs one for "
            f"{needs_pose(model.features)}; labelling with {fb}",
            file=sys.stderr,
        )
        model = load_model_checked(fb)
    warning = power_kind_mismatch(getattr(model, "meta", {}).get("power_kind"), data_kind)
    if warning:
        print(f"predict: warning: {warning}", file=sys.stderr)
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


def _batch(args, model: Model, radar, topic: str) -> None:
    """The whole recording: the labelled MCAP and Parquet, the summary printed."""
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
        fallback=fallback_dir(args.model, model, args.fallback_model),
        tracks=args.tracks,
        tracks_params=_tracks_params(args.params) if args.tracks else None,
    )
    if args.check_evaluate:
        ref = evaluate_labels(model, args.val_all, args.labeled_points, summary["recording"])
        summary["agreement_with_evaluate"] = agreement(pl.read_parquet(summary["parquet"]), ref)
    print(json.dumps(summary, indent=2, sort_keys=True))


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)

    def go() -> None:
        model = load_model_checked(args.model)
        radar = load_campaign(args.campaign).radar if args.campaign else None
        radar = radar_mapping(radar, args.preset, args.fields, args.power_kind, args.topic)
        topic = args.topic or (radar.topic if radar else "/radar/points")
        (_follow if args.follow else _batch)(args, model, radar, topic)

    return run_guarded("predict", go, debug_enabled(args))


if __name__ == "__main__":
    raise SystemExit(main())
