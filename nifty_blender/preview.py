"""The viewport preview of a generation's candidates, and its live regeneration.

After a generation the candidates' joint positions are kept in the registered runtime
state (:mod:`nifty_blender.runtime`; never in the scene, so nothing is saved with the
file, undone or leaked into another file: :func:`clear` runs on file load and on
unregister), and drawn by a ``SpaceView3D`` POST_VIEW handler with the ``gpu`` module.
What is drawn (:class:`~nifty_blender.preview_lines.PreviewData` and its line geometry)
is built by the pure numpy functions of :mod:`nifty_blender.preview_lines`; the draw
callback only turns those arrays into batches, and does nothing in background mode
(``bpy.app.background``: no GPU context there).

Live regeneration: when a sampling setting changes (guidance, CFG, steps, candidates,
seed), :func:`schedule_regenerate` (re)starts a ``runtime.REGEN_DELAY_S`` pause; a
``bpy.app.timers`` timer then regenerates the preview with the same target, character
and seed, through the same job runner as Generate (:func:`nifty_blender.job.new_job`,
:meth:`~nifty_blender.job.GenerationJob.step_for`: a few sampler steps per tick). It only
refreshes the preview: nothing is keyed. :func:`tick` is that timer's body with an
explicit clock, so tests drive it directly.

Progressive (issue 18): where the panel asks for ``runtime.PREVIEW_COARSE_FROM`` steps or
more, a regeneration first runs a coarse pass (``runtime.PREVIEW_COARSE_STEPS`` sampler
steps, the rest of the settings the panel's) and shows it, then the panel's own steps
refine it (with fewer steps one pass is as quick as the coarse one: the scene, ranking
and recovery cost the same); a further change drops whichever
pass is running and restarts the pause (cancel and restart).
"""

from __future__ import annotations

import bpy
import numpy as np

from . import runtime
from .core_access import input_error, is_user_error
from .joints import PARENTS
from .preview_lines import DrawItem, PreviewData, candidate_joints, draw_items
from .runtime import PREVIEW_COARSE_FROM, PREVIEW_COARSE_STEPS, REGEN_DELAY_S

# (The job runner, nifty_blender.job, is imported on first use: registering stays light.)

# --------------------------------------------------------------------------------------
# The previewed data (in the runtime state)


def get() -> PreviewData | None:
    state = runtime.state()
    return state.preview if state is not None else None


def message() -> str:
    """The last regeneration's problem or state, for the panel ('' when none)."""
    state = runtime.state()
    return state.preview_message if state is not None else ""


def current_job():
    data = get()
    return data.job if data is not None else None


def set_data(data: PreviewData) -> None:
    state = runtime.state()
    state.preview = data
    state.preview_items = None
    state.preview_message = ""
    tag_redraw()


def choose(index: int) -> None:
    """Highlight candidate ``index`` (raises IndexError when there is no such one)."""
    data = get()
    if data is None or not 0 <= index < data.num_candidates:
        raise IndexError(index)
    data.chosen = int(index)
    runtime.state().preview_items = None
    tag_redraw()


def clear() -> None:
    """Forget the preview and any pending or running regeneration."""
    cancel_regenerate()
    state = runtime.state()
    if state is not None:
        state.preview = None
        state.preview_items = None
        state.preview_message = ""
    tag_redraw()


def tag_redraw() -> None:
    wm = getattr(bpy.context, "window_manager", None)
    for window in getattr(wm, "windows", ()):
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


# --------------------------------------------------------------------------------------
# Drawing (the only part that needs a GPU)


def draw_callback() -> None:
    """The POST_VIEW handler: batches of the cached draw items. Skipped headless."""
    state = runtime.state()
    if bpy.app.background or state is None or state.preview is None:
        return
    if state.preview_items is None:
        state.preview_items = draw_items(state.preview)
    import gpu
    from gpu_extras.batch import batch_for_shader

    draw_lines(state.preview_items, gpu, batch_for_shader)


def draw_lines(items: list[DrawItem], gpu, batch_for_shader) -> None:
    """Draw line lists with the polyline shader (``gpu`` and ``batch_for_shader`` passed
    in, so a test can check the calls without a GPU)."""
    shader = gpu.shader.from_builtin("POLYLINE_UNIFORM_COLOR")
    gpu.state.blend_set("ALPHA")
    gpu.state.depth_test_set("LESS_EQUAL")
    try:
        _, _, width, height = gpu.state.viewport_get()
        shader.bind()
        shader.uniform_float("viewportSize", (float(width), float(height)))
        for item in items:
            batch = batch_for_shader(shader, "LINES", {"pos": item.vertices})
            shader.uniform_float("color", item.color)
            shader.uniform_float("lineWidth", item.width)
            batch.draw(shader)
    finally:
        gpu.state.depth_test_set("NONE")
        gpu.state.blend_set("NONE")


@bpy.app.handlers.persistent
def _on_load_pre(*_args) -> None:
    # A preview belongs to the file it was made in: loading another one drops it.
    clear()


def register() -> None:
    """Add the draw handler and the load_pre clean-up (after ``runtime.register()``)."""
    state = runtime.state()
    if state.draw_handle is None:
        state.draw_handle = bpy.types.SpaceView3D.draw_handler_add(draw_callback, (), "WINDOW", "POST_VIEW")
    if _on_load_pre not in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.append(_on_load_pre)


def unregister() -> None:
    """Drop the preview, its timer and handlers (before ``runtime.unregister()``)."""
    clear()
    if _on_load_pre in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.remove(_on_load_pre)
    state = runtime.state()
    if state is not None and state.draw_handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(state.draw_handle, "WINDOW")
        state.draw_handle = None


def is_registered() -> bool:
    state = runtime.state()
    return state is not None and state.draw_handle is not None


