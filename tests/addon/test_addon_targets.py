"""Targets and characters the add-on used to refuse or mishandle (issue 17): a target
made by a Screw modifier or Geometry Nodes on an empty base mesh (its evaluated mesh has
faces), a library-override armature (accepted: it is the override the message asked
for), the character's own body (refused), a target over the size caps (refused before it
is read), and keys that land before the scene's frame range (kept, with a warning).

Generation uses the TEST STAND-IN generator (tests/addon/addon_standin.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_addon_helpers import REPO, add_chair, bpy, bpy_exit_guard, fresh_scene, scene_dump  # noqa: F401

SHARED_CMU = REPO.parent / "shared" / "mocap" / "cmu"
needs_mocap = pytest.mark.skipif(not SHARED_CMU.is_dir(), reason="../shared/mocap/cmu is not present")


def _character():
    bpy.ops.nifty.add_character()
    return bpy.context.object


def _use(target, rig):
    s = bpy.context.scene.nifty
    s.target, s.character, s.object_front = target, rig, "POS_Y"


def _expect_error(pattern):
    before = scene_dump()
    with pytest.raises(RuntimeError, match=pattern):
        bpy.ops.nifty.generate_sit()
    assert scene_dump() == before


def screw_stool(name="Screw Stool", location=(0.0, 1.6, 0.0)):
    """A round stool made by a Screw modifier from a profile of edges: no faces of its own."""
    profile = [(0.0, 0.0, 0.0), (0.22, 0.0, 0.0), (0.22, 0.0, 0.45), (0.0, 0.0, 0.45)]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(profile, [(0, 1), (1, 2), (2, 3)], [])
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.collection.objects.link(obj)
    obj.location = location
    screw = obj.modifiers.new("Screw", "SCREW")
    screw.axis, screw.steps, screw.render_steps = "Z", 24, 24
    return obj


def nodes_box(name="Nodes Box", location=(0.0, 1.6, 0.0)):
    """A box made by Geometry Nodes (Cube -> Transform) on an empty mesh."""
    obj = bpy.data.objects.new(name, bpy.data.meshes.new(name))
    bpy.context.collection.objects.link(obj)
    obj.location = location
    tree = bpy.data.node_groups.new(name, "GeometryNodeTree")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    cube = tree.nodes.new("GeometryNodeMeshCube")
    cube.inputs["Size"].default_value = (0.5, 0.5, 0.45)
    move = tree.nodes.new("GeometryNodeTransform")
    move.inputs["Translation"].default_value = (0.0, 0.0, 0.225)
    out = tree.nodes.new("NodeGroupOutput")
    tree.links.new(cube.outputs["Mesh"], move.inputs["Geometry"])
    tree.links.new(move.outputs["Geometry"], out.inputs[0])
    obj.modifiers.new("Nodes", "NODES").node_group = tree
    return obj


@needs_mocap
@pytest.mark.parametrize("make", [screw_stool, nodes_box], ids=["screw", "geometry-nodes"])
def test_a_target_made_by_modifiers_on_an_empty_base_mesh_is_used(make):
    fresh_scene()
    rig = _character()
    target = make()
    assert len(target.data.polygons) == 0
    _use(target, rig)
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
    assert rig.animation_data.action.name == f"NIFTY Sit {target.name}"


def test_the_empty_base_mesh_without_its_modifier_says_so():
    fresh_scene()
    rig = _character()
    target = screw_stool()
    target.modifiers.remove(target.modifiers[0])
    _use(target, rig)
    _expect_error("'Screw Stool' has no faces: give it a surface")
    target = nodes_box("Nodes Nothing")
    target.modifiers[0].node_group = None
    _use(target, rig)
    _expect_error("'Nodes Nothing' has no faces after its modifiers")


@needs_mocap
def test_a_library_override_armature_is_keyed(tmp_path):
    fresh_scene()
    rig = _character()
    rig.name = "LibChar"
    lib_path = tmp_path / "lib.blend"
    bpy.data.libraries.write(str(lib_path), {rig})
    fresh_scene()
    with bpy.data.libraries.load(str(lib_path), link=True) as (_, dst):
        dst.objects = ["LibChar"]
    linked = dst.objects[0]
    override = linked.override_create(remap_local_usages=True)
    bpy.context.collection.objects.link(override)
    assert override.library is None and override.override_library is not None
    assert override.data.library is not None  # the armature data itself stays linked
    chair, _ = add_chair((0.0, 1.6, 0.0), math.pi)
    _use(chair, override)
    assert bpy.ops.nifty.generate_sit.poll()
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
    assert override.animation_data.action.name == "NIFTY Sit Chair"


def test_the_characters_own_body_is_refused_as_the_target():
    fresh_scene()
    rig = _character()
    bodies = [c for c in rig.children if c.type == "MESH"]
    if not bodies:
        pytest.skip("the body template is not installed")
    _use(bodies[0], rig)
    _expect_error(f"'{bodies[0].name}' is the body of the character '{rig.name}'.*pick the object to sit on")


def test_a_target_over_the_caps_is_refused_before_it_is_read(monkeypatch):
    from core.geometry import mesh_file
    from nifty_blender import scene_read

    fresh_scene()
    rig = _character()
    chair, _ = add_chair((0.0, 1.6, 0.0), math.pi)
    _use(chair, rig)
    monkeypatch.setattr(mesh_file, "MAX_MESH_TRIANGLES", 10)
    monkeypatch.setattr(scene_read, "mesh_world_arrays", lambda *a, **k: pytest.fail("read the mesh"))
    _expect_error("'Chair' has .* triangles .*Decimate it")


@needs_mocap
def test_keys_before_the_frame_range_are_kept_where_asked_with_a_warning():
    from nifty_blender import runtime

    fresh_scene()
    rig = _character()
    chair, _ = add_chair((0.0, 1.6, 0.0), math.pi)
    _use(chair, rig)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 250
    scene.frame_set(-200)
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
    first, last = (int(x) for x in rig.animation_data.action.frame_range)
    assert first == -200 and last == -200 + 149
    note = runtime.state().last_job.frames_note
    assert "before the scene's start frame 1" in note and f"frames -200..{last}" in note and "will not play" in note
    assert (scene.frame_start, scene.frame_end) == (1, 250)
    # inside the range: no note; past the end: the end moves, and the note says so
    scene.frame_set(1)
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"} and runtime.state().last_job.frames_note is None
    scene.frame_set(200)
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
    assert scene.frame_end == 349 and "moved from 250 to 349" in runtime.state().last_job.frames_note
