"""Stage `window`'s campaign-wide work (pipeline/stages/window.py is its shell): the split
checked as a whole, the oversampled copies packed, the feature scale fitted and the index
written over every recording's packed samples. The per-recording pieces it builds on (and
that stage `pack` shares) are in pipeline.core.dataset.window.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base import paths
from pipeline.core.base.files import (
    check_complete,
    finish_folder,
    output_dir,
    read_stats,
    write_json,
    write_parquet,
)
from pipeline.core.base.params import OversampleParams, SplitParams, WindowParams
from pipeline.core.base.schema import CLASS_NAMES, FEATURES
from pipeline.core.dataset.features import EXTRA_FEATURES
from pipeline.core.dataset.oversample import oversample
from pipeline.core.dataset.samples import WindowMeta, write_window_meta
from pipeline.core.dataset.shards import SplitShards, compose_split, write_split
from pipeline.core.dataset.split import campaign_split
from pipeline.core.dataset.window import (
    SPLITS,
    class_counts,
    distinct_rows,
    fit_scale,
    jitter_copies,
    pack_copies,
    recording_inputs,
    split_table,
    train_order,
    train_returns_rows,
    training_samples_of,
    window_report,
)
from pipeline.core.inputs.radar_layouts import power_kind_of

EXTRA_COUNTS = ("returns", "without_pose", "without_terrain")


def labelled_recordings(root: Path) -> tuple[list[str], dict[str, int], dict[str, int]]:
    """The labelled recordings (merge_labels_report's manifest), each one's first row in
    processed/labeled/points (point_index counts over the sorted files) and its rows."""
    files = check_complete(root / paths.LABELED_POINTS, "merge_labels_report")["files"]
    names, offsets, rows, row = [], {}, {}, 0
    for f in sorted(files):
        rec = Path(f).name.removesuffix(".parquet")
        names.append(rec)
        offsets[rec], rows[rec] = row, int(files[f]["rows"])
        row += rows[rec]
    return names, offsets, rows


def run_window(
    root: Path, p: WindowParams, split_p: SplitParams, oversample_p: OversampleParams
) -> None:
    """Stage window under `root`: checks the split, packs the oversampled copies, fits the
    scale, writes processed/windows/ and the three reports, and prints a summary."""
    recordings, offsets, n_rows = labelled_recordings(root)
    split_stats, tables, split_all, split_report = _check_split(root, p, split_p, recordings)
    packed = _check_packed(root, recordings, split_stats, n_rows)
    _prune_packed(root, set(recordings))

    # oversampling: the copies of airplane windows, packed from their recordings
    samples, over_report = oversample(split_all, oversample_p)
    ts = training_samples_of(samples, split_all)
    copies_tab = ts.filter(pl.col("copy") > 0)
    copies, train_keys, distinct_train = _pack_copies(root, p, recordings, copies_tab, packed)
    augmented = jitter_copies(copies, copies_tab, p.points) if copies is not None else 0

    # the scale: fitted on the (unique) training returns, applied as the shards are read
    scale, extra_scale, fitted_on = _fit_scales(root, p, recordings, tables)
    extra_meta = _extra_meta(root, p, recordings, extra_scale, fitted_on)

    report = window_report(
        packed,
        class_counts(copies["labels"]) if copies is not None else dict.fromkeys(CLASS_NAMES, 0),
        int(copies_tab.height),
        int((copies_tab["n_returns"].to_numpy() > p.points).sum()),
        augmented,
        distinct_train,
        p.points,
        p.length_ms,
    )
    report["extra_features"] = {
        k: extra_meta[k]
        for k in ("features", "returns", "without_pose", "without_terrain", "scale")
    }
    _write_windows(
        root,
        p,
        recordings,
        offsets,
        copies,
        train_keys,
        samples,
        scale,
        extra_scale,
        extra_meta,
        fitted_on,
        report,
    )
    write_json(split_report, root / paths.SPLIT_REPORT)
    write_json(over_report, root / paths.OVERSAMPLE_REPORT)
    write_json(report, root / paths.WINDOW_REPORT)
    _print_summary(recordings, split_report, over_report, report)


def _check_split(
    root: Path, p: WindowParams, split_p: SplitParams, recordings: list[str]
) -> tuple[dict, dict[str, pl.DataFrame], pl.DataFrame, dict]:
    """The campaign's split, checked as a whole: each recording's split stats, its window
    table, all of them concatenated and the campaign's split report. Completes
    processed/split (its manifest) on the way."""
    split_stats = read_stats(root, paths.SPLIT_STATS_FILE, recordings, "split")
    finish_folder(
        root,
        paths.SPLIT_DIR,
        paths.SPLIT_STATS,
        recordings,
        "window",
        {r: s["file"] for r, s in split_stats.items()},
    )
    tables = {r: split_table(root, r, p.length_ms) for r in recordings}
    split_all = pl.concat(list(tables.values()))
    split_report = campaign_split(
        split_all, {r: s["summary"] for r, s in split_stats.items()}, split_p
    )
    if not (split_all["split"] == "train").any() or not (split_all["split"] == "val").any():
        raise ValueError(f"{paths.SPLIT_DIR}: both splits need windows")
    return split_stats, tables, split_all, split_report


def _check_packed(
    root: Path, recordings: list[str], split_stats: dict, n_rows: dict[str, int]
) -> dict:
    """Every recording's pack stats, once its packed samples are checked to be those of this
    split and of its labelled rows."""
    packed = read_stats(root, paths.WINDOW_STATS_FILE, recordings, "pack")
    for r in recordings:
        d = root / paths.per_recording(paths.PACKED_DIR, r)
        if check_complete(d, "pack")["content_sha256"] != packed[r]["packed_sha256"]:
            raise ValueError(
                f"{d}: not the samples its stats describe; rerun "
                f"`dvc repro {paths.recording_stage('pack', r)}`"
            )
        if packed[r]["split_sha256"] != split_stats[r]["file"]["sha256"]:
            raise ValueError(
                f"{d}: packed from another split of {r}; rerun "
                f"`dvc repro {paths.recording_stage('pack', r)}`"
            )
        if packed[r]["rows"] != n_rows[r]:
            raise ValueError(
                f"{d}: packed from {packed[r]['rows']} labelled rows, {paths.LABELED_POINTS} "
                f"has {n_rows[r]}; rerun `dvc repro {paths.recording_stage('pack', r)}`"
            )
    return packed


def _pack_copies(
    root: Path, p: WindowParams, recordings: list[str], copies_tab: pl.DataFrame, packed: dict
) -> tuple[dict | None, dict[str, list], int]:
    """The oversampled copies packed from their recordings (None without any), the training
    samples' (recording, window, copy) keys of each recording's packed split and the distinct
    returns of the training samples, copies included."""
    copy_parts, distinct_train = [], 0
    train_keys = {"recording": [], "window": [], "copy": []}
    for r in recordings:
        copy0 = SplitShards(root / paths.per_recording(paths.PACKED_DIR, r) / "train")
        for k in train_keys:
            train_keys[k].append(copy0.column(k))
        mine = copies_tab.filter(pl.col("recording") == r)
        if mine.height == 0:
            distinct_train += packed[r]["distinct_returns_in_samples"]["train"]
            continue
        points, extra = recording_inputs(root, r)
        c = pack_copies(points, extra, mine, p.points, p.seed)
        distinct_train += distinct_rows(copy0.column("point_index"), c["point_index"])
        copy_parts.append(c)
    copies = (
        {k: np.concatenate([c[k] for c in copy_parts]) for k in copy_parts[0]}
        if copy_parts
        else None
    )
    return copies, train_keys, distinct_train


def _fit_scales(
    root: Path, p: WindowParams, recordings: list[str], tables: dict[str, pl.DataFrame]
) -> tuple[np.ndarray, np.ndarray, int]:
    """The scale of the paper's inputs and of the extra ones, and the training returns they
    were fitted on."""
    percentile = p.scale_percentile
    raw, raw_extra = _training_returns(root, recordings, tables)
    return fit_scale(raw, percentile), fit_scale(raw_extra, percentile), int(raw.shape[0])


def _extra_meta(
    root: Path, p: WindowParams, recordings: list[str], extra_scale: np.ndarray, fitted_on: int
) -> dict:
    """processed/windows/extra_meta.json: the extra inputs, their scale and counts."""
    extra_stats = read_stats(root, paths.EXTRA_INPUTS_STATS_FILE, recordings, "extra_inputs")
    return {
        "features": list(EXTRA_FEATURES),
        "scale": [float(s) for s in extra_scale],
        "percentile": p.scale_percentile,
        "fitted_on_returns": fitted_on,
        **{k: sum(int(s[k]) for s in extra_stats.values()) for k in EXTRA_COUNTS},
    }


def _write_windows(
    root: Path,
    p: WindowParams,
    recordings: list[str],
    offsets: dict[str, int],
    copies: dict | None,
    train_keys: dict[str, list],
    samples: pl.DataFrame,
    scale: np.ndarray,
    extra_scale: np.ndarray,
    extra_meta: dict,
    fitted_on: int,
    report: dict,
) -> None:
    """processed/windows: the copies' shards, each split's index over every recording's
    shards, the training samples, meta.json and extra_meta.json. Adds the shard counts to
    `report`."""
    index_scale = {"features": scale.tolist(), "extra": extra_scale.tolist()}
    with output_dir(root / paths.WINDOWS_DIR, "window") as out:
        parts = {
            name: [root / paths.per_recording(paths.PACKED_DIR, r) / name for r in recordings]
            for name in SPLITS
        }
        order = None
        if copies is not None:
            write_split(out / Path(paths.WINDOWS_COPIES).name, copies, p.shard_samples)
            parts["train"].append(out / Path(paths.WINDOWS_COPIES).name)
            order = train_order(
                *(
                    np.concatenate([*train_keys[k], copies[k]])
                    for k in ("recording", "window", "copy")
                )
            )
        for name in SPLITS:
            index = compose_split(
                out / name, parts[name], offsets, index_scale, order if name == "train" else None
            )
            report.setdefault("shards", {})[name] = len(index["shards"])
        write_parquet(samples, out / Path(paths.TRAIN_WINDOWS).name)
        write_json(extra_meta, out / Path(paths.WINDOWS_EXTRA_META).name)
        meta = WindowMeta(
            length_ms=p.length_ms,
            points=p.points,
            seed=p.seed,
            features=tuple(FEATURES),
            scale=tuple(float(s) for s in scale),
            scale_percentile=p.scale_percentile,
            fitted_on_returns=fitted_on,
            power_kind=power_kind_of(root / paths.INGEST_REPORT),
        )
        write_window_meta(meta, out / Path(paths.WINDOWS_META).name)


def _print_summary(
    recordings: list[str], split_report: dict, over_report: dict, report: dict
) -> None:
    shares = {
        k: (round(x, 3) if x is not None else None)
        for k, x in split_report["val_share_per_class"].items()
    }
    print(
        f"window: split of {len(recordings)} recording(s): windows train "
        f"{split_report['train']['windows']} val {split_report['val']['windows']} guard "
        f"{split_report['guard']['windows']}; val share per class {shares}\n"
        f"window: airplane fraction {over_report['airplane_fraction_before']:.4f} -> "
        f"{over_report['airplane_fraction_after']:.4f} with {over_report['copies_added']} "
        f"copies; {report['samples']} samples; packed airplane fraction in train "
        f"{report['packed_airplane_fraction_train']:.4f}"
    )
    if split_report.get("absent_classes"):
        print(
            f"window: not present in this campaign: {split_report['absent_classes']} (reported "
            f"as not present, never scored 0; recorded in {paths.SPLIT_REPORT})"
        )
    if over_report["decision"]:
        print(f"window: {over_report['decision']} (recorded in {paths.OVERSAMPLE_REPORT})")


def _training_returns(
    root: Path, recordings: list[str], tables: dict[str, pl.DataFrame]
) -> tuple[np.ndarray, np.ndarray]:
    """The raw inputs (paper's, extra) of every training return, recording after recording:
    what the scale is fitted on (only the columns needed are read)."""
    feats, extras = [], []
    for r in recordings:
        rows = train_returns_rows(tables[r])
        pts = pl.read_parquet(
            root / paths.per_recording(paths.LABELED_POINTS_FILE, r), columns=list(FEATURES)
        )
        feats.append(
            np.column_stack([pts[c].to_numpy().astype(np.float32) for c in FEATURES])[rows]
        )
        ex = pl.read_parquet(
            root / paths.per_recording(paths.EXTRA_INPUTS_FILE, r), columns=list(EXTRA_FEATURES)
        )
        extras.append(ex.to_numpy().astype(np.float32, copy=False)[rows])
    return np.concatenate(feats), np.concatenate(extras)


def _prune_packed(root: Path, keep: set[str]) -> None:
    """Remove processed/packed/<name> of a recording taken off the campaign (DVC leaves a
    removed stage's outputs behind) and its stats."""
    import shutil

    folder = root / paths.PACKED
    if folder.is_dir():
        for d in sorted(folder.iterdir()):
            if d.is_dir() and not d.name.startswith(".") and d.name not in keep:
                shutil.rmtree(d)
                print(f"window: removed {paths.PACKED}/{d.name} (not in data.recordings)")
    stats = root / paths.WINDOW_STATS
    if stats.is_dir():
        for f in sorted(stats.glob("*.json")):
            if f.stem not in keep:
                f.unlink()