# --------------------------------------------------------------------------------------
# Building the preview from a finished generation


def data_from_job(context, job, chosen: int | None = None) -> PreviewData:
    """The preview of a finished GenerationJob (its candidates, scores, target arrow)."""
    from .scene_read import front_arrow

    result = job.result
    i = job.inputs
    target = bpy.data.objects.get(i.target_name)
    arrow = front_arrow(target, context.scene.nifty.object_front, i.start_xy) if target is not None else None
    best = int(result.best)
    return PreviewData(
        action=i.action, target_name=i.target_name, armature_name=i.armature_name,
        joints=candidate_joints(result), parents=PARENTS,
        scores=np.asarray(result.scores, dtype=np.float64), best=best,
        chosen=best if chosen is None else int(chosen), seed=int(i.seed), arrow=arrow, job=job,
    )


def show_job(context, job, chosen: int | None = None) -> PreviewData:
    data = data_from_job(context, job, chosen)
    set_data(data)
    return data


# --------------------------------------------------------------------------------------
# Live regeneration


def is_scheduled() -> bool:
    state = runtime.state()
    return state is not None and (state.debounce.due is not None or state.regenerating is not None)


def on_setting_changed(settings, context) -> None:
    """Update callback of the sampling properties: regenerate the preview after a pause,
    if there is one to regenerate and Auto Preview is on."""
    if get() is None or not getattr(settings, "auto_preview", False):
        return
    schedule_regenerate()


def schedule_regenerate() -> None:
    """(Re)start the pause; a regeneration already running is dropped (it is stale)."""
    _drop_running()
    runtime.state().debounce.poke()
    if not bpy.app.timers.is_registered(_timer):
        bpy.app.timers.register(_timer, first_interval=REGEN_DELAY_S)


def cancel_regenerate() -> None:
    state = runtime.state()
    if state is not None:
        state.debounce.cancel()
    _drop_running()
    if bpy.app.timers.is_registered(_timer):
        bpy.app.timers.unregister(_timer)


def _drop_running() -> None:
    state = runtime.state()
    job = state.regenerating if state is not None else None
    if state is not None:
        state.regenerating = None
        state.refine_next = False
    if job is not None:
        job.cancel()


def _timer():
    return tick(bpy.context)


def tick(context, now: float | None = None, budget_s: float | None = None) -> float | None:
    """One timer call: wait out the pause, then start the regeneration and step it for
    ``budget_s`` (default: the job runner's TICK_BUDGET_S). Returns the seconds until the
    next call, or None when finished (or nothing to do). ``now``: the clock reading to
    use (tests pass one)."""
    from .job import TICK_BUDGET_S, TICK_INTERVAL_S

    budget_s = TICK_BUDGET_S if budget_s is None else budget_s
    state = runtime.state()
    if state is None:
        return None
    if state.preview is None:
        state.debounce.cancel()
        _drop_running()
        return None
    remaining = state.debounce.remaining(now)
    if remaining is not None and remaining > 0:
        return remaining
    wm = getattr(getattr(context, "window_manager", None), "nifty", None)
    if wm is not None and wm.running and state.regenerating is None:
        return REGEN_DELAY_S  # a Generate is running: preview once it is done
    try:
        if state.regenerating is None:
            if remaining is None:
                return None
            state.debounce.cancel()
            job = _regeneration_job(context)
            coarse = _coarse(job)
            state.regenerating, state.refine_next = (coarse, True) if coarse is not None else (job, False)
            state.preview_message = "Regenerating preview..."
        job = state.regenerating
        more = job.step_for(budget_s)
    except Exception as exc:  # noqa: BLE001 - user errors end up in the panel
        state.regenerating = None
        state.refine_next = False
        if not is_user_error(exc):
            raise
        state.preview_message = f"Preview not regenerated: {exc}"
        tag_redraw()
        return None
    if more:
        return TICK_INTERVAL_S
    state.regenerating = None
    show_job(context, job)
    if state.refine_next:  # the coarse pass is shown: now the panel's steps
        state.refine_next = False
        state.regenerating = _full_job(job)
        state.preview_message = "Refining preview..."
        return TICK_INTERVAL_S
    return None


def regenerate_now(context) -> PreviewData | None:
    """Run a scheduled regeneration to the end, now (tests; scripts)."""
    state = runtime.state()
    if state.debounce.due is not None:
        state.debounce.due = -float("inf")
    while tick(context, budget_s=float("inf")) is not None:
        pass
    if bpy.app.timers.is_registered(_timer):
        bpy.app.timers.unregister(_timer)
    return get()


def _coarse(job):
    """The coarse first pass of ``job`` (its inputs with PREVIEW_COARSE_STEPS steps), or
    None where the panel asks for fewer than PREVIEW_COARSE_FROM steps. The full job is
    kept on it."""
    if job.inputs.steps is None or job.inputs.steps < max(PREVIEW_COARSE_FROM, PREVIEW_COARSE_STEPS + 1):
        return None
    from dataclasses import replace

    coarse = type(job)(replace(job.inputs, steps=PREVIEW_COARSE_STEPS), job._generator)
    coarse.full = job
    return coarse


def _full_job(coarse):
    return coarse.full


def _regeneration_job(context):
    """A GenerationJob for the preview's action, target and character with the current
    settings (seed included); raises the user errors of the job's inputs."""
    data = get()
    target = bpy.data.objects.get(data.target_name)
    armature = bpy.data.objects.get(data.armature_name)
    if target is None or armature is None:
        missing = data.target_name if target is None else data.armature_name
        raise input_error(f"'{missing}' is gone: generate again to preview")
    from .job import new_job

    return new_job(context, data.action, target=target, armature=armature)
