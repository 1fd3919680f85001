"""Foot-contact clean-up applied when a motion is keyed ("Clean Up Feet"): numpy only.

A generated motion's legs and root path are predicted separately, so a planted foot
often slides over the floor (foot skating). We find the frames where each foot is
planted and, over each planted span, hold its toe still by bending the leg: a two-bone
IK of thigh and shin (hip fixed, knee kept in its own bending plane) moves the ankle by
the toe's slide, and the foot keeps its world orientation. The pelvis path and every
other joint stay as generated, so where the body goes, and how it meets the object, is
unchanged.

Rules the correction keeps:

* the final frame is never changed (it is the seat / lift contact the model aimed for):
  a span that reaches the last frame is pinned where the foot ends, and the last frame
  is left out of every blend; the first frame likewise (where the character stands);
* the pin is faded in before and out after each span (over ``fade_s``, while the foot
  is in the air and moving anyway), so the leg never jumps;
* only the horizontal slide is removed; heights stay as generated.

Planted detection (per foot, with hysteresis, so a sliding foot counts as planted and
a foot lifting for one frame does not split a span): a foot becomes planted when its
toe or ankle is within ``enter_height`` of its own lowest level and the toe's
horizontal speed is under ``enter_speed``; it stays planted while the height is under
``exit_height`` and the speed under ``exit_speed``. Heights are measured from each
joint's own low level (a low percentile over the motion), so the floor need not be at
z = 0 and the ankle's height above the sole does not matter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .joints import JOINT_INDEX

# (toe, ankle) joint indices of each foot: left, right.
FEET = ((JOINT_INDEX["left_foot"], JOINT_INDEX["left_ankle"]),
        (JOINT_INDEX["right_foot"], JOINT_INDEX["right_ankle"]))


@dataclass(frozen=True)
class ContactConfig:
    """Thresholds of the planted detection (metres, metres per second, seconds)."""

    enter_height: float = 0.03
    exit_height: float = 0.05
    # Generated sliding reaches ~1-2 cm/frame (0.3-0.6 m/s); a swinging foot moves at
    # 2-4 m/s, so a high entry speed still separates the two.
    enter_speed: float = 0.6
    exit_speed: float = 0.9
    min_span_s: float = 0.1
    fade_s: float = 0.1
    floor_percentile: float = 5.0


def horizontal_speed(points: np.ndarray, fps: float) -> np.ndarray:
    """(F, 3) positions -> (F,) horizontal speed in m/s (central differences)."""
    if len(points) < 2:
        return np.zeros(len(points))
    return np.linalg.norm(np.gradient(points[:, :2], axis=0), axis=-1) * fps


def planted_mask(height: np.ndarray, speed: np.ndarray, fps: float,
                 config: ContactConfig = ContactConfig()) -> np.ndarray:
    """(F,) bool: planted frames of one foot, from its height above its low level (F,)
    and its horizontal speed (F,), with hysteresis and short spans dropped."""
    planted = np.zeros(len(height), dtype=bool)
    on = False
    for t in range(len(height)):
        if on:
            on = height[t] < config.exit_height and speed[t] < config.exit_speed
        else:
            on = height[t] < config.enter_height and speed[t] < config.enter_speed
        planted[t] = on
    min_len = max(1, int(round(config.min_span_s * fps)))
    for a, b in spans(planted):
        if b - a < min_len:
            planted[a:b] = False
    return planted


def spans(mask: np.ndarray) -> list[tuple[int, int]]:
    """(F,) bool -> [(start, stop)] of the runs of True (stop exclusive)."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def foot_contacts(joints: np.ndarray, fps: float, config: ContactConfig = ContactConfig()) -> np.ndarray:
    """(F, 22, 3) world joints -> (F, 2) bool planted frames of the left and right foot."""
    joints = np.asarray(joints, dtype=np.float64)
    out = np.zeros((joints.shape[0], 2), dtype=bool)
    for k, (toe, ankle) in enumerate(FEET):
        z_toe, z_ankle = joints[:, toe, 2], joints[:, ankle, 2]
        height = np.minimum(z_toe - np.percentile(z_toe, config.floor_percentile),
                            z_ankle - np.percentile(z_ankle, config.floor_percentile))
        out[:, k] = planted_mask(height, horizontal_speed(joints[:, toe], fps), fps, config)
    return out


