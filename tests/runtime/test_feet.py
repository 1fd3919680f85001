"""The finishing passes: the feet (``core.generate.feet``: soles on the floor, planted
feet held still by leg IK, the body above the legs as generated) and the seat
(``core.generate.seat``: a sit lifted out of the seat it sank into)."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch

from core.factory.metrics.foot_skate import foot_skating
from core.generate import GenerationRequest, generate_interaction
from core.generate.feet import (FootContactConfig, LEGS, finish_feet, planted_mask, planted_slide_cm_per_frame,
                                sole_heights, sole_points, spans)
from core.generate.finish import finish_motion
from core.generate.seat import buttock_points, seat_offsets, up_facing_points
from core.geometry.mesh_distance import MeshQuery
from core.motion.motion import Motion
from core.objects.library import make_object

UPPER = [0, 3, 6, 9, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21]  # pelvis, spine, neck, head, arms


@functools.lru_cache(maxsize=2)
def generated(action: str) -> Motion:
    """A real generated motion (the shipped weights), not finished. Sampled with the
    settings these tests were written on, those before issue 18 (10 DDIM steps, 5 exact
    field gradients per step): with the 3-step defaults this lift's kept candidate keeps
    its hands above 0.4 m, and the tests below need a body that sinks under the floor."""
    from dataclasses import replace

    from core.generate import load_models

    torch.set_num_threads(1)
    models = load_models(action)
    models = replace(models, settings=replace(models.settings, steps=10, guidance_iterations=5, field_gradient="exact",
                                                           guidance_max_step=1000))
    obj = make_object("chair" if action == "sit" else "box", 3)
    v = np.asarray(obj.vertices) + [0.4, 2.2, 0.0]
    res = generate_interaction(GenerationRequest(action, v, obj.faces, start_xy=(0.0, -0.3), num_samples=4, seed=2,
                                                 finish_feet=False), models=models)
    return res.best_motion


def test_planted_detection_has_hysteresis():
    c = FootContactConfig()
    height = np.array([0.10, 0.02, 0.02, 0.04, 0.04, 0.02, 0.06, 0.02, 0.04, 0.04])
    speed = np.full(10, 0.1)
    mask = planted_mask(height, speed, 30.0, c)
    # enters at 2 cm, stays through 4 cm, leaves at 6 cm; 4 cm alone does not re-enter
    assert mask.tolist() == [False, True, True, True, True, True, False, True, True, True]
    assert spans(mask) == [(1, 6), (7, 10)]
    assert not planted_mask(height, np.full(10, 2.0), 30.0, c).any()  # a swinging foot near the floor


def test_the_sole_is_three_centimetres_below_the_toe_joint_at_rest():
    m = generated("sit")
    rest = np.broadcast_to(np.eye(3), (1, 22, 3, 3))
    root = np.array([[0.0, 0.0, m.skeleton.pelvis_height() + 0.0307]])  # lowest foot joint (toe) 3.07 cm up
    h = sole_heights(rest, root, sole_points(m.skeleton))
    np.testing.assert_allclose(h, 0.0, atol=0.005)


@pytest.mark.parametrize("action", ["sit", "lift"])
def test_soles_on_the_floor_and_planted_feet_held(action):
    m = generated(action)
    out = finish_feet(m)
    before, after = m.joints(), out.motion.joints()
    assert out.contacts.any()
    # no sole more than 1 mm below the floor, in any frame
    assert out.soles_after.min() > -0.001, out.soles_after.min()
    # a planted foot stays within 1 cm over its contact span: its toe still, its sole on the floor
    for k, (_, _, _, toe) in enumerate(LEGS):
        for a, b in spans(out.contacts[:, k]):
            xy = after[a:b, toe, :2]
            assert np.linalg.norm(xy - xy.mean(0), axis=-1).max() < 0.01, (k, a, b)
            assert np.abs(out.soles_after[a:b, k]).max() < 0.01 + 1e-9, (k, a, b, out.soles_after[a:b, k])
    assert planted_slide_cm_per_frame(after, out.contacts, 30) < 0.2 * planted_slide_cm_per_frame(before, out.contacts, 30)
    assert foot_skating(after) < 0.5 * foot_skating(before) + 1e-3  # the paper's metric (right toe)
    # the body above the legs and the pelvis path are as generated; bones keep their lengths
    np.testing.assert_allclose(after[:, UPPER], before[:, UPPER], atol=1e-6)
    for a, b in ((1, 4), (4, 7), (2, 5), (5, 8), (7, 10), (8, 11)):
        np.testing.assert_allclose(np.linalg.norm(after[:, b] - after[:, a], axis=-1),
                                   np.linalg.norm(before[:, b] - before[:, a], axis=-1), atol=1e-9)


def test_a_body_sunk_into_the_floor_gets_its_feet_back_on_it():
    m = generated("sit")
    sunk = Motion(m.rotations, m.root_translation - [0.0, 0.0, 0.06], m.skeleton, m.fps)
    out = finish_feet(sunk)
    assert out.soles_before.min() < -0.05
    assert out.soles_after.min() > -0.001


def test_the_generation_path_finishes_by_default():
    obj = make_object("stool_low_square", 1)
    v = np.asarray(obj.vertices) + [0.0, 2.0, 0.0]
    req = GenerationRequest("sit", v, obj.faces, start_xy=(0.0, -0.2), num_samples=2, seed=1, steps=4)
    finished = generate_interaction(req)
    raw = generate_interaction(GenerationRequest(**{**req.__dict__, "finish_feet": False}))
    assert finished.best == raw.best and np.array_equal(finished.scores, raw.scores)
    for a, b in zip(finished.motions, raw.motions):
        np.testing.assert_allclose(a.joints(), finish_motion(b, "sit", v, obj.faces).motion.joints())


def _buttocks_over_seat(motion, tops) -> float:
    """How far the last frame's buttocks must rise to rest on the seat (m; < 0: hovering)."""
    from core.body.skinning import skin

    rest, weights, joints = buttock_points(motion.skeleton)
    points, _ = skin(rest, weights, joints, motion.rotation_matrices()[-1], motion.root_translation[-1])
    return seat_offsets(points.numpy(), tops)


