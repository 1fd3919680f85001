"""Finishing a lift's hands (``core.generate.grasp``): reaching wrists land on the object."""

from __future__ import annotations

import numpy as np
import trimesh

from core.body.skinning import skin
from core.body.template import load_body_shape
from core.factory.metrics.hands import both_hands_on
from core.factory.metrics.object_geometry import object_geometry
from core.generate.feet import local_from_world
from core.generate.grasp import ARMS, SPINE, GraspConfig, _below, finish_grasp, reach_bend, wrist_targets
from core.motion.motion import Motion
from core.rotations import matrix_from_axis_angle, quat_from_matrix
from core.skeleton import Skeleton


def reaching(frames: int = 40) -> Motion:
    """The rest pose with the elbows bent 90 degrees about the vertical, walking forward
    1 cm a frame."""
    rot = np.zeros((frames, 22, 4))
    rot[..., 0] = 1.0
    for _, elbow, _ in ARMS:
        rot[:, elbow] = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]
    root = np.stack([np.zeros(frames), 0.01 * np.arange(frames), np.full(frames, 0.95)], axis=1)
    return Motion(rot, root, Skeleton.template())


def wrists(motion: Motion) -> np.ndarray:
    return motion.joints()[:, [arm[2] for arm in ARMS]]


def box_beyond_right_wrist(motion: Motion, gap: float) -> trimesh.Trimesh:
    """A 30 cm cube whose near face lies ``gap`` past the right wrist in the last frame,
    along the line from the shoulder through the wrist (within the arm's reach)."""
    shoulder, _, wrist = ARMS[1]
    joints = motion.joints()[-1]
    away = (joints[wrist] - joints[shoulder]) / np.linalg.norm(joints[wrist] - joints[shoulder])
    mesh = trimesh.creation.box(extents=(0.3, 0.3, 0.3))
    # turned so a face looks back at the wrist
    turn = trimesh.geometry.align_vectors([1.0, 0.0, 0.0], away)
    mesh.apply_transform(turn)
    mesh.apply_translation(joints[wrist] + (gap + 0.15) * away)
    return mesh


def test_a_wrist_10_cm_off_the_box_lands_3_cm_off_it_and_the_rest_stays():
    motion = reaching()
    mesh = box_beyond_right_wrist(motion, 0.10)
    out = finish_grasp(motion, mesh.vertices, mesh.faces)
    before, after = wrists(motion), wrists(out)
    gap = np.abs(trimesh.proximity.signed_distance(mesh, after[-1:, 1]))[0]
    assert abs(gap - 0.03) < 0.01
    np.testing.assert_allclose(after[:, 0], before[:, 0], atol=1e-9)        # the left arm does not reach
    n = int(round(GraspConfig().fade_s * motion.fps)) + 1
    np.testing.assert_allclose(after[:-n], before[:-n], atol=1e-9)           # before the fade: unchanged
    np.testing.assert_allclose(out.root_translation, motion.root_translation)
    step = np.linalg.norm(np.diff(after[:, 1] - before[:, 1], axis=0), axis=-1)
    assert step.max() < 0.02                                                  # faded in, no snap
    # only the arms' rotations change
    changed = np.flatnonzero(np.abs(out.rotations - motion.rotations).max(axis=(0, 2)) > 1e-9)
    assert set(changed) <= {j for arm in ARMS for j in arm}


