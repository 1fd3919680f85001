"""The bone-map editor (bpy 4.5 wheel, headless): a rig with odd bone names cannot be
auto-mapped (a clear message), the editor maps it row by row, validation names the
missing and duplicated joints, the map is saved as a JSON preset (to a tmp folder),
shows up in the Bone Map list, is found by detection, and Generate Sit keys the rig.

Generation uses the TEST STAND-IN generator (tests/addon/addon_standin.py, installed by
test_addon_helpers.fresh_scene), as in test_addon.py."""

from __future__ import annotations

import json
import math

import pytest
from test_addon_helpers import (MIXAMO_NAMES, REPO, add_chair, bpy, bpy_exit_guard,  # noqa: F401
                                build_rig, fresh_scene, rest_joints_for, scene_dump)

SHARED_CMU = REPO.parent / "shared" / "mocap" / "cmu"
needs_mocap = pytest.mark.skipif(not SHARED_CMU.is_dir(), reason="../shared/mocap/cmu is not present")

# Names no built-in map knows (and no prefix turns into a known one).
ODD = {j: f"q{k:02d}_{j[:3]}{j[-2:]}" for k, j in enumerate((
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
    "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist"))}


@pytest.fixture
def preset_dir(tmp_path, monkeypatch):
    folder = tmp_path / "bone_maps"
    monkeypatch.setenv("NIFTY_BONE_MAP_DIR", str(folder))
    return folder


def test_check_bone_rows_names_missing_duplicated_and_unknown():
    from nifty_blender.bone_mapping import check_bone_rows
    from nifty_blender.joints import JOINT_NAMES

    names = list(ODD.values())
    check = check_bone_rows(dict(ODD), names)
    assert check.ok and check.message() == "the bone map is complete"
    rows = dict(ODD)
    rows["left_knee"] = rows["right_knee"] = ""
    rows["left_hip"] = rows["right_hip"]
    rows["head"] = "nope"
    check = check_bone_rows(rows, names)
    assert not check.ok
    assert check.missing == ("left_knee", "right_knee")
    assert check.duplicated == {ODD["right_hip"]: ("left_hip", "right_hip")}
    assert check.unknown == {"head": "nope"}
    msg = check.message()
    assert "missing required joints: left_knee, right_knee" in msg
    assert f"bone '{ODD['right_hip']}' is used for 2 joints: left_hip, right_hip" in msg
    assert "head = 'nope'" in msg
    upper = {j: (b if j not in ("head", "neck", "spine1", "spine2", "spine3") else "") for j, b in ODD.items()}
    assert "head (or neck/spine)" in check_bone_rows(upper, names).missing
    optional = {j: b for j, b in ODD.items() if j not in ("left_wrist", "right_wrist")}
    check = check_bone_rows(optional, names)
    assert check.ok and check.unmapped == ("left_wrist", "right_wrist")
    assert len(JOINT_NAMES) == 22


def _odd_scene():
    from core.skeleton import Skeleton

    fresh_scene()
    rig = build_rig("Odd", ODD, rest_joints_for(Skeleton.template().offsets, facing="-y", a_pose_deg=30.0))
    chair, item = add_chair((0.0, 1.6, 0.0), math.pi)
    s = bpy.context.scene.nifty
    s.character, s.target, s.object_front = rig, chair, "POS_Y"
    return rig, chair, item


def _rows():
    return {r.joint: r.bone for r in bpy.context.window_manager.nifty.bone_rows}


