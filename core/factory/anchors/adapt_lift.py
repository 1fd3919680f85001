"""Adapted lift anchors (issue 16): the CMU lifting poses (hands on the sides of a box
fitted between them, most boxes 12-50 cm wide and 17-53 cm tall) moved onto boxes of
other sizes (10-80 cm tall, 20 cm to 1 m wide), onto suitcases held by their handle and
onto stools and chairs held by the two side edges of the seat.

For one source anchor (in its object's frame: the box at the origin, +X from the left
to the right hand, the person in front, +Y) and one target object:

1. the grasp: a box's hands on its two side faces (``WRIST_OFF_M`` outside them) at a
   drawn share of its height; a suitcase's one hand over its handle bar, the other arm
   hanging;
2. the body crouches lower or stands taller by most of the grasp's change in height
   (``BODY_SHARE``; the pelvis kept between ``PELVIS_Z_M``), the legs re-solved with
   the leg IK of ``core.generate.feet`` so the feet stay where they stood;
3. the arms reach the grasp with the same two-bone IK (shoulder fixed, the elbow in its
   bending plane, the hand keeping its world orientation);
4. checked against the body surface: refused if a wrist misses its grasp by more than
   2 cm or ends more than 5 cm from the object's surface, the body (the hands excepted)
   goes more than 2 cm into the object (the object first gets shallower, down to 15 cm,
   and the person stands up to 15 cm further from it), or a vertex is more than 1 cm
   under the floor.
"""

from __future__ import annotations

import numpy as np

from core.factory.anchors.adapt import (FLOOR_TOLERANCE_M, LEGS, Adapted, Refused, _fk, _soles, counts_by_share,
                                        solve_legs)
from core.factory.anchors.anchor import AnchorPose, posed_surface
from core.factory.anchors.objects import ObjectSpec
from core.skeleton import JOINT_INDEX, PARENTS

_J = JOINT_INDEX
#: (shoulder, elbow, wrist) per arm, left then right
ARMS = tuple(tuple(_J[f"{s}_{j}"] for j in ("shoulder", "elbow", "wrist")) for s in ("left", "right"))
WRIST_OFF_M = 0.035          # a wrist joint this far outside the face its palm is on
HANDLE_OFF_M = 0.035         # ... this far over a handle bar it holds
BODY_SHARE = 0.7             # of the grasp's change in height, the body takes this share
PELVIS_Z_M = (0.3, 0.95)     # a squat .. standing
MAX_PENETRATION_M = 0.02
REACH_TOLERANCE_M = 0.02
CONTACT_M = 0.05             # each holding wrist within this of the object's surface
#: kind -> (height range m, width range m, share)
LIFT_TARGETS = {"box": ((0.1, 0.8), (0.2, 1.0), 0.5), "suitcase": ((0.4, 0.8), (0.3, 0.6), 0.2),
                "stool": ((0.3, 0.8), (0.3, 0.45), 0.15), "chair": ((0.4, 0.5), (0.38, 0.5), 0.15)}
#: boxes standing on a table (``tools/adapt_anchors.py --raised``); their bottoms at ELEVATION_M
RAISED_LIFT_TARGETS = {"raised_box": ((0.1, 0.45), (0.2, 0.6), 1.0)}
ELEVATION_M = (0.4, 0.95)    # coffee table .. kitchen counter
UPRIGHT_MAX = 0.85           # of the source's forward bend, a raised grasp takes out at most this share
SPINE = tuple(_J[n] for n in ("spine1", "spine2", "spine3"))


def solve_arms(rot: np.ndarray, root: np.ndarray, offsets, wrist_targets) -> np.ndarray:
    """(22, 3, 3) local rotations with each arm's wrist moved to its target (3,) (None:
    the arm stays) by the two-bone IK of ``core.generate.feet``; the hands keep their
    world orientation."""
    from core.generate.feet import two_bone_ik

    pos, wrot = _fk(rot, root, offsets)
    wrot = wrot.copy()
    for k, ((sh, el, wr), target) in enumerate(zip(ARMS, wrist_targets)):
        if target is None:
            continue
        hint = np.array([1.0 if k == 0 else -1.0, 0.5, -0.3])  # an elbow bends out and back
        _, _, r_up, r_lo = two_bone_ik(pos[sh][None], pos[el][None], pos[wr][None],
                                       np.asarray(target, np.float64)[None], hint[None])
        wrot[sh] = r_up[0] @ wrot[sh]
        wrot[el] = r_lo[0] @ wrot[el]
    out = rot.copy()
    for sh, el, wr in ARMS:
        for j in (sh, el, wr):
            out[j] = wrot[PARENTS[j]].T @ wrot[j]
    return out


