"""What a model was trained on, and whether a recording's inputs look like it.

At training time (stages train, train_baselines) every model directory gets
``input_ranges.json``: per input feature (raw units, the scale multiplied back) the quantiles
QUANTILES of the training samples' returns, and per class the range (min, max and the 1-99 %
interval) of each feature over the returns of that class. ``predict`` compares a recording
with it (``check_inputs``): a feature whose values mostly lie outside the training interval,
or the returns of a predicted class whose feature lies outside that class's training range, is
a warning naming the feature and the likely cause (another radar, another ``power_kind``, ...),
printed and recorded in predict's output metadata.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.core.base.paths import INPUT_RANGES_FILE

QUANTILES = (0.001, 0.01, 0.05, 0.5, 0.95, 0.99, 0.999)
MAX_ROWS = 1_000_000  # training returns read for the statistics (every k-th sample)
# a feature is out of distribution when more than OUTSIDE_FRACTION of a recording's returns lie
# outside the training's [0.1 %, 99.9 %] interval (0.2 % of the training returns do)
OUTSIDE_FRACTION = 0.10
CLASS_OUTSIDE_FRACTION = 0.25  # of the returns predicted as a class, outside its 1-99 % range
CLASS_MIN_RETURNS = 20

CAUSES = {
    "power": "another radar, or another power_kind (power_db, rcs_dbsm and snr_db have "
    "different levels: campaign.yaml radar.power_kind, or predict --power-kind)",
    "doppler": "another radar's Doppler convention or units (radar.doppler_sign: -1 where "
    "positive means approaching; m/s), or a faster host",
    "ego_doppler": "another radar's Doppler convention (doppler_sign), or a host pose that does "
    "not match the recording (clock_offset_s)",
    "x": "another radar (range, field of view) or mount (the FLU frame: x forward)",
    "y": "another radar (range, field of view) or mount (the FLU frame: y left)",
    "z": "the host flying higher or lower than in training, another radar (range, field of "
    "view) or mount (the FLU frame: z up)",
    "range": "another radar (its maximum range)",
    "height": "the ground station's altitude (feet? another datum: radar-hazard doctor) "
    "or another site",
    "height_above_terrain": "another site, or a host pose that does not match the recording",
    "revisits": "another radar's frame rate or point density",
    "time_in_window": "another window length",
}


def input_ranges(features, labels, names, scale, class_names) -> dict:
    """The statistics of ``input_ranges.json`` from training samples: ``features`` (N, P, C)
    scaled (an array or core.dataset.shards.ShardedInputs), ``labels`` (N, P) class ids."""
    n = int(features.shape[0])
    p = int(features.shape[1]) if n else 1
    step = max(1, -(-n * p // MAX_ROWS))
    idx = np.arange(0, n, step)
    x = np.asarray(features[idx], np.float64).reshape(-1, len(names))
    x = x * np.asarray(scale, np.float64).reshape(1, -1)
    y = np.asarray(labels)[idx].reshape(-1)
    q = np.quantile(x, QUANTILES, axis=0) if x.size else np.full((len(QUANTILES), len(names)), 0)
    per_class = {}
    for cid, cname in enumerate(class_names):
        xc = x[y == cid]
        if not xc.size:
            per_class[cname] = None  # not in the training data
            continue
        lo, hi = np.quantile(xc, (0.01, 0.99), axis=0)
        per_class[cname] = {
            "returns": int(xc.shape[0]),
            **{
                f: {
                    "min": float(xc[:, j].min()),
                    "max": float(xc[:, j].max()),
                    "p01": float(lo[j]),
                    "p99": float(hi[j]),
                }
                for j, f in enumerate(names)
            },
        }
    return {
        "features": list(names),
        "quantiles": list(QUANTILES),
        "returns": int(x.shape[0]),
        "every_kth_sample": int(step),
        "per_feature": {f: [float(v) for v in q[:, j]] for j, f in enumerate(names)},
        "per_class": per_class,
    }


def read_input_ranges(model_dir: str | Path) -> dict | None:
    import json

    path = Path(model_dir) / INPUT_RANGES_FILE
    return json.loads(path.read_text()) if path.is_file() else None


def _fmt(v: float) -> str:
    return f"{v:.3g}"


def check_inputs(
    x: np.ndarray,
    names,
    ranges: dict | None,
    predicted: np.ndarray | None = None,
    class_names=(),
    power_kinds: tuple[str | None, str | None] = (None, None),
) -> list[dict]:
    """Warnings (dicts: ``feature``, ``class`` or None, ``outside``, ``message``) where the
    raw inputs ``x`` (n, C) of a recording fall outside the model's training ``ranges``.
    ``predicted``: the class id predicted for each row; ``power_kinds``: (the model's, the
    recording's)."""
    if ranges is None or not x.size:
        return []
    out = []
    model_kind, data_kind = power_kinds
    kinds = ""
    if model_kind and data_kind and model_kind != data_kind:
        kinds = f" (the model was trained on power_kind {model_kind}, this is {data_kind})"
    qs = list(ranges["quantiles"])
    i_lo, i_hi = qs.index(0.001), qs.index(0.999)
    for j, f in enumerate(names):
        q = ranges["per_feature"].get(f)
        if q is None:
            continue
        lo, hi = q[i_lo], q[i_hi]
        v = x[:, j]
        v = v[np.isfinite(v)]
        if not v.size:
            continue
        outside = float(((v < lo) | (v > hi)).mean())
        if outside > OUTSIDE_FRACTION:
            a, med, b = np.quantile(v, (0.01, 0.5, 0.99))
            cause = CAUSES.get(f, "another radar or site")
            out.append(
                {
                    "feature": f,
                    "class": None,
                    "outside": round(outside, 4),
                    "message": (
                        f"input {f!r}: {outside:.0%} of the recording's returns lie outside "
                        f"the model's training range [{_fmt(lo)}, {_fmt(hi)}] (0.1-99.9 %); "
                        f"the recording's 1-99 % is [{_fmt(a)}, {_fmt(b)}], median {_fmt(med)}"
                        f"{kinds if f == 'power' else ''}. Likely cause: {cause}. The labels "
                        "may be wrong"
                    ),
                }
            )
    if predicted is None:
        return out
    flagged = {w["feature"] for w in out}
    for cid, cname in enumerate(class_names):
        r = (ranges["per_class"] or {}).get(cname)
        sel = predicted == cid
        if r is None or cid == 0 or sel.sum() < CLASS_MIN_RETURNS:
            continue
        for j, f in enumerate(names):
            if f not in r or f not in ("power", "doppler", "ego_doppler") or f in flagged:
                continue
            v = x[sel, j]
            v = v[np.isfinite(v)]
            outside = float(((v < r[f]["p01"]) | (v > r[f]["p99"])).mean()) if v.size else 0.0
            if outside > CLASS_OUTSIDE_FRACTION:
                med = float(np.median(v))
                cause = CAUSES.get(f, "another radar or site")
                out.append(
                    {
                        "feature": f,
                        "class": cname,
                        "outside": round(outside, 4),
                        "message": (
                            f"{int(sel.sum())} returns predicted {cname}: {outside:.0%} have "
                            f"{f!r} outside the training {cname} returns' 1-99 % range "
                            f"[{_fmt(r[f]['p01'])}, {_fmt(r[f]['p99'])}] (median here "
                            f"{_fmt(med)}){kinds if f == 'power' else ''}. Likely cause: "
                            f"{cause}. Do not trust these {cname} labels"
                        ),
                    }
                )
    return out
