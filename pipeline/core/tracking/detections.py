"""Detections per window: the returns predicted as a hazard class, clustered in ENU.

DBSCAN (Ester et al. 1996) on (e, n, u, doppler_scale_s * doppler): a return with at least
`min_returns` returns (itself included) within `eps_m` is a core return; core returns within
`eps_m` of each other share a cluster; a non-core return within `eps_m` of a core return
joins that core return's cluster (the first in index order, as scikit-learn does), any other
is noise. All windows are clustered in one k-d tree: the window index is one more
coordinate, spaced far beyond `eps_m`, so no cluster spans two windows. Columnar: no Python
loop over returns or windows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from pipeline.core.base.schema import CLASS_IDS, NUM_CLASSES


def dbscan(
    features: np.ndarray, eps: float, min_samples: int, group: np.ndarray | None = None
) -> np.ndarray:
    """Cluster labels (n,) int64 (-1 = noise) of DBSCAN on `features` (n, d); returns of
    different `group` values never share a cluster. Labels are numbered in order of each
    cluster's first return."""
    x = np.asarray(features, dtype=np.float64)
    n = x.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if group is not None:
        g = np.asarray(group, dtype=np.float64)
        g = (g - g.min()) * (4.0 * eps + 1.0)  # groups lie > eps apart on this axis
        x = np.column_stack([x, g])
    pairs = cKDTree(x).query_pairs(eps, output_type="ndarray")
    i, j = pairs[:, 0], pairs[:, 1]
    count = 1 + np.bincount(i, minlength=n) + np.bincount(j, minlength=n)
    core = count >= min_samples
    both = core[i] & core[j]
    graph = coo_matrix((np.ones(int(both.sum()), np.int8), (i[both], j[both])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    labels = np.where(core, comp, -1).astype(np.int64)
    # border returns: the cluster of their first core neighbour in index order
    a = np.concatenate([i, j])
    b = np.concatenate([j, i])
    border = ~core[a] & core[b]
    if border.any():
        a, b = a[border], b[border]
        order = np.lexsort((b, a))
        a, b = a[order], b[order]
        first = np.r_[True, a[1:] != a[:-1]]
        labels[a[first]] = comp[b[first]]
    # renumber 0.. in order of first appearance
    keep = labels >= 0
    if keep.any():
        uniq, first_idx, inv = np.unique(labels[keep], return_index=True, return_inverse=True)
        rank = np.empty(uniq.size, dtype=np.int64)
        rank[np.argsort(first_idx, kind="stable")] = np.arange(uniq.size)
        labels[keep] = rank[inv]
    return labels


@dataclass(frozen=True)
class Detections:
    """One row per detection (cluster), sorted by window."""

    window: np.ndarray  # (k,) int64
    t_s: np.ndarray  # (k,) float64: mean time of the cluster's returns
    position: np.ndarray  # (k, 3) float64 ENU centroid, m
    extent: np.ndarray  # (k, 3) float64 max - min per ENU axis, m
    doppler: np.ndarray  # (k,) float64 mean radial velocity, m/s (positive: receding)
    proba: np.ndarray  # (k, C) float64 class probabilities (mean of the returns')
    n_returns: np.ndarray  # (k,) int64

    def __len__(self) -> int:
        return int(self.window.size)

    def take(self, idx: np.ndarray) -> Detections:
        return Detections(**{f: getattr(self, f)[idx] for f in self.__dataclass_fields__})

    @property
    def label(self) -> np.ndarray:
        return self.proba.argmax(axis=1)


def empty_detections() -> Detections:
    return Detections(
        np.zeros(0, np.int64),
        np.zeros(0),
        np.zeros((0, 3)),
        np.zeros((0, 3)),
        np.zeros(0),
        np.zeros((0, NUM_CLASSES)),
        np.zeros(0, np.int64),
    )


def proba_from_confidence(label: np.ndarray, confidence: np.ndarray) -> np.ndarray:
    """(n, C) probabilities from a predicted class and its confidence when only those are
    known: the confidence on the class, the rest spread evenly over the others."""
    label = np.asarray(label, dtype=np.int64)
    conf = np.clip(np.asarray(confidence, dtype=np.float64), 0.0, 1.0)
    p = np.repeat(((1.0 - conf) / (NUM_CLASSES - 1))[:, None], NUM_CLASSES, axis=1)
    p[np.arange(label.size), label] = conf
    return p


def hazard_class(
    proba: np.ndarray, hazard_classes: list[str] | tuple[str, ...]
) -> tuple[np.ndarray, np.ndarray]:
    """The most probable hazard class of each row of (n, C) probabilities and its share of
    the hazard classes' probability: a detection or track is one of them by construction."""
    ids = np.array([CLASS_IDS[c] for c in hazard_classes], dtype=np.int64)
    ph = np.asarray(proba, dtype=np.float64)[:, ids]
    k = ph.argmax(axis=1)
    share = ph[np.arange(ph.shape[0]), k] / np.maximum(ph.sum(axis=1), 1e-12)
    return ids[k], share


def hazard_mask(proba: np.ndarray, hazard_classes: list[str] | tuple[str, ...]) -> np.ndarray:
    ids = np.array([CLASS_IDS[c] for c in hazard_classes], dtype=np.int64)
    return np.isin(np.asarray(proba).argmax(axis=1), ids)


def detect(
    window: np.ndarray,
    t_s: np.ndarray,
    enu: np.ndarray,
    doppler: np.ndarray,
    proba: np.ndarray,
    *,
    hazard_classes: list[str] | tuple[str, ...],
    eps_m: float,
    doppler_scale_s: float,
    min_returns: int,
    min_returns_by_class: dict[str, int] | None = None,
) -> Detections:
    """Detections of every window from per-return arrays (n,): window index, time (s), ENU
    position (n, 3), Doppler (m/s), class probabilities (n, C). Only returns whose most
    probable class is a hazard class take part. `min_returns_by_class` (class -> returns)
    overrides `min_returns` for the detections of that class: DBSCAN runs with the smallest,
    and a detection with fewer returns than its class asks is dropped."""
    by_class = min_returns_by_class or {}
    need_min = min([min_returns, *by_class.values()])
    keep = hazard_mask(proba, hazard_classes) & np.isfinite(enu).all(axis=1)
    if not keep.any():
        return empty_detections()
    w = np.asarray(window, dtype=np.int64)[keep]
    t = np.asarray(t_s, dtype=np.float64)[keep]
    p = np.asarray(enu, dtype=np.float64)[keep]
    d = np.asarray(doppler, dtype=np.float64)[keep]
    pr = np.asarray(proba, dtype=np.float64)[keep]
    feats = np.column_stack([p, doppler_scale_s * d])
    lab = dbscan(feats, eps_m, need_min, group=w)
    ok = lab >= 0
    if not ok.any():
        return empty_detections()
    w, t, p, d, pr, lab = w[ok], t[ok], p[ok], d[ok], pr[ok], lab[ok]
    order = np.lexsort((lab, w))  # by window, then cluster
    w, t, p, d, pr, lab = w[order], t[order], p[order], d[order], pr[order], lab[order]
    start = np.flatnonzero(np.r_[True, lab[1:] != lab[:-1]])
    n = np.diff(np.r_[start, lab.size])
    mean = lambda a: np.add.reduceat(a, start, axis=0) / (n if a.ndim == 1 else n[:, None])  # noqa: E731
    proba_c = mean(pr)
    proba_c /= proba_c.sum(axis=1, keepdims=True)
    extent = np.maximum.reduceat(p, start, axis=0) - np.minimum.reduceat(p, start, axis=0)
    det = Detections(w[start], mean(t), mean(p), extent, mean(d), proba_c, n.astype(np.int64))
    if need_min == min_returns and not by_class:
        return det
    cls = hazard_class(proba_c, hazard_classes)[0]
    need = np.full(len(det), min_returns, dtype=np.int64)
    for c, k in by_class.items():
        need[cls == CLASS_IDS[c]] = k
    return det.take(np.flatnonzero(n >= need))
