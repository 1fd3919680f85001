"""Finishing the feet: soles on the floor, planted feet that stay planted, by leg IK.

A generated motion's legs and root path are predicted separately, so its feet slide
over the floor, and its soles (not only its toe joints: the body's toe joint is 3 cm
above its sole) dip through it. This pass, run on every motion the generation path
returns (``GenerationRequest.finish_feet``) and by the add-on's Clean Up Feet:

1. **Soles.** Each foot's sole is the body template's plantar vertices (fitted to the
   motion's skeleton), skinned in every frame: its lowest point is the foot's height
   above the floor (z = 0).
2. **Planted frames**, per foot, with hysteresis (a sliding foot counts as planted, a
   foot lifted for one frame does not split a span): a foot becomes planted when its
   sole is within ``enter_height`` of the floor and its toe's horizontal speed is under
   ``enter_speed``; it stays planted while under ``exit_height`` and ``exit_speed``.
3. **Where each foot should be.** Over a planted span the toe holds one place (where the
   foot ends, for a span that reaches the last frame: the contact the model aimed for;
   where the character stands, for one that starts the motion; else the span's mean:
   the smallest leg adjustments) and the sole rests on the floor. The shift is faded in
   before and out after each span while the foot is in the air. Between two planted
   spans a step's swing foot is lifted to clear the floor (``swing_clearance`` at
   mid-swing: the generated walk shuffles). In every frame no sole goes below the floor.
   Nothing above the feet goes below the floor either (a hand reaching under a low box,
   a knee): the body is raised by that much, smoothly, before the legs are solved.
4. **Legs.** A two-bone IK of thigh and shin (hip fixed, knee kept in its bending plane)
   moves the ankle by that shift, the foot keeps its world orientation. The pelvis path
   and every joint above the hips stay as generated, so where the body goes and how it
   meets the object are unchanged. Where a leg cannot reach (stretched straight), the
   pelvis is lowered or raised by what is left over, smoothly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from core.body.skinning import skin
from core.body.template import DEFAULT_SHAPE, load_body_shape
from core.motion.motion import Motion
from core.rotations import quat_from_matrix
from core.skeleton import JOINT_INDEX, PARENTS, Skeleton, forward_kinematics

# (hip, knee, ankle, toe) of each leg: left, right.
LEGS = tuple(tuple(JOINT_INDEX[f"{side}_{j}"] for j in ("hip", "knee", "ankle", "foot"))
             for side in ("left", "right"))
KNEE_FORWARD = np.array([0.0, 1.0, 0.0])  # our T-pose faces +Y: a knee bends that way
SOLE_BAND_M = 0.015      # rest vertices this close to the foot's lowest are its sole
TURNED_DEG = 30.0        # a foot turned more than this from upright may have a lowest point off its sole
UPPER_STRIDE = 2         # every 2nd vertex of the body above the feet checked against the floor
# ... in the frames where a joint other than the feet's is this low: the hand reaches
# ~20 cm past the wrist joint (no finger joints), so a wrist 16-25 cm up can put the
# fingers through the floor (measured: 12 cm flat parcels keyed, fingers 2.4-3.1 cm under it
# with 15 cm here)
NEAR_FLOOR_M = 0.25
FOOT_WEIGHT = 0.5        # ... and at least this much skinned to the foot's ankle and toe
# the body above the feet is kept this far over the floor: a character's hands are not
# the motion body's (measured on the default character's keyed lifts of 12 cm parcels:
# its hands 1.5-3.4 cm lower than this body's), so touching the floor here went through it there
UPPER_CLEARANCE_M = 0.02

@dataclass(frozen=True)
class FootContactConfig:
    """Planted detection on the sole's height above the floor (m) and the toe's
    horizontal speed (m/s), span and fade lengths (s)."""

    enter_height: float = 0.03
    exit_height: float = 0.05
    # Generated sliding reaches ~1-2 cm/frame (0.3-0.6 m/s); a swinging foot moves at
    # 2-4 m/s, so a high entry speed still separates the two.
    enter_speed: float = 0.6
    exit_speed: float = 0.9
    min_span_s: float = 0.1
    fade_s: float = 0.1
    # a step's swing: the sole at least this high at mid-swing (m), for steps of at
    # least ``min_step`` (m) that take at most ``max_swing_s``
    swing_clearance: float = 0.05
    # ... reached within this long (s) of lift-off and of touch-down: the sole then passes
    # 0.5 -> 3 cm in 0.07 s, as real CMU walking lifts off (median of 67 lift-offs in 30
    # clips: 0.067 s; touch-downs 0.23 s). A sin(pi t) lift over the whole swing rose that
    # far in 0.26 s on a 1.3 s swing (a sit's turn): the toe crept up at 0.1 m/s, a foot
    # hovering 1-3 cm over the floor for 8 frames (keyed library sits: planted-sole p95 2.2 cm)
    swing_ramp_s: float = 0.2
    min_step: float = 0.03
    max_swing_s: float = 2.0
    # a foot sliding while the other swings is held (gait_contacts) over at most this
    # much of its generated path (m)
    max_hold: float = 0.5
    min_swing_s: float = 0.2
    # no frame of a planted span lies farther than this (m) from where it holds the toe
    max_offset: float = 0.15
    # walking keeps a foot down: where both feet would swing at once, one of them holds
    # on (``one_foot_down``) while its own swing keeps at least this long (s) ...
    min_kept_swing_s: float = 0.1
    # ... and where neither can, the lower sole rises no higher than this (m) by the
    # swings' clearance: two swings 5 cm up at once made both soles leave the floor together
    both_swing_height: float = 0.02

@dataclass(frozen=True)
class FinishedFeet:
    motion: Motion            # the finished motion
    contacts: np.ndarray      # (F, 2) bool planted frames (left, right)
    soles_before: np.ndarray  # (F, 2) lowest sole height per foot before, m
    soles_after: np.ndarray   # (F, 2) ... after

@dataclass(frozen=True)
class SolePoints:
    """The plantar vertices of each foot at rest: (rest vertices (S, 3), weights (S, 22),
    rest joints (22, 3)) per foot, left then right."""

    feet: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]

def sole_points(skeleton: Skeleton, band_m: float = SOLE_BAND_M) -> SolePoints:
    """The sole vertices of the default body fitted to ``skeleton`` (the body is cached
    per skeleton by ``load_body_shape``): each foot's vertices within ``band_m`` of its
    lowest at rest; ``band_m`` = inf: the whole foot (``whole_feet``)."""
    body = load_body_shape(DEFAULT_SHAPE, skeleton)
    feet = []
    for _, _, ankle, toe in LEGS:
        rest, weights, rest_joints = body.part((ankle, toe), FOOT_WEIGHT)
        sole = rest[:, 2] <= rest[:, 2].min() + band_m
        feet.append((rest[sole], weights[sole], rest_joints))
    return SolePoints(tuple(feet))


def whole_feet(skeleton: Skeleton) -> SolePoints:
    """Every vertex of each foot: what must stay over the floor. A foot the model turned
    far over puts its heel's back under the sole's plane (measured on a library table
    sit, keyed: the right foot 153 degrees round for five frames, an ankle vertex 3.7 cm
    up at rest 1.9 cm under the floor while the soles were on it)."""
    return sole_points(skeleton, np.inf)


def feet_lowest(local_rotations: np.ndarray, root: np.ndarray, soles: np.ndarray, world_rot: np.ndarray,
                skeleton: Skeleton) -> np.ndarray:
    """(F, 2) each whole foot's lowest point (``whole_feet``), given its soles' (F, 2)
    heights and the (F, 22, 3, 3) world rotations: the whole foot is skinned only in the
    frames where its ankle or toe is turned more than ``TURNED_DEG`` from upright;
    elsewhere a sole vertex is the lowest (measured over 20,000 random turns of the
    default foot: none within 40 degrees of upright had any other vertex lower)."""
    out = np.array(soles, dtype=np.float64)
    feet = None
    for k, (_, _, ankle, toe) in enumerate(LEGS):
        up = np.minimum(world_rot[:, ankle, 2, 2], world_rot[:, toe, 2, 2])   # cos of the larger turn
        turned = np.flatnonzero(up < np.cos(np.radians(TURNED_DEG)))
        if len(turned):
            feet = feet or whole_feet(skeleton)
            rest, weights, rest_joints = feet.feet[k]
            vertices, _ = skin(rest, weights, rest_joints, local_rotations[turned], root[turned])
            out[turned, k] = np.minimum(out[turned, k], vertices[..., 2].amin(-1).numpy())
    return out

def sole_depth(skeleton: Skeleton) -> float:
    """How far (m) the default body's soles lie below its lowest foot joint at rest (the
    toe joint stands ~3 cm over the sole): the finished motion puts the soles on the
    floor, so a character keyed from it must put its own soles there, not its joints."""
    from core.skeleton import FOOT_JOINTS

    rest_joints = load_body_shape(DEFAULT_SHAPE, skeleton).rest_joints
    lowest_sole = min(float(rest[:, 2].min()) for rest, _, _ in sole_points(skeleton).feet)
    return float(rest_joints[list(FOOT_JOINTS), 2].min()) - lowest_sole

def upper_body_low(local_rotations: np.ndarray, root: np.ndarray, skeleton: Skeleton,
                   joints: np.ndarray | None = None) -> np.ndarray:
    """(F,) the lowest point of the body above the feet (hands, knees, shins, the rest;
    every ``UPPER_STRIDE``-th vertex) per frame; only frames with a joint other than the
    feet's within ``NEAR_FLOOR_M`` of the floor are skinned (the others get that joint's
    height: no vertex lies farther than that below its nearest joint, the hand's fingers
    below the wrist included). ``joints``: (F, 22, 3) world
    positions if known."""
    if joints is None:   # (from the rotation matrices themselves: no round trip through quaternions)
        joints = forward_kinematics(torch.from_numpy(np.asarray(local_rotations, np.float64)),
                                    torch.from_numpy(np.asarray(root, np.float64)), skeleton.offsets)[0].numpy()
    feet = {j for leg in LEGS for j in leg[2:]}
    others = [j for j in range(22) if j not in feet]
    low = joints[:, others, 2].min(1)
    near = np.flatnonzero(low < NEAR_FLOOR_M)
    if len(near):
        rest, weights, rest_joints = load_body_shape(DEFAULT_SHAPE, skeleton).part(
            [j for leg in LEGS for j in leg[2:]], outside=True)
        step = slice(None, None, UPPER_STRIDE)
        vertices, _ = skin(rest[step], weights[step], rest_joints, local_rotations[near], root[near])
        low = low.copy()
        low[near] = vertices[..., 2].amin(-1).numpy()
    return low

def sole_heights(local_rotations: np.ndarray, root: np.ndarray, soles: SolePoints) -> np.ndarray:
    """(F, 22, 3, 3) local rotations, (F, 3) root -> (F, 2) the lowest sole point's height
    of each foot."""
    # both feet in one skinning (one forward kinematics): their rest joints are the same body's
    rest = np.concatenate([foot[0] for foot in soles.feet])
    weights = np.concatenate([foot[1] for foot in soles.feet])
    vertices, _ = skin(rest, weights, soles.feet[0][2], local_rotations, root)
    heights = vertices[..., 2].numpy()
    ends = np.cumsum([len(foot[0]) for foot in soles.feet])[:-1]
    return np.stack([part.min(-1) for part in np.split(heights, ends, axis=-1)], axis=-1)

def horizontal_speed(points: np.ndarray, fps: float) -> np.ndarray:
    """(F, 3) positions -> (F,) horizontal speed in m/s (central differences)."""
    if len(points) < 2:
        return np.zeros(len(points))
    return np.linalg.norm(np.gradient(points[:, :2], axis=0), axis=-1) * fps

def spans(mask: np.ndarray) -> list[tuple[int, int]]:
    """(F,) bool -> [(start, stop)] of the runs of True (stop exclusive)."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]

