"""Stage `track`: tracked hazards on every validation recording.

The model of `tracks.model` classifies every validation return once (val_all's scored
slots: the returns evaluate scores, with the same shards, scale and model checks), the
returns predicted as a hazard class are clustered into detections per window, infrastructure
returns into an obstacle map, and the EKF tracker turns the detections into tracks with
closest approach and alerts relative to the host (pipeline/core/tracking). The tracks are
scored as objects against the simulator's truth (truth/<recording>.parquet) where the
campaign has one, and otherwise against the GPS logs of its cooperative targets (role: target
in campaign.yaml; only the classes they have are scored).

Outputs: processed/tracks/<recording>.parquet (one row per confirmed track and window) and
<recording>.obstacles.parquet (occupied voxels); reports/tracks/: metrics.json (copied into
reports/metrics.json `tracks` by evaluate), per_class.csv, tracks.md, first_confirmation.csv,
cpa_error.csv, recall_by_range.csv, bev_<recording>.png, first_confirmation.png.
"""

from __future__ import annotations

from contextlib import ExitStack

import numpy as np
import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.files import (
    check_complete,
    output_dir,
    write_json,
    write_parquet,
    write_text,
)
from pipeline.core.dataset.features import load_extra_meta
from pipeline.core.dataset.points import read_labeled_points
from pipeline.core.dataset.samples import check_model, load_window_meta, load_windows
from pipeline.core.figures.track import plot_first_confirmation, plot_tracks_bev
from pipeline.core.inputs.campaign import load_campaign
from pipeline.core.learning.model_io import load_model
from pipeline.core.tracking.inputs import (
    gps_truth_objects,
    load_truth_objects,
    predicted_returns,
    recording_returns,
    target_columns,
)
from pipeline.core.tracking.metrics import (
    PAPER_DETECTION_RANGE_M,
    ObjectEvaluation,
    truth_objects,
)
from pipeline.core.tracking.recording import track_recording
from pipeline.core.tracking.report import per_class_frame, tracks_markdown

POINT_COLUMNS = ["point", "e", "n", "u", "doppler"]


