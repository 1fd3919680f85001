"""A bounding volume hierarchy over triangles, built and stored as flat numpy arrays.

Faces are sorted along a Morton (Z-order) curve of their centroids and cut into leaves
of ``leaf_size`` consecutive faces; each level above pairs neighbouring nodes of the
level below (node j of level k has children 2j and 2j+1 of level k-1). The tree is
implicit, so building is a sort plus a few reductions (~3 CPU seconds at 2 million
faces) and every query walks it one level at a time with vectorised numpy.

Per node the tree keeps what both queries need: the axis-aligned box (for distance
bounds) and, for fast winding numbers (Barill et al. 2018), the area-weighted centre,
the summed vector area (dipole moment), the first moment of the vector area about the
centre (the second-order term) and a radius that encloses the node around its centre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

DEFAULT_LEAF_SIZE = 8
_CHUNK = 1 << 17  # faces per chunk while building: bounds the (chunk, 3, 3) temporaries


@dataclass(frozen=True, eq=False)
class TreeLevel:
    """Build-time nodes of one level; n nodes. lo, hi, centre, vector_area: (n, 3);
    moment (n, 3, 3); area, radius: (n,)."""

    lo: np.ndarray
    hi: np.ndarray
    centre: np.ndarray
    area: np.ndarray
    vector_area: np.ndarray
    moment: np.ndarray
    radius: np.ndarray

    @property
    def size(self) -> int:
        return self.lo.shape[0]


# Rows of FaceTree.expansions[k]:
CENTRE, RADIUS, VECTOR_AREA, TRACE, SYM_MOMENT = slice(0, 3), 3, slice(4, 7), 7, slice(8, 14)


@dataclass(frozen=True, eq=False)
class FaceTree:
    """The hierarchy, stored component-first so that every per-pair quantity is one
    gather of a few contiguous rows (the (n, 3) layout made queries ~5x slower).

    boxes[k] (6, n_k): lo_x, lo_y, lo_z, hi_x, hi_y, hi_z of level k's nodes;
    expansions[k] (14, n_k) float32: centre (3), radius, vector area (3), trace of the moment,
    symmetric part of the moment (xx, yy, zz, xy, xz, yz); see ``winding.py``.
    Level 0 are the leaves, the last level the single root.

    corners (9, n_leaves, leaf_size) float32: the faces of each leaf (rows a_x, a_y,
    a_z, b_x, ..., c_z) relative to the leaf's origin (3, n_leaves) float64, so float32
    costs ~1e-7 of a leaf's size, not of the object's, and a leaf is one contiguous
    read. Short leaves are padded with point-faces on one of their real vertices (zero
    area, zero solid angle, never closer than the real faces).
    """

    corners: np.ndarray
    origin: np.ndarray
    leaf_size: int
    boxes: tuple[np.ndarray, ...]
    expansions: tuple[np.ndarray, ...]

    @property
    def n_levels(self) -> int:
        return len(self.boxes)

    def level_size(self, k: int) -> int:
        return self.boxes[k].shape[1]

    def leaf_corners(self, leaves: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(P,) leaf ids -> corners a, b, c, each (3, P, leaf_size) float64 relative to the
        leaf origins, and the origins (3, P, 1) float64."""
        # float64 from here on: mixed float32 arithmetic would round the kernels' guards.
        block = self.corners[:, leaves].astype(np.float64)
        return block[0:3], block[3:6], block[6:9], self.origin[:, leaves][:, :, None]


def _spread_bits(x: np.ndarray) -> np.ndarray:
    """Insert two zero bits between each of the low 21 bits of a uint64 array."""
    x = x & np.uint64(0x1FFFFF)
    for shift, mask in ((32, 0x1F00000000FFFF), (16, 0x1F0000FF0000FF), (8, 0x100F00F00F00F00F),
                        (4, 0x10C30C30C30C30C3), (2, 0x1249249249249249)):
        x = (x | (x << np.uint64(shift))) & np.uint64(mask)
    return x


