"""The viewport preview (bpy 4.5 wheel, headless): the pure geometry of ghosts, paths and
the front arrow (nifty_blender.preview_lines); the draw handler registered (drawing skipped: no GPU in background
mode); candidates listed, picked and applied; Clear Preview; the debounced live
regeneration (driven through preview.tick with an explicit clock), which keys nothing;
clean-up on file load and unregister.

Also the keying clean-up "Clean Up Feet" (nifty_blender.foot_cleanup): planted toes
stop sliding on a motion with artificial sliding, and the last frame never changes.

Generation uses the TEST STAND-IN generator (tests/addon/addon_standin.py, installed by
test_addon_helpers.fresh_scene), as in test_addon.py."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_addon_helpers import REPO, add_chair, bpy, bpy_exit_guard, fresh_scene, scene_dump, world_heads  # noqa: F401

SHARED_CMU = REPO.parent / "shared" / "mocap" / "cmu"
needs_mocap = pytest.mark.skipif(not SHARED_CMU.is_dir(), reason="../shared/mocap/cmu is not present")


# ---------------------------------------------------------------------------------------
# Geometry (numpy only)


def test_ghost_frames_every_30_plus_the_last():
    from nifty_blender.preview_lines import ghost_frames

    assert ghost_frames(151).tolist() == [0, 30, 60, 90, 120, 150]
    assert ghost_frames(140).tolist() == [0, 30, 60, 90, 120, 139]
    assert ghost_frames(1).tolist() == [0]
    assert ghost_frames(0).tolist() == []


def test_bone_segments_pair_each_joint_with_its_parent():
    from nifty_blender.joints import PARENTS
    from nifty_blender.preview_lines import bone_segments

    rng = np.random.default_rng(0)
    poses = rng.normal(size=(3, 22, 3))
    seg = bone_segments(poses, PARENTS)
    assert seg.shape == (3 * 21 * 2, 3) and seg.dtype == np.float32
    pairs = seg.reshape(3, 21, 2, 3)
    for j in range(1, 22):
        np.testing.assert_allclose(pairs[1, j - 1, 0], poses[1, PARENTS[j]], rtol=1e-6)
        np.testing.assert_allclose(pairs[1, j - 1, 1], poses[1, j], rtol=1e-6)


def test_polyline_root_path_and_arrow():
    from nifty_blender.preview_lines import PATH_LIFT_M, arrow_segments, polyline_segments, root_path

    pts = np.arange(15, dtype=float).reshape(5, 3)
    seg = polyline_segments(pts)
    assert seg.shape == (8, 3)
    np.testing.assert_array_equal(seg[1::2][:-1], seg[2::2])  # each segment starts where the last ended
    assert polyline_segments(pts[:1]).shape == (0, 3)

    joints = np.zeros((4, 22, 3))
    joints[:, 0] = [[0, 0, 0.9], [0.1, 0.2, 0.8], [0.2, 0.4, 0.9], [0.3, 0.6, 0.5]]
    joints[:, 10, 2] = 0.02
    path = root_path(joints)
    np.testing.assert_allclose(path[:, :2], joints[:, 0, :2])
    np.testing.assert_allclose(path[:, 2], 0.0 + PATH_LIFT_M, atol=1e-7)

    arrow = arrow_segments(np.array([0.0, 0.0, 0.02]), np.array([0.0, 1.0, 0.02]))
    assert arrow.shape == (6, 3)
    np.testing.assert_allclose(arrow[1], [0, 1, 0.02], atol=1e-7)
    assert np.all(arrow[3:, 1][[0, 2]] < 1.0)  # the barbs point back along the shaft
    assert arrow_segments(np.zeros(3), np.zeros(3)).shape == (0, 3)


def _fake_data(candidates=3, frames=61, chosen=1, arrow=True):
    from nifty_blender.joints import PARENTS
    from nifty_blender.preview_lines import PreviewData

    rng = np.random.default_rng(1)
    joints = rng.normal(size=(candidates, frames, 22, 3)).astype(np.float32)
    return PreviewData("sit", "Chair", "Rig", joints, PARENTS, np.arange(candidates, dtype=float), 0, chosen, 0,
                       (np.zeros(3), np.array([0.0, 1.0, 0.0])) if arrow else None)


def test_draw_items_highlight_the_chosen_candidate_last():
    from nifty_blender import preview_lines as preview

    data = _fake_data()
    items = preview.draw_items(data)
    assert len(items) == 3 * 2 + 1
    ghosts = len(preview.ghost_frames(61))
    assert items[0].vertices.shape == (ghosts * 21 * 2, 3)
    assert items[1].vertices.shape == (2 * 60, 3)
    # the chosen one drawn last (on top), in its own colour and width; then the arrow
    assert items[4].color == items[5].color == preview.COLOR_CHOSEN
    assert items[0].color == preview.COLOR_OTHER and items[4].width > items[0].width
    np.testing.assert_allclose(items[4].vertices[1], data.joints[1, 0, 1], rtol=1e-6)
    assert items[-1].color == preview.COLOR_ARROW
    assert len(preview.draw_items(_fake_data(arrow=False))) == 6


# ---------------------------------------------------------------------------------------
# The handler and the store


def test_handler_registered_headless_and_cleared_on_unregister_and_load():
    import nifty_blender
    from nifty_blender import preview, runtime

    fresh_scene()
    assert preview.is_registered() and preview._on_load_pre in bpy.app.handlers.load_pre
    preview.set_data(_fake_data())
    preview.draw_callback()  # background mode: returns without touching the GPU
    assert runtime.state().preview_items is None
    bpy.ops.wm.read_factory_settings(use_empty=True)  # load_pre drops the preview
    assert preview.get() is None
    preview.set_data(_fake_data())
    preview.schedule_regenerate()
    nifty_blender.unregister()
    try:
        assert preview.get() is None and not preview.is_registered() and not preview.is_scheduled()
        assert preview._on_load_pre not in bpy.app.handlers.load_pre
        assert runtime.state() is None  # the runtime state goes with the registration
    finally:
        nifty_blender.register()
    assert preview.is_registered()


def test_draw_lines_calls_the_polyline_shader():
    """The GPU part with a recording stand-in for ``gpu`` (headless has no GPU)."""
    from nifty_blender import preview, preview_lines

    calls = []

    class Rec:
        def __init__(self, name):
            self.name = name

        def __getattr__(self, attr):
            def call(*args, **kwargs):
                calls.append((f"{self.name}.{attr}", args))
                if attr == "viewport_get":
                    return (0, 0, 800, 600)
                return Rec(f"{self.name}.{attr}()")
            return call

    gpu = Rec("gpu")
    gpu.shader, gpu.state = Rec("shader"), Rec("state")
    items = preview_lines.draw_items(_fake_data())
    preview.draw_lines(items, gpu, lambda shader, kind, content: calls.append(("batch", (kind, content))) or Rec("b"))
    names = [c[0] for c in calls]
    assert calls[0] == ("shader.from_builtin", ("POLYLINE_UNIFORM_COLOR",))
    batches = [c for c in calls if c[0] == "batch"]
    assert len(batches) == len(items) and all(b[1][0] == "LINES" for b in batches)
    assert batches[-1][1][1]["pos"] is items[-1].vertices
    assert names.count("b.draw") == len(items)
    assert ("state.blend_set", ("NONE",)) == calls[-1]  # the state is restored


def _setup(candidates=3):
    bpy.ops.nifty.add_character()
    rig = bpy.context.object
    chair, item = add_chair((0.0, 1.6, 0.0), math.pi)
    s = bpy.context.scene.nifty
    s.target, s.character, s.object_front = chair, rig, "POS_Y"
    s.candidates = candidates
    return rig, chair, s


@needs_mocap
def test_generate_fills_the_preview_then_pick_apply_and_clear():
    from nifty_blender import preview

    fresh_scene()
    rig, chair, s = _setup(candidates=3)
    assert preview.get() is None
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
    data = preview.get()
    assert data is not None and data.joints.shape[0] == 3 and data.joints.shape[2:] == (22, 3)
    assert data.joints.shape[1] == 151 and data.chosen == data.best and len(data.scores) == 3
    assert data.arrow is not None  # the front is set: its arrow is drawn
    first = rig.animation_data.action
    # the last frame of the keyed best candidate is where its preview ends
    end = world_heads(rig, int(first.frame_range[1]))["pelvis"]
    assert np.linalg.norm(end[:2] - data.joints[data.best, -1, 0, :2]) < 0.05
    assert bpy.ops.nifty.preview_pick(index=2) == {"FINISHED"} and preview.get().chosen == 2
    with pytest.raises(RuntimeError, match="only 3 candidates"):
        bpy.ops.nifty.preview_pick(index=7)
    assert bpy.ops.nifty.apply_candidate() == {"FINISHED"}  # -1: the chosen one
    assert rig.animation_data.action != first and rig.animation_data.action.name.startswith("NIFTY Sit")
    assert bpy.ops.nifty.clear_preview() == {"FINISHED"}
    assert preview.get() is None
    assert not bpy.ops.nifty.clear_preview.poll()


@needs_mocap
def test_preview_operator_keys_nothing():
    from nifty_blender import preview

    fresh_scene()
    _setup(candidates=2)
    before = scene_dump()
    assert bpy.ops.nifty.preview_sit() == {"FINISHED"}
    assert scene_dump() == before
    assert preview.get().num_candidates == 2
    assert bpy.ops.nifty.apply_candidate(index=1) == {"FINISHED"}
    assert scene_dump() != before


# ---------------------------------------------------------------------------------------
# Live regeneration (debounced)


@needs_mocap
def test_changes_regenerate_the_preview_after_a_pause_and_key_nothing():
    from nifty_blender import preview, runtime

    fresh_scene()
    rig, _, s = _setup(candidates=3)
    s.guidance = 2.0  # no preview yet: nothing is scheduled
    assert not preview.is_scheduled()
    bpy.ops.nifty.preview_sit()
    old = preview.get()
    before = scene_dump()

    s.candidates = 2
    assert preview.is_scheduled() and bpy.app.timers.is_registered(preview._timer)
    debounce = runtime.state().debounce
    due = debounce.due
    # Before the pause is over nothing happens; the tick asks to be called back later.
    wait = preview.tick(bpy.context, now=due - 0.5)
    assert wait == pytest.approx(0.5) and preview.get() is old
    # A further change restarts the pause.
    debounce.clock = lambda: due + 0.3
    s.seed = 4
    assert debounce.due == pytest.approx(due + 0.3 + runtime.REGEN_DELAY_S)
    assert preview.tick(bpy.context, now=due + 0.5) > 0 and preview.get() is old
    # After it, the regeneration runs (in ticks) with the new settings and the same target.
    now = debounce.due + 0.01
    while preview.tick(bpy.context, now=now, budget_s=10.0) is not None:
        pass
    new = preview.get()
    assert new is not old and new.num_candidates == 2 and new.seed == 4 and new.target_name == old.target_name
    assert not preview.is_scheduled()
    assert scene_dump() == before  # only the preview changed: nothing was keyed
    # Apply Candidate keys from the regenerated candidates.
    assert bpy.ops.nifty.apply_candidate(index=1) == {"FINISHED"}


@needs_mocap
def test_auto_preview_off_or_bad_settings():
    from nifty_blender import preview

    fresh_scene()
    _, chair, s = _setup(candidates=2)
    bpy.ops.nifty.preview_sit()
    s.auto_preview = False
    s.steps = 3
    assert not preview.is_scheduled()
    s.auto_preview = True
    s.steps = 4
    assert preview.is_scheduled()
    # The target went away: the preview stays, the panel says why.
    bpy.data.objects.remove(chair)
    old = preview.get()
    assert preview.regenerate_now(bpy.context) is old
    assert "generate again" in preview.message()


def test_panels_draw_without_errors():
    """Drive the panels' draw() with a recording stand-in layout (no UI headless)."""
    from nifty_blender import panels, preview

    class Layout:
        def __init__(self, log):
            self._log = log

        def __getattr__(self, name):
            def call(*args, **kwargs):
                self._log.append((name, args, kwargs))
                return Layout(self._log)
            return call

    class Host:
        def __init__(self):
            self.log = []
            self.layout = Layout(self.log)

    fresh_scene()
    bpy.ops.nifty.add_character()
    for cls in panels.CLASSES:
        host = Host()
        cls.draw(host, bpy.context)
    preview.set_data(_fake_data(candidates=4))
    host = Host()
    panels.NIFTY_PT_preview.draw(host, bpy.context)
    picks = [c for c in host.log if c[0] == "operator" and c[1][0] == "nifty.preview_pick"]
    assert len(picks) == 4 and picks[1][2]["depress"] is True
    preview.clear()


