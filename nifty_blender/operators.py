"""Thin operators (the Pose Library add-on's pattern): read the settings, call the bridge,
report. Long work runs in a modal operator, a few sampler steps per timer tick; bpy is
only touched on the main thread, and only when the motion is keyed at the end, so Esc
or an error leaves the scene exactly as it was. One generation is one undo step."""

from __future__ import annotations

import time

import bpy
from bpy.props import EnumProperty, IntProperty, StringProperty

from . import preview
from .preferences import get_preferences
from .progress import progress
from .properties import sync_user_map_dir

# Seconds of sampler work per timer tick: short enough to keep the UI responsive.
TICK_BUDGET_S = 0.08
TIMER_INTERVAL_S = 0.02

# The last finished generation (its candidates can be applied one by one).
LAST_JOB: list = [None]


def _settings(context):
    return context.scene.nifty


def why_not_generate(context, action: str) -> str | None:
    """Why Generate Sit/Lift is disabled right now, or None (fast: no core, no torch)."""
    from . import bridge, retarget

    if context.mode != "OBJECT":
        return "Switch to Object Mode first"
    wm = getattr(context.window_manager, "nifty", None)
    if wm is not None and wm.running:
        return "A generation is running (Esc cancels it)"
    settings = _settings(context)
    target = bridge.default_target(context, settings)
    if target is None:
        return f"Select the mesh to {'sit on' if action == 'sit' else 'lift'} (or pick a Target)"
    if target.type != "MESH":
        return f"The target '{target.name}' is not a mesh"
    armature = bridge.default_armature(context, settings)
    if armature is None:
        return "Pick a Character (an armature), or add one with Add NIFTY Character"
    if armature.library is not None or armature.data.library is not None:
        return f"'{armature.name}' is linked from a library: make a library override first"
    if settings.bone_map == "AUTO":
        sync_user_map_dir(context)
        if retarget.detect_bone_map([b.name for b in armature.data.bones]) is None:
            return f"No bone map fits '{armature.name}': pick or save a Bone Map"
    return None


