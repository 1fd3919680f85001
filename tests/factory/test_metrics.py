"""The paper's metrics, on cases whose answers are known."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import trimesh

from core.body import BodySurface, load_body_template
from core.factory.metrics import (
    AnchorSet,
    MotionMetrics,
    approach_frames,
    compute_metrics,
    contact_iou,
    foot_skating,
    interaction_duration,
    load_anchors,
    object_geometry,
    pose_from_joints,
    skate_weights,
    summarize,
)
from core.motion.motion import Motion, save_motion_npz
from core.rotations import matrix_from_axis_angle, quat_from_matrix
from core.skeleton import JOINT_INDEX, NUM_JOINTS, Skeleton, forward_kinematics

IDENTITY_QUAT = np.array([1.0, 0.0, 0.0, 0.0])


@pytest.fixture(scope="module")
def body():
    return load_body_template().shape("average_male")


def standing_motion(body, frames: int = 8, shift=(0.0, 0.0, 0.0)) -> Motion:
    """The body's rest T-pose held still, pelvis at its rest position + shift."""
    rot = np.tile(IDENTITY_QUAT, (frames, NUM_JOINTS, 1))
    trans = np.tile(body.rest_joints[0] + np.asarray(shift), (frames, 1))
    return Motion(rot, trans, body.skeleton)


def box(lo, hi) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    mesh = trimesh.creation.box(extents=hi - lo)
    mesh.apply_translation((lo + hi) / 2)
    return mesh


# --- foot skating -----------------------------------------------------------------------


def toe_track(heights, xy) -> np.ndarray:
    joints = np.zeros((len(heights), NUM_JOINTS, 3))
    joints[:, JOINT_INDEX["right_foot"], :2] = xy
    joints[:, JOINT_INDEX["right_foot"], 2] = heights
    return joints


def test_skate_weight_is_one_on_the_floor_and_zero_from_h_up():
    np.testing.assert_allclose(skate_weights(np.array([0.0, 0.025, 0.05, -0.01])), [1.0, 0.0, 0.0, 1.0])
    assert skate_weights(np.array([0.0125]))[0] == pytest.approx(2 - np.sqrt(2))


def test_planted_feet_do_not_skate(body):
    assert foot_skating(standing_motion(body, 30).joints()) == 0.0
    planted = toe_track(np.zeros(20), np.tile([0.3, 0.1], (20, 1)))
    assert foot_skating(planted) == 0.0


@pytest.mark.parametrize("height", [0.0, 0.01, 0.02, 0.03])
def test_sliding_toe_skates_by_the_formula(height):
    speed, fps, frames = 0.3, 30.0, 31  # m/s
    t = np.arange(frames) / fps
    xy = np.stack([speed * t, np.zeros(frames)], axis=1)
    expected = 100 * speed / 30 * np.clip(2 - 2 ** (height / 0.025), 0, 1)
    assert foot_skating(toe_track(np.full(frames, height), xy), fps) == pytest.approx(expected, rel=1e-9)
    # At 60 fps the same slide scores the same (per 1/30 s).
    t60 = np.arange(2 * frames - 1) / 60.0
    xy60 = np.stack([speed * t60, np.zeros_like(t60)], axis=1)
    assert foot_skating(toe_track(np.full(len(t60), height), xy60), 60.0) == pytest.approx(expected, rel=1e-9)


def test_a_walking_motion_skates_only_while_the_toe_is_down(body):
    # The whole body glides forward 1 cm a frame with its toe joint 1 cm above the floor.
    frames = 20
    toe_height = body.rest_joints[JOINT_INDEX["right_foot"], 2]
    rot = np.tile(IDENTITY_QUAT, (frames, NUM_JOINTS, 1))
    trans = np.tile(body.rest_joints[0], (frames, 1)) - [0, 0, toe_height - 0.01]
    trans[:, 1] += 0.01 * np.arange(frames)
    motion = Motion(rot, trans, body.skeleton)
    assert foot_skating(motion.joints(), motion.fps) == pytest.approx(1.0 * (2 - 2 ** 0.4), rel=1e-9)


# --- distance to the object, penetration ---------------------------------------------------


def test_body_one_metre_from_a_box_has_d2o_one_metre_minus_its_extent(body):
    wall = box([-1.5, 1.0, 0.0], [1.5, 1.5, 2.5])  # near face 1 m in front of the pelvis
    m = compute_metrics(standing_motion(body), wall.vertices, wall.faces, "sit", approach=8)
    extent = body.vertices[:, 1].max() - body.rest_joints[0, 1]  # the toes reach furthest forward
    assert m.d2o_m == pytest.approx(1.0 - extent, abs=0.01)
    assert m.d2o_m == pytest.approx(1.0 - extent, abs=1e-6)  # exact at the vertices, in fact
    assert m.penetration_m == 0.0 and m.exact_penetration_frames == 0
    assert not m.reaches_object


