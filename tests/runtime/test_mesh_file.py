"""Reading object meshes from files (issue 17): glTF turned from Y up to Z up, the caps on
size checked before heavy work, and objects that do not stand on the floor refused with
the height found."""

import numpy as np
import pytest
import trimesh

from core.errors import MeshError
from core.generate import check_mesh
from core.geometry import mesh_file
from core.geometry.mesh_file import load_mesh_file
from core.objects.library import make_object


@pytest.fixture
def chair():
    c = make_object("chair", 0)
    return np.asarray(c.vertices, dtype=np.float64), np.asarray(c.faces, dtype=np.int64)


@pytest.mark.parametrize("suffix", [".glb", ".gltf"])
def test_gltf_is_turned_from_y_up_to_z_up(chair, tmp_path, suffix):
    v, f = chair
    y_up = np.stack([v[:, 0], v[:, 2], -v[:, 1]], 1)  # what a glTF exporter (Blender's) writes
    path = tmp_path / f"chair{suffix}"
    trimesh.Trimesh(y_up, f, process=False).export(path)
    got_v, got_f = load_mesh_file(path)
    np.testing.assert_allclose(got_v, v, atol=1e-6)
    np.testing.assert_array_equal(got_f, f)
    check_mesh(got_v, got_f)  # on the floor, upright: accepted


def test_obj_is_read_as_it_is(chair, tmp_path):
    v, f = chair
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "chair.obj")
    got_v, _ = load_mesh_file(tmp_path / "chair.obj")
    np.testing.assert_allclose(got_v, v, atol=1e-6)


def test_a_mesh_over_the_caps_is_refused_before_any_work(chair, tmp_path, monkeypatch):
    v, f = chair
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "chair.obj")
    monkeypatch.setattr(mesh_file, "MAX_MESH_TRIANGLES", len(f) - 1)
    with pytest.raises(MeshError, match=f"has {len(f):,} triangles .* Decimate it"):
        load_mesh_file(tmp_path / "chair.obj")
    with pytest.raises(MeshError, match="Decimate it"):
        check_mesh(v, f)  # the generation path's check (the add-on's too)
    monkeypatch.undo()
    monkeypatch.setattr(mesh_file, "MAX_MESH_VERTICES", len(v) - 1)
    with pytest.raises(MeshError, match="vertices: more than"):
        check_mesh(v, f)
    monkeypatch.undo()
    monkeypatch.setattr(mesh_file, "MAX_MESH_FILE_BYTES", 100)
    monkeypatch.setattr(trimesh, "load", lambda *a, **k: pytest.fail("parsed a file over the cap"))
    with pytest.raises(MeshError, match="GB of a 5,000,000-triangle mesh"):
        load_mesh_file(tmp_path / "chair.obj")


def test_the_default_caps_take_the_four_million_triangle_target_the_readme_promises():
    assert mesh_file.MAX_MESH_TRIANGLES >= 4_009_008


@pytest.mark.parametrize("dz, message", [(0.5, "50 cm above the floor"), (-0.1, "10 cm below the floor"),
                                         (0.03, "3 cm above the floor")])
def test_an_object_off_the_floor_is_refused_with_the_height_found(chair, dz, message):
    v, f = chair
    with pytest.raises(MeshError, match=message):
        check_mesh(v + [0.0, 0.0, dz], f)


@pytest.mark.parametrize("dz", [0.0, 0.015, -0.015])
def test_an_object_on_the_floor_within_two_centimetres_is_accepted(chair, dz):
    v, f = chair
    check_mesh(v + [0.3, -2.0, dz], f)


def test_unreadable_mesh_files_say_so(tmp_path):
    (tmp_path / "bad.glb").write_bytes(b"glTF\x02\x00\x00\x00garbage")
    (tmp_path / "dir.obj").mkdir()
    for name, message in (("bad.glb", "cannot read mesh|holds no triangles"), ("dir.obj", "is a folder"),
                          ("missing.ply", "no mesh file")):
        with pytest.raises(MeshError, match=message):
            load_mesh_file(tmp_path / name)


def _triangles(faces) -> list[tuple[int, ...]]:
    """Each triangle turned to start at its smallest index (winding kept), sorted: a
    polygon may be cut into a fan from another corner."""
    out = []
    for t in np.asarray(faces).tolist():
        k = t.index(min(t))
        out.append(tuple(t[k:] + t[:k]))
    return sorted(out)


