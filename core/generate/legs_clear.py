"""Keeping a sitter's legs out of the seat: the feet placed where the legs clear it.

The sit anchors come from CMU chairs with legs, where a seated person's feet may reach
well forward or tuck back under the seat. Under an armchair, a sofa or a yoga ball the
seat is solid to the floor: on the library's 9 armchairs of 100 sit scenes (2026-12-23,
core's body, the kept candidate finished), every one ended with the legs 6-13 cm inside
the object, and the keyed approach penetration of the armchairs (the sit-down, before the
last second) was within 2 cm in only 5 of 9. The feet there stood 0.6 m in front of the
pelvis: the legs nearly straight, the knees 10 cm under the cushion's top, the shins
through the base's front.

This pass looks at the finished sit's last frame. Where the legs (the default body's
vertices skinned to the hip, knee, ankle and toe joints below mid-thigh, fitted to the
motion's skeleton)
lie more than ``INSIDE_M`` inside the object (its exact signed distance,
``core.geometry.mesh_distance``), it tries each foot at ``CANDIDATES`` places on the floor
around where it stands (nearer the pelvis and farther, to either side), bends that leg to
each by the feet's two-bone IK (hip fixed, the foot's orientation kept), and keeps the
place whose leg goes least deep into the object, the nearest among those within
``TIE_M`` of the least. The move is eased in from the sit's onset
(``seat.sit_onset``) to the last frame and handed to the feet's pass as toe offsets
(``feet.finish_feet``'s ``toe_offsets``), which holds the planted feet where they lead:
the pelvis and everything above the hips stay.

The way in is treated the same way, before the last frame (``finish.py`` runs these
first): a foot planted in the object on the way (the sit-down stepping under an
armchair's front) is moved by the same search over the frames it stands there
(``hold_offsets``), and a swing whose leg passes through the object goes straight from
where the foot lifts off to where it lands (``straight_swings``). Measured keyed on
2026-12-23: the library armchairs' approach penetration within 2 cm 7 -> 9 of 9, the
generalisation set's deep armchairs 2 -> 4 of 4.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from core.body.skinning import skin
from core.body.template import DEFAULT_SHAPE, load_body_shape
from core.generate.feet import KNEE_FORWARD, LEGS, local_from_world, smootherstep, two_bone_ik
from core.generate.seat import sit_onset
from core.geometry.mesh_distance import MeshQuery
from core.motion.motion import Motion

INSIDE_M = 0.025        # legs this little inside the object are left as they are (a thigh resting on a cushion)
TIE_M = 0.005           # places whose legs go this close to the least deep count as equal: the nearest wins
VERTEX_STRIDE = 2       # every 2nd leg vertex
REACH = 0.97            # a place farther from the hip than this share of the leg's length is out of reach
# where each foot is tried: along the floor from the pelvis towards the foot (negative:
# nearer the pelvis) and across that (m)
ALONG_M = np.arange(-0.35, 0.251, 0.05)
ACROSS_M = np.array([-0.15, 0.0, 0.15])
CANDIDATES = len(ALONG_M) * len(ACROSS_M)
EXACT_CHECKS = 3        # the best this many places measured on every leg vertex
COARSE_STRIDE = 16      # ... and every 16th where every place is first measured
COARSE_CLEAR_M = 0.015  # a leg whose few vertices lie no deeper than this is taken as clear
QUERY_CACHE = 2         # objects whose distance query is kept
SPAN_STRIDE = 6         # a standing foot's leg measured every this many frames of its span
SWING_STRIDE = 1        # ... a swinging foot's every this many (a step covers 10 cm a frame), on a few of
                        # its vertices first, on all of them where those are inside
FORWARD_M = np.arange(0.05, 0.351, 0.05)   # how far forward a sitter on a deep seat is tried
SEAT_KEEP_M = 0.02      # ... its buttocks still this near the height of the top they sit on


_QUERIES: dict[bytes, MeshQuery] = {}


def object_query(vertices: np.ndarray, faces: np.ndarray) -> MeshQuery:
    """The object's exact distance query, built once per mesh (kept for the last
    ``QUERY_CACHE`` meshes): the add-on generates on the same object again and again,
    and a query over a 2-million-face mesh takes seconds to build."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    key = hashlib.sha1(v.tobytes() + f.tobytes()).digest()
    if key not in _QUERIES:
        while len(_QUERIES) >= QUERY_CACHE:
            _QUERIES.pop(next(iter(_QUERIES)))
        _QUERIES[key] = MeshQuery(v, f)
    return _QUERIES[key]