def _hand_mask(offsets) -> np.ndarray:
    from core.factory.anchors.adapt import _body

    w = _body(offsets).weights
    return w[:, [_J["left_wrist"], _J["right_wrist"]]].sum(1) >= 0.3


def draw_lift_object(kind: str, height: float, width: float, rng: np.random.Generator) -> ObjectSpec:
    u = lambda lo, hi: float(rng.uniform(lo, hi))  # noqa: E731
    if kind == "suitcase":
        return ObjectSpec("suitcase", dict(width=width, depth=u(0.18, 0.32), height=height,
                                           handle_length=u(0.12, 0.18), handle_height=u(0.04, 0.06),
                                           handle_radius=u(0.01, 0.015)))
    if kind in ("stool", "chair"):
        p = dict(seat_height=height, seat_width=width, seat_depth=u(0.3, 0.42), seat_thickness=u(0.03, 0.05),
                 leg=u(0.025, 0.04))
        if kind == "chair":
            p.update(back_height=u(0.3, 0.5), back_thickness=0.03)
        return ObjectSpec(kind, p)
    if kind == "raised_box":
        depth = u(0.2, min(0.5, max(0.25, width)))
        return ObjectSpec("raised_box", dict(width=width, depth=depth, height=height, elevation=u(*ELEVATION_M),
                                             support_width=width + u(0.3, 1.0), support_depth=depth + u(0.1, 0.6),
                                             support_front=u(0.0, 0.12), support_thickness=0.03))
    return ObjectSpec("box", dict(width=width, depth=u(0.2, min(0.6, max(0.25, width))), height=height))


def upright(rot: np.ndarray, root: np.ndarray, offsets, share: float) -> np.ndarray:
    """(22, 3, 3) local rotations with ``share`` of the pelvis's tilt (its rotation once
    its heading is taken out) and of the spine joints' bends taken out: a stooping pose
    made a standing one, for a grasp high enough not to stoop to."""
    from core.rotations import axis_angle_from_matrix, matrix_about_z, matrix_from_axis_angle

    pos, _ = _fk(rot, root, offsets)
    across = pos[_J["left_hip"]] - pos[_J["right_hip"]]
    heading = np.asarray(matrix_about_z(np.array(np.arctan2(-across[1], -across[0]))))   # facing yaw, 0 = +Y
    out = rot.copy()
    tilt = heading.T @ rot[0]
    keep = 1.0 - share
    out[0] = heading @ np.asarray(matrix_from_axis_angle(np.asarray(axis_angle_from_matrix(tilt)) * keep))
    for j in SPINE:
        out[j] = np.asarray(matrix_from_axis_angle(np.asarray(axis_angle_from_matrix(rot[j])) * keep))
    return out


