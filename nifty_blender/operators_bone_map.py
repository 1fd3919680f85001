"""The bone-map operators: save the character's map as a preset, and the bone-map
editor (rows on ``window_manager.nifty.bone_rows``, one per NIFTY joint: fill, check,
save as a JSON preset in the user's preset folder)."""

from __future__ import annotations

import json
import os

import bpy
from bpy.props import EnumProperty, StringProperty

from . import bone_mapping
from .core_access import RetargetError, is_user_error
from .joints import JOINT_NAMES
from .scene_read import default_armature

# (The character and rig modules are imported on first use: registering stays light.)


class NIFTY_OT_save_bone_map(bpy.types.Operator):
    """Save the character's bone map (detected or chosen) as a JSON preset to edit"""

    bl_idname = "nifty.save_bone_map"
    bl_label = "Save Bone Map Preset"

    name: StringProperty(name="Name", default="My Rig")

    @classmethod
    def poll(cls, context):
        if default_armature(context, context.scene.nifty) is None:
            cls.poll_message_set("Pick a Character first")
            return False
        return True

    def execute(self, context):
        from .character import available_bone_maps, bone_map_choice, resolve_bone_map, user_bone_map_dir

        arm = default_armature(context, context.scene.nifty)
        try:
            found = resolve_bone_map(arm, bone_map_choice(arm, context.scene), available_bone_maps(context))
            bones = found.resolve([b.name for b in arm.data.bones])
        except RetargetError:
            bones = {}
        m = bone_mapping.BoneMap(name=self.name, bones={j: bones.get(j, "") for j in JOINT_NAMES},
                                 description=f"Saved from '{arm.name}'")
        path = os.path.join(user_bone_map_dir(context), bpy.path.clean_name(self.name) + ".json")
        m.save_json(path)
        self.report({"INFO"}, f"Saved {path}: fill in the empty bone names, then pick '{self.name}' as Bone Map")
        return {"FINISHED"}


# --------------------------------------------------------------------------------------
# The bone-map editor (rows on window_manager.nifty.bone_rows, one per NIFTY joint)


def editor_rows(context) -> dict[str, str]:
    """The editor's rows as our joint -> bone name ('' for none)."""
    return {r.joint: r.bone for r in context.window_manager.nifty.bone_rows}


def _fill_source_items(self, context):
    from .character import available_bone_maps

    items = [("AUTO", "Auto-detect", "The map detected from the bone names"),
             ("EMPTY", "Empty", "Clear every row")]
    try:
        maps = available_bone_maps(context)
    except Exception:  # a broken built-in map must not break the menu
        maps = {}
    for name, m in sorted(maps.items()):
        items.append((name, name, m.description or name))
    _FILL_ITEMS[:] = items
    return _FILL_ITEMS


_FILL_ITEMS: list = []  # kept alive for Blender (see properties._BONE_MAP_ITEMS)


class _BoneMapEditorBase:
    @classmethod
    def poll(cls, context):
        if default_armature(context, context.scene.nifty) is None:
            cls.poll_message_set("Pick a Character (an armature) first")
            return False
        return True

    @staticmethod
    def _armature(context):
        return default_armature(context, context.scene.nifty)


class NIFTY_OT_bone_map_fill(_BoneMapEditorBase, bpy.types.Operator):
    """Fill the bone-map editor for the character: auto-detected, from a map, or empty"""

    bl_idname = "nifty.bone_map_fill"
    bl_label = "Fill Bone Map"
    bl_property = "source"

    source: EnumProperty(name="From", items=_fill_source_items)

    def execute(self, context):
        from .character import available_bone_maps

        arm = self._armature(context)
        names = [b.name for b in arm.data.bones]
        maps = available_bone_maps(context)
        if self.source == "AUTO":
            found = bone_mapping.detect_bone_map(names, maps)
            if found is None:
                self.report({"ERROR"}, bone_mapping.unmappable_message(arm.name, names, maps)
                            + " Or fill the editor from the closest map, or Empty, and pick the bones by hand.")
                return {"CANCELLED"}
            source = found
        elif self.source == "EMPTY":
            source = None
        elif self.source in maps:
            source = maps[self.source]
        else:
            self.report({"ERROR"}, f"the bone map '{self.source}' does not exist (any more)")
            return {"CANCELLED"}
        bones = source.resolve(names) if source is not None else {}
        label = source.name if source is not None else "nothing"
        wm = context.window_manager.nifty
        wm.bone_map_extras = json.dumps(bone_mapping.map_extras(source, names)) if source is not None else ""
        wm.bone_rows.clear()
        for joint in JOINT_NAMES:
            row = wm.bone_rows.add()
            row.joint, row.bone = joint, bones.get(joint, "")
        wm.bone_rows_armature = arm.name
        if self.source not in ("AUTO", "EMPTY") and not bone_mapping.is_builtin(maps[self.source]):
            wm.bone_map_name = self.source  # editing a preset: save it back under its name
        elif wm.bone_map_name in ("", "My Rig"):
            wm.bone_map_name = arm.name
        empty = [j for j in JOINT_NAMES if j not in bones]
        self.report({"INFO"}, f"Filled {len(bones)} of {len(JOINT_NAMES)} joints from {label}"
                              + (f"; empty: {', '.join(empty)}" if empty else ""))
        return {"FINISHED"}


