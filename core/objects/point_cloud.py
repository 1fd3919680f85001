"""Area-weighted, seeded surface samples: the one point sampler, for the object point
cloud the models condition on (training data and sampling alike) and for the metrics.

The models see ``MODEL_POINT_COUNT`` points of an object: the generation path samples
that many from the mesh; a dataset stores ``DEFAULT_POINT_COUNT`` (the paper's 5,000) per
object and training reads the first ``MODEL_POINT_COUNT`` of them, which are themselves a
uniform sample (every point is drawn independently).
"""

from __future__ import annotations

import numpy as np

from core.errors import InputError, MeshError
from core.objects.seeding import Seed, numpy_rng

DEFAULT_POINT_COUNT = 5000  # the paper's object point cloud (what a dataset stores per object)
MODEL_POINT_COUNT = 1024    # the points the denoiser and the field condition on


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) vertices, (F, 3) faces -> (F,) float64 triangle areas."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    out = np.empty(f.shape[0])
    step = 1 << 18  # bounds the (step, 3) temporaries at 2 million faces
    for s in range(0, f.shape[0], step):
        a, b, c = (v[f[s:s + step, i]] for i in range(3))
        out[s:s + step] = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    return out


def sample_surface(weights: np.ndarray, count: int, *, seed: Seed) -> tuple[np.ndarray, np.ndarray]:
    """Pick ``count`` faces with probability proportional to area, and a uniform point in each.

    ``weights``: (F,) non-negative face areas (or anything proportional). Returns ``face_index``
    (count,) int64 and ``barycentric`` (count, 3) float64 (rows sum to 1), so the same
    samples can be placed on any affine image of the mesh. Draws, from one numpy
    Generator (``numpy_rng(seed)``): the faces, then u, then v (a point u, v in the unit
    square folded into the triangle).
    """
    areas = np.asarray(weights, dtype=np.float64)
    if isinstance(count, (bool, np.bool_)) or not isinstance(count, (int, np.integer)) or count < 0:
        raise InputError(f"count must be a non-negative int; got {count!r}.")
    if areas.ndim != 1 or not np.isfinite(areas).all() or (areas < 0).any():
        raise InputError("Face weights must be a 1-D array of finite, non-negative numbers.")
    total = areas.sum() if areas.size else 0.0
    if not np.isfinite(total) or total <= 0:
        raise MeshError("The mesh has no surface area to sample points from.")
    rng = numpy_rng(seed)
    face = rng.choice(areas.size, size=int(count), p=areas / total)
    u, v = rng.random(int(count)), rng.random(int(count))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    return face.astype(np.int64), np.stack([1.0 - u - v, u, v], axis=1)


def points_from_barycentric(vertices: np.ndarray, faces: np.ndarray, face_index: np.ndarray,
                            barycentric: np.ndarray) -> np.ndarray:
    """(V, 3), (F, 3), (N,), (N, 3) -> (N, 3) float64 points on the faces
    (a + b1 (b - a) + b2 (c - a): the first coordinate is implied)."""
    v = np.asarray(vertices, dtype=np.float64)
    tri = v[np.asarray(faces)[face_index]]
    return (tri[:, 0] + barycentric[:, 1:2] * (tri[:, 1] - tri[:, 0])
            + barycentric[:, 2:3] * (tri[:, 2] - tri[:, 0]))


def sample_surface_points(vertices, faces, count: int = DEFAULT_POINT_COUNT, *, seed: Seed,
                          weights: np.ndarray | None = None) -> np.ndarray:
    """Uniform points on a mesh surface: (V, 3), (F, 3) -> (count, 3) float32.

    Area-weighted (``weights`` (F,) overrides the areas, e.g. areas measured on another
    affine image of the mesh). ``seed``: an int, a numpy Generator or a torch.Generator;
    the same seed gives the same points bit for bit. The mesh is used as given: run
    :func:`core.geometry.validate_mesh` first on untrusted input (``canonicalize_mesh``
    does).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise MeshError(f"Expected (V, 3) vertices and (F, 3) faces; got {v.shape} and {f.shape}.")
    if f.shape[0] == 0:
        raise MeshError("The mesh has no faces to sample points from.")
    w = face_areas(v, f) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (f.shape[0],):
        raise InputError(f"weights must have shape ({f.shape[0]},); got {w.shape}.")
    face, bary = sample_surface(w, count, seed=seed)
    return points_from_barycentric(v, f, face, bary).astype(np.float32)
