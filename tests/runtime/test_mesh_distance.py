"""MeshQuery: distances, inside tests and the choice of inside test (core.geometry)."""

import numpy as np
import pytest
import trimesh

from core.errors import InputError, MeshError
from core.geometry import MeshQuery
from core.geometry.triangle_distance import point_triangle_distance_sq, triangle_solid_angle
from core.objects import make_object
from tools.bench_objects import refine


def unit_box():
    m = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    return np.asarray(m.vertices), np.asarray(m.faces)


def brute_force(vertices, faces, points):
    """Exact distance and winding number by summing over every face."""
    a, b, c = (vertices[faces[:, i]].T[:, None, :] for i in range(3))
    p = points.T[:, :, None]
    d = np.sqrt(point_triangle_distance_sq(p, a, b, c).min(axis=1))
    w = triangle_solid_angle(p, a, b, c).sum(axis=1) / (4 * np.pi)
    return d, w


def test_distances_to_a_unit_box_have_known_answers():
    q = MeshQuery(*unit_box())
    points = np.array([
        [0.0, 0.0, 0.5 + 0.25],   # above the top face
        [0.5 + 0.3, 0.5 + 0.4, 0.0],  # off a vertical edge: sqrt(0.3^2 + 0.4^2)
        [0.5 + 0.1, 0.5 + 0.2, 0.5 + 0.2],  # off a corner: 0.3
        [0.0, 0.0, 0.3],  # inside, 0.2 below the top
        [0.0, 0.0, 0.0],  # the centre
        [0.5, 0.1, -0.2],  # on a face
    ])
    expected = np.array([0.25, 0.5, 0.3, 0.2, 0.5, 0.0])
    np.testing.assert_allclose(q.unsigned_distance(points), expected, atol=1e-7)
    np.testing.assert_allclose(q.signed_distance(points)[:5], [0.25, 0.5, 0.3, -0.2, -0.5], atol=1e-7)
    assert q.method == "winding_number"
    assert q.contains(points[:5]).tolist() == [False, False, False, True, True]


def test_inside_of_a_box_and_a_sphere_match_the_analytic_answer():
    rng = np.random.default_rng(0)
    points = rng.uniform(-1.3, 1.3, size=(3000, 3))
    q = MeshQuery(*unit_box())
    in_box = np.abs(points).max(axis=1) < 0.5
    assert np.array_equal(q.contains(points), in_box)
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=1.0)
    qs = MeshQuery(sphere.vertices, sphere.faces)
    r = np.linalg.norm(points, axis=1)
    clear = np.abs(r - 1.0) > 0.01  # the icosphere is a polyhedron: skip points near it
    assert np.array_equal(qs.contains(points)[clear], (r < 1.0)[clear])
    d = qs.signed_distance(points)
    np.testing.assert_allclose(d[clear], (r - 1.0)[clear], atol=0.005)


def test_matches_brute_force_and_trimesh_on_a_library_chair():
    chair = make_object("chair", 3)
    q = MeshQuery(chair.vertices, chair.faces)
    rng = np.random.default_rng(1)
    lo, hi = chair.vertices.min(axis=0) - 0.2, chair.vertices.max(axis=0) + 0.2
    points = rng.uniform(lo, hi, size=(400, 3))
    d_ref, w_ref = brute_force(q.vertices, q.faces, points)
    np.testing.assert_allclose(q.unsigned_distance(points), d_ref, atol=1e-7)
    np.testing.assert_allclose(q.winding_number(points), w_ref, atol=0.05)
    assert np.array_equal(q.contains(points), w_ref >= 0.5)
    _, d_trimesh, _ = trimesh.proximity.closest_point(trimesh.Trimesh(chair.vertices, chair.faces), points[:50])
    np.testing.assert_allclose(q.unsigned_distance(points[:50]), d_trimesh, atol=1e-7)


