"""How deep a candidate walks into the object before it interacts: a ranking penalty.

The sampler ranks its candidates by the field's energy and the last frame's contact
(``core.guidance.contact``); nothing there sees the approach. Measured on 16 library sit
scenes x 10 candidates (the path's finished candidates, the evaluation's exact
penetration): 9 of the 16 kept candidates had the object more than 2 cm inside the body
before the last second (shins through a stool's edge, a hip through an armchair's arm),
while 12 of the 16 scenes had a candidate that reached the seat without it.

``approach_depth`` is a cheap stand-in for that exact measure: the deepest object surface
point inside the body's *inner* capsules (three tapered capsules per bone, each shrunk to
lie inside the body surface: its radius less how far its own rest vertices dip inside it,
the ``INNER_PERCENTILE``-th) over the approach's frames. On those 160 candidates it
correlates with the exact depth at 0.94; a candidate it scores 0 is within 2 cm by the
exact measure in 94% of cases, one it scores above 0 in 5%. About 10-20 ms per motion
(only frames with a joint near the object, only points near the body).

``collision_penalty`` adds ``weight * depth^2`` to the ranking scores (the contact
penalty's form: a few centimetres outweigh the energy differences between candidates
that touch).
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.spatial

from core.body.capsules import BodyCapsules, fit_capsules
from core.body.template import DEFAULT_SHAPE, BodyShape, load_body_shape
from core.motion.motion import Motion, kinematics_together
from core.objects.point_cloud import sample_surface_points

POINTS = 1000
INNER_PERCENTILE = 10.0
APPROACH_END_S = 1.0   # the last second is the interaction itself (sitting down, grasping)
FRAME_STRIDE = 2
BODY_REACH_M = 1.2     # no body point lies farther than this from the pelvis (a raised hand)


@functools.lru_cache(maxsize=16)
def inner_capsules(body: BodyShape) -> BodyCapsules:
    """The body's capsules shrunk to lie inside its surface (see the module docstring):
    the fitted radius is a mean, and the torso's capsules bulge 4-5 cm past the belly,
    where a table's edge would read as a collision."""
    caps = fit_capsules(body.vertices, body.weights, body.rest_joints, segments=3)
    ends = caps.endpoints(body.rest_joints)
    a, ab = ends[:, 0], ends[:, 1] - ends[:, 0]
    # |v - a - t ab|^2 expanded into (V, C) products (no (V, C, 3) temporaries: 5x faster)
    v = body.vertices
    ab2 = np.maximum((ab * ab).sum(-1), 1e-12)
    along = v @ ab.T - (a * ab).sum(-1)                                             # (v - a) . ab
    t = np.clip(along / ab2, 0.0, 1.0)
    ap2 = (v * v).sum(-1)[:, None] - 2.0 * (v @ a.T) + (a * a).sum(-1)[None]         # |v - a|^2
    residual = np.sqrt(np.maximum(ap2 - 2.0 * t * along + t * t * ab2, 0.0)) - caps.radii[None]   # (V, C)
    nearest = residual.argmin(1)
    radii = caps.radii.copy()
    for c in range(caps.num_capsules):
        mine = residual[nearest == c, c]
        if len(mine):
            radii[c] = max(0.005, radii[c] + min(0.0, float(np.percentile(mine, INNER_PERCENTILE))))
    return BodyCapsules(caps.names, caps.joint, caps.endpoint_weights, radii, caps.margins)


def object_points(vertices: np.ndarray, faces: np.ndarray, count: int = POINTS) -> np.ndarray:
    """(count, 3) seeded, area-weighted samples of the object's surface (world), or (0, 3)."""
    if len(faces) == 0:
        return np.zeros((0, 3))
    return sample_surface_points(vertices, faces, count, seed=0).astype(np.float64)


