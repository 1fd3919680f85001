"""Ranking a lift's candidates by its hands: both on the object, from opposite sides.

A lift ends with the hands on the object. The sampler's ranking (the field's energy and
the whole body's contact, ``core.guidance.contact``) is satisfied by any body part that
touches: measured on 9 library lifts x 10 candidates (2026-12-18, the shipped weights),
the kept candidate had both wrists within 5 cm of the object in 2 scenes, while 7 of
the 9 scenes had a candidate that did; the misses hold their hands 6-13 cm off the box.

``hands_penalty`` adds, per candidate, ``weight x sum over the two wrists of
max(0, gap - tolerance)^2`` (the gap: the wrist to the nearest of the object's surface
samples in the last frame), plus the same for ``SAME_SIDE_M`` when the two wrists are on
the same side of the object (their horizontal offsets from the vertical axis through
the object's box centre point the same way) and not together on a handle (within
``HANDLE_M`` of each other, near the top: a suitcase held by its handle). The wrist joint
stands for the hand; the palm is a few centimetres past it. Zeros for a sit.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.spatial

from core.motion.motion import Motion
from core.generate.collision import object_points
from core.skeleton import JOINT_INDEX

WRISTS = (JOINT_INDEX["left_wrist"], JOINT_INDEX["right_wrist"])
POINTS = 3000           # surface samples (2 cm apart on a 60 cm box)
SAME_SIDE_M = 0.05      # wrists on one side score as one wrist this far beyond the tolerance
HANDLE_M = 0.15         # both wrists this close together, this close under the top: a handle


def last_wrists(motions: Sequence[Motion]) -> np.ndarray:
    """(N, 2, 3) the left and right wrist of each motion's last frame (world)."""
    out = np.zeros((len(motions), 2, 3))
    for k, m in enumerate(motions):
        last = Motion(m.rotations[-1:], m.root_translation[-1:], m.skeleton, m.fps)
        out[k] = last.joints()[0, list(WRISTS)]
    return out


def wrist_terms(wrists: np.ndarray, points: np.ndarray, opposite_m2: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2, 3) wrists, (P, 3) object surface samples -> ((N, 2) gaps in m, (N,) True
    where the wrists hold it from opposite sides (their horizontal offsets from the box
    centre multiplying to less than ``-opposite_m2``, m^2) or together on a handle)."""
    gaps = scipy.spatial.cKDTree(points).query(wrists.reshape(-1, 3))[0].reshape(-1, 2)
    lo, hi = points.min(0), points.max(0)
    centre = 0.5 * (lo + hi)
    offset = wrists[:, :, :2] - centre[:2]
    opposite = (offset[:, 0] * offset[:, 1]).sum(-1) < -opposite_m2
    handle = (np.linalg.norm(wrists[:, 0] - wrists[:, 1], axis=-1) <= HANDLE_M) & (
        wrists[:, :, 2].min(-1) >= hi[2] - HANDLE_M)
    return gaps, opposite | handle


def hands_penalty(motions: Sequence[Motion], vertices: np.ndarray, faces: np.ndarray, action: str,
                  weight: float, tolerance: float) -> np.ndarray:
    """(N,) the ranking penalty of each world-frame candidate (module docstring)."""
    out = np.zeros(len(motions))
    if action != "lift" or weight <= 0 or len(motions) == 0 or len(faces) == 0:
        return out
    gaps, held = wrist_terms(last_wrists(motions), object_points(vertices, faces, POINTS))
    excess = np.maximum(gaps - tolerance, 0.0)
    return weight * ((excess ** 2).sum(-1) + np.where(held, 0.0, SAME_SIDE_M ** 2))
