"""The viewport preview (bpy 4.5 wheel, headless): the pure geometry of ghosts, paths and
the front arrow (nifty_blender.preview_lines); the draw handler registered (drawing skipped: no GPU in background
mode); candidates listed, picked and applied; Clear Preview; the debounced live
regeneration (driven through preview.tick with an explicit clock), which keys nothing;
clean-up on file load and unregister.

Also the keying clean-up "Clean Up Feet" (core.generate.feet, tested on its own in
tests/runtime/test_feet.py): keyed with it, the planted toes slide less, the soles stay
on the floor, and the body above the legs is keyed as without it.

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


def _toe_slide_cm(rig, first, last):
    """Mean horizontal slide (cm/frame) of the keyed toes while they are low and slow
    (the toe joint within 5 cm of its own low level, under 0.6 m/s)."""
    from core.generate.feet import horizontal_speed, planted_mask, planted_slide_cm_per_frame

    heads = [world_heads(rig, f) for f in range(first, last + 1)]
    joints = np.zeros((len(heads), 22, 3))
    for j, name in enumerate(("left_foot", "right_foot", "left_ankle", "right_ankle")):
        joints[:, (10, 11, 7, 8)[j]] = [h[name] for h in heads]
    contacts = np.stack([planted_mask(joints[:, t, 2] - np.percentile(joints[:, t, 2], 5),
                                      horizontal_speed(joints[:, t], 30.0), 30.0) for t in (10, 11)], axis=1)
    return planted_slide_cm_per_frame(joints, contacts, 30.0), heads[-1], heads[0]


@needs_mocap
def test_generate_sit_with_and_without_clean_up_feet_keeps_the_body_and_moves_the_legs():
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
    legs = {f"{side}_{j}" for side in ("left", "right") for j in ("knee", "ankle", "foot")}
    # the body above the legs is as generated, save the seat's settling at the end: a
    # rigid vertical move onto the seat's top (core.generate.seat: up out of a seat it
    # sank into, down onto one it hovers over), within the pass's reach
    lift = end_clean["pelvis"][2] - end_plain["pelvis"][2]
    assert -0.15 - 1e-5 <= lift <= 0.40 + 1e-5
    for bone in end_plain:
        if bone not in legs:
            np.testing.assert_allclose(end_clean[bone], end_plain[bone] + [0.0, 0.0, lift], atol=1e-4, err_msg=bone)
            np.testing.assert_allclose(start_clean[bone], start_plain[bone], atol=1e-5, err_msg=bone)
    assert slide_clean <= slide_plain, (slide_clean, slide_plain)
    print(f"keyed toe slide: {slide_plain:.3f} -> {slide_clean:.3f} cm/frame")


@needs_mocap
def test_a_change_shows_a_coarse_preview_first_then_the_full_one():
    from nifty_blender import preview, runtime

    fresh_scene()
    _, _, s = _setup(candidates=2)
    s.steps = runtime.PREVIEW_COARSE_FROM
    bpy.ops.nifty.preview_sit()
    old = preview.get()
    s.seed = 3
    now = runtime.state().debounce.due + 0.01
    shown = []
    while preview.tick(bpy.context, now=now, budget_s=10.0) is not None:
        if preview.get() is not old and (not shown or preview.get() is not shown[-1]):
            shown.append(preview.get())
    if preview.get() is not (shown[-1] if shown else old):
        shown.append(preview.get())
    assert [d.job.inputs.steps for d in shown] == [runtime.PREVIEW_COARSE_STEPS, runtime.PREVIEW_COARSE_FROM]
    assert all(d.seed == 3 for d in shown) and not preview.is_scheduled()
    # a change while the coarse pass runs drops it and restarts the pause
    s.seed = 5
    due = runtime.state().debounce.due
    preview.tick(bpy.context, now=due + 0.01, budget_s=0.0)
    assert runtime.state().regenerating is not None and runtime.state().refine_next
    s.seed = 6
    assert runtime.state().regenerating is None and not runtime.state().refine_next
    assert preview.regenerate_now(bpy.context).seed == 6
    # no coarse pass where the panel asks for fewer steps than PREVIEW_COARSE_FROM
    s.steps = runtime.PREVIEW_COARSE_FROM - 1
    data = preview.regenerate_now(bpy.context)
    assert data.job.inputs.steps == runtime.PREVIEW_COARSE_FROM - 1