def planted_mask(height: np.ndarray, speed: np.ndarray, fps: float,
                 config: FootContactConfig = FootContactConfig()) -> np.ndarray:
    """(F,) bool: planted frames of one foot, from its sole height above the floor (F,)
    and its horizontal speed (F,), with hysteresis and short spans dropped."""
    planted = np.zeros(len(height), dtype=bool)
    on = False
    for t in range(len(height)):
        if on:
            on = height[t] < config.exit_height and speed[t] < config.exit_speed
        else:
            on = height[t] < config.enter_height and speed[t] < config.enter_speed
        planted[t] = on
    min_len = max(1, int(round(config.min_span_s * fps)))
    for a, b in spans(planted):
        if b - a < min_len:
            planted[a:b] = False
    return planted

def steps_of_foot(planted: np.ndarray, height: np.ndarray, toe_xy: np.ndarray, fps: float,
                  config: FootContactConfig = FootContactConfig()) -> np.ndarray:
    """(F,) planted frames of one foot -> its steps: a foot low on the floor at the first
    or the last frame is planted there (the character stands where it starts; the
    generated motion ends in the contact it aimed for, and a foot still sliding into it
    would otherwise skate to the end), and two planted spans less than ``min_step``
    apart with at most ``max_swing_s`` between them are one (a flicker of the generated
    foot, not a step). height: (F,) sole heights; toe_xy: (F, 2) the toe's positions."""
    planted = np.array(planted, dtype=bool)
    if len(planted) == 0:
        return planted
    for end in (0, -1):
        if height[end] < config.exit_height:
            planted[end] = True
    joined = spans(planted)
    for (a0, b), (a, b1) in zip(joined, joined[1:]):
        # apart by where the two spans hold the foot (what the swing would have to cover)
        apart = np.hypot(*(span_anchor(toe_xy, a, b1) - span_anchor(toe_xy, a0, b)))
        if a - b <= config.max_swing_s * fps and apart < config.min_step:
            planted[b:a] = True
    # a step needs time in the air: a swing shorter than ``min_swing_s`` between two
    # holds takes frames from both (each keeps at least one), else the foot would jump
    # between its two holds along the floor
    min_swing = int(round(config.min_swing_s * fps))
    stepped = spans(planted)
    for (a0, b), (a, b1) in zip(stepped, stepped[1:]):
        missing = min_swing - (a - b)
        if missing > 0:
            left = min(missing // 2, b - a0 - 1)
            right = min(missing - left, b1 - a - 1)
            planted[b - left:a + right] = False
    return planted


def span_anchor(xy: np.ndarray, a: int, b: int) -> np.ndarray:
    """Where a foot planted over frames [a, b) is held, from its toe's positions (F, 2):
    for a span that reaches the end, where the foot ends (the contact the model aimed
    for); for one that starts the motion, where the character stands; else the span's
    mean (the smallest leg adjustments)."""
    if b == len(xy):
        return xy[-1]
    if a == 0:
        return xy[0]
    return xy[a:b].mean(0)


def _trim_to_reach(planted: np.ndarray, xy: np.ndarray, max_offset: float) -> np.ndarray:
    """(F,) planted frames with each span's ends trimmed where the generated toe lies
    more than ``max_offset`` from where the span holds it (a foot pinned where the
    character stood while the generated one slid on: the leg cannot reach it)."""
    out = planted.copy()
    for a, b in spans(planted):
        near = np.linalg.norm(xy[a:b] - span_anchor(xy, a, b), axis=-1) <= max_offset
        if not near.any():
            out[a:b] = False
            continue
        first, last = int(np.argmax(near)), len(near) - 1 - int(np.argmax(near[::-1]))
        out[a:a + first] = False
        out[a + last + 1:b] = False
    return out


def _path_length(xy: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(xy, axis=0), axis=-1)))


