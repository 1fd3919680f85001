"""Pushing the body out of the object it walks into, before it sits.

Measured on 40 library sit scenes (the path's best candidate, core's body): 45% of the
motions that reach the seat had the object more than 2 cm inside the body before the
last second, nearly always in the second before the sit (frames 80-116 of 150): shins
and knees through a stool's or a table's edge, a hip through an armchair's arm while
the body turns. The model knows the object only as a point cloud token; nothing in it
keeps the limbs out.

This pass moves the root horizontally, frame by frame, by the smallest offset that takes
the object's surface points out of the body's capsules (``core.body.capsules``, three
tapered ones per bone: limbs within 1-2 cm of the mesh):

* per frame, each object point inside a capsule by depth ``d`` (over ``TOLERANCE_M``)
  along the capsule's radial direction ``n`` asks the body to move so that
  ``d + n . offset <= 0``; only horizontal exits count (``|n_z| < MAX_EXIT_Z``): a point
  under the buttocks or the thighs is the seat's (``seat.py``), not a collision;
* the offset is the least-squares solution of those (a few Gauss-Newton steps on the
  active set, 2D), capped at ``MAX_PUSH_M``;
* over time the offsets are spread (a running maximum of their length over
  ``SPREAD_S``, then an average) so that the body eases out and back, never jumps.

Cheap: only frames whose joints come within ``NEAR_M`` of the object's bounding box are
tested, with the points inside that box grown by the body's reach.
"""

from __future__ import annotations

import functools

import numpy as np

from core.body.capsules import BodyCapsules, fit_capsules
from core.body.template import DEFAULT_SHAPE, BodyShape, load_body_shape
from core.motion.motion import Motion
from core.objects.point_cloud import face_areas, points_from_barycentric, sample_surface

POINTS = 2000
TOLERANCE_M = 0.0     # inside the inner capsules is inside the body
MAX_EXIT_Z = 0.7      # an exit steeper than this (|n_z|) belongs to the seat
MAX_PUSH_M = 0.25
NEAR_M = 0.35         # frames whose joints come this close to the object's box are tested
SPREAD_S = 0.25
ITERATIONS = 8
INNER_PERCENTILE = 10.0


@functools.lru_cache(maxsize=16)
def inner_capsules(body: BodyShape) -> BodyCapsules:
    """The body's capsules shrunk to lie inside its surface: each capsule's radius less
    how far its own rest vertices dip inside it (the ``INNER_PERCENTILE``-th of their
    distances to the capsule's surface). The fitted radius is a mean: the torso's bulge in
    front of the belly by 4-5 cm, where a table's edge would read as a collision."""
    caps = fit_capsules(body.vertices, body.weights, body.rest_joints, segments=3)
    ends = caps.endpoints(body.rest_joints)
    a, ab = ends[:, 0], ends[:, 1] - ends[:, 0]
    ap = body.vertices[:, None, :] - a[None]
    t = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    residual = np.linalg.norm(ap - t[..., None] * ab, axis=-1) - caps.radii[None]   # (V, C)
    nearest = residual.argmin(1)
    radii = caps.radii.copy()
    for c in range(caps.num_capsules):
        mine = residual[nearest == c, c]
        if len(mine):
            radii[c] = max(0.005, radii[c] + min(0.0, float(np.percentile(mine, INNER_PERCENTILE))))
    return BodyCapsules(caps.names, caps.joint, caps.endpoint_weights, radii, caps.margins)


