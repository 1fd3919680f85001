"""Adapted sit anchors (issue 16): a seated pose moved onto seats the mocap lacks, its
legs re-solved, checked against the body surface. No mocap needed: the source is a
synthetic 90/90 seated pose with a stool fitted under it."""

from __future__ import annotations

import numpy as np
import pytest

from core.factory.anchors.adapt import (
    FLOOR_TOLERANCE_M, LEGS, MAX_PENETRATION_M, PELVIS_OVER_SEAT_M, Adapted, Refused, _soles, adapt_sit_anchor,
    adapt_sit_anchors,
)
from core.factory.anchors.anchor import AnchorPose, anchor_with_fitted_object, posed_surface
from core.factory.anchors.objects import ObjectSpec
from core.skeleton import JOINT_INDEX, Skeleton


def _rx(deg):
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@pytest.fixture(scope="module")
def source() -> AnchorPose:
    """Thighs forward, shins down, soles on the floor, a stool fitted under it."""
    from core.factory.anchors.adapt import _soles

    sk = Skeleton.template()
    rot = np.tile(np.eye(3), (22, 1, 1))
    for side in ("left", "right"):
        rot[JOINT_INDEX[f"{side}_hip"]] = _rx(90)
        rot[JOINT_INDEX[f"{side}_knee"]] = _rx(-90)
    root = np.array([0.0, 0.0, 1.0])
    root[2] -= _soles(rot, root, sk.offsets).min()
    return anchor_with_fitted_object("synthetic_sit", "sit", rot, root, sk.offsets, np.random.default_rng(0),
                                     kind="stool")


def _body_in_object(a: AnchorPose):
    v = posed_surface(a.rotations, a.root, a.offsets)
    return v, a.object.box_signed_distance(v)


def _check_common(res: Adapted, height: float):
    a = res.anchor
    assert a.action == "sit" and not a.refit
    assert a.object.params["seat_height"] == pytest.approx(height)
    v, sd = _body_in_object(a)
    assert -sd.min() <= MAX_PENETRATION_M + 1e-9            # no body-object penetration beyond tolerance
    assert v[:, 2].min() >= -FLOOR_TOLERANCE_M               # nothing under the floor
    pelvis = a.joints()[0]
    assert PELVIS_OVER_SEAT_M[0] <= pelvis[2] - height <= PELVIS_OVER_SEAT_M[1]
    return a, v, sd


def test_a_bar_stool_anchor_has_its_pelvis_on_the_seat_and_its_feet_on_the_rung(source):
    res = adapt_sit_anchor(source, "bar_stool", 0.74, np.random.default_rng(1))
    assert isinstance(res, Adapted) and res.feet == "rung"
    a, v, sd = _check_common(res, 0.74)
    # the buttocks touch the seat top (within 1 cm)
    assert abs(res.checks["seat_gap_m"]) <= 0.01
    # each foot's sole rests on the front rung: its top is the footrest height
    rung_top = a.object.params["footrest_height"]
    soles = _soles(a.rotations, a.root, a.offsets)
    assert np.all(np.abs(soles - rung_top) <= 0.03), (soles, rung_top)
    lo, hi = a.object.boxes()[5]                              # the front rung
    toes = a.joints()[[leg[3] for leg in LEGS]]
    assert np.all(np.abs(toes[:, 1] - hi[1]) <= 0.04)
    # golden values (seeded)
    assert res.checks["pelvis_over_seat_m"] == pytest.approx(0.0379, abs=2e-3)
    assert rung_top == pytest.approx(0.3528, abs=2e-3)


def test_a_sofa_anchor_has_its_feet_on_the_floor(source):
    res = adapt_sit_anchor(source, "sofa", 0.42, np.random.default_rng(1))
    assert isinstance(res, Adapted) and res.feet == "floor"
    a, v, sd = _check_common(res, 0.42)
    soles = _soles(a.rotations, a.root, a.offsets)
    assert np.all(np.abs(soles) <= 0.01)
    assert a.object.params["seat_width"] >= 1.2              # a long seat
    assert res.checks["pelvis_over_seat_m"] == pytest.approx(0.0336, abs=2e-3)


def test_a_table_edge_too_tall_for_the_legs_leaves_them_hanging(source):
    res = adapt_sit_anchor(source, "table", 0.76, np.random.default_rng(1))
    assert isinstance(res, Adapted)
    a, v, sd = _check_common(res, 0.76)
    soles = _soles(a.rotations, a.root, a.offsets)
    assert np.all(soles >= -FLOOR_TOLERANCE_M)


def test_a_ball_anchor_sits_on_the_top_of_the_sphere(source):
    res = adapt_sit_anchor(source, "ball", 0.60, np.random.default_rng(1))
    assert isinstance(res, Adapted) and res.feet == "floor"
    a, v, sd = _check_common(res, 0.60)
    (c, r), = a.object.spheres()
    assert r == pytest.approx(0.30)
    soles = _soles(a.rotations, a.root, a.offsets)
    assert np.all(np.abs(soles) <= 0.01)