class _GenerateBase:
    bl_options = {"REGISTER", "UNDO"}
    action = "sit"
    keys = True  # False: only fill the viewport preview (nothing in the scene changes)

    _job = None
    _timer = None

    @classmethod
    def poll(cls, context):
        reason = why_not_generate(context, cls.action)
        if reason is not None:
            cls.poll_message_set(reason)
            return False
        return True

    # -- helpers ----------------------------------------------------------------------
    def _make_job(self, context):
        from . import bridge

        prefs = get_preferences(context)
        from . import retarget

        retarget.set_user_map_dir(prefs.bone_map_dir)
        inputs = bridge.gather_inputs(context, _settings(context), self.action, prefs=prefs.as_dict())
        return bridge.GenerationJob(inputs)

    def _report_error(self, exc) -> set:
        from . import bridge

        if not bridge.is_user_error(exc):
            raise exc
        self.report({"ERROR"}, str(exc))
        return {"CANCELLED"}

    def _finish(self, context, job) -> set:
        from . import bridge

        if not self.keys:
            LAST_JOB[0] = job
            data = preview.show_job(context, job)
            self.report({"INFO"}, f"Previewing {data.num_candidates} candidates ({job.seconds:.1f} s): "
                                  "pick one in NIFTY > Preview and apply it")
            return {"FINISHED"}
        try:
            action, kept = job.apply(context)
        except Exception as exc:  # noqa: BLE001 - filtered by _report_error
            return self._report_error(exc)
        LAST_JOB[0] = job
        preview.show_job(context, job)
        wm = context.window_manager.nifty
        wm.last_action = action.name
        msg = f"Keyed '{action.name}' on '{job.inputs.armature_name}' ({job.seconds:.1f} s)"
        if kept is not None:
            msg += f"; its previous action '{kept.name}' is kept (fake user)"
        if job.generator != "nifty":
            msg += f" [generator: {job.generator}]"
        self.report({"INFO"}, msg)
        del bridge
        return {"FINISHED"}

    # -- synchronous (redo panel, scripts, background) ---------------------------------
    def execute(self, context):
        try:
            job = self._make_job(context)
            with progress(context, 1.0) as bar:
                job.run(lambda done, total: bar.update(done / max(1, total)))
        except Exception as exc:  # noqa: BLE001
            return self._report_error(exc)
        return self._finish(context, job)

    # -- modal -------------------------------------------------------------------------
    def invoke(self, context, event):
        if context.window is None or bpy.app.background:
            return self.execute(context)
        try:
            self._job = self._make_job(context)
        except Exception as exc:  # noqa: BLE001
            return self._report_error(exc)
        wm = context.window_manager
        wm.nifty.running = True
        wm.nifty.progress = 0.0
        wm.nifty.status = "Starting..."
        wm.progress_begin(0.0, 1.0)
        self._timer = wm.event_timer_add(TIMER_INTERVAL_S, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _stop(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        wm.nifty.running = False
        wm.nifty.status = ""
        for area in context.screen.areas if context.screen else ():
            area.tag_redraw()

    def modal(self, context, event):
        if event.type == "ESC":
            self._job.cancel()
            self._stop(context)
            self.report({"WARNING"}, "Generation cancelled; nothing was changed")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        wm = context.window_manager
        deadline = time.perf_counter() + TICK_BUDGET_S
        try:
            more = True
            while more and time.perf_counter() < deadline:
                more = self._job.step()
        except Exception as exc:  # noqa: BLE001
            self._stop(context)
            return self._report_error(exc)
        wm.nifty.progress = self._job.fraction
        wm.nifty.status = f"Sampling {self._job.done}/{self._job.total}"
        wm.progress_update(self._job.fraction)
        for area in context.screen.areas if context.screen else ():
            if area.type == "VIEW_3D":
                area.tag_redraw()
        if more:
            return {"RUNNING_MODAL"}
        self._stop(context)
        return self._finish(context, self._job)

    def cancel(self, context):
        if self._job is not None:
            self._job.cancel()
        self._stop(context)


class NIFTY_OT_generate_sit(_GenerateBase, bpy.types.Operator):
    """Generate a motion of the character walking up to the target and sitting on it"""

    bl_idname = "nifty.generate_sit"
    bl_label = "Generate Sit"
    action = "sit"


class NIFTY_OT_generate_lift(_GenerateBase, bpy.types.Operator):
    """Generate a motion of the character walking up to the target and picking it up"""

    bl_idname = "nifty.generate_lift"
    bl_label = "Generate Lift"
    action = "lift"


class NIFTY_OT_preview_sit(_GenerateBase, bpy.types.Operator):
    """Sample candidates of sitting on the target and show them in the viewport (keys nothing)"""

    bl_idname = "nifty.preview_sit"
    bl_label = "Preview Sit"
    bl_options = {"REGISTER"}
    action = "sit"
    keys = False


class NIFTY_OT_preview_lift(_GenerateBase, bpy.types.Operator):
    """Sample candidates of lifting the target and show them in the viewport (keys nothing)"""

    bl_idname = "nifty.preview_lift"
    bl_label = "Preview Lift"
    bl_options = {"REGISTER"}
    action = "lift"
    keys = False


def _candidates_job():
    """The job whose candidates can be applied: the previewed one, else the last one."""
    job = preview.current_job() or LAST_JOB[0]
    return job if job is not None and job.result is not None else None


class NIFTY_OT_apply_candidate(bpy.types.Operator):
    """Key a candidate of the last generation (the one previewed) as a new Action"""

    bl_idname = "nifty.apply_candidate"
    bl_label = "Apply Candidate"
    bl_options = {"REGISTER", "UNDO"}

    index: IntProperty(name="Candidate", default=-1, min=-1,
                       description="Which candidate (-1: the one chosen in the preview, else the best)")

    @classmethod
    def poll(cls, context):
        if _candidates_job() is None:
            cls.poll_message_set("Generate or preview first")
            return False
        return True

    def execute(self, context):
        from . import bridge

        job = _candidates_job()
        data = preview.get()
        index = self.index
        if index < 0:
            index = data.chosen if data is not None and data.job is job else job.result.best
        if index >= len(job.result.motions):
            n = len(job.result.motions)
            self.report({"ERROR"}, f"there are only {n} candidates (0-{n - 1})")
            return {"CANCELLED"}
        try:
            action, _ = job.apply(context, index)
        except Exception as exc:  # noqa: BLE001
            if not bridge.is_user_error(exc):
                raise
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        if data is not None and data.job is job:
            preview.choose(index)
        LAST_JOB[0] = job
        context.window_manager.nifty.last_action = action.name
        self.report({"INFO"}, f"Keyed candidate {index} as '{action.name}'")
        return {"FINISHED"}


class NIFTY_OT_preview_pick(bpy.types.Operator):
    """Highlight this candidate in the viewport (Apply keys it)"""

    bl_idname = "nifty.preview_pick"
    bl_label = "Pick Candidate"

    index: IntProperty(name="Candidate", default=0, min=0)

    @classmethod
    def poll(cls, context):
        if preview.get() is None:
            cls.poll_message_set("Nothing is previewed")
            return False
        return True

    def execute(self, context):
        try:
            preview.choose(self.index)
        except IndexError:
            self.report({"ERROR"}, f"there are only {preview.get().num_candidates} candidates")
            return {"CANCELLED"}
        return {"FINISHED"}


class NIFTY_OT_clear_preview(bpy.types.Operator):
    """Remove the candidates from the viewport (the keyed Action stays)"""

    bl_idname = "nifty.clear_preview"
    bl_label = "Clear Preview"

    @classmethod
    def poll(cls, context):
        if preview.get() is None and not preview.is_scheduled():
            cls.poll_message_set("Nothing is previewed")
            return False
        return True

    def execute(self, context):
        preview.clear()
        return {"FINISHED"}


def _select_only(context, obj) -> None:
    """Make ``obj`` the only selected object and the active one."""
    for o in context.selected_objects:
        o.select_set(False)
    obj.select_set(True)
    context.view_layer.objects.active = obj


class NIFTY_OT_add_character(bpy.types.Operator):
    """Add the default NIFTY character (armature and body) at the 3D cursor"""

    bl_idname = "nifty.add_character"
    bl_label = "Add NIFTY Character"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        if context.mode != "OBJECT":
            cls.poll_message_set("Switch to Object Mode first")
            return False
        return True

    def execute(self, context):
        from . import bridge

        try:
            obj = bridge.add_character(context, tuple(context.scene.cursor.location))
        except Exception as exc:  # noqa: BLE001
            if not bridge.is_user_error(exc):
                raise
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        _select_only(context, obj)
        if context.scene.nifty.character is None:
            context.scene.nifty.character = obj
        body = len(obj.children) > 0
        self.report({"INFO"}, f"Added '{obj.name}'" + ("" if body else " (armature only: the body template is not installed)"))
        return {"FINISHED"}


class NIFTY_OT_add_object(bpy.types.Operator):
    """Add an object from the NIFTY library (its front is its local +Y axis)"""

    bl_idname = "nifty.add_object"
    bl_label = "Add Library Object"
    bl_options = {"REGISTER", "UNDO"}

    kind: StringProperty(name="Kind", default="chair", description="chair, stool_low_round, box, suitcase, ...")
    seed: IntProperty(name="Variant", default=0, min=0)

    def execute(self, context):
        from . import bridge

        try:
            obj, _ = bridge.add_library_object(context, self.kind, self.seed, tuple(context.scene.cursor.location))
        except Exception as exc:  # noqa: BLE001
            if not bridge.is_user_error(exc):
                raise
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        _select_only(context, obj)
        self.report({"INFO"}, f"Added '{obj.name}' ({self.kind}, variant {self.seed})")
        return {"FINISHED"}


class NIFTY_OT_save_bone_map(bpy.types.Operator):
    """Save the character's bone map (detected or chosen) as a JSON preset to edit"""

    bl_idname = "nifty.save_bone_map"
    bl_label = "Save Bone Map Preset"

    name: StringProperty(name="Name", default="My Rig")

    @classmethod
    def poll(cls, context):
        from . import bridge

        if bridge.default_armature(context, context.scene.nifty) is None:
            cls.poll_message_set("Pick a Character first")
            return False
        return True

    def execute(self, context):
        import os

        from . import bridge, retarget

        prefs = get_preferences(context)
        retarget.set_user_map_dir(prefs.bone_map_dir)
        arm = bridge.default_armature(context, context.scene.nifty)
        try:
            found = bridge.resolve_bone_map(arm, context.scene.nifty.bone_map)
            bones = found.resolve([b.name for b in arm.data.bones])
        except retarget.RetargetError:
            bones = {}
        m = retarget.BoneMap(name=self.name, bones={j: bones.get(j, "") for j in retarget.JOINT_NAMES},
                             description=f"Saved from '{arm.name}'")
        path = os.path.join(str(retarget.user_map_dir()), bpy.path.clean_name(self.name) + ".json")
        m.save_json(path)
        self.report({"INFO"}, f"Saved {path}: fill in the empty bone names, then pick '{self.name}' as Bone Map")
        return {"FINISHED"}


# --------------------------------------------------------------------------------------
# The bone-map editor (rows on window_manager.nifty.bone_rows, one per NIFTY joint)


def editor_rows(context) -> dict[str, str]:
    """The editor's rows as our joint -> bone name ('' for none)."""
    return {r.joint: r.bone for r in context.window_manager.nifty.bone_rows}


def _fill_source_items(self, context):
    from . import retarget

    sync_user_map_dir(context)
    items = [("AUTO", "Auto-detect", "The map detected from the bone names"),
             ("EMPTY", "Empty", "Clear every row")]
    try:
        maps = retarget.load_bone_maps()
    except Exception:  # a broken built-in map must not break the menu
        maps = {}
    for name, m in sorted(maps.items()):
        items.append((name, name, m.description or name))
    _FILL_ITEMS[:] = items
    return _FILL_ITEMS


_FILL_ITEMS: list = []  # kept alive for Blender (see properties._BONE_MAP_ITEMS)


def _is_builtin(bone_map) -> bool:
    from pathlib import Path

    from . import retarget

    return bool(bone_map.path) and Path(bone_map.path).resolve().parent == retarget.BUILTIN_MAP_DIR


class _BoneMapEditorBase:
    @classmethod
    def poll(cls, context):
        from . import bridge

        if bridge.default_armature(context, context.scene.nifty) is None:
            cls.poll_message_set("Pick a Character (an armature) first")
            return False
        return True

    @staticmethod
    def _armature(context):
        from . import bridge

        return bridge.default_armature(context, context.scene.nifty)


class NIFTY_OT_bone_map_fill(_BoneMapEditorBase, bpy.types.Operator):
    """Fill the bone-map editor for the character: auto-detected, from a map, or empty"""

    bl_idname = "nifty.bone_map_fill"
    bl_label = "Fill Bone Map"
    bl_property = "source"

    source: EnumProperty(name="From", items=_fill_source_items)

    def execute(self, context):
        from . import retarget

        sync_user_map_dir(context)
        arm = self._armature(context)
        names = [b.name for b in arm.data.bones]
        maps = retarget.load_bone_maps()
        if self.source == "AUTO":
            found = retarget.detect_bone_map(names, maps)
            if found is None:
                self.report({"ERROR"}, retarget.unmappable_message(arm.name, names, maps)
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
        import json

        bones = source.resolve(names) if source is not None else {}
        label = source.name if source is not None else "nothing"
        wm = context.window_manager.nifty
        wm.bone_map_extras = json.dumps(retarget.map_extras(source, names)) if source is not None else ""
        wm.bone_rows.clear()
        for joint in retarget.JOINT_NAMES:
            row = wm.bone_rows.add()
            row.joint, row.bone = joint, bones.get(joint, "")
        wm.bone_rows_armature = arm.name
        if self.source not in ("AUTO", "EMPTY") and not _is_builtin(maps[self.source]):
            wm.bone_map_name = self.source  # editing a preset: save it back under its name
        elif wm.bone_map_name in ("", "My Rig"):
            wm.bone_map_name = arm.name
        empty = [j for j in retarget.JOINT_NAMES if j not in bones]
        self.report({"INFO"}, f"Filled {len(bones)} of {len(retarget.JOINT_NAMES)} joints from {label}"
                              + (f"; empty: {', '.join(empty)}" if empty else ""))
        return {"FINISHED"}


def _check_editor(context, arm):
    from . import retarget

    wm = context.window_manager.nifty
    if len(wm.bone_rows) == 0 or wm.bone_rows_armature != arm.name:
        raise retarget.RetargetError(
            f"the bone-map editor has no rows for '{arm.name}': "
            "fill it first (Fill From > Auto-detect, a map or Empty)")
    return retarget.check_bone_rows(editor_rows(context), [b.name for b in arm.data.bones])


class NIFTY_OT_bone_map_validate(_BoneMapEditorBase, bpy.types.Operator):
    """Check the edited bone map: which joints are missing or share a bone"""

    bl_idname = "nifty.bone_map_validate"
    bl_label = "Check Bone Map"

    def execute(self, context):
        from . import retarget

        arm = self._armature(context)
        try:
            check = _check_editor(context, arm)
        except retarget.RetargetError as exc:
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
        import os

        from . import bridge, retarget

        sync_user_map_dir(context)
        arm = self._armature(context)
        name = (self.name or context.window_manager.nifty.bone_map_name).strip()
        try:
            check = _check_editor(context, arm)
            if not check.ok:
                raise retarget.RetargetError(
                    f"not saved, the bone map for '{arm.name}' has problems: {check.message()}")
            if not name:
                raise retarget.RetargetError("give the preset a name (Preset Name)")
            if name in {retarget.BoneMap.from_json(p).name for p in retarget.BUILTIN_MAP_DIR.glob("*.json")}:
                raise retarget.RetargetError(f"'{name}' is a built-in bone map: save the preset under another name")
            folder = retarget.user_map_dir()
            if folder is None:
                raise retarget.RetargetError("no preset folder: set the Cache folder in the add-on's preferences")
            import json

            extras = json.loads(context.window_manager.nifty.bone_map_extras or "{}")
            m = retarget.map_from_rows(name, editor_rows(context),
                                       description=f"Made in the bone-map editor for '{arm.name}'", extras=extras)
            # The rest pose must work with this map too (e.g. two joints on one head).
            retarget.align_rest(retarget.read_rig_rest(arm, m).joint_rest, bridge.template_offsets())
            path = os.path.join(str(folder), bpy.path.clean_name(name) + ".json")
            m.save_json(path)
        except Exception as exc:  # noqa: BLE001
            if not bridge.is_user_error(exc) and not isinstance(exc, OSError):
                raise
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Saved the bone map '{name}' to {path}; Bone Map > Auto now detects it "
                              "(or pick it by name)")
        return {"FINISHED"}


CLASSES = (
    NIFTY_OT_generate_sit,
    NIFTY_OT_generate_lift,
    NIFTY_OT_preview_sit,
    NIFTY_OT_preview_lift,
    NIFTY_OT_apply_candidate,
    NIFTY_OT_preview_pick,
    NIFTY_OT_clear_preview,
    NIFTY_OT_add_character,
    NIFTY_OT_add_object,
    NIFTY_OT_save_bone_map,
    NIFTY_OT_bone_map_fill,
    NIFTY_OT_bone_map_validate,
    NIFTY_OT_bone_map_save_edited,
)
