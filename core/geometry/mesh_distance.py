"""Distance and inside tests of many points against one mesh: :class:`MeshQuery`.

Sign convention: ``signed_distance`` is POSITIVE OUTSIDE the object and NEGATIVE INSIDE
(penetration depth = -signed_distance where it is negative), in the mesh's units.

Which inside test (``MeshQuery.method``):

* ``"winding_number"``: every piece that bounds a volume is closed (watertight). The
  winding number is then an integer up to the far-field approximation error (~1e-3),
  so ``contains`` (w >= 0.5) is exact, including for overlapping closed parts, where a
  ray-parity test (trimesh's ``contains``) calls the overlap "outside".
* ``"generalized_winding_number"``: some solid piece is open (holes, a missing bottom:
  common in user meshes). The generalised winding number (Jacobson et al. 2013) still
  gives about 1 well inside and 0 well outside, so w >= 0.5 is a sensible inside test;
  it degrades only near the holes.
* ``"unsigned"``: nothing bounds a volume (one triangle, a plane, a set of open sheets).
  ``contains`` is all False and ``signed_distance`` equals ``unsigned_distance``.

Before either winding test the pieces (connected through shared edges) are wound
consistently and outwards (positive signed volume), so flipped normals do not matter.
A piece is a "sheet" and takes no part in the inside test when
|sum of its vector areas| >= ``SHEET_OPENNESS`` x its area (a flat piece scores 1, a
closed one 0, a box without its lid 0.2); sheets still count for distances.

Accuracy: ``unsigned_distance`` is exact up to the tree's float32 storage of
leaf-relative corners (~1e-7 of a leaf's size: 3e-8 m measured for 1 m faces).
``winding_number`` is within ~0.03 of the exact sum (far-field expansion, ``beta`` = 2);
``contains`` re-evaluates the ambiguous points more accurately (see its docstring).

Why not trimesh's proximity/ray queries: without embree they cost ~6 s per 1000 points
on 80k faces (measured here), and ray parity is wrong where closed parts overlap; this
module answers 10,000 points on 2 million faces in a few CPU seconds
(``python tools/bench_objects.py``). All structures are built on first use.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np
import scipy.spatial

from core.errors import InputError
from core.geometry.triangle_tree import DEFAULT_LEAF_SIZE, FaceTree, build_face_tree
from core.geometry.distance_query import leaf_representatives, unsigned_distances
from core.geometry.topology import orient_pieces
from core.geometry.validate import MeshReport, validate_mesh
from core.geometry.winding import DEFAULT_BETA, winding_numbers

SHEET_OPENNESS = 0.5
CANDIDATE_LEAVES = 4  # leaves measured first to bound each point's distance
FAST_BETA = 1.5  # first pass of contains()
REFINE_BETA = 3.0  # second pass, for winding numbers within AMBIGUOUS of 0.5
AMBIGUOUS = 0.25
MAX_PIECE_BOXES = 256  # more closed pieces than this: no box prefilter in ``contains``
METHODS = ("winding_number", "generalized_winding_number", "unsigned")


def _as_points(points) -> np.ndarray:
    """(N, 3) or (3,) array-like -> (N, 3) float64, finite."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1 and p.shape[0] == 3:
        p = p[None]
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"Query points must have shape (N, 3); got {np.shape(points)}.")
    if not np.isfinite(p).all():
        raise InputError(f"{int((~np.isfinite(p).all(axis=1)).sum())} query points are NaN or infinite.")
    return np.ascontiguousarray(p)


