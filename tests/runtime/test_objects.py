"""Objects: validation, canonical frames, point clouds, the procedural library, the picture."""

import dataclasses

import numpy as np
import pytest
import torch
import trimesh

from core.errors import InputError, MeshError
from core.geometry import MeshQuery, validate_mesh
from core.geometry.validate import OBJECT_MAX_EXTENT_M, OBJECT_MIN_EXTENT_M, check_object_size
from core.objects import (
    OBJECT_KINDS, canonicalize_mesh, kinds_for, make_object, sample_surface_points,
)
from core.factory.pictures.library_sheet import render_object, write_png


def _box(extents=(0.4, 0.3, 0.5)):
    m = trimesh.creation.box(extents=extents)
    return np.asarray(m.vertices), np.asarray(m.faces)


def _world(translation, angle_z, scale):
    """4x4 world matrix T * Rz(angle) * s."""
    c, s = np.cos(angle_z), np.sin(angle_z)
    m = np.eye(4)
    m[:3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) * scale
    m[:3, 3] = translation
    return m


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize("vertices, faces, match", [
    (np.zeros((0, 3)), np.zeros((0, 3), dtype=int), "empty"),
    (np.zeros((3, 3)), np.zeros((0, 3), dtype=int), "empty"),
    (np.zeros((3, 2)), [[0, 1, 2]], r"\(V, 3\)"),
    (np.eye(3), [[0, 1, 2, 0]], "Triangulate"),
    (np.eye(3), [[0.0, 1.0, 2.0]], "integers"),
    (np.eye(3), [[0, 1, 3]], "1 of 1 faces index vertices outside 0..2"),
    (np.eye(3), [[0, 1, -1]], "outside"),
    (np.eye(3), [[0, 1, 1]], "zero area"),
    ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], "zero area"),
])
def test_bad_meshes_raise_mesh_errors(vertices, faces, match):
    with pytest.raises(MeshError, match=match):
        validate_mesh(vertices, faces)


def test_nan_vertices_are_counted_in_the_message():
    v, f = _box()
    v = v.copy()
    v[[1, 4, 6]] = [np.nan, 0.0, np.inf]
    with pytest.raises(MeshError, match="3 of 8 vertices have NaN or infinite"):
        validate_mesh(v, f)


def test_degenerate_duplicate_and_unreferenced_are_dropped_and_counted():
    v, f = _box()
    v = np.concatenate([v, [[9.0, 9.0, 9.0]]])  # unreferenced: would move the bounding box
    f = np.concatenate([f, [[0, 0, 1], [2, 2, 2]], f[:2], f[3:4, ::-1]])  # 2 degenerate, 3 repeated
    clean = validate_mesh(v, f)
    r = clean.report
    assert (r.n_degenerate_faces, r.n_duplicate_faces, r.n_unreferenced_vertices) == (2, 3, 1)
    assert r.n_dropped_faces == 5 and len(clean.faces) == 12 and len(clean.vertices) == 8
    assert r.is_watertight and r.n_input_faces == 17 and r.n_input_vertices == 9


def test_open_and_non_manifold_meshes_are_reported_not_refused():
    v, f = _box()
    r = validate_mesh(v, f[1:]).report
    assert not r.is_watertight and r.n_boundary_edges == 3 and r.n_nonmanifold_edges == 0
    fin = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], dtype=float)
    r = validate_mesh(fin, [[0, 1, 2], [0, 1, 3], [0, 1, 4]]).report  # three faces on one edge
    assert r.n_nonmanifold_edges == 1 and not r.is_watertight


def test_object_size_limits_name_the_size_and_the_likely_unit():
    chair = make_object("chair", 0)
    with pytest.raises(MeshError, match=r"9\d\.\d+ m .*centimetres: scale it by 0\.01"):
        canonicalize_mesh(chair.vertices * 100, chair.faces)
    with pytest.raises(MeshError, match=r"0\.009\d+ m .*100x too small: scale it by 100"):
        canonicalize_mesh(chair.vertices / 100, chair.faces)
    with pytest.raises(MeshError, match="millimetres: scale it by 0.001"):
        canonicalize_mesh(chair.vertices * 1000, chair.faces)
    check_object_size([OBJECT_MIN_EXTENT_M, 0.0, 0.0])
    check_object_size(OBJECT_MAX_EXTENT_M)
    with pytest.raises(MeshError, match="too large"):
        check_object_size(OBJECT_MAX_EXTENT_M * 1.01)
    canonicalize_mesh(chair.vertices * 100, chair.faces, check_size=False)  # opt-out works


