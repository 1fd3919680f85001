"""The interaction field's input: the simplified last pose, in the object's frame.

The simplified pose (the paper's) is the 22 joint positions plus the root translation:
23 points, (..., 23, 3). Here it is computed from a pose state the way the motion is
recovered for output -- forward kinematics of the 6D rotations from the root path
integrated from the root velocity (``core.motion.pose_state``) -- so a gradient on the
last pose reaches the rotations and every frame's root velocity (guidance on the last
frame moves the whole path).
"""

from __future__ import annotations

import torch

from core.field.markers import default_markers
from core.motion.pose_state import LAYOUT, root_path_from_pose_state
from core.rotations import matrix_from_sixd
from core.skeleton import NUM_JOINTS, forward_kinematics

POSE_POINTS = NUM_JOINTS + 1
ROOT_POINT = NUM_JOINTS           # index of the root translation among the pose points


def simplified_last_pose(states: torch.Tensor, offsets: torch.Tensor, fps: float = 30.0,
                         markers: int = 0) -> torch.Tensor:
    """(B, F, 336) pose states (not normalised), (B, 22, 3) offsets -> (B, 23 + markers, 3)
    in the person canonical frame: the last frame's joints (FK), root translation, and
    ``markers`` body-surface markers (``core.field.markers``; 0: the paper's pose)."""
    last = states[:, -1]
    rot = matrix_from_sixd(last[:, LAYOUT.rotations].reshape(-1, NUM_JOINTS, 6))
    root = root_path_from_pose_state(states, fps)[:, -1]
    joints, world = forward_kinematics(rot, root, offsets)
    parts = [joints, root[:, None]]
    if markers:
        parts.append(default_markers(markers).positions(joints, world))
    return torch.cat(parts, dim=1)


def to_object_frame(points: torch.Tensor, object_pose: torch.Tensor) -> torch.Tensor:
    """(B, N, 3) person-canonical points -> object canonical frame, R_o (B, 4, 4) being
    object -> person."""
    rot, trans = object_pose[:, :3, :3], object_pose[:, :3, 3]
    return (points - trans[:, None]) @ rot


def from_object_frame(points: torch.Tensor, object_pose: torch.Tensor) -> torch.Tensor:
    rot, trans = object_pose[:, :3, :3], object_pose[:, :3, 3]
    return points @ rot.transpose(1, 2) + trans[:, None]
