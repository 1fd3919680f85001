"""Foot locking for blended transitions: planted feet stay planted.

A transition blends a branch's current pose into a real clip by decaying rotation and
height offsets (``ReverseMotionMatching.emit``). Left alone, that decay slides a foot
that stands on the floor in both poses from where the clip put it to where the branch
has it. Here each foot follows the clip's own foot plus an offset (the branch's foot
minus the clip's foot at the junction) that is *held* while the clip's foot is in
contact and decays only over the frames it is in the air (a contact-aware
inertialization), so a planted foot moves exactly as the real one did: not at all.
The offset is let go only while the clip's toe is clear of the floor (above
``CONTACT_HEIGHT``): a foot lifting off or touching down is low and fast, and a slide
there shows (and counts as skating) as much as one of a planted foot.
The foot's orientation gets the same treatment (the clip's, turned by the junction's
orientation offset, held likewise), which puts the ankle where the toe target needs it;
the legs reach those targets by two-bone analytic IK (hip-knee-ankle, the knee bending
in its own plane).

Contacts (``foot_contacts``, the HuMoR / motion-matching rule): a foot is planted in a
frame when its toe is below ``CONTACT_HEIGHT`` and moves slower than ``CONTACT_SPEED``
horizontally.
"""

from __future__ import annotations

import torch

from core.rotations import axis_angle_from_matrix, matrix_from_axis_angle
from core.skeleton import JOINT_INDEX, PARENTS, forward_kinematics

CONTACT_HEIGHT = 0.05      # m, toe height
CONTACT_SPEED = 0.3        # m/s, toe horizontal speed
LEGS = tuple((JOINT_INDEX[f"{s}_hip"], JOINT_INDEX[f"{s}_knee"], JOINT_INDEX[f"{s}_ankle"], JOINT_INDEX[f"{s}_foot"])
             for s in ("left", "right"))


def foot_contacts(joints: torch.Tensor, fps: float = 30.0) -> torch.Tensor:
    """(N, F, 22, 3) -> (N, F, 2) bool: left/right foot planted (toe low and slow)."""
    toes = joints[..., [LEGS[0][3], LEGS[1][3]], :]
    speed = torch.zeros(toes.shape[:-1], dtype=toes.dtype)
    if toes.shape[1] > 1:
        step = (toes[:, 1:, :, :2] - toes[:, :-1, :, :2]).norm(dim=-1) * fps   # (N, F - 1, 2)
        # a frame's speed: the larger of its two steps (the ends: their one step)
        speed[:, 0] = step[:, 0]
        speed[:, -1] = step[:, -1]
        speed[:, 1:-1] = torch.maximum(step[:, :-1], step[:, 1:])
    return (toes[..., 2] < CONTACT_HEIGHT) & (speed < CONTACT_SPEED)