# ---------------------------------------------------------------------------------------
# Clean Up Feet


def synthetic_walk(frames=121, fps=30.0, speed=1.2, period=30, slide_cm=1.2, leg=0.45):
    """(F, 22, 3) a walk (legs only matter): each foot planted 60% of a 1 s cycle, and,
    as artificial sliding, planted feet creeping backwards ``slide_cm`` per frame."""
    t = np.arange(frames)
    pelvis_y = speed * t / fps
    joints = np.zeros((frames, 22, 3))
    joints[:, :, 1] = pelvis_y[:, None]
    joints[:, :, 2] = 0.95
    stride = speed * period / fps
    for k, (hip, knee, ankle, toe, phase0) in enumerate(((1, 4, 7, 10, 0.0), (2, 5, 8, 11, 0.5))):
        x = 0.1 if k == 0 else -0.1
        phase = (t / period + phase0) % 1.0
        plant_y = (np.floor(t / period + phase0) + 0.3 - phase0) * stride
        swing = phase >= 0.6
        s = np.clip((phase - 0.6) / 0.4, 0, 1)
        y = np.where(swing, plant_y + (0.5 - 0.5 * np.cos(np.pi * s)) * stride, plant_y)
        y = y - np.where(swing, 0.0, slide_cm / 100 * (phase * period - 0.3 * period))
        z = np.where(swing, 0.08 * np.sin(np.pi * s), 0.0)
        hip_p = np.stack([np.full(frames, x), pelvis_y, np.full(frames, 0.9)], -1)
        ankle_p = np.stack([np.full(frames, x), y, z + 0.08], -1)
        d = ankle_p - hip_p
        dist = np.linalg.norm(d, axis=-1)
        bend = np.array([0, 1.0, 0]) - (d[:, 1] / dist ** 2)[:, None] * d
        bend /= np.linalg.norm(bend, axis=-1, keepdims=True)
        knee_p = hip_p + d / 2 + bend * np.sqrt(np.maximum(leg ** 2 - (dist / 2) ** 2, 0))[:, None]
        joints[:, hip], joints[:, knee], joints[:, ankle] = hip_p, knee_p, ankle_p
        joints[:, toe] = ankle_p + np.array([0, 0.12, -0.06])
    return joints