def run(ctx: StageContext) -> None:
    p = ctx.params.tracks
    check_complete(ctx.path(paths.WINDOWS_DIR), "window")
    w = load_windows(ctx.path(paths.WINDOWS_VAL_ALL), "all_returns")
    meta = load_window_meta(ctx.path(paths.WINDOWS_META))
    model_dir = ctx.path(paths.model_dir(p.model))
    check_complete(model_dir)
    model = load_model(model_dir)
    extra = ctx.path(paths.WINDOWS_EXTRA_META)
    check_model(model, meta, paths.model_dir(p.model), load_extra_meta(extra))
    pred = predicted_returns(model, w, f"{paths.model_dir(p.model)} on {paths.WINDOWS_VAL_ALL}")
    del model
    points = read_labeled_points(ctx.path(paths.LABELED_POINTS), POINT_COLUMNS)
    pred = pl.concat(
        [pred, points.select(pl.all().gather(pred["point_index"].to_numpy()))], how="horizontal"
    )
    del points
    targets = {d: t.class_ for d, t in load_campaign(ctx.campaign).targets.items()}
    source = truth_source(ctx.campaign, targets, p.hazard_classes)
    scored = [c for c in p.hazard_classes if source == "simulator" or c in targets.values()]
    ev = ObjectEvaluation(
        list(p.hazard_classes), p.match_m, p.cpa_min_lead_s, p.cpa_max_lead_s, p.max_gap_s,
        scored_classes=scored,
    )  # fmt: skip
    sync_columns = target_columns(targets) if source == "gps" else ()
    counts: dict = {"recordings": {}}
    with ExitStack() as stack:
        out = stack.enter_context(output_dir(ctx.path(paths.TRACKS_DIR), "track"))
        rep = stack.enter_context(output_dir(ctx.path(paths.TRACKS_REPORTS), "track"))
        figures = []
        for (rec,), rp in pred.group_by("recording", maintain_order=True):
            sync = pl.read_parquet(
                ctx.path(paths.SYNC_POINTS_FILE.format(recording=rec)),
                columns=["stamp_ns", "point", "host_e", "host_n", "host_u", *sync_columns],
            )
            truth = load_truth_objects(ctx.campaign / "truth" / f"{rec}.parquet")
            df, without_pose = recording_returns(rp, sync, truth, sync_columns)
            res = track_recording(df, p, meta.length_ms)
            write_parquet(res.tracks, out / f"{rec}.parquet")
            write_parquet(
                pl.DataFrame(
                    {
                        "e": res.obstacles.centres[:, 0],
                        "n": res.obstacles.centres[:, 1],
                        "u": res.obstacles.centres[:, 2],
                        "returns": res.obstacles.count,
                    }
                ),
                out / f"{rec}.obstacles.parquet",
            )
            tobj = None
            if source == "simulator" and truth is not None:
                tobj = _simulator_truth(df, p.hazard_classes)
            elif source == "gps":
                gps = ctx.path(paths.GPS_LABELS_FILE.format(recording=rec))
                tobj = gps_truth_objects(
                    df, pl.read_parquet(gps) if gps.is_file() else _NO_LABELS, targets, scored
                )
            if tobj is not None:
                ev.add(rec, res.tracks, res.detections, tobj, res.host)
            counts["recordings"][rec] = {
                "returns": df.height,
                "returns_without_pose": without_pose,
                "windows": int(res.host.window.size),
                "detections": len(res.detections),
                "confirmed_tracks": int(res.tracks["track_id"].n_unique()),
                "track_rows": res.tracks.height,
                "obstacle_voxels": len(res.obstacles),
            }
            name = f"bev_{rec}.png"
            plot_tracks_bev(res.tracks, tobj, res.host.position, f"{rec}: tracks", rep / name)
            figures.append(name)
        summary = ev.summary() if source else {"per_class": {}}
        summary["truth"] = source or False
        if source == "gps":
            summary["gps_targets"] = targets
            summary["unscored_classes"] = [c for c in p.hazard_classes if c not in scored]
        summary["counts"] = counts
        summary["model"] = p.model
        write_json(_round(summary), rep / "metrics.json")
        if source:
            _write_object_reports(rep, ev, summary, figures, p.range_bins_m)
        else:
            write_text("# Tracks\n\nNo truth in this campaign: tracks not scored.\n",
                       rep / "tracks.md")  # fmt: skip


def _simulator_truth(df: pl.DataFrame, hazard_classes) -> pl.DataFrame:
    s = df.sort("stamp_ns")
    return truth_objects(
        s["window"].to_numpy(),
        s["stamp_ns"].to_numpy(),
        s.select("e", "n", "u").to_numpy(),
        s["object"].fill_null("").to_numpy(),
        s["truth"].fill_null(0).to_numpy(),
        hazard_classes,
    )


def _write_object_reports(rep, ev, summary: dict, figures: list[str], range_bins_m) -> None:
    first, cpa = ev.tables()
    per_class_frame(summary).write_csv(rep / "per_class.csv", float_precision=6)
    first.write_csv(rep / "first_confirmation.csv", float_precision=3)
    cpa.write_csv(rep / "cpa_error.csv", float_precision=3)
    ev.recall_by_range(range_bins_m).write_csv(rep / "recall_by_range.csv", float_precision=4)
    plot_first_confirmation(first, rep / "first_confirmation.png", PAPER_DETECTION_RANGE_M)
    figures.insert(0, "first_confirmation.png")
    write_text(tracks_markdown(summary, figures), rep / "tracks.md")


_NO_LABELS = pl.DataFrame(schema={"stamp_ns": pl.Int64, "point": pl.Int32, "label": pl.Int8})


def truth_source(campaign, targets: dict[str, str], hazard_classes) -> str | None:
    """What the tracks are scored against: "simulator" (the campaign has truth/), "gps" (a
    cooperative target of a hazard class has a log), or None (nothing to score against)."""
    if (campaign / "truth").is_dir():
        return "simulator"
    if any(c in hazard_classes for c in targets.values()):
        return "gps"
    return None


def _round(obj):
    if isinstance(obj, dict):
        return {k: _round(v) for k, v in obj.items()}
    if isinstance(obj, float):
        return round(obj, 6) if np.isfinite(obj) else None
    return obj


def main(argv=None):
    stage_main("track", __doc__, run, argv, uses_campaign=True)


if __name__ == "__main__":
    main()
