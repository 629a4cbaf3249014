"""A synthetic scene of returns with model probabilities, for the tracking core."""

from __future__ import annotations

import numpy as np
import polars as pl

from pipeline.core.base.schema import CLASS_IDS
from pipeline.core.tracking.detections import proba_from_confidence
from pipeline.core.tracking.recording import PROB_COLUMNS


def synthetic_points(seed: int = 0, n_windows: int = 50) -> pl.DataFrame:
    """A recording's returns: the host flying north at 5 m/s, a mini approaching head-on, an
    airplane crossing, ground clutter and a building; probabilities as a model gives them."""
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(n_windows):
        t = 0.2 * k
        host = np.array([0.0, 5.0 * t, 30.0])
        objs = [
            ("mini", "mini", np.array([2.0, 120 - 10 * t, 30]), np.array([0.0, -10, 0]), 6),
            ("airplane", "airplane", np.array([-100 + 30 * t, 60, 60]), np.array([30, 0, 0]), 8),
        ]
        for obj, cls, p, v, n in objs:
            pts = p + rng.normal(0, 0.6, (n, 3))
            r = pts - host
            dop = ((v - [0, 5, 0]) * r).sum(1) / np.linalg.norm(r, axis=1)
            rows.append((t, pts, dop, cls, obj))
        g = np.column_stack([rng.uniform(-50, 50, 10), rng.uniform(0, 150, 10), np.zeros(10)])
        rows.append((t, g, -5 * (g - host)[:, 1] / np.linalg.norm(g - host, axis=1), "ground",
                     "ground"))  # fmt: skip
        b = np.array([40.0, 80, 10]) + rng.uniform(-2, 2, (4, 3))
        rb = b - host
        rows.append(
            (t, b, -5 * rb[:, 1] / np.linalg.norm(rb, axis=1), "infrastructure", "hangar-1")
        )
    frames = []
    for t, pts, dop, cls, obj in rows:
        n = pts.shape[0]
        lab = np.full(n, CLASS_IDS[cls])
        wrong = rng.random(n) < 0.05  # a few returns misclassified as ground
        lab[wrong] = CLASS_IDS["ground"]
        proba = proba_from_confidence(lab, rng.uniform(0.7, 1.0, n))
        host_y = 5.0 * t
        frames.append(
            pl.DataFrame(
                {
                    "stamp_ns": np.full(n, int(1e18 + t * 1e9) + 1, np.int64)
                    + np.arange(n, dtype=np.int64),
                    "e": pts[:, 0],
                    "n": pts[:, 1],
                    "u": pts[:, 2],
                    "doppler": dop,
                    "host_e": np.zeros(n),
                    "host_n": np.full(n, host_y),
                    "host_u": np.full(n, 30.0),
                    "label": np.full(n, CLASS_IDS[cls], np.int8),
                    "object": [obj] * n,
                    **{c: proba[:, i] for i, c in enumerate(PROB_COLUMNS)},
                }
            )  # fmt: skip
        )
    return pl.concat(frames)
