"""Settling a sit on its seat: the buttocks put on the seat's top surface.

The guided model reaches the seat, but its last poses often sink into it or hover over
it: measured on 40 library sit scenes (core's body, the path's best candidate), the
buttocks ended 2-5 cm inside chairs and low stools, and on the seats taller than the
training anchors (tables, bar stools, big yoga balls: tops of 0.62-0.78 m) the pelvis
ended 10-32 cm *under* the seat's top, the body through it. The field learned seat
heights to a few centimetres, and only those it saw.

This pass reads the seat from the mesh, not from the model:

* **The seat under the buttocks**: up-facing surface samples of the object (faces whose
  normal points up: a backrest or the sides of a cushion do not count), looked up under
  the central buttock vertices (skinned to the pelvis, below the hips, within
  ``LATERAL_M`` of the body's mid-plane: an armrest beside the hips is not the seat).
  Per vertex the nearest top within ``UP_M`` above it (a body sunk through a table's
  top) or ``DOWN_M`` below it (a body hovering over a low stool); per frame the lift is
  the ``PERCENTILE``-th of those (a vertex over the seat's edge does not decide).
* **Only tops open to the air**: a top with another top straight above it (within
  ``STACK_RADIUS_M`` horizontally, ``STACK_MIN_M`` to ``STACK_MAX_M`` higher: steeper
  than any up-facing face can rise) is a face hidden inside the object, such as the top
  of an armchair's base under its cushion (the library's armchairs are boxes that
  overlap, as many modelled chairs are): on 100 keyed library sits (2026-12-18, night)
  an armchair ended with the buttocks on such a face, 8 cm down in the cushion.
* **When**: from the sit's onset (the last frame the pelvis is within ``ONSET_DROP_M`` of
  its first height) to the end, the last frame's lift eased in (smoothstep), and in no
  frame of that window less than that frame's own depth into the seat (the body never
  goes through the seat on its way down). A lift onto a seat taller than the model sat
  at eases each frame towards the final pelvis height by what that frame lacks of it,
  and no frame is lifted over the motion's highest or final pelvis height: on a 77 cm
  table (2026-12-18) the whole final lift eased in over the approach had put a standing
  pelvis 1.09 m up, both feet off the floor, 30 frames before it sat.
* **The legs**: the feet's pass (``feet.py``) then keeps the planted feet on the floor
  by leg IK; on a seat too tall for the legs they reach as far as they can (a bar
  stool's sitter with straight legs).

The pelvis moves vertically only: where the body goes and how it faces are the model's.
"""

from __future__ import annotations

import numpy as np
import scipy.spatial
import torch

from core.body.skinning import skin
from core.body.template import DEFAULT_SHAPE, load_body_shape
from core.motion.motion import Motion
from core.objects.point_cloud import face_areas, sample_surface_points
from core.skeleton import JOINT_INDEX

PELVIS = JOINT_INDEX["pelvis"]
UP_M = 0.40           # a seat top this far above a buttock vertex at most (a body through a table top)
DOWN_M = 0.15         # ... or this far below it (a body hovering over a low stool)
RADIUS_M = 0.03       # up-facing samples this close (horizontally) to a vertex lie under it
LATERAL_M = 0.10      # buttock vertices within this of the body's mid-plane (not over an armrest)
PERCENTILE = 90.0     # the lift that puts this share of the buttock vertices on or over the seat
MIN_COVER = 0.2       # a seat is under the buttocks when at least this share has a top under it
ONSET_DROP_M = 0.03   # the sit starts when the pelvis leaves its first height by this much
UP = 0.7              # a face whose normal's z is over this faces up
TOP_POINTS = 6000
STACK_RADIUS_M = 0.015   # a top this close (horizontally) under another ...
STACK_MIN_M = 0.02       # ... and this much lower (more than a 45-degree face rises over 1.5 cm) ...
STACK_MAX_M = 0.15       # ... but no more (a footrest under a seat is open to the air) is hidden
SMOOTH_FRAMES = 5
MAX_RISE_M = 0.02     # the pelvis is never lifted more than this over the motion's highest or final height
NEIGHBOURS = 64       # up-facing samples looked at per point (the nearest; within 2 mm of all of them, measured)