def _min_rotation(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(..., 3) vectors -> (..., 3, 3) the smallest rotation taking a's direction to b's."""
    a = a / a.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    b = b / b.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    axis = torch.cross(a, b, dim=-1)
    s = axis.norm(dim=-1, keepdim=True)
    c = (a * b).sum(-1, keepdim=True)
    angle = torch.atan2(s, c)
    return matrix_from_axis_angle(axis / s.clamp_min(1e-9) * angle)


def _about_axis(axis: torch.Tensor, angle: torch.Tensor) -> torch.Tensor:
    return matrix_from_axis_angle(axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-9) * angle[..., None])


def two_bone_ik(rot: torch.Tensor, root: torch.Tensor, offsets: torch.Tensor, leg: tuple[int, int, int, int],
                ankle_target: torch.Tensor, ankle_orientation: torch.Tensor, active: torch.Tensor) -> torch.Tensor:
    """Local rotations (..., 22, 3, 3) with one leg (hip, knee, ankle, toe joint ids)
    turned so the ankle reaches ``ankle_target`` (..., 3) (as near as the leg allows:
    the knee bends about its own hinge, the hip swings the leg) and the foot takes the
    world orientation ``ankle_orientation`` (..., 3, 3); only where ``active`` (...) is set."""
    hip, knee, ankle, toe = leg
    joints, world = forward_kinematics(rot, root, offsets)
    H, K, A = (joints[..., j, :] for j in leg[:3])
    l1 = (K - H).norm(dim=-1).clamp_min(1e-6)
    l2 = (A - K).norm(dim=-1).clamp_min(1e-6)
    lo, hi = (l1 - l2).abs() + 1e-4, 0.9995 * (l1 + l2)
    d_now = (A - H).norm(dim=-1).clamp(min=lo, max=hi)
    d_new = (ankle_target - H).norm(dim=-1).clamp(min=lo, max=hi)

    def interior(d):
        return torch.acos(((l1 ** 2 + l2 ** 2 - d ** 2) / (2 * l1 * l2)).clamp(-1.0, 1.0))

    # knee: bend about its hinge (the normal of the hip-knee-ankle plane) to the new reach
    axis = torch.cross(K - H, A - K, dim=-1)
    lateral = world[..., 0, :, 0]                                   # pelvis x axis: fallback hinge
    small = axis.norm(dim=-1, keepdim=True) < 1e-5 * l1[..., None] * l2[..., None]
    axis = torch.where(small, lateral, axis)
    d_knee = _about_axis(axis, interior(d_now) - interior(d_new))   # world rotation about the knee
    a_bent = K + (d_knee @ (A - K)[..., None])[..., 0]
    # hip: swing the whole leg so the ankle points at its target
    d_hip = _min_rotation(a_bent - H, ankle_target - H)
    out = rot.clone()
    g_hip_new = d_hip @ world[..., hip, :, :]
    g_knee_new = d_hip @ d_knee @ world[..., knee, :, :]
    out[..., hip, :, :] = world[..., PARENTS[hip], :, :].transpose(-1, -2) @ g_hip_new
    out[..., knee, :, :] = g_hip_new.transpose(-1, -2) @ g_knee_new
    out[..., ankle, :, :] = g_knee_new.transpose(-1, -2) @ ankle_orientation
    m = active[..., None, None, None]
    return torch.where(m, out, rot)


def lock_feet(rot: torch.Tensor, root: torch.Tensor, raw_rot: torch.Tensor, raw_root: torch.Tensor,
              cur_rot: torch.Tensor, cur_root: torch.Tensor, match_rot: torch.Tensor, match_root: torch.Tensor,
              offsets: torch.Tensor, blend_frames: int, tolerance: float = 1e-3) -> tuple[torch.Tensor, torch.Tensor]:
    """Foot-locked local rotations and pelvis path of a blended stretch.

    rot, root (N, F, 22, 3, 3), (N, F, 3): the blended frames (the junction follows the
    last); raw_rot, raw_root: the same frames of the moved clip before blending;
    cur_rot, cur_root (N, 22, 3, 3), (N, 3): the branch pose at the junction;
    match_rot, match_root: the moved clip's pose there (the match frame). Each toe
    follows the clip's toe plus the junction's toe offset, each foot the clip's foot
    orientation turned by the junction's orientation offset; both offsets fade only
    while the clip's toe is off the floor."""
    n, f = rot.shape[:2]
    raw_joints, raw_world = forward_kinematics(raw_rot, raw_root, offsets)
    cur_joints, cur_world = forward_kinematics(cur_rot, cur_root, offsets)
    m_joints, m_world = forward_kinematics(match_rot, match_root, offsets)
    raw_ext = torch.cat([raw_joints, m_joints[:, None]], 1)
    # the offset may change only while the foot is clear of the floor: a planted foot, and
    # one lifting off or touching down (low but fast, still counted as skating), keep it
    low = raw_ext[:, :, [LEGS[0][3], LEGS[1][3]], 2] < CONTACT_HEIGHT  # (N, F + 1, 2)
    air = (~low[:, :f]).float()                                        # frames before the junction
    # fade clock, counted backwards from the junction: frames in the air so far
    clock = torch.flip(torch.cumsum(torch.flip(air, [1]), 1), [1])     # (N, F, 2)
    t = (clock / max(1, blend_frames)).clamp(max=1.0)
    w = 0.5 * (1.0 + torch.cos(torch.pi * t))                          # 1: offset held, 0: the clip's own foot
    # the pelvis follows the held feet (their mean floor offset) once the pose blend has
    # let go of it, so the legs keep the clip's geometry (and reach) under a held offset
    dist = torch.arange(f, 0, -1, dtype=rot.dtype)
    w_pose = 0.5 * (1.0 + torch.cos(torch.pi * (dist / max(1, blend_frames)).clamp(max=1.0)))   # (F,)
    toe_ids = [LEGS[0][3], LEGS[1][3]]
    off_toes = cur_joints[:, toe_ids] - m_joints[:, toe_ids]          # (N, 2, 3)
    follow = (w[..., None] * off_toes[:, None, :, :2]).mean(2)         # (N, F, 2)
    shift = torch.cat([follow * (1.0 - w_pose)[None, :, None], torch.zeros_like(follow[..., :1])], -1)
    root = root + shift
    out = rot
    joints, world = forward_kinematics(rot, root, offsets)
    for side, leg in enumerate(LEGS):
        _, _, ankle, toe = leg
        ws = w[..., side]
        off_t = off_toes[:, side]                                      # (N, 3)
        t_tgt = raw_joints[:, :, toe] + ws[..., None] * off_t[:, None]
        d_orient = axis_angle_from_matrix(cur_world[:, ankle] @ m_world[:, ankle].transpose(-1, -2))  # (N, 3)
        orient = matrix_from_axis_angle(d_orient[:, None] * ws[..., None]) @ raw_world[:, :, ankle]
        toe_off = offsets[toe].to(rot.dtype)
        a_tgt = t_tgt - (orient @ toe_off[:, None])[..., 0]
        miss = torch.maximum((joints[:, :, ankle] - a_tgt).norm(dim=-1), (joints[:, :, toe] - t_tgt).norm(dim=-1))
        active = miss > tolerance
        if bool(active.any()):
            out = two_bone_ik(out, root, offsets, leg, a_tgt, orient, active)
    return out, root