def test_body_pushed_into_a_box_penetrates_and_one_clear_of_it_does_not(body):
    front = body.vertices[:, 1].max()
    clear = box([-0.5, front + 0.05, 0.0], [0.5, front + 0.55, 1.2])
    m = compute_metrics(standing_motion(body), clear.vertices, clear.faces, "lift", approach=8)
    assert m.penetration_m == 0.0
    assert m.d2o_m == pytest.approx(0.05, abs=1e-6)

    pushed = box([-0.5, 0.0, 0.0], [0.5, 0.5, 1.2])  # its face passes through the thighs and belly
    m = compute_metrics(standing_motion(body), pushed.vertices, pushed.faces, "lift", approach=8)
    assert m.d2o_m == 0.0 and m.reaches_object
    assert m.penetration_m > 0.02
    # The same depth as the geometry library's signed distance at the object's points.
    obj = object_geometry(pushed.vertices, pushed.faces)
    reference = -BodySurface(body.vertices, body.faces).signed_distance(obj.points).min()
    assert m.penetration_m == pytest.approx(reference, abs=1e-6)
    fast = compute_metrics(standing_motion(body), pushed.vertices, pushed.faces, "lift", approach=8,
                           penetration_method="pseudonormal")
    assert fast.penetration_m == pytest.approx(reference, abs=1e-6)


def test_penetration_counts_only_the_approach_frames(body):
    # The body walks into the box in the last two frames: outside N_A it does not count.
    frames = 8
    motion = standing_motion(body, frames)
    trans = motion.root_translation.copy()
    trans[-2:, 1] += 0.25
    motion = Motion(motion.rotations, trans, motion.skeleton)
    front = body.vertices[:, 1].max()
    wall = box([-0.5, front + 0.05, 0.0], [0.5, front + 0.55, 1.2])
    assert compute_metrics(motion, wall.vertices, wall.faces, "sit", approach=frames - 2).penetration_m == 0.0
    assert compute_metrics(motion, wall.vertices, wall.faces, "sit", approach=frames).penetration_m > 0.05


# --- anchors: skeleton distance and contact IoU --------------------------------------------


def test_identical_poses_give_skeleton_distance_zero_and_contact_iou_one(body):
    rot = np.tile(np.eye(3), (NUM_JOINTS, 1, 1))
    rot[JOINT_INDEX["left_shoulder"]] = matrix_from_axis_angle(np.array([0.0, 1.2, 0.0]))
    rot[JOINT_INDEX["right_shoulder"]] = matrix_from_axis_angle(np.array([0.0, -1.2, 0.0]))
    frames = 4
    motion = Motion(quat_from_matrix(np.tile(rot, (frames, 1, 1, 1))), np.tile(body.rest_joints[0], (frames, 1)), body.skeleton)
    seat = box([-0.4, -0.1, 0.0], [0.4, 0.4, 0.7])  # the legs and the front of the body inside it
    # The object's canonical frame is shifted from the world: anchors live in it.
    to_world = np.eye(4)
    to_world[:3, 3] = [0.2, -0.3, 0.0]
    last_in_object = motion.joints()[-1] - to_world[:3, 3]
    anchors = AnchorSet(
        joints=np.stack([last_in_object + [0.0, 1.0, 0.0], last_in_object]),
        rotations=np.stack([rot, rot]),
        root_translation=np.stack([body.rest_joints[0] - to_world[:3, 3] + [0, 1.0, 0], body.rest_joints[0] - to_world[:3, 3]]),
        offsets=body.skeleton.offsets,
    )
    m = compute_metrics(motion, seat.vertices, seat.faces, "sit", anchors, object_to_world=to_world, approach=0)
    assert m.nearest_anchor == 1
    assert m.skeleton_distance_m == pytest.approx(0.0, abs=1e-9)
    assert m.contact_iou == 1.0
    # An anchor given by joints only: its pose is recovered (no limb twist), so the
    # distance is still 0 and the contacts nearly the same.
    joints_only = AnchorSet(joints=last_in_object[None])
    m = compute_metrics(motion, seat.vertices, seat.faces, "sit", joints_only, object_to_world=to_world, approach=0)
    assert m.skeleton_distance_m == pytest.approx(0.0, abs=1e-9)
    assert m.contact_iou > 0.8


