"""Retargeting onto armatures in many conventions: the keyed bones land exactly where
forward kinematics puts our joints (rest pose, bone rolls, facing, Y-up armature space,
object scale and parenting all compensated), bone maps are detected by name, and the
keyed Action is new, slotted and never replaces existing animation. Also: the add-on's
copies of core's joint tables and quaternion conversions equal core's."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_addon_helpers import (MIXAMO_NAMES, bpy_exit_guard,  # noqa: F401
                                 RIGIFY_NAMES, REPO, build_rig, bpy, fresh_scene, rest_joints_for,
                                world_heads)

from nifty_blender import bone_mapping
from nifty_blender.apply import apply_motion
from nifty_blender.character import character
from nifty_blender.core_access import RetargetError
from nifty_blender.joints import JOINT_INDEX, JOINT_NAMES

SHARED_CMU = REPO.parent / "shared" / "mocap" / "cmu"
NIFTY_NAMES = {j: j for j in JOINT_NAMES}
SMPL_NAMES = {j: "m_avg_" + b
              for j, b in bone_mapping.BoneMap.from_json(bone_mapping.BUILTIN_MAP_DIR / "smpl.json").bones.items()}


@pytest.fixture(scope="module")
def clip():
    if not SHARED_CMU.is_dir():
        pytest.skip("../shared/mocap/cmu is not present")
    import addon_standin

    return addon_standin.load_clip("sit/13_01.bvh").slice(0, 90)


def _onto(motion, skeleton):
    from core.motion.motion import Motion

    return Motion(motion.rotations, motion.root_translation, skeleton, motion.fps)


def test_joint_layout_matches_core():
    from core import skeleton
    from nifty_blender import joints

    assert tuple(skeleton.JOINT_NAMES) == joints.JOINT_NAMES
    assert tuple(skeleton.PARENTS) == joints.PARENTS
    assert skeleton.JOINT_INDEX == joints.JOINT_INDEX


def test_quaternion_copies_match_core():
    """The add-on's numpy quaternion conversions (kept: core's are torch and differ in
    the last bits) agree with core.rotations."""
    from core import rotations
    from nifty_blender import quaternions

    rng = np.random.default_rng(5)
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q[q[:, 0] < 0] *= -1
    q[:4] = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]  # every branch, 180-degree turns
    m = rotations.matrix_from_quat(q)
    np.testing.assert_allclose(quaternions.matrix_from_quat_wxyz(q), m, atol=1e-12)
    np.testing.assert_allclose(quaternions.quat_wxyz_from_matrix(m), rotations.quat_from_matrix(m), atol=1e-9)


def test_builtin_maps_load_and_detect():
    maps = bone_mapping.load_bone_maps()
    assert {"NIFTY", "SMPL", "Mixamo", "Rigify Metarig"} <= set(maps)
    assert bone_mapping.detect_bone_map(MIXAMO_NAMES.values()).name == "Mixamo"
    assert bone_mapping.detect_bone_map([n.replace("mixamorig:", "") for n in MIXAMO_NAMES.values()]).name == "Mixamo"
    assert bone_mapping.detect_bone_map(RIGIFY_NAMES.values()).name == "Rigify Metarig"
    assert bone_mapping.detect_bone_map(SMPL_NAMES.values()).name == "SMPL"
    assert bone_mapping.detect_bone_map(NIFTY_NAMES.values()).name == "NIFTY"
    assert bone_mapping.detect_bone_map(["Bone", "Bone.001"]) is None
    msg = bone_mapping.unmappable_message("Rig", ["Bone", "Bone.001"])
    assert "Rig" in msg and "Bone, Bone.001" in msg and "bone map" in msg


def test_user_preset_overrides_and_bad_preset_is_skipped(tmp_path, monkeypatch):
    from nifty_blender.character import available_bone_maps

    monkeypatch.setenv("NIFTY_BONE_MAP_DIR", str(tmp_path))  # the preferences' preset folder
    custom = {j: "X_" + j for j in JOINT_NAMES}
    bone_mapping.BoneMap(name="My Rig", bones=custom).save_json(tmp_path / "my_rig.json")
    (tmp_path / "broken.json").write_text("{not json")
    maps = available_bone_maps()
    assert "My Rig" in maps and maps == bone_mapping.load_bone_maps(tmp_path)
    assert bone_mapping.detect_bone_map(custom.values(), maps).name == "My Rig"
    with pytest.raises(RetargetError, match="unknown joints"):
        bone_mapping.BoneMap.from_dict({"bones": {"tail": "Tail"}})


CASES = {
    # name: (bone names, rest convention, object setup)
    "nifty_tpose": (NIFTY_NAMES, {}, {}),
    "mixamo_yup_cm_scaled": (MIXAMO_NAMES, {"facing": "-y", "y_up": True, "units": 100.0},
                             {"scale": 0.01, "rot_x": math.pi / 2}),
    "rigify_apose_facing_minus_y": (RIGIFY_NAMES, {"facing": "-y", "a_pose_deg": 40.0}, {"root": "root"}),
    "smpl_prefixed": (SMPL_NAMES, {"a_pose_deg": 10.0}, {}),
    "parented_to_rotated_empty": (NIFTY_NAMES, {"units": 100.0},
                                  {"scale": 0.01, "empty_yaw": 0.7, "empty_loc": (1.0, -2.0, 0.0)}),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_keyed_bones_follow_forward_kinematics(case, clip):
    from core.skeleton import Skeleton
    names, convention, setup = CASES[case]
    fresh_scene()
    skeleton = Skeleton(clip.skeleton.offsets)
    rest = rest_joints_for(skeleton.offsets, **convention)
    rig = build_rig("Rig", names, rest, roll_seed=len(case), extra_root=setup.get("root"))
    if "scale" in setup:
        rig.scale = (setup["scale"],) * 3
    if "rot_x" in setup:
        rig.rotation_euler = (setup["rot_x"], 0.0, 0.0)
    if "empty_yaw" in setup:
        empty = bpy.data.objects.new("Parent", None)
        bpy.context.collection.objects.link(empty)
        empty.location = setup["empty_loc"]
        empty.rotation_euler = (0.0, 0.0, setup["empty_yaw"])
        rig.parent = empty
    bpy.context.view_layer.update()
    char = character(rig)
    # Bone lengths measured on the rig equal the skeleton's (world metres).
    assert np.allclose(char.bone_lengths, skeleton.bone_lengths, atol=1e-4)
    motion = _onto(clip, skeleton)
    action, kept = apply_motion(bpy.context, rig, motion, "Test", 1, char=char)
    assert kept is None and rig.animation_data.action == action
    expected = motion.joints()
    by_bone = {names[j]: i for i, j in enumerate(JOINT_NAMES)}
    for f in (0, 45, 89):
        heads = world_heads(rig, 1 + f)
        err = max(np.linalg.norm(heads[b] - expected[f, j]) for b, j in by_bone.items())
        assert err < 2e-3, f"{case}: frame {f} bones are {err * 1000:.1f} mm off"


def test_keying_makes_new_slotted_actions_and_keeps_old_ones(clip):
    from core.skeleton import Skeleton
    fresh_scene()
    skeleton = Skeleton(clip.skeleton.offsets)
    rig = build_rig("Rig", NIFTY_NAMES, rest_joints_for(skeleton.offsets))
    old = bpy.data.actions.new("Walk")
    rig.animation_data_create().action = old
    a1, kept = apply_motion(bpy.context, rig, _onto(clip, skeleton), "NIFTY Sit Chair", 1)
    assert kept == old and old.use_fake_user and "Walk" in bpy.data.actions
    a2, _ = apply_motion(bpy.context, rig, _onto(clip, skeleton), "NIFTY Sit Chair", 1)
    assert a1.name == "NIFTY Sit Chair" and a2.name == "NIFTY Sit Chair.001"
    assert a1 != a2 and rig.animation_data.action == a2
    # Slotted (Blender 4.4+): the curves live in a channel bag for the object's slot.
    assert len(a2.slots) == 1 and rig.animation_data.action_slot == a2.slots[0]
    bag = a2.layers[0].strips[0].channelbag(a2.slots[0])
    paths = {fc.data_path for fc in bag.fcurves}
    assert 'pose.bones["pelvis"].location' in paths and 'pose.bones["left_knee"].rotation_quaternion' in paths
    assert all(len(fc.keyframe_points) == 90 for fc in bag.fcurves)
    # Pushed to the NLA: a new track, the active action unchanged.
    a3, _ = apply_motion(bpy.context, rig, _onto(clip, skeleton), "NIFTY Sit Chair", 1, push_to_nla=True)
    assert rig.animation_data.action == a2
    track = rig.animation_data.nla_tracks[-1]
    assert track.strips[0].action == a3 and track.strips[0].action_slot == a3.slots[0]


def test_euler_rotation_mode_bones_are_keyed_as_euler(clip):
    from core.skeleton import Skeleton
    fresh_scene()
    skeleton = Skeleton(clip.skeleton.offsets)
    rig = build_rig("Rig", NIFTY_NAMES, rest_joints_for(skeleton.offsets, a_pose_deg=30))
    for pb in rig.pose.bones:
        pb.rotation_mode = "YXZ"
    motion = _onto(clip, skeleton)
    apply_motion(bpy.context, rig, motion, "Euler", 1)
    expected = motion.joints()
    heads = world_heads(rig, 60)
    err = max(np.linalg.norm(heads[j] - expected[59, i]) for i, j in enumerate(JOINT_NAMES))
    assert err < 2e-3


def test_rig_missing_optional_joints_still_maps(clip):
    """A rig without spine2/collars/toes: the mapped bones still follow their joints."""
    from core.skeleton import Skeleton
    fresh_scene()
    skeleton = Skeleton(clip.skeleton.offsets)
    drop = ("spine2", "left_collar", "right_collar", "left_foot", "right_foot")
    rig = build_rig("Rig", MIXAMO_NAMES, rest_joints_for(skeleton.offsets), drop=drop)
    char = character(rig)
    assert char.bone_map.name == "Mixamo"
    motion = _onto(clip, skeleton)
    apply_motion(bpy.context, rig, motion, "Partial", 1, char=char)
    heads = world_heads(rig, 40)
    expected = motion.joints()[39]
    for j in ("left_knee", "left_ankle", "right_elbow", "head"):
        assert np.linalg.norm(heads[MIXAMO_NAMES[j]] - expected[JOINT_INDEX[j]]) < 0.03