def _check_editor(context, arm):
    wm = context.window_manager.nifty
    if len(wm.bone_rows) == 0 or wm.bone_rows_armature != arm.name:
        raise RetargetError(
            f"the bone-map editor has no rows for '{arm.name}': "
            "fill it first (Fill From > Auto-detect, a map or Empty)")
    return bone_mapping.check_bone_rows(editor_rows(context), [b.name for b in arm.data.bones])


class NIFTY_OT_bone_map_validate(_BoneMapEditorBase, bpy.types.Operator):
    """Check the edited bone map: which joints are missing or share a bone"""

    bl_idname = "nifty.bone_map_validate"
    bl_label = "Check Bone Map"

    def execute(self, context):
        arm = self._armature(context)
        try:
            check = _check_editor(context, arm)
        except RetargetError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        if not check.ok:
            self.report({"ERROR"}, f"Bone map for '{arm.name}': {check.message()}")
            return {"CANCELLED"}
        self.report({"INFO"}, f"Bone map for '{arm.name}': {check.message()}")
        return {"FINISHED"}


class NIFTY_OT_bone_map_save_edited(_BoneMapEditorBase, bpy.types.Operator):
    """Save the edited bone map as a JSON preset (listed under Bone Map, used by Auto)"""

    bl_idname = "nifty.bone_map_save_edited"
    bl_label = "Save Edited Bone Map"

    name: StringProperty(name="Name", default="", description="Preset name (empty: the editor's Preset Name)")

    def execute(self, context):
        from .character import template_offsets, user_bone_map_dir
        from .rig_math import align_rest
        from .rig_read import read_rig_rest

        arm = self._armature(context)
        name = (self.name or context.window_manager.nifty.bone_map_name).strip()
        try:
            check = _check_editor(context, arm)
            if not check.ok:
                raise RetargetError(
                    f"not saved, the bone map for '{arm.name}' has problems: {check.message()}")
            if not name:
                raise RetargetError("give the preset a name (Preset Name)")
            if name in bone_mapping.builtin_names():
                raise RetargetError(f"'{name}' is a built-in bone map: save the preset under another name")
            folder = user_bone_map_dir(context)
            if not folder:
                raise RetargetError("no preset folder: set the Cache folder in the add-on's preferences")
            extras = json.loads(context.window_manager.nifty.bone_map_extras or "{}")
            m = bone_mapping.map_from_rows(name, editor_rows(context),
                                           description=f"Made in the bone-map editor for '{arm.name}'",
                                           extras=extras)
            # The rest pose must work with this map too (e.g. two joints on one head).
            align_rest(read_rig_rest(arm, m).joint_rest, template_offsets())
            path = os.path.join(str(folder), bpy.path.clean_name(name) + ".json")
            m.save_json(path)
        except Exception as exc:  # noqa: BLE001
            if not is_user_error(exc) and not isinstance(exc, OSError):
                raise
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Saved the bone map '{name}' to {path}; Bone Map > Auto now detects it "
                              "(or pick it by name)")
        return {"FINISHED"}

CLASSES = (
    NIFTY_OT_save_bone_map,
    NIFTY_OT_bone_map_fill,
    NIFTY_OT_bone_map_validate,
    NIFTY_OT_bone_map_save_edited,
)
