"""Label a new radar recording with a trained model: ``python -m pipeline.predict``.

    python -m pipeline.predict RECORDING.mcap --model models/pointnet --out OUT.mcap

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

Windows with more than ``points`` returns are split over several packed samples
(``pack_all``), so every return is classified; a return that appears more than once
(sampling with repetition) takes its prediction from its first occurrence, the rule the
window stage's ``valid`` mask uses for evaluation.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import polars as pl
from tqdm import tqdm

from pipeline.core.io import write_parquet
from pipeline.core.radar_mcap import RadarFileError
from pipeline.core.schema import CLASS_IDS, KEY, KEY_DTYPES

# sensor_msgs/PointField datatypes.
PF_UINT8, PF_FLOAT32 = 2, 7
LABEL_FIELDS = ("label", "confidence")
# Returns ingest drops (non-finite values) are not classified; they get the default class.
UNCLASSIFIED_LABEL = CLASS_IDS["ground"]


class PredictInputError(ValueError):
    """The recording or the model directory is not what predict expects."""


class Model(Protocol):
    """What predict needs of pipeline.core.model_io.LoadedModel (INTERFACES.md)."""

    name: str
    class_names: Any
    features: Any
    scale: np.ndarray
    window: Any

    def predict_proba(self, features_scaled: np.ndarray) -> np.ndarray: ...


# --------------------------------------------------------------------------------------
# Reading the recording
# --------------------------------------------------------------------------------------


@dataclass
class Recording:
    """One radar recording: ingest's points table plus the per-message layout to write back."""

    recording: str
    path: Path
    topic: str
    stamps_ns: np.ndarray  # (M,) int64 header stamp per radar message, file order
    counts: np.ndarray  # (M,) int64 returns per message
    points: pl.DataFrame  # ingest's table: key + features, sorted by key, drops counted
    stats: dict[str, Any]


def read_recording(path: str | Path, topic: str = "/radar/points", radar=None) -> Recording:
    """Read and clean a recording exactly as the ingest stage does (same reader, same drops:
    exact duplicate frames and non-finite returns), so windows and packing match the dataset.
    ``radar``: a campaign.yaml radar section (field mapping, see DATA_FORMATS.md), or None.
    Raises RadarFileError naming the file for a recording in the wrong format."""
    from pipeline.core.ingestion import points_table
    from pipeline.core.radar_mcap import read_radar_mcap

    path = Path(path)
    if not path.is_file():
        raise RadarFileError(f"{path}: no such recording file")
    rec = read_radar_mcap(path, topic, radar)
    if rec.stamp_ns.size == 0:
        raise RadarFileError(f"{path}: topic {topic!r} has no messages")
    points, stats = points_table(path.stem, rec)
    return Recording(path.stem, path, topic, rec.stamp_ns, rec.n_points, points, stats)


# --------------------------------------------------------------------------------------
# The pure core: windows -> packed samples -> per-return predictions
# --------------------------------------------------------------------------------------


def _window_params(model: Model) -> tuple[float, int, int]:
    w = model.window
    get = (lambda k: w[k]) if isinstance(w, dict) else (lambda k: getattr(w, k))
    return float(get("length_ms")), int(get("points")), int(get("seed"))