# ---------------------------------------------------------------- canonical frame


def test_canonical_frame_is_bottom_centre_z_up_front_plus_y():
    v, f = _box((0.4, 0.3, 0.5))
    v = v + [1.0, 2.0, 3.0]
    c = canonicalize_mesh(v, f)
    lo, hi = c.vertices.min(axis=0), c.vertices.max(axis=0)
    np.testing.assert_allclose([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]], 0.0, atol=1e-12)
    np.testing.assert_allclose(c.size, [0.4, 0.3, 0.5])
    np.testing.assert_allclose(c.pose[:3, 3], [1.0, 2.0, 2.75])
    np.testing.assert_allclose(c.to_world(c.vertices), v, atol=1e-12)  # no welding here: same order
    np.testing.assert_allclose(c.to_canonical(c.to_world(c.vertices)), c.vertices, atol=1e-12)
    assert c.scale == 1.0


def test_front_axis_in_local_coordinates():
    v, f = _box((0.4, 0.3, 0.5))  # 0.4 along local X
    c = canonicalize_mesh(v, f, front="-x")  # the front faces local -X ...
    np.testing.assert_allclose(c.size, [0.3, 0.4, 0.5])  # ... so local X becomes canonical Y
    # local -X maps onto canonical +Y
    np.testing.assert_allclose(c.local_to_canonical[:3, :3] @ [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)
    y_up = canonicalize_mesh(v, f, front="+z", up="+y")
    np.testing.assert_allclose(y_up.size, [0.4, 0.5, 0.3])


@pytest.mark.parametrize("kind", ["chair", "suitcase", "stool_high_round"])
def test_canonical_cloud_is_invariant_to_translation_rotation_and_uniform_scale(kind):
    obj = make_object(kind, 7)
    rng = np.random.default_rng(0)
    base = canonicalize_mesh(obj.vertices, obj.faces, world_matrix=_world([0.3, -0.2, 0.0], 0.0, 1.0))
    base_cloud = base.point_cloud(5000, seed=11)
    for _ in range(4):
        t = rng.uniform(-5, 5, size=3)
        angle = rng.uniform(-np.pi, np.pi)
        s = rng.uniform(0.5, 2.0)
        m = _world(t, angle, s)
        c = canonicalize_mesh(obj.vertices, obj.faces, world_matrix=m)
        assert c.scale == pytest.approx(s, rel=1e-12)
        np.testing.assert_allclose(c.vertices / c.scale, base.vertices, atol=1e-12)
        cloud = c.point_cloud(5000, seed=11)
        np.testing.assert_allclose(cloud / c.scale, base_cloud, atol=1e-5)
        # R_o carries exactly the applied rigid motion: pose = (T Rz) (T0 Rz0)^-1 pose0.
        rigid = _world(t, angle, 1.0) @ np.linalg.inv(_world([0.3, -0.2, 0.0], 0.0, 1.0))
        np.testing.assert_allclose(c.pose, rigid @ base.pose, atol=1e-9)
        np.testing.assert_allclose(c.pose @ c.local_to_canonical, m, atol=1e-9)
        np.testing.assert_allclose(c.pose[:3, :3] @ c.pose[:3, :3].T, np.eye(3), atol=1e-12)


def test_world_space_mesh_with_rotated_front_direction():
    obj = make_object("armchair", 2)
    m = _world([1.0, 2.0, 0.5], 0.7, 1.0)
    world_v = obj.vertices @ m[:3, :3].T + m[:3, 3]
    front_world = m[:3, :3] @ [0.0, 1.0, 0.0]
    c = canonicalize_mesh(world_v, obj.faces, front=front_world)
    ref = canonicalize_mesh(obj.vertices, obj.faces)
    # Compare face corners: welding of parts' coincident corners may differ by rounding.
    np.testing.assert_allclose(c.vertices[c.faces], ref.vertices[ref.faces], atol=1e-9)
    np.testing.assert_allclose(c.pose, m, atol=1e-9)
    np.testing.assert_allclose(c.point_cloud(2000, seed=5), obj.point_cloud(2000, seed=5), atol=1e-5)


def test_non_uniform_scale_goes_into_the_vertices_not_the_pose():
    v, f = _box((0.4, 0.3, 0.5))
    m = _world([0, 0, 0], 0.3, 1.0) @ np.diag([2.0, 1.0, 0.5, 1.0])
    c = canonicalize_mesh(v, f, world_matrix=m)
    np.testing.assert_allclose(c.size, [0.8, 0.3, 0.25], atol=1e-12)
    np.testing.assert_allclose(c.pose[:3, :3] @ c.pose[:3, :3].T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(c.pose @ c.local_to_canonical, m, atol=1e-12)
    assert c.scale == pytest.approx(1.0)


@pytest.mark.parametrize("kwargs, match", [
    (dict(world_matrix=np.diag([-1.0, 1.0, 1.0, 1.0])), "mirrors"),
    (dict(world_matrix=np.eye(3)), "4x4"),
    (dict(front="+z"), "parallel"),
    (dict(front="forward"), "front must be one of"),
    (dict(up=[0.0, 0.0, 0.0]), "up must be"),
])
def test_bad_frames_raise_input_errors(kwargs, match):
    v, f = _box()
    with pytest.raises(InputError, match=match):
        canonicalize_mesh(v, f, **kwargs)


# ---------------------------------------------------------------- point clouds


def test_point_cloud_is_seeded_bit_for_bit_and_on_the_surface():
    chair = make_object("chair", 1)
    a = sample_surface_points(chair.vertices, chair.faces, 5000, seed=3)
    b = sample_surface_points(chair.vertices, chair.faces, 5000, seed=3)
    assert a.dtype == np.float32 and a.shape == (5000, 3)
    assert a.tobytes() == b.tobytes()
    assert not np.array_equal(a, sample_surface_points(chair.vertices, chair.faces, 5000, seed=4))
    g1, g2 = torch.Generator().manual_seed(9), torch.Generator().manual_seed(9)
    t1 = sample_surface_points(chair.vertices, chair.faces, 100, seed=g1)
    t2 = sample_surface_points(chair.vertices, chair.faces, 100, seed=g2)
    assert t1.tobytes() == t2.tobytes()
    assert not np.array_equal(t1, sample_surface_points(chair.vertices, chair.faces, 100, seed=g1))  # advanced
    d = MeshQuery(chair.vertices, chair.faces).unsigned_distance(a)
    assert d.max() < 1e-6  # float32 rounding of metre-sized coordinates


def test_point_cloud_is_area_weighted():
    # Two unit-height rectangles side by side, areas 1 and 3.
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [4, 0, 0], [4, 1, 0]], dtype=float)
    f = np.array([[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]])
    p = sample_surface_points(v, f, 20000, seed=0)
    share = np.mean(p[:, 0] > 1.0)
    assert share == pytest.approx(0.75, abs=0.015)
    assert p[:, 0].min() >= 0 and p[:, 0].max() <= 4 and np.all(p[:, 2] == 0)


