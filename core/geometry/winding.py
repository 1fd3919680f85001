"""Fast (generalised) winding numbers of points with respect to a triangle mesh.

w(p) = (1 / 4 pi) * sum of the signed solid angles of the faces seen from p
(Jacobson, Kavan & Sorkine-Hornung 2013). For a closed, outward-wound mesh w is the
integer number of times the surface wraps p: 1 inside, 0 outside, 2 inside two
overlapping parts (which ray-parity tests get wrong: parts that overlap are how most
chairs are modelled). For an open mesh w varies smoothly and is still about 1 well
inside and 0 well outside, so w >= 0.5 is a sensible inside test.

Far from a node of the tree (distance > ``beta`` times the node's radius) its faces are
replaced by a second-order expansion about the node's centre (Barill et al. 2018,
"Fast winding numbers for soups and clouds"); near nodes are opened, and the faces of
near leaves are summed exactly. Cost per point ~ log(F) nodes instead of F faces.
"""

from __future__ import annotations

import numpy as np

from core.geometry.triangle_tree import FaceTree, children
from core.geometry.triangle_distance import triangle_solid_angle

DEFAULT_BETA = 2.0
_FACE_CHUNK = 1 << 13  # point-face solid angles per kernel call: small enough to stay in cache


def _far_field(r: np.ndarray, d2: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Solid angle of nodes' faces from far away, to second order.

    r (3, P): node centre minus point; d2 (P,): |r|^2; g (10, P): the nodes' expansion
    rows from VECTOR_AREA on (vector area a, trace, symmetric moment). With
    f(x) = (x - p) / |x - p|^3 the solid angle is sum_i A_i n_i . f(x_i); expanding f
    about the centre gives a . r / d^3 + tr(M) / d^3 - 3 r^T M r / d^5, where
    a = sum A_i n_i and M = sum A_i n_i (x) (x_i - c) (only its symmetric part matters).
    """
    r0, r1, r2 = r
    inv3 = 1.0 / (d2 * np.sqrt(d2))
    first = g[0] * r0 + g[1] * r1 + g[2] * r2
    quad = (g[4] * r0 * r0 + g[5] * r1 * r1 + g[6] * r2 * r2
            + 2.0 * (g[7] * r0 * r1 + g[8] * r0 * r2 + g[9] * r1 * r2))
    return (first + g[3]) * inv3 - 3.0 * quad * inv3 / d2


def _leaf_exact(tree: FaceTree, pt: np.ndarray, owners: np.ndarray, leaves: np.ndarray, out: np.ndarray) -> None:
    """Add the exact solid angles of the faces of (owner point, leaf) pairs into out.

    pt (3, n) points of this batch, component-first."""
    step = max(1, _FACE_CHUNK // tree.leaf_size)
    for s in range(0, owners.size, step):
        o, lv = owners[s:s + step], leaves[s:s + step]
        block = tree.corners[:, lv]  # (9, P, L) float32, leaf-relative
        # float32 is enough here: coordinates are relative to the leaf, and a solid angle
        # needs no more than ~1e-6 relative accuracy; it halves the memory traffic.
        x = (pt[:, o] - tree.origin[:, lv]).astype(np.float32)[:, :, None]
        omega = triangle_solid_angle(x, block[0:3], block[3:6], block[6:9])  # (P, L)
        out += np.bincount(o, weights=omega.sum(axis=1, dtype=np.float64), minlength=out.size)


def winding_numbers(tree: FaceTree, points: np.ndarray, *, beta: float = DEFAULT_BETA,
                    chunk: int = 256) -> np.ndarray:
    """(N, 3) float64 points -> (N,) winding numbers of the tree's faces.

    Points are processed ``chunk`` at a time: the frontier of (point, node) pairs stays
    small enough for numpy's temporaries to live in cache, and memory stays bounded.
    """
    out = np.empty(points.shape[0])
    beta2 = beta * beta
    for s in range(0, points.shape[0], chunk):
        pt = np.ascontiguousarray(points[s:s + chunk].T)  # (3, n) float64
        pt32 = pt.astype(np.float32)  # for the far field, which is float32 (see bvh.py)
        n = pt.shape[1]
        total = np.zeros(n)
        owners = np.arange(n)
        nodes = np.zeros(n, dtype=np.int64)
        for k in range(tree.n_levels - 1, -1, -1):
            ex = tree.expansions[k]
            g = ex[:4, nodes]  # centre, radius
            r = g[:3] - pt32[:, owners]
            d2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
            far = d2 > beta2 * g[3] * g[3]
            if far.any():
                omega = _far_field(r[:, far], d2[far], ex[4:, nodes[far]])
                total += np.bincount(owners[far], weights=omega, minlength=n)
            owners, nodes = owners[~far], nodes[~far]
            if k == 0:
                _leaf_exact(tree, pt, owners, nodes, total)
            elif owners.size:
                owners, nodes = children(k, tree, nodes, owners)
        out[s:s + chunk] = total / (4.0 * np.pi)
    return out