def test_a_body_sunk_into_its_seat_is_put_on_it_and_a_hovering_one_lowered():
    """Seat settling puts the buttocks on the seat's top from either side (sunk 10 cm in,
    or 6 cm over it), the legs keep the planted feet on the floor, and a lift is left alone."""
    obj = make_object("chair", 3)
    v = np.asarray(obj.vertices) + [0.4, 2.2, 0.0]
    m = finish_motion(generated("sit"), "sit", v, obj.faces).motion
    tops = up_facing_points(v, obj.faces)
    for shift in (-0.10, 0.06):
        moved = Motion(m.rotations, m.root_translation + [0.0, 0.0, shift], m.skeleton, m.fps)
        before = _buttocks_over_seat(moved, tops)
        assert (before > 0.05) if shift < 0 else (before < -0.03)
        out = finish_motion(moved, "sit", v, obj.faces, settle_seat=True)
        assert abs(_buttocks_over_seat(out.motion, tops)) < 0.005
        assert out.soles_after.min() > -0.001
        # eased in: the first frames (standing, far from the seat) are not moved
        np.testing.assert_allclose(out.motion.root_translation[:30, 2], moved.root_translation[:30, 2], atol=1e-6)
    # a lift is not lifted: its hands belong in the object's reach
    box = make_object("box", 1)
    lift = generated("lift")
    assert np.array_equal(finish_motion(lift, "lift", box.vertices, box.faces, settle_seat=True).motion.root_translation[:, 2],
                          finish_feet(lift).motion.root_translation[:, 2])


