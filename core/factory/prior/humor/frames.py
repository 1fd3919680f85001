"""Per-step canonical frames and states rebuilt from rotations + root.

HuMoR expresses every step in the frame of its current pose: origin on the floor under
the pelvis, +Y the facing direction (from the hips), Z up. Here a frame is (yaw, origin
xy); ``to_local`` / ``to_world`` move a pose (local rotations + root) between the world
and such a frame (only the pelvis rotation and the root change).

``state_from_pair`` builds the 336-number pose state of pose b with its velocities taken
from pose a -> b (``core.motion.pose_state``), positions by forward kinematics on the
given skeleton: this is how every state fed to the model is made, so the positions
channel of a fed-back prediction always has the rollout skeleton's exact bone lengths
(HuMoR's "Qual" variant).
"""

from __future__ import annotations

import torch

from core.motion.pose_state import pose_state_from_motion
from core.rotations import matrix_about_z
from core.skeleton import JOINT_INDEX

_LH, _RH = JOINT_INDEX["left_hip"], JOINT_INDEX["right_hip"]


def facing_yaw(root_rotation: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
    """Yaw of the facing direction, 0 = +Y.

    Args:
        root_rotation: (N, 3, 3) pelvis rotations (local = world for the root).
        offsets: (N, 22, 3) or (22, 3) rest offsets; the hips hang off the pelvis, so the
            hip-to-hip vector is root_rotation @ (offset[left_hip] - offset[right_hip]).
    Returns:
        (N,) radians, as ``core.motion.canonical.facing_yaw``.
    """
    across_rest = (offsets[..., _LH, :] - offsets[..., _RH, :]).to(root_rotation.dtype)
    across = (root_rotation @ across_rest.expand(root_rotation.shape[:-2] + (3,))[..., None])[..., 0]
    return torch.atan2(-across[..., 1], -across[..., 0])


def to_local(rot: torch.Tensor, root: torch.Tensor, yaw: torch.Tensor, origin: torch.Tensor):
    """World -> frame (yaw (N,), origin (N, 2)).

    rot (N, ..., 22, 3, 3), root (N, ..., 3) with any frame axes between; returns both.
    """
    extra = rot.dim() - 4                      # frame axes between N and the joints
    r = matrix_about_z(-yaw).to(rot.dtype).reshape(yaw.shape + (1,) * extra + (3, 3))
    o = torch.cat([origin, torch.zeros_like(origin[:, :1])], -1).reshape(yaw.shape + (1,) * extra + (3,))
    out_rot = torch.cat([(r @ rot[..., 0, :, :])[..., None, :, :], rot[..., 1:, :, :]], -3)
    out_root = (r @ (root - o)[..., None])[..., 0]
    return out_rot, out_root


def to_world(rot: torch.Tensor, root: torch.Tensor, yaw: torch.Tensor, origin: torch.Tensor):
    """Frame (yaw, origin) -> world; the inverse of ``to_local``."""
    extra = rot.dim() - 4
    r = matrix_about_z(yaw).to(rot.dtype).reshape(yaw.shape + (1,) * extra + (3, 3))
    o = torch.cat([origin, torch.zeros_like(origin[:, :1])], -1).reshape(yaw.shape + (1,) * extra + (3,))
    out_rot = torch.cat([(r @ rot[..., 0, :, :])[..., None, :, :], rot[..., 1:, :, :]], -3)
    out_root = (r @ root[..., None])[..., 0] + o
    return out_rot, out_root


def frame_of(rot_b: torch.Tensor, root_b: torch.Tensor, offsets: torch.Tensor):
    """The canonical frame of pose b: (yaw (N,), origin (N, 2)) from (N, 22, 3, 3), (N, 3)."""
    return facing_yaw(rot_b[:, 0], offsets), root_b[:, :2]


def state_from_pair(rot_a, root_a, rot_b, root_b, offsets, fps: float) -> torch.Tensor:
    """(N, 336) state of pose b, velocities from a -> b (time as the model runs).

    rot_* (N, 22, 3, 3), root_* (N, 3), offsets (N, 22, 3), all in one frame.
    """
    rot = torch.stack([rot_a, rot_b], 1)
    root = torch.stack([root_a, root_b], 1)
    return pose_state_from_motion(rot, root, offsets[:, None], fps)[:, 1]
