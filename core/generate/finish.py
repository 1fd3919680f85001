"""The generation path's finishing (on motions the path has already smoothed in time,
``smooth.py``): where the action is a sit, the buttocks put on the
seat's top surface read from the mesh (``seat.py``, ``GenerationSettings.settle_seat``, on
by default), then the feet (``feet.py``: soles on the floor, planted feet held and the
swing foot lifted, by leg IK); a lift's reaching wrists then land on the object
(``grasp.py``, by arm IK). The path runs it on the candidates as they are read; the
add-on runs it on the candidate it keys (Clean Up Feet).

Seat settling was measured off on 2026-12-16 (it then over-lifted: the body it measured
had its buttocks stretched 31.5 cm under the hips, see ``core.body.adapt``); on the
corrected body it keeps reaching at 100% and puts the keyed pelvis 6-8 cm over the seat
(the sit model card, 2026-12-18)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from core.generate.feet import FinishedFeet, finish_feet, sole_depth  # noqa: F401  (sole_depth: the add-on's keying)
from core.generate.grasp import finish_grasp
from core.generate.legs_clear import forward_shift, hold_offsets, leg_offsets, sit_ease, straight_swings
from core.generate.seat import seat_lift
from core.motion.motion import Motion

LEG_ROUNDS = 1   # leg clearance measured and applied at most this often (a second round: armchairs 4.0 -> 3.1 cm for 2x the time)


def finish_motion(motion: Motion, action: str, vertices: np.ndarray, faces: np.ndarray,
                  settle_seat: bool = True) -> FinishedFeet:
    """motion: world frame (any frame rate); vertices (V, 3) world, faces (T, 3): the object."""
    if action == "lift":
        feet = finish_feet(motion)
        return replace(feet, motion=finish_grasp(feet.motion, vertices, faces))
    feet, deep = _finish_sit(motion, vertices, faces, settle_seat)
    # a seat too deep for the legs (a sofa): the sitter moved forward over the sit, and
    # finished again (legs_clear.forward_shift)
    shift = forward_shift(feet.motion, vertices, faces) if settle_seat and deep else None
    if shift is not None:
        root = motion.root_translation.copy()
        root[:, :2] += sit_ease(motion)[:, None] * shift
        feet, _ = _finish_sit(Motion(motion.rotations, root, motion.skeleton, motion.fps), vertices, faces, settle_seat)
    return feet


def _finish_sit(motion: Motion, vertices: np.ndarray, faces: np.ndarray, settle_seat: bool) -> tuple[FinishedFeet, bool]:
    """The sit finished (seat, feet, legs out of a solid base), and whether a leg had lain
    deep inside the object."""
    lift = seat_lift(motion, vertices, faces) if settle_seat else None
    feet = finish_feet(motion, pelvis_lift=lift)
    # the legs out of a solid object (an armchair's base, a sofa's, a yoga ball), measured
    # on the finished legs and the feet's pass run again with the feet moved: on the way in
    # first (a foot planted under the seat's front, a swing whose path curves through the
    # base), then in the last frame
    holds = hold_offsets(feet.motion, feet.contacts, vertices, faces)
    swings = straight_swings(feet.motion, motion, feet.contacts, holds, vertices, faces)
    offsets, deep = (swings if swings is not None else holds), False
    if offsets is not None:
        feet = finish_feet(motion, pelvis_lift=lift, toe_offsets=offsets)
    for _ in range(LEG_ROUNDS):
        placed = leg_offsets(feet.motion, vertices, faces)
        deep = deep or placed.deep
        if placed.offsets is None:
            break
        offsets = placed.offsets if offsets is None else offsets + placed.offsets
        feet = finish_feet(motion, pelvis_lift=lift, toe_offsets=offsets)
    return feet, deep
