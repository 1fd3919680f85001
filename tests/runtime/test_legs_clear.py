"""The sitter's legs out of a solid seat (core/generate/legs_clear.py), on a real generated sit."""

from __future__ import annotations

import numpy as np
import trimesh

from core.body.skinning import skin
from core.generate.feet import LEGS, finish_feet
from core.generate.finish import _finish_sit, finish_motion
from core.generate.legs_clear import _exact_depths, forward_shift, leg_offsets, leg_points
from core.generate.seat import buttock_points, seat_lift
from core.geometry.mesh_distance import MeshQuery

from test_feet import _object_of, generated


def _legs_depth(motion, query) -> np.ndarray:
    """(2,) how deep (m) each leg's vertices lie inside the object in the last frame."""
    _, world = motion.forward_kinematics()
    return np.array([_exact_depths(motion.rotation_matrices()[-1], motion.root_translation[-1], world[-1][None], leg,
                                   points, query)[0] for leg, points in zip(LEGS, leg_points(motion.skeleton))])


def _solid_seat(motion):
    """A block from the floor to the seated buttocks, reaching forward past the knees:
    an armchair's base, where the generated shins hang back under the seat."""
    rest, weights, joints = buttock_points(motion.skeleton)
    points = skin(rest, weights, joints, motion.rotation_matrices()[-1], motion.root_translation[-1])[0].numpy()
    top = float(points[:, 2].min()) + 0.01
    centre = points.mean(0)
    block = trimesh.creation.box(extents=(0.6, 0.7, top))
    block.apply_translation([centre[0], centre[1] + 0.05, top / 2])
    return np.asarray(block.vertices), np.asarray(block.faces)


def _with_block(chair_v, chair_f, centre_xy, size, height):
    """The chair's mesh and a block of ``size`` x ``size`` x ``height`` standing at
    ``centre_xy``; the block's own query."""
    block = trimesh.creation.box(extents=(size, size, height))
    block.apply_translation([centre_xy[0], centre_xy[1], height / 2])
    v = np.concatenate([chair_v, block.vertices])
    f = np.concatenate([chair_f, np.asarray(block.faces) + len(chair_v)])
    return v, f, MeshQuery(np.asarray(block.vertices, np.float64), np.asarray(block.faces))


def _deepest(motion, query, k, frames) -> float:
    """Leg ``k``'s deepest vertex inside ``query`` over ``frames``."""
    _, world = motion.forward_kinematics()
    points = leg_points(motion.skeleton)[k]
    return max(_exact_depths(motion.rotation_matrices()[g], motion.root_translation[g], world[g][None],
                             LEGS[k], points, query)[0] for g in frames)


def test_legs_inside_a_solid_seat_are_moved_out_of_it():
    """The feet placed where the legs go least deep; the body above the hips stays."""
    raw = generated("sit")
    v, f = _solid_seat(finish_motion(raw, "sit", *_object_of("sit")).motion)
    query = MeshQuery(v, f)
    before = finish_feet(raw, pelvis_lift=seat_lift(raw, v, f))   # the finishing without this pass
    after, deep = _finish_sit(raw, v, f, settle_seat=True)         # the feet placed, no forward move
    assert deep
    deep_before, deep_after = _legs_depth(before.motion, query), _legs_depth(after.motion, query)
    assert (deep_before > 0.08).all()                 # the shins 10-14 cm inside the block
    assert (deep_after < deep_before - 0.04).all()    # measured: 13.5 / 10.4 -> 4.8 / 5.7 cm
    # the pelvis and everything above the hips as they were; the feet on the floor
    np.testing.assert_array_equal(after.motion.root_translation, before.motion.root_translation)
    upper = [0, 3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21]
    np.testing.assert_allclose(after.motion.forward_kinematics()[0][:, upper],
                               before.motion.forward_kinematics()[0][:, upper], atol=1e-9)
    assert after.soles_after.min() > -1e-3


def test_a_sitter_on_a_seat_too_deep_for_its_legs_moves_forward_until_they_clear_it():
    """The block reaches 6 cm past the knees: no place for the feet clears the shins; the
    sitter is moved forward over the sit (``forward_shift``), its buttocks still on the top."""
    raw = generated("sit")
    v, f = _solid_seat(finish_motion(raw, "sit", *_object_of("sit")).motion)
    query = MeshQuery(v, f)
    plain = finish_feet(raw, pelvis_lift=seat_lift(raw, v, f)).motion
    out = finish_motion(raw, "sit", v, f)
    assert _legs_depth(out.motion, query).max() < 0.025          # measured: 1.1 / 2.1 cm
    moved = out.motion.root_translation - plain.root_translation
    assert 0.05 <= np.linalg.norm(moved[-1, :2]) <= 0.35 and abs(moved[-1, 2]) < 0.01
    assert np.abs(moved[:60]).max() == 0.0                        # the walk as it was, the move eased in over the sit
    rest, weights, joints = buttock_points(out.motion.skeleton)
    points = skin(rest, weights, joints, out.motion.rotation_matrices()[-1], out.motion.root_translation[-1])[0].numpy()
    assert abs(float(points[:, 2].min()) - float(v[:, 2].max())) < 0.03   # still sitting on its top