def gait_contacts(planted: np.ndarray, heights: np.ndarray, toe_xy: np.ndarray, fps: float,
                  config: FootContactConfig = FootContactConfig()) -> np.ndarray:
    """(F, 2) planted frames of both feet -> the steps they take.

    The generated walk often slides one foot along the floor for seconds while the other
    steps (measured on a library sit: the right sole within 3 cm of the floor for 63
    frames at 2-6 cm per frame). Walking does not do that: while one foot swings the
    other stands. So a foot low on the floor (sole under ``exit_height``) while the
    other is not planted is planted too -- where the other foot is also low and free,
    the slower one -- unless that span's toe would be held over more than ``max_hold``
    of its path (a body carried far past one foot is not a step). Then ``steps_of_foot``
    per foot, and each span's ends trimmed to where its generated toe lies within
    ``max_offset`` of its hold. heights: (F, 2) sole heights; toe_xy: (F, 2, 2) toes."""
    planted = np.array(planted, dtype=bool)
    frames = len(planted)
    speed = np.stack([horizontal_speed(np.concatenate([toe_xy[:, k], np.zeros((frames, 1))], 1), fps)
                      for k in range(2)], axis=1)
    low = heights < config.exit_height
    free = low & ~planted
    wants = free & ~planted[:, ::-1]
    both = wants[:, 0] & wants[:, 1]
    slower = speed[:, 0] <= speed[:, 1]
    wants[both & ~slower, 0] = False
    wants[both & slower, 1] = False
    min_len = max(1, int(round(config.min_span_s * fps)))
    out = planted.copy()
    for k in range(2):
        for a, b in spans(wants[:, k]):
            if b - a >= min_len and _path_length(toe_xy[a:b, k]) <= config.max_hold:
                out[a:b, k] = True
    steps = np.stack([_trim_to_reach(steps_of_foot(out[:, k], heights[:, k], toe_xy[:, k], fps, config), toe_xy[:, k],
                                     config.max_offset) for k in range(2)], axis=1)
    return one_foot_down(steps, toe_xy, fps, config)