def test_planted_detection_has_hysteresis():
    from nifty_blender.foot_cleanup import ContactConfig, planted_mask, spans

    c = ContactConfig()
    height = np.array([0.10, 0.02, 0.02, 0.04, 0.04, 0.02, 0.06, 0.02, 0.04, 0.04])
    speed = np.full(10, 0.1)
    mask = planted_mask(height, speed, 30.0, c)
    # enters at 2 cm, stays through 4 cm, leaves at 6 cm; 4 cm alone does not re-enter
    assert mask.tolist() == [False, True, True, True, True, True, False, True, True, True]
    assert spans(mask) == [(1, 6), (7, 10)]
    fast = planted_mask(height, np.full(10, 2.0), 30.0, c)
    assert not fast.any()  # a swinging foot near the floor is not planted


def test_pin_feet_stops_the_sliding_and_keeps_the_last_frame():
    from core.factory.metrics.foot_skate import foot_skating
    from nifty_blender import foot_cleanup as fc

    joints = synthetic_walk()
    rot = np.broadcast_to(np.eye(3), joints.shape[:2] + (3, 3))
    contacts = fc.foot_contacts(joints, 30.0)
    assert 0.4 < contacts.mean() < 0.7 and len(fc.spans(contacts[:, 0])) == 4
    out = fc.pin_feet(joints, rot, 30.0)
    before = fc.planted_slide_cm_per_frame(joints, contacts, 30.0)
    after = fc.planted_slide_cm_per_frame(out.joints, contacts, 30.0)
    assert before == pytest.approx(1.2, abs=0.05)
    assert after < 0.1 * before, (before, after)
    assert foot_skating(out.joints) < 0.6 * foot_skating(joints)  # the paper's metric (right toe) too
    # The final pose (the contact) and the first (the start) are exactly as generated.
    np.testing.assert_array_equal(out.joints[-1], joints[-1])
    np.testing.assert_array_equal(out.joints[0], joints[0])
    np.testing.assert_array_equal(out.world_rot[-1], rot[-1])
    # Bones keep their lengths; the pelvis and upper body do not move; heights stay.
    for a, b in ((1, 4), (4, 7), (2, 5), (5, 8), (7, 10), (8, 11)):
        np.testing.assert_allclose(np.linalg.norm(out.joints[:, b] - out.joints[:, a], axis=-1),
                                   np.linalg.norm(joints[:, b] - joints[:, a], axis=-1), atol=1e-9)
    np.testing.assert_array_equal(out.joints[:, [0, 1, 2, 3, 15]], joints[:, [0, 1, 2, 3, 15]])
    np.testing.assert_allclose(out.joints[:, [10, 11], 2], joints[:, [10, 11], 2], atol=0.02)