def pack_recording(
    stamps_ns: np.ndarray,
    doppler: np.ndarray,
    recording: str,
    length_ms: float,
    points: int,
    seed: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every window of one key-sorted recording packed as the window stage packs val_all.

    Returns (window id per row, rows (S, points) row indices, valid (S, points)): the same
    RNG per window (window.draw_keys: seed, recording, window, copy 0), the same Algorithm-1
    order and chunking (window.pack_many, chunked), so ``valid`` scores each row once."""
    from pipeline.window import draw_keys, pack_many, window_index

    n = stamps_ns.size
    win = window_index(stamps_ns, length_ms)
    if n == 0:
        return win, np.zeros((0, points), np.int64), np.zeros((0, points), bool)
    starts = np.flatnonzero(np.r_[True, win[1:] != win[:-1]])
    n_returns = np.diff(np.r_[starts, n])
    wins = win[starts]
    keys = draw_keys(
        seed, np.full(wins.size, recording), wins, np.zeros(wins.size, np.int64), n_returns
    )
    _, rows, valid, _ = pack_many(
        starts, n_returns, np.asarray(doppler) != 0, keys, points, chunked=True
    )
    return win, rows, valid


def predict_returns(
    points: pl.DataFrame,
    recording: str,
    model: Model,
    batch_samples: int = 4096,
    progress: bool = True,
) -> pl.DataFrame:
    """Classify every return of one recording (the pure core: no I/O).

    ``points``: stamp_ns, point and the model's features (raw, unscaled), sorted by
    (stamp_ns, point) as ingest writes them. Returns key + window + label (int8) +
    confidence (float32, the winning probability) + prob_<class> (float32), same row order.
    """
    length_ms, n_points, seed = _window_params(model)
    class_names = list(model.class_names)
    feats = list(model.features)
    unknown = [f for f in feats if f not in points.columns]
    if unknown:
        raise PredictInputError(
            f"model {model.name!r} wants features {unknown} that the "
            f"recording does not have (has {points.columns})"
        )
    scale = np.asarray(model.scale, np.float32).reshape(-1)
    if scale.size != len(feats) or not np.all(np.isfinite(scale)) or np.any(scale == 0):
        raise PredictInputError(
            f"model {model.name!r}: scale {scale.tolist()} must be "
            f"{len(feats)} finite non-zero numbers"
        )
    stamps = points["stamp_ns"].to_numpy()
    pidx = points["point"].to_numpy()
    if points.height > 1:
        step = np.diff(stamps)
        bad = (step < 0) | ((step == 0) & (np.diff(pidx) <= 0))
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"{recording}: points not sorted by unique (stamp_ns, point) at "
                f"row {j + 1}: ({stamps[j]}, {pidx[j]}) then "
                f"({stamps[j + 1]}, {pidx[j + 1]})"
            )

    win, rows, valid = pack_recording(
        stamps, points["doppler"].to_numpy(), recording, length_ms, n_points, seed
    )
    x_scaled = (points.select(feats).to_numpy().astype(np.float32) / scale).astype(np.float32)
    probs = np.full((points.height, len(class_names)), np.nan, np.float32)
    bounds = range(0, rows.shape[0], batch_samples)
    for b0 in tqdm(bounds, desc=f"classify {recording}", unit="batch", disable=not progress):
        r = rows[b0 : b0 + batch_samples]
        v = valid[b0 : b0 + batch_samples]
        p = np.asarray(model.predict_proba(x_scaled[r]), np.float32)
        if p.shape != (*r.shape, len(class_names)):
            raise RuntimeError(
                f"model {model.name!r}: predict_proba returned {p.shape}, "
                f"expected {(*r.shape, len(class_names))}"
            )
        probs[r[v]] = p[v]
    missing = np.isnan(probs).any(axis=1)
    if missing.any():  # pack_many must cover every return; say so loudly if it did not
        j = int(np.flatnonzero(missing)[0])
        raise RuntimeError(
            f"{recording}: {int(missing.sum())} returns were not scored "
            f"(first: stamp_ns={stamps[j]}, window {win[j]})"
        )
    return pl.DataFrame(
        {
            "recording": pl.Series(np.full(points.height, recording), dtype=pl.String),
            "stamp_ns": pl.Series(stamps, dtype=KEY_DTYPES["stamp_ns"]),
            "point": pl.Series(pidx, dtype=KEY_DTYPES["point"]),
            "window": pl.Series(win, dtype=pl.Int64),
            "label": pl.Series(probs.argmax(axis=1).astype(np.int8), dtype=pl.Int8),
            "confidence": pl.Series(probs.max(axis=1), dtype=pl.Float32),
            **{
                f"prob_{c}": pl.Series(probs[:, i], dtype=pl.Float32)
                for i, c in enumerate(class_names)
            },
        }
    )


def labels_in_message_order(
    stamps_ns: np.ndarray, counts: np.ndarray, pred: pl.DataFrame
) -> tuple[np.ndarray, np.ndarray, int]:
    """(label uint8, confidence float32) for every return of the file in message order.

    Exact duplicate frames share their key, so they share the labels; returns ingest drops
    (non-finite) get UNCLASSIFIED_LABEL with confidence 0 and are counted."""
    total = int(counts.sum())
    starts = np.repeat(np.cumsum(counts) - counts, counts)
    msg_keys = pl.DataFrame(
        {
            "stamp_ns": np.repeat(stamps_ns, counts).astype(np.int64),
            "point": (np.arange(total, dtype=np.int64) - starts).astype(np.int32),
        }
    ).with_row_index("row")
    back = msg_keys.join(
        pred.select("stamp_ns", "point", "label", "confidence"),
        on=["stamp_ns", "point"],
        how="left",
    ).sort("row")
    unclassified = int(back["label"].null_count())
    label = back["label"].fill_null(UNCLASSIFIED_LABEL).to_numpy().astype(np.uint8)
    conf = back["confidence"].fill_null(0.0).to_numpy().astype(np.float32)
    return label, conf, unclassified


# --------------------------------------------------------------------------------------
# Writing the labelled MCAP
# --------------------------------------------------------------------------------------


def labelled_layout(fields: list[Any], point_step: int) -> tuple[list[dict], int, int, int]:
    """Fields of the labelled cloud: the input's fields unchanged, then confidence (float32,
    4-byte aligned) and label (uint8). Returns (fields, new point_step, conf off, label off)."""
    names = {f.name for f in fields}
    clash = [n for n in LABEL_FIELDS if n in names]
    if clash:
        raise PredictInputError(f"input cloud already has field(s) {clash}; predict adds them")
    conf_off = (point_step + 3) // 4 * 4
    label_off = conf_off + 4
    new_step = (label_off + 1 + 3) // 4 * 4
    out = [
        {
            "name": f.name,
            "offset": int(f.offset),
            "datatype": int(f.datatype),
            "count": int(f.count),
        }
        for f in fields
    ]
    out += [
        {"name": "confidence", "offset": conf_off, "datatype": PF_FLOAT32, "count": 1},
        {"name": "label", "offset": label_off, "datatype": PF_UINT8, "count": 1},
    ]
    return out, new_step, conf_off, label_off


def labelled_cloud(msg: Any, label: np.ndarray, confidence: np.ndarray) -> dict:
    """A PointCloud2 (a dict for the CDR encoder) with the same points as ``msg`` and the
    label/confidence fields appended to every point (row padding of organised clouds dropped)."""
    n = int(msg.width) * int(msg.height)
    step = int(msg.point_step)
    fields, new_step, conf_off, label_off = labelled_layout(list(msg.fields), step)
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    row_bytes = int(msg.width) * step
    out = np.zeros((n, new_step), np.uint8)
    if n:
        rows = np.lib.stride_tricks.as_strided(
            data,
            shape=(int(msg.height), row_bytes),
            strides=(int(msg.row_step) or row_bytes, 1),
            writeable=False,
        )
        out[:, :step] = np.ascontiguousarray(rows).reshape(n, step)
        conf = np.asarray(confidence, np.dtype(">f4" if msg.is_bigendian else "<f4"))
        out[:, conf_off : conf_off + 4] = conf.view(np.uint8).reshape(n, 4)
        out[:, label_off] = np.asarray(label, np.uint8)
    return {
        "header": {
            "stamp": {"sec": int(msg.header.stamp.sec), "nanosec": int(msg.header.stamp.nanosec)},
            "frame_id": msg.header.frame_id,
        },
        "height": int(msg.height),
        "width": int(msg.width),
        "fields": fields,
        "is_bigendian": bool(msg.is_bigendian),
        "point_step": new_step,
        "row_step": int(msg.width) * new_step,
        "data": out.tobytes(),
        "is_dense": bool(msg.is_dense),
    }


def write_labelled_mcap(
    rec: Recording,
    dst: Path,
    label_topic: str,
    label: np.ndarray,
    confidence: np.ndarray,
    metadata: dict[str, str],
    progress: bool = True,
) -> dict[str, int]:
    """Copy every record of the recording unchanged into ``dst`` (file order, same schemas,
    channels, bytes, log/publish times and sequence numbers; metadata and attachments too)
    and add ``label_topic``: one labelled PointCloud2 per radar message, same times.

    ``label``/``confidence``: per return in the reader's message order."""
    from mcap.reader import make_reader
    from mcap.writer import Writer
    from mcap_ros2._dynamic import serialize_dynamic
    from mcap_ros2.decoder import DecoderFactory

    src = rec.path
    offsets = np.r_[0, np.cumsum(rec.counts)]
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.tmp")
    n_in = n_labelled = points_out = 0
    try:
        with src.open("rb") as fin, tmp.open("wb") as fout:
            reader = make_reader(fin)
            summary = reader.get_summary()
            if any(ch.topic == label_topic for ch in summary.channels.values()):
                raise PredictInputError(
                    f"{src}: already has a topic {label_topic!r} "
                    f"(choose another with --label-topic)"
                )
            writer = Writer(fout)
            writer.start(
                profile=reader.get_header().profile, library="radar-hazard-seg pipeline.predict"
            )
            schema_map: dict[int, int] = {}
            for sid, sc in sorted(summary.schemas.items()):
                schema_map[sid] = writer.register_schema(sc.name, sc.encoding, sc.data)
            chan_map: dict[int, int] = {}
            label_channel = None
            for cid, ch in sorted(summary.channels.items()):
                chan_map[cid] = writer.register_channel(
                    ch.topic,
                    ch.message_encoding,
                    schema_map.get(ch.schema_id, 0),
                    dict(ch.metadata),
                )
                if ch.topic == rec.topic:
                    label_channel = writer.register_channel(
                        label_topic,
                        "cdr",
                        schema_map[ch.schema_id],
                        {
                            "source_topic": rec.topic,
                            "added_fields": "label,confidence",
                            "label_names": metadata.get("class_names", ""),
                        },
                    )
            decode: dict[int, Any] = {}
            encode: dict[int, Any] = {}
            total = summary.statistics.message_count if summary.statistics else None
            k = 0  # radar message counter: same order as read_radar_mcap (file order)
            for schema, channel, message in tqdm(
                reader.iter_messages(log_time_order=False),
                total=total,
                desc=f"write {dst.name}",
                unit="msg",
                disable=not progress,
            ):
                writer.add_message(
                    chan_map[channel.id],
                    message.log_time,
                    message.data,
                    message.publish_time,
                    message.sequence,
                )
                n_in += 1
                if channel.topic != rec.topic:
                    continue
                if schema.id not in decode:
                    decode[schema.id] = DecoderFactory().decoder_for(
                        channel.message_encoding, schema
                    )
                    encode[schema.id] = serialize_dynamic(schema.name, schema.data.decode())[
                        schema.name
                    ]
                msg = decode[schema.id](message.data)
                a, b = int(offsets[k]), int(offsets[k + 1])
                stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
                if stamp != rec.stamps_ns[k] or b - a != int(msg.width) * int(msg.height):
                    raise RuntimeError(
                        f"{src}: radar message {k} differs between the read and "
                        f"the write pass (file changed?)"
                    )
                cloud = labelled_cloud(msg, label[a:b], confidence[a:b])
                writer.add_message(
                    label_channel,
                    message.log_time,
                    encode[schema.id](cloud),
                    message.publish_time,
                    message.sequence,
                )
                n_labelled += 1
                points_out += b - a
                k += 1
            for m in reader.iter_metadata():
                writer.add_metadata(m.name, dict(m.metadata))
            for att in reader.iter_attachments():
                writer.add_attachment(
                    att.create_time, att.log_time, att.name, att.media_type, att.data
                )
            writer.add_metadata("radar-hazard-seg/predict", metadata)
            writer.finish()
        tmp.replace(dst)
    finally:
        tmp.unlink(missing_ok=True)
    return {"messages_copied": n_in, "label_messages": n_labelled, "label_points": points_out}