def capsule_depths(points: np.ndarray, joints: np.ndarray, capsules: BodyCapsules,
                   tree: scipy.spatial.cKDTree | None = None) -> np.ndarray:
    """(F,) the deepest of ``points`` (N, 3) inside the capsules posed on each frame's
    ``joints`` (F, 22, 3), m (0: none). Only the points within reach of each capsule
    (a ball around its middle: half its length plus its radius) are measured."""
    frames = len(joints)
    out = np.zeros(frames)
    if frames == 0 or len(points) == 0:
        return out
    tree = tree or scipy.spatial.cKDTree(points)
    ends = capsules.endpoints(joints)                              # (F, C, 2, 3)
    a, ab = ends[:, :, 0], ends[:, :, 1] - ends[:, :, 0]
    reach = np.linalg.norm(ab, axis=-1) / 2 + capsules.radii[None]
    near = tree.query_ball_point((a + ab / 2).reshape(-1, 3), reach.reshape(-1))
    sizes = np.fromiter((len(n) for n in near), dtype=np.int64, count=len(near))
    if sizes.sum() == 0:
        return out
    pair = np.repeat(np.arange(len(near)), sizes)                  # (frame * C + capsule) per point
    idx = np.concatenate([np.asarray(n, dtype=np.int64) for n in near if n])
    a, ab = a.reshape(-1, 3)[pair], ab.reshape(-1, 3)[pair]
    ap = points[idx] - a
    t = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    depth = np.tile(capsules.radii, frames)[pair] - np.linalg.norm(ap - t[:, None] * ab, axis=-1)
    np.maximum.at(out, pair // capsules.num_capsules, np.maximum(depth, 0.0))
    return out


def approach_frames(motion: Motion, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The frames to test: every ``FRAME_STRIDE``-th before the last ``APPROACH_END_S``,
    whose pelvis is within the body's reach (``BODY_REACH_M``) of the object's box (lo, hi)."""
    end = max(1, motion.num_frames - int(round(APPROACH_END_S * motion.fps)))
    frames = np.arange(0, end, max(1, FRAME_STRIDE))
    root = motion.root_translation[frames]
    near = np.all(root < hi + BODY_REACH_M, axis=1) & np.all(root > lo - BODY_REACH_M, axis=1)
    return frames[near]


def approach_depths(motions, points: np.ndarray) -> np.ndarray:
    """(N,) per world-frame motion, the deepest object point (``points`` (P, 3) world)
    inside the body's inner capsules over its approach frames (``approach_frames``), m.
    Motions that share a skeleton (one sampler batch) are posed and measured together."""
    out = np.zeros(len(motions))
    if len(points) == 0:
        return out
    lo, hi = points.min(0), points.max(0)
    tree = scipy.spatial.cKDTree(points)
    groups: dict[bytes, list[int]] = {}
    for k, m in enumerate(motions):
        groups.setdefault(np.asarray(m.skeleton.offsets).tobytes(), []).append(k)
    for members in groups.values():
        skeleton = motions[members[0]].skeleton
        picked = [(k, approach_frames(motions[k], lo, hi)) for k in members]
        picked = [(k, f) for k, f in picked if len(f)]
        if not picked:
            continue
        # the candidates' joints are posed once for the whole ranking (``kinematics_together``)
        kinematics_together([motions[k] for k, _ in picked])
        joints = np.concatenate([motions[k].joints()[f] for k, f in picked])
        owner = np.concatenate([np.full(len(f), k) for k, f in picked])
        # only frames whose joints come within the thickest capsule of the object's box
        capsules = inner_capsules(load_body_shape(DEFAULT_SHAPE, skeleton))   # cached per skeleton
        margin = float(capsules.radii.max())
        close = np.all(joints.min(1) < hi + margin, axis=1) & np.all(joints.max(1) > lo - margin, axis=1)
        if close.any():
            np.maximum.at(out, owner[close], capsule_depths(points, joints[close], capsules, tree))
    return out


def collision_penalty(motions, vertices: np.ndarray, faces: np.ndarray, weight: float) -> np.ndarray:
    """(N,) ``weight * approach_depth^2`` per candidate (world-frame motions)."""
    if weight <= 0 or not motions:
        return np.zeros(len(motions))
    return weight * np.square(approach_depths(motions, object_points(vertices, faces)))
