"""The add-on's settings: one namespaced group on the Scene (``scene.nifty``: the
scene-wide choices of a generation, saved with the file), one on each Object
(``object.nifty``: the settings of a character, on its armature, so a scene can hold
several characters each with its own bone map), and one runtime group on the
WindowManager (``window_manager.nifty``: progress and status of a running generation,
and the bone-map editor's rows; never saved, so a cancelled run or a half-edited map
leaves the scene exactly as it was).

The bone-map editor lives on the WindowManager, not the Scene: it is a scratch pad
whose product is a JSON preset file (which every file and the batch runner can use),
so the rows must not travel inside one .blend, dirty it or join its undo history."""

from __future__ import annotations

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

FRONT_ITEMS = (
    ("AUTO", "Auto", "Let the model choose the side to approach from (all four are tried)"),
    ("POS_Y", "+Y", "The object's local +Y axis points out of its front"),
    ("NEG_Y", "-Y", "The object's local -Y axis points out of its front"),
    ("POS_X", "+X", "The object's local +X axis points out of its front"),
    ("NEG_X", "-X", "The object's local -X axis points out of its front"),
)

_BONE_MAP_ITEMS: list = []  # kept alive: Blender needs the strings to outlive the callback


def _bone_map_items(self, context):
    from .character import available_bone_maps

    items = [("AUTO", "Auto", "Detect the rig from its bone names")]
    try:
        maps = available_bone_maps(context)
    except Exception:  # a broken built-in map or preferences problem must not break drawing
        maps = {}
    for name, m in sorted(maps.items()):
        items.append((name, name, m.description or name))
    _BONE_MAP_ITEMS[:] = items
    return _BONE_MAP_ITEMS


def _sampling_changed(self, context):
    # Live preview: regenerate (after a pause) when a sampling setting changes.
    from . import preview

    preview.on_setting_changed(self, context)


def _is_mesh(self, obj):
    return obj.type == "MESH"


def _is_armature(self, obj):
    return obj.type == "ARMATURE"


def _is_empty(self, obj):
    return obj.type == "EMPTY"