# --------------------------------------------------------------------------------------
# Agreement with evaluate
# --------------------------------------------------------------------------------------


def agreement(predicted: pl.DataFrame, reference: pl.DataFrame) -> dict[str, Any]:
    """Compare predict's labels with a reference (evaluate's) on the reference's keys.

    Both frames: key + ``label``. A reference key predict did not label counts as missing
    (and as a disagreement)."""
    ref = reference.select(*KEY, pl.col("label").cast(pl.Int16).alias("label_ref"))
    joined = ref.join(
        predicted.select(*KEY, pl.col("label").cast(pl.Int16)), on=list(KEY), how="left"
    )
    missing = int(joined["label"].null_count())
    same = int((joined["label"] == joined["label_ref"]).fill_null(False).sum())
    total = reference.height
    return {
        "reference_returns": total,
        "missing_in_prediction": missing,
        "agreeing": same,
        "agreement": same / total if total else float("nan"),
    }


def evaluate_labels(
    model: Model, val_all: str | Path, labeled_points: str | Path, recording: str
) -> pl.DataFrame:
    """Evaluate's labels for one recording's validation returns: evaluate's own loader and
    predictor (all_returns protocol, the ``valid`` mask) on processed/windows/val_all.npz,
    point_index mapped to the key through processed/labeled/points."""
    from pipeline.evaluate import load_windows, predict_labels

    w = load_windows(Path(val_all), "all_returns")
    keep = w.recording == recording
    if not keep.any():
        raise PredictInputError(
            f"{val_all}: no validation samples of recording {recording!r} "
            f"(it has {sorted(set(w.recording.tolist()))})"
        )
    pred = predict_labels(model, w.features[keep], str(val_all))
    scored = w.scored[keep]
    import pyarrow.dataset as pads

    keys = pl.from_arrow(
        pads.dataset(str(labeled_points), format="parquet").to_table(columns=list(KEY))
    )
    ref = keys[w.point_index[keep][scored]]
    return ref.with_columns(pl.Series("label", pred[scored].astype(np.int8), dtype=pl.Int8))