def object_points(vertices: np.ndarray, faces: np.ndarray, count: int = POINTS) -> np.ndarray:
    """(count, 3) seeded, area-weighted samples of the object's surface (world)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return np.zeros((0, 3))
    face, bary = sample_surface(face_areas(v, f), count, seed=0)
    return points_from_barycentric(v, f, face, bary)


def capsule_contacts(points: np.ndarray, joints: np.ndarray, capsules: BodyCapsules) -> tuple[np.ndarray, np.ndarray]:
    """Points inside capsules: (depths (K,), radial unit directions (K, 3), from the axis
    towards the point) for every (point, capsule) pair deeper than ``TOLERANCE_M``.
    points: (N, 3); joints: (22, 3)."""
    ends = capsules.endpoints(joints)                     # (C, 2, 3)
    a, ab = ends[:, 0], ends[:, 1] - ends[:, 0]
    ap = points[:, None, :] - a[None]                     # (N, C, 3)
    t = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    radial = ap - t[..., None] * ab
    dist = np.linalg.norm(radial, axis=-1)
    depth = capsules.radii[None] - dist
    hit = depth > TOLERANCE_M
    if not hit.any():
        return np.zeros(0), np.zeros((0, 3))
    return depth[hit], radial[hit] / np.maximum(dist[hit], 1e-9)[:, None]


def solve_push(depths: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """(2,) the horizontal offset that best takes the points out: minimises
    sum max(0, d_i + n_i . x)^2 over horizontal exits (see the module docstring)."""
    keep = np.abs(normals[:, 2]) < MAX_EXIT_Z
    if not keep.any():
        return np.zeros(2)
    d, n = depths[keep], normals[keep, :2]
    x = np.zeros(2)
    for _ in range(ITERATIONS):
        r = d + n @ x
        active = r > 0
        if not active.any():
            break
        j = n[active]
        x -= np.linalg.solve(j.T @ j + 1e-6 * np.eye(2), j.T @ r[active])
    length = np.linalg.norm(x)
    return x if length <= MAX_PUSH_M else x * (MAX_PUSH_M / length)


def _spread(offsets: np.ndarray, width: int) -> np.ndarray:
    """(F, 2) -> (F, 2): each frame takes the longest offset within ``width`` frames, then a
    box average: eased in and out, nowhere much shorter than asked."""
    if width <= 1:
        return offsets
    pad = width // 2
    length = np.linalg.norm(offsets, axis=1)
    padded_len = np.pad(length, pad, mode="constant")
    padded = np.pad(offsets, ((pad, pad), (0, 0)), mode="constant")
    widest = np.array([padded[i + int(np.argmax(padded_len[i:i + width]))] for i in range(len(offsets))])
    padded = np.pad(widest, ((pad, pad), (0, 0)), mode="edge")
    kernel = np.ones(width) / width
    return np.stack([np.convolve(padded[:, k], kernel, mode="valid")[:len(offsets)] for k in range(2)], axis=1)


def push_offsets(motion: Motion, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 2) horizontal root offsets (world metres) that keep the body out of the object."""
    frames = motion.num_frames
    out = np.zeros((frames, 2))
    points = object_points(vertices, faces)
    if len(points) == 0:
        return out
    joints = motion.joints()
    lo, hi = points.min(0), points.max(0)
    near = np.flatnonzero(np.all(joints.min(1) < hi + NEAR_M, axis=1) & np.all(joints.max(1) > lo - NEAR_M, axis=1))
    if len(near) == 0:
        return out
    capsules = inner_capsules(load_body_shape(DEFAULT_SHAPE, motion.skeleton))
    reach = float(capsules.radii.max()) + 0.05
    for f in near:
        box_lo, box_hi = joints[f].min(0) - reach, joints[f].max(0) + reach
        mine = points[np.all((points > box_lo) & (points < box_hi), axis=1)]
        if len(mine):
            depths, normals = capsule_contacts(mine, joints[f], capsules)
            if len(depths):
                out[f] = solve_push(depths, normals)
    if not out.any():
        return out
    return _spread(out, max(1, int(round(SPREAD_S * motion.fps))) | 1)


def pushed_out(motion: Motion, vertices: np.ndarray, faces: np.ndarray) -> Motion:
    """The motion with its root moved by ``push_offsets`` (rotations unchanged)."""
    offsets = push_offsets(motion, vertices, faces)
    if not offsets.any():
        return motion
    root = motion.root_translation.copy()
    root[:, :2] += offsets
    return Motion(motion.rotations, root, motion.skeleton, motion.fps)
