"""A small *stand-in* interaction dataset cut from the real CMU clips.

STAND-IN: issue 4's synthetic rollouts (``python -m core data``) will write the real
training sets. Until they land, the diffusion model and the interaction field are built
and tested on this: 150-frame windows of real CMU motion that *end* in an interaction
pose, with a simple object fitted under it (CMU recorded no object geometry):

* **sit** -- every moment in a ``sit`` clip where the pelvis has come down and settled
  (and, played backwards, every moment a subject stands up: the reverse of standing up
  is sitting down). A seat box is placed under the settled pelvis, its top 9 cm below
  the pelvis joint, its front (+Y of the object frame) the way the person faces; a
  backrest is added at random.
* **lift** -- the moment of each ``lift`` clip where the hands are lowest (first
  contact). A box stands on the floor between the wrists, its sides at the wrists, its
  front facing the person.

Windows are mirrored left-right and their end jittered by a few frames (when the
interaction pose is held). A window shorter than 150 frames is padded at the end with
its last frame (the person holds the pose), as the denoiser's convention says. Every
window is expressed in the person canonical frame of its first pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from core.factory.data.shard import InteractionShard
from core.motion.canonical import canonicalize, facing_direction
from core.motion.motion import Motion
from core.objects.point_cloud import MODEL_POINT_COUNT, sample_surface_points
from core.motion.pose_state import pose_state_from_motion
from core.rotations import quat_from_matrix
from core.skeleton import JOINT_INDEX, mirror_motion

WINDOW = 150
FPS = 30.0
_PELVIS = 0
_WRISTS = (JOINT_INDEX["left_wrist"], JOINT_INDEX["right_wrist"])
# Seat top this far below the pelvis joint of the settled pose.
PELVIS_ABOVE_SEAT_M = 0.09
# Windows shorter than this (clip starts too close to the event) are skipped.
MIN_WINDOW = 45


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in an object's canonical frame: centre and full size, metres."""

    centre: tuple[float, float, float]
    size: tuple[float, float, float]


