"""The per-recording obstacle map: infrastructure returns accumulated into a voxel
occupancy grid in ENU (static obstacles are mapped, not tracked)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ObstacleMap:
    voxel_m: float
    index: np.ndarray  # (k, 3) int64 voxel indices, sorted
    count: np.ndarray  # (k,) int64 returns in the voxel

    @property
    def centres(self) -> np.ndarray:
        return (self.index + 0.5) * self.voxel_m

    def __len__(self) -> int:
        return int(self.count.size)

    def occupied(self, enu: np.ndarray) -> np.ndarray:
        """(n,) bool: the positions (n, 3) fall in an occupied voxel."""
        q = np.floor(np.asarray(enu, dtype=np.float64) / self.voxel_m).astype(np.int64)
        if not len(self):
            return np.zeros(q.shape[0], dtype=bool)
        view = _rows(self.index)
        qv = _rows(q)
        pos = np.searchsorted(view, qv)
        pos = np.minimum(pos, view.size - 1)
        return view[pos] == qv


def _rows(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.int64)
    return a.view([("e", np.int64), ("n", np.int64), ("u", np.int64)]).ravel()


def obstacle_map(enu: np.ndarray, voxel_m: float, min_returns: int) -> ObstacleMap:
    """Voxels of side `voxel_m` holding at least `min_returns` of the positions (n, 3)."""
    p = np.asarray(enu, dtype=np.float64)
    p = p[np.isfinite(p).all(axis=1)]
    q = np.floor(p / voxel_m).astype(np.int64)
    if q.shape[0] == 0:
        return ObstacleMap(voxel_m, np.zeros((0, 3), np.int64), np.zeros(0, np.int64))
    idx, count = np.unique(q, axis=0, return_counts=True)
    keep = count >= min_returns
    return ObstacleMap(voxel_m, idx[keep], count[keep].astype(np.int64))