def test_bad_adaptations_are_refused_with_a_reason(source):
    # the thighs of an upright 90/90 pose go into a 65 cm ball
    res = adapt_sit_anchor(source, "ball", 0.65, np.random.default_rng(1))
    assert isinstance(res, Refused) and "inside the object" in res.reason
    # lowered to 26 cm the pelvis would sit lower over the seat than real anchors show
    res = adapt_sit_anchor(source, "stool", 0.26, np.random.default_rng(1))
    assert isinstance(res, Refused) and "over the seat top" in res.reason


def test_adapted_anchors_are_seeded_and_cover_the_kinds(source):
    a1, r1 = adapt_sit_anchors([source], 8, seed=3)
    a2, r2 = adapt_sit_anchors([source], 8, seed=3)
    assert [x.anchor.name for x in a1] == [x.anchor.name for x in a2]
    assert all(np.array_equal(x.anchor.rotations, y.anchor.rotations) for x, y in zip(a1, a2))
    assert len(a1) + 0 <= 8
    kinds = {x.anchor.object.kind for x in a1}
    assert "bar_stool" in kinds
    heights = [x.checks["seat_height_m"] for x in a1 if x.anchor.object.kind == "bar_stool"]
    assert all(0.62 <= h <= 0.80 for h in heights)


def test_the_new_kinds_have_meshes_and_signed_distances():
    specs = [
        ObjectSpec("bar_stool", dict(seat_height=0.75, seat_width=0.38, seat_depth=0.34, footrest_height=0.3,
                                     back_height=0.3)),
        ObjectSpec("table", dict(seat_height=0.74, seat_width=1.2, seat_depth=0.8)),
        ObjectSpec("armchair", dict(seat_height=0.44, seat_width=0.55, seat_depth=0.5, arm_width=0.12,
                                    arm_height=0.64, back_height=0.4, back_thickness=0.15)),
        ObjectSpec("sofa", dict(seat_height=0.42, seat_width=1.8, seat_depth=0.55, arm_width=0.15, arm_height=0.6,
                                back_height=0.45, back_thickness=0.18, base_recess=0.1)),
        ObjectSpec("ball", dict(seat_height=0.65)),
        ObjectSpec("suitcase", dict(width=0.45, depth=0.25, height=0.6)),
    ]
    for spec in specs:
        v, f = spec.mesh()
        lo, hi = v.min(0), v.max(0)
        assert abs(lo[2]) < 1e-9 and np.allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-9), spec.kind  # canonical frame
        top = spec.params.get("seat_height", spec.params.get("height"))
        assert hi[2] >= top - 1e-9
        peak = v[np.argmax(v[:, 2])]
        assert spec.box_signed_distance((peak + [0.0, 0.0, 0.1])[None])[0] == pytest.approx(0.1, abs=1e-3)
        assert ObjectSpec.from_json(spec.to_json()).mesh()[0].shape == v.shape
    ball = specs[4]
    assert ball.box_signed_distance(np.array([[0.0, 0.0, 0.325]]))[0] == pytest.approx(-0.325)
    # the rollouts' collision spec drops only the bar stool's rungs
    assert len(specs[0].rollout_spec().boxes()) == len(specs[0].boxes()) - 4
    assert specs[1].rollout_spec() is specs[1]


@pytest.fixture(scope="module")
def lift_source() -> AnchorPose:
    """A synthetic squat over a box: thighs forward and down, shins back, the torso bent
    forward, arms down to the box's sides."""
    sk = Skeleton.template()
    rot = np.tile(np.eye(3), (22, 1, 1))
    for side in ("left", "right"):
        rot[JOINT_INDEX[f"{side}_hip"]] = _rx(70)
        rot[JOINT_INDEX[f"{side}_knee"]] = _rx(-100)
        rot[JOINT_INDEX[f"{side}_ankle"]] = _rx(30)
        rot[JOINT_INDEX[f"{side}_shoulder"]] = _rx(60)
    rot[JOINT_INDEX["spine1"]] = _rx(40)
    root = np.array([0.0, 0.0, 1.0])
    root[2] -= _soles(rot, root, sk.offsets).min()
    return anchor_with_fitted_object("synthetic_lift", "lift", rot, root, sk.offsets, np.random.default_rng(0))


def test_an_adapted_box_is_held_on_its_two_sides(lift_source):
    from core.factory.anchors.adapt_lift import ARMS, CONTACT_M, adapt_lift_anchor

    res = adapt_lift_anchor(lift_source, "box", 0.3, 0.6, np.random.default_rng(2))
    assert isinstance(res, Adapted), res
    a = res.anchor
    assert a.action == "lift" and a.object.kind == "box"
    assert a.object.params["width"] == pytest.approx(0.6) and a.object.params["height"] == pytest.approx(0.3)
    j = a.joints()
    wrists = j[[ARMS[0][2], ARMS[1][2]]]
    assert np.all(np.abs(a.object.box_signed_distance(wrists)) <= CONTACT_M)   # each within 5 cm of the surface
    assert wrists[0, 0] * wrists[1, 0] < 0                                        # on opposite sides
    assert np.all(np.abs(np.abs(wrists[:, 0]) - 0.3) <= 0.05)
    assert res.checks["penetration_m"] <= 0.02 and res.checks["lowest_m"] >= -0.01
    assert np.all(np.abs(_soles(a.rotations, a.root, a.offsets)) <= 0.01)       # feet stay on the floor