def test_contact_iou_of_sets():
    assert contact_iou(np.array([1, 2, 3]), np.array([3, 2, 1])) == 1.0
    assert contact_iou(np.array([1, 2]), np.array([2, 3])) == pytest.approx(1 / 3)
    assert contact_iou(np.array([1]), np.array([], dtype=int)) == 0.0
    assert np.isnan(contact_iou(np.array([], dtype=int), np.array([], dtype=int)))


def test_pose_from_joints_reproduces_the_joints():
    rng = np.random.default_rng(0)
    skeleton = Skeleton.template()
    rot = matrix_from_axis_angle(rng.normal(0, 0.5, (NUM_JOINTS, 3)))
    joints, _ = forward_kinematics(torch.from_numpy(rot), torch.tensor([0.1, 0.2, 0.9], dtype=torch.float64), skeleton.offsets)
    local, root, recovered = pose_from_joints(joints.numpy(), skeleton)
    again, _ = forward_kinematics(torch.from_numpy(local), torch.from_numpy(root), recovered.offsets)
    np.testing.assert_allclose(again.numpy(), joints.numpy(), atol=1e-12)
    np.testing.assert_allclose(recovered.bone_lengths, skeleton.bone_lengths, atol=1e-12)


# --- aggregation, N_A, files ---------------------------------------------------------------


def metrics_row(d2o, pen, skate=0.5, skel=float("nan"), iou=float("nan"), tipped=0) -> MotionMetrics:
    return MotionMetrics("sit", 150, skate, d2o, pen, 120, 0, skel, -1 if np.isnan(skel) else 0, iou, tipped)


def test_summary_has_the_papers_columns():
    rows = [metrics_row(0.0, 0.01, 0.2, 0.5, 1.0), metrics_row(0.015, 0.05, 0.4, 1.5, 0.0),
            metrics_row(1.0, 0.0, 0.6, tipped=3), metrics_row(0.5, 0.5, 0.8)]
    s = summarize(rows)
    assert s.pct_tipped == pytest.approx(25.0)
    assert s.num_motions == 4
    assert s.foot_skate == pytest.approx(0.5)
    assert s.pct_d2o_within_2cm == pytest.approx(50.0)
    assert s.d2o_p95_m == pytest.approx(np.percentile([0.0, 0.015, 1.0, 0.5], 95))
    assert s.skeleton_distance_m == pytest.approx(1.0)
    assert s.contact_iou == pytest.approx(0.5)
    assert s.num_reaching == 2 and s.pct_penetration_within_2cm == pytest.approx(50.0)
    assert json.loads(json.dumps(s.as_dict()))["num_reaching"] == 2


def test_a_body_lying_in_the_air_is_tipped_and_bending_or_sitting_is_not():
    from core.factory.metrics.upright import body_leans, tipped_frames

    skeleton = Skeleton.template()
    frames = 10
    rot = np.tile(np.eye(3), (frames, 22, 1, 1))
    root = np.tile([0.0, 0.0, skeleton.pelvis_height()], (frames, 1))
    standing = Motion.from_matrices(rot, root, skeleton).joints()
    torso, legs = body_leans(standing)
    assert torso.max() < 10 and legs.max() < 10 and tipped_frames(standing) == 0
    # frames 3-5: the whole body turned 80 degrees about the x axis (lying in the air)
    lying = rot.copy()
    lying[3:6, 0] = matrix_from_axis_angle(np.array([np.radians(80.0), 0.0, 0.0]))
    assert tipped_frames(Motion.from_matrices(lying, root, skeleton).joints()) == 3
    # bending over at the hips (spine1 turned 85 degrees forward): the torso leans, the legs do not
    bent = rot.copy()
    bent[:, JOINT_INDEX["spine1"]] = matrix_from_axis_angle(np.array([np.radians(85.0), 0.0, 0.0]))
    joints = Motion.from_matrices(bent, root, skeleton).joints()
    assert body_leans(joints)[0].max() > 60 and tipped_frames(joints) == 0


def test_approach_frames_per_action():
    assert approach_frames("sit") == 120
    assert approach_frames("lift") == 124
    with pytest.raises(Exception):
        approach_frames("dance")


def test_interaction_duration_of_a_synthetic_sit():
    frames = 120
    z = np.full(frames, 0.9)
    z[30:60] = 0.9 - 0.015 * np.arange(30)
    z[60:] = 0.45
    joints = np.zeros((frames, NUM_JOINTS, 3))
    joints[:, :, 2] = z[:, None]
    # Standing until frame 32 (within 3 cm), settled from frame 59 (within 2 cm).
    assert interaction_duration(joints, 30.0, "sit") == pytest.approx((59 - 32) / 30)
    assert interaction_duration(np.full((50, NUM_JOINTS, 3), 0.9), 30.0, "sit") is None


