"""Loading CMU motion capture onto our skeleton: one clip, checks, the whole set cached.

Pipeline per clip: read the BVH -> map onto the 22 joints and convert axes and units
(``cmu_mapping``) -> find capture glitches and keep the longest clean stretch ->
estimate the floor from the feet (reject when it drifts) -> resample 24 -> 30 fps.
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.errors import BVHError, MocapError
from core.io.bvh import BVHMotion, read_bvh
from core.factory.mocap.cmu_mapping import (
    AXES_FROM_BVH,
    CMU_JOINT_FOR,
    SKIPPED_CMU_JOINTS,
    SPINE3_BETWEEN,
)
from core.motion.motion import Motion
from core.motion.resample import resample
from core.motion.units import guess_metres_per_unit
from core.skeleton import FOOT_JOINTS, JOINT_NAMES, NUM_JOINTS, PARENTS, Skeleton

# A joint moving faster than this between two frames is a capture glitch (running toes reach
# about 15 m/s in the clean clips).
GLITCH_SPEED_M_S = 20.0
# Shortest clean stretch worth keeping.
MIN_CLIP_SECONDS = 1.0
# The floor is this percentile of the per-frame lowest foot joint (robust to a few
# frames with a foot through the floor).
FLOOR_PERCENTILE = 5.0
# Standing and walking subjects keep a foot on the floor: in every window of this
# length some foot joint must come within FLOOR_CONTACT_M of the floor estimate, else
# the floor drifts (or the capture is broken). Seated subjects may rest their feet on a
# stool's rung for seconds, so categories starting with "sit" are exempt.
FLOOR_WINDOW_SECONDS = 0.5
FLOOR_CONTACT_M = 0.11
TARGET_FPS = 30.0


@dataclass(frozen=True)
class ClipInfo:
    """One manifest row."""

    path: str          # relative to the mocap folder, e.g. "sit/13_01.bvh"
    clip: str          # "13_01"
    subject: str       # "13"
    category: str      # sit, lift, locomotion, idle, sit_two_person
    description: str


@dataclass(frozen=True)
class MocapClip:
    """A loaded clip: ``motion`` at 30 fps in the world frame, floor at z = 0."""

    info: ClipInfo
    motion: Motion
    floor_height_m: float        # where the floor was before it was moved to z = 0
    kept_source_frames: tuple[int, int]  # [start, stop) of the 24 fps frames kept
    source_frames: int
    units: str = "centimetres"   # the file's length unit, read from its skeleton's height (bvh_units)

    @property
    def bone_lengths(self) -> np.ndarray:
        return self.motion.skeleton.bone_lengths


@dataclass(frozen=True)
class RejectedClip:
    info: ClipInfo
    reason: str


def read_manifest(mocap_dir: str | os.PathLike) -> list[ClipInfo]:
    """Rows of ``manifest.csv``; without one, every .bvh below the folder (category =
    its folder name)."""
    root = Path(mocap_dir)
    manifest = root / "manifest.csv"
    if not manifest.exists():
        if not root.is_dir():
            raise MocapError(f"mocap folder {str(root)!r} does not exist")
        return [
            ClipInfo(str(p.relative_to(root)), p.stem, p.stem.split("_")[0], p.parent.name, "")
            for p in sorted(root.rglob("*.bvh"))
        ]
    with open(manifest, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    try:
        return [ClipInfo(r["path"], r["clip"], r["subject"], r["category"], r["description"]) for r in rows]
    except KeyError as exc:
        raise MocapError(f"{manifest} lacks the column {exc}") from exc


def _joint_indices(bvh: BVHMotion) -> dict[str, int]:
    return {j.name: i for i, j in enumerate(bvh.joints)}


def _rest_positions(bvh: BVHMotion) -> np.ndarray:
    """(J, 3) every joint's (End Sites' too) rest position, file units and axes."""
    rest = np.zeros((len(bvh.joints), 3))
    for i, joint in enumerate(bvh.joints):
        rest[i] = joint.offset if joint.parent < 0 else rest[joint.parent] + joint.offset
    return rest


def bvh_units(bvh: BVHMotion) -> tuple[float, str]:
    """(metres per file unit, its name), read from the skeleton's rest height (Y up):
    CMU's files are centimetres (152.8 units: toes to the head's End Site); a file in
    metres or millimetres is read as such (``core.motion.units``), one whose height is no
    person's in any of them is refused (MocapError)."""
    rest = _rest_positions(bvh)
    height = float(rest[:, 1].max() - rest[:, 1].min())
    return guess_metres_per_unit(height, "the BVH file", MocapError)


