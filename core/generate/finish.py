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
    lift = seat_lift(motion, vertices, faces) if action == "sit" else None
    return finish_feet(motion, pelvis_lift=lift)
