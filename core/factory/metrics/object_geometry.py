"""The object side of the metrics: one mesh, its point queries, its surface samples.

Built once per mesh (``object_geometry`` caches on the mesh's bytes), then shared by
every motion evaluated against it.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass

import numpy as np
import scipy.spatial

from core.body.mesh_query import mesh_query
from core.errors import MeshError

PENETRATION_POINTS = 2000  # the paper's object surface points for the penetration metric
_BOUND_POINTS = 20000      # denser samples that give cheap upper bounds on distances


@dataclass(frozen=True, eq=False)
class ObjectGeometry:
    """An object mesh in the world frame.

    vertices (V, 3), faces (T, 3) float64 / int64; query: point queries (signed distance
    positive outside); points (2000, 3) seeded surface samples (penetration metric) and
    their k-d tree; bound_points (20000, 3) denser samples and theirs; lo, hi (3,)
    bounding box.
    """

    vertices: np.ndarray
    faces: np.ndarray
    query: object
    points: np.ndarray
    bound_points: np.ndarray
    bound_tree: scipy.spatial.cKDTree
    points_tree: scipy.spatial.cKDTree
    lo: np.ndarray
    hi: np.ndarray

    def box_distance(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) -> (N,) distance to the bounding box (0 inside it): a lower bound on the
        distance to the surface for points outside the object."""
        gap = np.maximum(np.maximum(self.lo - points, points - self.hi), 0.0)
        return np.linalg.norm(gap, axis=-1)

    def sample_distance(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) -> (N,) distance to the nearest dense surface sample: an upper bound on
        the distance to the surface."""
        return self.bound_tree.query(points)[0]


def sample_points(vertices: np.ndarray, faces: np.ndarray, count: int, seed: int) -> np.ndarray:
    """(count, 3) float64 area-uniform surface samples, seeded (core.objects when present)."""
    try:
        from core.objects.point_cloud import sample_surface_points
    except ImportError:
        import trimesh

        mesh = trimesh.Trimesh(vertices, faces, process=False)
        points, _ = trimesh.sample.sample_surface(mesh, count, seed=seed)
        return np.asarray(points, dtype=np.float64)
    return np.asarray(sample_surface_points(vertices, faces, count, seed=seed), dtype=np.float64)


def build_object_geometry(vertices, faces, *, seed: int = 0) -> ObjectGeometry:
    """Validate and index one object mesh ((V, 3) vertices, (T, 3) faces, world frame)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise MeshError(f"an object mesh needs (V, 3) vertices and (T, 3) faces, got {v.shape} and {f.shape}")
    query = mesh_query(v, f)
    # Sample the cleaned mesh the query uses when it has one (welded, degenerate faces gone).
    qv = np.asarray(getattr(query, "vertices", v))
    qf = np.asarray(getattr(query, "faces", f))
    points = sample_points(qv, qf, PENETRATION_POINTS, seed)
    bound = sample_points(qv, qf, _BOUND_POINTS, seed + 1)
    bound = np.concatenate([bound, qv])
    return ObjectGeometry(v, f, query, points, bound, scipy.spatial.cKDTree(bound), scipy.spatial.cKDTree(points),
                          qv.min(axis=0), qv.max(axis=0))


@functools.lru_cache(maxsize=8)
def _cached(key: bytes, v: bytes, f: bytes, vshape, fshape, seed: int) -> ObjectGeometry:
    return build_object_geometry(np.frombuffer(v, np.float64).reshape(vshape), np.frombuffer(f, np.int64).reshape(fshape), seed=seed)


def object_geometry(vertices, faces, *, seed: int = 0) -> ObjectGeometry:
    """:func:`build_object_geometry`, cached on the mesh's content (evaluating many motions
    against one object indexes it once)."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    key = hashlib.sha256(v.tobytes() + f.tobytes()).digest()
    return _cached(key, v.tobytes(), f.tobytes(), v.shape, f.shape, seed)