def up_facing_points(vertices: np.ndarray, faces: np.ndarray, count: int = TOP_POINTS) -> np.ndarray:
    """(count, 3) seeded samples of the object's up-facing surface (world), or (0, 3)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return np.zeros((0, 3))
    tri = v[f]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = face_areas(v, f)
    up = normal[:, 2] > UP * np.maximum(np.linalg.norm(normal, axis=1), 1e-12)
    if not up.any() or area[up].sum() <= 0:
        return np.zeros((0, 3))
    return sample_surface_points(v, f, count, seed=0, weights=np.where(up, area, 0.0)).astype(np.float64)


def buttock_points(skeleton) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The central buttock vertices at rest, ready for ``skin``: skinned mostly to the
    pelvis, below the hip joints, within ``LATERAL_M`` of the mid-plane (the T-pose's
    x = pelvis x)."""
    rest, weights, rest_joints = load_body_shape(DEFAULT_SHAPE, skeleton).part([PELVIS])
    hips = rest_joints[[JOINT_INDEX["left_hip"], JOINT_INDEX["right_hip"]]]
    keep = (rest[:, 2] < hips[:, 2].mean()) & (np.abs(rest[:, 0] - rest_joints[PELVIS, 0]) < LATERAL_M)
    return rest[keep], weights[keep], rest_joints


def seat_offsets(points: np.ndarray, tops: np.ndarray, tree: scipy.spatial.cKDTree | None = None) -> float:
    """How far (m) to raise ``points`` (S, 3) so that they rest on the seat tops under
    them: positive when sunk, negative when hovering, NaN when no seat is under them."""
    if len(tops) == 0 or len(points) == 0:
        return float("nan")
    return float(seat_offsets_per_frame(points[None], tops, tree)[0])


def seat_offsets_per_frame(points: np.ndarray, tops: np.ndarray, tree: scipy.spatial.cKDTree | None = None) -> np.ndarray:
    """``seat_offsets`` for every frame at once: points (F, S, 3) -> (F,), NaN where no seat
    is under a frame's points. Per point, the up-facing samples within ``RADIUS_M``
    horizontally (the ``NEIGHBOURS`` nearest: the samples lie ~1 cm apart) whose height
    over it lies in [-``DOWN_M``, ``UP_M``]; the nearest of those in height decides."""
    if len(tops) == 0 or points.shape[1] == 0:
        return np.full(points.shape[0], np.nan)
    nearest, _ = _nearest_tops(points, tops, tree or scipy.spatial.cKDTree(tops[:, :2]))
    return _frame_percentile(nearest)


def _nearest_tops(points: np.ndarray, tops: np.ndarray, tree: scipy.spatial.cKDTree) -> tuple[np.ndarray, np.ndarray]:
    """points (F, S, 3) -> ((F, S) the offset to each point's top, inf where none; (F, S)
    that top's index, len(tops) where none): see ``seat_offsets_per_frame``."""
    frames, count = points.shape[:2]
    flat = points.reshape(-1, 3)
    nearest = np.full(len(flat), np.inf)
    chosen = np.full(len(flat), len(tops), dtype=np.int64)
    # only the points that can have a top in their height range within reach (exact:
    # ``_may_have_top``); on a sit, most frames' buttocks are still high over the seat
    asked = np.flatnonzero(_may_have_top(flat, tops))
    if len(asked) == 0:
        return nearest.reshape(frames, count), chosen.reshape(frames, count)
    k = min(NEIGHBOURS, len(tops))
    # the finishing's largest query (64 neighbours of every such buttock vertex in every
    # frame of the sit): on as many threads as torch was given (the same result)
    _, idx = tree.query(flat[asked, :2], k=k, distance_upper_bound=RADIUS_M, workers=max(1, torch.get_num_threads()))
    idx = idx.reshape(len(asked), k)
    # a neighbour not found has the index len(tops): its height reads inf
    dz = np.append(tops[:, 2], np.inf)[idx] - flat[asked, 2, None]
    dz[(dz > UP_M) | (dz < -DOWN_M)] = np.inf
    pick = np.argmin(np.abs(dz), axis=1)[:, None]
    nearest[asked] = np.take_along_axis(dz, pick, axis=1)[:, 0]
    chosen[asked] = np.where(np.isfinite(nearest[asked]), np.take_along_axis(idx, pick, axis=1)[:, 0], len(tops))
    return nearest.reshape(frames, count), chosen.reshape(frames, count)


