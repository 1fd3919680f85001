"""Thin operators (the Pose Library add-on's pattern): read the settings, call the job
runner / scene functions, report. Long work runs in a modal operator, a few sampler
steps per timer tick (:meth:`GenerationJob.step_for`, the same loop as the preview's
regeneration); bpy is only touched on the main thread, and only when the motion is
keyed at the end, so Esc or an error leaves the scene exactly as it was. One generation
is one undo step. The bone-map operators are in :mod:`nifty_blender.operators_bone_map`."""

from __future__ import annotations

import bpy
from bpy.props import IntProperty, StringProperty

from . import preview, runtime
from .progress import progress

TIMER_INTERVAL_S = 0.02


def _settings(context):
    return context.scene.nifty


def why_not_generate(context, action: str) -> str | None:
    """Why Generate Sit/Lift is disabled right now, or None (fast: no core, no torch)."""
    from . import bone_mapping
    from .character import available_bone_maps, bone_map_choice
    from .scene_read import default_armature, default_target

    if context.mode != "OBJECT":
        return "Switch to Object Mode first"
    wm = getattr(context.window_manager, "nifty", None)
    if wm is not None and wm.running:
        return "A generation is running (Esc cancels it)"
    settings = _settings(context)
    target = default_target(context, settings)
    if target is None:
        return f"Select the mesh to {'sit on' if action == 'sit' else 'lift'} (or pick a Target)"
    if target.type != "MESH":
        return f"The target '{target.name}' is not a mesh"
    armature = default_armature(context, settings)
    if armature is None:
        return "Pick a Character (an armature), or add one with Add NIFTY Character"
    if armature.library is not None:  # linked, not overridden (an override's own library is None)
        return f"'{armature.name}' is linked from a library: make a library override first"
    if bone_map_choice(armature, context.scene) == "AUTO":
        maps = available_bone_maps(context)
        if bone_mapping.detect_bone_map([b.name for b in armature.data.bones], maps) is None:
            return f"No bone map fits '{armature.name}': pick or save a Bone Map"
    return None


def _report_user_error(op, exc) -> set:
    """Report a user error and cancel; anything else is a bug and propagates."""
    from .core_access import is_user_error

    if not is_user_error(exc):
        raise exc
    op.report({"ERROR"}, str(exc))
    return {"CANCELLED"}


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
        from .job import new_job

        return new_job(context, self.action)

    def _report_error(self, exc) -> set:
        return _report_user_error(self, exc)

    def _finish(self, context, job) -> set:
        if not self.keys:
            runtime.state().last_job = job
            data = preview.show_job(context, job)
            self.report({"INFO"}, f"Previewing {data.num_candidates} candidates ({job.seconds:.1f} s): "
                                  "pick one in NIFTY > Preview and apply it")
            return {"FINISHED"}
        try:
            action, kept = job.apply(context)
        except Exception as exc:  # noqa: BLE001 - filtered by _report_error
            return self._report_error(exc)
        runtime.state().last_job = job
        preview.show_job(context, job)
        wm = context.window_manager.nifty
        wm.last_action = action.name
        msg = f"Keyed '{action.name}' on '{job.inputs.armature_name}' ({job.seconds:.1f} s)"
        if kept is not None:
            msg += f"; its previous action '{kept.name}' is kept (fake user)"
        if job.generator != "nifty":
            msg += f" [generator: {job.generator}]"
        self.report({"INFO"}, msg)
        if job.frames_note:
            self.report({"WARNING"}, job.frames_note[0].upper() + job.frames_note[1:])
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
        try:
            more = self._job.step_for()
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
    state = runtime.state()
    job = preview.current_job() or (state.last_job if state is not None else None)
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
            return _report_user_error(self, exc)
        if data is not None and data.job is job:
            preview.choose(index)
        runtime.state().last_job = job
        context.window_manager.nifty.last_action = action.name
        self.report({"INFO"}, f"Keyed candidate {index} as '{action.name}'")
        if job.frames_note:
            self.report({"WARNING"}, job.frames_note[0].upper() + job.frames_note[1:])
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
        from .scene_make import add_character

        try:
            obj = add_character(context, tuple(context.scene.cursor.location))
        except Exception as exc:  # noqa: BLE001
            return _report_user_error(self, exc)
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
        from .scene_make import add_library_object

        try:
            obj, _ = add_library_object(context, self.kind, self.seed, tuple(context.scene.cursor.location))
        except Exception as exc:  # noqa: BLE001
            return _report_user_error(self, exc)
        _select_only(context, obj)
        self.report({"INFO"}, f"Added '{obj.name}' ({self.kind}, variant {self.seed})")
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
)