def _reach(rot0, root0, pelvis, offsets, kind, hand, targets, grasp_z, src_z, floor_ankles, pelvis_max=PELVIS_Z_M[1]):
    """The body takes most of the grasp's change in height; where the arms then cannot
    reach, it crouches deeper (or stands taller) and brings its pelvis nearer, in a few
    tries. Returns (rot, root, joints, the holding wrists' largest miss)."""
    for share, dy in ((BODY_SHARE, 0.0), (1.0, 0.0), (1.0, -0.08), (1.3, -0.08), (1.3, -0.16), (1.6, -0.16)):
        dz = share * (grasp_z - src_z)
        pz = float(np.clip(pelvis[2] + dz, PELVIS_Z_M[0], pelvis_max))
        root = root0 + np.array([0.0, dy * np.sign(pelvis[1] or 1.0), pz - pelvis[2]])
        rot = solve_legs(rot0, root, offsets, floor_ankles)
        tg = list(targets)
        if kind == "suitcase":
            # the free arm hangs beside the body
            pos, _ = _fk(rot, root, offsets)
            other = 1 - hand
            sh, el, wr = ARMS[other]
            length = np.linalg.norm(pos[el] - pos[sh]) + np.linalg.norm(pos[wr] - pos[el])
            side = np.sign(pos[sh, 0] - pos[0, 0]) or (1.0 if other == 1 else -1.0)
            hang = pos[sh] + np.array([0.06 * side, 0.0, -0.92 * length])
            hang[2] = max(hang[2], 0.12)
            tg[other] = hang
        rot = solve_arms(rot, root, offsets, tg)
        pos, _ = _fk(rot, root, offsets)
        miss = max(float(np.linalg.norm(pos[a[2]] - t)) for a, t in zip(ARMS, tg) if t is not None
                   and (kind != "suitcase" or a is ARMS[hand]))
        if miss <= REACH_TOLERANCE_M:
            break
    return rot, root, pos, miss


