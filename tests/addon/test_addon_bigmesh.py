"""A 2-million-face target (issue 6, "Bad inputs"): it works, and fast.

What an animator expects of a dense target (a scan, a sculpt, a subdivided chair) is that
Generate Sit simply works: the generator only samples surface points from it, which is
cheap. So the add-on takes it as it is: scene_read reads the evaluated mesh in bulk
(attribute arrays, triangles split with numpy: no Python loop over faces), the
generation runs, and a bad one (here the same mesh in centimetres) is refused with the
usual message before anything in the scene changes.

The mesh triangles scene_read makes are checked against Blender's own loop triangles on
small meshes (triangles, quads with a concave one, mixed, n-gons, a modifier).

Generation uses the TEST STAND-IN generator (tests/addon/addon_standin.py, installed by
test_addon_helpers.fresh_scene), as in test_addon.py; tools/bench_addon.py times the
real model. The big box comes from tests/addon/addon_bigbox.py (shared with that script).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from addon_bigbox import add_big_box, peak_rss_mb, reset_peak_rss
from test_addon_helpers import REPO, add_chair, bpy, bpy_exit_guard, fresh_scene, scene_dump, world_heads  # noqa: F401

SHARED_CMU = REPO.parent / "shared" / "mocap" / "cmu"
needs_mocap = pytest.mark.skipif(not SHARED_CMU.is_dir(), reason="../shared/mocap/cmu is not present")
PER_SIDE = 578  # 6 x 578^2 = 2,004,504 quads (4,009,008 triangles)


def _blender_triangles(obj) -> np.ndarray:
    """The reference: Blender's loop triangles of the evaluated mesh."""
    ev = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    try:
        mesh.calc_loop_triangles()
        tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("vertices", tris)
    finally:
        ev.to_mesh_clear()
    return tris.reshape(-1, 3).astype(np.int64)


def _mesh_object(name, verts, faces):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], faces)
    mesh.update()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.collection.objects.link(obj)
    return obj


def test_mesh_triangles_match_blenders_loop_triangles():
    from nifty_blender import scene_read

    fresh_scene()
    chair, _ = add_chair((0.3, 1.5, 0.0), 0.7)                       # all triangles
    # all quads, one of them concave at corner 1 (its 0-2 diagonal lies outside it)
    dart = [(0, 0, 0), (0.3, 0.3, 0), (1, 0.2, 0), (0.2, 1, 0)]
    quads = _mesh_object("Quads", dart + [(2, 0, 0), (2, 1, 0)], [(0, 1, 2, 3), (2, 4, 5, 3)])
    # triangles and quads mixed, concave quads at corner 1 and at corner 2
    mixed = _mesh_object("Mixed", [(0, 0, 0), (0.3, 0.3, 0), (1, 0.2, 0), (0.2, 1, 0), (2, 2, 0),
                                   (0, 0, 1), (1, 0.2, 1), (0.3, 0.3, 1), (0.2, 1, 1)],
                         [(0, 1, 2, 3), (2, 4, 3), (5, 6, 7, 8)])
    bpy.ops.mesh.primitive_cylinder_add(location=(3, 0, 0))        # n-gon caps
    cylinder = bpy.context.active_object
    bpy.ops.mesh.primitive_monkey_add(location=(-3, 0, 1))         # a modifier: evaluated quads
    monkey = bpy.context.active_object
    monkey.modifiers.new("Subdivision", "SUBSURF").levels = 2
    monkey.rotation_euler = (0.4, 0.1, 2.0)
    monkey.scale = (1.5, 1.5, 1.5)
    bpy.context.view_layer.update()
    for obj in (chair, quads, mixed, cylinder, monkey):
        vertices, faces = scene_read.mesh_world_arrays(obj)
        assert faces.dtype == np.int64 and vertices.dtype == np.float64
        np.testing.assert_array_equal(faces, _blender_triangles(obj), err_msg=obj.name)
    # world space: the monkey's evaluated vertices through its matrix
    ev = monkey.evaluated_get(bpy.context.evaluated_depsgraph_get())
    co = np.array([v.co for v in ev.data.vertices])
    w = np.array(monkey.matrix_world)
    np.testing.assert_allclose(vertices, co @ w[:3, :3].T + w[:3, 3], atol=1e-5)