def _may_have_top(points: np.ndarray, tops: np.ndarray) -> np.ndarray:
    """(P, 3) points, (T, 3) tops -> (P,) False where no top within ``RADIUS_M``
    horizontally lies in the point's height range (``_nearest_tops`` would find none):
    the tops binned on a grid of ``RADIUS_M`` cells, each point tested against the lowest
    and highest top of its cell and the eight around it (every top within reach lies in
    those)."""
    lo = tops[:, :2].min(0) - RADIUS_M
    cell = np.floor((tops[:, :2] - lo) / RADIUS_M).astype(np.int64)
    shape = tuple(cell.max(0) + 2)
    highest = np.full(shape, -np.inf)
    lowest = np.full(shape, np.inf)
    np.maximum.at(highest, (cell[:, 0], cell[:, 1]), tops[:, 2])
    np.minimum.at(lowest, (cell[:, 0], cell[:, 1]), tops[:, 2])
    windows = np.lib.stride_tricks.sliding_window_view
    highest = windows(np.pad(highest, 1, constant_values=-np.inf), (3, 3)).max((-1, -2))
    lowest = windows(np.pad(lowest, 1, constant_values=np.inf), (3, 3)).min((-1, -2))
    at = np.floor((points[:, :2] - lo) / RADIUS_M).astype(np.int64)
    on = np.all((at >= 0) & (at < np.array(shape)), axis=1)
    i, j = np.clip(at[:, 0], 0, shape[0] - 1), np.clip(at[:, 1], 0, shape[1] - 1)
    return on & (highest[i, j] >= points[:, 2] - DOWN_M) & (lowest[i, j] <= points[:, 2] + UP_M)


def _frame_percentile(nearest: np.ndarray) -> np.ndarray:
    """(F, S) offsets (inf: none) -> (F,) each frame's PERCENTILE of its finite ones
    (numpy's linear rule), NaN where under ``MIN_COVER`` of the points have one."""
    frames, count = nearest.shape
    out = np.full(frames, np.nan)
    found = np.isfinite(nearest)
    n = found.sum(1)
    ranked = np.sort(np.where(found, nearest, np.inf), axis=1)
    where = PERCENTILE / 100.0 * np.maximum(n - 1, 0)
    lo = np.floor(where).astype(np.int64)
    hi = np.minimum(lo + 1, np.maximum(n - 1, 0))
    rows = np.arange(frames)
    low, high = ranked[rows, lo], ranked[rows, hi]
    c = (n >= MIN_COVER * count) & (n > 0)   # (the other rows may hold inf)
    out[c] = np.where(hi[c] > lo[c], low[c] + (high[c] - low[c]) * (where[c] - lo[c]), low[c])
    return out


def hidden_tops(tops: np.ndarray, which: np.ndarray, tree: scipy.spatial.cKDTree) -> np.ndarray:
    """(T, 3) up-facing samples (``tree`` on their x, y), (n,) indices -> (n,) True where
    that top has another top straight above it (module docstring): a face hidden inside
    the object."""
    if len(which) == 0:
        return np.zeros(0, dtype=bool)
    k = min(16, len(tops))
    _, idx = tree.query(tops[which, :2], k=k, distance_upper_bound=STACK_RADIUS_M)
    above = np.append(tops[:, 2], -np.inf)[idx.reshape(len(which), k)] - tops[which, 2, None]
    return ((above > STACK_MIN_M) & (above < STACK_MAX_M)).any(1)


