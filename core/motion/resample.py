"""Changing a motion's frame rate: slerp for rotations, linear for the root."""

from __future__ import annotations

import numpy as np

from core.errors import MotionFormatError
from core.motion.motion import Motion
from core.rotations import quat_slerp

# No motion anyone animates lasts longer: a file that asks for more (a BVH "Frame Time:
# 1e9") would ask for terabytes here.
MAX_RESAMPLED_FRAMES = 1_000_000  # 9 hours at 30 fps


def resample(motion: Motion, fps: float) -> Motion:
    """Resample to ``fps`` over the same time span [0, duration].

    Output frame k lies at time k / fps; frames past the last input instant are not
    produced. Rotations are slerped between the two neighbouring input frames (short way),
    the root translation is interpolated linearly, so instants shared by both rates keep
    their poses exactly.
    """
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if abs(fps - motion.fps) < 1e-9:
        return motion
    seconds = motion.duration
    if not np.isfinite(seconds) or seconds * fps + 1 > MAX_RESAMPLED_FRAMES:
        raise MotionFormatError(
            f"the motion lasts {seconds:.3g} s ({motion.num_frames} frames at {motion.fps:g} fps): at {fps:g} fps that is "
            f"over {MAX_RESAMPLED_FRAMES:,} frames. Is its frame time (the BVH 'Frame Time') right?")
    count = int(np.floor(seconds * fps + 1e-6)) + 1
    return sample_at(motion, np.arange(count) / fps * motion.fps, fps)


def resampled_frame_count(motion: Motion, fps: float) -> int:
    """How many frames :func:`resample` makes of ``motion`` at ``fps``."""
    if abs(fps - motion.fps) < 1e-9:
        return motion.num_frames
    return int(np.floor(motion.duration * fps + 1e-6)) + 1


def sample_at(motion: Motion, source: np.ndarray, fps: float) -> Motion:
    """The motion at fractional source frames ``source`` (K,), as a motion of K frames at
    ``fps``: rotations slerped between the two neighbouring frames (short way), the root
    interpolated linearly; a whole source frame keeps its pose exactly."""
    source = np.asarray(source, dtype=np.float64)
    if source.ndim != 1 or not len(source) or not np.isfinite(source).all():
        raise MotionFormatError("resampling needs one or more finite source instants")
    lower = np.clip(np.floor(source + 1e-9).astype(np.int64), 0, motion.num_frames - 1)
    upper = np.minimum(lower + 1, motion.num_frames - 1)
    frac = np.clip(source - lower, 0.0, 1.0)
    frac[np.abs(frac) < 1e-9] = 0.0
    q0 = motion.rotations[lower]
    q1 = motion.rotations[upper]
    rotations = quat_slerp(q0, q1, np.broadcast_to(frac[:, None], q0.shape[:2]).copy())
    trans0 = motion.root_translation[lower]
    trans1 = motion.root_translation[upper]
    translation = trans0 + (trans1 - trans0) * frac[:, None]
    return Motion(rotations, translation, motion.skeleton, fps)