def _hold_cost(xy: np.ndarray, a: int, b: int) -> float:
    """How far (m) the toe strays from where a foot planted over [a, b) is held."""
    return float(np.linalg.norm(xy[a:b] - span_anchor(xy, a, b), axis=-1).max())


def one_foot_down(contacts: np.ndarray, toe_xy: np.ndarray, fps: float,
                  config: FootContactConfig = FootContactConfig()) -> np.ndarray:
    """(F, 2) planted frames -> the same with no frame where both feet swing, where
    that can be had: walking has no flight (measured on 30 library lifts: the two
    feet's swings overlapped in nearly every motion, both soles 4-5 cm up together
    after the swings' lift, a hop). Over each run of frames where both feet are free,
    one foot holds on: the span before the run is carried through it (the foot lifts
    off later) or the span after it starts at the run's first frame (it lands sooner),
    whichever keeps the held toe nearest its generated path, so long as that foot's swing
    keeps ``min_kept_swing_s`` and the toe stays within ``max_offset`` of its hold.
    toe_xy: (F, 2, 2) the toes' horizontal positions."""
    out = np.array(contacts, dtype=bool)
    frames = len(out)
    kept = max(2, int(round(config.min_kept_swing_s * fps)))
    for _ in range(frames):
        free = ~out[:, 0] & ~out[:, 1]
        best = None
        for s, e in spans(free):
            options = []
            for k in range(2):
                swing = next((ab for ab in spans(~out[:, k]) if ab[0] <= s and e <= ab[1]), None)
                if swing is None:
                    continue
                b, a = swing
                if b > 0 and a - e >= kept:       # lifts off later: the span before reaches e
                    start = spans(out[:b, k])[-1][0]
                    options.append((_hold_cost(toe_xy[:, k], start, e), k, start, e))
                if a < frames and s - b >= kept:  # lands sooner: the span after starts at s
                    stop = next(y for x, y in spans(out[:, k]) if x == a)
                    options.append((_hold_cost(toe_xy[:, k], s, stop), k, s, stop))
            options = [o for o in options if o[0] <= config.max_offset]
            if options:
                best = min(options)
                break
        if best is None:
            break
        _, k, a, b = best
        out[a:b, k] = True
    return out


