"""BVH export of a generated motion, through core's one BVH writer
(``core.io.motion_bvh.write_motion_bvh``, which ``python -m core sample --bvh`` uses too):
our 22 joints, Y up as Blender's importer expects, End Sites on the leaves, in metres
unless ``units="cm"``."""

from __future__ import annotations

from .core_access import core


def write_bvh(motion, path: str, fps: float | None = None, units: str = "m",
              duration_s: float | None = None) -> None:
    """Write a core Motion as BVH, resampled to ``fps`` first when given (the scene's
    frame rate: the file then matches the keyed Action frame for frame), made to last
    ``duration_s`` when given (as the Action is: ``core.motion.retime``)."""
    if fps and duration_s is not None:
        motion = core("retime").retime(motion, duration_s, fps)
    elif fps:
        motion = core("resample").resample(motion, fps)
    core("motion_bvh").write_motion_bvh(path, motion, units=units)
