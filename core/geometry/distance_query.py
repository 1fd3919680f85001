"""Exact unsigned distance from points to a triangle mesh, by branch and bound on the tree.

1. Upper bound per point: the exact distance to the faces of a few candidate leaves,
   those whose first corner is nearest the point (a k-d tree over one surface point
   per leaf, 8x smaller than one over all vertices and as tight a bound once the
   leaves' faces are measured; greedy descent of the tree gave bounds ~10x looser).
2. Walking down the tree, a (point, node) pair is dropped when the node's box is
   farther than the bound; the faces of the leaves that survive are measured exactly.
"""

from __future__ import annotations

import numpy as np

from core.geometry.triangle_tree import FaceTree, children
from core.geometry.triangle_distance import point_triangle_distance_sq

_FACE_CHUNK = 1 << 13  # point-face distances per kernel call: small enough to stay in cache


def box_distance_sq(pt: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Squared distance from points to axis-aligned boxes, pair by pair.

    pt (3, P) points, box (6, P) lo_x, lo_y, lo_z, hi_x, hi_y, hi_z -> (P,)."""
    total = np.zeros(pt.shape[1])
    for i in range(3):
        gap = np.maximum(np.maximum(box[i] - pt[i], pt[i] - box[i + 3]), 0.0)
        total += gap * gap
    return total


def _leaf_exact(tree: FaceTree, pt: np.ndarray, owners: np.ndarray, leaves: np.ndarray, best: np.ndarray) -> None:
    """Lower best[owner] (squared) to the exact distance to each surviving leaf's faces."""
    step = max(1, _FACE_CHUNK // tree.leaf_size)
    for s in range(0, owners.size, step):
        o = owners[s:s + step]
        a, b, c, origin = tree.leaf_corners(leaves[s:s + step])
        d2 = point_triangle_distance_sq(pt[:, o][:, :, None] - origin, a, b, c).min(axis=1)  # (P,)
        np.minimum.at(best, o, d2)


def leaf_representatives(tree: FaceTree) -> np.ndarray:
    """(n_leaves, 3) one point on the surface per leaf (its first face's first corner)."""
    return tree.corners[0:3, :, 0].T.astype(np.float64) + tree.origin.T


def unsigned_distances(tree: FaceTree, points: np.ndarray, candidate_leaves: np.ndarray, *,
                       chunk: int = 256) -> np.ndarray:
    """(N, 3) float64 points, (N, k) leaves near each point -> (N,) exact distances."""
    out = np.empty(points.shape[0])
    k_cand = candidate_leaves.shape[1]
    for s in range(0, points.shape[0], chunk):
        pt = np.ascontiguousarray(points[s:s + chunk].T)  # (3, n)
        n = pt.shape[1]
        best = np.full(n, np.inf)
        _leaf_exact(tree, pt, np.repeat(np.arange(n), k_cand), candidate_leaves[s:s + chunk].ravel(), best)
        # A relative slack keeps the leaf that realises the bound.
        bound = best * (1.0 + 1e-9) + 1e-300
        owners = np.arange(n)
        nodes = np.zeros(n, dtype=np.int64)
        for k in range(tree.n_levels - 1, -1, -1):
            near = box_distance_sq(pt[:, owners], tree.boxes[k][:, nodes]) <= bound[owners]
            owners, nodes = owners[near], nodes[near]
            if k == 0:
                _leaf_exact(tree, pt, owners, nodes, best)
            elif owners.size:
                owners, nodes = children(k, tree, nodes, owners)
        out[s:s + chunk] = np.sqrt(best)
    return out