def leg_points(skeleton, stride: int = VERTEX_STRIDE) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per leg (left, right): its vertices at rest (skinned at least half to its hip, knee,
    ankle and toe joints, below the middle of the thigh: the buttocks and the top of the
    thighs rest on the seat, a centimetre or two in; every ``stride``-th), their weights
    and the rest joints."""
    body = load_body_shape(DEFAULT_SHAPE, skeleton)
    out = []
    for leg in LEGS:
        rest, weights, rest_joints = body.part(leg)
        below = rest[:, 2] < 0.5 * (rest_joints[leg[0], 2] + rest_joints[leg[1], 2])
        rest, weights = rest[below], weights[below]
        out.append((rest[::stride], weights[::stride], rest_joints))
    return out


def _places(pelvis: np.ndarray, ankle: np.ndarray) -> np.ndarray:
    """(CANDIDATES, 3) horizontal ankle shifts to try: along the floor from the pelvis
    towards the ankle and across that, the first one (0, 0)."""
    way = ankle[:2] - pelvis[:2]
    way = way / max(float(np.linalg.norm(way)), 1e-9) if np.linalg.norm(way) > 1e-6 else np.array([0.0, 1.0])
    side = np.array([-way[1], way[0]])
    grid = [(0.0, 0.0)] + [(a, c) for a in ALONG_M for c in ACROSS_M if abs(a) > 1e-9 or abs(c) > 1e-9]
    return np.array([[*(a * way + c * side), 0.0] for a, c in grid])


def _bent(joints: np.ndarray, world_rot: np.ndarray, leg: tuple, shifts: np.ndarray):
    """One frame's leg bent to each ankle shift (C, 3) by the two-bone IK: ((C, 22, 3) the
    joints, (C, 22, 3, 3) the world rotations, (C,) whether the place is within reach)."""
    hip, knee, ankle, toe = leg
    c = len(shifts)
    target = joints[ankle] + shifts
    length = np.linalg.norm(joints[knee] - joints[hip]) + np.linalg.norm(joints[ankle] - joints[knee])
    reach = np.linalg.norm(target - joints[hip], axis=-1) <= REACH * length
    rep = lambda x: np.repeat(x[None], c, axis=0)  # noqa: E731
    new_knee, new_ankle, r_thigh, r_shin = two_bone_ik(rep(joints[hip]), rep(joints[knee]), rep(joints[ankle]),
                                                       target, rep(world_rot[knee] @ KNEE_FORWARD))
    bent = rep(joints)
    bent[:, knee], bent[:, toe] = new_knee, joints[toe] + (new_ankle - joints[ankle])
    bent[:, ankle] = new_ankle
    world = rep(world_rot)
    world[:, hip] = r_thigh @ world[:, hip]
    world[:, knee] = r_shin @ world[:, knee]
    return bent, world, reach


def _exact_depths(local: np.ndarray, root: np.ndarray, world: np.ndarray, leg: tuple, points: tuple,
                  query: MeshQuery) -> np.ndarray:
    """(C,) the deepest vertex of the leg inside the object (m, 0 outside) for each of C
    poses that differ from ``local`` (22, 3, 3) in this leg's world rotations (C, 22, 3, 3)."""
    c = len(world)
    return _poses_depths(np.repeat(local[None], c, axis=0), np.repeat(root[None], c, axis=0), world, leg, points,
                         query)


def _poses_depths(local: np.ndarray, root: np.ndarray, world: np.ndarray, leg: tuple, points: tuple,
                  query: MeshQuery) -> np.ndarray:
    """(N,) the deepest vertex of the leg inside the object (m, 0 outside) for each of N
    poses: local (N, 22, 3, 3) rotations and root (N, 3), the leg's own taken from the
    world rotations (N, 22, 3, 3); one skinning and one query for all of them."""
    n = len(world)
    if n == 0:
        return np.zeros(0)
    posed_local = np.array(local, dtype=np.float64)
    posed_local[:, list(leg)] = local_from_world(world)[:, list(leg)]
    rest, weights, rest_joints = points
    verts = skin(rest, weights, rest_joints, posed_local, np.asarray(root, np.float64))[0].numpy().reshape(-1, 3)
    # only the vertices inside the object's box can be inside it (the exact query is the cost)
    lo, hi = query.vertices.min(0), query.vertices.max(0)
    ask = np.flatnonzero(np.all((verts >= lo) & (verts <= hi), axis=-1))
    depth = np.zeros(len(verts))
    if len(ask):
        depth[ask] = query.inside_depth(verts[ask])
    return depth.reshape(n, -1).max(1)