def test_a_seat_made_of_overlapping_boxes_is_sat_on_its_top_not_on_a_face_hidden_inside():
    """An armchair-like seat: a cushion box overlapping a base box whose top lies 8 cm
    inside the cushion (the library's armchairs are built so, as many modelled chairs
    are). A body sunk 9 cm into the cushion ends on the cushion's top: before the hidden
    tops were dropped it stopped on the base's top, 8 cm down in the cushion."""
    import trimesh

    from core.generate.seat import hidden_tops

    m = finish_motion(generated("sit"), "sit", *_object_of("sit")).motion
    rest, weights, joints = buttock_points(m.skeleton)
    from core.body.skinning import skin

    points, _ = skin(rest, weights, joints, m.rotation_matrices()[-1], m.root_translation[-1])
    centre = points.numpy().mean(0)
    bottom = float(points.numpy()[:, 2].min())
    top = bottom + 0.09                                   # the cushion's top: the body 9 cm in
    base = trimesh.creation.box(extents=(0.6, 0.6, top - 0.08))
    base.apply_translation([centre[0], centre[1], (top - 0.08) / 2])
    cushion = trimesh.creation.box(extents=(0.56, 0.56, 0.12))
    cushion.apply_translation([centre[0], centre[1], top - 0.06])
    chair = trimesh.util.concatenate([base, cushion])
    v, f = np.asarray(chair.vertices), np.asarray(chair.faces)
    tops = up_facing_points(v, f)
    hidden = tops[:, 2] < top - 0.01
    assert hidden.any()
    import scipy.spatial

    flagged = hidden_tops(tops, np.arange(len(tops)), scipy.spatial.cKDTree(tops[:, :2]))
    assert flagged[hidden].mean() > 0.9 and not flagged[~hidden].any()
    out = finish_motion(m, "sit", v, f, settle_seat=True)
    assert abs(_buttocks_over_seat(out.motion, tops[~hidden])) < 0.005


def test_a_body_through_a_tall_seat_is_lifted_on_top_of_it():
    """A sit that ends 25 cm through a bar-stool-height seat (the model's chair height on a
    tall seat) ends on the seat's top, and on no frame of the way down is it deeper in
    than at the start of the sit."""
    obj = make_object("stool_high_round", 2)
    v = np.asarray(obj.vertices) + [0.4, 2.2, 0.0]
    m = finish_motion(generated("sit"), "sit", v, obj.faces, settle_seat=False).motion
    tops = up_facing_points(v, obj.faces)
    over = _buttocks_over_seat(m, tops)
    assert over > 0.15
    out = finish_motion(m, "sit", v, obj.faces, settle_seat=True).motion
    # within 8 mm: the feet, planted at the end, stretch the legs toward the floor, and the
    # buttocks' vertices ride on the thighs (5.5 mm here)
    assert abs(_buttocks_over_seat(out, tops)) < 0.008
    assert out.root_translation[-1, 2] - m.root_translation[-1, 2] > 0.15
    # never lifted over the height it stood at or ends at (a walk that crouches before it
    # sits must not float: the whole lift eased in over the approach once put a standing
    # pelvis 1.09 m up on a 77 cm table)
    ceiling = max(m.root_translation[:, 2].max(), out.root_translation[-1, 2]) + 0.02 + 1e-6
    assert out.root_translation[:, 2].max() <= ceiling


def test_a_sit_on_a_table_is_raised_onto_it_without_floating():
    """A walk whose pelvis sinks a little long before it sits (a crouching approach), onto
    a 77 cm table top: the pelvis ends on the top and never goes over the final height;
    each frame is raised by what it lacks of that height, eased in."""
    from core.generate.seat import seat_lift

    obj = make_object("table", 0)
    v = np.asarray(obj.vertices) + [0.4, 2.2, 0.0]
    m = finish_motion(generated("sit"), "sit", v, obj.faces, settle_seat=False).motion
    f = m.num_frames
    crouch = np.clip((np.arange(f) - 10) / 20.0, 0.0, 1.0) * 0.05       # 5 cm lower from frame 30 on
    walked = Motion(m.rotations, m.root_translation - crouch[:, None] * [0.0, 0.0, 1.0], m.skeleton, m.fps)
    lift = seat_lift(walked, v, obj.faces)
    out = walked.root_translation[:, 2] + lift
    assert lift[-1] > 0.05                                # a seat taller than the model sat at
    assert out.max() <= max(walked.root_translation[:, 2].max(), out[-1]) + 0.02 + 1e-9


def test_nothing_above_the_legs_goes_under_the_floor():
    """A hand reaching under the floor (a low box) lifts the body, the legs keep the feet."""
    from core.generate.feet import upper_body_low

    m = generated("lift")
    sunk = Motion(m.rotations, m.root_translation - [0.0, 0.0, 0.15], m.skeleton, m.fps)
    assert upper_body_low(sunk.rotation_matrices(), sunk.root_translation, sunk.skeleton).min() < -0.05
    out = finish_feet(sunk)
    assert upper_body_low(out.motion.rotation_matrices(), out.motion.root_translation, out.motion.skeleton).min() > -0.01
    assert out.soles_after.min() > -0.001