def test_a_sit_on_a_chair_with_legs_is_left_as_it_was():
    """The chair the generated sit was made for: its legs are clear, nothing changes."""
    raw = generated("sit")
    v, f = _object_of("sit")
    finished = finish_motion(raw, "sit", v, f).motion
    assert leg_offsets(finished, v, f).offsets is None and forward_shift(finished, v, f) is None
    plain = finish_feet(raw, pelvis_lift=seat_lift(raw, v, f)).motion
    np.testing.assert_array_equal(finished.rotations, plain.rotations)
    np.testing.assert_array_equal(finished.root_translation, plain.root_translation)


def test_a_planted_foot_moved_out_of_the_seat_stays_planted():
    """The moved feet are held where they lead: over every planted span the toe stays within 1 cm."""
    raw = generated("sit")
    v, f = _solid_seat(finish_motion(raw, "sit", *_object_of("sit")).motion)
    out = finish_motion(raw, "sit", v, f)
    joints = out.motion.forward_kinematics()[0]
    from core.generate.feet import spans

    for k, (_, _, _, toe) in enumerate(LEGS):
        for a, b in spans(out.contacts[:, k]):
            assert np.ptp(joints[a:b, toe, :2], axis=0).max() < 0.01   # the bar: within 1 cm


def test_a_foot_planted_in_a_solid_object_on_the_way_is_moved_out_of_it():
    """A block around where a foot stands in the walk (a solid seat's base the sit-down
    steps into): that hold moves out of it (``hold_offsets``) and stays planted; the last
    frame's legs are measured as before."""
    from core.generate.feet import spans
    from core.generate.legs_clear import hold_offsets

    raw = generated("sit")
    chair_v, chair_f = _object_of("sit")
    plain = finish_motion(raw, "sit", chair_v, chair_f)
    joints = plain.motion.forward_kinematics()[0]
    k, (a, b) = next((k, ab) for k in range(2) for ab in spans(plain.contacts[:, k])
                     if ab[1] < raw.num_frames and ab[0] > 0 and ab[1] - ab[0] >= 6)
    mid = (a + b - 1) // 2
    v, f, query = _with_block(chair_v, chair_f, joints[mid, LEGS[k][3], :2], 0.15, 0.3)
    depth = lambda motion: _deepest(motion, query, k, range(a, b))  # noqa: E731  (over the span)

    before = depth(plain.motion)
    assert before > 0.05                                       # the foot stands in the block (measured: 7.2 cm)
    assert hold_offsets(plain.motion, plain.contacts, v, f) is not None
    out = finish_motion(raw, "sit", v, f)
    assert depth(out.motion) < before - 0.03                   # measured: 7.2 -> 3.6 cm (the grid's 10 cm move)
    moved = out.motion.forward_kinematics()[0]
    for a2, b2 in spans(out.contacts[:, k]):
        assert np.ptp(moved[a2:b2, LEGS[k][3], :2], axis=0).max() < 0.01
    np.testing.assert_array_equal(out.motion.root_translation, plain.motion.root_translation)


def test_a_swing_through_a_solid_object_goes_straight_between_its_holds():
    """A block where a swing foot's generated path bulges 9 cm off the line between its
    two holds: the swing is straightened (``straight_swings``) and its leg clears the
    block; the holds themselves stay where they were."""
    from core.generate.feet import span_anchor, spans
    from core.generate.legs_clear import straight_swings

    raw = generated("sit")
    chair_v, chair_f = _object_of("sit")
    plain = finish_motion(raw, "sit", chair_v, chair_f)
    joints = plain.motion.forward_kinematics()[0]
    k, toe_joint = 0, LEGS[0][3]
    runs = spans(plain.contacts[:, k])
    # the swing that strays farthest from its chord (measured: 9.3 cm, frames 124-131)
    best = None
    for (a0, b0), (a1, b1) in zip(runs, runs[1:]):
        s, e = joints[b0 - 1, toe_joint, :2], joints[a1, toe_joint, :2]
        normal = np.array([-(e - s)[1], (e - s)[0]]) / np.linalg.norm(e - s)
        dev = (joints[b0:a1, toe_joint, :2] - s) @ normal
        i = int(np.argmax(np.abs(dev)))
        if best is None or abs(dev[i]) > abs(best[2]):
            best = (b0, a1, dev[i], b0 + i, normal)
    b0, a1, dev, frame, normal = best
    assert abs(dev) > 0.07
    centre = joints[frame, toe_joint, :2] + np.sign(dev) * 0.04 * normal   # beyond the bulge, off the chord
    v, f, query = _with_block(chair_v, chair_f, centre, 0.1, 0.2)
    depth = lambda motion: _deepest(motion, query, k, range(b0, a1))  # noqa: E731  (over the swing)

    before = depth(plain.motion)
    assert before > 0.03                                       # measured: 4.2 cm, one frame (the foot covers 10 cm a frame)
    assert straight_swings(plain.motion, raw, plain.contacts, None, v, f) is not None
    out = finish_motion(raw, "sit", v, f)
    assert depth(out.motion) < 0.025                           # measured: 4.2 -> 0.0 cm
    moved = out.motion.forward_kinematics()[0]
    for a, b in spans(out.contacts[:, k]):
        if b <= b0 or a >= a1:
            np.testing.assert_allclose(span_anchor(moved[:, toe_joint, :2], a, b),
                                       span_anchor(joints[:, toe_joint, :2], a, b), atol=1e-6)
