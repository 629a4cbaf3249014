"""Stage `characterise`: the paper's sensor characterisation (its Figures 4 and 5), measured
from the labelled returns.

For every labelled class (not the default ``ground``) with at least ``characterise.min_returns``
returns: detection areas in the azimuth and elevation planes with their coverage boundary,
and power (RCS proxy) rose plots. Per recording: the bird's-eye view of the returns coloured
by label with the GPS tracks, and the timeline of returns per second by class with each GPS
target's range. Computations in pipeline.core.evaluation.characterise, figures in
pipeline.core.figures.

Outputs: reports/characterisation/{*.png, coverage.json, README.md}.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.cli import StageContext, stage_main
from pipeline.core.base.files import begin_output, commit_output, read_table, write_json, write_text
from pipeline.core.base.progress import progress
from pipeline.core.base.schema import CLASS_IDS, CLASS_NAMES, DEFAULT_CLASS, KEY
from pipeline.core.dataset.points import read_labeled_points, read_point_table, recording_slices
from pipeline.core.evaluation.characterise import (
    N_POWER_BANDS,
    classes_to_characterise,
    coverage,
    readme,
)
from pipeline.core.figures.characterise import (
    detection_area_figure,
    power_rose_figure,
    recording_figure,
)
from pipeline.core.inputs.campaign import load_campaign


def run(ctx: StageContext) -> None:
    p = ctx.params.characterise
    campaign = load_campaign(ctx.campaign)
    target_drones = list(campaign.targets)
    # polars' own reader and zero-copy slices per recording below: memory stays near one
    # copy of these columns (x10: 5.4 GB with pyarrow tables and a group_by copy of all rows)
    pts = read_labeled_points(
        ctx.path(paths.LABELED_POINTS),
        [*KEY, "range_m", "azimuth_deg", "elevation_deg", "power", "e", "n", "label"],
    )
    sync = read_point_table(ctx.path(paths.SYNC_POINTS), [*KEY, "t_utc_ns"], "sync")
    if sync.select(KEY).equals(pts.select(KEY)):  # the usual case: both in key order
        pts = pts.with_columns(sync["t_utc_ns"])
    else:
        pts = pts.join(sync, on=list(KEY), how="left", maintain_order="left")
    poses = read_table(
        ctx.path(paths.INGEST_POSES), columns=["drone", "t_utc_ns", "e", "n", "u"]
    ).sort("drone", "t_utc_ns")
    host = poses.filter(pl.col("drone") == campaign.host)
    targets = {d: poses.filter(pl.col("drone") == d) for d in target_drones}

    out = begin_output(ctx.path(paths.CHARACTERISATION))  # renamed into place once complete
    labels = pts["label"].to_numpy()
    classes = classes_to_characterise(labels, p.min_returns)
    counts = np.bincount(labels.astype(np.int64), minlength=len(CLASS_NAMES))
    data = {}
    for c in classes:
        sel = pts.filter(pl.col("label") == CLASS_IDS[c])
        d = {
            "r": sel["range_m"].cast(pl.Float64).to_numpy(),
            "az": sel["azimuth_deg"].cast(pl.Float64).to_numpy(),
            "el": sel["elevation_deg"].cast(pl.Float64).to_numpy(),
            "pw": sel["power"].cast(pl.Float64).to_numpy(),
        }
        d["coverage"] = coverage(d["r"], d["az"], d["el"], d["pw"], p)
        data[c] = d
    cov = {
        "classes": {c: d["coverage"] for c, d in data.items()},
        "skipped_classes": {
            c: int(counts[CLASS_IDS[c]])
            for c in CLASS_NAMES
            if c != DEFAULT_CLASS and c not in classes
        },
        "params": p.model_dump(),
        "recordings": {},
        "returns_without_time": int(pts["t_utc_ns"].is_null().sum()),
    }
    figures: dict = {"power_rose": {}, "recordings": {}}
    if data:
        detection_area_figure(data, p, out / "detection_areas.png")
        figures["detection_areas"] = "detection_areas.png"
        all_pw = np.concatenate([d["pw"] for d in data.values()])
        power_edges = np.quantile(all_pw, np.linspace(0, 1, N_POWER_BANDS + 1))
        for c, d in data.items():
            name = f"power_rose_{c}.png"
            power_rose_figure(c, d, power_edges, p, out / name)
            figures["power_rose"][c] = name
    else:
        figures["detection_areas"] = None
    for rec, a, b in progress(recording_slices(pts), desc="characterise recordings", unit="rec"):
        part = pts.slice(a, b - a).filter(pl.col("t_utc_ns").is_not_null())
        if part.height == 0:  # no return with a time: nothing to draw
            continue
        name = f"recording_{rec}.png"
        cov["recordings"][rec] = recording_figure(rec, part, host, targets, p, out / name)
        figures["recordings"][rec] = name
    write_json(cov, out / "coverage.json")
    write_text(readme(cov, figures), out / "README.md")
    commit_output(ctx.path(paths.CHARACTERISATION), "characterise")
    summary = ", ".join(
        f"{c}: {v['max_range_m']} m, az {v['azimuth_extent_deg']} deg, "
        f"el {v['elevation_extent_deg']} deg"
        for c, v in cov["classes"].items()
    )
    print(f"characterise: {summary}")


def main(argv: list[str] | None = None) -> None:
    stage_main("characterise", __doc__, run, argv, uses_campaign=True)


if __name__ == "__main__":
    main()