def test_single_triangle_is_a_valid_surface():
    v = np.array([[0, 0, 0], [0.5, 0, 0], [0, 0.5, 0.0]])
    c = canonicalize_mesh(v, [[0, 1, 2]])
    p = c.point_cloud(50, seed=0)
    assert p.shape == (50, 3) and np.allclose(p[:, 2], 0)
    assert MeshQuery(c.vertices, c.faces).method == "unsigned"


def test_sampler_input_errors():
    v, f = _box()
    with pytest.raises(InputError):
        sample_surface_points(v, f, 10, seed=-1)
    with pytest.raises(InputError):
        sample_surface_points(v, f, 10, seed=1.5)
    with pytest.raises(InputError):
        sample_surface_points(v, f, -1, seed=0)
    assert sample_surface_points(v, f, 0, seed=0).shape == (0, 3)


# ---------------------------------------------------------------- library


@pytest.mark.parametrize("kind", list(OBJECT_KINDS))
def test_every_kind_is_canonical_closed_plausible_and_annotated(kind):
    obj = make_object(kind, 5)
    lo, hi = obj.vertices.min(axis=0), obj.vertices.max(axis=0)
    np.testing.assert_allclose([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]], 0.0, atol=1e-12)
    check_object_size(obj.size)
    assert obj.vertices.dtype == np.float64 and obj.faces.dtype == np.int64
    assert not obj.vertices.flags.writeable
    q = MeshQuery(obj.vertices, obj.faces)
    assert q.report.is_watertight and q.method == "winding_number"
    assert set(obj.actions) <= {"sit", "lift"}
    assert (obj.seat is not None) == ("sit" in obj.actions)
    assert (len(obj.grasp_regions) > 0) == ("lift" in obj.actions)
    if obj.seat is not None:
        seat = obj.seat
        assert seat.centre[2] == pytest.approx(seat.height)
        assert 0.25 < seat.height < 0.85
        assert q.unsigned_distance(seat.centre)[0] < 1e-6  # on the surface
        above = np.array(seat.centre) + [0, 0, 0.01]
        below = np.array(seat.centre) - [0, 0, 0.01]
        assert q.contains(np.array([above, below])).tolist() == [False, True]
        if seat.back is not None:
            assert seat.back.y < seat.centre[1] and seat.back.top_height > seat.height
    for g in obj.grasp_regions:
        assert np.linalg.norm(g.normal) == pytest.approx(1.0)
        assert np.linalg.norm(g.axis) == pytest.approx(1.0)
        assert abs(np.dot(g.normal, g.axis)) < 1e-12
        d = q.unsigned_distance(g.centre)[0]
        expected = obj.params.handle_radius if g.name == "handle" else 0.0
        # A handle's centre is on its axis: the faceted bar is r cos(pi / sections) away.
        assert expected * np.cos(np.pi / 24) - 1e-6 <= d <= expected + 1e-6
        # Just outside along the normal is outside the object.
        assert not q.contains(np.array(g.centre) + (0.02 + expected) * np.array(g.normal))[0]
    if obj.top is not None:
        assert q.unsigned_distance(obj.top.centre)[0] < 1e-6
        assert obj.top.height == pytest.approx(hi[2]) or kind in ("suitcase",)


