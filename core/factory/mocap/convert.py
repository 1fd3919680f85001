"""One BVH file -> the shared motion .npz (30 fps, metres, Z up, floor at z = 0)."""

from __future__ import annotations

import os
from pathlib import Path

from core.factory.mocap.cmu import ClipInfo, MocapClip, load_cmu_clip
from core.motion.motion import save_motion_npz


def convert_bvh_file(source: str | os.PathLike, out: str | os.PathLike) -> MocapClip:
    """Convert a CMU-skeleton BVH file with the same checks as the dataset loader; the
    clip (its ``units``: the file's length unit, read from the skeleton's height)."""
    source = Path(source)
    info = ClipInfo(source.name, source.stem, source.stem.split("_")[0], source.parent.name, "")
    clip = load_cmu_clip(source.parent, info)
    save_motion_npz(out, clip.motion)
    return clip
