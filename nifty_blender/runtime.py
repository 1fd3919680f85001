"""The add-on's state while it is registered: one :class:`RuntimeState`, created by
``register()`` and dropped by ``unregister()`` (so nothing survives a reload), never
saved in a file.

It holds what is neither scene data nor a setting: the last finished generation (whose
candidates Apply Candidate keys), the viewport preview's data and its live
regeneration, the draw handler, and the generator new jobs use (``None``: the product's,
core's sampler; the add-on's tests put their stand-in here, see tests/addon/addon_standin.py).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

REGEN_DELAY_S = 0.3       # pause after the last change before the preview regenerates (issue 18: was 0.8)
PREVIEW_COARSE_STEPS = 2  # the preview's first, coarse pass (then the panel's steps refine it) ...
PREVIEW_COARSE_FROM = 6   # ... where the panel asks for at least this many steps: measured (bench_addon),
                          # with the shipped 4 the coarse pass came no sooner than one full pass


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


@dataclass
class RuntimeState:
    last_job: object = None          # the last finished GenerationJob
    preview: object = None           # the previewed PreviewData (preview.py), or None
    preview_message: str = ""        # the last regeneration's problem or state, for the panel
    preview_items: list | None = None  # cached preview draw items of ``preview``
    debounce: Debouncer = field(default_factory=lambda: Debouncer(REGEN_DELAY_S))
    regenerating: object = None      # the regeneration job being stepped by the timer
    refine_next: bool = False        # the running regeneration is the coarse pass: the full one follows
    draw_handle: object = None       # the SpaceView3D draw handler
    generator: object = None         # the generator of new jobs (None: the product's)


_STATE: list = [None]  # the registered RuntimeState (Blender registration's one slot)


def register() -> RuntimeState:
    _STATE[0] = RuntimeState()
    return _STATE[0]


def unregister() -> None:
    _STATE[0] = None


def state() -> RuntimeState | None:
    """The registered state (None while the add-on is not registered)."""
    return _STATE[0]