def test_two_million_face_target(capsys):
    from core.objects.point_cloud import sample_surface_points
    from nifty_blender import job

    fresh_scene()
    bpy.ops.nifty.add_character()
    rig = bpy.context.object
    t = time.perf_counter()
    big = add_big_box(bpy, "Big Box", PER_SIDE, location=(0.0, 1.6, 0.0), rotation_z=math.pi)
    bpy.context.view_layer.update()
    build_s = time.perf_counter() - t
    assert len(big.data.polygons) == 6 * PER_SIDE ** 2 >= 2_000_000
    s = bpy.context.scene.nifty
    s.target, s.character, s.object_front = big, rig, "POS_Y"

    # The same mesh in centimetres: refused with the usual message, nothing changed.
    big.scale = (100.0,) * 3
    before = scene_dump()
    with pytest.raises(RuntimeError, match="far bigger than a chair.*centimetres"):
        bpy.ops.nifty.generate_sit()
    assert scene_dump() == before
    big.scale = (1.0,) * 3
    bpy.context.view_layer.update()

    # Gathering the inputs (the mesh conversion) is fast and memory-light.
    reset_peak_rss()
    rss0 = peak_rss_mb()
    t = time.perf_counter()
    inputs = job.gather_inputs(bpy.context, s, "sit")
    gather_s = time.perf_counter() - t
    gather_mb = peak_rss_mb() - rss0
    assert inputs.faces.shape == (2 * 6 * PER_SIDE ** 2, 3) and len(inputs.vertices) == 6 * (PER_SIDE + 1) ** 2
    lo, hi = inputs.vertices.min(0), inputs.vertices.max(0)
    np.testing.assert_allclose(lo, [-0.25, 1.35, 0.0], atol=1e-5)
    np.testing.assert_allclose(hi, [0.25, 1.85, 0.45], atol=1e-5)
    assert gather_s < 15.0, f"gathering the inputs of a 2M-face target took {gather_s:.1f} s"

    # The generator's point sampling on it (what it does with the mesh: per front).
    t = time.perf_counter()
    points = sample_surface_points(inputs.vertices, inputs.faces, 1024, seed=0)
    sample_s = time.perf_counter() - t
    assert points.shape == (1024, 3)
    assert np.all(points >= lo - 1e-4) and np.all(points <= hi + 1e-4)
    on_a_side = np.isclose(points, lo, atol=1e-4) | np.isclose(points, hi, atol=1e-4)
    assert on_a_side.any(1).all()  # every point lies on the box's surface
    del inputs, points
    with capsys.disabled():
        print(f"\n2M-face target: built in {build_s:.1f} s, inputs gathered in {gather_s:.2f} s "
              f"(+{gather_mb:.0f} MB peak RSS), 1024 points sampled in {sample_s:.2f} s")


@needs_mocap
def test_generate_sit_on_a_two_million_face_target():
    fresh_scene()
    bpy.ops.nifty.add_character()
    rig = bpy.context.object
    big = add_big_box(bpy, "Big Box", PER_SIDE, location=(0.0, 1.6, 0.0), rotation_z=math.pi)
    s = bpy.context.scene.nifty
    s.target, s.character, s.object_front = big, rig, "POS_Y"
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
    action = rig.animation_data.action
    assert action.name == "NIFTY Sit Big Box"
    first, last = (int(x) for x in action.frame_range)
    pelvis = world_heads(rig, last)["pelvis"]
    assert np.linalg.norm(pelvis[:2] - np.array([0.0, 1.6])) < 0.3  # over the box's top
    assert 0.45 < pelvis[2] < 0.45 + 0.3
    assert -0.01 < min(world_heads(rig, first)[b][2] for b in ("left_foot", "right_foot", "left_ankle", "right_ankle")) < 0.06