@dataclass(frozen=True)
class LegPlacement:
    """offsets: (F, 2, 2) horizontal toe offsets (left, right), or None; deep: whether a
    leg lay more than ``INSIDE_M`` inside the object (whether to look further:
    ``forward_shift``)."""

    offsets: np.ndarray | None
    deep: bool


def _clearing_place(joints: np.ndarray, world_rot: np.ndarray, local: np.ndarray, root: np.ndarray, k: int,
                    points: tuple, coarse: tuple, query: MeshQuery) -> tuple[np.ndarray | None, bool]:
    """The frames a foot stands in one place (K of them; its leg bends to the place in
    each): ((2,) the horizontal ankle shift that takes leg ``k`` out of the object in all
    of them, by its deepest vertex over the frames, or None where it is clear or no place
    is better; whether it lay deep). joints (K, 22, 3), world_rot (K, 22, 3, 3), local
    (K, 22, 3, 3), root (K, 3): the frames' poses."""
    leg = LEGS[k]
    frames = range(len(joints))

    def deepest(pick, world_per_frame, pts):
        # (C,) the deepest vertex over the frames, each frame's C poses differing in this leg
        pick = list(pick)
        c = len(world_per_frame[pick[0]])
        per_pose = _poses_depths(np.repeat(local[pick], c, axis=0), np.repeat(root[pick], c, axis=0),
                                 np.concatenate([world_per_frame[i] for i in pick]), leg, pts, query)
        return per_pose.reshape(len(pick), c).max(0)

    unchanged = [w[None] for w in world_rot]
    # a few of the leg's vertices first (most seats: the legs clear, one small query)
    inside = np.flatnonzero(_poses_depths(local, root, world_rot, leg, coarse, query) > COARSE_CLEAR_M)
    if len(inside) == 0:
        return None, False
    now = float(_mm(deepest(inside, unchanged, points)[0]))
    if now <= INSIDE_M:
        return None, False
    # every place measured on a few of the leg's vertices, the best few on all of them,
    # each place the same shift of the ankle in every frame (the foot stands there)
    shifts = _places(joints[-1, 0], joints[-1, leg[2]])
    bent = [_bent(joints[i], world_rot[i], leg, shifts) for i in frames]
    world = [b[1] for b in bent]
    reach = np.all([b[2] for b in bent], axis=0)
    # depths and distances compared at a millimetre, a fixed grid: the same choice for
    # inputs that differ by float rounding (the add-on's float32 mesh, the evaluation's
    # float64 one), where the least of several close depths would flip between them
    rough = np.where(reach, _mm(deepest(frames, world, coarse)), np.inf)
    distance = _mm(np.linalg.norm(shifts, axis=-1))
    order = np.lexsort((distance, rough))[:EXACT_CHECKS]
    order = order[np.isfinite(rough[order])]
    if len(order) == 0:
        return None, True
    exact = _mm(deepest(frames, [w[order] for w in world], points))
    best = float(exact.min())
    if not best < now - TIE_M:
        return None, True
    tied = order[exact <= best + TIE_M]
    return shifts[tied[np.argmin(distance[tied])], :2], True


def _standing_frames(a: int, b: int) -> np.ndarray:
    """A planted span [a, b)'s frames the clearance is measured in: every
    ``SPAN_STRIDE``-th and its last (the leg bends as the body moves over the foot)."""
    return np.unique(np.append(np.arange(a, b, SPAN_STRIDE), b - 1))


