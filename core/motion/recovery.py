"""The one way back from pose states to motions: what every consumer of the sampler's
output (the generation path, the candidates' contact ranking, the evaluation, the data
report) uses, so they all see the same body.

``motion_from_pose_state`` (``pose_state.py``) recovers local rotations -- the root's
reconciled with the position channel where the denoiser's 6D has collapsed -- and the
root path integrated from the root velocity. Here: batches of it as ``Motion`` objects,
the last pose alone (rotations are recovered frame by frame; the root path still needs
every frame's velocity), and an upright rigid move of a motion into another frame.
"""

from __future__ import annotations

import numpy as np
import torch

from core.motion.motion import Motion
from core.motion.pose_state import motion_from_pose_state, root_path_from_pose_state
from core.rotations import quat_from_matrix
from core.skeleton import Skeleton


def motions_from_states(states: torch.Tensor, skeleton: Skeleton, fps: float = 30.0,
                        frame_from_person: np.ndarray | None = None) -> tuple[Motion, ...]:
    """(B, F, 336) pose states (not normalised) of one skeleton -> B motions in the
    states' own (person canonical) frame, or moved by ``frame_from_person`` (4, 4), an
    upright rigid transform (the scene's world from person, ``FloorTransform.matrix``):
    the same motions ``move_motion`` gives, the whole batch in one pass (moving each
    candidate on its own was a quaternion round trip each: measured 11 ms of a
    generation)."""
    rot, root = motion_from_pose_state(states.double(), fps, torch.tensor(skeleton.offsets, dtype=torch.float64))
    if frame_from_person is not None:
        m = torch.from_numpy(np.asarray(frame_from_person, dtype=np.float64))
        rot = rot.clone()
        rot[..., 0, :, :] = m[:3, :3] @ rot[..., 0, :, :]
        root = root @ m[:3, :3].T + m[:3, 3]
    quat = quat_from_matrix(rot).numpy()
    root = root.numpy()
    return tuple(Motion(quat[i], root[i], skeleton, fps) for i in range(states.shape[0]))


def last_pose_from_states(states: torch.Tensor, offsets: torch.Tensor, fps: float = 30.0):
    """(B, F, 336) pose states, (B, 22, 3) offsets -> the last frame's local rotations
    (B, 22, 3, 3) and root (B, 3), float64, exactly as ``motions_from_states`` gives them."""
    states = states.double()
    rot = motion_from_pose_state(states[:, -1:], fps, offsets.double())[0][:, 0]
    root = root_path_from_pose_state(states, fps)[:, -1]
    return rot, root


def move_motion(motion: Motion, frame_from_motion: np.ndarray) -> Motion:
    """A motion moved by an upright rigid transform (4, 4) (a turn about +Z and any
    translation): the root path and the pelvis's rotation change, nothing else."""
    m = np.asarray(frame_from_motion, dtype=np.float64)
    local = motion.rotation_matrices()
    local[:, 0] = m[:3, :3] @ local[:, 0]
    rotations = motion.rotations.copy()
    rotations[:, 0] = quat_from_matrix(local[:, 0])
    root = motion.root_translation.astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    return Motion(rotations, root, motion.skeleton, motion.fps)
