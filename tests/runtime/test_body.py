"""The body template, skinning, fitting to skeletons, signed distance and capsules."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from core.body import (
    BodySurface,
    capsule_signed_distance,
    fit_capsules,
    load_body_shape,
    load_body_template,
    pose_body,
    posed_body,
)
from core.body.capsules import POSE_ALLOWANCE_M
from core.body.pseudonormal_sdf import PseudonormalSDF
from core.body.skinning import skin
from core.body.template import ASSET_PATH
from core.geometry.topology import edge_topology
from core.rotations import matrix_from_axis_angle
from core.skeleton import JOINT_INDEX, NUM_JOINTS, Skeleton, forward_kinematics, mirror_motion

REFLECT = np.array([-1.0, 1.0, 1.0])


@pytest.fixture(scope="module")
def template():
    return load_body_template()


@pytest.fixture(scope="module")
def body(template):
    return template.shape("average_male")


def random_rotations(rng, shape, scale):
    return matrix_from_axis_angle(rng.normal(0.0, scale, shape + (NUM_JOINTS, 3)))


def sitting_rotations() -> np.ndarray:
    """Hips flexed 90 degrees (thighs forward, +Y) and knees bent 90 degrees (shins down)."""
    rot = np.tile(np.eye(3), (NUM_JOINTS, 1, 1))
    for side in ("left", "right"):
        rot[JOINT_INDEX[f"{side}_hip"]] = matrix_from_axis_angle(np.array([np.pi / 2, 0.0, 0.0]))
        rot[JOINT_INDEX[f"{side}_knee"]] = matrix_from_axis_angle(np.array([-np.pi / 2, 0.0, 0.0]))
    return rot


def test_asset_is_small_and_complete(template):
    assert ASSET_PATH.stat().st_size < 3_000_000
    assert template.num_shapes >= 6
    for name in ("average_male", "average_female", "tall_male", "short_female", "slim_female", "heavy_male"):
        assert name in template.shape_names
    assert 3000 <= template.num_vertices <= 6000
    np.testing.assert_allclose(template.weights.sum(axis=1), 1.0, atol=1e-12)
    assert (template.weights >= 0).all()


def test_every_shape_is_one_closed_outward_surface_on_the_floor(template):
    topo = edge_topology(template.faces, template.num_vertices)
    assert topo.is_watertight and topo.is_winding_consistent
    heights = []
    for i in range(template.num_shapes):
        v = template.vertices[i]
        tri = v[template.faces]
        volume = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0
        assert volume > 0.03  # m^3, i.e. > 30 litres, wound outwards
        assert v[:, 2].min() == pytest.approx(0.0, abs=1e-9)
        heights.append(np.ptp(v[:, 2]))
        # T-pose facing +Y: arms along X, left hand at -X, toes in front of the heels.
        j = template.rest_joints[i]
        assert j[JOINT_INDEX["left_wrist"], 0] < -0.5 < 0.5 < j[JOINT_INDEX["right_wrist"], 0]
        assert j[JOINT_INDEX["left_wrist"], 2] == pytest.approx(j[JOINT_INDEX["left_shoulder"], 2], abs=1e-6)
        assert j[JOINT_INDEX["left_foot"], 1] > j[JOINT_INDEX["left_ankle"], 1] + 0.08
    assert 1.40 < min(heights) and max(heights) < 2.0
    assert max(heights) - min(heights) > 0.3  # short to tall


def test_skinned_template_at_rest_equals_template(template):
    identity = np.tile(np.eye(3), (NUM_JOINTS, 1, 1))
    for i in range(template.num_shapes):
        shape = template.shape(i)
        posed = pose_body(shape, identity, shape.rest_joints[0])
        np.testing.assert_allclose(posed, shape.vertices, atol=1e-12)


def test_joints_under_any_pose_equal_forward_kinematics(body):
    rng = np.random.default_rng(0)
    rot = random_rotations(rng, (6,), 0.6)
    trans = rng.normal(0.0, 1.0, (6, 3))
    _, joints = posed_body(body, rot, trans)
    fk, _ = forward_kinematics(torch.from_numpy(rot), torch.from_numpy(trans), body.skeleton.offsets)
    torch.testing.assert_close(joints, fk, atol=1e-12, rtol=0)
    # The same through the vertex path: a point skinned wholly to joint j (or its
    # parent's) that sits at the rest joint lands on the FK joint position.
    onehot = np.eye(NUM_JOINTS)
    points, _ = skin(body.rest_joints, onehot, body.rest_joints, rot, trans)
    torch.testing.assert_close(points, fk, atol=1e-12, rtol=0)


def test_pose_body_is_batched_differentiable_and_keeps_the_input_kind(body):
    rng = np.random.default_rng(1)
    rot = random_rotations(rng, (2, 3), 0.3)
    trans = rng.normal(size=(2, 3, 3))
    out = pose_body(body, rot, trans)
    assert isinstance(out, np.ndarray) and out.shape == (2, 3, body.num_vertices, 3)
    np.testing.assert_allclose(out[1, 2], pose_body(body, rot[1, 2], trans[1, 2]), atol=1e-12)
    t = torch.from_numpy(trans).requires_grad_()
    v = pose_body(body, torch.from_numpy(rot), t)
    v.sum().backward()
    # Translating the root moves every vertex by the same amount.
    np.testing.assert_allclose(t.grad.numpy(), body.num_vertices, rtol=1e-12)


def test_mirrored_poses_give_mirrored_meshes(template):
    """For a symmetric shape, posing the mirrored motion gives the reflected mesh.

    Tolerance: the shapes are mirror-symmetric (Anny's mesh and our joints are), but the
    decimation is not: a decimated vertex lies on the symmetric full mesh, its mirror
    image only within the decimation error of the decimated surface (the rest
    asymmetry, measured here: ~1 mm at the 99th percentile, < 6 mm at worst). Posing
    keeps that for the bulk of the surface (99th percentile within 0.5 mm of the rest
    figure); where weights change fast (the shoulder's collar/arm blend) a vertex's
    weights and its mirror point's differ by up to ~0.1, which a 0.3-0.5 rad rotation
    turns into a few mm at 10 cm from the joint: 1 cm at worst is allowed.
    """
    rng = np.random.default_rng(2)
    for name in ("average_male", "slim_female"):
        shape = template.shape(name)
        assert np.abs(shape.skeleton.mirrored().offsets - shape.skeleton.offsets).max() < 1e-9
        surface = PseudonormalSDF(shape.faces, shape.num_vertices)
        rest_asymmetry = np.abs(surface.signed_distance(shape.vertices, shape.vertices * REFLECT))
        assert rest_asymmetry.max() < 0.006
        rot = random_rotations(rng, (), 0.35)
        trans = np.array([0.3, -0.2, 0.9])
        posed = pose_body(shape, rot, trans)
        m_rot, m_trans, m_skeleton = mirror_motion(rot, trans, shape.skeleton)
        mirrored = pose_body(shape, m_rot, m_trans, m_skeleton)
        gap = np.abs(surface.signed_distance(mirrored, posed * REFLECT))
        assert np.percentile(gap, 99) <= np.percentile(rest_asymmetry, 99) + 0.0005
        assert gap.max() <= 0.01


def test_fitting_to_a_skeleton_puts_the_joints_on_its_rest_joints(body):
    cmu = Skeleton.template()
    fitted = body.adapted_to(cmu)
    np.testing.assert_allclose(fitted.rest_joints - fitted.rest_joints[0], cmu.rest_positions(), atol=1e-12)
    assert fitted.vertices[:, 2].min() == pytest.approx(0.0, abs=1e-12)
    # Its own skeleton changes nothing.
    same = body.adapted_to(body.skeleton)
    np.testing.assert_allclose(same.vertices, body.vertices, atol=1e-12)
    # Posed with the skeleton, the joints are that skeleton's forward kinematics.
    rng = np.random.default_rng(3)
    rot = random_rotations(rng, (4,), 0.4)
    trans = rng.normal(size=(4, 3))
    _, joints = posed_body(body, rot, trans, cmu)
    fk, _ = forward_kinematics(torch.from_numpy(rot), torch.from_numpy(trans), cmu.offsets)
    torch.testing.assert_close(joints, fk, atol=1e-12, rtol=0)


def test_a_longer_skeleton_gives_a_taller_body_that_stays_closed(body):
    tall = Skeleton(body.skeleton.offsets * 1.1)
    fitted = body.adapted_to(tall)
    assert np.ptp(fitted.vertices[:, 2]) == pytest.approx(1.1 * np.ptp(body.vertices[:, 2]), rel=0.01)
    tri = fitted.vertices[fitted.faces]
    volume = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0
    rest = body.vertices[body.faces]
    rest_volume = np.einsum("ij,ij->i", rest[:, 0], np.cross(rest[:, 1], rest[:, 2])).sum() / 6.0
    assert volume == pytest.approx(1.1 ** 3 * rest_volume, rel=0.02)
    # Cached per (shape, skeleton).
    assert load_body_shape("average_male", tall) is load_body_shape("average_male", tall)


def test_body_signed_distance_is_negative_inside(body):
    surface = BodySurface(body.vertices, body.faces)
    assert surface.method in ("winding_number", "trimesh_ray_parity")
    pelvis = body.rest_joints[0]
    points = np.array([pelvis, pelvis + [0, 0, 0.3], pelvis + [0, 2.0, 0], pelvis + [0, 0.5, 0]])
    d = surface.signed_distance(points)
    assert d[0] < -0.05 and d[1] < -0.05  # inside the trunk
    assert d[2] > 1.5 and d[3] > 0.2
    assert surface.penetration_depth(points) == pytest.approx(-d.min())
    # In front of the chest: the signed distance grows by the step (a plane locally).
    chest = body.rest_joints[JOINT_INDEX["spine3"]]
    front = body.vertices[np.abs(body.vertices[:, 0]) < 0.02]
    front = front[np.abs(front[:, 2] - chest[2]) < 0.02]
    y_front = front[:, 1].max()
    near = surface.signed_distance(np.array([[0.0, y_front + 0.05, chest[2]], [0.0, y_front + 0.10, chest[2]]]))
    assert near[1] - near[0] == pytest.approx(0.05, abs=0.01)


def test_pseudonormal_sdf_agrees_with_the_geometry_library(body):
    """Same distances everywhere; the same sign except in the folds of a sitting pose
    (there skinning makes the mesh intersect itself and only the winding number is right)."""
    rng = np.random.default_rng(4)
    fast = PseudonormalSDF(body.faces, body.num_vertices)
    standing = pose_body(body, random_rotations(rng, (), 0.1), body.rest_joints[0])
    sitting = pose_body(body, sitting_rotations(), body.rest_joints[0])
    for vertices, min_agreement in ((body.vertices, 1.0), (standing, 1.0), (sitting, 0.96)):
        points = vertices[rng.integers(0, len(vertices), 400)] + rng.normal(0.0, 0.04, (400, 3))
        reference = BodySurface(vertices, body.faces).signed_distance(points)
        d = fast.signed_distance(vertices, points)
        clear = np.abs(reference) > 1e-6
        agree = np.sign(d[clear]) == np.sign(reference[clear])
        assert agree.mean() >= min_agreement
        np.testing.assert_allclose(np.abs(d), np.abs(reference), atol=1e-5)


def test_sitting_rotations_sit(body):
    _, joints = posed_body(body, sitting_rotations(), body.rest_joints[0])
    j = joints.numpy()
    hip, knee, ankle = (JOINT_INDEX[f"left_{n}"] for n in ("hip", "knee", "ankle"))
    assert j[knee, 1] - j[hip, 1] > 0.35 and abs(j[knee, 2] - j[hip, 2]) < 0.05  # thigh forward
    assert j[knee, 2] - j[ankle, 2] > 0.4 and abs(j[knee, 1] - j[ankle, 1]) < 0.05  # shin down


def test_capsules_fit_the_body_and_contain_it_when_grown(body):
    capsules = fit_capsules(body.vertices, body.weights, body.rest_joints)
    assert capsules.num_capsules >= 21
    d = capsule_signed_distance(body.vertices, body.rest_joints, capsules)
    assert np.abs(d).mean() < 0.03  # a surface fit: vertices lie near the capsule surfaces
    grown = capsules.inflated(0.0)
    assert capsule_signed_distance(body.vertices, body.rest_joints, grown).max() <= 1e-9
    # Posed bodies stay inside the capsules grown by the posing allowance.
    rng = np.random.default_rng(5)
    poses = np.concatenate([sitting_rotations()[None], random_rotations(rng, (4,), 0.3)])
    vertices, joints = posed_body(body, poses, np.tile(body.rest_joints[0], (5, 1)))
    grown = capsules.inflated(POSE_ALLOWANCE_M)
    for v, j in zip(vertices.numpy(), joints.numpy()):
        assert capsule_signed_distance(v, j, grown).max() <= 0.0


def test_capsule_distance_torch_and_numpy_agree_and_differentiate(body):
    capsules = fit_capsules(body.vertices, body.weights, body.rest_joints)
    rng = np.random.default_rng(6)
    points = rng.uniform(-1.0, 1.0, (3, 50, 3)) + [0, 0, 1]
    joints = np.tile(body.rest_joints, (3, 1, 1)) + rng.normal(0, 0.01, (3, NUM_JOINTS, 3))
    expected = np.stack([capsule_signed_distance(p, j, capsules) for p, j in zip(points, joints)])
    p = torch.from_numpy(points).requires_grad_()
    got = capsule_signed_distance(p, torch.from_numpy(joints), capsules, chunk=16)
    np.testing.assert_allclose(got.detach().numpy(), expected, atol=1e-12)
    got.sum().backward()
    # Outside a capsule the gradient is a unit vector.
    far = expected > 0.05
    np.testing.assert_allclose(np.linalg.norm(p.grad.numpy(), axis=-1)[far], 1.0, atol=1e-9)