class NiftySceneSettings(bpy.types.PropertyGroup):
    target: PointerProperty(name="Target", type=bpy.types.Object, poll=_is_mesh,
                            description="The object to sit on or lift (empty: the selected mesh)")
    character: PointerProperty(name="Character", type=bpy.types.Object, poll=_is_armature,
                               description="The armature to animate (empty: the active armature)")
    # LEGACY: files saved before the bone map moved onto the character kept it here; it
    # is only read, as the fallback of a character whose own Bone Map is not set.
    bone_map: EnumProperty(name="Bone Map (legacy)", items=_bone_map_items, options={"HIDDEN"},
                           description="Files saved by older versions: the bone map of every character")
    start_mode: EnumProperty(name="Start", items=(
        ("CHARACTER", "Character", "Start where the character stands and faces at the current frame"),
        ("EMPTY", "Empty", "Start at an Empty, facing its local +Y axis"),
    ), default="CHARACTER")
    start_empty: PointerProperty(name="Start Empty", type=bpy.types.Object, poll=_is_empty)
    # 3-8 s: core.motion.retime.DURATION_RANGE (a test checks that they agree)
    duration: FloatProperty(name="Duration", default=5.0, min=3.0, max=8.0, unit="TIME_ABSOLUTE",
                            description="Length of the keyed Action, 3-8 s (at the scene's frame rate). The "
                                        "model makes 5 s: the walk up to the object is slowed down or sped up "
                                        "to fit, the sit or lift itself keeps its speed")
    candidates: IntProperty(name="Candidates", default=10, min=1, max=32, update=_sampling_changed,
                            description="Motions sampled in parallel; the best one is applied")
    seed: IntProperty(name="Seed", default=0, min=0, update=_sampling_changed,
                      description="Same seed, same motion")
    # 3 = the shipped sit and lift weights' defaults.json (job.DEFAULT_STEPS): at 3 every weights folder
    # samples its own plan (the distilled one of sit and lift; a lift from a table its 4 DDIM steps);
    # any other count runs the reference denoiser alone on that many (4: the sampler before the distilled one)
    steps: IntProperty(name="Steps", default=3, min=1, max=1000, soft_max=100, update=_sampling_changed,
                       description="Sampler steps. 3 (the default): the weights' own plan, the distilled "
                                   "sampler for sit and lift (a lift from a table: its 4 steps); any other "
                                   "count runs the reference denoiser alone on that many steps (4 is the "
                                   "sampler the distilled one replaced; fewer is faster and rougher)")
    # 1.5 = the shipped models' defaults.json, the setting their model cards measured
    guidance: FloatProperty(name="Guidance", default=1.5, min=0.0, soft_max=5.0, update=_sampling_changed,
                            description="How strongly the interaction field pulls the last pose onto the object (0: off)")
    cfg: FloatProperty(name="CFG", default=1.0, min=0.0, soft_max=5.0, update=_sampling_changed,
                       description="Classifier-free guidance scale: how much the object conditions the motion")
    auto_preview: BoolProperty(name="Auto Preview", default=True,
                               description="Regenerate the viewport preview (not the keys) when a sampling "
                                           "setting changes")
    clean_up_feet: BoolProperty(name="Clean Up Feet", default=True,
                                description="When keying, put the soles on the floor and hold planted feet "
                                            "still (leg IK); the body's path and upper body are kept")
    object_front: EnumProperty(name="Front", items=FRONT_ITEMS, default="AUTO",
                               description="Which way the object's front faces (drawn as an arrow)")
    show_front: BoolProperty(name="Show Front", default=True,
                             description="Draw the target's front as an arrow in the viewport (for Auto: the "
                                         "front the generator will find)")
    push_to_nla: BoolProperty(name="Push to NLA", default=False,
                              description="Put the new Action on a new NLA track instead of making it active")
    library_kind: StringProperty(name="Kind", default="chair")
    library_seed: IntProperty(name="Variant", default=0, min=0)


class NiftyCharacterSettings(bpy.types.PropertyGroup):
    """The settings of one character, on its armature object (``object.nifty``)."""

    bone_map: EnumProperty(name="Bone Map", items=_bone_map_items,
                           description="How this armature's bones map onto NIFTY's 22 joints")


class NiftyBoneMapRow(bpy.types.PropertyGroup):
    """One row of the bone-map editor: a NIFTY joint and the armature bone it maps to."""

    joint: StringProperty(name="Joint")
    bone: StringProperty(name="Bone", description="The armature's bone for this joint (empty: none)")


class NiftyRuntimeState(bpy.types.PropertyGroup):
    running: BoolProperty(default=False)
    progress: FloatProperty(name="Progress", default=0.0, min=0.0, max=1.0, subtype="FACTOR")
    status: StringProperty(default="")
    last_action: StringProperty(default="")
    bone_rows: CollectionProperty(type=NiftyBoneMapRow)
    bone_rows_armature: StringProperty(name="Editing", description="The armature the editor's rows are for")
    bone_map_extras: StringProperty(default="", description="JSON: the root control, rest-joint bones and keyed "
                                                            "properties of the map the rows were filled from")
    bone_map_name: StringProperty(name="Preset Name", default="My Rig",
                                  description="The name of the saved preset (and of its JSON file)")


CLASSES = (NiftyBoneMapRow, NiftyCharacterSettings, NiftySceneSettings, NiftyRuntimeState)


def register_properties():
    bpy.types.Scene.nifty = PointerProperty(type=NiftySceneSettings)
    bpy.types.Object.nifty = PointerProperty(type=NiftyCharacterSettings)
    bpy.types.WindowManager.nifty = PointerProperty(type=NiftyRuntimeState)


def unregister_properties():
    del bpy.types.WindowManager.nifty
    del bpy.types.Object.nifty
    del bpy.types.Scene.nifty
