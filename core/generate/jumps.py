"""Ranking the candidates by their fastest moment: a candidate that jumps loses.

With a few sampler steps the guidance can move the last patches of a motion onto the
seat or the box without the frames before them following: measured on a library sit
(2026-12-18), the whole body 30 cm from one frame to the next (the mean over the joints),
then still. Smoothing (``smooth.py``) turns that into a few frames of sliding that can
go through the object, and the approach's collision ranking (``collision.py``: inner
capsules) need not see it. Captured people do not move like that: over 97 CMU clips
(walking, sitting down, picking up, at 30 fps) the fastest frame of a clip moves the
joints by 3.8 cm on the median clip, 11 cm at the 95th percentile.

The penalty is ``weight x excess^2``, the excess (m per frame at 30 fps) of the largest
mean-over-joints frame-to-frame move over ``limit_m_s / 30``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from core.motion.motion import Motion, kinematics_together

REFERENCE_FPS = 30.0


def fastest_move(motion: Motion) -> float:
    """The largest mean-over-joints move from one frame to the next, in metres per
    1/30 s (motions at other frame rates are scaled to it)."""
    joints = motion.joints()
    if len(joints) < 2:
        return 0.0
    step = np.linalg.norm(np.diff(joints, axis=0), axis=-1).mean(-1)   # (F-1,)
    return float(step.max()) * motion.fps / REFERENCE_FPS


def jump_penalty(motions: Sequence[Motion], weight: float, limit_m_s: float) -> np.ndarray:
    """(B,) ``weight x excess^2`` per candidate (see the module docstring); zeros when
    ``weight`` is 0. Candidates of one skeleton and length are posed together."""
    if weight <= 0:
        return np.zeros(len(motions))
    limit = limit_m_s / REFERENCE_FPS
    return np.array([weight * max(0.0, move - limit) ** 2 for move in fastest_moves(motions)])


def fastest_moves(motions: Sequence[Motion]) -> list[float]:
    """:func:`fastest_move` of each motion; the motions' forward kinematics in one batch
    (``kinematics_together``: kept for the ranking's other parts and the finishing)."""
    motions = list(motions)
    kinematics_together(motions)
    return [fastest_move(m) for m in motions]
