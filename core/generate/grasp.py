"""Finishing a lift's hands: wrists that reach for the object end on it.

A lift ends at the grasp. The generated hands often stop short of the object: on 60
library lifts (2026-12-18, the shipped weights, ranked by their hands: ``hands.py``) the
kept motion had both wrists within 5 cm of the object in 70%, and the misses hold a hand
6-13 cm off it. So the finishing moves each wrist that ends within ``reach_m`` of the
object's surface (and farther than ``gap_m``) onto it: in the last frame to the nearest
surface point pushed back out by ``gap_m`` (the wrist joint stands a few cm behind the
palm), the correction faded in over the last ``fade_s`` with a smootherstep, so the hand
keeps the path it took and lands where it was going. Each arm follows by two-bone IK
(shoulder fixed, the elbow kept in its bending plane, the hand keeping its orientation,
as the legs in ``feet.py``). A wrist farther than ``reach_m`` was not reaching for the
object and stays where it is, and no wrist is moved down below ``low_m``. A hand that the
move would put through the floor is pitched up, about the axis across it, just far enough
to keep it ``hand_clear_m`` over the floor (``HAND_BOX``: a 12 cm parcel's
hands, pushed down with their orientation kept, had their fingers through the floor, and
held above, 6-7 cm off its top, they missed it: generalisation lifts, 2026-12-24).

An object standing on a table or shelf (its lowest point over the floor: ``scene.is_raised``)
has that surface for its floor: its bottom face and its sides' lowest ``raised_low_m`` are
not held, no wrist ends lower than that over the surface, and the hands are kept
``hand_clear_m`` over it (the shipped floor-lift model, asked for a box on
a table, stooped and reached for its bottom edge at the table's top: the wrists ended under
the top in 22 of 22 held-out raised scenes, 2026-12-24).

Both hands hold the object from opposite sides (``core.generate.hands``' test, the lift
measure's): where both wrists reach for it but their nearest surface points lie on one
side (measured on 60 library lifts, 2026-12-18: 8 of the 9 that missed had both wrists
on the object, side by side on a table's near edge or a stool's seat), they are moved
to the nearest pair of surface points, each within ``regrip_m`` of its wrist, that lie
on opposite sides of the object's vertical axis by at least ``opposite_m2`` (the product
of their horizontal offsets from it, m^2): hands spread along a table's edge, or moved
to a stool's two sides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.spatial
import torch

from core.generate.feet import local_from_world, smootherstep, two_bone_ik
from core.generate.hands import wrist_terms
from core.generate.legs_clear import object_query
from core.generate.scene import is_raised
from core.motion.motion import Motion
from core.objects.point_cloud import face_areas, points_from_barycentric, sample_surface
from core.rotations import matrix_from_axis_angle, quat_from_matrix
from core.skeleton import JOINT_INDEX, PARENTS, forward_kinematics

ARMS = tuple(tuple(JOINT_INDEX[f"{side}_{j}"] for j in ("shoulder", "elbow", "wrist")) for side in ("left", "right"))
ELBOW_BACK = np.array([0.0, -1.0, 0.0])  # our T-pose faces +Y: an elbow bends out behind the arm
POINTS = 4000
REACH = 0.98  # a wrist target farther from its shoulder than this share of the arm is out of its reach
# wrist to fingertip, as a share of the upper arm plus forearm: 0.36-0.40 over the body
# template's eight shapes (the farthest vertex skinned mostly to the wrist), the longest kept
HAND_SHARE = 0.40
# the hand's box about the wrist, in the wrist's rest frame, as shares of the hand's length:
# along the forearm, forward (+Y: the thumb) and up (+Z: the fingers hang below the palm),
# over the same eight shapes' vertices skinned to the wrist (average male: 0.196 m long,
# 5.3 cm back, 9.1 forward, 6.8 down, 1.8 up)
HAND_BOX = ((0.0, 1.0), (-0.30, 0.48), (-0.37, 0.10))
PITCH_STEPS = np.radians(np.arange(0.0, 91.0, 5.0))   # the hand's turns tried, smallest first
SPINE = tuple(JOINT_INDEX[j] for j in ("spine1", "spine2", "spine3"))   # bent evenly to reach lower
# the back's forward bends tried (summed over the three), smallest first: a 12 cm parcel's
# grasp was 2-4 cm beyond the keyed arms from shoulders 0.63-0.69 m up
BEND_STEPS = np.radians(np.arange(2.5, 30.1, 2.5))


@dataclass(frozen=True)
class GraspConfig:
    """reach_m: a wrist within this of the surface in the last frame is reaching for it;
    gap_m: where it ends (m off the surface); fade_s: the correction fades in over this;
    low_m: no wrist moved below this height (m); hand_clear_m: a moved hand kept this far
    over the floor (m); raised_low_m: on a raised object no wrist ends lower than this over
    the surface it stands on (m)."""

    reach_m: float = 0.20
    gap_m: float = 0.03
    fade_s: float = 0.6
    low_m: float = 0.10
    regrip_m: float = 0.30
    opposite_m2: float = 0.004
    hand_clear_m: float = 0.01
    raised_low_m: float = 0.05


def surface_samples(vertices: np.ndarray, faces: np.ndarray, count: int = POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(count, 3) the object's surface samples (``collision.object_points``' own) and
    (count, 3) their faces' unit normals, turned away from the object's box centre."""
    v, f = np.asarray(vertices, np.float64), np.asarray(faces)
    face, bary = sample_surface(face_areas(v, f), count, seed=0)
    points = points_from_barycentric(v, f, face, bary).astype(np.float32).astype(np.float64)
    tri = v[f[face]]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.maximum(np.linalg.norm(normal, axis=-1, keepdims=True), 1e-12)
    centre = 0.5 * (v.min(0) + v.max(0))
    normal *= np.where(np.sum(normal * (points - centre), -1) < 0, -1.0, 1.0)[:, None]
    return points, normal