def adapt_lift_anchor(source: AnchorPose, kind: str, height: float, width: float, rng: np.random.Generator,
                      name: str | None = None) -> Adapted | Refused:
    """One adapted lift anchor from ``source`` for a ``kind`` ("box" or "suitcase") of
    the given height and width (module docstring), or why it was refused."""
    offsets = np.asarray(source.offsets, np.float64)
    joints, _ = _fk(source.rotations, source.root, offsets)
    refuse = lambda why: Refused(source.name, kind, why)  # noqa: E731
    soles0 = _soles(source.rotations, source.root, offsets)
    if np.any(soles0 > 0.05):
        return refuse("source feet not on the floor")
    spec = draw_lift_object(kind, height, width, rng)
    hand = int(rng.integers(2))                     # suitcase: the hand on the handle
    raised = kind == "raised_box"
    if kind in ("box", "stool", "chair", "raised_box"):
        # a box on its sides at a drawn share of its height (a raised one: above its
        # table's top); a stool or chair by the two side edges of its seat
        z = (float(np.clip(height * rng.uniform(0.45, 0.8), 0.06, height - 0.03)) if kind == "box"
             else spec.params["elevation"] + float(np.clip(height * rng.uniform(0.35, 0.7), 0.05, height - 0.03))
             if raised else height - spec.params["seat_thickness"] / 2)
        targets = [np.array([-(width / 2 + WRIST_OFF_M), 0.0, z]), np.array([width / 2 + WRIST_OFF_M, 0.0, z])]
        # the source's hands: left at +X or -X (the box's +X runs from the left hand to the right)
        if joints[ARMS[0][2], 0] > joints[ARMS[1][2], 0]:
            targets = targets[::-1]
        grasp_z = z
        src_z = float(joints[[ARMS[0][2], ARMS[1][2]], 2].mean())
    else:
        bar = height + spec.params["handle_height"]
        grasp_z = bar + HANDLE_OFF_M
        targets = [None, None]
        targets[hand] = np.array([0.0, 0.0, grasp_z])
        src_z = float(joints[ARMS[hand][2], 2])
    hands = _hand_mask(offsets)
    rot0, pelvis_max = source.rotations, PELVIS_Z_M[1]
    if raised:
        # a grasp over a table is reached standing: the stoop is taken out by how high it
        # is, and the pelvis no higher than the straight legs (95% of hip-knee-ankle) allow
        rot0 = upright(source.rotations, source.root, offsets, UPRIGHT_MAX * float(np.clip((grasp_z - 0.45) / 0.45, 0, 1)))
        leg = min(np.linalg.norm(offsets[k]) + np.linalg.norm(offsets[a]) for _, k, a, _ in LEGS)
        pelvis_max = min(pelvis_max, float(joints[[LEGS[0][2], LEGS[1][2]], 2].min() - soles0.min())
                         + 0.95 * leg - float(np.mean([offsets[h][2] for h, _, _, _ in LEGS])))
    # a body in the way of the object: the object gets shallower (down to 15 cm), then
    # the person stands a little further from it (feet and all), in a few tries; standing
    # up to a raised box (the stoop taken out), the farthest stance from which the arms
    # reach it
    for away in ((0.1, 0.05, 0.0, -0.05, -0.1, -0.15, -0.2, -0.25) if raised else (0.0, 0.05, 0.1, 0.15)):
        shift = np.array([0.0, away * np.sign(joints[0, 1] or 1.0), 0.0])
        floor_ankles = []
        for k, (_, _, ankle, _) in enumerate(LEGS):
            t = joints[ankle] + shift
            t[2] -= soles0[k]
            floor_ankles.append(t)
        rot, root, pos, miss = _reach(rot0, source.root + shift, joints[0] + shift, offsets, kind, hand,
                                      targets, grasp_z, src_z, floor_ankles, pelvis_max)
        if miss > REACH_TOLERANCE_M:
            continue
        verts = posed_surface(rot, root, offsets)
        for _ in range(8):
            sd = spec.rollout_spec().box_signed_distance(verts)     # a raised box's table too
            pen = float(max(0.0, -sd[~hands].min()))
            key = "depth" if "depth" in spec.params else "seat_depth"
            if pen <= MAX_PENETRATION_M or spec.params[key] <= 0.15:
                break
            spec = ObjectSpec(spec.kind, dict(spec.params, **{key: max(0.15, spec.params[key] - max(2 * pen, 0.02))}))
        if pen <= MAX_PENETRATION_M:
            break
    if miss > REACH_TOLERANCE_M:
        return refuse(f"a hand misses its grasp by {miss * 100:.0f} cm")
    feet_miss = max(float(np.linalg.norm(pos[leg[2]] - t)) for leg, t in zip(LEGS, floor_ankles))
    if feet_miss > 0.02:
        return refuse(f"a foot misses the floor by {feet_miss * 100:.0f} cm")
    sd = spec.rollout_spec().box_signed_distance(verts)
    pen = float(max(0.0, -sd[~hands].min()))
    holding = [ARMS[0][2], ARMS[1][2]] if kind != "suitcase" else [ARMS[hand][2]]
    contact = float(np.abs(spec.box_signed_distance(pos[holding])).max())
    checks = {"height_m": height, "width_m": width, "grasp_z_m": grasp_z, "penetration_m": pen,
              "wrist_surface_m": contact, "lowest_m": float(verts[:, 2].min()), "reach_miss_m": miss,
              "pelvis_z_m": float(pos[0, 2])}
    if pen > MAX_PENETRATION_M:
        return refuse(f"the body {pen * 100:.1f} cm inside the object")
    if contact > CONTACT_M:
        return refuse(f"a holding wrist {contact * 100:.1f} cm from the object")
    if checks["lowest_m"] < -FLOOR_TOLERANCE_M:
        return refuse(f"a vertex {-checks['lowest_m'] * 100:.1f} cm under the floor")
    tag = name or f"{source.name}|{kind}"
    grip = ("handle" if kind == "suitcase" else "seat edges" if kind in ("stool", "chair")
            else "on a table" if raised else "sides-low" if grasp_z < 0.3 else "sides")
    return Adapted(AnchorPose(tag, "lift", rot, root, offsets, spec, refit=False), source.name, grip, checks)


def adapt_lift_anchors(sources: list[AnchorPose], count: int, seed: int = 0,
                       targets: dict = LIFT_TARGETS) -> tuple[list[Adapted], list[Refused]]:
    """``count`` adapted lift anchors over the target kinds by their shares, each from a
    seeded random source, height and width; up to 6 tries per anchor."""
    rng = np.random.default_rng(seed)
    kinds = list(targets)
    per_kind = counts_by_share([targets[k][2] for k in kinds], count)
    done, refused = [], []
    for kind, n in zip(kinds, per_kind):
        (h0, h1), (w0, w1), _ = targets[kind]
        for i in range(n):
            for _ in range(6):
                src = sources[int(rng.integers(len(sources)))]
                h, w = float(rng.uniform(h0, h1)), float(rng.uniform(w0, w1))
                res = adapt_lift_anchor(src, kind, h, w, np.random.default_rng([seed, len(done), len(refused)]),
                                        name=f"adapt:{kind}:{i}:{src.name}")
                if isinstance(res, Adapted):
                    done.append(res)
                    break
                refused.append(res)
    return done, refused
