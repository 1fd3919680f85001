"""Generate Sit / Lift through the add-on with the REAL generator (core.diffusion and
its trained weights), when the weights are present: a new Action of the requested
length, feet on the floor at the start, the motion ending near the object."""

from __future__ import annotations

import math

import numpy as np
import pytest
import test_addon_helpers
from test_addon_helpers import (REPO, add_chair, bpy, bpy_exit_guard, character_facing, fresh_scene,  # noqa: F401
                                world_heads)

FEET = ("left_ankle", "right_ankle", "left_foot", "right_foot")
pytestmark = pytest.mark.skipif(
    not all((REPO / "core" / "weights" / a / "denoiser.pt").is_file() for a in ("sit", "lift")),
    reason="no trained weights in core/weights")


@pytest.fixture
def real_generator():
    """fresh_scene() leaves the add-on's generator at the product's (no stand-in)."""
    test_addon_helpers.USE_STANDIN[0] = False
    yield
    test_addon_helpers.USE_STANDIN[0] = True


@pytest.mark.parametrize("action,kind", [("sit", "chair"), ("lift", "box")])
def test_real_generator_keys_the_character(real_generator, action, kind):
    rig, obj = character_facing(kind, (0.0, 1.5, 0.0))
    bpy.context.scene.nifty.candidates = 4
    op = bpy.ops.nifty.generate_sit if action == "sit" else bpy.ops.nifty.generate_lift
    assert op() == {"FINISHED"}
    from nifty_blender import runtime

    assert runtime.state().last_job.generator == "nifty"  # the product's generator, not the stand-in
    a = rig.animation_data.action
    assert a.name == f"NIFTY {action.capitalize()} {obj.name}"
    first, last = (int(x) for x in a.frame_range)
    assert last - first + 1 == 150  # 5 s at the scene's 30 fps
    start, end = world_heads(rig, first), world_heads(rig, last)
    assert -0.01 < min(start[b][2] for b in FEET) < 0.06  # the foot joints stand on the sole, above the floor
    assert np.linalg.norm(end["pelvis"][:2] - np.array([0.0, 1.5])) < 1.0


def test_real_generator_lifts_a_box_from_a_table(real_generator):
    """A box standing 75 cm up (on a table, not modelled; the lift_raised weights): the
    lift ends with both wrists over the table's top at the box, the character's feet on
    the floor."""
    rig, box = character_facing("box", (0.0, 1.6, 0.75))
    assert bpy.ops.nifty.generate_lift() == {"FINISHED"}
    first, last = (int(x) for x in rig.animation_data.action.frame_range)
    start, end = world_heads(rig, first), world_heads(rig, last)
    assert -0.01 < min(start[b][2] for b in FEET) < 0.06
    assert all(0.0 < end[b][2] < 0.12 for b in ("left_ankle", "right_ankle"))   # standing on the floor
    lo = min((box.matrix_world @ v.co).z for v in box.data.vertices)
    assert lo == pytest.approx(0.75, abs=1e-4)
    for wrist in ("left_wrist", "right_wrist"):
        assert end[wrist][2] > lo + 0.02                       # over the table's top, not reaching under it
        assert np.linalg.norm(end[wrist][:2] - np.array([0.0, 1.6])) < 0.5


def test_real_generator_follows_the_duration(real_generator):
    """The real model makes 150 frames at 30 fps; Duration 7 s keys 210 frames ending in
    the same pose as the 5 s Action of the same seed."""
    ends = {}
    for seconds in (5.0, 7.0):
        fresh_scene()
        bpy.ops.nifty.add_character()
        rig = bpy.context.object
        obj, _ = add_chair((0.0, 1.5, 0.0), math.pi)
        s = bpy.context.scene.nifty
        s.target, s.character, s.object_front, s.candidates, s.duration = obj, rig, "POS_Y", 2, seconds
        assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
        first, last = (int(x) for x in rig.animation_data.action.frame_range)
        assert last - first + 1 == round(seconds * 30)
        ends[seconds] = world_heads(rig, last)["pelvis"]
    np.testing.assert_allclose(ends[7.0], ends[5.0], atol=1e-3)


def test_the_panels_steps_default_is_the_weights_default():
    """The panel's *Steps* at its default asks for each weights folder's own plan (None:
    the shipped sit and lift sample their distilled plan, a lift from a table its 4 DDIM
    steps); any other count overrides ``defaults.json``. A change of the shipped step
    count must change both (this fails until it does)."""
    import json

    from nifty_blender import job
    from nifty_blender.properties import NiftySceneSettings

    fresh_scene()   # the add-on registered: its settings' RNA holds the defaults
    panel = NiftySceneSettings.bl_rna.properties["steps"].default
    assert panel == job.DEFAULT_STEPS
    for action in ("sit", "lift"):
        shipped = json.loads((REPO / "core" / "weights" / action / "defaults.json").read_text())["steps"]
        assert panel == shipped, (action, panel, shipped)
    assert job.panel_steps(panel) is None and job.panel_steps(4) == 4 and job.panel_steps(2) == 2
    raised = json.loads((REPO / "core" / "weights" / "lift_raised" / "defaults.json").read_text())
    assert raised["steps"] == 4 and not raised.get("distilled")  # its own plan: no distilled denoiser (model card)