@needs_mocap
def test_pin_feet_rotations_agree_with_forward_kinematics():
    """On a real CMU clip with artificial sliding (the root shaken back and forth), the
    new thigh and shin rotations put the knee and ankle where the IK says."""
    from core.factory.mocap import cmu
    from core.factory.mocap.cached_set import default_mocap_dir
    from nifty_blender import foot_cleanup as fc

    info = cmu.ClipInfo("sit/13_01.bvh", "13_01", "13", "sit", "")
    motion = cmu.load_cmu_clip(default_mocap_dir(), info).motion.slice(0, 150)
    pos, rot = motion.forward_kinematics()
    t = np.arange(len(pos))
    wobble = 0.04 * np.sin(2 * np.pi * t / 20)[:, None] * np.array([1.0, 0.5, 0.0])
    pos = pos + wobble[:, None]
    out = fc.pin_feet(pos, rot, 30.0)
    offsets = motion.skeleton.offsets
    for hip, knee, ankle, _ in fc.LEGS:
        knee_fk = out.joints[:, hip] + np.einsum("fij,j->fi", out.world_rot[:, hip], offsets[knee])
        ankle_fk = out.joints[:, knee] + np.einsum("fij,j->fi", out.world_rot[:, knee], offsets[ankle])
        np.testing.assert_allclose(knee_fk, out.joints[:, knee], atol=1e-6)
        np.testing.assert_allclose(ankle_fk, out.joints[:, ankle], atol=1e-6)
    contacts = out.contacts
    assert contacts.any()
    slide_before = fc.planted_slide_cm_per_frame(pos, contacts, 30)
    assert fc.planted_slide_cm_per_frame(out.joints, contacts, 30) < 0.5 * slide_before
    np.testing.assert_array_equal(out.world_rot[-1], rot[-1])


