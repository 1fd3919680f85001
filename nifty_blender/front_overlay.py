"""The target's front, shown before Generate: an arrow in the viewport (drawn while no
preview is shown; the preview draws its own) and a line in the panel saying which way
Auto found and why. Auto's answer comes from core's own estimate (``core.objects.front``
through ``scene_read.auto_front``), so the arrow is the front the generator will use."""

from __future__ import annotations

import bpy

from . import runtime
from .preview_lines import COLOR_ARROW, WIDTH_ARROW, DrawItem, arrow_segments
from .scene_read import AUTO_REASONS, auto_front, default_armature, default_target, front_arrow, start_from_empty

_HANDLE: list = [None]


def character_xy(context, settings):
    """Where the character starts (world xy), as Generate reads it, or None."""
    if getattr(settings, "start_mode", "CHARACTER") == "EMPTY" and settings.start_empty is not None:
        return start_from_empty(settings.start_empty)[0]
    arm = default_armature(context, settings)
    if arm is None:
        return None
    return tuple(arm.matrix_world.translation[:2])


def front_label(context) -> str | None:
    """The panel's line for an Auto front ("Auto: away from its back"), None otherwise."""
    s = context.scene.nifty
    target = default_target(context, s)
    if s.object_front != "AUTO" or target is None or target.type != "MESH":
        return None
    try:
        found = auto_front(target, character_xy(context, s))
    except Exception as exc:  # a mesh Generate would refuse: the panel says so, Generate explains
        from .core_access import is_user_error

        if is_user_error(exc):
            return "Auto: no front (see Generate)"
        raise
    if found is None:
        return "Auto: no faces to read a front from"
    return f"Auto: {AUTO_REASONS.get(found[1], found[1])}"


def front_items(context) -> list[DrawItem]:
    s = context.scene.nifty
    if not getattr(s, "show_front", True):
        return []
    target = default_target(context, s)
    arrow = front_arrow(target, s.object_front, character_xy(context, s)) if target is not None else None
    if arrow is None:
        return []
    segments = arrow_segments(*arrow)
    return [DrawItem(segments, COLOR_ARROW, WIDTH_ARROW)] if len(segments) else []


def draw_callback() -> None:
    """POST_VIEW: the front arrow while no preview is shown. Skipped headless."""
    state = runtime.state()
    if bpy.app.background or state is None or state.preview is not None:
        return
    try:
        items = front_items(bpy.context)
    except Exception:  # never let a drawing error spam the console on every redraw
        return
    if items:
        import gpu
        from gpu_extras.batch import batch_for_shader

        from .preview import draw_lines

        draw_lines(items, gpu, batch_for_shader)


def register() -> None:
    if _HANDLE[0] is None:
        _HANDLE[0] = bpy.types.SpaceView3D.draw_handler_add(draw_callback, (), "WINDOW", "POST_VIEW")


def unregister() -> None:
    if _HANDLE[0] is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_HANDLE[0], "WINDOW")
        _HANDLE[0] = None
