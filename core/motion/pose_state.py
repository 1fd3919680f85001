"""The paper's 336-number pose state, and the way back to rotations and a root path.

Per frame, in the canonical frame of the motion's first pose (see ``canonical.py``):

    ============  =======  ===================================================
    slice          size     what
    ============  =======  ===================================================
    positions      22 x 3   joint positions, metres
    rotations      22 x 6   local joint rotations, 6D (first two matrix columns)
    velocities     22 x 3   joint velocities, m/s (backward differences)
    angular        22 x 3   angular velocity of each joint's world rotation, rad/s
    root           3        root (pelvis) translation, metres
    root_velocity  3        root velocity, m/s
    ============  =======  ===================================================

Velocities at frame t are (x_t - x_{t-1}) * fps; frame 0 copies frame 1's.

The way back (``motion_from_pose_state``) takes the rotations from the 6D channel and
the root's floor-plane path by integrating the root velocity from the first frame's
root translation, its height from the root translation channel -- as the paper does, so
that guidance on the last frame moves the whole path. Given the skeleton's offsets it
also repairs a collapsed root rotation from the position channel
(``reconcile_root_rotation``): a denoiser unsure of the heading (turning round a chair)
predicts a root 6D that shrinks towards zero, and where both its columns lose their
horizontal part Gram-Schmidt tips the whole body over for a few frames (the sampled sits
did this in 8-14% of candidates; real motion never) while the predicted joint positions
stay upright. Only a collapsed 6D is repaired: where it is healthy the rotation channel
is the one to trust -- guidance moves the last pose through the rotations, not the
positions, so there the two channels disagree by design (a guided lift's last frame: by
37 degrees in the median).
"""

from __future__ import annotations

import torch

from core.rotations import axis_angle_from_matrix, matrix_from_axis_angle, matrix_from_sixd, sixd_from_matrix
from core.skeleton import JOINT_INDEX, NUM_JOINTS, forward_kinematics

# the pelvis's children whose positions fix its rotation
_PELVIS_CHILDREN = (JOINT_INDEX["left_hip"], JOINT_INDEX["right_hip"], JOINT_INDEX["spine1"])
ROOT_AGREE_DEG = 15.0   # up to this far apart, the 6D root rotation is kept as it is
ROOT_TRUST_DEG = 30.0   # from this far apart on, the position channel's rotation is taken...
ROOT_COLLAPSED = 0.2    # ...if the shorter 6D column is this short (a unit rotation has 1)
ROOT_HEALTHY = 0.4      # from this length on, the 6D is kept whatever the positions say

STATE_SIZE = 336


class PoseStateLayout:
    """Where each channel lives in the 336 numbers (read-only constants)."""

    positions = slice(0, 66)
    rotations = slice(66, 198)
    velocities = slice(198, 264)
    angular = slice(264, 330)
    root = slice(330, 333)
    root_velocity = slice(333, 336)


LAYOUT = PoseStateLayout


def _backward_difference(x: torch.Tensor, fps: float) -> torch.Tensor:
    """(..., F, D) -> (..., F, D) backward differences times fps; frame 0 copies frame 1."""
    diff = (x[..., 1:, :] - x[..., :-1, :]) * fps
    return torch.cat([diff[..., :1, :], diff], dim=-2)


def pose_state_from_motion(local_rotations: torch.Tensor, root_translation: torch.Tensor, offsets, fps: float) -> torch.Tensor:
    """Build the pose state.

    Args:
        local_rotations: (..., F, 22, 3, 3), F >= 2, already in the canonical frame.
        root_translation: (..., F, 3).
        offsets: (22, 3) or (..., 1, 22, 3) skeleton rest offsets.
        fps: frames per second of the motion.

    Returns:
        (..., F, 336) pose states, dtype of ``local_rotations``.
    """
    if local_rotations.shape[-4] < 2:
        raise ValueError("a pose state needs at least 2 frames (velocities)")
    positions, world = forward_kinematics(local_rotations, root_translation, offsets)
    batch = positions.shape[:-2]  # (..., F)
    flat_pos = positions.reshape(batch + (NUM_JOINTS * 3,))
    sixd = sixd_from_matrix(local_rotations).reshape(batch + (NUM_JOINTS * 6,))
    velocities = _backward_difference(flat_pos, fps)
    relative = world[..., 1:, :, :, :] @ world[..., :-1, :, :, :].transpose(-1, -2)
    omega = axis_angle_from_matrix(relative) * fps  # (..., F-1, 22, 3)
    omega = torch.cat([omega[..., :1, :, :], omega], dim=-3).reshape(batch + (NUM_JOINTS * 3,))
    root = root_translation.to(local_rotations.dtype)
    root_velocity = _backward_difference(root, fps)
    return torch.cat([flat_pos, sixd, velocities, omega, root, root_velocity], dim=-1)