def test_metrics_command_prints_json(tmp_path, body, capsys):
    from core.cli import main

    motion = standing_motion(body, 6)
    save_motion_npz(tmp_path / "a.npz", motion)
    save_motion_npz(tmp_path / "anchors.npz", motion.slice(5, 6))
    front = body.vertices[:, 1].max()
    box([-0.5, front + 0.05, 0.0], [0.5, front + 0.55, 1.2]).export(tmp_path / "box.obj")
    assert load_anchors(tmp_path / "anchors.npz").rotations.shape == (1, NUM_JOINTS, 3, 3)
    code = main(["metrics", "--motion", str(tmp_path / "a.npz"), str(tmp_path / "a.npz"), "--mesh", str(tmp_path / "box.obj"),
                 "--action", "sit", "--anchors", str(tmp_path / "anchors.npz"), "--json"])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    assert len(report["motions"]) == 2
    assert report["motions"][0]["d2o_m"] == pytest.approx(0.05, abs=1e-4)
    assert report["motions"][0]["skeleton_distance_m"] == pytest.approx(0.0, abs=1e-6)
    assert report["motions"][0]["contact_iou"] is None  # neither pose touches the box
    assert report["summary"]["pct_d2o_within_2cm"] == 0.0
    assert main(["metrics", "--motion", str(tmp_path / "a.npz"), "--mesh", str(tmp_path / "missing.obj"), "--action", "sit"]) == 1


def test_a_flipped_pseudonormal_sign_is_confirmed_by_the_winding_number():
    """A recorded pose (a synthetic sit approach) where the pseudonormal sign flips: it
    reported an object point 17 cm inside the body, which winding numbers put outside and
    the grown capsules allow at most ~3 cm (capped, it still said 2.7 cm). The points it
    calls deepest are confirmed by the winding number: it agrees with the exact query."""
    from pathlib import Path

    from core.factory.anchors.objects import ObjectSpec

    case = json.loads((Path(__file__).resolve().parents[1] / "data" / "pseudonormal_flip.json").read_text())
    motion = Motion(np.array(case["rotations_wxyz"]), np.array(case["root_translation"]),
                    Skeleton(np.array(case["offsets"])), 30.0)
    obj = object_geometry(*ObjectSpec.from_json(case["object"]).mesh())
    exact = compute_metrics(motion, action="sit", obj=obj, approach=1).penetration_m
    fast = compute_metrics(motion, action="sit", obj=obj, approach=1, penetration_method="pseudonormal").penetration_m
    assert exact == 0.0
    assert fast == 0.0


# --- foot skating on the sole (ours, beside the paper's toe-joint form) --------------------


def test_sole_skating_weighs_by_the_sole_height_not_the_toe_joint():
    from core.factory.metrics.foot_skate import sole_foot_skating

    # the toe joint 3 cm up (over H: the paper's form counts nothing), the sole on the floor
    speed, fps, frames = 0.3, 30.0, 31
    xy = np.stack([speed * np.arange(frames) / fps, np.zeros(frames)], axis=1)
    toe = toe_track(np.full(frames, 0.03), xy)
    assert foot_skating(toe, fps) == 0.0
    assert sole_foot_skating(toe, np.zeros(frames), fps) == pytest.approx(100 * speed / 30, rel=1e-9)
    # a sole 1 cm up weighs 2 - 2^(0.4)
    assert sole_foot_skating(toe, np.full(frames, 0.01), fps) == pytest.approx(
        100 * speed / 30 * (2 - 2 ** 0.4), rel=1e-9)
    with pytest.raises(ValueError):
        sole_foot_skating(toe, np.zeros(frames - 1), fps)


def test_a_standing_body_gliding_on_its_soles_skates_in_compute_metrics(body):
    # the default body standing with its soles on the floor, gliding 1 cm a frame
    from core.generate.feet import sole_points

    frames = 20
    skeleton = body.skeleton
    lowest = min(float(rest[:, 2].min()) for rest, _, _ in sole_points(skeleton).feet)
    rot = np.tile(IDENTITY_QUAT, (frames, NUM_JOINTS, 1))
    trans = np.tile(body.rest_joints[0], (frames, 1)) - [0, 0, lowest]
    trans[:, 1] += 0.01 * np.arange(frames)
    wall = box([-0.5, 3.0, 0.0], [0.5, 3.5, 1.0])
    m = compute_metrics(Motion(rot, trans, skeleton), wall.vertices, wall.faces, "sit", approach=8)
    assert m.sole_skate == pytest.approx(1.0, abs=0.02)     # 1 cm a frame, the sole on the floor
    assert m.foot_skate < m.sole_skate
