"""Body-surface markers: a few points of the body template's surface carried by the
skeleton, for the interaction field's input.

The paper's simplified pose is the joints; contact, though, is made by the body
surface, which lies 5-15 cm from the joints depending on the pose (the buttocks under
a bent hip, the back of the thighs). A field that sees only joints has to learn that
thickness per pose and, from 62 sit anchors, learns it to about +-3.5 cm (measured on
its own training anchors, seats fitted to the body surface) -- too coarse to tell a
candidate that sits on the seat from one that hovers 3 cm above it. Markers make
contact local: with ``FieldConfig(local=True)`` each marker also sees the vector to its
nearest object point, which is about zero where the body rests on the object.

A marker is a template vertex rigidly attached to the bone that moves it most (the
vertices chosen are those skinned to a single bone by at least ``MIN_WEIGHT``): its
position is ``joints[bone] + R_world[bone] @ local``, with ``local`` its rest offset
from the bone's joint (the template's rest pose has identity rotations). Rigid
attachment, not blended skinning: exact for the chosen vertices to within their
other bones' small weights, differentiable, and a few multiplications per marker.
The vertices: farthest-point samples over the pelvis, thighs and hands (what sits and
what grasps; the lower spine is asked for too, but none of its vertices is skinned 90%
to it in the shipped template), a fixed choice.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import torch

from core.skeleton import JOINT_INDEX

MARKER_BONES = ("pelvis", "left_hip", "right_hip", "spine1", "left_wrist", "right_wrist")
MIN_WEIGHT = 0.9


@dataclass(frozen=True, eq=False)
class BodyMarkers:
    """vertex (K,) int64: the template vertex each marker is; bone (K,) int64: the joint
    it moves with; local (K, 3) float64: its offset from that joint in the bone's rest
    frame (metres)."""

    vertex: np.ndarray
    bone: np.ndarray
    local: np.ndarray

    @property
    def count(self) -> int:
        return int(self.bone.shape[0])

    def positions(self, joints: torch.Tensor, world_rotations: torch.Tensor) -> torch.Tensor:
        """(..., 22, 3) joints, (..., 22, 3, 3) world rotations -> (..., K, 3) markers."""
        bone = torch.tensor(self.bone)
        local = torch.tensor(self.local, dtype=joints.dtype)
        rot = world_rotations[..., bone, :, :]                         # (..., K, 3, 3)
        return joints[..., bone, :] + (rot @ local[..., None])[..., 0]


def _farthest_points(points: np.ndarray, count: int) -> np.ndarray:
    """Indices of ``count`` farthest-point samples, starting from the lowest point
    (deterministic)."""
    chosen = [int(np.argmin(points[:, 2]))]
    dist = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(count - 1):
        i = int(np.argmax(dist))
        chosen.append(i)
        dist = np.minimum(dist, np.linalg.norm(points - points[i], axis=1))
    return np.array(chosen)


@functools.lru_cache(maxsize=4)
def default_markers(count: int) -> BodyMarkers:
    """``count`` markers on the default template shape (cached)."""
    from core.body.template import load_body_shape

    if count <= 0:
        raise ValueError(f"the marker count must be > 0, got {count}")
    body = load_body_shape()
    weights = np.asarray(body.weights)
    bone = weights.argmax(axis=1)
    keep = (weights.max(axis=1) >= MIN_WEIGHT) & np.isin(bone, [JOINT_INDEX[b] for b in MARKER_BONES])
    idx = np.flatnonzero(keep)
    if len(idx) < count:
        raise ValueError(f"only {len(idx)} template vertices can carry markers, {count} asked")
    pick = idx[_farthest_points(np.asarray(body.vertices)[idx], count)].astype(np.int64)
    b = bone[pick].astype(np.int64)
    local = np.asarray(body.vertices)[pick] - np.asarray(body.rest_joints)[b]
    for a in (pick, b, local):
        a.setflags(write=False)
    return BodyMarkers(pick, b, local)
