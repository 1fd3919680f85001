"""Body approximations for pruning: the body's capsules (``core.body``) and a cheaper
joint-sphere set.

Both turn joints (..., 22, 3) into sample points (..., P, 3) with radii (P,): a body part
penetrates an object by ``radius - sdf(point)`` where that is positive.

* capsules: the capsules fitted to the body template adapted to the skeleton, each
  sampled at ``CAPSULE_SAMPLES`` points along its axis (used where the body lands on the
  object: the last node before the anchor);
* joint spheres: one sphere per joint plus one at the middle of each long limb bone
  (thigh, shin, upper arm, forearm), radii below (everywhere else).
"""

from __future__ import annotations

import functools

import numpy as np
import torch

from core.skeleton import JOINT_INDEX, NUM_JOINTS

CAPSULE_SAMPLES = 5
_J = JOINT_INDEX
SPHERE_RADII = {
    "pelvis": 0.12, "left_hip": 0.07, "right_hip": 0.07, "spine1": 0.12, "left_knee": 0.05, "right_knee": 0.05,
    "spine2": 0.11, "left_ankle": 0.045, "right_ankle": 0.045, "spine3": 0.1, "left_foot": 0.035,
    "right_foot": 0.035, "neck": 0.05, "left_collar": 0.05, "right_collar": 0.05, "head": 0.1,
    "left_shoulder": 0.05, "right_shoulder": 0.05, "left_elbow": 0.04, "right_elbow": 0.04,
    "left_wrist": 0.04, "right_wrist": 0.04,
}
_MID_BONES = [(_J[a], _J[b], r) for a, b, r in (
    ("left_hip", "left_knee", 0.07), ("right_hip", "right_knee", 0.07),
    ("left_knee", "left_ankle", 0.05), ("right_knee", "right_ankle", 0.05),
    ("left_shoulder", "left_elbow", 0.045), ("right_shoulder", "right_elbow", 0.045),
    ("left_elbow", "left_wrist", 0.035), ("right_elbow", "right_wrist", 0.035))]


@functools.lru_cache(maxsize=32)
def _capsules_cached(offsets_bytes: bytes):
    from core.body import fit_capsules, load_body_shape
    from core.skeleton import Skeleton

    offsets = np.frombuffer(offsets_bytes, dtype=np.float64).reshape(NUM_JOINTS, 3)
    body = load_body_shape(skeleton=Skeleton(offsets))
    return fit_capsules(np.array(body.vertices), np.array(body.weights), np.array(body.rest_joints))


def body_capsules(offsets):
    """The capsules of the body template adapted to ``offsets`` (cached)."""
    return _capsules_cached(np.ascontiguousarray(np.asarray(offsets, dtype=np.float64)).tobytes())


@functools.lru_cache(maxsize=32)
def _capsule_weights(offsets_bytes: bytes) -> tuple[torch.Tensor, torch.Tensor]:
    caps = _capsules_cached(offsets_bytes)
    t = torch.linspace(0, 1, CAPSULE_SAMPLES, dtype=torch.float64)
    w = torch.as_tensor(np.array(caps.endpoint_weights))                  # (C, 2, 22)
    pts = (1 - t)[None, :, None] * w[:, None, 0] + t[None, :, None] * w[:, None, 1]   # (C, S, 22)
    radii = torch.as_tensor(np.array(caps.radii))[:, None].expand(-1, CAPSULE_SAMPLES)
    return pts.reshape(-1, NUM_JOINTS).float(), radii.reshape(-1).float()


def capsule_points(joints: torch.Tensor, offsets) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., 22, 3) -> points (..., C*S, 3), radii (C*S,)."""
    w, r = _capsule_weights(np.ascontiguousarray(np.asarray(offsets, dtype=np.float64)).tobytes())
    return torch.einsum("pj,...jd->...pd", w.to(joints.dtype), joints), r.to(joints.dtype)


def sphere_points(joints: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., 22, 3) -> points (..., 30, 3), radii (30,)."""
    mids = torch.stack([(joints[..., a, :] + joints[..., b, :]) / 2 for a, b, _ in _MID_BONES], -2)
    radii = torch.tensor([SPHERE_RADII[n] for n in JOINT_INDEX] + [r for _, _, r in _MID_BONES], dtype=joints.dtype)
    return torch.cat([joints, mids], -2), radii