def test_inside_depth_is_the_signed_distance_inside_and_zero_outside():
    """``inside_depth`` measures only the points inside: exactly max(0, -signed)."""
    rng = np.random.default_rng(2)
    for vertices, faces in (unit_box(), (make_object("armchair", 1).vertices, make_object("armchair", 1).faces)):
        q = MeshQuery(vertices, faces)
        lo, hi = np.asarray(vertices).min(axis=0) - 0.1, np.asarray(vertices).max(axis=0) + 0.1
        points = rng.uniform(lo, hi, size=(500, 3))
        depth = q.inside_depth(points)
        np.testing.assert_array_equal(depth, np.maximum(0.0, -q.signed_distance(points)))
        assert (depth > 0).any() and (depth == 0).any()
    assert q.inside_depth(np.zeros((0, 3))).shape == (0,)


def test_the_piece_boxes_skip_only_points_outside_every_closed_piece():
    """A table is several closed pieces (top, legs): points outside every piece's box
    (under the top, between the legs) are outside, the rest are tested; the same answer
    as the winding number summed over every face."""
    table = make_object("table", 2)
    q = MeshQuery(table.vertices, table.faces)
    assert q.method == "winding_number" and q._piece_boxes is not None and len(q._piece_boxes) > 1
    rng = np.random.default_rng(3)
    lo, hi = table.vertices.min(axis=0), table.vertices.max(axis=0)
    points = rng.uniform(lo, hi, size=(600, 3))
    _, w_ref = brute_force(q.vertices, q.faces, points)
    assert np.array_equal(q.contains(points), w_ref >= 0.5)
    assert (~q._in_some_box(points)).sum() > 300          # most of a table's box is air


def test_random_triangle_soup_matches_brute_force():
    # Open, self-intersecting, every triangle its own piece: the hard case for bounds.
    rng = np.random.default_rng(4)
    centres = rng.uniform(-1, 1, size=(300, 1, 3))
    v = (centres + rng.normal(scale=0.2, size=(300, 3, 3))).reshape(-1, 3)
    f = np.arange(900).reshape(-1, 3)
    q = MeshQuery(v, f)
    points = rng.uniform(-1.5, 1.5, size=(300, 3))
    d_ref, _ = brute_force(q.vertices, q.faces, points)
    np.testing.assert_allclose(q.unsigned_distance(points), d_ref, atol=1e-7)
    assert q.method == "unsigned" and q.n_sheet_pieces == 300


def test_overlapping_closed_parts_count_as_inside():
    # Two overlapping boxes concatenated (how chairs are modelled): a ray-parity test
    # calls the overlap "outside"; winding numbers add up to 2 there.
    a = trimesh.creation.box(extents=(1, 1, 1))
    b = trimesh.creation.box(extents=(1, 1, 1))
    b.apply_translation((0.5, 0.0, 0.0))
    m = trimesh.util.concatenate([a, b])
    q = MeshQuery(m.vertices, m.faces)
    assert q.method == "winding_number"
    overlap = np.array([[0.25, 0.0, 0.0]])
    assert q.contains(overlap).all()
    assert q.winding_number(overlap)[0] == pytest.approx(2.0, abs=1e-6)
    assert q.signed_distance(overlap)[0] < 0


def test_open_box_falls_back_to_generalized_winding_numbers():
    v, f = unit_box()
    top = np.where((v[f][:, :, 2] > 0.49).all(axis=1))[0]
    assert top.size == 2
    f_open = np.delete(f, top, axis=0)
    q = MeshQuery(v, f_open)
    assert not q.report.is_watertight and q.report.n_boundary_edges == 4
    assert q.method == "generalized_winding_number"
    assert q.winding_number([0.0, 0.0, 0.0])[0] == pytest.approx(5 / 6, abs=1e-6)  # one face missing
    assert q.contains(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.3], [0.0, 0.0, 2.0], [2.0, 0.0, 0.0]])).tolist() == [
        True, True, False, False]
    assert q.signed_distance([0.0, 0.0, -0.3])[0] == pytest.approx(-0.2)


