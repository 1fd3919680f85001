"""NIFTY for Blender: Generate Sit and Generate Lift for any armature.

The add-on is thin: operators and panels here, all numerical work in ``core``, reached
only through :mod:`nifty_blender.core_access`. Split by concern:

* ``core_access``      the one importer of ``core`` (a table of the core modules used), user errors
* ``properties``, ``preferences``, ``runtime``   settings (Scene / character / WindowManager),
  preferences, the state while registered
* ``scene_read``       Blender -> numpy: the target mesh, the start, the object's front
* ``scene_make``       the default character and library objects
* ``character``        an armature read as a character (its bone map, rest pose, lengths)
* ``bone_mapping``     bone-map presets, detection, the editor's checks (pure Python)
* ``joints``           the 22-joint layout as plain data
* ``rig_read``         an armature's rest pose and constraints (bpy -> numpy)
* ``rig_math``, ``rig_constraints``, ``quaternions``   the pure numpy retargeting math
* ``job``              the one job runner: Generate, the preview's regeneration, batch
* ``apply``, ``keying``   a motion fitted to the character and keyed as a new Action
* Clean Up Feet is core's ``generate.feet`` (through core_access)
* ``preview``, ``preview_lines``   the viewport preview and its line geometry
* ``bvh_export``       BVH through core's one writer
* ``operators``, ``operators_bone_map``, ``panels``, ``progress``, ``batch``

Registering imports neither ``core`` nor torch (the first generation does), so enabling
the extension is fast.
"""

from __future__ import annotations

import bpy

from . import front_overlay, operators, operators_bone_map, panels, preferences, preview, properties, runtime

# One ordered list; unregistered in reverse (property groups before the classes that
# point at them, panels last).
CLASSES = (
    *preferences.CLASSES,
    *properties.CLASSES,
    *operators.CLASSES,
    *operators_bone_map.CLASSES,
    *panels.CLASSES,
)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    properties.register_properties()
    runtime.register()  # the state while registered (last job, preview, generator)
    preview.register()  # the viewport draw handler and the load_pre clean-up
    front_overlay.register()  # the target's front arrow before Generate


def unregister():
    front_overlay.unregister()
    preview.unregister()  # drops the preview data, its timer and handlers: nothing leaks
    runtime.unregister()
    properties.unregister_properties()
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
