"""NIFTY for Blender: Generate Sit and Generate Lift for any armature.

The add-on is thin: operators and panels here, all numerical work in ``core`` behind one
bridge module (``bridge.py``). Registering imports neither ``core`` nor torch (the first
generation does), so enabling the extension is fast.
"""

from __future__ import annotations

import bpy

from . import operators, panels, preferences, preview, properties

# One ordered list; unregistered in reverse (property groups before the classes that
# point at them, panels last).
CLASSES = (
    *preferences.CLASSES,
    *properties.CLASSES,
    *operators.CLASSES,
    *panels.CLASSES,
)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    properties.register_properties()
    preview.register()  # the viewport draw handler and the load_pre clean-up


def unregister():
    preview.unregister()  # drops the preview data, its timer and handlers: nothing leaks
    properties.unregister_properties()
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
