"""The generation path's finishing: a sit settled on its seat (``seat.py``), then the
feet (``feet.py``: soles on the floor, planted feet held by leg IK). The path runs it on
every candidate; the add-on runs it on the candidate it keys (Clean Up Feet)."""

from __future__ import annotations

import numpy as np

from core.generate.feet import FinishedFeet, finish_feet
from core.generate.seat import seat_lift
from core.motion.motion import Motion


def finish_motion(motion: Motion, action: str, vertices: np.ndarray, faces: np.ndarray) -> FinishedFeet:
    """motion: world frame (any frame rate); vertices (V, 3) world, faces (T, 3): the object."""
    if action != "sit":
        return finish_feet(motion)
    lift = seat_lift(motion, vertices, faces)
    out = finish_feet(motion, pelvis_lift=lift)
    # the legs' IK turns the thighs, which can dip into the seat's front edge: once more
    more = seat_lift(out.motion, vertices, faces)
    return finish_feet(motion, pelvis_lift=lift + more) if more.max() > 0 else out