# --------------------------------------------------------------------------------------
# Shell
# --------------------------------------------------------------------------------------


def load_model_checked(model_dir: str | Path) -> Model:
    """pipeline.core.model_io.load_model; ModelDirError (clear, names the path) for a directory
    that is not a model."""
    from pipeline.core.model_io import load_model

    return load_model(Path(model_dir))


def run(
    recording_path: str | Path,
    model: Model,
    out: str | Path,
    topic: str = "/radar/points",
    label_topic: str | None = None,
    parquet: str | Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Read, classify, write the labelled MCAP and the Parquet; returns the summary."""
    recording_path, out = Path(recording_path), Path(out)
    if out.suffix != ".mcap":
        raise PredictInputError(f"{out}: --out must name an .mcap file")
    if out.exists() and out.resolve() == recording_path.resolve():
        raise PredictInputError(f"{out}: --out must differ from the input recording")
    label_topic = label_topic or f"{topic.rstrip('/')}/labels"
    parquet = Path(parquet) if parquet else out.with_suffix(".parquet")
    rec = read_recording(recording_path, topic)
    pred = predict_returns(rec.points, rec.recording, model, progress=progress)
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
    written = write_labelled_mcap(rec, out, label_topic, label, conf, meta, progress)
    write_parquet(pred, parquet)
    return {
        **summary,
        **written,
        "out": str(out),
        "parquet": str(parquet),
        "label_topic": label_topic,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m pipeline.predict",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("recording", help="radar recording (.mcap, PointCloud2 in CDR)")
    ap.add_argument("--model", required=True, help="model directory, e.g. models/pointnet")
    ap.add_argument("--out", required=True, help="output MCAP")
    ap.add_argument("--topic", default="/radar/points", help="radar topic (default %(default)s)")
    ap.add_argument("--label-topic", default=None, help="new topic (default <topic>/labels)")
    ap.add_argument("--parquet", default=None, help="predictions table (default OUT.parquet)")
    ap.add_argument(
        "--check-evaluate",
        action="store_true",
        help="also compare with evaluate's labels on this recording's validation "
        "returns (needs processed/windows/val_all.npz, processed/labeled/points)",
    )
    ap.add_argument("--val-all", default="processed/windows/val_all.npz")
    ap.add_argument("--labeled-points", default="processed/labeled/points")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    from pipeline.core.model_io import ModelDirError

    try:
        model = load_model_checked(args.model)
        summary = run(
            args.recording,
            model,
            args.out,
            args.topic,
            args.label_topic,
            args.parquet,
            progress=not args.no_progress,
        )
        if args.check_evaluate:
            ref = evaluate_labels(model, args.val_all, args.labeled_points, summary["recording"])
            summary["agreement_with_evaluate"] = agreement(pl.read_parquet(summary["parquet"]), ref)
    except (PredictInputError, RadarFileError, ModelDirError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