def test_no_part_of_a_foot_ends_under_the_floor():
    """A generated foot can turn far over for a few frames (a library table sit, keyed: the
    right foot 153 degrees round near its touch-down): its soles are then not its lowest
    points, and the whole foot is kept over the floor, not only the soles."""
    from core.generate.feet import sole_heights, sole_points, whole_feet
    from core.rotations import quat_from_axis_angle
    from core.skeleton import JOINT_INDEX, NUM_JOINTS, Skeleton

    skeleton = Skeleton.template()
    frames = 60
    rotations = np.zeros((frames, NUM_JOINTS, 4))
    rotations[..., 0] = 1.0
    rotations[20:25, JOINT_INDEX["right_ankle"]] = quat_from_axis_angle(np.array([0.882, -2.763, 0.05]))  # 166 deg
    root = np.zeros((frames, 3))
    root[:, 1] = np.linspace(0.0, 0.3, frames)
    root[:, 2] = skeleton.pelvis_height()
    turned = Motion(rotations, root, skeleton)
    feet = sole_heights(turned.rotation_matrices(), root, whole_feet(skeleton))
    root[20:25, 2] -= feet[20:25, 1] + 0.02                       # the turned foot 2 cm under the floor
    motion = Motion(rotations, root, skeleton)
    soles = sole_heights(motion.rotation_matrices(), root, sole_points(skeleton))
    feet = sole_heights(motion.rotation_matrices(), root, whole_feet(skeleton))
    assert np.allclose(feet[20:25, 1], -0.02) and soles[20:25, 1].min() > 0.01   # its soles over the floor
    out = finish_feet(motion).motion
    after = sole_heights(out.rotation_matrices(), out.root_translation, whole_feet(skeleton))
    assert after.min() > -0.001


def test_a_foot_turned_less_than_the_threshold_has_a_sole_vertex_lowest():
    """``feet_lowest`` skins the whole foot only where it is turned over ``TURNED_DEG``:
    within that, on random turns of the default foot, the lowest vertex is a sole's, so
    it gives every whole foot's lowest point."""
    from core.generate.feet import TURNED_DEG, feet_lowest, sole_heights, sole_points, whole_feet
    from core.rotations import matrix_from_quat, quat_from_axis_angle
    from core.skeleton import JOINT_INDEX, NUM_JOINTS, Skeleton, forward_kinematics

    skeleton = Skeleton.template()
    rng = np.random.default_rng(0)
    n = 3000
    axis = rng.normal(size=(n, 3))
    turns = axis / np.linalg.norm(axis, axis=1, keepdims=True) * np.radians(rng.uniform(0, 180, n))[:, None]
    rotations = np.zeros((n, NUM_JOINTS, 4))
    rotations[..., 0] = 1.0
    rotations[:, JOINT_INDEX["right_ankle"]] = quat_from_axis_angle(turns)
    local = matrix_from_quat(rotations)
    root = np.zeros((n, 3))
    root[:, 2] = skeleton.pelvis_height()
    world = forward_kinematics(torch.from_numpy(local), torch.from_numpy(root), skeleton.offsets)[1].numpy()
    soles = sole_heights(local, root, sole_points(skeleton))
    whole = sole_heights(local, root, whole_feet(skeleton))
    near_upright = np.degrees(np.linalg.norm(turns, axis=1)) <= TURNED_DEG   # (a turn of at most this tilts no more)
    assert near_upright.sum() > 300 and np.allclose(whole[near_upright], soles[near_upright], atol=1e-12)
    assert (soles - whole).max() > 0.03                            # far turns do put another vertex lowest
    np.testing.assert_allclose(feet_lowest(local, root, soles, world, skeleton), whole, atol=1e-12)