def box_mesh(boxes: list[Box]) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh (vertices (V, 3), faces (T, 3)) of a union of boxes."""
    unit = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    verts, faces = [], []
    for i, b in enumerate(boxes):
        verts.append(unit * np.asarray(b.size) + np.asarray(b.centre))
        for a, bb, c, d in quads:
            faces += [(8 * i + a, 8 * i + bb, 8 * i + c), (8 * i + a, 8 * i + c, 8 * i + d)]
    return np.concatenate(verts), np.asarray(faces, dtype=np.int64)


def _settled_sit_frames(motion: Motion) -> list[int]:
    """Frames where the pelvis has just come down onto a seat and settled."""
    z = motion.joints()[:, _PELVIS, 2]
    speed = np.abs(np.gradient(z)) * motion.fps
    standing = np.percentile(z, 90)
    seated = (z < standing - 0.07) & (z > 0.25)
    events, f = [], 1
    while f < len(z):
        if seated[f] and not seated[f - 1]:
            # walk forward to the first frame the pelvis is still
            g = f
            while g < len(z) and seated[g] and speed[g] > 0.05:
                g += 1
            stretch = g
            while stretch < len(z) and seated[stretch]:
                stretch += 1
            if g < len(z) and stretch - g >= int(0.5 * motion.fps):
                events.append(g)
            f = stretch
        f += 1
    return events


def _lift_frames(motion: Motion) -> list[int]:
    """The frame where the hands are lowest, when they come below 0.7 m."""
    hands = motion.joints()[:, list(_WRISTS), 2].mean(1)
    f = int(np.argmin(hands))
    return [f] if hands[f] < 0.7 else []


def _window(motion: Motion, end: int) -> Motion | None:
    start = max(0, end - WINDOW + 1)
    if end + 1 - start < MIN_WINDOW:
        return None
    part = motion.slice(start, end + 1)
    pad = WINDOW - part.num_frames
    if pad:
        rot = np.concatenate([part.rotations, np.repeat(part.rotations[-1:], pad, 0)])
        root = np.concatenate([part.root_translation, np.repeat(part.root_translation[-1:], pad, 0)])
        part = Motion(rot, root, part.skeleton, part.fps)
    return part


def _reversed(motion: Motion) -> Motion:
    return Motion(motion.rotations[::-1].copy(), motion.root_translation[::-1].copy(), motion.skeleton, motion.fps)


def _mirrored(motion: Motion) -> Motion:
    rot, root, skel = mirror_motion(motion.rotation_matrices(), motion.root_translation, motion.skeleton)
    return Motion(quat_from_matrix(rot), root, skel, motion.fps)


def _frame_matrix(origin_xy: np.ndarray, front_xy: np.ndarray) -> np.ndarray:
    """(4, 4): object canonical -> person canonical, object +Y along ``front_xy``."""
    y = np.array([front_xy[0], front_xy[1], 0.0])
    y /= np.linalg.norm(y)
    x = np.cross(y, [0.0, 0.0, 1.0])
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2] = x, y, [0.0, 0.0, 1.0]
    m[:2, 3] = origin_xy
    return m


def _sit_object(pose: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, list[Box], str]:
    facing = facing_direction(pose)
    seat = max(0.15, pose[_PELVIS, 2] - PELVIS_ABOVE_SEAT_M)
    width, depth = rng.uniform(0.38, 0.5), rng.uniform(0.36, 0.48)
    # The pelvis sits over the back half of the seat: the box centre is behind it.
    centre = pose[_PELVIS, :2] - facing * rng.uniform(0.0, 0.08)
    boxes = [Box((0.0, 0.0, seat / 2), (width, depth, seat))]
    kind = "box"
    if rng.random() < 0.5:
        boxes.append(Box((0.0, -depth / 2 + 0.03, seat + 0.22), (width, 0.06, 0.44)))
        kind = "chair"
    return _frame_matrix(centre, facing), boxes, kind


def _lift_object(pose: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, list[Box], str]:
    facing = facing_direction(pose)
    lw, rw = pose[_WRISTS[0]], pose[_WRISTS[1]]
    centre = (lw[:2] + rw[:2]) / 2
    across = np.linalg.norm(lw[:2] - rw[:2])
    height = float(np.clip((lw[2] + rw[2]) / 2 + 0.05, 0.1, 0.7))
    width = float(np.clip(across - 0.06, 0.12, 0.7))
    depth = rng.uniform(0.2, 0.4)
    return _frame_matrix(centre, -facing), [Box((0.0, 0.0, height / 2), (width, depth, height))], "box"


def build_standin_shard(
    action: str,
    clips=None,
    *,
    seed: int = 0,
    jitter: tuple[int, ...] = (0, 6, 12),
    mirror: bool = True,
    max_clips: int | None = None,
) -> InteractionShard:
    """Cut the stand-in dataset (see the module docstring) for ``action``.

    Args:
        action: "sit" or "lift".
        clips: the MocapClips to cut (default: ``load_mocap_dataset().by_category(action)``).
        seed: object sizes and surface points.
        jitter: frames to shift the window's end past the event (sit: later, while the
            pose is held; lift: centred on the event, earlier and later).
        mirror: add the left-right mirror image of every window.
        max_clips: use only the first clips (tests).
    """
    if clips is None:
        from core.factory.mocap.cached_set import load_mocap_dataset

        clips = load_mocap_dataset().by_category(action)
    clips = list(clips)[:max_clips]
    rng = np.random.default_rng(seed)
    states, offsets, poses, points, kinds, anchors = [], [], [], [], [], []
    for clip_no, clip in enumerate(clips):
        sources = [clip.motion, _reversed(clip.motion)] if action == "sit" else [clip.motion]
        for direction, source in enumerate(sources):
            events = _settled_sit_frames(source) if action == "sit" else _lift_frames(source)
            for event in events:
                shifts = jitter if action == "sit" else tuple(j - max(jitter) // 2 for j in jitter)
                for shift in shifts:
                    end = min(event + shift, source.num_frames - 1)
                    window = _window(source, end)
                    if window is None:
                        continue
                    for flip in (False, True) if mirror else (False,):
                        w = _mirrored(window) if flip else window
                        canon, _ = canonicalize(w, 0)
                        last = canon.joints()[-1]
                        pose, boxes, kind = (_sit_object if action == "sit" else _lift_object)(last, rng)
                        verts, faces = box_mesh(boxes)
                        points.append(sample_surface_points(verts, faces, MODEL_POINT_COUNT, seed=int(rng.integers(1 << 31))))
                        poses.append(pose)
                        kinds.append(kind)
                        anchors.append(clip_no * 4 + direction * 2 + int(flip))
                        offsets.append(canon.skeleton.offsets)
                        states.append(
                            pose_state_from_motion(
                                torch.from_numpy(canon.rotation_matrices()),
                                torch.from_numpy(canon.root_translation),
                                canon.skeleton.offsets,
                                FPS,
                            ).numpy()
                        )
    n = len(states)
    return InteractionShard(
        np.asarray(states, dtype=np.float32).reshape(n, WINDOW, -1),
        np.asarray(offsets, dtype=np.float32).reshape(n, 22, 3),
        np.arange(n, dtype=np.int64),
        np.asarray(poses, dtype=np.float32).reshape(n, 4, 4),
        np.asarray(anchors, dtype=np.int64),
        np.asarray(points, dtype=np.float32).reshape(n, MODEL_POINT_COUNT, 3),
        np.asarray(kinds).astype(str).reshape(n),
        action,
        FPS,
    )
