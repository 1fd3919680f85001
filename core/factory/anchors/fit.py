"""Fitting an object under an anchor pose (the pose in its person canonical frame:
pelvis above the origin, facing +Y).

Seats (chair, stool, bench): the seat's top rests on the lowest body capsule points
over its footprint (the buttocks and thighs), so the body touches the seat without
going into it; the seat's back edge is behind the buttocks, its front edge under the
thighs with the knees over it; a chair's backrest stands behind the back edge. The
facing of the seated person is the object's front (+Y).

Boxes (lift): on the floor between the hands, its width across the hands (the palms on
its sides), its top just above the wrists, its front (+Y) towards the person.

Either way the fitted object is checked against the capsule body and shrunk (the box)
or lowered (the seat) until no capsule goes more than ``PENETRATION_TOLERANCE_M`` into
it. Returns the spec and the (4, 4) pose of the object canonical frame in the person
frame.
"""

from __future__ import annotations

import numpy as np
import torch

from core.factory.anchors.objects import ObjectSpec
from core.errors import InputError
from core.factory.body_proxies import capsule_points
from core.skeleton import JOINT_INDEX

PENETRATION_TOLERANCE_M = 0.005
MAX_SEAT_LOWERING_M = 0.03   # below the buttocks by more than this, the pose would float
_J = JOINT_INDEX