def test_a_shuffling_swing_foot_is_lifted_between_its_steps():
    """Between two planted spans the swing foot clears the floor (the generated walk
    shuffles): the sole reaches the configured clearance mid-swing, planted spans stay on
    the floor, and without the clearance the same motion keeps its low swing. (A swing
    while the other foot swings too keeps lower: ``test_walking_keeps_a_foot_down``.)"""
    from core.generate.feet import sole_heights, sole_points, spans

    m = generated("sit")
    lifted = finish_feet(m)
    flat = finish_feet(m, FootContactConfig(swing_clearance=0.0))
    soles = sole_heights(lifted.motion.rotation_matrices(), lifted.motion.root_translation, sole_points(m.skeleton))
    soles_flat = sole_heights(flat.motion.rotation_matrices(), flat.motion.root_translation, sole_points(m.skeleton))
    swings = 0
    for k in range(2):
        runs = spans(lifted.contacts[:, k])
        for (_, b), (a, _) in zip(runs, runs[1:]):
            mid = (a + b) // 2
            if a - b >= 6 and lifted.contacts[mid, 1 - k]:
                config = FootContactConfig()
                edge = min(mid - b + 1, a - mid) / m.fps
                ramp = min(config.swing_ramp_s, 0.5 * (a - b + 1) / m.fps)
                floor = config.swing_clearance * np.sin(0.5 * np.pi * min(1.0, edge / ramp))
                assert soles[mid, k] >= 0.9 * floor
                swings += 1
        for a, b in runs:
            assert np.abs(soles[a:b, k]).max() < 0.01
    assert swings >= 2
    assert soles.mean() > soles_flat.mean()


@pytest.mark.parametrize("action", ["sit", "lift"])
def test_walking_keeps_a_foot_down(action):
    """No hop: two swings at once do not both lift their feet off the floor. Before
    ``one_foot_down`` the two feet's swings overlapped in nearly every generated motion,
    both soles 4-5 cm up together."""
    from core.generate.feet import sole_heights, sole_points

    m = generated(action)
    out = finish_feet(m)
    soles = sole_heights(out.motion.rotation_matrices(), out.motion.root_translation, sole_points(m.skeleton))
    limit = np.maximum(FootContactConfig().both_swing_height, out.soles_before.min(1)) + 1e-3
    assert (soles.min(1) <= limit).all()
    unheld = finish_feet(m, FootContactConfig(min_kept_swing_s=1e3)).contacts  # no foot can hold on
    both_free = (~out.contacts).all(1).mean()
    assert both_free < 0.8 * (~unheld).all(1).mean()   # measured: sit 0.17 -> 0.05 of the frames, lift 0.26 -> 0.19


def test_one_foot_holds_on_while_the_other_swings():
    from core.generate.feet import one_foot_down

    frames = 40
    planted = np.zeros((frames, 2), dtype=bool)
    planted[:12, 0] = planted[24:, 0] = True   # left swings over 12-23
    planted[:8, 1] = planted[18:, 1] = True    # right swings over 8-17: both free over 12-17
    xy = np.zeros((frames, 2, 2))
    xy[12:24, 0, 0] = np.linspace(0.0, 0.4, 12)
    xy[24:, 0, 0] = 0.4
    xy[8:13, 1, 0] = np.linspace(0.0, 0.4, 5)   # ... the right toe is where it lands by frame 12
    xy[13:, 1, 0] = 0.4
    out = one_foot_down(planted, xy, 30.0)
    free = ~out[:, 0] & ~out[:, 1]
    assert not free.any()
    assert (out | planted).sum() == out.sum()          # only holds added
    for k in range(2):                                 # each foot still takes its step
        assert (~out[:, k]).sum() >= 3
    far = xy.copy()
    far[8:18, 1, 0] = np.linspace(0.0, 3.0, 10)        # both feet far from any hold: left as it is
    far[18:, 1, 0] = 3.0
    far[12:24, 0, 0] = np.linspace(0.0, 3.0, 12)
    far[24:, 0, 0] = 3.0
    assert (one_foot_down(planted, far, 30.0) == planted).all()


def test_steps_of_a_foot_plant_its_ends_join_flickers_and_give_swings_time():
    from core.generate.feet import steps_of_foot

    c = FootContactConfig()
    frames = 40
    height = np.zeros(frames)
    xy = np.zeros((frames, 2))
    planted = np.zeros(frames, dtype=bool)
    planted[3:10] = planted[12:18] = planted[19:30] = True
    xy[18:] = [0.3, 0.0]   # a step of 30 cm between the 2nd and 3rd span, 1 frame long
    xy[30:] += [0.0, 0.01]  # ... the end drifts 1 cm
    out = steps_of_foot(planted, height, xy, 30.0, c)
    assert out[0] and out[-1]          # low at both ends: planted there
    assert out[3:16].all()             # 10 -> 12: the foot stayed (under min_step): one span
    # the 1-frame step took frames from both spans: a 6-frame (0.2 s) swing
    assert spans(out[12:30]) == [(0, 4), (10, 18)]
    assert out[30:].all()              # the drift at the end is joined to the last span
    high = height.copy()
    high[[0, -1]] = 0.2                # feet in the air at the ends are not planted
    assert not steps_of_foot(planted, high, xy, 30.0, c)[[0, -1]].any()


