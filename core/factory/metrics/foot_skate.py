"""Foot skating of the right toe (the paper's definition, after Zhang et al.'s MANN, 2018).

For a toe trajectory p_0 .. p_{F-1} (the joint "right_foot", world frame, floor z = 0):

    d_t = |xy(p_t) - xy(p_{t-1})|          horizontal displacement over step t = 1..F-1
    h_t = (z(p_{t-1}) + z(p_t)) / 2        toe height over that step
    w_t = clip(2 - 2 ** (h_t / H), 0, 1)   H = 2.5 cm: 1 on the floor, 0 at and above H
    skate = 100 * (1 / (F - 1)) * sum_t w_t d_t * (fps / 30)

in centimetres per frame at 30 fps. Only steps with h_t < H weigh (w_t = 0 above H), so a
foot swinging through the air costs nothing and a planted foot that slides costs its full
slide. A toe sliding at constant speed v (m/s) at constant height h scores
100 * v / 30 * clip(2 - 2 ** (h / H), 0, 1).

Choices the paper leaves open, and ours: the height of a step is the mean of its two
frames' heights (so reversing time gives the same score); the mean is over all steps,
not only the weighted ones; motions at other frame rates are scored per 1/30 s so that
numbers compare across rates.

``sole_foot_skating`` (ours, beside it): the same formula with the height of the right
foot's lowest *sole* point (the body skinned) in place of the toe joint's. Our body's toe
joint stands about 3 cm over its sole, above H, so on a motion whose soles rest on the
floor the toe-joint form hardly ever counts a step as planted and reads about 0 whatever
the feet do; the sole form counts the steps where the foot is really on the floor.
"""

from __future__ import annotations

import numpy as np

from core.skeleton import JOINT_INDEX

FOOT_HEIGHT_THRESHOLD_M = 0.025
SKATE_JOINT = "right_foot"
REFERENCE_FPS = 30.0


def skate_weights(heights: np.ndarray, threshold: float = FOOT_HEIGHT_THRESHOLD_M) -> np.ndarray:
    """Per-step weights w = clip(2 - 2^(h / H), 0, 1) for heights (...,) in metres."""
    # (the exponent capped: any height over 2 H already weighs 0, and a far one overflowed)
    exponent = np.minimum(np.asarray(heights, dtype=np.float64) / threshold, 2.0)
    return np.clip(2.0 - np.power(2.0, exponent), 0.0, 1.0)


def foot_skating(
    joints: np.ndarray,
    fps: float = 30.0,
    *,
    joint: str = SKATE_JOINT,
    threshold: float = FOOT_HEIGHT_THRESHOLD_M,
) -> float:
    """Foot skating of one motion, centimetres per frame at 30 fps.

    Args:
        joints: (F, 22, 3) world joint positions, Z up, floor at z = 0.
        fps: the motion's frame rate.
        joint: which joint is the toe (the paper uses the right toe).
        threshold: H, metres.
    """
    joints = np.asarray(joints, dtype=np.float64)
    if joints.shape[0] < 2:
        return 0.0
    toe = joints[:, JOINT_INDEX[joint]]
    return weighted_slide(toe[:, :2], toe[:, 2], fps, threshold)


def weighted_slide(xy: np.ndarray, heights: np.ndarray, fps: float, threshold: float) -> float:
    """(F, 2) horizontal positions, (F,) heights (m) -> the formula's cm per frame at 30 fps."""
    step = np.linalg.norm(np.diff(xy, axis=0), axis=-1)          # (F-1,)
    height = 0.5 * (heights[1:] + heights[:-1])
    return float(100.0 * (skate_weights(height, threshold) * step * (fps / REFERENCE_FPS)).mean())


def sole_foot_skating(
    joints: np.ndarray,
    sole_heights: np.ndarray,
    fps: float = 30.0,
    *,
    joint: str = SKATE_JOINT,
    threshold: float = FOOT_HEIGHT_THRESHOLD_M,
) -> float:
    """The paper's formula weighted by the sole's height: cm per frame at 30 fps.

    Args:
        joints: (F, 22, 3) world joint positions, Z up, floor at z = 0 (the toe joint's
            horizontal travel is the displacement).
        sole_heights: (F,) the height of that foot's lowest sole point per frame, metres.
    """
    joints = np.asarray(joints, dtype=np.float64)
    sole = np.asarray(sole_heights, dtype=np.float64)
    if joints.shape[0] < 2:
        return 0.0
    if sole.shape != (joints.shape[0],):
        raise ValueError(f"sole_heights must be ({joints.shape[0]},), got {sole.shape}")
    return weighted_slide(joints[:, JOINT_INDEX[joint], :2], sole, fps, threshold)