def motion_from_cmu_bvh(bvh: BVHMotion) -> Motion:
    """Map a CMU BVH onto the 22 joints in our axes and metres, at the file's frame rate.

    The floor is not touched. Raises MocapError if a joint is missing or a skipped link
    rotates (FK would no longer reproduce the capture).
    """
    index = _joint_indices(bvh)
    needed = [n for n in CMU_JOINT_FOR.values() if n] + list(SPINE3_BETWEEN)
    missing = sorted({n for n in needed if n not in index})
    if missing:
        raise MocapError(f"not a CMU skeleton: missing joints {missing}")
    for name in SKIPPED_CMU_JOINTS:
        if name in index:
            j = index[name]
            col = bvh.channel_offset(j)
            rot_cols = [col + k for k, c in enumerate(bvh.joints[j].channels) if c.endswith("rotation")]
            if rot_cols and np.abs(bvh.values[:, rot_cols]).max() > 1e-6:
                raise MocapError(f"joint {name} rotates; the 22-joint map assumes it does not")

    positions, rotations = bvh.forward_kinematics()  # (F, J, 3), (F, J, 3, 3) BVH axes
    a = AXES_FROM_BVH
    metres_per_unit, _ = bvh_units(bvh)
    positions = positions @ a.T * metres_per_unit
    rotations = a @ rotations @ a.T

    # Rest positions (all rotations zero) give the offsets.
    rest = _rest_positions(bvh) @ a.T * metres_per_unit

    chest, neck = (index[n] for n in SPINE3_BETWEEN)
    ours_rest = np.zeros((NUM_JOINTS, 3))
    world = np.zeros((bvh.values.shape[0], NUM_JOINTS, 3, 3))
    for j, name in enumerate(JOINT_NAMES):
        cmu = CMU_JOINT_FOR[name]
        if cmu is None:
            ours_rest[j] = 0.5 * (rest[chest] + rest[neck])
            world[:, j] = rotations[:, chest]
        else:
            ours_rest[j] = rest[index[cmu]]
            # An End Site has no rotation of its own: it follows its parent.
            world[:, j] = rotations[:, index[cmu]]
    offsets = np.zeros((NUM_JOINTS, 3))
    local = np.empty_like(world)
    local[:, 0] = world[:, 0]
    for j in range(1, NUM_JOINTS):
        p = PARENTS[j]
        offsets[j] = ours_rest[j] - ours_rest[p]
        local[:, j] = np.swapaxes(world[:, p], -1, -2) @ world[:, j]
    root = positions[:, index[CMU_JOINT_FOR["pelvis"]]]
    # The root joint's own offset is part of its position, not of our skeleton.
    return Motion.from_matrices(local, root, Skeleton(offsets), fps=bvh.fps)


def cmu_joint_positions(bvh: BVHMotion) -> np.ndarray:
    """(F, 22, 3) the BVH's own joint positions for our joints, in our axes and metres
    (spine3: the chest-neck midpoint). The reference FK must reproduce."""
    index = _joint_indices(bvh)
    positions, _ = bvh.forward_kinematics()
    positions = positions @ AXES_FROM_BVH.T * bvh_units(bvh)[0]
    out = np.empty((positions.shape[0], NUM_JOINTS, 3))
    chest, neck = (index[n] for n in SPINE3_BETWEEN)
    for j, name in enumerate(JOINT_NAMES):
        cmu = CMU_JOINT_FOR[name]
        out[:, j] = 0.5 * (positions[:, chest] + positions[:, neck]) if cmu is None else positions[:, index[cmu]]
    return out