class MeshQuery:
    """Point queries against one triangle mesh; build once, query many times.

    ``vertices`` (V, 3), ``faces`` (F, 3): any mesh that :func:`validate_mesh` accepts
    (it is validated and cleaned here; :class:`~core.errors.MeshError` otherwise).
    ``beta``: far-field opening criterion of ``winding_number`` (larger = more exact,
    slower; 2 gives errors below ~0.03); ``chunk``: points per batch (small batches
    keep numpy's temporaries in cache and bound memory).
    """

    def __init__(self, vertices, faces, *, beta: float = DEFAULT_BETA, chunk: int = 256,
                 leaf_size: int = DEFAULT_LEAF_SIZE):
        clean = validate_mesh(vertices, faces)
        pieces = orient_pieces(clean.vertices, clean.faces, clean.topology)
        self.report: MeshReport = clean.report
        self.vertices: np.ndarray = clean.vertices  # (V, 3) float64, read-only
        self.faces: np.ndarray = pieces.faces  # (F, 3) int64, oriented outwards per piece
        self.faces.setflags(write=False)
        self._beta = float(beta)
        self._chunk = int(chunk)
        self._leaf_size = int(leaf_size)
        solid_piece = pieces.closed | (pieces.openness < SHEET_OPENNESS)
        self._solid_faces = solid_piece[pieces.label]
        self._piece_label = pieces.label
        self._solid_piece = solid_piece
        if not solid_piece.any():
            self._method = "unsigned"
        elif pieces.closed[solid_piece].all():
            self._method = "winding_number"
        else:
            self._method = "generalized_winding_number"
        self.n_pieces = int(pieces.closed.size)
        self.n_sheet_pieces = int((~solid_piece).sum())

    @property
    def method(self) -> str:
        """The inside test in use: one of :data:`METHODS` (see the module docstring)."""
        return self._method

    # Structures are built on first use: a caller that only needs distances never pays
    # for the winding tree, and vice versa.
    @cached_property
    def _distance_tree(self) -> FaceTree:
        return build_face_tree(self.vertices, self.faces, self._leaf_size)

    @cached_property
    def _leaf_kdtree(self) -> scipy.spatial.cKDTree:
        return scipy.spatial.cKDTree(leaf_representatives(self._distance_tree))

    @cached_property
    def _winding_tree(self) -> FaceTree | None:
        if self._method == "unsigned":
            return None
        if self._solid_faces.all():
            return self._distance_tree
        return build_face_tree(self.vertices, self.faces[self._solid_faces], self._leaf_size)

    @cached_property
    def trimesh(self):
        """The cleaned, oriented mesh as a ``trimesh.Trimesh`` (for export and display)."""
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    def unsigned_distance(self, points) -> np.ndarray:
        """(N, 3) points -> (N,) float64 exact distance to the nearest face."""
        p = _as_points(points)
        if p.shape[0] == 0:
            return np.zeros(0)
        k = min(CANDIDATE_LEAVES, self._leaf_kdtree.n)
        _, leaves = self._leaf_kdtree.query(p, k=k)
        return unsigned_distances(self._distance_tree, p, leaves.reshape(p.shape[0], k), chunk=self._chunk)

    def winding_number(self, points) -> np.ndarray:
        """(N, 3) points -> (N,) float64 winding number of the solid pieces (0 if ``unsigned``)."""
        p = _as_points(points)
        if self._winding_tree is None or p.shape[0] == 0:
            return np.zeros(p.shape[0])
        return winding_numbers(self._winding_tree, p, beta=self._beta, chunk=self._chunk)

    @cached_property
    def _piece_boxes(self) -> np.ndarray | None:
        """(P, 2, 3) the solid pieces' bounding boxes (lower, upper corner), where every one
        is closed and there are at most ``MAX_PIECE_BOXES``; else None. A closed piece's
        winding number is exactly 0 outside its box, so a point outside every box is
        outside the object (the space under a table's top, between its legs)."""
        if self._method != "winding_number":
            return None
        pieces = np.flatnonzero(self._solid_piece)
        if len(pieces) > MAX_PIECE_BOXES:
            return None
        boxes = []
        for piece in pieces:
            corners = self.vertices[self.faces[self._piece_label == piece].ravel()]
            boxes.append((corners.min(0), corners.max(0)))
        return np.array(boxes)

    def _in_some_box(self, p: np.ndarray) -> np.ndarray:
        """(N, 3) -> (N,) bool: inside (or on) some solid piece's box; all True without boxes."""
        boxes = self._piece_boxes
        if boxes is None:
            return np.ones(len(p), dtype=bool)
        inside = np.zeros(len(p), dtype=bool)
        for lo, hi in boxes:
            inside |= np.all((p >= lo) & (p <= hi), axis=1)
        return inside

    def contains(self, points) -> np.ndarray:
        """(N, 3) points -> (N,) bool, True inside (winding number >= 0.5).

        Two passes: a coarse winding number (opening criterion ``FAST_BETA``, error
        below ~0.06), then the points it leaves within ``AMBIGUOUS`` of 0.5 again with
        ``REFINE_BETA`` (error ~0.01). Closed meshes have integer winding numbers, so
        almost every point is settled by the cheap pass.
        """
        p = _as_points(points)
        if self._winding_tree is None or p.shape[0] == 0:
            return np.zeros(p.shape[0], dtype=bool)
        out = np.zeros(p.shape[0], dtype=bool)
        ask = np.flatnonzero(self._in_some_box(p))   # (the others are outside: ``_piece_boxes``)
        if len(ask) == 0:
            return out
        q = p[ask]
        w = winding_numbers(self._winding_tree, q, beta=FAST_BETA, chunk=self._chunk)
        unsure = np.abs(w - 0.5) < AMBIGUOUS
        if unsure.any():
            w[unsure] = winding_numbers(self._winding_tree, q[unsure], beta=max(REFINE_BETA, self._beta),
                                        chunk=self._chunk)
        out[ask] = w >= 0.5
        return out

    def inside_depth(self, points) -> np.ndarray:
        """(N, 3) points -> (N,) float64 how deep each lies inside (0 outside): exactly
        ``max(0, -signed_distance)``, the distance measured only for the points inside
        (the costly half, where most points are outside: a body beside a seat)."""
        p = _as_points(points)
        depth = np.zeros(p.shape[0])
        if self._method == "unsigned" or p.shape[0] == 0:
            return depth
        inside = self.contains(p)
        if inside.any():
            depth[inside] = self.unsigned_distance(p[inside])
        return depth

    def signed_distance(self, points) -> np.ndarray:
        """(N, 3) points -> (N,) float64, positive outside, negative inside."""
        p = _as_points(points)
        d = self.unsigned_distance(p)
        if self._method == "unsigned":
            return d
        return np.where(self.contains(p), -d, d)
