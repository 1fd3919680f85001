"""The "NIFTY" tab of the 3D viewport's sidebar (N-panel)."""

from __future__ import annotations

import bpy


class NIFTY_PT_main(bpy.types.Panel):
    bl_label = "NIFTY"
    bl_idname = "NIFTY_PT_main"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "NIFTY"

    def draw(self, context):
        from .scene_read import default_armature, default_target, scene_fps

        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        s = context.scene.nifty
        wm = context.window_manager.nifty

        col = layout.column(align=True)
        col.prop(s, "target")
        if s.target is None:
            t = default_target(context, s)
            col.label(text=f"Using: {t.name}" if t is not None else "Select a mesh", icon="INFO")
        col.prop(s, "object_front")
        from .front_overlay import front_label

        label = front_label(context)
        if label:
            col.label(text=label, icon="FORWARD")
        col.prop(s, "show_front")
        col = layout.column(align=True)
        col.prop(s, "character")
        arm = default_armature(context, s)
        if arm is not None:
            col.prop(arm.nifty, "bone_map")  # the character's own setting
        col = layout.column(align=True)
        col.prop(s, "start_mode")
        if s.start_mode == "EMPTY":
            col.prop(s, "start_empty")

        col = layout.column(align=True)
        col.prop(s, "duration")
        fps = scene_fps(context.scene)
        col.label(text=f"3-8 s: {int(round(s.duration * fps))} frames at {fps:g} fps (the scene's)")
        col.prop(s, "candidates")
        col.prop(s, "seed")
        col.prop(s, "steps", text="Quality (steps)")
        col.prop(s, "guidance", slider=True)
        col.prop(s, "cfg", slider=True)
        col.prop(s, "push_to_nla")
        col.prop(s, "clean_up_feet")

        if wm.running:
            layout.progress(factor=wm.progress, type="BAR", text=wm.status or "Generating (Esc cancels)")
        row = layout.row(align=True)
        row.scale_y = 1.4
        row.operator("nifty.generate_sit", icon="ARMATURE_DATA")
        row.operator("nifty.generate_lift", icon="OBJECT_DATA")
        row = layout.row(align=True)
        row.operator("nifty.preview_sit", icon="HIDE_OFF")
        row.operator("nifty.preview_lift", icon="HIDE_OFF")
        if wm.last_action:
            layout.label(text=f"Last: {wm.last_action}", icon="ACTION")

        box = layout.box()
        box.label(text="Start here")
        box.operator("nifty.add_character", icon="OUTLINER_OB_ARMATURE")
        row = box.row(align=True)
        op = row.operator("nifty.add_object", text="Add Chair", icon="MESH_CUBE")
        op.kind = "chair"
        op = row.operator("nifty.add_object", text="Add Box", icon="MESH_CUBE")
        op.kind = "box"
        box.operator("nifty.save_bone_map", icon="FILE_TICK")


class NIFTY_PT_preview(bpy.types.Panel):
    """The previewed candidates: pick one (highlighted in the viewport) and apply it."""

    bl_label = "Preview"
    bl_idname = "NIFTY_PT_preview"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "NIFTY"
    bl_parent_id = "NIFTY_PT_main"

    def draw(self, context):
        from . import preview

        layout = self.layout
        s = context.scene.nifty
        layout.prop(s, "auto_preview")
        data = preview.get()
        if preview.message():
            layout.label(text=preview.message(), icon="INFO")
        if data is None:
            layout.label(text="Preview Sit / Lift shows candidates here")
            return
        layout.label(text=f"{data.action.capitalize()} {data.target_name}: {data.num_candidates} candidates, "
                          f"seed {data.seed}")
        col = layout.column(align=True)
        for c in range(data.num_candidates):
            row = col.row(align=True)
            best = " (best)" if c == data.best else ""
            op = row.operator("nifty.preview_pick", text=f"#{c}  score {data.scores[c]:.3g}{best}",
                              depress=(c == data.chosen), icon="RADIOBUT_ON" if c == data.chosen else "RADIOBUT_OFF")
            op.index = c
            op = row.operator("nifty.apply_candidate", text="", icon="CHECKMARK")
            op.index = c
        row = layout.row(align=True)
        op = row.operator("nifty.apply_candidate", text=f"Apply #{data.chosen}", icon="ACTION")
        op.index = data.chosen
        row.operator("nifty.clear_preview", icon="X")


class NIFTY_PT_bone_map(bpy.types.Panel):
    """Edit a bone map for a rig NIFTY does not know, and save it as a preset."""

    bl_label = "Bone Map Editor"
    bl_idname = "NIFTY_PT_bone_map"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "NIFTY"
    bl_parent_id = "NIFTY_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        from .bone_mapping import check_bone_rows
        from .joints import REQUIRED_JOINTS
        from .scene_read import default_armature

        layout = self.layout
        wm = context.window_manager.nifty
        arm = default_armature(context, context.scene.nifty)
        if arm is None:
            layout.label(text="Pick a Character (an armature) first", icon="INFO")
            return
        layout.operator_menu_enum("nifty.bone_map_fill", "source", text="Fill From", icon="IMPORT")
        if len(wm.bone_rows) == 0 or wm.bone_rows_armature != arm.name:
            layout.label(text=f"Fill the editor to map '{arm.name}'", icon="INFO")
            return
        rows = {r.joint: r.bone for r in wm.bone_rows}
        check = check_bone_rows(rows, [b.name for b in arm.data.bones])
        dup = {j for joints in check.duplicated.values() for j in joints}
        col = layout.column(align=True)
        for r in wm.bone_rows:
            row = col.row(align=True)
            row.alert = r.joint in check.missing or r.joint in dup or r.joint in check.unknown
            required = r.joint in REQUIRED_JOINTS
            row.prop_search(r, "bone", arm.data, "bones", text=r.joint + (" *" if required else ""))
        box = layout.box()
        if check.ok:
            box.label(text="Complete: every required joint (*) has its own bone", icon="CHECKMARK")
        for problem in check.problems():
            box.label(text=problem, icon="ERROR")
        layout.prop(wm, "bone_map_name")
        row = layout.row(align=True)
        row.operator("nifty.bone_map_validate", icon="VIEWZOOM")
        row.operator("nifty.bone_map_save_edited", text="Save Preset", icon="FILE_TICK")


CLASSES = (NIFTY_PT_main, NIFTY_PT_preview, NIFTY_PT_bone_map)