def sit_onset(motion: Motion) -> int:
    """The last frame at which the pelvis is still within ``ONSET_DROP_M`` of its first height."""
    pelvis = motion.root_translation[:, 2]
    standing = np.flatnonzero(np.abs(pelvis - pelvis[0]) <= ONSET_DROP_M)
    return int(standing.max()) if len(standing) else 0


def seat_lift(motion: Motion, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) how far to raise the pelvis in each frame (negative: lower it onto the seat);
    zeros when no seat is under the buttocks at the end (see the module docstring)."""
    frames = motion.num_frames
    lift = np.zeros(frames)
    tops = up_facing_points(vertices, faces)
    if len(tops) == 0 or frames < 2:
        return lift
    onset = min(sit_onset(motion), frames - 2)
    window = np.arange(onset, frames)
    rest, weights, rest_joints = buttock_points(motion.skeleton)
    points, _ = skin(rest, weights, rest_joints, motion.rotation_matrices()[window], motion.root_translation[window])
    points = points.numpy()
    tree = scipy.spatial.cKDTree(tops[:, :2])
    nearest, chosen = _nearest_tops(points, tops, tree)
    # a top the buttocks found that lies hidden inside the object: those tops are dropped
    # (every one of them that lies within reach of the buttocks) and the search run again
    used = np.unique(chosen[chosen < len(tops)])
    if hidden_tops(tops, used, tree).any():
        lo = points[..., :2].reshape(-1, 2).min(0) - RADIUS_M
        hi = points[..., :2].reshape(-1, 2).max(0) + RADIUS_M
        near = np.flatnonzero(np.all((tops[:, :2] >= lo) & (tops[:, :2] <= hi), axis=1))
        tops = np.delete(tops, near[hidden_tops(tops, near, tree)], axis=0)
        if len(tops) == 0:
            return lift
        tree = scipy.spatial.cKDTree(tops[:, :2])
        nearest, _ = _nearest_tops(points, tops, tree)
    depth = _frame_percentile(nearest)
    final = depth[-1]
    if not np.isfinite(final):
        return lift
    t = (window - onset) / max(1, frames - 1 - onset)
    ease = t * t * (3 - 2 * t)
    pelvis = motion.root_translation[window, 2]
    if final > 0:
        # raised onto a seat taller than the model sat at: each frame eases towards the
        # final height by what it lacks of it, so the pelvis ends there and is never
        # lifted over it (a walk that crouches a little before it sits does not float)
        end_height = pelvis[-1] + final
        eased = np.maximum(0.0, end_height - pelvis) * ease
    else:
        eased = final * ease
    # never through the seat on the way down: a frame sunk deeper than the ramp is lifted
    # by its own depth (then smoothed over ``SMOOTH_FRAMES``, the last frame kept) ...
    need = np.where(np.isfinite(depth) & (depth > 0), np.maximum(eased, depth), eased)
    # ... but no higher than the motion stood or ends (``MAX_RISE_M`` over that): a body
    # walking past under a table's top is not lifted through it
    ceiling = max(float(motion.root_translation[:, 2].max()), float(pelvis[-1] + final)) + MAX_RISE_M
    need = np.minimum(need, np.maximum(ceiling - pelvis, 0.0))
    pad = SMOOTH_FRAMES // 2
    smooth = np.convolve(np.pad(need, pad, mode="edge"), np.ones(SMOOTH_FRAMES) / SMOOTH_FRAMES, mode="valid")
    smooth = np.maximum(smooth, need * (need > 0))   # smoothing must not sink it again
    smooth[-1] = final
    lift[window] = smooth
    return lift