def _target(wrist: np.ndarray, surface: np.ndarray, config: GraspConfig,
            normals: np.ndarray | None = None, floor_z: float = 0.0) -> np.ndarray:
    """(3,) a wrist, (n, 3) surface points -> (n, 3) where the wrist ends for each: the
    point backed off by ``gap_m`` towards the wrist (or along ``normals`` (n, 3), for a hand
    moved to another grip), and not below the wrist's own height where that is under
    ``low_m``, nor below ``low_m`` otherwise; on a raised object (``floor_z`` > 0, the
    surface it stands on) not below ``raised_low_m`` over that (module docstring)."""
    away = wrist - surface if normals is None else normals
    out = surface + config.gap_m * away / np.maximum(np.linalg.norm(away, axis=-1, keepdims=True), 1e-12)
    low = min(float(wrist[2]), config.low_m) if floor_z <= 0.0 else floor_z + config.raised_low_m
    out[:, 2] = np.maximum(out[:, 2], low)
    return out


def _within_reach(targets: np.ndarray, arm: tuple[np.ndarray, float] | None) -> np.ndarray:
    """(n, 3) wrist targets -> (n,) bool: within ``REACH`` of the arm's length from its
    shoulder (``arm``: (shoulder (3,), length); None: all)."""
    if arm is None:
        return np.ones(len(targets), dtype=bool)
    shoulder, length = arm
    return np.linalg.norm(targets - shoulder, axis=-1) <= REACH * length


def _opposite_pair(wrists: np.ndarray, points: np.ndarray, normals: np.ndarray,
                   config: GraspConfig, arms=None, inside=None) -> np.ndarray | None:
    """(2, 3) the targets nearest the two wrists (summed squares) that hold the object
    from opposite sides (module docstring), each from a surface sample within
    ``regrip_m`` of its wrist (and within its arm's reach, where any is), and not inside
    the object (``inside``: (n, 3) -> (n,) bool, or None: not checked; a table top's
    underside has its sample normals turned up, away from the box centre, and its targets
    lay inside the top); None where there is no such pair."""
    centre = 0.5 * (points.min(0) + points.max(0))
    targets = []
    for k, w in enumerate(wrists):
        near = np.linalg.norm(points - w, axis=-1) <= config.regrip_m
        if not near.any():
            return None
        t = _target(w, points[near], config, normals[near])
        if inside is not None:
            t = t[~inside(t)]
            if len(t) == 0:
                return None
        reachable = _within_reach(t, None if arms is None else arms[k])
        targets.append(t[reachable] if reachable.any() else t)
    off = [t[:, :2] - centre[:2] for t in targets]
    cost = (np.sum((targets[0] - wrists[0]) ** 2, -1)[:, None]
            + np.sum((targets[1] - wrists[1]) ** 2, -1)[None, :])
    cost = np.where(off[0] @ off[1].T <= -config.opposite_m2, cost, np.inf)   # (n0, n1)
    i, j = np.unravel_index(np.argmin(cost), cost.shape)
    return np.stack([targets[0][i], targets[1][j]]) if np.isfinite(cost[i, j]) else None


