"""The generation path's finishing: the feet (``feet.py``: soles on the floor, planted
feet held by leg IK), and where asked a sit settled on its seat first (``seat.py``). The
path runs it on every candidate; the add-on runs it on the candidate it keys (Clean Up
Feet).

Seat settling is off by default (``GenerationSettings.settle_seat``): measured on 30
library sit scenes keyed onto the default character, it lifts the final pelvis from a
median 2.4 cm below the seat's top to 7.7 cm above it (real seated CMU anchors: 8-28 cm,
median 17), but the last-frame body then touches the seat (D2O <= 2 cm) in 70% of the
scenes instead of 83%: where the guided pose sinks in, it does not rest where lifting
puts it. Reaching must not suffer, so it waits for a better seat pose (issue 15)."""

from __future__ import annotations

import numpy as np

from core.generate.feet import FinishedFeet, finish_feet, sole_depth  # noqa: F401  (sole_depth: the add-on's keying)
from core.generate.seat import seat_lift
from core.motion.motion import Motion


def finish_motion(motion: Motion, action: str, vertices: np.ndarray, faces: np.ndarray,
                  settle_seat: bool = True) -> FinishedFeet:
    """motion: world frame (any frame rate); vertices (V, 3) world, faces (T, 3): the object."""
    if action != "sit" or not settle_seat:
        return finish_feet(motion)
    return finish_feet(motion, pelvis_lift=seat_lift(motion, vertices, faces))
