"""Motions on our skeleton <-> BVH files that Blender's importer reads as they are.

THE BVH writer of the project: ``python -m core sample/demo --bvh`` and the Blender
add-on's export (batch ``--bvh``) both write through :func:`write_motion_bvh`, so the same
motion gives the same file either way.

Blender's BVH importer (default axes: forward -Z, up Y) maps a file's (x, y, z) to
Blender's (x, -z, y). So we write our Z-up world vector (X, Y, Z) as (X, Z, -Y).

Units: metres by default (``units="m"``): imported with scale 1.0, the motion lands
exactly where ``core`` had it. ``units="cm"`` writes centimetres (the CMU files' and
many rigs' unit; import those with scale 0.01). Every leaf joint (the toes, the head,
the wrists) ends in an End Site, so importers give it a bone with a length.
"""

from __future__ import annotations

import os

import numpy as np

from core.errors import MocapError
from core.io.bvh import BVHMotion, bvh_from_rotations, read_bvh, write_bvh
from core.motion.motion import Motion
from core.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS, Skeleton

# ours (Z up) -> file (Y up, Blender's importer convention)
BVH_FROM_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
# file units: how many file units make a metre
UNITS = {"m": 1.0, "cm": 100.0}

# Leaf joints get an End Site so importers can give them a bone with a length: a tenth
# of the way again along the bone into them (the head: straight up 18 cm).
_LEAVES = tuple(j for j in range(NUM_JOINTS) if j not in PARENTS)


def _scale_of(units: str) -> float:
    try:
        return UNITS[units]
    except KeyError:
        raise ValueError(f"units must be one of {sorted(UNITS)}, got {units!r}") from None


def _scaled(values: np.ndarray, scale: float) -> np.ndarray:
    return values if scale == 1.0 else values * scale


def _end_sites(skeleton: Skeleton, scale: float = 1.0) -> dict[int, np.ndarray]:
    sites = {}
    for j in _LEAVES:
        if JOINT_NAMES[j] == "head":
            tip = np.array([0.0, 0.0, 0.18])
        else:
            tip = 0.3 * skeleton.offsets[j]
        sites[j] = _scaled(BVH_FROM_WORLD @ tip, scale)
    return sites


def bvh_from_motion(motion: Motion, *, units: str = "m") -> BVHMotion:
    """A BVHMotion in ``units`` (metres or centimetres) and Blender-importer axes,
    joints named as ours, End Sites on the leaves."""
    scale = _scale_of(units)
    b = BVH_FROM_WORLD
    local = motion.rotation_matrices()
    local = b @ local @ b.T
    return bvh_from_rotations(
        JOINT_NAMES, PARENTS, _scaled(motion.skeleton.offsets @ b.T, scale), local,
        _scaled(motion.root_translation @ b.T, scale), 1.0 / motion.fps,
        end_sites=_end_sites(motion.skeleton, scale),
    )


def write_motion_bvh(path: str | os.PathLike, motion: Motion, *, units: str = "m") -> None:
    """Write ``motion`` as BVH (metres unless ``units="cm"``; Y up as Blender's importer
    expects; End Sites on the leaves) at the motion's own frame rate."""
    write_bvh(path, bvh_from_motion(motion, units=units))


def read_motion_bvh(path: str | os.PathLike, *, units: str = "m") -> Motion:
    """Read a BVH written by ``write_motion_bvh`` (our joint names; in ``units``) back
    into a Motion (metres)."""
    scale = _scale_of(units)
    bvh = read_bvh(path)
    index = {j.name: i for i, j in enumerate(bvh.joints)}
    missing = [n for n in JOINT_NAMES if n not in index]
    if missing:
        raise MocapError(f"not a NIFTY skeleton BVH: missing joints {missing}")
    order = [index[n] for n in JOINT_NAMES]
    b = BVH_FROM_WORLD
    local = bvh.local_rotations()[:, order]
    local = b.T @ local @ b
    offsets = _scaled(np.array([bvh.joints[i].offset for i in order]) @ b, 1.0 / scale)
    offsets[0] = 0.0
    positions, _ = bvh.forward_kinematics()
    root = _scaled(positions[:, order[0]] @ b, 1.0 / scale)
    return Motion.from_matrices(local, root, Skeleton(offsets), fps=bvh.fps)