def _fade(n: int) -> np.ndarray:
    """(n,) weights falling linearly from nearly 1 to nearly 0 (never reaching either)."""
    return 1.0 - np.arange(1, n + 1) / (n + 1)

def smootherstep(u: np.ndarray) -> np.ndarray:
    """smootherstep: 0 -> 1 with zero slope and curvature at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (u * (6.0 * u - 15.0) + 10.0)


def _arc_points(path: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """(P, 2) a polyline, (n,) arc lengths along it -> (n, 2) the points there."""
    cumulative = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=-1))])
    return np.stack([np.interp(lengths, cumulative, path[:, d]) for d in range(2)], axis=-1)


def _lift_swing(shift: np.ndarray, soles: np.ndarray, xy: np.ndarray, lift_off: np.ndarray, touch_down: np.ndarray,
                fps: float, config: FootContactConfig) -> None:
    """A step's swing lifts the foot and moves it while it is up: between two planted spans
    that lie ``min_step`` apart, the sole keeps at least ``swing_clearance`` over the floor,
    reached by a quarter sine within ``swing_ramp_s`` of lift-off and of touch-down (a
    swing shorter than two ramps: sin(pi t), t from 0 at lift-off to 1 at touch-down),
    and the toe travels the swing's path re-timed so that it leaves and meets the floor
    vertically: it covers the path's length by ``smootherstep`` while the lift is above
    half its height. The generated walk
    shuffles (its swing foot barely leaves the floor, measured: the sole under 2.5 cm while
    moving at 4-7 cm per frame, where real CMU walking keeps it there at 0.14): no holding
    of planted feet repairs that.
    shift: (n, 3) the swing frames' shifts, changed in place; soles: (n,) their sole
    heights; xy: (n, 2) the toe's generated horizontal positions."""
    n = len(shift)
    if n < 2 or n > config.max_swing_s * fps or np.hypot(*(touch_down - lift_off)) < config.min_step:
        return
    # seconds from lift-off (the last planted frame) and to touch-down (the next planted one)
    since = np.arange(1, n + 1) / fps
    until = (n + 1) / fps - since
    edge = np.minimum(since, until)
    # a swing shorter than two ramps: sin(pi t) over the whole of it
    ramp = max(1e-6, min(config.swing_ramp_s, 0.5 * (n + 1) / fps))
    floor = config.swing_clearance * np.sin(0.5 * np.pi * np.minimum(1.0, edge / ramp))
    shift[:, 2] += np.maximum(0.0, floor - (soles + shift[:, 2]))
    path = np.concatenate([lift_off[None], xy + shift[:, :2], touch_down[None]])
    total = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=-1)))
    start = ramp / 3.0  # half height (sin(pi / 6) = 1/2)
    progress = smootherstep((since - start) / max(1e-9, (n + 1) / fps - 2.0 * start))
    shift[:, :2] = _arc_points(path, total * progress) - xy


