"""The paper's GPS labelling gate, inequality (1), shared by label_gps and sync's offset search."""

from __future__ import annotations

import numpy as np


def gate_radius_m(
    range_m,
    dims_lwh_m: tuple[float, float, float],
    range_accuracy_m: float,
    azimuth_accuracy_deg: float,
    elevation_accuracy_deg: float,
    epsilon_m: float,
) -> np.ndarray:
    """Largest distance between a return and the target's GPS position still labelled target.

    sqrt((l/2 + R_ac)^2 + (w/2 + R sin a_ac)^2 + (h/2 + R sin b_ac)^2) + epsilon,
    with R the return's range (m).
    """
    l, w, h = dims_lwh_m
    r = np.asarray(range_m, dtype=np.float64)
    sa = np.sin(np.radians(azimuth_accuracy_deg))
    sb = np.sin(np.radians(elevation_accuracy_deg))
    return (
        np.sqrt((l / 2 + range_accuracy_m) ** 2 + (w / 2 + r * sa) ** 2 + (h / 2 + r * sb) ** 2)
        + epsilon_m
    )