def test_wrists_far_from_the_object_or_on_it_are_left_alone():
    motion = reaching()
    far = box_beyond_right_wrist(motion, 0.40)
    assert finish_grasp(motion, far.vertices, far.faces) is motion
    touching = box_beyond_right_wrist(motion, 0.02)
    assert finish_grasp(motion, touching.vertices, touching.faces) is motion
    empty = finish_grasp(motion, np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    assert empty is motion


def test_targets_are_the_nearest_surface_point_backed_off_by_the_gap():
    points = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    got = wrist_targets(np.array([[0.0, 0.1, 0.0], [1.0, 0.5, 0.0]]), points)
    np.testing.assert_allclose(got[0], [0.0, 0.03, 0.0], atol=1e-12)
    assert np.isnan(got[1]).all()                                            # 50 cm: not reaching


def test_on_another_skeleton_its_own_wrists_land():
    """As keyed: the rotations posed on a character's bones (5% longer) at its own root."""
    import torch

    from core.skeleton import forward_kinematics

    motion = reaching()
    offsets = np.asarray(motion.skeleton.offsets) * 1.05
    root = motion.root_translation + [0.0, 0.0, 0.04]
    posed = Motion(motion.rotations, root, Skeleton(offsets))
    mesh = box_beyond_right_wrist(posed, 0.10)
    out = finish_grasp(motion, mesh.vertices, mesh.faces, offsets=offsets, root=root)
    joints, _ = forward_kinematics(torch.from_numpy(out.rotation_matrices()), torch.from_numpy(root), offsets)
    wrist = joints.numpy()[-1, ARMS[1][2]]
    assert abs(abs(trimesh.proximity.signed_distance(mesh, wrist[None]))[0] - 0.03) < 0.01
    # posed on the motion's own bones the same rotations miss the box by more
    own = out.joints()[-1, ARMS[1][2]]
    assert abs(trimesh.proximity.signed_distance(mesh, own[None]))[0] > 0.04


def test_a_wrist_is_never_moved_down():
    """Over a flat parcel the nearest point is below the wrist: it moves sideways or up only."""
    points = np.array([[0.0, 0.0, 0.0]])
    got = wrist_targets(np.array([[0.0, 0.08, 0.06], [0.0, 0.0, 0.5]]), points)
    assert got[0, 2] >= 0.06 - 1e-12 and got[0, 1] < 0.08


def _surface(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    from core.generate.grasp import surface_samples

    return surface_samples(np.asarray(mesh.vertices), np.asarray(mesh.faces))


def test_hands_side_by_side_on_a_table_edge_are_spread_to_hold_it_from_opposite_sides():
    """Both wrists on a table's near edge 25 cm apart (as 8 of 9 missed library lifts had
    them): the targets hold it from opposite sides of its vertical axis, each within
    ``regrip_m`` of its wrist, 3 cm off the surface."""
    from core.generate.hands import wrist_terms

    table = trimesh.creation.box(extents=(1.0, 0.6, 0.05))
    table.apply_translation([0.0, 0.0, 0.725])
    points, normals = _surface(table)
    hands = np.array([[-0.125, -0.33, 0.74], [0.125, -0.33, 0.74]])   # left, right at the near edge
    assert not wrist_terms(points[[np.argmin(np.linalg.norm(points - w, axis=-1)) for w in hands]][None], points)[1][0]
    got = wrist_targets(hands, points, normals=normals)
    assert np.isfinite(got).all()
    assert wrist_terms(got[None], points)[1][0]                           # opposite sides now
    assert (np.linalg.norm(got - hands, axis=-1) <= GraspConfig().regrip_m + 0.03).all()
    assert got[0, 0] < hands[0, 0] and got[1, 0] > hands[1, 0]            # spread apart, each its own way
    gaps = np.abs(trimesh.proximity.signed_distance(table, got))
    np.testing.assert_allclose(gaps, 0.03, atol=0.01)


def test_a_hand_hovering_over_a_stool_is_put_on_it_but_none_goes_below_the_low_height():
    stool = trimesh.creation.box(extents=(0.35, 0.35, 0.65))
    stool.apply_translation([0.0, 0.0, 0.325])
    points, normals = _surface(stool)
    over = np.array([[-0.19, 0.0, 0.75], [0.19, 0.0, 0.75]])   # 10 cm over the seat's two sides
    got = wrist_targets(over, points, normals=normals)
    assert (got[:, 2] < 0.70).all()                             # lowered onto it
    low = np.array([[-0.25, 0.0, 0.06], [0.25, 0.0, 0.08]])    # down by its legs: not lowered further
    got = wrist_targets(low, points, normals=normals)
    assert (got[:, 2] >= low[:, 2] - 1e-9).all()


def test_a_wrist_goes_to_the_nearest_point_its_arm_can_reach():
    """The wrist's nearest surface point lies beyond what its arm reaches from the
    shoulder (a chair's backrest side, keyed: 5.7 cm short): it goes to the nearest point
    within reach instead; without the arm it goes to the nearest point, as before."""
    points = np.stack(np.meshgrid(np.linspace(0.0, 0.4, 41), [0.5], np.linspace(0.6, 1.2, 61)), -1).reshape(-1, 3)
    wrist = np.array([[-0.5, 0.0, 0.0], [0.05, 0.42, 1.15]])       # the left far away: it stays
    shoulder, length = np.array([0.3, 0.0, 1.0]), 0.55
    config = GraspConfig()
    plain = wrist_targets(wrist, points, config)
    assert np.isnan(plain[0]).all()
    assert np.linalg.norm(plain[1] - shoulder) > 0.98 * length          # the nearest point is out of reach
    arms = [(np.array([-0.3, 0.0, 1.0]), length), (shoulder, length)]
    reached = wrist_targets(wrist, points, config, arms=arms)
    assert np.isnan(reached[0]).all()
    assert np.linalg.norm(reached[1] - shoulder) <= 0.98 * length
    # on the object (backed off by the gap) and no farther from the wrist than it must be
    assert np.min(np.linalg.norm(points - reached[1], axis=-1)) <= config.gap_m + 1e-6
    assert np.linalg.norm(reached[1] - wrist[1]) <= config.reach_m + config.gap_m


def stooping(lean_deg: float = 40.0, height: float = 0.23, frames: int = 40) -> Motion:
    """Bent forward ``lean_deg`` at the lower back, the arms hanging straight down (wrists
    18 cm up by default), the pelvis ``height`` up, walking forward 1 cm a frame."""
    world = np.broadcast_to(np.eye(3), (frames, 22, 3, 3)).copy()
    world[:, _below(SPINE[0])] = matrix_from_axis_angle(np.array([-np.radians(lean_deg), 0.0, 0.0]))
    for k, sign in ((0, -1.0), (1, 1.0)):
        world[:, _below(ARMS[k][0])] = matrix_from_axis_angle(np.array([0.0, sign * np.pi / 2, 0.0]))
    root = np.stack([np.zeros(frames), 0.01 * np.arange(frames), np.full(frames, height)], axis=1)
    return Motion(quat_from_matrix(local_from_world(world)), root, Skeleton.template())


def test_a_flat_parcel_out_of_the_arms_reach_bends_the_back_and_keeps_the_hands_over_the_floor():
    """A 12 cm parcel just in front of hands hanging 18 cm up: the grasp on its two sides
    lies 4-5 cm beyond the arms' reach (generalisation lifts, keyed: the wrists stayed
    5-7 cm off it). The back bends to bring it within reach, both wrists land on it, and
    the hands, which hung straight down, are turned up so that no vertex of the body's
    hand goes through the floor."""
    motion = stooping()
    joints = motion.joints()
    parcel = trimesh.creation.box(extents=(0.3, 0.3, 0.12))
    parcel.apply_translation([0.0, joints[-1, ARMS[0][2], 1] + 0.2, 0.06])
    points, normals = _surface(parcel)
    bones = motion.skeleton.offsets
    lengths = np.array([np.linalg.norm(bones[e]) + np.linalg.norm(bones[w]) for _, e, w in ARMS])
    arms = [(joints[-1, s], lengths[k]) for k, (s, _, _) in enumerate(ARMS)]
    targets = wrist_targets(joints[-1, [a[2] for a in ARMS]], points, normals=normals, arms=arms)
    short = [np.linalg.norm(targets[k] - arms[k][0]) - 0.98 * lengths[k] for k in range(2)]
    assert min(short) > 0.03                                                  # out of the straight arms' reach
    assert reach_bend(joints[-1], targets, lengths) is not None

    out = finish_grasp(motion, parcel.vertices, parcel.faces)
    after = out.joints()
    gap = np.abs(trimesh.proximity.signed_distance(parcel, after[-1, [a[2] for a in ARMS]]))
    np.testing.assert_allclose(gap, GraspConfig().gap_m, atol=0.01)          # both wrists on it
    assert both_hands_on(after[-1], object_geometry(parcel.vertices, parcel.faces))
    n = int(round(GraspConfig().fade_s * motion.fps)) + 1
    np.testing.assert_allclose(out.rotations[:-n], motion.rotations[:-n], atol=1e-9)   # before the fade: as it was
    np.testing.assert_allclose(out.root_translation, motion.root_translation)
    changed = np.flatnonzero(np.abs(out.rotations - motion.rotations).max(axis=(0, 2)) > 1e-9)
    assert set(changed) <= {j for arm in ARMS for j in arm} | set(SPINE)
    # the body's hands, skinned: over the floor in every frame
    body = load_body_shape().adapted_to(motion.skeleton)
    vertices, _ = skin(body.vertices, body.weights, body.rest_joints, out.rotation_matrices(), out.root_translation)
    hands = np.flatnonzero(body.weights[:, [a[2] for a in ARMS]].sum(-1) >= 0.3)
    assert vertices.numpy()[:, hands, 2].min() >= 0.0


def test_hands_barely_on_opposite_sides_are_moved_to_a_firm_grip():
    """A library stool, keyed: the wrists' nearest seat points lay on opposite sides of its
    axis by a hair (offsets' product -0.001 m^2), so no regrip was tried, and the wrists,
    3 cm off those points, ended on one side. The regrip is tried unless the nearest
    points are opposite by the margin it moves the hands to."""
    stool = trimesh.creation.box(extents=(0.35, 0.35, 0.32))
    stool.apply_translation([0.0, 0.0, 0.16])
    points, normals = _surface(stool)
    wrists = np.array([[0.18, -0.155, 0.347], [0.112, 0.128, 0.295]])
    near = points[np.argmin(np.linalg.norm(points[None] - wrists[:, None], axis=-1), axis=1)]
    assert -GraspConfig().opposite_m2 < float(near[0, :2] @ near[1, :2]) < 0.0   # barely opposite
    got = wrist_targets(wrists, points, normals=normals)
    assert float(got[0, :2] @ got[1, :2]) <= -GraspConfig().opposite_m2          # firmly, after
    assert (np.linalg.norm(got - wrists, axis=-1) <= GraspConfig().regrip_m + GraspConfig().gap_m).all()


def test_a_moved_grip_is_never_inside_the_object():
    """A library table, keyed: both wrists 3 cm under its top, on one side. The samples on
    the top's underside have their normals turned up (away from the box centre), so the
    grips moved to opposite sides lay inside the 4 cm top; with the object's inside test
    they are on its surface."""
    from core.geometry.mesh_distance import MeshQuery

    top = trimesh.creation.box(extents=(0.88, 0.77, 0.04))
    top.apply_translation([0.0, 0.0, 0.735])
    legs = []
    for x in (-0.4, 0.4):
        for y in (-0.35, 0.35):
            leg = trimesh.creation.box(extents=(0.05, 0.05, 0.715))
            leg.apply_translation([x, y, 0.3575])
            legs.append(leg)
    top = trimesh.util.concatenate([top, *legs])      # the box centre 0.38 m up, under the top
    points, normals = _surface(top)
    wrists = np.array([[0.031, 0.076, 0.685], [-0.268, 0.124, 0.683]])
    query = MeshQuery(np.asarray(top.vertices), np.asarray(top.faces))
    loose = wrist_targets(wrists, points, normals=normals)
    assert query.contains(loose).any()                                   # what it did
    got = wrist_targets(wrists, points, normals=normals, inside=query.contains)
    assert not query.contains(got).any()
    assert float(got[0, :2] @ got[1, :2]) <= -GraspConfig().opposite_m2
    np.testing.assert_allclose(np.abs(query.signed_distance(got)), GraspConfig().gap_m, atol=0.01)


def test_a_wrist_inside_the_object_is_moved_out_through_its_nearest_face():
    """Keyed, 37 of 100 library lifts ended with a wrist 0.1-2.9 cm inside the object: a
    wrist within ``gap_m`` of a surface sample was left where it was. With the object's
    inside test it goes out through the nearest face, ``gap_m`` past it."""
    from core.geometry.mesh_distance import MeshQuery

    box = trimesh.creation.box(extents=(0.4, 0.4, 0.4))
    box.apply_translation([0.0, 0.0, 0.2])
    points, normals = _surface(box)
    query = MeshQuery(np.asarray(box.vertices), np.asarray(box.faces))
    wrists = np.array([[-0.18, 0.0, 0.25], [0.22, 0.0, 0.25]])    # the left 2 cm inside, the right 2 cm out
    assert list(query.contains(wrists)) == [True, False]
    assert np.isnan(wrist_targets(wrists, points, normals=normals)[0]).all()   # left where it was
    got = wrist_targets(wrists, points, normals=normals, inside=query.contains)
    assert not query.contains(got[:1]).any()
    assert abs(float(query.signed_distance(got[:1])[0]) - GraspConfig().gap_m) < 0.01
    assert got[0, 0] < -0.2                                         # out through the left face
    assert np.isnan(got[1]).all()                                   # the right stays: on the box already


def test_wrists_by_a_raised_box_bottom_edge_go_up_its_sides_and_on_the_floor_they_stay():
    """A box on a table: wrists reaching for its bottom edge at the table's top end
    ``raised_low_m`` over the top, on the box's sides; the same wrists by the same box on
    the floor keep their height (the floor rule: never moved down, ``low_m``)."""
    motion = reaching()
    w = wrists(motion)[-1]
    cfg = GraspConfig()
    for raised in (True, False):
        # a 40 x 30 x 25 cm box between the wrists, its bottom 2 cm under them
        bottom = float(w[:, 2].mean()) - 0.02
        box = trimesh.creation.box(extents=(abs(w[1, 0] - w[0, 0]) - 0.06, 0.3, 0.25))
        box.apply_translation([float(w[:, 0].mean()), float(w[:, 1].mean()), bottom + 0.125])
        if not raised:   # the same box with the whole scene moved down onto the floor
            lift = motion.root_translation.copy()
            lift[:, 2] -= bottom
            scene_motion = Motion(motion.rotations, lift, motion.skeleton, motion.fps)
            box.apply_translation([0.0, 0.0, -bottom])
        else:
            scene_motion = motion
        out = wrists(finish_grasp(scene_motion, box.vertices, box.faces))[-1]
        base = float(box.vertices[:, 2].min())
        if raised:
            assert base > 0.35 and np.all(out[:, 2] >= base + cfg.raised_low_m - 1e-9)
            assert np.all(np.abs(np.abs(out[:, 0] - float(w[:, 0].mean())) - (abs(w[1, 0] - w[0, 0]) / 2 - 0.03)) < 0.04)
        else:
            assert np.all(out[:, 2] < base + cfg.raised_low_m - 0.01)   # not lifted: the floor rule
