"""A motion made to last a requested duration: the approach is time-stretched, the
interaction at its end keeps its own speed.

The models make 150 frames at 30 fps (5 s). An animator's *Duration* is the length of the
keyed Action: ``round(duration * fps)`` frames at the scene's frame rate. The walk up to
the object is slowed down or sped up to fill it; the last :data:`KEPT_END_S` seconds (the
sit or the lift itself: a median 0.87-0.98 s in the CMU clips) play at their captured
speed, with the rate eased between the two over :data:`BLEND_S` seconds so no joint's
velocity jumps. Time is warped, space is not: the path, the planted feet and the last
pose stay where they were, only when each pose is reached changes.

Between 3 and 8 s (:data:`DURATION_RANGE`) the approach plays at 0.45x-1.8x its speed
(for a 5 s motion): further, a walk reads as a run or as slow motion.
"""

from __future__ import annotations

import math

import numpy as np

from core.errors import InputError
from core.motion.motion import Motion
from core.motion.resample import resample, resampled_frame_count, sample_at

DURATION_RANGE = (3.0, 8.0)   # seconds: the durations a motion may be stretched to
NATURAL_DURATION_S = 5.0      # what the models make (150 frames at 30 fps)
KEPT_END_S = 1.0              # the interaction at the end keeps its speed
BLEND_S = 0.5                 # the rate eases from the approach's to 1 over this long


def check_duration(seconds) -> float:
    """``seconds`` as a float, or InputError naming the range."""
    lo, hi = DURATION_RANGE
    try:
        value = float(seconds)
    except (TypeError, ValueError):
        raise InputError(f"the duration must be a number of seconds between {lo:g} and {hi:g}, got {seconds!r}") \
            from None
    if not math.isfinite(value) or not lo <= value <= hi:
        raise InputError(f"the duration must be between {lo:g} and {hi:g} s (the models make "
                         f"{NATURAL_DURATION_S:g} s; the approach is slowed or sped up to fit), got {value:g}")
    return value


def frame_count(seconds: float, fps: float) -> int:
    """Frames of a motion ``seconds`` long at ``fps`` (each frame lasts 1 / fps)."""
    return max(2, int(round(float(seconds) * float(fps))))


def time_warp(source_seconds: float, target_seconds: float, kept_end: float = KEPT_END_S,
              blend: float = BLEND_S, samples: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    """The warp as (source instants (S,), output instants (S,)), both increasing from 0 to
    ``source_seconds`` and ``target_seconds``: the output advances ``a`` seconds per source
    second before the kept end, 1 during it, eased between with a smoothstep. Where the
    motion is too short to keep an end (or the target too short to fit it) the whole
    motion is stretched evenly."""
    u = np.linspace(0.0, source_seconds, samples)
    end = source_seconds - kept_end
    if end - blend > 0:
        b = np.clip((u - (end - blend)) / blend, 0.0, 1.0)
        b = b * b * (3 - 2 * b)  # 0 before the blend, 1 from the kept end on
    else:
        b = np.zeros_like(u)
    du = np.diff(u)
    mid = (b[1:] + b[:-1]) / 2
    approach = float(((1 - mid) * du).sum())   # source seconds that scale with a
    kept = float((mid * du).sum())             # source seconds that keep their speed
    a = (target_seconds - kept) / approach if approach > 0 else 0.0
    if a <= 0.05:  # the kept end alone is longer than the target: stretch it all evenly
        b, mid, a = np.zeros_like(u), np.zeros(len(du)), target_seconds / source_seconds
    rate = a * (1 - mid) + mid
    t = np.concatenate([[0.0], np.cumsum(rate * du)])
    t *= target_seconds / t[-1]  # exact at the end (the sums' rounding)
    return u, t


def retime(motion: Motion, seconds: float, fps: float) -> Motion:
    """``motion`` as ``frame_count(seconds, fps)`` frames at ``fps``: the approach
    time-stretched, the last second at its own speed (see the module docstring). Where
    that is what a plain resampling to ``fps`` gives, it is that resampling, pose for pose
    (a 5 s motion at its natural length)."""
    seconds = check_duration(seconds)
    count = frame_count(seconds, fps)
    if count == resampled_frame_count(motion, fps):
        return resample(motion, fps)
    source_s = motion.duration
    target_s = (count - 1) / fps
    u, t = time_warp(source_s, target_s)
    out_times = np.arange(count) / fps
    source = np.interp(out_times, t, u) * motion.fps
    source[0], source[-1] = 0.0, motion.num_frames - 1  # the first and last poses exactly
    return sample_at(motion, source, fps)