@needs_mocap
def test_editor_maps_an_odd_rig_saves_a_preset_and_generate_keys_it(preset_dir):
    from test_addon import _check_sit

    from nifty_blender import bone_mapping, properties
    from nifty_blender.character import available_bone_maps
    from nifty_blender.joints import JOINT_INDEX, JOINT_NAMES

    rig, chair, item = _odd_scene()
    wm = bpy.context.window_manager.nifty
    # Auto-mapping fails with a message that says what to do; nothing changes.
    with pytest.raises(RuntimeError, match="No bone map fits 'Odd'"):
        bpy.ops.nifty.generate_sit()
    before = scene_dump()
    with pytest.raises(RuntimeError, match="Armature 'Odd' has no bones NIFTY can map.*pick the bones by hand"):
        bpy.ops.nifty.bone_map_fill(source="AUTO")
    assert len(wm.bone_rows) == 0 and scene_dump() == before

    # Start from empty rows: validation and saving name what is missing.
    assert bpy.ops.nifty.bone_map_fill(source="EMPTY") == {"FINISHED"}
    assert [r.joint for r in wm.bone_rows] == list(JOINT_NAMES) and not any(_rows().values())
    assert wm.bone_rows_armature == "Odd" and wm.bone_map_name == "Odd"
    with pytest.raises(RuntimeError, match="missing required joints: pelvis, left_hip"):
        bpy.ops.nifty.bone_map_validate()
    with pytest.raises(RuntimeError, match="not saved.*missing required joints"):
        bpy.ops.nifty.bone_map_save_edited(name="Odd Rig")
    assert not preset_dir.exists() or not list(preset_dir.iterdir())

    # The user picks each joint's bone (prop_search in the panel); one by mistake twice.
    for r in wm.bone_rows:
        r.bone = ODD[r.joint]
    wm.bone_rows[JOINT_INDEX["left_knee"]].bone = ODD["right_knee"]
    with pytest.raises(RuntimeError, match=f"bone '{ODD['right_knee']}' is used for 2 joints: left_knee, right_knee"):
        bpy.ops.nifty.bone_map_validate()
    wm.bone_rows[JOINT_INDEX["left_knee"]].bone = ODD["left_knee"]
    assert bpy.ops.nifty.bone_map_validate() == {"FINISHED"}
    with pytest.raises(RuntimeError, match="'Mixamo' is a built-in bone map"):
        bpy.ops.nifty.bone_map_save_edited(name="Mixamo")

    before = scene_dump()
    assert bpy.ops.nifty.bone_map_save_edited(name="Odd Rig") == {"FINISHED"}
    assert scene_dump() == before  # saving a preset does not touch the scene
    saved = json.loads((preset_dir / "Odd_Rig.json").read_text())
    assert saved["name"] == "Odd Rig" and saved["bones"] == ODD

    # The preset is listed under Bone Map, found by Auto, and Generate Sit keys the rig.
    assert "Odd Rig" in [i[0] for i in properties._bone_map_items(None, bpy.context)]
    assert bone_mapping.detect_bone_map([b.name for b in rig.data.bones],
                                        available_bone_maps(bpy.context)).name == "Odd Rig"
    assert rig.nifty.bone_map == "AUTO"
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
    feet = [ODD[f] for f in ("left_ankle", "right_ankle", "left_foot", "right_foot")]
    _check_sit(rig, chair, item, ODD["pelvis"], feet)
    # Picking the preset by name (the character's Bone Map) works too.
    rig.nifty.bone_map = "Odd Rig"
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}


def test_fill_from_a_builtin_map_and_edit_a_preset(preset_dir):
    from core.skeleton import Skeleton

    from nifty_blender.character import available_bone_maps
    from nifty_blender.joints import JOINT_INDEX, JOINT_NAMES

    fresh_scene()
    names = dict(MIXAMO_NAMES)
    rig = build_rig("Armature", names, rest_joints_for(Skeleton.template().offsets, facing="-y"),
                    drop=("spine3",))
    bpy.context.scene.nifty.character = rig
    wm = bpy.context.window_manager.nifty
    assert bpy.ops.nifty.bone_map_fill(source="Mixamo") == {"FINISHED"}
    rows = _rows()
    assert rows["left_knee"] == "mixamorig:LeftLeg" and rows["spine3"] == ""
    assert bpy.ops.nifty.bone_map_fill(source="AUTO") == {"FINISHED"}
    assert _rows() == rows
    # Unmapping an optional joint is allowed; a required one is not.
    wm.bone_rows[JOINT_INDEX["left_wrist"]].bone = ""
    assert bpy.ops.nifty.bone_map_save_edited(name="Mixamo Lite") == {"FINISHED"}
    loaded = available_bone_maps(bpy.context)["Mixamo Lite"]
    assert "left_wrist" not in loaded.bones and loaded.bones["left_knee"] == "mixamorig:LeftLeg"
    # Filling from the saved preset names the preset, so saving edits it in place.
    wm.bone_map_name = "something else"
    assert bpy.ops.nifty.bone_map_fill(source="Mixamo Lite") == {"FINISHED"}
    assert wm.bone_map_name == "Mixamo Lite" and _rows()["left_wrist"] == ""
    # Rows for another armature are not saved for this one.
    other = build_rig("Other", {j: j for j in JOINT_NAMES},
                      rest_joints_for(Skeleton.template().offsets))
    bpy.context.scene.nifty.character = other
    with pytest.raises(RuntimeError, match="no rows for 'Other': fill it first"):
        bpy.ops.nifty.bone_map_save_edited(name="X")


def test_fill_needs_a_character():
    fresh_scene()
    assert not bpy.ops.nifty.bone_map_fill.poll()
    assert not bpy.ops.nifty.bone_map_save_edited.poll()