def wrist_targets(wrists: np.ndarray, points: np.ndarray, config: GraspConfig = GraspConfig(),
                  normals: np.ndarray | None = None, arms=None, inside=None, floor_z: float = 0.0) -> np.ndarray:
    """(2, 3) last-frame wrists, (P, 3) surface samples (and their outward normals, for
    moving the hands to opposite sides) -> (2, 3) where each wrist should end (NaN: it
    stays). ``arms``: per arm (left, right) its shoulder (3,) and length (m), or None: a
    wrist goes to the nearest point its arm can reach (measured on a library chair lift,
    keyed: the right wrist went for the backrest's side, 5.7 cm past what the arm reaches
    from where the body stands, and stopped there), the nearest point where it can reach
    none within ``reach_m``. ``inside``: the object's inside test for moved grips
    (``_opposite_pair``). ``floor_z``: the surface a raised object stands on (0: the floor):
    no target lower than ``raised_low_m`` over it."""
    tree = scipy.spatial.cKDTree(points)
    dist, idx = tree.query(wrists)
    # barely opposite hands are regripped too: on a library stool the nearest points'
    # offsets multiplied to -0.001 m^2, and the wrists, 3 cm off them, ended on one side
    held = wrist_terms(points[idx][None], points, opposite_m2=config.opposite_m2)[1][0]
    if normals is not None and (dist <= config.reach_m).all() and not held:
        pair = _opposite_pair(wrists, points, normals, config, arms, inside)
        if pair is not None:
            return _over(pair, floor_z, config)
    out = np.full((2, 3), np.nan)
    sunk = inside(wrists) if inside is not None else np.zeros(2, dtype=bool)
    for k in range(2):
        if sunk[k]:
            # a wrist inside the object (37 of 100 library lifts, keyed, had one 0.1-2.9 cm
            # in: within ``gap_m`` of a surface sample, it was left there) goes out through
            # its nearest surface point, ``gap_m`` past it
            out_dir = points[idx[k]] - wrists[k]
            out[k] = points[idx[k]] + config.gap_m * out_dir / max(float(np.linalg.norm(out_dir)), 1e-12)
            continue
        if not config.gap_m < dist[k] <= config.reach_m:
            continue
        # on a raised object backed off along the face's normal: a wrist under its bottom
        # edge (the table's top) must not be pulled up into it
        along = normals[idx[k]][None] if floor_z > 0.0 and normals is not None else None
        out[k] = _target(wrists[k], points[idx[k]][None], config, along, floor_z)[0]
        if arms is not None and not _within_reach(out[k][None], arms[k])[0]:
            near = np.flatnonzero(np.linalg.norm(points - wrists[k], axis=-1) <= config.reach_m)
            t = _target(wrists[k], points[near], config, floor_z=floor_z)
            reachable = _within_reach(t, arms[k])
            if reachable.any():
                out[k] = t[reachable][np.argmin(np.linalg.norm(t[reachable] - wrists[k], axis=-1))]
    return _over(out, floor_z, config)


def _over(targets: np.ndarray, floor_z: float, config: GraspConfig) -> np.ndarray:
    """(2, 3) targets no lower than ``raised_low_m`` over a raised object's surface (NaN
    kept); as they are for an object on the floor (``floor_z`` 0)."""
    if floor_z > 0.0:
        targets = targets.copy()
        targets[:, 2] = np.where(np.isnan(targets[:, 2]), np.nan,
                                 np.maximum(targets[:, 2], floor_z + config.raised_low_m))
    return targets


