"""The world's spatial index of vehicle positions (issue 22): close pairs and the smallest
separation without the N x N distance matrix.

:func:`close_pairs` and :func:`min_separation` give what ``world.model.pair_separations`` gives for
the collision bookkeeping -- the pairs closer than a distance, in row-major ``(a < b)`` order, and
the smallest pairwise distance -- from a k-d tree (scipy's cKDTree): O(N log N) instead of N^2.
The distances are recomputed with the dense matrix's own arithmetic (``sqrt(dx*dx + dy*dy)`` as
numpy's norm along the last axis does it), so the values agree with it; the world uses the tree
from :data:`INDEX_FROM` vehicles on (below that the matrix is cheaper, and small fleets keep the
exact code path they always had).
"""
from __future__ import annotations

import numpy as np

INDEX_FROM = 32


def _dist(xy: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(xy[a] - xy[b], axis=-1)


def close_pairs(xy: np.ndarray, distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays ``(a, b)``, ``a < b``, of the pairs strictly closer than ``distance``, sorted
    as ``np.nonzero(np.triu(d < distance, 1))`` sorts them."""
    from scipy.spatial import cKDTree
    xy = np.asarray(xy, float)
    pairs = cKDTree(xy).query_pairs(r=float(distance), output_type="ndarray")
    if not len(pairs):
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    pairs = np.sort(pairs, axis=1)
    keep = _dist(xy, pairs[:, 0], pairs[:, 1]) < distance
    pairs = pairs[keep]
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order, 0], pairs[order, 1]


def min_separation(xy: np.ndarray) -> float:
    """The smallest distance between two of the points (inf for fewer than two)."""
    from scipy.spatial import cKDTree
    xy = np.asarray(xy, float)
    if len(xy) < 2:
        return float("inf")
    _, nn = cKDTree(xy).query(xy, k=2)
    a = np.arange(len(xy))
    return float(_dist(xy, a, nn[:, 1]).min())
