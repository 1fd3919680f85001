"""Python's cyclic garbage collector, kept out of a command's start-up (issue 18).

Importing torch and core creates about 280,000 objects the collector tracks, 190,000 of
them alive for the life of the process. While they are created the collector runs its
passes anyway: in ``python -m core sample`` 381 young, 35 middle and 3 full passes, 0.20 s
of the command's 2.5 s on the 2-core development machine. :class:`QuietStartUp` turns the
collector off for the imports; when they are done it moves everything tracked into the
permanent generation (``gc.freeze``), so the passes that run during the work scan only
what the work allocates. Reference counting frees as before; what waits is the cycles
the imports dropped (90,000 small objects, about 1 MB) until the block ends. On leaving,
the collector is as it was and what was frozen is handed back to it (a caller in the
same process, such as a test that runs the command, keeps its usual collector).

Measured and left alone: the add-on's first import of torch inside Blender. Turning the
collector off for that import alone saves nothing (the passes come due just after), and
freezing Blender's own objects for good is not this extension's call."""

from __future__ import annotations

import gc


class QuietStartUp:
    """``with QuietStartUp() as start_up: <imports>; start_up.done(); <work>``.

    The collector is off until :meth:`done` (or the end of the block); ``done`` freezes
    what is alive and turns the collector back on (when it was on before). Where objects
    were frozen already (someone else's ``gc.freeze``, or an outer block), ``done`` freezes
    nothing: Python cannot hand back part of the permanent generation."""

    def __enter__(self) -> "QuietStartUp":
        self._was_enabled = gc.isenabled()
        self._may_freeze = gc.get_freeze_count() == 0
        self._frozen = False
        gc.disable()
        return self

    def done(self) -> None:
        if self._frozen:
            return
        self._frozen = True
        if self._may_freeze:
            gc.freeze()
        if self._was_enabled:
            gc.enable()

    def __exit__(self, *exc) -> None:
        if self._frozen and self._may_freeze:
            gc.unfreeze()   # back to the oldest generation: collected again from now on
        if self._was_enabled:
            gc.enable()
        else:
            gc.disable()   # as the caller had it, whatever the block did