def test_a_suitcase_is_held_by_its_handle(lift_source):
    from core.factory.anchors.adapt_lift import ARMS, adapt_lift_anchor

    res = adapt_lift_anchor(lift_source, "suitcase", 0.55, 0.42, np.random.default_rng(2))
    assert isinstance(res, Adapted), res
    a = res.anchor
    (lo, hi) = a.object.boxes()[1]                     # the handle bar
    bar = (lo + hi) / 2
    j = a.joints()
    near = min(np.linalg.norm(j[arm[2]] - bar) for arm in ARMS)
    assert near <= 0.06
    assert res.feet == "handle"


def test_a_stool_to_lift_is_held_by_the_edges_of_its_seat(lift_source):
    from core.factory.anchors.adapt_lift import ARMS, CONTACT_M, adapt_lift_anchor

    res = adapt_lift_anchor(lift_source, "stool", 0.45, 0.36, np.random.default_rng(2))
    assert isinstance(res, Adapted), res
    a = res.anchor
    seat_lo, seat_hi = a.object.boxes()[0]
    wrists = a.joints()[[ARMS[0][2], ARMS[1][2]]]
    assert wrists[0, 0] * wrists[1, 0] < 0
    assert np.all(np.abs(wrists[:, 2] - (seat_lo[2] + seat_hi[2]) / 2) <= 0.03)     # at the seat's height
    assert np.all(np.abs(a.object.box_signed_distance(wrists)) <= CONTACT_M)


def test_a_box_on_a_table_is_held_standing_clear_of_the_table(lift_source):
    from core.factory.anchors.adapt_lift import ARMS, CONTACT_M, adapt_lift_anchor

    res = None
    for seed in range(8):       # the first draw of a table 0.8 m or taller that holds
        res = adapt_lift_anchor(lift_source, "raised_box", 0.3, 0.4, np.random.default_rng(seed))
        if isinstance(res, Adapted) and res.anchor.object.params["elevation"] >= 0.8:
            break
    assert isinstance(res, Adapted) and res.anchor.object.params["elevation"] >= 0.8, res
    a, spec = res.anchor, res.anchor.object
    e = spec.params["elevation"]
    assert spec.kind == "raised_box" and 0.4 <= e <= 0.95 and res.feet == "on a table"
    (lo, hi), = spec.boxes()                                 # the box alone, on the table's top
    assert lo[2] == pytest.approx(e) and hi[2] == pytest.approx(e + 0.3)
    top = spec.support_boxes()[0]
    assert top[1][2] == pytest.approx(e) and top[1][1] >= hi[1]   # the top under it, its front edge ahead
    wrists = a.joints()[[ARMS[0][2], ARMS[1][2]]]
    assert wrists[0, 0] * wrists[1, 0] < 0 and np.all(wrists[:, 2] > e)
    assert np.all(np.abs(spec.box_signed_distance(wrists)) <= CONTACT_M)
    hands = _hand_vertices(a)
    verts = posed_surface(a.rotations, a.root, a.offsets)
    assert spec.rollout_spec().box_signed_distance(verts[~hands]).min() >= -0.02   # out of the box and the table
    assert np.all(np.abs(_soles(a.rotations, a.root, a.offsets)) <= 0.01)
    # stood up: the pelvis higher, the head over it more than in the squatting source
    src, j = lift_source.joints(), a.joints()
    assert j[0, 2] > src[0, 2] + 0.05
    head = JOINT_INDEX["head"]
    lean = lambda p: np.linalg.norm((p[head] - p[0])[:2]) / (p[head, 2] - p[0, 2])  # noqa: E731
    assert lean(j) < lean(src)


def _hand_vertices(anchor):
    from core.factory.anchors.adapt_lift import _hand_mask

    return _hand_mask(anchor.offsets)


def test_a_raised_box_mesh_is_the_box_alone_and_its_rollout_spec_keeps_the_table():
    spec = ObjectSpec("raised_box", dict(width=0.4, depth=0.3, height=0.25, elevation=0.75, support_width=1.2,
                                         support_depth=0.7, support_front=0.05))
    v, _ = spec.mesh()
    assert v[:, 2].min() == pytest.approx(0.75) and v[:, 2].max() == pytest.approx(1.0) and len(v) == 8
    under_top = np.array([[0.0, 0.15 + 0.05 - 0.01, 0.74]])           # just under the top, by its front edge
    assert spec.box_signed_distance(under_top)[0] > 0.005
    assert spec.rollout_spec().box_signed_distance(under_top)[0] < 0
    assert spec.rollout_spec().mesh()[0][:, 2].min() == pytest.approx(0.0)   # the table's legs to the floor
