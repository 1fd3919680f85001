"""N_A: how many leading frames of a motion are the approach, per action.

The paper measures penetration "during the approach": the frames before the person
starts to interact with the object, where any contact means walking through it. Our
motions end in the interaction pose (a 150-frame motion's last frame is the anchor), so
the approach is everything before the interaction's own duration:

    N_A = num_frames - ceil(D_action * fps),

with D_action the time the interaction takes from its onset to the anchor pose,
measured on real CMU captures (``interaction_duration``; the median over clips):

* sit: onset = the last frame at which the pelvis is still within 3 cm of its standing
  height; anchor = the first frame the pelvis is within 2 cm of its seated height.
* lift: onset = the last frame at which the head is still within 5 cm of its standing
  height; anchor = the hands' lowest point (mean height of both wrists): first contact
  before lifting.

``python -m core mocap --approach-durations [--mocap-dir DIR]`` measures D on the shared CMU clips and
prints the figures that ``INTERACTION_SECONDS`` records. A pelvis drop of 8 cm counts
as sitting (high stools lower it by only ~10 cm); a head drop of 15 cm as lifting.
"""

from __future__ import annotations

import math

import numpy as np

from core.errors import InputError
from core.skeleton import JOINT_INDEX

ACTIONS = ("sit", "lift")

# Median interaction durations, seconds, measured by ``python -m core mocap --approach-durations`` on
# shared/mocap/cmu: sit 24 of 30 clips (quartiles 0.70-1.30 s), lift 47 of 54 clips
# (quartiles 0.47-1.47 s); the other clips start already down or show no clear drop.
# With 150 frames at 30 fps: N_A = 120 (sit) and 124 (lift).
INTERACTION_SECONDS = {"sit": 29.5 / 30.0, "lift": 26.0 / 30.0}  # medians: 29.5 and 26 frames

_SIT_STAND_TOL = 0.03
_SIT_SETTLE_TOL = 0.02
_SIT_MIN_DROP = 0.08  # a high stool lowers the pelvis by only ~10 cm
_LIFT_STAND_TOL = 0.05
_LIFT_MIN_DROP = 0.15
_SETTLE_WINDOW_S = 3.0


def check_action(action: str) -> str:
    if action not in ACTIONS:
        raise InputError(f"unknown action {action!r}: choose one of {', '.join(ACTIONS)}")
    return action


def approach_frames(action: str, num_frames: int = 150, fps: float = 30.0) -> int:
    """N_A for a motion of ``num_frames`` at ``fps`` that ends in the ``action``'s anchor pose."""
    check_action(action)
    # (1e-9: 26 frames measured at 30 fps must stay 26 frames, not round up to 27)
    return max(int(num_frames - math.ceil(INTERACTION_SECONDS[action] * fps - 1e-9)), 0)


def interaction_duration(joints: np.ndarray, fps: float, action: str) -> float | None:
    """Seconds from the first interaction's onset to its anchor pose in one captured clip.

    The interaction is found where the pelvis (sit) or the head (lift) first falls
    below the middle of its standing-to-lowest range after a standing frame; the onset
    is the last standing frame before that, the anchor the settled seat (sit: the first
    frame within 2 cm of the lowest pelvis height of the next 3 s) or the hands' lowest
    point in the next 3 s (lift).

    Args:
        joints: (F, 22, 3) world joint positions, floor at z = 0.
        fps: frame rate.
        action: "sit" or "lift".

    Returns:
        The duration, or None when the clip shows no such interaction (no drop of 15 cm,
        or the clip starts already down).
    """
    check_action(action)
    joints = np.asarray(joints, dtype=np.float64)
    tracked = joints[:, JOINT_INDEX["pelvis" if action == "sit" else "head"], 2]
    stand, low = float(np.percentile(tracked, 95)), float(tracked.min())
    if stand - low < (_SIT_MIN_DROP if action == "sit" else _LIFT_MIN_DROP):
        return None
    tol = _SIT_STAND_TOL if action == "sit" else _LIFT_STAND_TOL
    standing = tracked >= stand - tol
    down = tracked < 0.5 * (stand + low)
    seen_standing = np.maximum.accumulate(standing)
    crossings = np.flatnonzero(down & seen_standing)
    if len(crossings) == 0:
        return None
    crossing = int(crossings[0])
    onset = int(np.flatnonzero(standing[:crossing])[-1])
    window = slice(crossing, min(crossing + int(round(_SETTLE_WINDOW_S * fps)), len(tracked)))
    if action == "sit":
        z = tracked[window]
        anchor = crossing + int(np.flatnonzero(z <= z.min() + _SIT_SETTLE_TOL)[0])
    else:
        hands = 0.5 * (joints[window, JOINT_INDEX["left_wrist"], 2] + joints[window, JOINT_INDEX["right_wrist"], 2])
        anchor = crossing + int(np.argmin(hands))
    return (anchor - onset) / fps


def measure_interaction_seconds(motions, action: str) -> tuple[float, int]:
    """Median interaction duration over clips (``Motion`` objects) and how many counted."""
    durations = [interaction_duration(m.joints(), m.fps, action) for m in motions]
    durations = [d for d in durations if d is not None]
    if not durations:
        raise InputError(f"no clip shows a {action} interaction")
    return float(np.median(durations)), len(durations)


def print_approach_durations(dataset) -> None:
    """Print, per action, the clips' median interaction duration and the N_A it gives."""
    for action in ACTIONS:
        clips = dataset.by_category(action)
        durations = [interaction_duration(c.motion.joints(), c.motion.fps, action) for c in clips]
        found = np.array([d for d in durations if d is not None])
        print(f"{action}: {len(found)}/{len(clips)} clips, duration median {np.median(found):.4f} s "
              f"({np.median(found) * 30:.1f} frames at 30 fps), quartiles {np.percentile(found, 25):.2f}-"
              f"{np.percentile(found, 75):.2f} s -> N_A = {150 - math.ceil(np.median(found) * 30 - 1e-9)} of 150 frames")