def _near(joints: np.ndarray, leg: tuple, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether any of the leg's joints (22, 3) lies inside the box [lo, hi]."""
    return bool(_near_frames(joints[None], leg, lo, hi)[0])


def _near_frames(joints: np.ndarray, leg: tuple, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(F, 22, 3) joints -> (F,) whether any of the leg's joints lies inside the box [lo, hi]."""
    at = joints[:, list(leg)]
    return np.any(np.all((at >= lo) & (at <= hi), axis=-1), axis=-1)


def leg_offsets(motion: Motion, vertices: np.ndarray, faces: np.ndarray,
                query: MeshQuery | None = None) -> LegPlacement:
    """The horizontal toe offsets that take a sitter's legs out of the object (module
    docstring); None where its last frame's legs are clear of it or no place is better.
    (Measured over the whole last planted span instead, every ``SPAN_STRIDE``-th frame:
    29 deep seats' approach penetration within 2 cm 23 -> 23, finishing 0.3 s slower.)

    motion: a finished sit, world frame, floor at z = 0; vertices (V, 3) world, faces (T, 3)."""
    vertices = np.asarray(vertices, dtype=np.float64)
    if len(vertices) == 0 or len(faces) == 0 or motion.num_frames < 2:
        return LegPlacement(None, False)
    joints_all, world_all = motion.forward_kinematics()
    last = slice(motion.num_frames - 1, motion.num_frames)
    local, root = motion.rotation_matrices()[last], motion.root_translation[last]
    lo, hi = vertices.min(0) - 0.05, vertices.max(0) + 0.05
    moves = np.zeros((2, 2))
    deep = False
    coarse_points = leg_points(motion.skeleton, COARSE_STRIDE)
    for k, (leg, points) in enumerate(zip(LEGS, leg_points(motion.skeleton))):
        if not _near(joints_all[-1], leg, lo, hi):
            continue
        query = query or object_query(vertices, faces)
        shift, was_deep = _clearing_place(joints_all[last], world_all[last], local, root, k, points,
                                          coarse_points[k], query)
        deep = deep or was_deep
        if shift is not None:
            moves[k] = shift
    if not np.any(moves):
        return LegPlacement(None, deep)
    return LegPlacement(sit_ease(motion)[:, None, None] * moves[None], deep)


def _measuring(motion: Motion, vertices: np.ndarray, faces: np.ndarray, query: MeshQuery | None):
    """What the way-in passes measure with, built once the first leg comes near the object:
    (the object's query, the motion's local rotations (F, 22, 3, 3), the legs' coarse and
    full ``leg_points``)."""
    return (query or object_query(vertices, faces), motion.rotation_matrices(),
            leg_points(motion.skeleton, COARSE_STRIDE), leg_points(motion.skeleton))


def hold_offsets(motion: Motion, contacts: np.ndarray, vertices: np.ndarray, faces: np.ndarray,
                 query: MeshQuery | None = None) -> np.ndarray | None:
    """(F, 2, 2) horizontal toe offsets that move the feet's planted holds before the last
    one out of the object, or None where none lies in it.

    The sit-down steps round the seat, and a foot planted under a solid seat's front holds
    the shin inside the base for as long as it stands there (measured on a library
    armchair, scene 16 of the keyed evaluation: the right toe planted 5 cm inside the
    base for 0.4 s, the shin 9-11 cm in, 1-2 s before the end, while the last frame was
    clear). Each such span is searched as ``leg_offsets`` searches the last one (its
    frames every ``SPAN_STRIDE``-th); the offset holds over the span and moves by
    ``smootherstep`` over the swings either side to its neighbours' (0 for a hold left
    where it is, and for the span that reaches the last frame: ``leg_offsets``'s). motion: the finished sit (world frame, floor
    at z = 0); contacts (F, 2): its planted frames (``FinishedFeet.contacts``)."""
    from core.generate.feet import spans

    vertices = np.asarray(vertices, dtype=np.float64)
    frames = motion.num_frames
    if len(vertices) == 0 or len(faces) == 0 or frames < 2:
        return None
    joints_all, world_all = motion.forward_kinematics()
    lo, hi = vertices.min(0) - 0.05, vertices.max(0) + 0.05
    local_all, root_all = None, motion.root_translation
    coarse, points = None, None
    offsets = np.zeros((frames, 2, 2))
    moved = False
    for k, leg in enumerate(LEGS):
        holds = [(a, b) for a, b in spans(contacts[:, k]) if b < frames]
        values = []
        for a, b in holds:
            pick = _standing_frames(a, b)
            pick = pick[_near_frames(joints_all[pick], leg, lo, hi)]
            if len(pick) == 0:
                values.append(np.zeros(2))
                continue
            if coarse is None:
                query, local_all, coarse, points = _measuring(motion, vertices, faces, query)
            shift, _ = _clearing_place(joints_all[pick], world_all[pick], local_all[pick], root_all[pick], k,
                                       points[k], coarse[k], query)
            values.append(np.zeros(2) if shift is None else shift)
        if not any(np.any(v) for v in values):
            continue
        moved = True
        offsets[:, k] = _held_path(frames, holds, values)
    return offsets if moved else None


def straight_swings(motion: Motion, generated: Motion, contacts: np.ndarray, offsets: np.ndarray | None,
                    vertices: np.ndarray, faces: np.ndarray, query: MeshQuery | None = None) -> np.ndarray | None:
    """(F, 2, 2) the toe offsets ``offsets`` (or none) with each swing whose leg passes
    through the object replaced by a straight one, from where the foot lifts off to where
    it lands, where that goes less deep; None where no swing changes.

    The generated sit-down turns the body in front of the seat, and a swing foot's path
    curves with it: on the generalisation set's deep armchairs and sofas, a foot went
    8-20 cm into the base in mid-swing, between two holds that stand clear of it. The
    swing frames are measured every ``SWING_STRIDE``-th on a few of the leg's vertices,
    on all of them in the frames those find inside, the straight path in the same frames
    with each frame's leg bent to it by the two-bone IK. motion: the sit
    finished with ``offsets``; generated: the motion the finishing started from (the
    offsets are measured from its toes); contacts (F, 2): the planted frames."""
    from core.generate.feet import span_anchor, spans

    vertices = np.asarray(vertices, dtype=np.float64)
    frames = motion.num_frames
    if len(vertices) == 0 or len(faces) == 0 or frames < 3:
        return None
    joints_all, world_all = motion.forward_kinematics()
    lo, hi = vertices.min(0) - 0.05, vertices.max(0) + 0.05
    out = np.zeros((frames, 2, 2)) if offsets is None else np.array(offsets, dtype=np.float64)
    planned = generated.joints()[:, [leg[3] for leg in LEGS], :2] + out   # the toes the finishing holds
    local_all, coarse, points = None, None, None
    changed = False
    for k, leg in enumerate(LEGS):
        runs = spans(contacts[:, k])
        for (a0, b0), (a1, b1) in zip(runs, runs[1:]):
            pick = np.arange(b0, a1, SWING_STRIDE)
            pick = pick[_near_frames(joints_all[pick], leg, lo, hi)]
            if len(pick) == 0:
                continue
            if coarse is None:
                query, local_all, coarse, points = _measuring(motion, vertices, faces, query)
            # (depths at a millimetre: the add-on's float32 mesh and the evaluation's float64
            # one make the same choices, see _clearing_place)
            rough = _mm(_poses_depths(local_all[pick], motion.root_translation[pick], world_all[pick], leg, coarse[k],
                                      query))
            if rough.max() <= COARSE_CLEAR_M:
                continue
            pick = pick[rough > 0.0]   # the frames the few vertices find inside, measured on all of them
            local, root = local_all[pick], motion.root_translation[pick]
            now = _mm(_poses_depths(local, root, world_all[pick], leg, points[k], query).max())
            if now <= INSIDE_M:
                continue
            start, end = span_anchor(planned[:, k], a0, b0), span_anchor(planned[:, k], a1, b1)
            u = (np.arange(b0, a1) - (b0 - 1)) / (a1 - (b0 - 1))
            line = start + u[:, None] * (end - start)                         # (n, 2)
            bent = np.stack([_bent(joints_all[f], world_all[f], leg,
                                   np.array([[*(line[f - b0] - joints_all[f, leg[3], :2]), 0.0]]))[1][0] for f in pick])
            straight = _mm(_poses_depths(local, root, bent, leg, points[k], query).max())
            if not straight < now - TIE_M:
                continue
            out[b0:a1, k] = line - (planned[b0:a1, k] - out[b0:a1, k])
            changed = True
    return out if changed else None


def _held_path(frames: int, holds: list[tuple[int, int]], values: list[np.ndarray]) -> np.ndarray:
    """(F, 2): ``values[i]`` over ``holds[i]`` (planted spans, stop exclusive), moving by
    ``smootherstep`` between each span and the next, from 0 before the first (over the
    swing into it, or from the first frame) and back to 0 after the last (over the swing
    out of it, up to the last frame)."""
    out = np.zeros((frames, 2))
    knots = [(-1, -1, np.zeros(2))] + [(a, b, v) for (a, b), v in zip(holds, values)] + [(frames, frames, np.zeros(2))]
    for (_, b0, v0), (a1, b1, v1) in zip(knots, knots[1:]):
        if 0 <= a1 < frames:
            out[a1:b1] = v1
        start, stop = max(0, b0), min(frames, a1)   # the swing between the two
        if stop > start:
            u = smootherstep((np.arange(start, stop) - (b0 - 1)) / max(1, a1 - (b0 - 1)))
            out[start:stop] = (1.0 - u)[:, None] * v0 + u[:, None] * v1
    return out


def _mm(x: np.ndarray) -> np.ndarray:
    """Metres rounded to the millimetre."""
    return np.round(np.asarray(x, dtype=np.float64), 3)


def sit_ease(motion: Motion) -> np.ndarray:
    """(F,) 0 until the sit's onset (``seat.sit_onset``), easing to 1 at the last frame."""
    frames = motion.num_frames
    onset = min(sit_onset(motion), frames - 2)
    ease = np.zeros(frames)
    ease[onset:] = smootherstep((np.arange(onset, frames) - onset) / max(1, frames - 1 - onset))
    return ease


def legs_depth(motion: Motion, query: MeshQuery, stride: int = VERTEX_STRIDE) -> float:
    """How deep (m) the last frame's legs (every ``stride``-th vertex) lie inside the object (0: clear)."""
    return _depth_at(motion, leg_points(motion.skeleton, stride), query)


def _depth_at(motion: Motion, points: list, query: MeshQuery, step: np.ndarray | None = None) -> float:
    """How deep the last frame's legs (``leg_points``) lie inside the object with the whole
    body moved by ``step`` (3,) (a translation: the rotations stay)."""
    world = motion.forward_kinematics()[1][-1]
    local, root = motion.rotation_matrices()[-1], motion.root_translation[-1]
    root = root if step is None else root + step
    return max(float(_exact_depths(local, root, world[None], leg, p, query)[0]) for leg, p in zip(LEGS, points))


def forward_shift(motion: Motion, vertices: np.ndarray, faces: np.ndarray,
                  query: MeshQuery | None = None) -> np.ndarray | None:
    """(2,) how far (m, horizontal) to move a sitter forward, towards its knees, so that
    its legs clear a seat too deep for them, or None.

    On a deep seat (a sofa, a deep armchair: 0.75 m from the back cushion to the front)
    the model sits at the back, the knees 20 cm behind the seat's front, and no place for
    the feet takes the shins out of the base (measured on the generalisation set: the legs
    10-17 cm inside the object at the end). People sit forward there. The last frame's
    body is tried moved forward by each of ``FORWARD_M`` with its buttocks still on a top
    of the object (``seat.seat_offsets`` within ``SEAT_KEEP_M`` of where they sit now); the
    smallest move whose legs are clear of the object (``INSIDE_M``) is taken, else the one
    whose legs go least deep, if that is ``TIE_M`` better than not moving."""
    from core.generate.seat import buttock_points, seat_offsets, up_facing_points

    vertices = np.asarray(vertices, dtype=np.float64)
    if len(vertices) == 0 or len(faces) == 0 or motion.num_frames < 2:
        return None
    lo, hi = vertices.min(0) - 0.05, vertices.max(0) + 0.05
    joints = motion.forward_kinematics()[0][-1]
    legs = joints[[j for leg in LEGS for j in leg]]
    if not np.any(np.all((legs >= lo) & (legs <= hi), axis=-1)):
        return None
    query = query or object_query(vertices, faces)
    if legs_depth(motion, query, COARSE_STRIDE) <= COARSE_CLEAR_M:
        return None
    points = leg_points(motion.skeleton)
    now = _depth_at(motion, points, query)
    if now <= INSIDE_M:
        return None
    ahead = 0.5 * (joints[LEGS[0][1], :2] + joints[LEGS[1][1], :2]) - joints[0, :2]
    if np.linalg.norm(ahead) < 1e-3:
        return None
    ahead = ahead / np.linalg.norm(ahead)
    tops = up_facing_points(vertices, faces)
    rest, weights, rest_joints = buttock_points(motion.skeleton)
    buttocks = skin(rest, weights, rest_joints, motion.rotation_matrices()[-1], motion.root_translation[-1])[0].numpy()
    sitting = seat_offsets(buttocks, tops)
    if not np.isfinite(sitting):
        return None
    depths = [now]
    for d in FORWARD_M:
        step = np.array([*(d * ahead), 0.0])
        if not abs(seat_offsets(buttocks + step, tops) - sitting) <= SEAT_KEEP_M:
            break                       # off the front of the seat (or onto another top)
        depths.append(_depth_at(motion, points, query, step))
        if depths[-1] <= INSIDE_M:
            break
    best = int(np.argmin(depths))
    if best == 0 or not depths[best] < depths[0] - TIE_M:
        return None
    clear = [i for i, v in enumerate(depths) if v <= INSIDE_M]
    chosen = clear[0] if clear else best
    return FORWARD_M[chosen - 1] * ahead