def foot_shifts(toes: np.ndarray, soles: np.ndarray, contacts: np.ndarray, fps: float,
                config: FootContactConfig = FootContactConfig(), lowest: np.ndarray | None = None) -> np.ndarray:
    """(F, 2, 3) how far each foot must move (see the module docstring, step 3).

    toes: (F, 2, 3) toe joints; soles: (F, 2) sole heights; contacts: (F, 2) planted;
    lowest: (F, 2) each whole foot's lowest point (``whole_feet``; default the soles):
    no foot ends under the floor."""
    frames = toes.shape[0]
    shifts = np.zeros((frames, 2, 3))
    fade = int(round(config.fade_s * fps))
    for k in range(2):
        xy = toes[:, k, :2]
        held = []
        for a, b in spans(contacts[:, k]):
            anchor = span_anchor(xy, a, b)
            span = np.concatenate([anchor - xy[a:b], -soles[a:b, k, None]], axis=1)  # toe still, sole on the floor
            held.append((a, b, span))
            n_out = max(0, min(fade, frames - b))
            shifts[b:b + n_out, k] += _fade(n_out)[:, None] * span[-1]
            n_in = max(0, min(fade, a))
            shifts[a - n_in:a, k] += _fade(n_in)[::-1, None] * span[0]
        for a, b, span in held:  # inside a span its own shift holds, whatever fades overlap it
            shifts[a:b, k] = span
        for (_, b, before), (a, _, after) in zip(held, held[1:]):
            _lift_swing(shifts[b:a, k], soles[b:a, k], xy[b:a], xy[b - 1] + before[-1, :2], xy[a] + after[0, :2], fps, config)
    _one_sole_low(shifts, soles, contacts, config.both_swing_height, toes[..., :2])
    floor = soles if lowest is None else lowest
    for k in range(2):  # no sole, nor any of the foot, below the floor, planted or not
        shifts[:, k, 2] = np.maximum(shifts[:, k, 2], -floor[:, k])
    return shifts


def _one_sole_low(shifts: np.ndarray, soles: np.ndarray, contacts: np.ndarray, height: float,
                  toe_xy: np.ndarray) -> None:
    """Where both feet swing at once (``one_foot_down`` could not hold either), the lower
    sole is raised by the swings' lift to at most ``height`` over the floor (or where it
    was generated, if higher): a foot stays near the floor. shifts (F, 2, 3) in place;
    soles (F, 2) heights before; contacts (F, 2) planted; toe_xy (F, 2, 2) the toes before
    the shifts (which of two level feet moves less)."""
    free = ~contacts[:, 0] & ~contacts[:, 1]
    if not free.any():
        return
    after = soles + shifts[..., 2]
    f = np.flatnonzero(free)
    # the lower foot in each frame, compared at a millimetre: two swings at their clearance
    # are level, and the plain minimum flipped between them on float rounding (the add-on's
    # and the evaluation's same candidate); of level ones the slower (a foot kept low while
    # it travels slides: the one landing sooner, or one foot per run, raised the keyed sole
    # skating of 100 library sits 0.068 -> 0.076 / 0.087)
    level = np.round(after[f, 0], 3) == np.round(after[f, 1], 3)
    k = np.where(np.round(after[f, 0], 3) < np.round(after[f, 1], 3), 0, 1)
    if level.any():
        moved = toe_xy + shifts[..., :2]
        speed = np.round(np.linalg.norm(np.gradient(moved, axis=0), axis=-1), 3)   # (F, 2) m per frame
        k[level] = np.where(speed[f[level], 1] < speed[f[level], 0], 1, 0)
    limit = np.maximum(height, soles[f, k])
    excess = np.maximum(0.0, after[f, k] - limit)
    shifts[f, k, 2] -= np.minimum(excess, np.maximum(0.0, shifts[f, k, 2]))  # only the lift is taken back

