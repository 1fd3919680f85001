"""The interaction field's input: the simplified last pose, in the object's frame.

The simplified pose (the paper's) is the 22 joint positions plus the root translation:
23 points, (..., 23, 3). Here it is computed from a pose state the way the motion is
recovered for output -- forward kinematics of the 6D rotations from the root path
integrated from the root velocity (``core.motion.pose_state``) -- so a gradient on the
last pose reaches the rotations and every frame's root velocity (guidance on the last
frame moves the whole path). A multi-frame field (``FieldConfig.frames`` > 1, the paper's
ablation) reads the last few frames' simplified poses: ``simplified_pose_window``.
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
    return simplified_pose_window(states, offsets, fps, markers, frames=1)[:, 0]


def simplified_pose_window(states: torch.Tensor, offsets: torch.Tensor, fps: float = 30.0,
                           markers: int = 0, frames: int = 1) -> torch.Tensor:
    """(B, F, 336) pose states, (B, 22, 3) offsets -> (B, frames, 23 + markers, 3): the
    simplified poses of the last ``frames`` frames, oldest first (a multi-frame field's
    input, the paper's ablation of 1 / 5 / 10 / 15 input frames)."""
    b, f = states.shape[:2]
    if not 1 <= frames <= f:
        raise ValueError(f"a pose window of {frames} frames needs 1..{f} frames")
    last = states[:, f - frames:]
    rot = matrix_from_sixd(last[..., LAYOUT.rotations].reshape(b * frames, NUM_JOINTS, 6))
    root = root_path_from_pose_state(states, fps)[:, f - frames:].reshape(b * frames, 3)
    offsets = offsets.repeat_interleave(frames, dim=0)
    joints, world = forward_kinematics(rot, root, offsets)
    parts = [joints, root[:, None]]
    if markers:
        parts.append(default_markers(markers).positions(joints, world))
    points = torch.cat(parts, dim=1)
    return points.reshape(b, frames, *points.shape[1:])


class LastPoseEntries:
    """The pose-state entries the simplified last pose (one frame, no markers) depends on,
    packed into one (B, K) tensor: the last frame's 336 numbers, then the floor-plane root
    velocity of frames 1 .. F-1 (the root path is integrated from it; frame 0's root is the
    start, held). A gradient on the last pose is zero on every other entry, so a descent on
    it can move these K = 336 + 2 (F - 1) numbers instead of all F x 336 (``pack`` /
    ``unpack``); ``last_pose`` computes the pose from them as ``simplified_last_pose`` does
    from the whole state."""

    STEPS = slice(LAYOUT.root_velocity.start, LAYOUT.root_velocity.start + 2)

    def __init__(self, frames: int, size: int):
        self.frames, self.size = frames, size

    def pack(self, states: torch.Tensor) -> torch.Tensor:
        """(B, F, D) -> (B, K)."""
        return torch.cat([states[:, -1], states[:, 1:, self.STEPS].flatten(1)], dim=1)

    def unpack(self, states: torch.Tensor, packed: torch.Tensor) -> torch.Tensor:
        """(B, F, D) states with the (B, K) entries written in (a copy); the last frame's own
        velocity entries are taken from the steps part (the last pose reads them there)."""
        out = states.clone()
        out[:, -1] = packed[:, :self.size]
        out[:, 1:, self.STEPS] = packed[:, self.size:].view(len(states), self.frames - 1, 2)
        return out

    def last_pose(self, packed: torch.Tensor, start_xy: torch.Tensor, offsets: torch.Tensor,
                  fps: float = 30.0) -> torch.Tensor:
        """(B, K) packed entries (not normalised), (B, 2) frame 0's root on the floor, (B, 22, 3)
        offsets -> (B, 23, 3) the simplified last pose in the person canonical frame."""
        b = len(packed)
        last = packed[:, :self.size]
        steps = packed[:, self.size:].view(b, self.frames - 1, 2)
        root = torch.cat([start_xy + steps.sum(1) / fps, last[:, LAYOUT.root][:, 2:3]], dim=-1)
        rot = matrix_from_sixd(last[:, LAYOUT.rotations].reshape(b, NUM_JOINTS, 6))
        joints, _ = forward_kinematics(rot, root, offsets)
        return torch.cat([joints, root[:, None]], dim=1)


def window_to_object_frame(window: torch.Tensor, object_pose: torch.Tensor) -> torch.Tensor:
    """(B, T, N, 3) person-canonical pose windows -> the object's canonical frame."""
    b, t, n, _ = window.shape
    return to_object_frame(window.reshape(b, t * n, 3), object_pose).reshape(b, t, n, 3)


def last_pose(pose: torch.Tensor) -> torch.Tensor:
    """A field's input, (B, N, 3) or a window (B, T, N, 3) -> the last pose (B, N, 3)."""
    return pose[:, -1] if pose.ndim == 4 else pose


def to_object_frame(points: torch.Tensor, object_pose: torch.Tensor) -> torch.Tensor:
    """(B, N, 3) person-canonical points -> object canonical frame, R_o (B, 4, 4) being
    object -> person."""
    rot, trans = object_pose[:, :3, :3], object_pose[:, :3, 3]
    return (points - trans[:, None]) @ rot


def from_object_frame(points: torch.Tensor, object_pose: torch.Tensor) -> torch.Tensor:
    rot, trans = object_pose[:, :3, :3], object_pose[:, :3, 3]
    return points @ rot.transpose(1, 2) + trans[:, None]