def morton_codes(points: np.ndarray) -> np.ndarray:
    """(N, 3) points -> (N,) uint64 Morton codes on a 2^21 grid over their bounding box."""
    lo = points.min(axis=0)
    span = np.maximum(points.max(axis=0) - lo, 1e-300)
    q = np.clip((points - lo) / span * (2**21 - 1), 0, 2**21 - 1).astype(np.uint64)
    return _spread_bits(q[:, 0]) << np.uint64(2) | _spread_bits(q[:, 1]) << np.uint64(1) | _spread_bits(q[:, 2])


def _radius(lo: np.ndarray, hi: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Distance from centre to the farthest corner of the box: encloses every face."""
    return np.linalg.norm(np.maximum(np.abs(lo - centre), np.abs(hi - centre)), axis=1)


def _leaf_level(vertices: np.ndarray, faces: np.ndarray, leaf_size: int) -> TreeLevel:
    n_leaves = faces.shape[0] // leaf_size
    lo = np.empty((n_leaves, 3))
    hi = np.empty((n_leaves, 3))
    centre = np.empty((n_leaves, 3))
    area = np.empty(n_leaves)
    vector_area = np.empty((n_leaves, 3))
    moment = np.empty((n_leaves, 3, 3))
    radius = np.empty(n_leaves)
    per = max(1, _CHUNK // leaf_size)
    for s in range(0, n_leaves, per):
        e = min(n_leaves, s + per)
        f = faces[s * leaf_size:e * leaf_size]
        a, b, c = (vertices[f[:, i]] for i in range(3))
        shape = (e - s, leaf_size, 3)
        lo[s:e] = np.minimum(np.minimum(a, b), c).reshape(shape).min(axis=1)
        hi[s:e] = np.maximum(np.maximum(a, b), c).reshape(shape).max(axis=1)
        va = 0.5 * np.cross(b - a, c - a)
        ar = np.linalg.norm(va, axis=1)
        cen = (a + b + c) / 3.0
        leaf_area = ar.reshape(shape[:2]).sum(axis=1)
        cc = (ar[:, None] * cen).reshape(shape).sum(axis=1) / leaf_area[:, None]
        area[s:e] = leaf_area
        centre[s:e] = cc
        vector_area[s:e] = va.reshape(shape).sum(axis=1)
        rel = cen - np.repeat(cc, leaf_size, axis=0)
        moment[s:e] = np.einsum("ij,ik->ijk", va, rel).reshape(shape[:2] + (3, 3)).sum(axis=1)
        # Exact enclosing radius about the centre: the farthest corner of any face.
        far2 = np.zeros(e - s)
        for corner in (a, b, c):
            diff = corner.reshape(shape) - cc[:, None, :]
            far2 = np.maximum(far2, np.einsum("ijk,ijk->ij", diff, diff).max(axis=1))
        radius[s:e] = np.sqrt(far2)
    return TreeLevel(lo, hi, centre, area, vector_area, moment, radius)


def _parent_level(child: TreeLevel) -> TreeLevel:
    starts = np.arange(0, child.size, 2)
    lo = np.minimum.reduceat(child.lo, starts, axis=0)
    hi = np.maximum.reduceat(child.hi, starts, axis=0)
    area = np.add.reduceat(child.area, starts)
    centre = np.add.reduceat(child.area[:, None] * child.centre, starts, axis=0) / area[:, None]
    vector_area = np.add.reduceat(child.vector_area, starts, axis=0)
    # Shift each child's moment to the parent's centre: M_p = sum M_c + a_c (x) (c_c - c_p).
    parent_of = np.arange(child.size) // 2
    shift = np.einsum("ij,ik->ijk", child.vector_area, child.centre - centre[parent_of])
    moment = np.add.reduceat(child.moment + shift, starts, axis=0)
    # The tighter of two enclosing radii: the box's farthest corner, or the children's
    # spheres seen from the parent's centre (small radii open fewer nodes).
    via_children = np.maximum.reduceat(
        np.linalg.norm(child.centre - centre[parent_of], axis=1) + child.radius, starts)
    radius = np.minimum(_radius(lo, hi, centre), via_children)
    return TreeLevel(lo, hi, centre, area, vector_area, moment, radius)


def _leaf_corners(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, leaf_size: int) -> np.ndarray:
    n_leaves = origin.shape[0]
    corners = np.empty((9, n_leaves, leaf_size), dtype=np.float32)
    per = max(1, _CHUNK // leaf_size)
    for s in range(0, n_leaves, per):
        e = min(n_leaves, s + per)
        f = faces[s * leaf_size:e * leaf_size]
        o = np.repeat(origin[s:e], leaf_size, axis=0)
        for i in range(3):
            rel = (vertices[f[:, i]] - o).reshape(e - s, leaf_size, 3)
            corners[3 * i:3 * i + 3, s:e] = rel.transpose(2, 0, 1)
    return corners


def _pack(level: TreeLevel) -> tuple[np.ndarray, np.ndarray]:
    box = np.concatenate([level.lo.T, level.hi.T])
    m = level.moment
    sym = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], (m[:, 0, 1] + m[:, 1, 0]) / 2,
                    (m[:, 0, 2] + m[:, 2, 0]) / 2, (m[:, 1, 2] + m[:, 2, 1]) / 2])
    expansion = np.concatenate([level.centre.T, level.radius[None], level.vector_area.T,
                                np.trace(m, axis1=1, axis2=2)[None], sym])
    # float32 expansions: far-field terms need ~1e-5 relative accuracy, not 1e-16, and
    # half the bytes make the winding-number walk faster.
    return np.ascontiguousarray(box), np.ascontiguousarray(expansion, dtype=np.float32)


def build_face_tree(vertices: np.ndarray, faces: np.ndarray, leaf_size: int = DEFAULT_LEAF_SIZE) -> FaceTree:
    """(V, 3) float64 vertices, (F, 3) faces (non-degenerate) -> :class:`FaceTree`."""
    vertices = np.ascontiguousarray(vertices, dtype=np.float64)
    index_dtype = np.int32 if vertices.shape[0] < 2**31 else np.int64
    faces = np.asarray(faces)
    centroids = np.empty((faces.shape[0], 3))
    for s in range(0, faces.shape[0], _CHUNK):
        f = faces[s:s + _CHUNK]
        centroids[s:s + _CHUNK] = (vertices[f[:, 0]] + vertices[f[:, 1]] + vertices[f[:, 2]]) / 3.0
    order = np.argsort(morton_codes(centroids), kind="stable")
    del centroids
    n_leaves = -(-faces.shape[0] // leaf_size)
    padded = np.empty((n_leaves * leaf_size, 3), dtype=index_dtype)
    padded[: faces.shape[0]] = faces[order]
    padded[faces.shape[0]:] = padded[faces.shape[0] - 1, 0]
    del order
    level = _leaf_level(vertices, padded, leaf_size)
    origin = 0.5 * (level.lo + level.hi)
    corners = _leaf_corners(vertices, padded, origin, leaf_size)
    del padded
    boxes, expansions = [], []
    while True:
        box, expansion = _pack(level)
        boxes.append(box)
        expansions.append(expansion)
        if level.size == 1:
            break
        level = _parent_level(level)
    return FaceTree(corners=corners, origin=np.ascontiguousarray(origin.T), leaf_size=leaf_size,
                    boxes=tuple(boxes), expansions=tuple(expansions))


def children(level_index: int, tree: FaceTree, nodes: np.ndarray, owners: np.ndarray):
    """Expand (owner, node) pairs at ``level_index`` into pairs at the level below."""
    below = tree.level_size(level_index - 1)
    left = 2 * nodes
    right = left + 1
    has_right = right < below
    return (np.concatenate([owners, owners[has_right]]),
            np.concatenate([left, right[has_right]]))
