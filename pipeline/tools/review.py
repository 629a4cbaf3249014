"""Review a labelled recording in Foxglove: ``python -m pipeline.tools.review``.

    python -m pipeline.tools.review raw/simulated/radar/rec08_mixed.mcap --out review/rec08.mcap \\
        [--model models/pointnet | --predictions FILE.parquet] [--campaign raw/simulated]

Writes OUT.mcap (the returns, labels, predictions, truth, disagreements, /tf and /tf_static,
GPS tracks, regions, boxes, returns per second; pipeline/core/outputs/review.py lists the topics),
OUT.layout.json (a Foxglove layout: 3D panel following the host, Map panel with the tracks,
a plot of returns per second by class) and the review queue
``reports/review/<recording>.md|csv`` (intervals ranked by disagreement).

It reads the pipeline's outputs for the recording under ``--root`` (processed/labeled/points,
processed/sync/points, processed/labels/gps.parquet, processed/ingest/poses): run
``dvc repro merge_labels`` first. Predictions: ``--model`` classifies the returns with the
trained model (pipeline.core.learning.model_io.load_model, pipeline.core.learning.inference's
packing), or
``--predictions`` reads the Parquet ``pipeline.tools.predict`` wrote.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import polars as pl

from pipeline.core.base.files import write_json
from pipeline.core.base.params import ParamsError, load_params
from pipeline.core.dataset.features import EXTRA_FEATURES, derived_features
from pipeline.core.inputs.boxes import BoxFileError
from pipeline.core.inputs.campaign import CampaignError
from pipeline.core.labelling.label_region import RegionError
from pipeline.core.learning.model_io import ModelDirError
from pipeline.core.outputs import review


def _predict(points: pl.DataFrame, recording: str, model_dir: str) -> tuple[pl.DataFrame, str]:
    """Classify the recording's returns with a trained model, packed exactly as predict does
    (pipeline.core.learning.inference.predict_returns: the window stage's packing and seeds)."""
    from pipeline.core.learning.inference import predict_returns
    from pipeline.core.learning.model_io import load_model

    model = load_model(Path(model_dir))
    extra = [f for f in model.features if f in EXTRA_FEATURES]
    if extra:  # train.features beyond the paper's: from the labelled + synchronised points
        cols, _ = derived_features(points, float(model.window["length_ms"]))
        points = points.with_columns([pl.Series(f, cols[f]) for f in extra])
    feats = points.select("recording", "stamp_ns", "point", *model.features)
    # the long part of a review: progress lines with elapsed time and ETA, as predict prints
    return predict_returns(feats, recording, model, progress=True), model.name


def run(
    recording: str | Path,
    out: str | Path,
    campaign: str | Path,
    root: str | Path = ".",
    model: str | None = None,
    predictions: str | Path | None = None,
    queue_dir: str | Path | None = None,
    threshold: float = 0.6,
    interval_s: float = 2.0,
    tracks: str | Path | None = None,
) -> dict:
    out = Path(out)
    if out.suffix != ".mcap":
        raise review.ReviewInputError(f"{out}: --out must name an .mcap file")
    if out.exists() and out.resolve() == Path(recording).resolve():
        raise review.ReviewInputError(f"{out}: --out must differ from the input recording")
    pred, name = None, None
    if predictions is not None:
        pred = pl.read_parquet(predictions)
        name = Path(predictions).stem
    inp = review.load_inputs(recording, campaign, root, pred, name)
    if model is not None:
        inp.predictions, inp.model_name = _predict(inp.points, inp.recording, model)
    if tracks is not None:  # stage track's or predict --tracks' table
        tracks = Path(tracks)
        inp.tracks = pl.read_parquet(tracks)
        obstacles = tracks.with_suffix(".obstacles.parquet")
        if obstacles.is_file():
            inp.obstacles = pl.read_parquet(obstacles)
    summary = review.write_review(inp, out, threshold)
    has_truth = "/review/truth" in summary["messages"]
    lay = review.review_layout(summary, inp.campaign, inp.predictions is not None, has_truth)
    layout_path = out.with_suffix(".layout.json")
    write_json(lay, layout_path)
    qdir = Path(queue_dir) if queue_dir is not None else Path(root) / review.REVIEW_DIR
    md, csv, n_intervals = review.write_queue(inp, qdir, threshold, interval_s)
    return {
        **summary,
        "layout": str(layout_path),
        "queue": [str(md), str(csv)],
        "queue_intervals": n_intervals,
        "model": inp.model_name,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m pipeline.tools.review",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("recording", help="radar recording (.mcap) of the campaign")
    ap.add_argument("--out", required=True, help="output MCAP (the layout goes beside it)")
    ap.add_argument("--model", default=None, help="model directory, e.g. models/pointnet")
    ap.add_argument("--predictions", default=None, help="pipeline.tools.predict's Parquet instead")
    ap.add_argument("--campaign", default=None, help="campaign folder (default data.campaign)")
    ap.add_argument("--root", default=".", help="root of processed/ and reports/ (default .)")
    ap.add_argument("--params", default="params.yaml")
    ap.add_argument("--queue-dir", default=None, help="default ROOT/reports/review")
    ap.add_argument("--threshold", type=float, default=0.6, help="low-confidence threshold")
    ap.add_argument("--interval-s", type=float, default=2.0, help="review-queue interval")
    ap.add_argument(
        "--tracks",
        default=None,
        help="a tracks table (processed/tracks/<rec>.parquet or predict --tracks): adds "
        "/tracks/scene, /tracks/gps and /tracks/obstacles",
    )
    args = ap.parse_args(argv)
    if args.model and args.predictions:
        ap.error("give --model or --predictions, not both")
    try:
        campaign = args.campaign or load_params(args.params).data.campaign
        summary = run(
            args.recording,
            args.out,
            campaign,
            args.root,
            args.model,
            args.predictions,
            args.queue_dir,
            args.threshold,
            args.interval_s,
            args.tracks,
        )
    except (
        review.ReviewInputError,
        BoxFileError,
        CampaignError,
        ModelDirError,
        ParamsError,
        RegionError,
        FileNotFoundError,
    ) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(summary, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
