"""Shared helpers of the add-on tests (bpy 4.5 wheel): a registered add-on, a fresh empty
scene per test (its new jobs using the TEST STAND-IN generator, tests/addon/addon_standin.py,
unless a test asks for the product's), a dump of the scene to compare before/after, and
rigs built to order (Rigify-, Mixamo-, SMPL-named, T- or A-pose, facing +Y or -Y, Y-up
bones, scaled)."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

bpy = pytest.importorskip("bpy")

# Keying tests use the TEST STAND-IN generator (a captured CMU sit clip moved so it ends
# on the chair): it needs no trained weights and is deterministic and fast. fresh_scene()
# installs it on the registered add-on (the job runner's generator hook); a test that
# wants the real model sets USE_STANDIN[0] = False (see test_addon_model.py).
USE_STANDIN = [True]

_REGISTERED = [False]
_EXIT_STATUS = [None]


def _hard_exit():
    """bpy 4.5 can deadlock in its C++ exit handlers (the audio device's delayed-close
    thread waits on a condition variable that the exit destroys): once pytest is done,
    flush and leave without running them."""
    if _EXIT_STATUS[0] is None:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_EXIT_STATUS[0])


class _ExitGuard:
    def pytest_sessionfinish(self, session, exitstatus):
        _EXIT_STATUS[0] = int(exitstatus)

    def pytest_unconfigure(self, config):
        import atexit

        atexit.register(_hard_exit)


@pytest.fixture(scope="session", autouse=True)
def bpy_exit_guard(request):
    """Import this into every module that uses bpy (see _hard_exit)."""
    if not request.config.pluginmanager.has_plugin("nifty-bpy-exit-guard"):
        request.config.pluginmanager.register(_ExitGuard(), "nifty-bpy-exit-guard")
    yield


def ensure_registered():
    import nifty_blender
    from nifty_blender import runtime

    if not _REGISTERED[0] or runtime.state() is None:
        nifty_blender.register()
        _REGISTERED[0] = True
    return nifty_blender


def use_generator(standin: bool) -> None:
    """New jobs of the registered add-on use the stand-in (True) or the product's model."""
    import addon_standin
    from nifty_blender import runtime

    if standin:
        addon_standin.install()
    else:
        runtime.state().generator = None


