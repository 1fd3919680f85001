"""Settling a sit on its seat: the body lifted out of the seat it sank into.

The guided model reaches the seat, but its last poses often sink into it: measured on
the keyed character, the pelvis joint ended a median 2 cm *below* the seat's top, where
real seated CMU anchors sit 8-28 cm above theirs. The field learned the seat's height to
a few centimetres only, and the contact ranking asks for touching, not for resting.

This pass measures, in the last frame, how far the seat's top surface lies above the
body's buttocks that are inside the object (the vertices skinned to the pelvis; a thigh
across the seat's edge is the pose's, not a sinking body), from up-facing surface samples
of the object (a height field: the highest up-facing surface over each body point,
within ``REACH_M`` above it -- a backrest or an armrest faces sideways and does not
count), and lifts the pelvis by that much, eased in over the last ``blend_s`` seconds.
An option, off by default: see ``finish.py`` for what it measured. The feet's pass then puts the feet back on the floor by leg IK
(``feet.py``: contacts are found before the lift).
"""

from __future__ import annotations

import numpy as np
import scipy.spatial

from core.body.skinning import skin
from core.geometry.mesh_distance import MeshQuery
from core.body.template import DEFAULT_SHAPE, load_body_shape
from core.motion.motion import Motion
from core.objects.point_cloud import face_areas, points_from_barycentric, sample_surface
from core.skeleton import JOINT_INDEX

SEAT_JOINTS = ("pelvis",)   # the buttocks (a thigh across the seat's edge is the pose's, not a sinking body)
REACH_M = 0.25        # a seat top this far above a body point at most (else it is not under it)
RADIUS_M = 0.03       # up-facing samples this close (horizontally) to a body point lie under it
UP = 0.7              # a face whose normal's z is over this faces up
TOP_POINTS = 4000
MIN_DEPTH_M = 0.002   # shallower than this is resting on the seat


def up_facing_points(vertices: np.ndarray, faces: np.ndarray, count: int = TOP_POINTS) -> np.ndarray:
    """(count, 3) seeded samples of the object's up-facing surface (world), or (0, 3)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    tri = v[f]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = face_areas(v, f)
    up = normal[:, 2] > UP * np.maximum(np.linalg.norm(normal, axis=1), 1e-12)
    if not up.any() or area[up].sum() <= 0:
        return np.zeros((0, 3))
    face, bary = sample_surface(np.where(up, area, 0.0), count, seed=0)
    return points_from_barycentric(v, f, face, bary)


def seat_depth(motion: Motion, tops: np.ndarray, inside=None, frame: int = -1) -> float:
    """How far (m) the seat's top lies above the deepest seat-contact body point that is
    inside the object in ``frame``: the lift that puts the body on the surface (0 when
    none is inside). ``inside``: (N, 3) -> (N,) bool, the object's inside test
    (``MeshQuery.contains``); None counts every point under a top as inside."""
    if len(tops) == 0:
        return 0.0
    rest, weights, rest_joints = load_body_shape(DEFAULT_SHAPE, motion.skeleton).part(
        [JOINT_INDEX[j] for j in SEAT_JOINTS])
    rot = motion.rotation_matrices()[frame]
    body, _ = skin(rest, weights, rest_joints, rot, motion.root_translation[frame])
    body = body.numpy()
    tree = scipy.spatial.cKDTree(tops[:, :2])
    under = np.zeros(len(body))
    for i, near in enumerate(tree.query_ball_point(body[:, :2], RADIUS_M)):
        if near:
            above = tops[near, 2] - body[i, 2]
            above = above[(above > 0) & (above <= REACH_M)]
            under[i] = above.max() if len(above) else 0.0
    candidates = np.flatnonzero(under > 0)
    if len(candidates) and inside is not None:
        # a thigh hanging past the seat's edge is beside it, not in it
        candidates = candidates[np.asarray(inside(body[candidates]), dtype=bool)]
    return float(under[candidates].max()) if len(candidates) else 0.0


def seat_lift(motion: Motion, vertices: np.ndarray, faces: np.ndarray, blend_s: float = 1.0) -> np.ndarray:
    """(F,) how far to lift the pelvis: the last frame's seat depth, eased in (smoothstep)
    over the last ``blend_s`` seconds, 0 before."""
    query = MeshQuery(np.asarray(vertices, np.float64), np.asarray(faces))
    depth = seat_depth(motion, up_facing_points(vertices, faces), query.contains)
    if depth < MIN_DEPTH_M:
        depth = 0.0
    frames = motion.num_frames
    lift = np.zeros(frames)
    if depth <= 0:
        return lift
    n = max(1, min(frames - 1, int(round(blend_s * motion.fps))))
    t = np.clip((np.arange(frames) - (frames - 1 - n)) / n, 0.0, 1.0)
    return depth * t * t * (3 - 2 * t)
