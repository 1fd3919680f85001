"""Signed distance of points to one posed body surface (negative inside the body).

The body template is one closed, consistently wound triangle mesh (checked when it is
built: ``tools/build_body_template.py``), so the query's inside test is the exact
winding number of ``core.geometry`` (``method == "winding_number"``). Skinning can fold
a posed mesh onto itself at sharply bent joints; a winding number then counts the fold
twice or not at all, but it stays right everywhere else, which a ray-parity test does
not. When ``core.geometry`` is absent the trimesh fallback of ``core.body.mesh_query``
is used (``method`` says which).
"""

from __future__ import annotations

import numpy as np

from core.body.mesh_query import mesh_query


class BodySurface:
    """Point queries against one posed body: vertices (V, 3), faces (T, 3)."""

    def __init__(self, vertices, faces):
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self._query = mesh_query(self.vertices, self.faces)

    @property
    def method(self) -> str:
        return self._query.method

    def signed_distance(self, points) -> np.ndarray:
        """(N, 3) points -> (N,) metres, negative inside the body."""
        return np.asarray(self._query.signed_distance(np.asarray(points, dtype=np.float64).reshape(-1, 3)))

    def unsigned_distance(self, points) -> np.ndarray:
        """(N, 3) points -> (N,) distance to the body surface."""
        return np.asarray(self._query.unsigned_distance(np.asarray(points, dtype=np.float64).reshape(-1, 3)))

    def contains(self, points) -> np.ndarray:
        """(N, 3) points -> (N,) bool, True inside the body."""
        return np.asarray(self._query.contains(np.asarray(points, dtype=np.float64).reshape(-1, 3)))

    def penetration_depth(self, points) -> float:
        """Deepest point inside the body: max of -signed distance, 0 if none is inside."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if len(points) == 0:
            return 0.0
        inside = self.contains(points)
        if not inside.any():
            return 0.0
        return float(np.asarray(self._query.unsigned_distance(points[inside])).max())


def body_signed_distance(vertices, faces, points) -> np.ndarray:
    """Functional form: (V, 3) posed vertices, (T, 3) faces, (N, 3) points -> (N,)."""
    return BodySurface(vertices, faces).signed_distance(points)