def test_flat_meshes_have_no_inside():
    q = MeshQuery([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
    assert q.method == "unsigned"
    p = np.array([[0.2, 0.2, 0.5], [0.2, 0.2, -0.5], [2.0, 0.0, 0.0]])
    np.testing.assert_allclose(q.unsigned_distance(p), [0.5, 0.5, 1.0], atol=1e-9)
    assert not q.contains(p).any()
    np.testing.assert_array_equal(q.signed_distance(p), q.unsigned_distance(p))


def test_sheets_are_left_out_of_the_inside_test():
    box = trimesh.creation.box(extents=(1, 1, 1))
    plane_v = np.array([[2, -1, 0], [4, -1, 0], [4, 1, 0], [2, 1, 0]], dtype=float)
    plane_f = np.array([[0, 1, 2], [0, 2, 3]]) + len(box.vertices)
    q = MeshQuery(np.concatenate([box.vertices, plane_v]), np.concatenate([box.faces, plane_f]))
    assert q.method == "winding_number" and q.n_pieces == 2 and q.n_sheet_pieces == 1
    assert q.contains([[0, 0, 0], [3, 0, 0.01], [3, 0, -0.01]]).tolist() == [True, False, False]


def test_flipped_and_inconsistent_normals_are_repaired():
    v, f = unit_box()
    inverted = MeshQuery(v, f[:, ::-1])
    assert inverted.contains([0, 0, 0])[0] and inverted.winding_number([0, 0, 0])[0] == pytest.approx(1.0)
    mixed = f.copy()
    mixed[:3] = mixed[:3, ::-1]
    q = MeshQuery(v, mixed)
    assert not q.report.is_winding_consistent
    assert q.method == "winding_number"
    assert q.winding_number([0, 0, 0])[0] == pytest.approx(1.0, abs=1e-6)


def test_triangle_soups_are_welded_into_closed_meshes():
    v, f = unit_box()
    soup_v = v[f].reshape(-1, 3)  # every face its own three vertices, as STL stores them
    soup_f = np.arange(len(soup_v)).reshape(-1, 3)
    q = MeshQuery(soup_v, soup_f)
    assert q.report.n_welded_vertices == len(soup_v) - 8
    assert q.report.is_watertight and q.method == "winding_number"
    assert q.contains([0.1, 0.2, 0.3])[0]


def test_refined_mesh_gives_the_same_answers_as_the_coarse_one():
    # ~200k faces with the same surface as the 96-face chair: distances and inside
    # tests must agree (a known answer at scale, and the tree's deeper levels).
    chair = make_object("chair", 0)
    v, f = refine(chair.vertices, chair.faces, 46)
    fine = MeshQuery(v, f)
    assert len(fine.faces) == 96 * 46 * 46 and fine.method == "winding_number"
    coarse = MeshQuery(chair.vertices, chair.faces)
    rng = np.random.default_rng(2)
    surface = chair.point_cloud(300, seed=3).astype(np.float64)
    points = np.concatenate([surface + rng.normal(scale=0.02, size=surface.shape),
                             rng.uniform(chair.vertices.min(0) - 0.2, chair.vertices.max(0) + 0.2, (300, 3))])
    np.testing.assert_allclose(fine.unsigned_distance(points), coarse.unsigned_distance(points), atol=1e-6)
    assert np.array_equal(fine.contains(points), coarse.contains(points))


def test_bad_queries_and_meshes_raise():
    q = MeshQuery(*unit_box())
    with pytest.raises(InputError):
        q.unsigned_distance(np.zeros((4, 2)))
    with pytest.raises(InputError, match="NaN"):
        q.contains([[np.nan, 0, 0]])
    assert q.signed_distance(np.zeros((0, 3))).shape == (0,)
    with pytest.raises(MeshError):
        MeshQuery(np.zeros((0, 3)), np.zeros((0, 3), dtype=int))


def test_single_point_query_shape():
    q = MeshQuery(*unit_box())
    assert q.unsigned_distance([0.0, 0.0, 1.0]).shape == (1,)
