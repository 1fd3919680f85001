"""Holding the feet on another skeleton: a motion keyed onto a character whose bones are
not the motion's own keeps its planted feet still.

The finishing (``feet.py``) holds a planted toe exactly still on the motion's skeleton.
Keyed onto a character, the same joint rotations drive bones of other lengths, so the
character's toe drifts while the body moves over it (measured on the default NIFTY
character, 2026-12-18: 1-5 mm per frame over planted spans, the whole of the keyed
foot skating that was left). Here the character's legs are bent by the same two-bone IK
(``feet.two_bone_ik``) so that over every span where the motion's toe stands still the
character's toe stands still too (horizontally, where it stands on average: its own
placement kept, the drift taken out), faded in and out over ``fade_s`` around each still span; the foot keeps its world
orientation, nothing above the hips changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from core.generate.feet import KNEE_FORWARD, LEGS, _fade, local_from_world, spans, two_bone_ik
from core.motion.motion import Motion
from core.rotations import quat_from_matrix
from core.skeleton import forward_kinematics


@dataclass(frozen=True)
class HoldConfig:
    still_speed: float = 0.03   # m/s: a toe slower than this (3D) stands (the finishing's holds: 0)
    min_span_s: float = 0.1
    fade_s: float = 0.1


def still_frames(toe: np.ndarray, fps: float, config: HoldConfig = HoldConfig()) -> np.ndarray:
    """(F, 3) toe positions -> (F,) bool: the toe stands (3D speed under ``still_speed``,
    spans of at least ``min_span_s``)."""
    if len(toe) < 2:
        return np.zeros(len(toe), dtype=bool)
    still = np.linalg.norm(np.gradient(toe, axis=0), axis=-1) * fps < config.still_speed
    min_len = max(1, int(round(config.min_span_s * fps)))
    for a, b in spans(still):
        if b - a < min_len:
            still[a:b] = False
    return still


def hold_feet_on(motion: Motion, offsets: np.ndarray, root: np.ndarray,
                 config: HoldConfig = HoldConfig()) -> tuple[Motion, np.ndarray]:
    """``motion`` with its legs bent so that, posed on ``offsets`` (22, 3: the
    character's bones) at the pelvis path ``root`` (F, 3), each toe stands still
    (horizontally) wherever the motion's own toe stands; and those still frames (F, 2).
    Over a still span the character's toe is held where it is on average (where the
    motion ends, for a span that reaches the end; where it starts, for one that starts
    it), so the character's own foot placement stays and only the drift goes. The
    returned motion keeps the motion's skeleton and root path; every joint but the
    thighs and shins keeps its world rotation."""
    from core.generate.feet import span_anchor

    fps = motion.fps
    own, _ = motion.forward_kinematics()
    local = torch.from_numpy(motion.rotation_matrices())
    joints, world = forward_kinematics(local, torch.from_numpy(np.array(root, np.float64)),
                                       torch.from_numpy(np.array(offsets, np.float64)))
    joints, world = joints.numpy(), world.numpy().copy()
    frames = motion.num_frames
    fade = int(round(config.fade_s * fps))
    contacts = np.zeros((frames, 2), dtype=bool)
    for k, (hip, knee, ankle, toe) in enumerate(LEGS):
        contacts[:, k] = still_frames(own[:, toe], fps, config)
        xy = joints[:, toe, :2]
        shift = np.zeros((frames, 3))
        held = []
        for a, b in spans(contacts[:, k]):
            span = span_anchor(xy, a, b) - xy[a:b]
            held.append((a, b, span))
            n_out = max(0, min(fade, frames - b))
            shift[b:b + n_out, :2] += _fade(n_out)[:, None] * span[-1]
            n_in = max(0, min(fade, a))
            shift[a - n_in:a, :2] += _fade(n_in)[::-1, None] * span[0]
        for a, b, span in held:
            shift[a:b, :2] = span
        f = np.flatnonzero(np.any(np.abs(shift) > 1e-9, axis=-1))
        if len(f) == 0:
            continue
        pole_hint = np.einsum("fij,j->fi", world[f, knee], KNEE_FORWARD)
        _, _, r_thigh, r_shin = two_bone_ik(joints[f, hip], joints[f, knee], joints[f, ankle],
                                            joints[f, ankle] + shift[f], pole_hint)
        world[f, hip] = r_thigh @ world[f, hip]
        world[f, knee] = r_shin @ world[f, knee]
    if not contacts.any():
        return motion, contacts
    return Motion(quat_from_matrix(local_from_world(world)), motion.root_translation, motion.skeleton, fps), contacts