def rotations_from_pose_state(state: torch.Tensor) -> torch.Tensor:
    """(..., F, 336) -> (..., F, 22, 3, 3) local rotations (Gram-Schmidt of the 6D)."""
    sixd = state[..., LAYOUT.rotations].reshape(state.shape[:-1] + (NUM_JOINTS, 6))
    return matrix_from_sixd(sixd)


def root_path_from_pose_state(state: torch.Tensor, fps: float) -> torch.Tensor:
    """(..., F, 336) -> (..., F, 3): floor-plane path integrated from the root velocity,
    starting at the first frame's root translation; height from the root channel."""
    root = state[..., LAYOUT.root]
    velocity = state[..., LAYOUT.root_velocity]
    steps = velocity[..., 1:, :2] / fps
    start = root[..., :1, :2]
    xy = torch.cat([start, start + torch.cumsum(steps, dim=-2)], dim=-2)
    return torch.cat([xy, root[..., 2:3]], dim=-1)


def root_rotation_from_positions(state: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
    """(..., F, 336) states, (..., 22, 3) offsets -> (..., F, 3, 3): the pelvis rotation
    that best maps its children's rest offsets (hips, spine) onto the position channel's
    pelvis-to-child vectors (Kabsch)."""
    pos = state[..., LAYOUT.positions].reshape(state.shape[:-1] + (NUM_JOINTS, 3))
    kids = list(_PELVIS_CHILDREN)
    vectors = pos[..., kids, :] - pos[..., :1, :]                         # (..., F, 3, 3)
    rest = offsets.to(state.dtype)[..., None, kids, :].expand_as(vectors)   # (..., F, 3, 3)
    u, _, vh = torch.linalg.svd(rest.transpose(-1, -2) @ vectors)          # sum_k o_k v_k^T
    v = vh.transpose(-1, -2)
    sign = torch.linalg.det(v @ u.transpose(-1, -2))
    fix = torch.diag_embed(torch.stack([torch.ones_like(sign), torch.ones_like(sign), sign], -1))
    return v @ fix @ u.transpose(-1, -2)


def reconcile_root_rotation(rotations: torch.Tensor, state: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
    """(..., F, 22, 3, 3) local rotations from the 6D channel -> the same with the root's
    rotation moved towards the position channel's (``root_rotation_from_positions``)
    where the root 6D has collapsed and the two disagree. The share taken is the product
    of two ramps, so nothing jumps: by disagreement (none up to ``ROOT_AGREE_DEG``, all
    from ``ROOT_TRUST_DEG``) and by collapse (the shorter raw 6D column: all at
    ``ROOT_COLLAPSED``, none from ``ROOT_HEALTHY``). A consistent state (e.g. from
    ``pose_state_from_motion``) and a healthy 6D are returned unchanged."""
    r6 = rotations[..., 0, :, :]
    raw = state[..., LAYOUT.rotations.start:LAYOUT.rotations.start + 6]
    shorter = torch.minimum(raw[..., :3].norm(dim=-1), raw[..., 3:].norm(dim=-1))[..., None]
    collapsed = ((ROOT_HEALTHY - shorter) / (ROOT_HEALTHY - ROOT_COLLAPSED)).clamp(0.0, 1.0)
    where = collapsed[..., 0] > 0
    if not bool(where.any()):
        return rotations
    # only the collapsed frames are measured (a frame with no share keeps its rotation
    # exactly): the Kabsch fit's SVD was most of a recovery's time
    kept = offsets.to(state.dtype)[..., None, :, :].expand(state.shape[:-1] + offsets.shape[-2:])[where]
    r6_at = r6[where]
    delta = axis_angle_from_matrix(r6_at.transpose(-1, -2) @ root_rotation_from_positions(state[where][:, None],
                                                                                        kept)[:, 0])
    angle = torch.rad2deg(delta.norm(dim=-1, keepdim=True))
    weight = collapsed[where] * ((angle - ROOT_AGREE_DEG) / (ROOT_TRUST_DEG - ROOT_AGREE_DEG)).clamp(0.0, 1.0)
    if not bool((weight > 0).any()):
        return rotations
    root = r6.clone()
    root[where] = r6_at @ matrix_from_axis_angle(weight * delta)
    return torch.cat([root[..., None, :, :], rotations[..., 1:, :, :]], dim=-3)


def motion_from_pose_state(state: torch.Tensor, fps: float,
                           offsets: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """(..., F, 336) -> local rotations (..., F, 22, 3, 3) and root path (..., F, 3).
    With the skeleton's (..., 22, 3) ``offsets``, the root rotation is reconciled with
    the position channel (see the module docstring).

    Differentiable: guidance back-propagates through it.
    """
    rotations = rotations_from_pose_state(state)
    if offsets is not None:
        rotations = reconcile_root_rotation(rotations, state, offsets)
    return rotations, root_path_from_pose_state(state, fps)


def joint_positions_from_pose_state(state: torch.Tensor) -> torch.Tensor:
    """(..., F, 336) -> (..., F, 22, 3), the position channel as it stands."""
    return state[..., LAYOUT.positions].reshape(state.shape[:-1] + (NUM_JOINTS, 3))
