"""Pose columns for prediction: a model with pose features (`height`, `ego_doppler`,
pipeline.core.dataset.features) needs the recording's host flight log, read from its campaign and
synchronised as the sync stage does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base.params import SyncParams
from pipeline.core.dataset.features import EXTRA_FEATURES, derived_features, needs_pose
from pipeline.core.inputs.campaign import load_campaign
from pipeline.core.inputs.flightlog import read_flightlog
from pipeline.core.inputs.ingest import poses_table
from pipeline.core.labelling.sync import NS, Track, frames_of, host_pose, returns_enu


def host_pose_columns(points: pl.DataFrame, campaign_dir, recording: str) -> pl.DataFrame:
    """POSE_COLUMNS for one recording's returns (ingest's table) from its campaign's host
    flight logs, as the sync stage computes them (clock offsets, mount, sync.max_gap_s default).

    For predict: a model with pose features needs the recording's flight log."""
    campaign_dir = Path(campaign_dir)
    campaign = load_campaign(campaign_dir)
    host = campaign.host
    spec = campaign.drones[host]
    files = sorted((campaign_dir / "flightlogs" / host).glob("*.csv"))
    if not files:
        raise PoseNeededError(
            f"{campaign_dir / 'flightlogs' / host}: no host flight log; the model's pose "
            "features need one"
        )
    logs = [(f.name, read_flightlog(f, spec.format, role="host").table) for f in files]
    poses, _ = poses_table(host, logs, campaign.ground_station.origin)
    track = Track.from_poses(poses)
    frames, fidx, per_frame = frames_of(points["stamp_ns"].to_numpy())
    t_frame = frames + int(round(campaign.radar.clock_offset_s * NS))
    max_gap_ns = int(round(SyncParams().max_gap_s * NS))
    t_ref = int(track.t_ns[0]) if len(track) else 0
    hp, valid, _ = host_pose(
        track, t_frame, int(round(spec.clock_offset_s * NS)), max_gap_ns, t_ref, per_frame
    )
    if not valid.any():
        raise PoseNeededError(
            f"{recording}: the host flight logs in {campaign_dir / 'flightlogs' / host} do not "
            "cover this recording; the model's pose features need them"
        )
    e, n, u = returns_enu(points, hp, campaign.radar.mount.ypr, fidx)
    vf = valid[fidx]
    cols = {
        "t_utc_ns": t_frame[fidx],
        "host_e": np.where(vf, hp["host_e"][fidx], np.nan),
        "host_n": np.where(vf, hp["host_n"][fidx], np.nan),
        "host_u": np.where(vf, hp["host_u"][fidx], np.nan),
        "e": np.where(vf, e, np.nan),
        "n": np.where(vf, n, np.nan),
        "u": np.where(vf, u, np.nan),
    }
    return points.with_columns(
        [pl.Series(k, v, nan_to_null=k != "t_utc_ns") for k, v in cols.items()]
    )


def add_model_inputs(points: pl.DataFrame, recording: str, model, campaign_dir=None):
    """ingest's points table + the derived inputs the model's features name (predict).

    Pose features (`height`, `ego_doppler`) come from the recording's host flight log in
    ``campaign_dir``; without one the model refuses, naming what it needs."""
    feats = list(model.features)
    extra = [f for f in feats if f in EXTRA_FEATURES]
    if not extra:
        return points
    pose = needs_pose(feats)
    if pose:
        if campaign_dir is None:
            raise PoseNeededError(
                f"model {model.name!r} uses the pose features {pose}: it needs the host's "
                f"flight log of {recording!r}; pass --campaign DIR (a campaign folder whose "
                "flightlogs/<host>/ covers the recording, DATA_FORMATS.md)"
            )
        points = host_pose_columns(points, campaign_dir, recording)
    window = model.window
    cols, _ = derived_features(points, float(window["length_ms"]))
    return points.with_columns([pl.Series(f, cols[f]) for f in extra])


class PoseNeededError(ValueError):
    """A model with pose features was given no flight log."""