def test_a_foot_sliding_while_the_other_swings_is_planted():
    from core.generate.feet import gait_contacts

    frames = 30
    heights = np.zeros((frames, 2))
    heights[10:20, 0] = 0.08                    # left swings over frames 10-19
    planted = np.zeros((frames, 2), dtype=bool)
    planted[:10, 0] = planted[20:, 0] = True
    xy = np.zeros((frames, 2, 2))
    xy[:, 1, 0] = np.linspace(0.0, 0.3, frames)  # the right toe slides 1 cm per frame all along
    xy[20:, 0, 0] = 0.4
    out = gait_contacts(planted, heights, xy, 30.0)
    assert out[10:20, 1].all()                   # right stands while left swings
    assert not out[:, 1].all()                   # ... and is free to step while left stands
    far = xy.copy()
    far[:, 1, 0] = np.linspace(0.0, 3.0, frames)  # carried 10 cm per frame: not a step
    assert not gait_contacts(planted, heights, far, 30.0)[5:25, 1].any()


@pytest.mark.parametrize("action", ["sit", "lift"])
def test_feet_move_only_in_the_air_after_finishing(action):
    """The paper's foot skating with the sole's height (not the toe joint's, 3 cm over it)
    on the finished generated motion: feet on the floor stand still, swings move in the
    air. Before the gait pass and the re-timed swings these motions scored 0.3-1.0."""
    from core.factory.metrics.foot_skate import skate_weights

    m = generated(action)
    out = finish_motion(m, action, *(_object_of(action)))
    joints = out.motion.joints()
    total = 0.0
    for k, (_, _, _, toe) in enumerate(LEGS):
        step = np.linalg.norm(np.diff(joints[:, toe, :2], axis=0), axis=-1)
        h = 0.5 * (out.soles_after[1:, k] + out.soles_after[:-1, k])
        total += 100.0 * float(np.mean(skate_weights(h) * step))
    assert total / 2 < 0.1


def _object_of(action: str):
    obj = make_object("chair" if action == "sit" else "box", 3)
    return np.asarray(obj.vertices) + [0.4, 2.2, 0.0], obj.faces


def test_a_long_swing_leaves_and_meets_the_floor_quickly():
    """A slow 1.3 s swing (a sit's turn) between two planted spans: the sole passes the
    1-3 cm band only while the toe moves at 0.15 m/s or more (the foot does not hover
    just over the floor), reaches the clearance, and moves along the floor only once
    lifted half-way. The lift used to follow sin(pi t) over the whole swing: 8 frames at
    0.1 m/s between 1 and 3 cm."""
    from core.generate.feet import foot_shifts

    fps, frames = 30.0, 80
    toes = np.zeros((frames, 2, 3))
    toes[:, 1, 0] = 0.3                                             # the right foot stands
    toes[21:61, 0, 1] = np.linspace(0.0, 0.4, 40)                   # the left slides 40 cm ...
    toes[61:, 0, 1] = 0.4
    soles = np.zeros((frames, 2))                                   # ... on the floor
    contacts = np.zeros((frames, 2), dtype=bool)
    contacts[:21, 0] = contacts[61:, 0] = True
    contacts[:, 1] = True
    config = FootContactConfig()
    shifts = foot_shifts(toes, soles, contacts, fps, config)
    toe = toes[:, 0] + shifts[:, 0]
    height = soles[:, 0] + shifts[:, 0, 2]
    speed = np.linalg.norm(np.gradient(toe, axis=0), axis=-1) * fps
    band = (height > 0.01) & (height < 0.03)
    assert band.any() and (speed[band] >= 0.15).all()
    assert height.max() >= 0.99 * config.swing_clearance
    moving = np.linalg.norm(np.diff(toe[:, :2], axis=0), axis=-1) > 1e-4
    assert (np.minimum(height[1:], height[:-1])[moving] >= 0.45 * config.swing_clearance).all()