def _fade(n: int) -> np.ndarray:
    """(n,) weights falling linearly from nearly 1 to nearly 0 (never reaching either)."""
    return 1.0 - np.arange(1, n + 1) / (n + 1)


def toe_shifts(joints: np.ndarray, contacts: np.ndarray, fps: float,
               config: ContactConfig = ContactConfig()) -> np.ndarray:
    """(F, 2, 3) horizontal displacement (z = 0) that holds each planted toe still: over
    a span, the anchor minus where the toe is; faded out around the span; exactly zero
    on the first and last frame.

    joints: (F, 22, 3) world joints; contacts: (F, 2) planted frames (left, right)."""
    frames = joints.shape[0]
    shifts = np.zeros((frames, 2, 3))
    fade = int(round(config.fade_s * fps))
    for k, (toe, _) in enumerate(FEET):
        xy = joints[:, toe, :2]
        for a, b in spans(contacts[:, k]):
            if b == frames:      # reaches the end: pin where the foot ends (last frame unchanged)
                anchor = xy[-1]
            elif a == 0:         # starts the motion: pin where the character stands
                anchor = xy[0]
            else:                # the mean position: the smallest leg adjustments
                anchor = xy[a:b].mean(0)
            shifts[a:b, k, :2] += anchor - xy[a:b]
            # Fades stop short of the first and last frame, which stay untouched.
            n_out = max(0, min(fade, frames - 1 - b))
            shifts[b:b + n_out, k, :2] += _fade(n_out)[:, None] * shifts[b - 1, k, :2]
            n_in = max(0, min(fade, a - 1))
            shifts[a - n_in:a, k, :2] += _fade(n_in)[::-1, None] * shifts[a, k, :2]
    shifts[0] = shifts[-1] = 0.0
    return shifts


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _plane_frame(along: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(N, 3, 3) orthonormal frames with columns (along, normal x along, normal)."""
    x = _unit(along)
    z = _unit(normal)
    return np.stack([x, np.cross(z, x), z], axis=-1)


def two_bone_ik(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, target: np.ndarray,
                pole_hint: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bend a leg so its ankle reaches ``target`` (as near as the leg's length allows).

    All inputs (N, 3) world positions; ``pole_hint`` (N, 3) is the knee's forward
    direction, used only where the leg is straight. The hip stays; the knee stays in the
    leg's bending plane (turned about the hip-target line only as far as needed).
    Returns (knee', ankle', R_thigh, R_shin): new positions (N, 3) and the world
    rotations (N, 3, 3) to apply on top of the thigh's and the shin's.
    """
    l1 = np.linalg.norm(knee - hip, axis=-1)
    l2 = np.linalg.norm(ankle - knee, axis=-1)
    # The bending direction: the knee's offset from the hip-ankle line.
    line = _unit(ankle - hip)
    pole = (knee - hip) - np.sum((knee - hip) * line, -1, keepdims=True) * line
    straight = np.linalg.norm(pole, axis=-1) < 1e-4
    pole[straight] = pole_hint[straight]
    to_target = target - hip
    d = np.clip(np.linalg.norm(to_target, axis=-1), np.abs(l1 - l2) + 1e-6, (l1 + l2) * 0.9999)
    u = _unit(to_target)
    p = _unit(pole - np.sum(pole * u, -1, keepdims=True) * u)
    cos_a = np.clip((l1 ** 2 + d ** 2 - l2 ** 2) / (2 * l1 * d), -1.0, 1.0)
    new_knee = hip + l1[:, None] * (cos_a[:, None] * u + np.sqrt(1 - cos_a ** 2)[:, None] * p)
    new_ankle = hip + d[:, None] * u
    old_normal = np.cross(ankle - hip, pole)
    flat = np.linalg.norm(old_normal, axis=-1) < 1e-9  # the hint lies along the leg too
    old_normal[flat] = np.cross(line[flat], [1.0, 0.0, 0.0])
    new_normal = np.cross(u, p)
    r_thigh = _plane_frame(new_knee - hip, new_normal) @ np.swapaxes(_plane_frame(knee - hip, old_normal), -1, -2)
    r_shin = _plane_frame(new_ankle - new_knee, new_normal) @ np.swapaxes(
        _plane_frame(ankle - knee, old_normal), -1, -2)
    return new_knee, new_ankle, r_thigh, r_shin


# (hip, knee, ankle, toe) of each leg: left, right.
LEGS = tuple(tuple(JOINT_INDEX[f"{side}_{j}"] for j in ("hip", "knee", "ankle", "foot"))
             for side in ("left", "right"))
KNEE_FORWARD = np.array([0.0, 1.0, 0.0])  # our T-pose faces +Y: a knee bends that way


@dataclass(frozen=True)
class PinnedFeet:
    joints: np.ndarray      # (F, 22, 3) world joints after the clean-up
    world_rot: np.ndarray   # (F, 22, 3, 3) world joint rotations after the clean-up
    contacts: np.ndarray    # (F, 2) planted frames (left, right)
    shifts: np.ndarray      # (F, 2, 3) wanted toe displacement per foot


def pin_feet(joints: np.ndarray, world_rot: np.ndarray, fps: float, contacts: np.ndarray | None = None,
             config: ContactConfig = ContactConfig()) -> PinnedFeet:
    """Hold planted toes still by leg IK (see the module docstring).

    joints: (F, 22, 3) world joint positions of the character as it will be keyed.
    world_rot: (F, 22, 3, 3) world joint rotations relative to the T-pose (the thigh is
    the hip joint's, the shin the knee's). Frames a foot needs no shift keep their exact
    rotations, so the first and last frame come back bit for bit.
    """
    joints = np.array(joints, dtype=np.float64)
    world_rot = np.array(world_rot, dtype=np.float64)
    if joints.shape[0] < 3:
        empty = np.zeros((joints.shape[0], 2), dtype=bool)
        return PinnedFeet(joints, world_rot, empty, np.zeros((joints.shape[0], 2, 3)))
    contacts = foot_contacts(joints, fps, config) if contacts is None else np.asarray(contacts, dtype=bool)
    shifts = toe_shifts(joints, contacts, fps, config)
    for k, (hip, knee, ankle, toe) in enumerate(LEGS):
        f = np.flatnonzero(np.any(shifts[:, k] != 0.0, axis=-1))
        if len(f) == 0:
            continue
        pole_hint = np.einsum("fij,j->fi", world_rot[f, knee], KNEE_FORWARD)
        new_knee, new_ankle, r_thigh, r_shin = two_bone_ik(
            joints[f, hip], joints[f, knee], joints[f, ankle], joints[f, ankle] + shifts[f, k], pole_hint)
        moved = new_ankle - joints[f, ankle]
        world_rot[f, hip] = r_thigh @ world_rot[f, hip]
        world_rot[f, knee] = r_shin @ world_rot[f, knee]
        joints[f, knee] = new_knee
        joints[f, ankle] = new_ankle
        joints[f, toe] = joints[f, toe] + moved  # the foot keeps its orientation
    return PinnedFeet(joints, world_rot, contacts, shifts)


def planted_slide_cm_per_frame(joints: np.ndarray, contacts: np.ndarray, fps: float) -> float:
    """Mean horizontal slide of the planted toes, centimetres per frame at 30 fps.

    joints: (F, 22, 3); contacts: (F, 2) planted frames (a step counts when the foot is
    planted on both of its frames)."""
    joints = np.asarray(joints, dtype=np.float64)
    total, count = 0.0, 0
    for k, (toe, _) in enumerate(FEET):
        step = np.linalg.norm(np.diff(joints[:, toe, :2], axis=0), axis=-1)
        both = contacts[1:, k] & contacts[:-1, k]
        total += float(step[both].sum())
        count += int(both.sum())
    return 100.0 * total / max(1, count) * (fps / 30.0)