def fresh_scene(fps: int = 30):
    """An empty factory scene (its frame rate set to ``fps``; factory default is 24);
    new jobs use the stand-in generator unless USE_STANDIN[0] is False."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    ensure_registered()
    use_generator(USE_STANDIN[0])
    scene = bpy.context.scene
    scene.render.fps = fps
    scene.render.fps_base = 1.0
    return scene


def scene_dump() -> dict:
    """Everything a generation could change: data-block counts and names, objects with
    their transforms, parents, data and animation, actions with their curves, the scene's
    frame range and selection."""
    bpy.context.view_layer.update()  # evaluated transforms, as any read would see them
    d = bpy.data
    out = {}
    for attr in ("objects", "meshes", "armatures", "actions", "materials", "collections", "cameras",
                 "lights", "images", "node_groups", "texts", "libraries", "scenes", "worlds"):
        coll = getattr(d, attr)
        out[attr] = sorted(x.name for x in coll)
    objs = {}
    for o in d.objects:
        anim = o.animation_data
        objs[o.name] = {
            "type": o.type,
            "matrix": np.round(np.array(o.matrix_world), 6).tolist(),
            "parent": o.parent.name if o.parent else None,
            "data": o.data.name if o.data else None,
            "action": anim.action.name if anim and anim.action else None,
            "nla": [t.name for t in anim.nla_tracks] if anim else [],
            "pose": (np.round([list(pb.matrix_basis) for pb in o.pose.bones], 6).tolist() if o.pose else None),
            "selected": o.select_get(),
        }
    out["object_state"] = objs
    acts = {}
    for a in d.actions:
        curves = []
        for slot in getattr(a, "slots", []):
            for layer in a.layers:
                for strip in layer.strips:
                    bag = strip.channelbag(slot)
                    if bag is not None:
                        curves += [(fc.data_path, fc.array_index, len(fc.keyframe_points)) for fc in bag.fcurves]
        acts[a.name] = sorted(curves)
    out["action_curves"] = acts
    sc = bpy.context.scene
    out["frames"] = (sc.frame_start, sc.frame_end, sc.frame_current, sc.render.fps)
    return out


# ---------------------------------------------------------------------------------------
# Rigs built to order

RIGIFY_NAMES = {
    "pelvis": "spine", "left_hip": "thigh.L", "right_hip": "thigh.R", "spine1": "spine.001",
    "left_knee": "shin.L", "right_knee": "shin.R", "spine2": "spine.002", "left_ankle": "foot.L",
    "right_ankle": "foot.R", "spine3": "spine.003", "left_foot": "toe.L", "right_foot": "toe.R",
    "neck": "spine.004", "left_collar": "shoulder.L", "right_collar": "shoulder.R", "head": "spine.006",
    "left_shoulder": "upper_arm.L", "right_shoulder": "upper_arm.R", "left_elbow": "forearm.L",
    "right_elbow": "forearm.R", "left_wrist": "hand.L", "right_wrist": "hand.R",
}
MIXAMO_NAMES = {
    "pelvis": "Hips", "left_hip": "LeftUpLeg", "right_hip": "RightUpLeg", "spine1": "Spine",
    "left_knee": "LeftLeg", "right_knee": "RightLeg", "spine2": "Spine1", "left_ankle": "LeftFoot",
    "right_ankle": "RightFoot", "spine3": "Spine2", "left_foot": "LeftToeBase", "right_foot": "RightToeBase",
    "neck": "Neck", "left_collar": "LeftShoulder", "right_collar": "RightShoulder", "head": "Head",
    "left_shoulder": "LeftArm", "right_shoulder": "RightArm", "left_elbow": "LeftForeArm",
    "right_elbow": "RightForeArm", "left_wrist": "LeftHand", "right_wrist": "RightHand",
}
MIXAMO_NAMES = {k: "mixamorig:" + v for k, v in MIXAMO_NAMES.items()}


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def _rot_axis(axis, a):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * k @ k


def rest_joints_for(skeleton_offsets, *, a_pose_deg=0.0, facing="+y", y_up=False, units=1.0):
    """(22, 3) armature-space rest joints of our skeleton, in a chosen convention."""
    from nifty_blender.joints import PARENTS

    off = np.array(skeleton_offsets, dtype=float).copy()
    pos = np.zeros((22, 3))
    # A-pose: the arms (shoulder joint onwards) swing down about the facing axis.
    arm = {"left": (16, 18, 20), "right": (17, 19, 21)}
    swing = {"left": _rot_axis([0, 1, 0], -math.radians(a_pose_deg)),
             "right": _rot_axis([0, 1, 0], math.radians(a_pose_deg))}
    for k in range(1, 22):
        pos[k] = pos[PARENTS[k]] + off[k]
    for side, (s, e, w) in arm.items():
        for j in (e, w):
            pos[j] = pos[s] + swing[side] @ (pos[j] - pos[s])
    pos[:, 2] += 1.0  # pelvis 1 m up (roughly; the feet go a little below/above 0)
    if facing == "-y":
        pos = pos @ _rot_z(math.pi).T
    if y_up:  # Z-up body in a Y-up armature space (like an FBX import): z -> y, y -> -z
        pos = pos @ _rot_x(-math.pi / 2).T
    return pos * units


def build_rig(name, names: dict, rest: np.ndarray, *, roll_seed=0, extra_root: str | None = None,
              drop: tuple = ()):
    """An armature whose bones are named by ``names`` (our joint -> bone), heads at
    ``rest`` (armature space), tails toward the primary child, random rolls, parented
    like our skeleton (optionally under an extra unmapped root bone)."""
    from nifty_blender.joints import JOINT_NAMES, PARENTS, PRIMARY_CHILD

    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    bpy.context.collection.objects.link(obj)
    view_layer = bpy.context.view_layer
    view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    rng = np.random.default_rng(roll_seed)
    eb = data.edit_bones
    made = {}
    root = None
    if extra_root:
        root = eb.new(extra_root)
        root.head = (0, 0, 0)
        root.tail = (0, 0, 0.3 * np.linalg.norm(rest[15] - rest[0])) if np.ptp(rest[:, 2]) > np.ptp(rest[:, 1]) else (0, 0.3, 0)
    scale = float(np.linalg.norm(rest[15] - rest[0]))
    for j, joint in enumerate(JOINT_NAMES):
        if joint in drop:
            continue
        b = eb.new(names[joint])
        b.head = rest[j].tolist()
        c = PRIMARY_CHILD[j]
        while c != -1 and JOINT_NAMES[c] in drop:
            c = PRIMARY_CHILD[c]
        if c != -1:
            tail = rest[c]
        else:
            d = rest[j] - rest[PARENTS[j]]
            tail = rest[j] + d / np.linalg.norm(d) * 0.1 * scale
        b.tail = tail.tolist()
        b.roll = float(rng.uniform(-math.pi, math.pi))
        made[j] = b
    for j, b in made.items():
        p = PARENTS[j]
        while p >= 0 and p not in made:
            p = PARENTS[p]
        b.parent = made[p] if p >= 0 else root
    bpy.ops.object.mode_set(mode="OBJECT")
    return obj


def add_chair(location=(0.0, 1.5, 0.0), yaw=0.0, kind="chair"):
    from nifty_blender.scene_make import add_library_object

    obj, item = add_library_object(bpy.context, kind, 0, location, yaw)
    return obj, item


def character_facing(kind: str, location, yaw: float = math.pi):
    """A fresh scene's NIFTY character and a library object (``add_chair``) set as the
    panel's target and character, its front (local +Y) the object's front: (rig, object)."""
    fresh_scene()
    bpy.ops.nifty.add_character()
    rig = bpy.context.object
    obj, _ = add_chair(location, yaw, kind=kind)
    s = bpy.context.scene.nifty
    s.target, s.character, s.object_front = obj, rig, "POS_Y"
    return rig, obj


def world_heads(obj, frame) -> dict:
    bpy.context.scene.frame_set(int(frame))
    w = np.array(obj.matrix_world)
    return {pb.name: w[:3, :3] @ np.array(pb.head) + w[:3, 3] for pb in obj.pose.bones}
