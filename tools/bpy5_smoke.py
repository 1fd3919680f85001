"""Smoke test of the add-on on the bpy 5.0 wheel (Blender 5.0 as a Python module).

Run with a Python that has bpy 5.x installed (``./nifty.sh smoke-bpy5`` sets up
``.venv-bpy5/`` and runs this). On an empty scene it registers the add-on, unregisters
it, registers it again, runs Add NIFTY Character (giving the character an animation of
its own first), adds a library chair with Add Library Object, runs Generate Sit through
the operator's ``execute`` path and checks, through the 5.0 API (layered, slotted
actions: ``action.layers[0].strips[0].channelbag(slot).fcurves``; 5.0 has no
``Action.fcurves``), that a new Action is keyed on the pose bones and plays on the
armature, that the character's own animation is untouched, and, once more with Push
to NLA, that the new action lands on an NLA strip with its slot.

Generation uses the add-on tests' STAND-IN generator (tests/addon/addon_standin.py: a
captured CMU sit clip moved so that it ends on the chair, put on the registered add-on
through the job runner's generator hook) when ``../shared/mocap/cmu`` (or
NIFTY_MOCAP_DIR) is there, else the real model with the shipped weights (few candidates
and steps, to stay quick). ``--generator nifty|mocap-standin`` chooses explicitly.

Prints one JSON line (``"ok": true|false`` plus what was measured) and exits 0 on
success, 1 on a failed check or an error, 2 when bpy is missing or not 5.x
(``--any-version`` runs it anyway, e.g. on 4.5 for comparison).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import traceback
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _leave(result: dict, code: int) -> None:
    print(json.dumps(result, sort_keys=True, default=str))
    sys.stdout.flush()
    sys.stderr.flush()
    # bpy can deadlock in its C++ exit handlers after real scene work (see
    # tests/conftest.py): leave without running them.
    os._exit(code)


class CheckFailed(AssertionError):
    pass


def _standin():
    """tests/addon/addon_standin.py (the stand-in generator lives with the tests)."""
    from test_support import load_test_helper

    return load_test_helper("addon_standin")


def check(cond, what: str, checks: list) -> None:
    checks.append(what)
    if not cond:
        raise CheckFailed(what)


def curves_of(action, slot) -> list:
    """The F-curves of ``slot`` in a layered action (Blender 4.4+; the only kind in 5.0)."""
    out = []
    for layer in action.layers:
        for strip in layer.strips:
            bag = strip.channelbag(slot)
            if bag is not None:
                out.extend(bag.fcurves)
    return out


def curve_dump(action) -> dict:
    """Every key of every slot's curves: to compare an action before and after."""
    dump = {}
    for slot in action.slots:
        for fc in curves_of(action, slot):
            co = [tuple(round(v, 6) for v in kp.co) for kp in fc.keyframe_points]
            dump[f"{slot.identifier}|{fc.data_path}[{fc.array_index}]"] = co
    return dump


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--any-version", action="store_true", help="run even if bpy is not 5.x")
    ap.add_argument("--generator", choices=("auto", "nifty", "mocap-standin"), default="auto",
                    help="auto: the CMU stand-in where the shared mocap is, else the real model")
    args = ap.parse_args(argv)

    result: dict = {"ok": False, "python": sys.version.split()[0]}
    try:
        import bpy
    except ImportError as exc:
        result["error"] = f"bpy is not installed in {sys.executable}: {exc} (run ./nifty.sh smoke-bpy5)"
        _leave(result, 2)
    result["bpy"] = bpy.app.version_string
    if bpy.app.version[0] != 5 and not args.any_version:
        result["error"] = (f"this is the Blender 5.0 smoke test, but {sys.executable} has bpy "
                           f"{bpy.app.version_string}: run it with .venv-bpy5/bin/python "
                           f"(./nifty.sh smoke-bpy5) or pass --any-version")
        _leave(result, 2)

    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    mocap = Path(os.environ.get("NIFTY_MOCAP_DIR") or REPO.parent / "shared" / "mocap" / "cmu")
    generator = args.generator
    if generator == "auto":
        generator = "mocap-standin" if mocap.is_dir() else "nifty"
    result["generator"] = generator

    checks: list = []
    result["checks"] = checks
    stage = "start"
    t_start = time.perf_counter()
    try:
        stage = "factory scene"
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = bpy.context.scene
        scene.render.fps, scene.render.fps_base = 30, 1.0

        stage = "register / unregister / register"
        import nifty_blender

        t = time.perf_counter()
        nifty_blender.register()
        result["register_s"] = round(time.perf_counter() - t, 3)
        check(hasattr(bpy.types.Scene, "nifty") and hasattr(bpy.ops.nifty, "generate_sit"), "registered", checks)
        check("torch" not in sys.modules, "registering imported no torch", checks)
        nifty_blender.unregister()
        check(not hasattr(bpy.types.Scene, "nifty") and not hasattr(bpy.types, "NIFTY_PT_main"),
              "unregistered", checks)
        nifty_blender.register()
        check(hasattr(bpy.types.Scene, "nifty") and hasattr(bpy.types, "NIFTY_PT_main"), "registered again", checks)
        if generator == "mocap-standin":
            _standin().install()

        stage = "Add NIFTY Character"
        check(bpy.ops.nifty.add_character() == {"FINISHED"}, "add_character finished", checks)
        rig = bpy.context.object
        check(rig is not None and rig.type == "ARMATURE", "add_character made an armature", checks)
        result["character"] = rig.name
        result["character_bones"] = len(rig.pose.bones)

        stage = "the character's own animation"
        # Keyed the ordinary way (Blender makes a slotted action), to check it survives.
        pb = rig.pose.bones[0]
        pb.location = (0.0, 0.0, 0.0)
        pb.keyframe_insert("location", frame=1)
        pb.location = (0.0, 0.1, 0.0)
        pb.keyframe_insert("location", frame=11)
        own = rig.animation_data.action
        check(own is not None and len(own.slots) == 1, "the character's own action is slotted", checks)
        own_name, own_dump = own.name, curve_dump(own)
        check(len(own_dump) == 3 and all(len(v) == 2 for v in own_dump.values()),
              "the character's own action has 3 curves of 2 keys", checks)

        stage = "Add Library Object (chair)"
        scene.cursor.location = (0.0, 1.6, 0.0)
        check(bpy.ops.nifty.add_object(kind="chair") == {"FINISHED"}, "add_object(kind='chair') finished", checks)
        chair = bpy.context.object
        check(chair is not None and chair.type == "MESH" and len(chair.data.polygons) > 0,
              "add_object made a mesh with faces", checks)
        chair.rotation_euler = (0.0, 0.0, math.pi)  # its front (local +Y) towards the character
        scene.frame_set(1)
        s = scene.nifty
        s.target, s.character, s.object_front = chair, rig, "POS_Y"
        if generator == "nifty":  # the real model: keep it quick on a CPU
            s.candidates, s.steps = 2, 4
        actions_before = {a.name for a in bpy.data.actions}

        stage = "Generate Sit"
        t = time.perf_counter()
        ret = bpy.ops.nifty.generate_sit()  # EXEC_DEFAULT: the operator's execute()
        result["generate_s"] = round(time.perf_counter() - t, 2)
        check(ret == {"FINISHED"}, f"generate_sit finished (got {sorted(ret)})", checks)

        stage = "the new Action"
        anim = rig.animation_data
        action = anim.action
        check(action is not None and action.name not in actions_before, "a new Action is assigned", checks)
        result["action"] = action.name
        check(action.name.startswith("NIFTY Sit "), "named 'NIFTY Sit <object>'", checks)
        check(bpy.context.window_manager.nifty.last_action == action.name, "last_action names it", checks)
        result["legacy_action_fcurves_attr"] = hasattr(action, "fcurves")
        check(len(action.slots) == 1 and anim.action_slot == action.slots[0],
              "the action's slot is the armature's action_slot", checks)
        slot = anim.action_slot
        check(len(action.layers) == 1 and len(action.layers[0].strips) == 1, "one layer, one keyframe strip", checks)
        bag = action.layers[0].strips[0].channelbag(slot)
        check(bag is not None and len(bag.fcurves) > 0, "channelbag(slot).fcurves is not empty", checks)
        fcurves = list(bag.fcurves)
        result["fcurves"] = len(fcurves)
        result["groups"] = len(bag.groups)
        keyed_bones = {fc.data_path.split('"')[1] for fc in fcurves if fc.data_path.startswith("pose.bones[")}
        result["keyed_bones"] = len(keyed_bones)
        check(all(fc.data_path.startswith("pose.bones[") for fc in fcurves), "every curve is on a pose bone", checks)
        check(keyed_bones <= set(rig.pose.bones.keys()), "every keyed bone exists", checks)
        check(len(keyed_bones) >= 22, f"at least 22 bones keyed (got {len(keyed_bones)})", checks)
        rot = [fc for fc in fcurves if ".rotation_" in fc.data_path]
        loc = [fc for fc in fcurves if fc.data_path.endswith(".location")]
        check(len(rot) >= 22 * 3 and len(loc) == 3, "rotation curves on the bones, location on the root", checks)
        first, last = (int(round(x)) for x in action.frame_range)
        result["frame_range"] = [first, last]
        nkeys = {len(fc.keyframe_points) for fc in rot + loc}
        check(last - first >= 30 and nkeys == {last - first + 1}, f"one key a frame on every curve ({nkeys})", checks)
        check(all(fc.group is not None and fc.group.name == fc.data_path.split('"')[1] for fc in fcurves),
              "curves grouped by bone", checks)

        stage = "the action plays on the armature"
        import numpy as np

        def pose_at(frame):
            scene.frame_set(frame)
            w = np.array(rig.matrix_world)
            return {p.name: w[:3, :3] @ np.array(p.head) + w[:3, 3] for p in rig.pose.bones}

        start, end = pose_at(first), pose_at(last)
        root = loc[0].data_path.split('"')[1]
        moved = float(np.linalg.norm(end[root][:2] - start[root][:2]))
        result["root_moved_m"] = round(moved, 3)
        seat = np.array(chair.matrix_world.translation)
        result["root_to_chair_end_m"] = round(float(np.linalg.norm(end[root][:2] - seat[:2])), 3)
        result["root_height_end_m"] = round(float(end[root][2]), 3)
        # (The stand-in's clip sits down near where it starts; the model walks up first.)
        check(float(np.linalg.norm(end[root][:2] - seat[:2])) < 0.8, "the root ends near the chair", checks)
        check(not np.allclose(np.array(list(start.values())), np.array(list(end.values()))), "the pose changes", checks)

        stage = "the character's own animation untouched"
        check(own_name in bpy.data.actions, "the character's own action still exists", checks)
        own_after = bpy.data.actions[own_name]
        check(own_after.use_fake_user, "and is kept with a fake user", checks)
        check(curve_dump(own_after) == own_dump, "its keys are unchanged", checks)
        check(own_after is not action, "it is not the generated action", checks)

        stage = "Generate Sit again, pushed to the NLA"
        s.push_to_nla = True
        ret = bpy.ops.nifty.generate_sit()
        check(ret == {"FINISHED"}, "generate_sit with Push to NLA finished", checks)
        check(anim.action is action, "the active action stays", checks)
        check(len(anim.nla_tracks) == 1 and len(anim.nla_tracks[0].strips) == 1, "one NLA track, one strip", checks)
        strip = anim.nla_tracks[0].strips[0]
        pushed = strip.action
        check(pushed is not None and pushed is not action and pushed.name.startswith("NIFTY Sit "),
              "the strip plays a second new action", checks)
        check(strip.action_slot == pushed.slots[0], "the strip's action_slot is the action's slot", checks)
        check(len(curves_of(pushed, strip.action_slot)) == len(fcurves), "with as many curves", checks)
        result["nla_action"] = pushed.name
    except CheckFailed as exc:
        result["failed"] = str(exc)
        result["stage"] = stage
    except Exception as exc:  # noqa: BLE001 - reported in the JSON line
        result["error"] = f"{type(exc).__name__}: {exc}"
        result["traceback"] = traceback.format_exc()
        result["stage"] = stage
    else:
        result["ok"] = True
    result["seconds"] = round(time.perf_counter() - t_start, 2)
    _leave(result, 0 if result["ok"] else 1)


if __name__ == "__main__":
    main()
