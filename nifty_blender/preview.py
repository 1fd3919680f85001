"""The viewport preview of a generation's candidates, and its live regeneration.

After a generation the candidates' joint positions are kept here, in a module-level
store (never in the scene, so nothing is saved with the file, undone or leaked into
another file: :func:`clear` runs on file load and on unregister), and drawn by a
``SpaceView3D`` POST_VIEW handler with the ``gpu`` module: ghost skeletons every
:data:`GHOST_EVERY` frames plus the last frame, each candidate's root path on the
floor, the chosen candidate highlighted, and the target's front as an arrow.

The geometry (line vertex arrays) is built by the pure numpy functions below, so it is
tested without a GPU; the draw callback only turns those arrays into batches, and does
nothing in background mode (``bpy.app.background``: no GPU context there).

Live regeneration: when a sampling setting changes (guidance, CFG, steps, candidates,
seed), :func:`schedule_regenerate` (re)starts a :data:`REGEN_DELAY_S` pause; a
``bpy.app.timers`` timer then regenerates the preview with the same target, character
and seed, a few sampler steps per tick (the Pose Library's rule: long work in timer
ticks, never a thread touching bpy). It only refreshes the preview: nothing is keyed.
:func:`tick` is that timer's body with an explicit clock, so tests drive it directly.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import bpy
import numpy as np

GHOST_EVERY = 30          # frames between ghost skeletons (1 s at 30 fps)
REGEN_DELAY_S = 0.8       # pause after the last change before regenerating
TICK_BUDGET_S = 0.08      # sampler work per timer tick (keeps the UI responsive)
TICK_INTERVAL_S = 0.02

# RGBA and line widths (pixels): the chosen candidate stands out, the others recede.
COLOR_CHOSEN = (1.0, 0.55, 0.1, 0.95)
COLOR_OTHER = (0.55, 0.7, 0.95, 0.35)
COLOR_ARROW = (0.2, 0.9, 0.3, 0.95)
WIDTH_CHOSEN, WIDTH_OTHER, WIDTH_ARROW = 3.0, 1.5, 4.0
PATH_LIFT_M = 0.005       # the root path floats this far above the lowest foot (no z-fighting)


# --------------------------------------------------------------------------------------
# The store


@dataclass
class PreviewData:
    """One generation's candidates, as drawn. joints (C, F, 22, 3) float32 world metres;
    scores (C,) lower is better; chosen: the highlighted candidate."""

    action: str
    target_name: str
    armature_name: str
    joints: np.ndarray
    parents: tuple[int, ...]
    scores: np.ndarray
    best: int
    chosen: int
    seed: int
    arrow: tuple[np.ndarray, np.ndarray] | None = None
    job: object = field(default=None, repr=False)  # the GenerationJob (Apply Candidate keys from it)

    @property
    def num_candidates(self) -> int:
        return int(self.joints.shape[0])


@dataclass
class _Store:
    data: PreviewData | None = None
    message: str = ""              # the last regeneration's problem or state, for the panel
    items: list | None = None      # cached draw_items(data)


STORE = _Store()


def get() -> PreviewData | None:
    return STORE.data


def current_job():
    return STORE.data.job if STORE.data is not None else None


def set_data(data: PreviewData) -> None:
    STORE.data = data
    STORE.items = None
    STORE.message = ""
    tag_redraw()


def choose(index: int) -> None:
    """Highlight candidate ``index`` (raises IndexError when there is no such one)."""
    data = STORE.data
    if data is None or not 0 <= index < data.num_candidates:
        raise IndexError(index)
    data.chosen = int(index)
    STORE.items = None
    tag_redraw()


def clear() -> None:
    """Forget the preview and any pending or running regeneration."""
    cancel_regenerate()
    STORE.data = None
    STORE.items = None
    STORE.message = ""
    tag_redraw()


def tag_redraw() -> None:
    wm = getattr(bpy.context, "window_manager", None)
    for window in getattr(wm, "windows", ()):
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


# --------------------------------------------------------------------------------------
# Geometry (numpy only)


def ghost_frames(num_frames: int, every: int = GHOST_EVERY) -> np.ndarray:
    """(G,) frame indices of the ghost skeletons: 0, every, 2 every, ... and the last."""
    if num_frames <= 0:
        return np.zeros(0, dtype=np.int64)
    frames = np.arange(0, num_frames, max(1, int(every)))
    if frames[-1] != num_frames - 1:
        frames = np.append(frames, num_frames - 1)
    return frames


def bone_segments(poses: np.ndarray, parents) -> np.ndarray:
    """Line-list vertices of skeletons: poses (..., J, 3) -> (N * B * 2, 3) float32, each
    bone (parent -> joint, B = joints with a parent) as two consecutive vertices."""
    poses = np.asarray(poses, dtype=np.float32)
    parents = np.asarray(parents)
    child = np.flatnonzero(parents >= 0)
    flat = poses.reshape(-1, poses.shape[-2], 3)
    seg = np.stack([flat[:, parents[child]], flat[:, child]], axis=2)  # (N, B, 2, 3)
    return seg.reshape(-1, 3)


def polyline_segments(points: np.ndarray) -> np.ndarray:
    """(P, 3) points -> (2 (P - 1), 3) float32 line-list vertices of the polyline."""
    points = np.asarray(points, dtype=np.float32)
    if len(points) < 2:
        return np.zeros((0, 3), dtype=np.float32)
    return np.stack([points[:-1], points[1:]], axis=1).reshape(-1, 3)


def root_path(joints: np.ndarray) -> np.ndarray:
    """(F, 22, 3) joints -> (F, 3) the pelvis path on the floor (at the motion's lowest
    joint, lifted a little)."""
    joints = np.asarray(joints, dtype=np.float32)
    path = joints[:, 0].copy()
    path[:, 2] = joints[..., 2].min() + PATH_LIFT_M
    return path


def arrow_segments(start, end, head: float = 0.15) -> np.ndarray:
    """(6, 3) float32 line-list vertices of an arrow: the shaft and two barbs, in the
    horizontal plane."""
    start = np.asarray(start, dtype=np.float32)
    end = np.asarray(end, dtype=np.float32)
    d = end - start
    d[2] = 0.0
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        return np.zeros((0, 3), dtype=np.float32)
    d /= n
    side = np.array([-d[1], d[0], 0.0], dtype=np.float32)
    size = min(head, 0.5 * n)
    barbs = [end - size * (d + 0.6 * side), end - size * (d - 0.6 * side)]
    return np.array([start, end, end, barbs[0], end, barbs[1]], dtype=np.float32)


@dataclass(frozen=True)
class DrawItem:
    vertices: np.ndarray   # (2 N, 3) float32 line list
    color: tuple
    width: float


def draw_items(data: PreviewData, every: int = GHOST_EVERY) -> list[DrawItem]:
    """Everything the viewport draws for ``data``: per candidate its ghosts and root
    path (the chosen one last, on top), then the front arrow."""
    items = []
    order = [c for c in range(data.num_candidates) if c != data.chosen] + [data.chosen]
    for c in order:
        joints = data.joints[c]
        color, width = (COLOR_CHOSEN, WIDTH_CHOSEN) if c == data.chosen else (COLOR_OTHER, WIDTH_OTHER)
        ghosts = bone_segments(joints[ghost_frames(len(joints), every)], data.parents)
        items.append(DrawItem(ghosts, color, width))
        items.append(DrawItem(polyline_segments(root_path(joints)), color, width))
    if data.arrow is not None:
        arrow = arrow_segments(*data.arrow)
        if len(arrow):
            items.append(DrawItem(arrow, COLOR_ARROW, WIDTH_ARROW))
    return [i for i in items if len(i.vertices)]


# --------------------------------------------------------------------------------------
# Drawing (the only part that needs a GPU)

_HANDLE: list = [None]


def draw_callback() -> None:
    """The POST_VIEW handler: batches of the cached draw items. Skipped headless."""
    if bpy.app.background or STORE.data is None:
        return
    if STORE.items is None:
        STORE.items = draw_items(STORE.data)
    import gpu
    from gpu_extras.batch import batch_for_shader

    draw_lines(STORE.items, gpu, batch_for_shader)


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
    if _HANDLE[0] is None:
        _HANDLE[0] = bpy.types.SpaceView3D.draw_handler_add(draw_callback, (), "WINDOW", "POST_VIEW")
    if _on_load_pre not in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.append(_on_load_pre)


def unregister() -> None:
    clear()
    if _on_load_pre in bpy.app.handlers.load_pre:
        bpy.app.handlers.load_pre.remove(_on_load_pre)
    if _HANDLE[0] is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_HANDLE[0], "WINDOW")
        _HANDLE[0] = None


def is_registered() -> bool:
    return _HANDLE[0] is not None


# --------------------------------------------------------------------------------------
# Building the preview from a finished generation


def data_from_job(context, job, chosen: int | None = None) -> PreviewData:
    """The preview of a finished GenerationJob (its candidates, scores, target arrow)."""
    from . import bridge

    result = job.result
    i = job.inputs
    target = bpy.data.objects.get(i.target_name)
    arrow = bridge.front_arrow(target, context.scene.nifty.object_front) if target is not None else None
    best = int(result.best)
    return PreviewData(
        action=i.action, target_name=i.target_name, armature_name=i.armature_name,
        joints=bridge.candidate_joints(result), parents=bridge.skeleton_parents(),
        scores=np.asarray(result.scores, dtype=np.float64), best=best,
        chosen=best if chosen is None else int(chosen), seed=int(i.seed), arrow=arrow, job=job,
    )


def show_job(context, job, chosen: int | None = None) -> PreviewData:
    data = data_from_job(context, job, chosen)
    set_data(data)
    return data


# --------------------------------------------------------------------------------------
# Live regeneration


class Debouncer:
    """A restartable pause: :meth:`poke` (re)starts it, :meth:`remaining` says how long
    is left (None when not pending). The clock is injectable for tests."""

    def __init__(self, delay: float, clock=time.monotonic):
        self.delay = float(delay)
        self.clock = clock
        self.due: float | None = None

    def poke(self) -> None:
        self.due = self.clock() + self.delay

    def remaining(self, now: float | None = None) -> float | None:
        if self.due is None:
            return None
        return self.due - (self.clock() if now is None else now)

    def cancel(self) -> None:
        self.due = None


DEBOUNCE = Debouncer(REGEN_DELAY_S)
_RUNNING: list = [None]   # the regeneration job being stepped by the timer


def is_scheduled() -> bool:
    return DEBOUNCE.due is not None or _RUNNING[0] is not None


def on_setting_changed(settings, context) -> None:
    """Update callback of the sampling properties: regenerate the preview after a pause,
    if there is one to regenerate and Auto Preview is on."""
    if STORE.data is None or not getattr(settings, "auto_preview", False):
        return
    schedule_regenerate()


def schedule_regenerate() -> None:
    """(Re)start the pause; a regeneration already running is dropped (it is stale)."""
    _drop_running()
    DEBOUNCE.poke()
    if not bpy.app.timers.is_registered(_timer):
        bpy.app.timers.register(_timer, first_interval=REGEN_DELAY_S)


def cancel_regenerate() -> None:
    DEBOUNCE.cancel()
    _drop_running()
    if bpy.app.timers.is_registered(_timer):
        bpy.app.timers.unregister(_timer)


def _drop_running() -> None:
    job = _RUNNING[0]
    _RUNNING[0] = None
    if job is not None:
        job.cancel()


def _timer():
    return tick(bpy.context)


def tick(context, now: float | None = None, budget_s: float = TICK_BUDGET_S) -> float | None:
    """One timer call: wait out the pause, then start the regeneration and step it for
    ``budget_s``. Returns the seconds until the next call, or None when finished (or
    nothing to do). ``now``: the clock reading to use (tests pass one)."""
    if STORE.data is None:
        DEBOUNCE.cancel()
        _drop_running()
        return None
    remaining = DEBOUNCE.remaining(now)
    if remaining is not None and remaining > 0:
        return remaining
    wm = getattr(getattr(context, "window_manager", None), "nifty", None)
    if wm is not None and wm.running and _RUNNING[0] is None:
        return REGEN_DELAY_S  # a Generate is running: preview once it is done
    from . import bridge

    try:
        if _RUNNING[0] is None:
            if remaining is None:
                return None
            DEBOUNCE.cancel()
            _RUNNING[0] = _regeneration_job(context)
            STORE.message = "Regenerating preview..."
        job = _RUNNING[0]
        deadline = time.perf_counter() + budget_s
        more = True
        while more and time.perf_counter() < deadline:
            more = job.step()
    except Exception as exc:  # noqa: BLE001 - user errors end up in the panel
        _RUNNING[0] = None
        if not bridge.is_user_error(exc):
            raise
        STORE.message = f"Preview not regenerated: {exc}"
        tag_redraw()
        return None
    if more:
        return TICK_INTERVAL_S
    _RUNNING[0] = None
    show_job(context, job)
    return None


def regenerate_now(context) -> PreviewData | None:
    """Run a scheduled regeneration to the end, now (tests; scripts)."""
    if DEBOUNCE.due is not None:
        DEBOUNCE.due = -float("inf")
    while tick(context, budget_s=float("inf")) is not None:
        pass
    if bpy.app.timers.is_registered(_timer):
        bpy.app.timers.unregister(_timer)
    return STORE.data


def _regeneration_job(context):
    """A GenerationJob for the preview's action, target and character with the current
    settings (seed included); raises the bridge's user errors."""
    from . import bridge, retarget
    from .preferences import get_preferences

    data = STORE.data
    target = bpy.data.objects.get(data.target_name)
    armature = bpy.data.objects.get(data.armature_name)
    if target is None or armature is None:
        missing = data.target_name if target is None else data.armature_name
        raise bridge.input_error(f"'{missing}' is gone: generate again to preview")
    prefs = get_preferences(context)
    retarget.set_user_map_dir(prefs.bone_map_dir)
    inputs = bridge.gather_inputs(context, context.scene.nifty, data.action, target=target, armature=armature,
                                  prefs=prefs.as_dict())
    return bridge.GenerationJob(inputs)