def test_sizes_are_real_world():
    assert make_object("table", 0).size[2] == pytest.approx(make_object("table", 0).params.height)
    for seed in range(5):
        assert 0.42 <= make_object("chair", seed).seat.height <= 0.48
        assert 0.62 <= make_object("stool_high_square", seed).seat.height <= 0.80
        assert make_object("yoga_ball", seed).size[2] == pytest.approx(make_object("yoga_ball", seed).params.diameter, rel=0.01)
        suitcase = make_object("suitcase", seed)
        assert suitcase.grasp("handle").centre[2] > suitcase.top.height


def test_same_seed_same_mesh_bit_for_bit():
    for kind in OBJECT_KINDS:
        a, b = make_object(kind, 3), make_object(kind, 3)
        assert a.vertices.tobytes() == b.vertices.tobytes() and a.faces.tobytes() == b.faces.tobytes()
        assert a.seat == b.seat and a.top == b.top and a.grasp_regions == b.grasp_regions and a.params == b.params
        c = make_object(kind, 4)
        assert a.params != c.params


def test_library_registry_and_errors():
    assert set(kinds_for("sit")) >= {"chair", "chair_backless", "armchair", "stool_low_round", "stool_low_square",
                                     "stool_high_round", "stool_high_square", "table", "yoga_ball", "bench"}
    assert set(kinds_for("lift")) >= {"box", "suitcase", "chair", "table", "stool_low_round"}
    with pytest.raises(TypeError):
        OBJECT_KINDS["rock"] = ("sit",)  # read-only
    with pytest.raises(InputError, match="Unknown object kind"):
        make_object("rock", 0)
    with pytest.raises(InputError):
        kinds_for("throw")
    with pytest.raises(InputError, match="no grasp region"):
        make_object("box", 0).grasp("handle")
    with pytest.raises(dataclasses.FrozenInstanceError):
        make_object("box", 0).kind = "suitcase"


def test_export_obj_round_trips(tmp_path):
    obj = make_object("stool_low_round", 2)
    path = obj.export_obj(tmp_path / "stool.obj")
    loaded = trimesh.load(path, process=False)
    assert len(loaded.faces) == len(obj.faces)
    np.testing.assert_allclose(loaded.vertices, obj.vertices, atol=1e-6)


def test_preview_renders_and_writes_a_png(tmp_path):
    image = render_object(make_object("chair", 0), size=(60, 64))
    assert image.shape == (60, 64, 3) and image.dtype == np.uint8
    assert (image != image[0, 0]).any()  # something was drawn
    write_png(tmp_path / "x.png", image)
    assert (tmp_path / "x.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
