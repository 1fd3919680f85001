"""The add-on's own bad inputs, as one table (issue 17): each case builds a scene through
real bpy, presses Generate Sit (or Apply) through the operator, and checks the message
the animator reads and that the scene is exactly as it was (a dump of the data-blocks,
every object's transform, parent, data, action, NLA and pose, every action's curves and
key counts, the frame range and the selection: test_addon_helpers.scene_dump).

Generation uses the TEST STAND-IN generator (tests/addon/addon_standin.py) unless a case
needs the product's (the corrupt weights file)."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest
from test_addon_helpers import (REPO, add_chair, bpy, bpy_exit_guard, build_rig, fresh_scene,  # noqa: F401
                                rest_joints_for, scene_dump)

SHARED_CMU = REPO.parent / "shared" / "mocap" / "cmu"


def _character():
    bpy.ops.nifty.add_character()
    return bpy.context.object


def _chair_scene(at=(0.0, 1.6, 0.0)):
    rig = _character()
    chair, _ = add_chair(at, math.pi)
    s = bpy.context.scene.nifty
    s.target, s.character, s.object_front = chair, rig, "POS_Y"
    return rig, chair


def _mesh(name, verts, faces):
    obj = bpy.data.objects.new(name, bpy.data.meshes.new(name))
    obj.data.from_pydata(verts, [], faces)
    bpy.context.collection.objects.link(obj)
    return obj


def _target(obj):
    s = bpy.context.scene.nifty
    s.target = obj
    if s.character is None:
        s.character = _character()


# Each case: setup(tmp_path, monkeypatch) -> the operator to press (default Generate Sit);
# the message's pattern.
def empty_mesh(tmp, mp):
    _target(_mesh("Nothing", [], []))


def edges_only(tmp, mp):
    _target(_mesh("Wire", [(0, 1.5, 0), (0.5, 1.5, 0), (0.5, 1.5, 0.5)], []))


def no_target(tmp, mp):
    _character()
    for o in bpy.context.selected_objects:
        o.select_set(False)


def camera_target(tmp, mp):
    _character()
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    bpy.context.collection.objects.link(cam)
    bpy.context.view_layer.objects.active = cam
    cam.select_set(True)


def no_armature(tmp, mp):
    chair, _ = add_chair((0.0, 1.6, 0.0))
    bpy.context.view_layer.objects.active = chair
    chair.select_set(True)


def odd_bone_names(tmp, mp):
    from core.skeleton import Skeleton

    rig = build_rig("Odd", {j: f"b{k:02d}_x" for k, j in enumerate(
        ("pelvis left_hip right_hip spine1 left_knee right_knee spine2 left_ankle right_ankle spine3 left_foot "
         "right_foot neck left_collar right_collar head left_shoulder right_shoulder left_elbow right_elbow "
         "left_wrist right_wrist").split())}, rest_joints_for(Skeleton.template().offsets))
    chair, _ = add_chair((0.0, 1.6, 0.0))
    s = bpy.context.scene.nifty
    s.character, s.target = rig, chair


def forced_wrong_bone_map(tmp, mp):
    rig, _ = _chair_scene()
    rig.nifty.bone_map = "Mixamo"


def scaled_by_100(tmp, mp):
    _, chair = _chair_scene()
    chair.scale = (100.0,) * 3


def scaled_by_0001(tmp, mp):
    _, chair = _chair_scene()
    chair.scale = (0.001,) * 3


def mirrored(tmp, mp):
    _, chair = _chair_scene()
    chair.scale = (-1.0, 1.0, 1.0)


def floating(tmp, mp):
    _, chair = _chair_scene()
    chair.location.z = 0.5


def sunk(tmp, mp):
    _, chair = _chair_scene()
    chair.location.z = -0.3


def nan_vertex(tmp, mp):
    _, chair = _chair_scene()
    chair.data.vertices[0].co = (float("nan"), 0.0, 0.0)


def too_many_triangles(tmp, mp):
    from core.geometry import mesh_file

    _chair_scene()
    mp.setattr(mesh_file, "MAX_MESH_TRIANGLES", 10)


def own_body(tmp, mp):
    rig, _ = _chair_scene()
    bodies = [c for c in rig.children if c.type == "MESH"]
    if not bodies:
        pytest.skip("the body template is not installed")
    bpy.context.scene.nifty.target = bodies[0]


def too_far(tmp, mp):
    _chair_scene(at=(0.0, 12.0, 0.0))


def nan_guidance(tmp, mp):
    _chair_scene()
    bpy.context.scene.nifty.guidance = float("nan")


def nan_cfg(tmp, mp):
    _chair_scene()
    bpy.context.scene.nifty.cfg = float("nan")


def nan_duration(tmp, mp):
    _chair_scene()
    bpy.context.scene.nifty.duration = float("nan")


def duration_from_an_old_file(tmp, mp):
    _chair_scene()
    bpy.context.scene.nifty["duration"] = 10.0  # saved under the old 1-10 s range: not clamped on load


def start_empty_missing(tmp, mp):
    _chair_scene()
    bpy.context.scene.nifty.start_mode = "EMPTY"


def front_points_up(tmp, mp):
    _, chair = _chair_scene()
    chair.rotation_euler = (math.pi / 2, 0.0, 0.0)  # its local +Y now points up
    chair.location.z = 0.45                         # ... standing on the floor again
    bpy.context.view_layer.update()
    low = min((chair.matrix_world @ v.co).z for v in chair.data.vertices)
    chair.location.z -= low


def edit_mode(tmp, mp):
    _, chair = _chair_scene()
    bpy.context.view_layer.objects.active = chair
    bpy.ops.object.mode_set(mode="EDIT")


def linked_armature(tmp, mp):
    from core.skeleton import Skeleton

    rig = build_rig("LibRig", {j: j for j in (
        "pelvis left_hip right_hip spine1 left_knee right_knee spine2 left_ankle right_ankle spine3 left_foot "
        "right_foot neck left_collar right_collar head left_shoulder right_shoulder left_elbow right_elbow "
        "left_wrist right_wrist").split()}, rest_joints_for(Skeleton.template().offsets))
    bpy.data.libraries.write(str(tmp / "lib.blend"), {rig})
    fresh_scene()
    with bpy.data.libraries.load(str(tmp / "lib.blend"), link=True) as (_, dst):
        dst.objects = ["LibRig"]
    bpy.context.collection.objects.link(dst.objects[0])
    chair, _ = add_chair((0.0, 1.6, 0.0))
    s = bpy.context.scene.nifty
    s.character, s.target = dst.objects[0], chair


def corrupt_weights(tmp, mp):
    from nifty_blender import job, preferences, runtime

    folder = tmp / "weights"
    shutil.copytree(REPO / "core" / "weights" / "sit", folder / "sit")
    data = (folder / "sit" / "denoiser.pt").read_bytes()
    (folder / "sit" / "denoiser.pt").write_bytes(data[: len(data) // 2])
    mp.setattr(job, "get_preferences", lambda context=None: preferences.Preferences(weights_dir=str(folder)))
    _chair_scene()
    runtime.state().generator = None  # the product's generator: it loads the weights


def apply_past_the_candidates(tmp, mp):
    _chair_scene()
    bpy.context.scene.nifty.candidates = 2
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}  # the dump is taken after this
    return lambda: bpy.ops.nifty.apply_candidate(index=5)


CASES = [
    (empty_mesh, "'Nothing' has no faces"),
    (edges_only, "'Wire' has no faces"),
    (no_target, "Select the mesh to sit on"),
    (camera_target, "not a mesh"),
    (no_armature, "Pick a Character"),
    (odd_bone_names, "No bone map fits 'Odd'"),
    (forced_wrong_bone_map, "does not fit armature 'NIFTY Character'.*lacks"),
    (scaled_by_100, "far bigger than a chair.*centimetres"),
    (scaled_by_0001, "far smaller than a chair"),
    (mirrored, "negative .*scale.*Apply > Scale"),
    (floating, "50 cm above the floor .*Move it down by 0.500 m"),
    (sunk, "30 cm below the floor .*Move it up"),
    (nan_vertex, "NaN or inf"),
    (too_many_triangles, "'Chair' has .* triangles .*Decimate it"),
    (own_body, "is the body of the character"),
    (too_far, r"starts 12\.\d+ m from the object"),
    (nan_guidance, "guidance strength must be a finite number"),
    (nan_cfg, "classifier-free guidance scale must be a finite number"),
    (nan_duration, "duration must be between 3 and 8 s"),
    (duration_from_an_old_file, "duration must be between 3 and 8 s.*got 10"),
    (start_empty_missing, "Start is set to an Empty but none is picked"),
    (front_points_up, "front axis POS_Y points straight up or down"),
    (edit_mode, "Switch to Object Mode first"),
    (linked_armature, "linked from a library: make a library override"),
    (corrupt_weights, "sha256"),
    (apply_past_the_candidates, "there are only 2 candidates"),
]
NEEDS_MOCAP = {too_far, apply_past_the_candidates}


@pytest.mark.parametrize("setup, pattern", CASES, ids=[c[0].__name__ for c in CASES])
def test_a_bad_input_says_what_to_do_and_changes_nothing(setup, pattern, tmp_path, monkeypatch):
    if setup in NEEDS_MOCAP and not SHARED_CMU.is_dir():
        pytest.skip("../shared/mocap/cmu is not present")
    fresh_scene()
    press = setup(tmp_path, monkeypatch) or bpy.ops.nifty.generate_sit
    before = scene_dump()
    with pytest.raises(RuntimeError, match=pattern):
        press()
    assert scene_dump() == before
    if bpy.context.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")


def test_the_table_is_big_enough():
    assert len(CASES) >= 25
