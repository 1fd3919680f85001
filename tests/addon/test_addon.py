"""The add-on on the bpy 4.5 wheel: registration, the operators end to end (Add NIFTY
Character + a library chair + Generate Sit; Rigify-, Mixamo-named and scaled/parented
rigs; Generate Lift onto a box), cancel and undo leaving the scene as it was, and bad
inputs, each with its message and an unchanged scene.

Generation here uses the TEST STAND-IN generator (tests/addon/addon_standin.py, installed on
the registered add-on by test_addon_helpers.fresh_scene): a real CMU clip moved so that
it ends on the object. The real model is exercised by test_addon_model.py when trained
weights are present."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from test_addon_helpers import (MIXAMO_NAMES, REPO, RIGIFY_NAMES, add_chair, bpy_exit_guard,  # noqa: F401
                                build_rig, bpy, character_facing, fresh_scene, rest_joints_for, scene_dump,
                                world_heads)

SHARED_CMU = REPO.parent / "shared" / "mocap" / "cmu"
needs_mocap = pytest.mark.skipif(not SHARED_CMU.is_dir(), reason="../shared/mocap/cmu is not present")
FEET = ("left_ankle", "right_ankle", "left_foot", "right_foot")


def test_register_unregister_register():
    import nifty_blender

    fresh_scene()
    assert hasattr(bpy.types.Scene, "nifty") and hasattr(bpy.ops.nifty, "generate_sit")
    nifty_blender.unregister()
    assert not hasattr(bpy.types.Scene, "nifty")
    assert not hasattr(bpy.types, "NIFTY_PT_main")
    nifty_blender.register()
    assert hasattr(bpy.types.Scene, "nifty") and hasattr(bpy.types, "NIFTY_PT_main")
    assert bpy.context.scene.nifty.candidates == 10


def test_enabling_imports_neither_core_nor_torch():
    code = (
        "import sys, time, bpy\n"
        f"sys.path.insert(0, {str(REPO)!r})\n"
        "t = time.perf_counter()\n"
        "import nifty_blender\n"
        "nifty_blender.register()\n"
        "print(time.perf_counter() - t)\n"
        "assert 'torch' not in sys.modules, 'torch imported on enable'\n"
        "assert not any(m == 'core' or m.startswith('core.') for m in sys.modules), 'core imported on enable'\n"
        "import os; sys.stdout.flush(); os._exit(0)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert float(out.stdout.strip().splitlines()[-1]) < 5.0  # the figure (~0.03 s) is in the note


def test_preferences_accessor_defaults_when_not_an_extension():
    from nifty_blender.preferences import get_preferences

    fresh_scene()
    prefs = get_preferences()
    assert prefs.device == "CPU" and prefs.threads == 0 and prefs.cache_dir


# ---------------------------------------------------------------------------------------
# Generate Sit / Lift through the operators


def _setup_chair_scene(rig=None, chair_at=(0.0, 1.6, 0.0), chair_yaw=math.pi):
    """A chair in front of the character, its front (local +Y) turned towards it."""
    if rig is None:
        bpy.ops.nifty.add_character()
        rig = bpy.context.object
    chair, item = add_chair(chair_at, chair_yaw)
    s = bpy.context.scene.nifty
    s.target, s.character = chair, rig
    s.object_front = "POS_Y"
    return rig, chair, item


def _seat_world(chair, item):
    seat = item.seat
    w = np.array(chair.matrix_world)
    centre = w[:3, :3] @ np.array(seat.centre) + w[:3, 3]
    return centre, seat


def _check_sit(rig, chair, item, pelvis_bone, foot_bones):
    action = rig.animation_data.action
    assert action is not None and action.name.startswith("NIFTY Sit ")
    first, last = (int(x) for x in action.frame_range)
    end = world_heads(rig, last)
    centre, seat = _seat_world(chair, item)
    pelvis = end[pelvis_bone]
    # Final pelvis over the seat: within the usable seat area, a little above its surface.
    assert np.linalg.norm(pelvis[:2] - centre[:2]) < 0.5 * max(seat.size) + 0.05, (pelvis, centre)
    assert 0.0 < pelvis[2] - seat.height < 0.3, (pelvis[2], seat.height)
    start = world_heads(rig, first)
    lowest = min(start[b][2] for b in foot_bones)
    # the foot joints stand on the sole (the NIFTY body's toe joint is 3 cm above it), never below the floor
    assert -0.01 < lowest < 0.06, f"feet {lowest * 100:.1f} cm from the floor at the start"
    return action


@needs_mocap
def test_generate_sit_on_library_chair_with_default_character():
    fresh_scene()
    rig, chair, item = _setup_chair_scene()
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
    _check_sit(rig, chair, item, "pelvis", FEET)
    assert bpy.context.window_manager.nifty.last_action.startswith("NIFTY Sit Chair")


@needs_mocap
@pytest.mark.parametrize("kind", ["rigify", "mixamo", "scaled_parented"])
def test_generate_sit_onto_other_rigs(kind):
    from core.skeleton import Skeleton

    fresh_scene()
    sk = Skeleton.template()
    if kind == "rigify":
        names = RIGIFY_NAMES
        rig = build_rig("metarig", names, rest_joints_for(sk.offsets, facing="-y", a_pose_deg=35.0), extra_root="root")
    elif kind == "mixamo":
        names = MIXAMO_NAMES
        rig = build_rig("Armature", names, rest_joints_for(sk.offsets, facing="-y", y_up=True, units=100.0))
        rig.rotation_euler = (math.pi / 2, 0.0, 0.0)
        rig.scale = (0.01,) * 3
    else:
        names = {j: j for j in RIGIFY_NAMES}
        rig = build_rig("Rig", names, rest_joints_for(sk.offsets, units=100.0))
        rig.scale = (0.01,) * 3
        empty = bpy.data.objects.new("Mover", None)
        bpy.context.collection.objects.link(empty)
        empty.rotation_euler = (0.0, 0.0, 0.9)
        empty.location = (0.5, -0.3, 0.0)
        rig.parent = empty
    bpy.context.view_layer.update()
    rig_, chair, item = _setup_chair_scene(rig)
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
    _check_sit(rig, chair, item, names["pelvis"], [names[f] for f in FEET])


@needs_mocap
def test_generate_lift_onto_box():
    rig, _ = character_facing("box", (0.0, 1.4, 0.0))
    assert bpy.ops.nifty.generate_lift() == {"FINISHED"}
    action = rig.animation_data.action
    assert action.name == "NIFTY Lift Box"
    first, last = (int(x) for x in action.frame_range)
    start, end = world_heads(rig, first), world_heads(rig, last)
    assert -0.01 < min(start[b][2] for b in FEET) < 0.06  # the foot joints stand on the sole, above the floor
    # At the end the hands are low, near the box.
    wrists = (end["left_wrist"] + end["right_wrist"]) / 2
    assert np.linalg.norm(wrists[:2] - np.array([0.0, 1.4])) < 0.8
    assert wrists[2] < 0.9


@needs_mocap
@pytest.mark.parametrize("fps", [24, 60])
def test_scene_frame_rate_is_followed(fps):
    fresh_scene(fps)
    rig, chair, item = _setup_chair_scene()
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
    first, last = (int(x) for x in rig.animation_data.action.frame_range)
    from nifty_blender import runtime

    # the Action lasts the Duration (5 s) at the scene's frame rate
    assert last - first + 1 == round(bpy.context.scene.nifty.duration * fps)
    _check_sit(rig, chair, item, "pelvis", FEET)


@needs_mocap
@pytest.mark.parametrize("seconds", [3.0, 8.0])
def test_the_duration_sets_the_actions_length_and_keeps_where_it_ends(seconds):
    """Duration was a dead control (issue 17): a longer one keys a longer Action whose
    last pose is the same (the approach is stretched in time, not in space)."""
    ends = {}
    for d in (5.0, seconds):
        fresh_scene()
        rig, chair, item = _setup_chair_scene()
        bpy.context.scene.nifty.duration = d
        assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
        first, last = (int(x) for x in rig.animation_data.action.frame_range)
        assert last - first + 1 == round(d * 30)
        assert bpy.context.scene.frame_end >= last
        ends[d] = world_heads(rig, last)["pelvis"]
    np.testing.assert_allclose(ends[seconds], ends[5.0], atol=1e-3)


def test_the_duration_says_its_range():
    from core.motion.retime import DURATION_RANGE

    fresh_scene()
    prop = bpy.context.scene.nifty.bl_rna.properties["duration"]
    assert (prop.hard_min, prop.hard_max) == DURATION_RANGE and "3-8 s" in prop.description
    import panel_recording

    records = {r.idname: r for r in panel_recording.record_panels(bpy.context)}
    shown = panel_recording.texts(records["NIFTY_PT_main"].layout)
    assert "3-8 s: 150 frames at 30 fps (the scene's)" in shown


@needs_mocap
def test_cancel_midway_leaves_the_scene_unchanged():
    import addon_standin
    from nifty_blender.job import GenerationJob, gather_inputs

    fresh_scene()
    _setup_chair_scene()
    before = scene_dump()
    inputs = gather_inputs(bpy.context, bpy.context.scene.nifty, "sit")
    job = GenerationJob(inputs, addon_standin.standin_steps)
    assert job.step() and job.step()
    assert 0 < job.fraction < 1
    job.cancel()
    assert scene_dump() == before
    assert not job.step() or job.result is None


@needs_mocap
def test_one_undo_removes_the_generation():
    fresh_scene()
    _setup_chair_scene()
    bpy.ops.ed.undo_push(message="before")
    before = scene_dump()
    assert bpy.ops.nifty.generate_sit("EXEC_DEFAULT", True) == {"FINISHED"}
    assert scene_dump() != before
    bpy.ops.ed.undo()
    assert scene_dump() == before


@needs_mocap
def test_apply_another_candidate_makes_another_action():
    fresh_scene()
    rig, _, _ = _setup_chair_scene()
    bpy.context.scene.nifty.candidates = 3
    bpy.ops.nifty.generate_sit()
    first = rig.animation_data.action
    assert bpy.ops.nifty.apply_candidate(index=2) == {"FINISHED"}
    assert rig.animation_data.action != first and first.name in bpy.data.actions


# ---------------------------------------------------------------------------------------
# Bad inputs: a message that says what to do, and the scene left exactly as it was


def _expect_error(operator, pattern):
    before = scene_dump()
    with pytest.raises(RuntimeError, match=pattern):
        operator()
    assert scene_dump() == before


def test_no_target():
    fresh_scene()
    bpy.ops.nifty.add_character()
    for o in bpy.context.selected_objects:
        o.select_set(False)
    _expect_error(bpy.ops.nifty.generate_sit, "Select the mesh to sit on")


def test_non_mesh_target():
    fresh_scene()
    bpy.ops.nifty.add_character()
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    bpy.context.collection.objects.link(cam)
    bpy.context.view_layer.objects.active = cam
    cam.select_set(True)
    _expect_error(bpy.ops.nifty.generate_sit, "not a mesh")


def _character_and(mesh_obj):
    bpy.ops.nifty.add_character()
    s = bpy.context.scene.nifty
    s.character = bpy.context.object
    s.target = mesh_obj


def test_empty_mesh():
    fresh_scene()
    obj = bpy.data.objects.new("Nothing", bpy.data.meshes.new("Nothing"))
    bpy.context.collection.objects.link(obj)
    _character_and(obj)
    _expect_error(bpy.ops.nifty.generate_sit, "'Nothing' has no faces")


def test_mesh_100x_too_large():
    fresh_scene()
    chair, _ = add_chair((0.0, 1.5, 0.0))
    chair.scale = (100.0,) * 3
    _character_and(chair)
    _expect_error(bpy.ops.nifty.generate_sit, "far bigger than a chair.*centimetres")


def test_negative_object_scale():
    fresh_scene()
    chair, _ = add_chair((0.0, 1.5, 0.0))
    chair.scale = (-1.0, 1.0, 1.0)
    _character_and(chair)
    _expect_error(bpy.ops.nifty.generate_sit, "negative .*scale.*Apply > Scale")


@needs_mocap
def test_character_far_from_object():
    fresh_scene()
    chair, _ = add_chair((0.0, 12.0, 0.0))
    _character_and(chair)
    _expect_error(bpy.ops.nifty.generate_sit, r"starts 12\.\d+ m from the object")


def test_armature_with_no_mappable_bones():
    fresh_scene()
    data = bpy.data.armatures.new("Blob")
    rig = bpy.data.objects.new("Blob", data)
    bpy.context.collection.objects.link(rig)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    b = data.edit_bones.new("Bone")
    b.tail = (0, 0, 1)
    bpy.ops.object.mode_set(mode="OBJECT")
    chair, _ = add_chair((0.0, 1.5, 0.0))
    s = bpy.context.scene.nifty
    s.character, s.target = rig, chair
    # The button is disabled and says why ...
    _expect_error(bpy.ops.nifty.generate_sit, "No bone map fits 'Blob'")
    # ... and forcing a map (the character's own setting) names what is missing.
    rig.nifty.bone_map = "Mixamo"
    _expect_error(bpy.ops.nifty.generate_sit, "does not fit armature 'Blob'.*lacks")


def test_linked_armature(tmp_path):
    from core.skeleton import Skeleton

    fresh_scene()
    rig = build_rig("LibRig", {j: j for j in RIGIFY_NAMES}, rest_joints_for(Skeleton.template().offsets))
    lib_path = tmp_path / "lib.blend"
    bpy.data.libraries.write(str(lib_path), {rig})
    fresh_scene()
    with bpy.data.libraries.load(str(lib_path), link=True) as (src, dst):
        dst.objects = ["LibRig"]
    linked = dst.objects[0]
    bpy.context.collection.objects.link(linked)
    chair, _ = add_chair((0.0, 1.5, 0.0))
    s = bpy.context.scene.nifty
    s.character, s.target = linked, chair
    _expect_error(bpy.ops.nifty.generate_sit, "linked from a library")
    from nifty_blender.character import character
    from nifty_blender.core_access import RetargetError

    with pytest.raises(RetargetError, match="library override"):
        character(linked)
