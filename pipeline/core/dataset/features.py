"""Model input features beyond the paper's five (`train.features`).

The paper's input is x, y, z, power, doppler in the radar frame (`schema.FEATURES`, the set
`paper`). The derived per-point inputs here are what radar engineers add:

- `height`: the return's height above the ground station, metres: `u` of the synchronised
  ENU position (processed/sync/points; needs the host pose).
- `ego_doppler`: the Doppler with the host's own motion removed, m/s. A static object seen
  from a host moving with velocity v (ENU) has radial velocity ``-v . r_hat`` (r_hat the unit
  vector host -> return; DATA_FORMATS.md: positive when the range grows, the simulator's
  ``(v_obj - v_host) . r_hat``), so ``ego_doppler = doppler + v . r_hat`` reads ~0 for static
  returns while the host moves and the target's own radial velocity otherwise. v is the
  derivative of the host's interpolated track at each frame (central differences over the
  recording's frames, one-sided at its ends); needs the host pose.
- `height_above_terrain`: `u` above a terrain estimate made from the recording's own
  returns (no map needed): the median `u` of every TERRAIN_CELL_M x TERRAIN_CELL_M cell (ENU
  e, n) that holds at least TERRAIN_MIN_RETURNS returns (ground is most of them), then the
  median of those medians over the return's cell and its 8 neighbours, so that a cell that
  a building or a hovering drone fills takes the ground around it (and a slope, symmetric
  around the cell, adds no bias, which the lowest neighbour would). The station's height
  (`height`) carries the terrain's own slope; this one reads ~0 on the ground everywhere;
  needs the host pose.
  Returns with a pose but no counted cell nearby get 0 (`without_terrain`, counted).
- `revisits`: how many returns of the same recording the radar saw within REVISIT_BOX_M
  (each ENU axis) of this one in the REVISIT_PAST_S before its frame (its own frame left
  out). A wall, a fence post or a building corner is hit again and again at fixed spots
  while the host flies past; ground clutter and moving targets are not. It separates the
  low rows of a structure (0.3-0.8 m above the terrain, where neither height nor power nor
  Doppler tells them from the ground) from the ground, which one return at a time cannot.
  Causal (past frames only), so it can run online; needs the host pose.
- `range`: sqrt(x^2 + y^2 + z^2), metres (radar frame, no pose needed).
- `time_in_window`: seconds since the start of the return's window (window stage's windows:
  (stamp - first stamp of the recording) // length), no pose needed.

Returns without a host pose (sync's nulls, counted in reports/data/sync.json) get
`height` 0 and `ego_doppler` = `doppler` (no compensation possible); they are counted
(`without_pose`) in reports/data/extra_inputs.json.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl

from pipeline.core.base.feature_names import (  # noqa: F401 - the names, re-exported here
    ALL_FEATURES,
    EXTRA_FEATURES,
    FEATURE_SETS,
    POSE_FEATURES,
    resolve_features,
)
from pipeline.core.base.schema import FEATURES

# the terrain estimate of `height_above_terrain`: cell size (m) and the returns a cell needs
TERRAIN_CELL_M = 20.0
TERRAIN_MIN_RETURNS = 20
# `revisits`: half-width of the box around a return (m, each ENU axis) and how far back (s)
REVISIT_BOX_M = 0.5
REVISIT_PAST_S = 2.0
# Columns of processed/sync/points the pose features need.
POSE_COLUMNS: tuple[str, ...] = ("t_utc_ns", "host_e", "host_n", "host_u", "e", "n", "u")


def needs_pose(features) -> list[str]:
    return [f for f in features if f in POSE_FEATURES]


def pose_free(features) -> tuple[str, ...]:
    """The inputs of ``features`` that need no host pose (the fallback model's)."""
    return tuple(f for f in features if f not in POSE_FEATURES)


def inputs_needed(features) -> dict:
    """What a model on ``features`` needs to label a recording (its meta.json `needs`): the
    radar recording always; the host's flight log (a campaign folder) for pose features."""
    pose = needs_pose(features)
    return {
        "inputs": list(features),
        "pose_inputs": pose,
        "flight_log": "host" if pose else None,
        "campaign": bool(pose),
    }


def host_velocity(
    recording: np.ndarray, t_ns: np.ndarray, host_e: np.ndarray, host_n, host_u
) -> np.ndarray:
    """Host velocity (k, 3) m/s per frame row: rows sorted by (recording, t), one per frame.

    Central differences of the host position over neighbouring frames of the same recording
    (one-sided at the recording's ends); NaN where a neighbour has no pose."""
    k = t_ns.size
    pos = np.column_stack([host_e, host_n, host_u]).astype(np.float64)
    t = t_ns.astype(np.int64)
    if k < 2:
        return np.full((k, 3), np.nan)
    same_prev = np.r_[False, recording[1:] == recording[:-1]]
    same_next = np.r_[recording[:-1] == recording[1:], False]
    i = np.arange(k)
    lo = np.where(same_prev, i - 1, i)
    hi = np.where(same_next, i + 1, i)
    dt = (t[hi] - t[lo]) / 1e9
    with np.errstate(invalid="ignore", divide="ignore"):
        v = (pos[hi] - pos[lo]) / dt[:, None]
    v[dt <= 0] = np.nan
    return v


def height_above_terrain(
    recording: pl.Series, e: np.ndarray, n: np.ndarray, u: np.ndarray, ok: np.ndarray
) -> tuple[np.ndarray, int]:
    """`u` above the terrain estimate of each return's recording (see the module docstring)
    and the number of returns with a pose (``ok``) but no counted cell around them."""
    cell = TERRAIN_CELL_M
    df = pl.DataFrame(
        {
            "recording": recording,
            "ce": np.where(ok, np.floor(np.nan_to_num(e) / cell), 0).astype(np.int64),
            "cn": np.where(ok, np.floor(np.nan_to_num(n) / cell), 0).astype(np.int64),
            "u": np.nan_to_num(u),
            "ok": ok,
        }
    )
    keys = ["recording", "ce", "cn"]
    cells = (
        df.filter("ok")
        .group_by(keys)
        .agg(pl.col("u").median().alias("level"), pl.len().alias("k"))
        .filter(pl.col("k") >= TERRAIN_MIN_RETURNS)
    )
    around = (
        pl.concat(
            [
                cells.select("recording", pl.col("ce") + de, pl.col("cn") + dn, pl.col("level"))
                for de in (-1, 0, 1)
                for dn in (-1, 0, 1)
            ]
        )
        .group_by(keys)
        .agg(pl.col("level").median())
    )
    level = (
        df.select(keys)
        .with_row_index("_row")
        .join(around, on=keys, how="left")
        .sort("_row")["level"]
        .fill_null(np.nan)
        .to_numpy()
    )
    good = ok & np.isfinite(level)
    hat = np.where(good, np.nan_to_num(u) - np.nan_to_num(level), 0.0).astype(np.float32)
    return hat, int((ok & ~good).sum())


def revisits(
    recording: np.ndarray, t_ns: np.ndarray, e: np.ndarray, n: np.ndarray, u, ok: np.ndarray
) -> np.ndarray:
    """`revisits` of every return (see the module docstring); 0 where ``ok`` is False (no
    pose). One k-d tree per recording over (e, n, u, t) scaled so that the box is a
    Chebyshev ball of radius 1: space by REVISIT_BOX_M, time by half the past span, each
    return queried half a span (and 1 ms, so that its own frame stays out) before its frame."""
    from scipy.spatial import cKDTree

    out = np.zeros(ok.shape[0], np.float32)
    rows = np.flatnonzero(ok)
    if rows.size == 0:
        return out
    half = REVISIT_PAST_S / 2
    rec = np.asarray(recording)[rows]
    for r in np.unique(rec):
        m = rows[rec == r]
        t = (t_ns[m].astype(np.int64) - int(t_ns[m].min())) / 1e9
        space = np.column_stack([e[m], n[m], u[m]]) / REVISIT_BOX_M
        tree = cKDTree(np.column_stack([space, t / half]))
        query = np.column_stack([space, (t - half - 1e-3) / half])
        out[m] = tree.query_ball_point(query, r=1.0, p=np.inf, return_length=True, workers=-1)
    return out


def derived_features(
    points: pl.DataFrame, length_ms: float, origin_ns: dict[str, int] | None = None
) -> tuple[dict[str, np.ndarray], dict]:
    """Every EXTRA_FEATURES column (float32) for a table of returns, same row order.

    ``points``: recording, stamp_ns, x, y, z, doppler and, for the pose features, POSE_COLUMNS
    (processed/sync/points; nulls where there is no host pose). Without the pose columns the
    pose features are absent from the result. ``origin_ns``: per recording, the stamp its
    windows count from (default: its first stamp in ``points``).
    Returns (name -> array, report with `returns` and `without_pose`).
    """
    x, y, z = (points[c].to_numpy().astype(np.float64) for c in ("x", "y", "z"))
    out: dict[str, np.ndarray] = {"range": np.sqrt(x * x + y * y + z * z).astype(np.float32)}
    rec = points["recording"]
    stamp = points["stamp_ns"].to_numpy().astype(np.int64)
    if origin_ns is None:
        first = points.select(pl.col("stamp_ns").min().over("recording"))["stamp_ns"].to_numpy()
    else:
        first = rec.replace_strict(origin_ns, return_dtype=pl.Int64).to_numpy()
    length_ns = int(round(length_ms * 1e6))  # packing.window_length_ns
    start = first + ((stamp - first) // length_ns) * length_ns
    out["time_in_window"] = ((stamp - start) / 1e9).astype(np.float32)
    report = {"returns": points.height, "without_pose": 0, "without_terrain": 0}
    if all(c in points.columns for c in POSE_COLUMNS):
        pose = points.select(
            "recording", *[pl.col(c).cast(pl.Float64) for c in POSE_COLUMNS[1:]], "t_utc_ns"
        ).with_row_index("_row")
        frames = (
            pose.group_by("recording", "t_utc_ns", maintain_order=True)
            .agg(pl.col("host_e", "host_n", "host_u").first())
            .sort("recording", "t_utc_ns")
        )
        v = host_velocity(
            frames["recording"].to_numpy(),
            frames["t_utc_ns"].to_numpy(),
            *(frames[c].fill_null(np.nan).to_numpy() for c in ("host_e", "host_n", "host_u")),
        )
        frames = frames.select("recording", "t_utc_ns").with_columns(
            pl.Series("_ve", v[:, 0]), pl.Series("_vn", v[:, 1]), pl.Series("_vu", v[:, 2])
        )
        joined = pose.join(frames, on=["recording", "t_utc_ns"], how="left").sort("_row")
        num = [*POSE_COLUMNS[1:], "_ve", "_vn", "_vu"]
        g = {c: joined[c].fill_null(np.nan).to_numpy() for c in num}
        d = np.column_stack([g["e"] - g["host_e"], g["n"] - g["host_n"], g["u"] - g["host_u"]])
        dist = np.linalg.norm(d, axis=1)
        vel = np.column_stack([g["_ve"], g["_vn"], g["_vu"]])
        with np.errstate(invalid="ignore", divide="ignore"):
            v_r = np.einsum("ij,ij->i", vel, d) / dist
        doppler = points["doppler"].to_numpy().astype(np.float64)
        ok = np.isfinite(v_r) & np.isfinite(g["u"])
        out["height"] = np.where(ok, g["u"], 0.0).astype(np.float32)
        out["ego_doppler"] = np.where(ok, doppler + np.nan_to_num(v_r), doppler).astype(np.float32)
        out["height_above_terrain"], report["without_terrain"] = height_above_terrain(
            rec, g["e"], g["n"], g["u"], ok
        )
        out["revisits"] = revisits(
            rec.to_numpy(), joined["t_utc_ns"].fill_null(0).to_numpy(), g["e"], g["n"], g["u"], ok
        )
        report["without_pose"] = int((~ok).sum())
    return out, report


# --------------------------------------------------------------------------- model inputs


# How each input is computed, for a runtime that feeds an exported model (pipeline.tools.export
# writes these into the model's input contract, in the model's order).
_PAPER_HOW = "the radar's own field, radar frame, unscaled (DATA_FORMATS.md)"
FEATURE_HOW: dict[str, dict[str, str]] = {
    "x": {"unit": "m", "how": _PAPER_HOW},
    "y": {"unit": "m", "how": _PAPER_HOW},
    "z": {"unit": "m", "how": _PAPER_HOW},
    "power": {"unit": "dB (the campaign's power_kind)", "how": _PAPER_HOW},
    "doppler": {"unit": "m/s, positive when the range grows", "how": _PAPER_HOW},
    "height": {
        "unit": "m",
        "how": "u (ENU up) of the return above the ground station: the host's synchronised "
        "pose (flight log at the frame time) applied to x, y, z through the radar mount; 0 "
        "without a pose",
    },
    "ego_doppler": {
        "unit": "m/s",
        "how": "doppler + v . r_hat, v the host's ENU velocity at the frame (central "
        "differences of its track), r_hat the unit vector host -> return",
    },
    "range": {"unit": "m", "how": "sqrt(x^2 + y^2 + z^2), radar frame"},
    "time_in_window": {
        "unit": "s",
        "how": "stamp minus the start of the return's window (windows of window.length_ms "
        "counted from the recording's first stamp)",
    },
    "height_above_terrain": {
        "unit": "m",
        "how": f"u above the median-of-medians terrain of {TERRAIN_CELL_M:g} m ENU cells "
        f"holding >= {TERRAIN_MIN_RETURNS} returns (the return's cell and its 8 neighbours)",
    },
    "revisits": {
        "unit": "count",
        "how": f"returns of the same recording within {REVISIT_BOX_M:g} m (each ENU axis) of "
        f"this one in the {REVISIT_PAST_S:g} s before its frame, its own frame left out "
        "(causal: past frames only)",
    },
}
REFERENCE = (
    "pipeline.core.dataset.features.derived_features(points, length_ms): every derived input of a "
    "table of returns (recording, stamp_ns, x, y, z, doppler and, for the pose inputs, "
    "t_utc_ns, host_e, host_n, host_u, e, n, u: the returns placed with the host's pose as "
    "pipeline.core.dataset.pose_features does from a flight log); then divide each column by scale"
)


def feature_set_name(features) -> str:
    """The FEATURE_SETS name of an input list (paper+height+revisits), else the list joined."""
    features = tuple(features)
    named = [k for k, v in FEATURE_SETS.items() if v == features]
    return named[0] if named else ",".join(features)


def input_contract(features, scale) -> dict:
    """The inputs an exported model takes, in order: name, index, scale (divide the raw value
    by it), unit, whether it needs the host's pose, how to compute it, and the reference
    implementation a runtime can call."""
    features = list(features)
    if len(scale) != len(features):
        raise ValueError(f"{len(features)} features but {len(scale)} scales")
    return {
        "order": features,
        "inputs": [
            {
                "index": i,
                "name": f,
                "scale": float(s),
                "needs_pose": f in POSE_FEATURES,
                **FEATURE_HOW.get(f, {"unit": "?", "how": "?"}),
            }
            for i, (f, s) in enumerate(zip(features, scale))
        ],
        "needs_pose": any(f in POSE_FEATURES for f in features),
        "reference_implementation": REFERENCE,
    }


def load_extra_meta(path: str | Path) -> dict | None:
    path = Path(path)
    if not path.is_file():
        return None
    d = json.loads(path.read_text())
    if list(d.get("features", [])) != list(EXTRA_FEATURES) or len(d.get("scale", [])) != len(
        EXTRA_FEATURES
    ):
        raise ValueError(
            f"{path}: features {d.get('features')} / scale {d.get('scale')} do not match "
            f"{list(EXTRA_FEATURES)} (rerun `window`)"
        )
    return d


def input_scale(paper_scale, extra_scale, features) -> list[float]:
    """The scale of each of `features` (paper's from meta.json, the others' from
    extra_meta.json), in the order of `features`."""
    by_name = dict(zip(FEATURES, [float(s) for s in paper_scale]))
    if extra_scale is not None:
        by_name.update(zip(EXTRA_FEATURES, [float(s) for s in extra_scale]))
    missing = [f for f in features if f not in by_name]
    if missing:
        raise ValueError(f"no scale for features {missing} (rerun `window`)")
    return [by_name[f] for f in features]


def select_inputs(
    paper: np.ndarray, extra: np.ndarray | None, features, where: str = ""
) -> np.ndarray:
    """(N, P, len(features)) float32 from the paper's (N, P, 5) and the extra
    (N, P, len(EXTRA_FEATURES)) arrays (both scaled). The paper set returns ``paper`` itself
    (no copy)."""
    features = tuple(features)
    if features == FEATURES:
        return paper
    chans = []
    for f in features:
        if f in FEATURES:
            chans.append(paper[:, :, FEATURES.index(f)])
        else:
            if extra is None:
                raise ValueError(
                    f"{where}: feature {f!r} needs the window stage's extra inputs "
                    "(the shards' `extra` arrays); rerun `window`"
                )
            if extra.shape[:2] != paper.shape[:2]:
                raise ValueError(f"{where}: extra {extra.shape} does not match {paper.shape}")
            chans.append(extra[:, :, EXTRA_FEATURES.index(f)])
    return np.ascontiguousarray(np.stack(chans, axis=-1), dtype=np.float32)