def _toe_slide_cm(rig, first, last):
    """Mean horizontal slide (cm/frame) of the keyed toes while they are low and slow."""
    from nifty_blender import foot_cleanup as fc

    heads = [world_heads(rig, f) for f in range(first, last + 1)]
    joints = np.zeros((len(heads), 22, 3))
    for j, name in enumerate(("left_foot", "right_foot", "left_ankle", "right_ankle")):
        joints[:, (10, 11, 7, 8)[j]] = [h[name] for h in heads]
    contacts = fc.foot_contacts(joints, 30.0)
    return fc.planted_slide_cm_per_frame(joints, contacts, 30.0), heads[-1], heads[0]


@needs_mocap
def test_generate_sit_with_and_without_clean_up_feet_ends_in_the_same_pose():
    from nifty_blender import runtime
    from nifty_blender.job import gather_inputs

    fresh_scene()
    rig, _, s = _setup(candidates=1)
    s.clean_up_feet = False
    assert gather_inputs(bpy.context, s, "sit").clean_up_feet is False
    s.clean_up_feet = True
    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
    job = runtime.state().last_job
    assert job.inputs.clean_up_feet is True
    cleaned = rig.animation_data.action
    first, last = (int(x) for x in cleaned.frame_range)
    slide_clean, end_clean, start_clean = _toe_slide_cm(rig, first, last)
    job.inputs.clean_up_feet = False  # the same candidate keyed without the clean-up
    plain, _ = job.apply(bpy.context)
    assert rig.animation_data.action == plain != cleaned
    slide_plain, end_plain, start_plain = _toe_slide_cm(rig, first, last)
    for bone in end_plain:
        np.testing.assert_allclose(end_clean[bone], end_plain[bone], atol=1e-5, err_msg=bone)
        np.testing.assert_allclose(start_clean[bone], start_plain[bone], atol=1e-5, err_msg=bone)
    assert slide_clean <= slide_plain, (slide_clean, slide_plain)
    print(f"keyed toe slide: {slide_plain:.3f} -> {slide_clean:.3f} cm/frame")