def _hand_over_floor(wrist_rot: np.ndarray, forearm: np.ndarray, wrist_z: np.ndarray,
                     hand_m: float, clear_m: float) -> np.ndarray:
    """(N, 3, 3) the hand's world rotations, (3,) its forearm's rest offset (the hand
    continues it in the rest pose), (N,) the wrist's height -> (N, 3, 3) world rotations
    to apply on top: the hand turned up, about the horizontal axis across it, by the
    smallest of ``PITCH_STEPS`` that keeps its box (``HAND_BOX``, ``hand_m`` long)
    ``clear_m`` over the floor (the highest-reaching one where none does); the identity
    where it already is."""
    u = forearm / np.linalg.norm(forearm)
    box = np.array([[a * u + f * np.array([0.0, 1.0, 0.0]) + z * np.array([0.0, 0.0, 1.0])
                     for a in HAND_BOX[0] for f in HAND_BOX[1] for z in HAND_BOX[2]]]) * hand_m   # (1, 8, 3)
    corners = np.einsum("nij,nkj->nki", wrist_rot, np.broadcast_to(box, (len(wrist_rot), 8, 3)))
    out = np.broadcast_to(np.eye(3), wrist_rot.shape).copy()
    low = np.flatnonzero(wrist_z + corners[..., 2].min(-1) < clear_m)
    for i in low:
        along = wrist_rot[i] @ u
        axis = np.cross(along, [0.0, 0.0, 1.0])
        if np.linalg.norm(axis) < 1e-6:    # the hand straight down: turned about its palm's across axis
            axis = wrist_rot[i] @ np.cross(u, [0.0, 0.0, 1.0])
        axis /= np.linalg.norm(axis)
        turns = matrix_from_axis_angle(axis[None] * PITCH_STEPS[:, None])                  # (S, 3, 3)
        heights = [wrist_z[i] + (corners[i] @ t.T)[:, 2].min() for t in turns]
        clear = [k for k, h in enumerate(heights) if h >= clear_m]
        out[i] = turns[clear[0] if clear else int(np.argmax(heights))]
    return out


def _below(joint: int) -> list[int]:
    """The joint and every joint under it in the skeleton."""
    out = [joint]
    for j in range(joint + 1, len(PARENTS)):
        if PARENTS[j] in out:
            out.append(j)
    return out


SPINE_BELOW = tuple(_below(j) for j in SPINE)   # each spine joint and the joints under it