def find_glitch_free_span(joints: np.ndarray, fps: float) -> tuple[int, int]:
    """Longest [start, stop) run of frames with no joint jumping faster than
    GLITCH_SPEED_M_S between neighbours. joints: (F, 22, 3)."""
    speed = np.linalg.norm(np.diff(joints, axis=0), axis=-1).max(axis=-1) * fps  # (F-1,)
    bad_steps = np.flatnonzero(speed > GLITCH_SPEED_M_S)
    # Frames between bad steps form clean runs.
    cuts = np.concatenate([[-1], bad_steps, [joints.shape[0] - 1]])
    starts, stops = cuts[:-1] + 1, cuts[1:] + 1
    best = int(np.argmax(stops - starts))
    return int(starts[best]), int(stops[best])


def estimate_floor(joints: np.ndarray, fps: float) -> tuple[float, float]:
    """Floor height, and the largest gap between it and the lowest foot joint over any
    FLOOR_WINDOW_SECONDS window (metres). joints: (F, 22, 3) world positions, Z up."""
    lowest = joints[:, list(FOOT_JOINTS), 2].min(axis=-1)  # (F,)
    floor = float(np.percentile(lowest, FLOOR_PERCENTILE))
    window = max(int(round(FLOOR_WINDOW_SECONDS * fps)), 1)
    starts = list(range(0, max(len(lowest) - window, 0) + 1, max(window // 2, 1)))
    if starts[-1] + window < len(lowest):
        starts.append(len(lowest) - window)  # cover the tail too
    gap = max(float(lowest[s : s + window].min()) - floor for s in starts)
    return floor, gap


MIN_FRAME_TIME_S, MAX_FRAME_TIME_S = 1 / 1000, 1.0  # frame rates a capture is recorded at: 1-1000 fps


def load_cmu_clip(mocap_dir: str | os.PathLike, info: ClipInfo) -> MocapClip:
    """Load and check one clip. Raises MocapError (or BVHError) with the reason."""
    bvh = read_bvh(Path(mocap_dir) / info.path)
    if bvh.values.shape[0] < 2:
        raise MocapError("fewer than 2 frames")
    if not MIN_FRAME_TIME_S <= bvh.frame_time <= MAX_FRAME_TIME_S:
        raise MocapError(f"its Frame Time is {bvh.frame_time:g} s ({bvh.fps:.3g} fps): motion capture is recorded at "
                         f"{1 / MAX_FRAME_TIME_S:g}-{1 / MIN_FRAME_TIME_S:g} fps; is the header right?")
    seconds = bvh.values.shape[0] / bvh.fps
    if seconds < MIN_CLIP_SECONDS:
        raise MocapError(f"clip is only {seconds:.2f} s long (need {MIN_CLIP_SECONDS:.0f} s)")
    motion = motion_from_cmu_bvh(bvh)
    joints = motion.joints()
    start, stop = find_glitch_free_span(joints, motion.fps)
    if (stop - start) / motion.fps < MIN_CLIP_SECONDS:
        raise MocapError(
            f"capture glitches leave no clean stretch of {MIN_CLIP_SECONDS:.0f} s "
            f"(longest clean run: {stop - start} frames)"
        )
    motion = motion.slice(start, stop)
    joints = joints[start:stop]
    floor, gap = estimate_floor(joints, motion.fps)
    if gap > FLOOR_CONTACT_M and not info.category.startswith("sit"):
        raise MocapError(
            f"the floor drifts: for {FLOOR_WINDOW_SECONDS} s both feet stay {gap * 100:.0f} cm or more above "
            f"the floor found elsewhere in the clip (limit {FLOOR_CONTACT_M * 100:.0f} cm)"
        )
    translation = motion.root_translation - np.array([0.0, 0.0, floor])
    motion = Motion(motion.rotations, translation, motion.skeleton, motion.fps)
    motion = resample(motion, TARGET_FPS)
    return MocapClip(info, motion, floor, (start, stop), bvh.values.shape[0], bvh_units(bvh)[1])


def try_load_cmu_clip(mocap_dir, info: ClipInfo) -> MocapClip | RejectedClip:
    try:
        return load_cmu_clip(mocap_dir, info)
    except (MocapError, BVHError, OSError) as exc:
        return RejectedClip(info, str(exc))