def test_a_plain_obj_is_read_without_trimesh_as_trimesh_reads_it(chair, tmp_path, monkeypatch):
    """The small OBJ reader (issue 18: importing trimesh is a tenth of ``sample``'s run)
    gives trimesh's vertices and triangles, on an exported mesh and on a hand-written one
    with quads, a pentagon, slashed corners and negative indices."""
    v, f = chair
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "chair.obj")
    text = ("# hand-written\no part\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 0.5 0.5 0.5\n"
            "vt 0 0\nvn 0 0 1\nf 1/1/1 2/1/1 3/1/1 4/1/1\ng top\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nv 0.5 1.5 1\n"
            "s off\nf -5//1 -4//1 -3//1 -2//1 -1//1\nf 5 6 2\n")
    (tmp_path / "hand.obj").write_text(text)
    # materials skipped (trimesh would look for the .mtl and need an image library)
    (tmp_path / "hand_mtl.obj").write_text("mtllib x.mtl\nusemtl m\n" + text)
    for name, same_as in (("chair.obj", "chair.obj"), ("hand_mtl.obj", "hand.obj")):
        reference = trimesh.load(tmp_path / same_as, force="mesh", process=False)
        with monkeypatch.context() as m:
            m.setattr(trimesh, "load", lambda *a, **k: pytest.fail("read by trimesh"))
            got_v, got_f = load_mesh_file(tmp_path / name)
        np.testing.assert_allclose(got_v, reference.vertices, atol=1e-9)
        assert _triangles(got_f) == _triangles(reference.faces)  # the same triangles, the same winding
    assert got_f.tolist() == [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7], [4, 7, 8], [4, 5, 1]]


def test_an_obj_the_small_reader_does_not_take_goes_to_trimesh(tmp_path):
    from core.geometry.obj_file import NotPlainObj, read_obj

    (tmp_path / "odd.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nv 1 x 0\n")
    with pytest.raises(NotPlainObj):
        read_obj(tmp_path / "odd.obj")
    with pytest.raises(MeshError, match="cannot read mesh|holds no triangles|not numbers"):
        load_mesh_file(tmp_path / "odd.obj")   # trimesh's turn: it cannot read "x" either
    (tmp_path / "bad_index.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    with pytest.raises(MeshError, match="index vertices that do not exist"):
        load_mesh_file(tmp_path / "bad_index.obj")


@pytest.fixture
def box():
    b = make_object("box", 0)
    return np.asarray(b.vertices, dtype=np.float64), np.asarray(b.faces, dtype=np.int64)


@pytest.mark.parametrize("dz", [0.35, 0.75, 1.0])
def test_a_box_on_a_table_may_be_lifted(box, dz):
    v, f = box
    check_mesh(v + [0.0, 0.0, dz], f, "lift")


@pytest.mark.parametrize("dz, message", [(0.1, "10 cm above the floor.*onto a table or shelf 35-100 cm up"),
                                         (1.2, "120 cm above the floor.*onto a table or shelf 35-100 cm up")])
def test_a_box_neither_on_the_floor_nor_on_a_table_is_refused(box, dz, message):
    v, f = box
    with pytest.raises(MeshError, match=message):
        check_mesh(v + [0.0, 0.0, dz], f, "lift")


def test_a_chair_on_a_table_is_refused_for_a_sit(chair):
    v, f = chair
    with pytest.raises(MeshError, match="75 cm above the floor.*can be lifted, not sat on"):
        check_mesh(v + [0.0, 0.0, 0.75], f, "sit")


def test_a_raised_objects_frame_stands_on_the_floor_under_it(box):
    """The models see how high a box on a table stands in its points: the frame's origin
    is the floor under its bottom centre (as the raised lift anchors' objects are)."""
    from core.generate import GenerationRequest, load_models
    from core.generate.scene import prepare_scene

    v, f = box
    models = load_models("lift")
    for front in ("+y", "auto"):
        raised = prepare_scene(GenerationRequest(action="lift", vertices=v + [0.5, 2.0, 0.8], faces=f, num_samples=2,
                                                 seed=0, front=front, start_xy=(0.5, 0.0)), models)
        floor = prepare_scene(GenerationRequest(action="lift", vertices=v + [0.5, 2.0, 0.0], faces=f, num_samples=2,
                                                seed=0, front=front, start_xy=(0.5, 0.0)), models)
        for m in raised.world_from_objects:
            assert m[2, 3] == 0.0
        pts_r, pts_f = raised.conditions.object_points, floor.conditions.object_points
        np.testing.assert_allclose(pts_r[..., 2] - 0.8, pts_f[..., 2], atol=1e-5)    # the same points, 0.8 m up
        np.testing.assert_allclose(pts_r[..., :2], pts_f[..., :2], atol=1e-5)
        np.testing.assert_allclose(raised.conditions.object_pose, floor.conditions.object_pose, atol=1e-5)


def test_a_lift_from_a_table_runs_on_the_lift_raised_weights_and_a_floor_lift_on_the_lift_ones(box):
    from core.generate.models import RAISED_LIFT, WEIGHTS_DIR, load_models, request_weights_dir

    assert request_weights_dir("lift", None, raised=True) == str(WEIGHTS_DIR / RAISED_LIFT)
    assert request_weights_dir("lift", None, raised=False) is None            # the action's own: lift/
    assert request_weights_dir("sit", None, raised=True) is None
    assert request_weights_dir("lift", "/my/weights", raised=True) == "/my/weights"   # a named folder wins
    raised = load_models("lift", request_weights_dir("lift", None, True))           # hash-checked
    assert raised.denoiser is not load_models("lift").denoiser