def _bent_joints(joints: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """(22, 3) joints -> (22, 3) with the back bent by ``angle`` (rad) about ``axis``
    (``SPINE`` evenly)."""
    out = joints.copy()
    turn = matrix_from_axis_angle(axis * (angle / len(SPINE)))
    for j, below in zip(SPINE, SPINE_BELOW):
        out[below[1:]] = out[j] + (out[below[1:]] - out[j]) @ turn.T
    return out


def reach_bend(joints: np.ndarray, targets: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, float] | None:
    """(22, 3) the last pose's joints, (2, 3) wrist targets (NaN: none), (2,) arm lengths
    -> (axis (3,), angle rad) the back's bend towards the targets that brings each within
    ``REACH`` of its arm from its shoulder (module docstring), or None where they already
    are (or no bend brings them closer)."""
    arms = [k for k in range(2) if not np.isnan(targets[k]).any()]
    shoulders = [ARMS[k][0] for k in arms]

    def short(j):   # (22, 3) -> the largest distance beyond reach, m
        return max(np.linalg.norm(targets[k] - j[s]) - REACH * lengths[k] for k, s in zip(arms, shoulders))

    if not arms or short(joints) <= 0.0:
        return None
    towards = np.mean(targets[arms], axis=0) - joints[SPINE[0]]
    towards[2] = 0.0
    if np.linalg.norm(towards) < 1e-6:
        return None
    axis = np.cross([0.0, 0.0, 1.0], towards / np.linalg.norm(towards))   # the back turns towards them
    shortfalls = [short(_bent_joints(joints, axis, a)) for a in BEND_STEPS]
    within = [i for i, x in enumerate(shortfalls) if x <= 0.0]
    best = within[0] if within else int(np.argmin(shortfalls))
    return (axis, float(BEND_STEPS[best])) if shortfalls[best] < short(joints) else None


def finish_grasp(motion: Motion, vertices: np.ndarray | None, faces: np.ndarray | None,
                 config: GraspConfig = GraspConfig(), offsets: np.ndarray | None = None,
                 root: np.ndarray | None = None) -> Motion:
    """The motion (world frame) with its wrists on the object at the end (module
    docstring); the motion itself where no wrist reaches for it (or no object is given).

    ``offsets`` (22, 3) and ``root`` (F, 3): pose the rotations on another skeleton at
    another root path (a character's own bones, as it is keyed: ``hold.py`` does the same
    for the feet); default the motion's own."""
    if motion.num_frames < 2 or vertices is None or faces is None or len(faces) == 0:
        return motion
    points, normals = surface_samples(vertices, faces)
    if offsets is None and root is None:
        joints, world_rot = motion.forward_kinematics()
    else:
        joints, world_rot = forward_kinematics(
            torch.from_numpy(motion.rotation_matrices()),
            torch.from_numpy(np.asarray(motion.root_translation if root is None else root, np.float64)),
            np.asarray(motion.skeleton.offsets if offsets is None else offsets, np.float64))
        joints, world_rot = joints.numpy(), world_rot.numpy()
    bones = np.asarray(motion.skeleton.offsets if offsets is None else offsets, np.float64)
    arms = [(joints[-1, shoulder], float(np.linalg.norm(bones[elbow]) + np.linalg.norm(bones[wrist])))
            for shoulder, elbow, wrist in ARMS]
    # an object on a table: the table's top is the hands' floor; its bottom face, resting
    # on the table, and its sides' lowest centimetres cannot be held
    floor_z = float(np.asarray(vertices)[:, 2].min()) if is_raised(vertices) else 0.0
    if floor_z > 0.0:
        holdable = (points[:, 2] >= floor_z + config.raised_low_m) & (normals[:, 2] > -0.5)
        if holdable.any():
            points, normals = points[holdable], normals[holdable]
    targets = wrist_targets(joints[-1, [a[2] for a in ARMS]], points, config, normals, arms,
                            inside=object_query(vertices, faces).contains, floor_z=floor_z)
    if np.isnan(targets).all():
        return motion
    frames = motion.num_frames
    n = max(2, min(frames, int(round(config.fade_s * motion.fps)) + 1))
    f = np.arange(frames - n, frames)
    weight = smootherstep(np.linspace(0.0, 1.0, n))[:, None]                 # 0 .. 1 over the fade
    world_rot = world_rot.copy()
    bend = reach_bend(joints[-1], targets, np.array([a[1] for a in arms]))
    if bend is not None:
        axis, angle = bend
        # a wrist already on the object is held where it was while the back bends
        targets = np.where(np.isnan(targets), joints[-1, [a[2] for a in ARMS]], targets)
        turns = matrix_from_axis_angle(axis[None] * (angle * weight / len(SPINE)))       # (n, 3, 3)
        for below in SPINE_BELOW:   # each spine joint turns by its share, and everything under it with it
            world_rot[f[:, None], below] = turns[:, None] @ world_rot[f[:, None], below]
        root_path = np.asarray(motion.root_translation if root is None else root, np.float64)
        joints = joints.copy()
        joints[f] = forward_kinematics(torch.from_numpy(local_from_world(world_rot[f])),
                                       torch.from_numpy(root_path[f]), bones)[0].numpy()
    for k, (shoulder, elbow, wrist) in enumerate(ARMS):
        if np.isnan(targets[k]).any():
            continue
        goal = joints[f, wrist] + weight * (targets[k] - joints[-1, wrist])
        hint = np.einsum("fij,j->fi", world_rot[f, shoulder], ELBOW_BACK)   # (a straight arm only)
        _, _, r_upper, r_lower = two_bone_ik(joints[f, shoulder], joints[f, elbow], joints[f, wrist], goal, hint)
        world_rot[f, shoulder] = r_upper @ world_rot[f, shoulder]
        world_rot[f, elbow] = r_lower @ world_rot[f, elbow]
        # the hand keeps its orientation, unless that would put it through the floor
        hand = HAND_SHARE * (np.linalg.norm(bones[elbow]) + np.linalg.norm(bones[wrist]))
        world_rot[f, wrist] = _hand_over_floor(world_rot[f, wrist], bones[wrist], goal[:, 2] - floor_z, hand,
                                               config.hand_clear_m) @ world_rot[f, wrist]
    local = motion.rotation_matrices()
    new_local = local_from_world(world_rot)
    changed = [j for arm in ARMS for j in arm] + (list(SPINE) if bend is not None else [])
    local[:, changed] = new_local[:, changed]
    return Motion(quat_from_matrix(local), motion.root_translation.copy(), motion.skeleton, motion.fps)