def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)

def _plane_frame(along: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """(N, 3, 3) orthonormal frames with columns (along, normal x along, normal)."""
    x = _unit(along)
    z = _unit(normal)
    return np.stack([x, np.cross(z, x), z], axis=-1)

def two_bone_ik(hip: np.ndarray, knee: np.ndarray, ankle: np.ndarray, target: np.ndarray,
                pole_hint: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bend a leg so its ankle reaches ``target`` (as near as the leg's length allows).

    All inputs (N, 3) world positions; ``pole_hint`` (N, 3) is the knee's forward
    direction, used only where the leg is straight. The hip stays; the knee stays in the
    leg's bending plane (turned about the hip-target line only as far as needed).
    Returns (knee', ankle', R_thigh, R_shin): new positions (N, 3) and the world
    rotations (N, 3, 3) to apply on top of the thigh's and the shin's.
    """
    l1 = np.linalg.norm(knee - hip, axis=-1)
    l2 = np.linalg.norm(ankle - knee, axis=-1)
    line = _unit(ankle - hip)
    pole = (knee - hip) - np.sum((knee - hip) * line, -1, keepdims=True) * line
    straight = np.linalg.norm(pole, axis=-1) < 1e-4
    pole[straight] = pole_hint[straight]
    to_target = target - hip
    d = np.clip(np.linalg.norm(to_target, axis=-1), np.abs(l1 - l2) + 1e-6, (l1 + l2) * 0.9999)
    u = _unit(to_target)
    p = _unit(pole - np.sum(pole * u, -1, keepdims=True) * u)
    cos_a = np.clip((l1 ** 2 + d ** 2 - l2 ** 2) / (2 * l1 * d), -1.0, 1.0)
    new_knee = hip + l1[:, None] * (cos_a[:, None] * u + np.sqrt(1 - cos_a ** 2)[:, None] * p)
    new_ankle = hip + d[:, None] * u
    old_normal = np.cross(ankle - hip, pole)
    flat = np.linalg.norm(old_normal, axis=-1) < 1e-9  # the hint lies along the leg too
    old_normal[flat] = np.cross(line[flat], [1.0, 0.0, 0.0])
    new_normal = np.cross(u, p)
    r_thigh = _plane_frame(new_knee - hip, new_normal) @ np.swapaxes(_plane_frame(knee - hip, old_normal), -1, -2)
    r_shin = _plane_frame(new_ankle - new_knee, new_normal) @ np.swapaxes(
        _plane_frame(ankle - knee, old_normal), -1, -2)
    return new_knee, new_ankle, r_thigh, r_shin

def local_from_world(world_rot: np.ndarray) -> np.ndarray:
    """(F, 22, 3, 3) world rotations -> local (parent^T world)."""
    local = world_rot.copy()
    for j in range(1, 22):
        local[:, j] = np.swapaxes(world_rot[:, PARENTS[j]], -1, -2) @ world_rot[:, j]
    return local

def _smooth_max(x: np.ndarray, width: int) -> np.ndarray:
    """(F,) -> (F,) a running maximum over ``width`` frames, then a box average: smooth,
    and nowhere below ``x`` by more than the averaging takes off."""
    if width <= 1:
        return x
    pad = width // 2
    padded = np.pad(x, pad, mode="edge")
    m = np.array([padded[i:i + width].max() for i in range(len(x))])
    padded = np.pad(m, pad, mode="edge")
    return np.convolve(padded, np.ones(width) / width, mode="valid")[:len(x)]

def finish_feet(motion: Motion, config: FootContactConfig = FootContactConfig(),
                pelvis_lift: np.ndarray | None = None, toe_offsets: np.ndarray | None = None) -> FinishedFeet:
    """Soles on the floor and planted feet held still (see the module docstring).

    motion: world frame, floor at z = 0 (any frame rate). pelvis_lift: (F,) metres to
    raise the whole body by (``seat.seat_lift``; negative lowers it onto a seat) after the
    planted frames are found, so the legs bend to keep planted feet on the floor.
    toe_offsets: (F, 2, 2) horizontal metres to move each toe (left, right) by
    (``legs_clear.leg_offsets``: the shins out of a seat's base); the planted feet are held
    where the moved toes lead."""
    fps = motion.fps
    local = motion.rotation_matrices()
    root = motion.root_translation.copy()
    soles = sole_points(motion.skeleton)
    before = sole_heights(local, root, soles)
    frames = motion.num_frames
    if frames < 3:
        return FinishedFeet(motion, np.zeros((frames, 2), dtype=bool), before, before)
    joints, world_rot = motion.forward_kinematics()
    feet_before = feet_lowest(local, root, before, world_rot, motion.skeleton)
    contacts = np.stack([planted_mask(before[:, k], horizontal_speed(joints[:, toe], fps), fps, config)
                         for k, (_, _, _, toe) in enumerate(LEGS)], axis=1)
    toes = [leg[3] for leg in LEGS]
    contacts = gait_contacts(contacts, before, joints[:, toes, :2], fps, config)
    lifted, feet_lifted = before, feet_before
    # nothing above the feet under the floor either (a hand reaching under a low box):
    # the body rises by that much, the legs then keep the planted feet down
    under = np.maximum(0.0, UPPER_CLEARANCE_M - upper_body_low(local, root, motion.skeleton, joints))
    if under.max() > 1e-3:
        rise = _smooth_max(under, max(1, int(round(config.fade_s * fps))) | 1)
        pelvis_lift = rise if pelvis_lift is None else np.maximum(np.asarray(pelvis_lift, np.float64), rise)
    if pelvis_lift is not None:
        lift = np.asarray(pelvis_lift, dtype=np.float64)
        root[:, 2] += lift
        joints[:, :, 2] += lift[:, None]
        lifted, feet_lifted = before + lift[:, None], feet_before + lift[:, None]
    toe_path = joints[:, [leg[3] for leg in LEGS]]
    if toe_offsets is not None:
        # the feet follow the moved toes: held where they lead, the offsets carried outside the holds
        moved = np.concatenate([np.asarray(toe_offsets, np.float64), np.zeros((frames, 2, 1))], axis=-1)
        shifts = moved + foot_shifts(toe_path + moved, lifted, contacts, fps, config, feet_lifted)
    else:
        shifts = foot_shifts(toe_path, lifted, contacts, fps, config, feet_lifted)
    changed = False
    for k, (hip, knee, ankle, _) in enumerate(LEGS):
        f = np.flatnonzero(np.any(np.abs(shifts[:, k]) > 1e-9, axis=-1))
        if len(f) == 0:
            continue
        changed = True
        pole_hint = np.einsum("fij,j->fi", world_rot[f, knee], KNEE_FORWARD)
        _, _, r_thigh, r_shin = two_bone_ik(joints[f, hip], joints[f, knee], joints[f, ankle],
                                            joints[f, ankle] + shifts[f, k], pole_hint)
        world_rot[f, hip] = r_thigh @ world_rot[f, hip]
        world_rot[f, knee] = r_shin @ world_rot[f, knee]
        # world_rot[f, ankle] stays: the foot keeps its orientation
    if changed:
        new_local = local_from_world(world_rot)
        legs = [j for leg in LEGS for j in leg[:3]]
        local[:, legs] = new_local[:, legs]
    after = sole_heights(local, root, soles)
    # what IK could not do (a leg stretched straight; a knee the IK bent through the
    # floor): move the pelvis by the rest
    # (the feet's world rotations are the IK's: the ankles keep theirs, so do the toes)
    below = np.maximum(0.0, np.maximum(-feet_lowest(local, root, after, world_rot, motion.skeleton).min(1),
                                       -upper_body_low(local, root, motion.skeleton)))
    if below.max() > 1e-3:
        root[:, 2] += _smooth_max(below, max(1, int(round(config.fade_s * fps))) | 1)
        after = sole_heights(local, root, soles)
    rotations = quat_from_matrix(local)
    finished = Motion(rotations, root, motion.skeleton, fps)
    return FinishedFeet(finished, contacts, before, after)

def planted_slide_cm_per_frame(joints: np.ndarray, contacts: np.ndarray, fps: float) -> float:
    """Mean horizontal slide of the planted toes, centimetres per frame at 30 fps.

    joints: (F, 22, 3); contacts: (F, 2) planted frames (a step counts when the foot is
    planted on both of its frames)."""
    joints = np.asarray(joints, dtype=np.float64)
    total, count = 0.0, 0
    for k, (_, _, _, toe) in enumerate(LEGS):
        step = np.linalg.norm(np.diff(joints[:, toe, :2], axis=0), axis=-1)
        both = contacts[1:, k] & contacts[:-1, k]
        total += float(step[both].sum())
        count += int(both.sum())
    return 100.0 * total / max(1, count) * (fps / 30.0)
