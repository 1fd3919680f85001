"""Which length unit a skeleton is in, read from its height (issue 17: a BVH in metres
read as centimetres made a 1.7 cm character).

A skeleton's height is the vertical span of its rest joints (toes to the head joint, or
to the head's End Site in a BVH): 1.45 m for our template, 1.53 m for the CMU subjects.
People, children to the tallest, span :data:`PLAUSIBLE_HEIGHT_M`; in centimetres or
millimetres the same skeletons read 100 or 1000 times larger, so the three units never
overlap. Inches (35-100) would overlap centimetres, and are not guessed.
"""

from __future__ import annotations

import math

from core.errors import MotionFormatError

PLAUSIBLE_HEIGHT_M = (0.7, 2.5)
#: (name, metres per unit), in the order they are tried.
UNITS = (("metres", 1.0), ("centimetres", 0.01), ("millimetres", 0.001))


class UnitsWarning(UserWarning):
    """A file's unit was not the one its format says: the message says what was assumed."""


def guess_metres_per_unit(height: float, what: str, error: type[Exception] = MotionFormatError) -> tuple[float, str]:
    """(metres per unit, the unit's name) of a skeleton ``height`` units tall; ``error``
    (a NiftyError) naming the height when no unit makes it a person."""
    lo, hi = PLAUSIBLE_HEIGHT_M
    if math.isfinite(height):
        for name, factor in UNITS:
            if lo <= height * factor <= hi:
                return factor, name
    raise error(f"{what}: its skeleton is {height:.4g} units tall, which is no person in metres, centimetres or "
                f"millimetres ({lo:g}-{hi:g} m): is it a human skeleton, and are its offsets right?")