def _pose(yaw: float, x: float, y: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    m[:2, 3] = (x, y)
    return m


def _to_object(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    return (points - pose[:3, 3]) @ pose[:3, :3]


# capsules by the joint that owns them (BodyCapsules.joint)
SEAT_PARTS = ("pelvis", "left_hip", "right_hip")   # buttocks and thighs rest on a seat
HAND_PARTS = ("left_wrist", "right_wrist")          # the hands grasp (may touch)


def _part_mask(offsets, parts) -> np.ndarray:
    from core.factory.body_proxies import CAPSULE_SAMPLES, body_capsules

    from core.skeleton import JOINT_NAMES

    owners = body_capsules(offsets).joint
    return np.repeat(np.array([JOINT_NAMES[j] in parts for j in owners]), CAPSULE_SAMPLES)


def penetration(spec: ObjectSpec, pose: np.ndarray, joints: np.ndarray, offsets, exclude=()) -> float:
    """Deepest capsule penetration (metres, >= 0) of the posed joints into the object,
    leaving out the capsules of the ``exclude`` joints."""
    pts, radii = capsule_points(torch.from_numpy(np.asarray(joints, np.float64)), offsets)
    sd = spec.box_signed_distance(_to_object(pts.numpy(), pose))
    pen = radii.numpy() - sd
    if exclude:
        pen = pen[~_part_mask(offsets, exclude)]
    return float(max(0.0, pen.max()))


def fit_seat(joints: np.ndarray, offsets, rng: np.random.Generator, kind: str | None = None):
    """An object to sit on under a seated pose (22, 3). ``kind``: chair, stool, bench
    or None (random)."""
    if kind is None:
        kind = str(rng.choice(["chair", "stool", "bench"], p=[0.5, 0.3, 0.2]))
    pts, radii = capsule_points(torch.from_numpy(np.asarray(joints, np.float64)), offsets)
    pts, radii = pts.numpy(), radii.numpy()
    pelvis = joints[_J["pelvis"]]
    knee_y = min(joints[_J["left_knee"], 1], joints[_J["right_knee"], 1])
    back = pelvis[1] - 0.17
    depth = float(rng.uniform(0.3, 0.42))
    depth = float(np.clip(min(depth, knee_y - 0.04 - back), 0.25, 0.5))
    width = float(rng.uniform(0.42, 0.55) if kind != "bench" else rng.uniform(0.9, 1.4))
    cx = float(pelvis[0] + (rng.uniform(-0.2, 0.2) if kind == "bench" else 0.0))
    x0, x1, y0, y1 = cx - width / 2, cx + width / 2, back, back + depth
    seat_part = _part_mask(offsets, SEAT_PARTS)
    over = seat_part & (pts[:, 0] > x0 - radii) & (pts[:, 0] < x1 + radii) & (pts[:, 1] > y0 - radii) & (pts[:, 1] < y1 + radii)
    if not over.any():
        raise InputError("the pose has no body part above a seat under its pelvis: is it seated?")
    seat_h = float((pts[over, 2] - radii[over]).min())
    if seat_h < 0.15:
        raise InputError(f"the pose's seat would be {seat_h:.2f} m high: too low to sit on an object")
    params = dict(seat_height=seat_h, seat_width=width, seat_depth=depth,
                  seat_thickness=float(rng.uniform(0.03, 0.06)), leg=float(rng.uniform(0.03, 0.05)))
    if kind == "chair":
        params.update(back_height=float(rng.uniform(0.3, 0.5)), back_thickness=0.03)
    # object canonical origin: bottom centre of its bounding box; in the person frame the
    # seat's back edge (object y = lo_y + back thickness) sits at ``back``
    for _ in range(10):
        spec = ObjectSpec(kind, params)
        v, _ = spec.mesh()
        lo, hi = v.min(0), v.max(0)
        seat_back_local = lo[1] + (params.get("back_thickness", 0.0) if kind == "chair" else 0.0)
        pose = _pose(0.0, cx - (lo[0] + hi[0]) / 2, back - seat_back_local)
        pen = penetration(spec, pose, joints, offsets)
        if pen <= PENETRATION_TOLERANCE_M:
            return spec, pose
        if params["seat_depth"] > 0.28:      # legs tucked under the seat: pull the front edge back
            params = dict(params, seat_depth=max(0.26, params["seat_depth"] - 0.05))
        elif "back_height" in params:         # leaning back into the backrest: no backrest
            kind = "stool"
            params = {k: v for k, v in params.items() if k not in ("back_height", "back_thickness")}
        elif params["seat_height"] > seat_h - MAX_SEAT_LOWERING_M:
            params = dict(params, seat_height=params["seat_height"] - max(pen, 0.005))
        else:
            break
    raise InputError("could not fit a seat under the pose without the body going into it")


# How far the body surface may move a capsule-fitted seat top (metres): the capsule
# outline of the thighs and buttocks lies up to ~8 cm below or above the skinned body.
MAX_SEAT_SETTLE_M = 0.1


def settle_seat_on_body(spec: ObjectSpec, pose: np.ndarray, body_vertices: np.ndarray) -> ObjectSpec:
    """The seat top moved to the lowest point of the body surface over the seat.

    The seat is first fitted to the capsule outline of the joints (cheap, used to choose
    width, depth and backrest); the capsules are not the body surface (they lie a few
    centimetres inside or outside it), so a seat fitted to them leaves the body hovering
    up to 8 cm above it, or sunk into it. spec: a fitted chair/stool/bench; pose (4, 4)
    object -> person frame; body_vertices (V, 3) the posed body surface, person frame.
    The seat's footprint and the object's canonical origin (bottom centre) do not move:
    only the seat height changes (legs, and the backrest with it).
    """
    if spec.kind not in ("chair", "stool", "bench"):
        return spec
    p = dict(spec.params)
    local = _to_object(np.asarray(body_vertices, np.float64), pose)
    (x0, y0, _), (x1, y1, _) = spec.boxes()[0]
    over = (local[:, 0] > x0) & (local[:, 0] < x1) & (local[:, 1] > y0) & (local[:, 1] < y1)
    over &= local[:, 2] > p["seat_height"] - MAX_SEAT_SETTLE_M
    if not over.any():
        return spec
    lowest = float(local[over, 2].min())
    if abs(lowest - p["seat_height"]) > MAX_SEAT_SETTLE_M or lowest < 0.15:
        return spec
    return ObjectSpec(spec.kind, dict(p, seat_height=lowest))


def fit_box(joints: np.ndarray, offsets, rng: np.random.Generator):
    """A box on the floor between the hands of a lifting pose (22, 3)."""
    wl, wr = joints[_J["left_wrist"]], joints[_J["right_wrist"]]
    across = (wr - wl)[:2]
    gap = float(np.linalg.norm(across))
    if gap < 0.1:
        raise InputError("the hands are too close together to hold an object between them")
    u = across / gap
    yaw = float(np.arctan2(u[1], u[0]))           # object +X along left -> right wrist
    mid = (wl + wr)[:2] / 2
    # +Y of the object (its front) must face the person: flip by pi if needed
    front = np.array([-np.sin(yaw), np.cos(yaw)])
    if front @ (joints[_J["pelvis"], :2] - mid) < 0:
        yaw += np.pi
    # the palms on the sides: the wrist joints sit about a hand's half thickness outside
    width = max(gap - 0.06, 0.12)
    height = float(np.clip((wl[2] + wr[2]) / 2 + rng.uniform(0.0, 0.06), 0.1, 0.8))
    depth = float(rng.uniform(0.22, 0.4))
    for _ in range(16):
        spec = ObjectSpec("box", dict(width=width, depth=depth, height=height))
        pose = _pose(yaw, mid[0], mid[1])
        pen = penetration(spec, pose, joints, offsets, exclude=HAND_PARTS)
        if pen <= PENETRATION_TOLERANCE_M:
            return spec, pose
        if depth > 0.18:
            depth = max(0.18, depth - max(pen, 0.01) * 2)
        else:
            height = height - max(pen, 0.01)
            if height < 0.08:
                break
    raise InputError("could not fit a box between the hands without the body going into it")


def fit_object(action: str, joints: np.ndarray, offsets, rng: np.random.Generator, kind: str | None = None):
    if action == "sit":
        return fit_seat(joints, offsets, rng, kind)
    if action == "lift":
        return fit_box(joints, offsets, rng)
    raise InputError(f"action must be sit or lift, got {action!r}")
