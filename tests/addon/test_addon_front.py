"""The front Auto will use, shown before Generate: the panel says which way and why, the
viewport arrow points that way, and it is the front the generation then uses."""

from __future__ import annotations

import math

import numpy as np
import panel_recording
import pytest
import test_addon_helpers
from test_addon_helpers import add_chair, bpy, bpy_exit_guard, fresh_scene  # noqa: F401


def _arrow_direction(context) -> np.ndarray:
    from nifty_blender.front_overlay import front_items

    (item,) = front_items(context)
    shaft = np.asarray(item.vertices[1], dtype=np.float64) - np.asarray(item.vertices[0], dtype=np.float64)
    return shaft[:2] / np.linalg.norm(shaft[:2])


@pytest.fixture
def real_generator():
    test_addon_helpers.USE_STANDIN[0] = False
    yield
    test_addon_helpers.USE_STANDIN[0] = True


def test_the_auto_front_is_shown_before_generate_and_is_the_one_used(real_generator):
    fresh_scene()
    bpy.ops.nifty.add_character()
    rig = bpy.context.object
    # a chair at (0, 2) turned to face +x (its local +Y front turned by -90 degrees), the
    # character at the origin: the back decides, not where the character stands
    obj, _ = add_chair((0.0, 2.0, 0.0), -math.pi / 2)
    s = bpy.context.scene.nifty
    s.target, s.character, s.object_front, s.candidates = obj, rig, "AUTO", 2
    bpy.context.view_layer.update()
    np.testing.assert_allclose(_arrow_direction(bpy.context), [1.0, 0.0], atol=1e-6)
    shown = panel_recording.texts(dict((r.idname, r) for r in panel_recording.record_panels(bpy.context))
                                  ["NIFTY_PT_main"].layout)
    assert "Auto: away from its back" in shown and "Show Front" in shown
    # the generation uses that front
    from nifty_blender import runtime

    assert bpy.ops.nifty.generate_sit() == {"FINISHED"}
    result = runtime.state().last_job.result
    np.testing.assert_allclose(result.world_from_objects[result.best][:2, 1], [1.0, 0.0], atol=1e-6)
    # a stool has no back: Auto faces the character, and the arrow follows it when it moves
    stool, _ = add_chair((0.0, 2.0, 0.0), 0.3, kind="stool_low_round")
    s.target = stool
    rig.location = (3.0, 2.0, 0.0)
    bpy.context.view_layer.update()
    assert _arrow_direction(bpy.context)[0] > 0.9
    # off: no arrow; an explicit front draws its axis
    s.show_front = False
    from nifty_blender.front_overlay import front_items

    assert front_items(bpy.context) == []
    s.show_front, s.target, s.object_front = True, obj, "NEG_Y"
    np.testing.assert_allclose(_arrow_direction(bpy.context), [-1.0, 0.0], atol=1e-6)
