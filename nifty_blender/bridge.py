"""The one place where the add-on meets ``core``: Blender data -> numpy -> core -> numpy
-> Blender data (the split of glTF-Blender-IO's ``blender/`` and ``io/``).

Operators, the batch runner and the panel call the functions here; nothing else in the
add-on imports ``core``. ``core`` (and with it torch) is imported lazily, on the first
generation, so enabling the extension stays fast. In the built extension ``core`` is
vendored as the private sub-package ``_nifty_core`` (see build.py); in a source checkout
the top-level ``core`` package is used.

Errors: everything a user can cause raises ``core``'s :class:`NiftyError` (or a subclass)
with a message that says what to do; operators report it and cancel. Nothing here
writes to the scene before the generated motion is keyed (:meth:`GenerationJob.apply`),
so a cancelled or failed job leaves the file untouched.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import math
import os
import time
from dataclasses import dataclass, field

import bpy
import numpy as np

from . import foot_cleanup, retarget

ACTIONS = ("sit", "lift")
#: Which generator produces motions: "nifty" (core.diffusion, the product) or
#: "mocap-standin" (TEST STAND-IN: a captured CMU clip moved so that it ends at the
#: object; chosen only by setting NIFTY_GENERATOR=mocap-standin).
GENERATOR_ENV = "NIFTY_GENERATOR"


# --------------------------------------------------------------------------------------
# core access


def _core_root() -> str:
    vendored = f"{__package__}._nifty_core"
    if __package__ and importlib.util.find_spec(vendored) is not None:
        return vendored
    return "core"


def core(name: str):
    """Import ``core.<name>`` (or the vendored copy inside the built extension)."""
    return importlib.import_module(f"{_core_root()}.{name}")


def errors():
    return core("errors")


def NiftyError():  # noqa: N802 - reads like the class
    return errors().NiftyError


def input_error(message: str):
    return errors().InputError(message)


def mesh_error(message: str):
    return errors().MeshError(message)


def is_user_error(exc: BaseException) -> bool:
    """True for errors the user can act on (core's NiftyError, retarget's errors): the
    operators report these and cancel; anything else is a bug and propagates."""
    import sys

    if isinstance(exc, retarget.RetargetError):
        return True
    mod = sys.modules.get(_core_root() + ".errors")
    return mod is not None and isinstance(exc, mod.NiftyError)


def check_template_layout() -> None:
    """The joint names and parents duplicated in retarget equal core's (a test calls it)."""
    sk = core("skeleton")
    assert tuple(sk.JOINT_NAMES) == retarget.JOINT_NAMES
    assert tuple(sk.PARENTS) == retarget.PARENTS


def template_offsets() -> np.ndarray:
    return np.asarray(core("skeleton").Skeleton.template().offsets)


def configure_torch(device: str, threads: int) -> str:
    """Apply the preferences to torch; returns the device actually used (and why not)."""
    import torch

    if threads > 0:
        torch.set_num_threads(int(threads))
    if device == "CUDA" and torch.cuda.is_available():
        return "cuda"
    if device == "MPS" and getattr(torch.backends, "mps", None) is not None and torch.backends.mps.is_available():
        return "mps"
    return "cpu"


# --------------------------------------------------------------------------------------
# Blender -> numpy


def mesh_world_arrays(obj, depsgraph=None) -> tuple[np.ndarray, np.ndarray]:
    """The evaluated mesh of ``obj`` (modifiers applied) as world-space triangles:
    vertices (V, 3) float64 metres and faces (T, 3) int64.

    Read in bulk, with no Python loop over faces: the positions and face corners from
    their attribute arrays, the triangles split with numpy (see :func:`mesh_triangles`);
    about 0.7 s for 2 million quads (4 million triangles), where reading Blender's loop
    triangles alone takes 1.1 s."""
    if depsgraph is None:
        depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        co = _read_array(mesh.attributes, "position", "vector", np.float32, 3 * len(mesh.vertices))
        if co is None:
            co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
            mesh.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3)
        tris = mesh_triangles(mesh, co)
    finally:
        evaluated.to_mesh_clear()
    world = np.array(obj.matrix_world, dtype=np.float64)
    vertices = co.astype(np.float64) @ world[:3, :3].T + world[:3, 3]
    return vertices, tris


def _read_array(attributes, name: str, prop: str, dtype, size: int):
    """An attribute's values in one call (``None`` when the mesh lacks it, e.g. the
    internal ``.corner_vert`` of another Blender version): far faster than the same
    values through ``mesh.vertices`` / ``mesh.loops``."""
    attr = attributes.get(name)
    if attr is None or len(attr.data) * (3 if prop == "vector" else 1) != size:
        return None
    out = np.empty(size, dtype=dtype)
    attr.data.foreach_get(prop, out)
    return out


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays (np.cross is slower on long arrays)."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def mesh_triangles(mesh, co: np.ndarray | None = None) -> np.ndarray:
    """(T, 3) int64 vertex indices of ``mesh``'s triangles, face by face in face order.

    Triangles and quads (nearly every big mesh: scans, sculpts, subdivided models) are
    split here with numpy from the face corners: a triangle as it is, a quad along its
    0-2 diagonal unless that folds it (a concave quad: then along 1-3), as Blender does.
    A mesh with any n-gon uses Blender's own loop triangles (they handle concave n-gons;
    slower, about 1 s per 4 million triangles). ``co``: the (V, 3) vertex positions,
    when already read."""
    npoly, nloop = len(mesh.polygons), len(mesh.loops)
    if npoly == 0:
        return np.zeros((0, 3), dtype=np.int64)
    start = np.empty(npoly, dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", start)
    total = np.diff(np.append(start, nloop))
    if total.min() < 3 or total.sum() != nloop:  # not stored in order: ask for the sizes
        total = np.empty(npoly, dtype=np.int32)
        mesh.polygons.foreach_get("loop_total", total)
    if total.max() > 4:
        mesh.calc_loop_triangles()
        tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("vertices", tris)
        return tris.reshape(-1, 3).astype(np.int64)
    corner = _read_array(mesh.attributes, ".corner_vert", "value", np.int32, nloop)
    if corner is None:
        corner = np.empty(nloop, dtype=np.int32)
        mesh.loops.foreach_get("vertex_index", corner)
    if co is None:
        co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3)
    ntri = total - 2
    first = np.cumsum(ntri) - ntri  # each face's first triangle
    in_order = start[0] == 0 and int(total.sum()) == nloop and bool((np.diff(start) == total[:-1]).all())
    if in_order and (total == 3).all():  # all triangles (scans, exports)
        return corner.reshape(-1, 3).astype(np.int64)
    if in_order and (total == 4).all():  # all quads (subdivided, sculpted): split 0-2
        q = corner.reshape(-1, 4)
        out = q[:, [0, 1, 2, 0, 2, 3]].reshape(-1, 3).astype(np.int64)
        quad = np.arange(npoly)
    else:  # a fan per face (a triangle, or a quad split 0-2)
        face = np.repeat(np.arange(npoly, dtype=np.int32), ntri)
        fan = np.arange(len(face), dtype=np.int32) - first[face]
        s = start[face]
        out = np.empty((len(face), 3), dtype=np.int64)
        out[:, 0] = corner[s]
        out[:, 1] = corner[s + fan + 1]
        out[:, 2] = corner[s + fan + 2]
        quad = np.flatnonzero(total == 4)
        q = corner[start[quad, None] + np.arange(4, dtype=np.int32)] if len(quad) else None
    if len(quad):  # the quads that the 0-2 diagonal folds (concave at corner 1 or 3): split 1-3
        p = np.take(co, q, axis=0)  # (Q, 4, 3)
        d1, d2, d3 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]
        fold = np.einsum("ij,ij->i", _cross(d1, d2), _cross(d2, d3)) < 0
        if fold.any():
            rows, qf = first[quad[fold]], q[fold]
            out[rows] = qf[:, [0, 1, 3]]
            out[rows + 1] = qf[:, [1, 2, 3]]
    return out


def check_target(obj, action: str) -> None:
    """Raise MeshError/InputError for targets that cannot be used (before any heavy work)."""
    verb = "sit on" if action == "sit" else "lift"
    if obj is None:
        raise input_error(
            f"no target object: select the mesh to {verb} (or pick it in NIFTY panel > Target)")
    if obj.type != "MESH":
        raise input_error(
            f"the target '{obj.name}' is a {obj.type.lower()}, not a mesh: pick a mesh object to {verb}")
    if np.linalg.det(np.array(obj.matrix_world)[:3, :3]) < 0:
        raise mesh_error(
            f"the target '{obj.name}' has a negative (mirroring) scale, which turns its surface inside out: "
            "make the scale positive or apply it (Object > Apply > Scale), then generate again")
    if len(obj.data.polygons) == 0:
        raise mesh_error(f"the target '{obj.name}' has no faces: give it a surface (or pick another object)")


def start_from_armature(obj, rig: retarget.RigRest) -> tuple[tuple[float, float], float]:
    """Where the character stands (pelvis on the floor) and faces, at the current frame:
    (x, y) and the yaw in degrees about +Z (0 = facing world +Y)."""
    pose = obj.pose.bones
    world = np.array(obj.matrix_world, dtype=np.float64)
    name_of = {j: rig.bones[b] for j, b in rig.joint_bone.items()}

    def head(joint):
        return world[:3, :3] @ np.array(pose[name_of[joint]].head) + world[:3, 3]

    pelvis = head("pelvis")
    across = head("left_hip") - head("right_hip")
    facing = np.array([across[1], -across[0]])
    yaw = math.degrees(math.atan2(-facing[0], facing[1])) if np.linalg.norm(facing) > 1e-9 else 0.0
    return (float(pelvis[0]), float(pelvis[1])), yaw


def start_from_empty(obj) -> tuple[tuple[float, float], float]:
    world = np.array(obj.matrix_world, dtype=np.float64)
    forward = world[:3, 1]
    yaw = math.degrees(math.atan2(-forward[0], forward[1])) if np.linalg.norm(forward[:2]) > 1e-9 else 0.0
    return (float(world[0, 3]), float(world[1, 3])), yaw


def front_to_world(obj, front: str) -> str:
    """The object's front setting ('AUTO' or a local axis like 'NEG_Y') -> the
    generator's world direction ('auto', '+x', '-x', '+y', '-y'), the nearest one."""
    if front == "AUTO":
        return "auto"
    sign = -1.0 if front.startswith("NEG") else 1.0
    axis = {"X": 0, "Y": 1}[front[-1]]
    d = np.array(obj.matrix_world, dtype=np.float64)[:3, axis] * sign
    d = d[:2]
    if np.linalg.norm(d) < 1e-9:
        raise input_error(f"the object's front axis {front} points straight up or down; pick another axis")
    if abs(d[0]) > abs(d[1]):
        return "+x" if d[0] > 0 else "-x"
    return "+y" if d[1] > 0 else "-y"


def front_arrow(obj, front: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(start, end) of the arrow drawn in the viewport for the object's front, world."""
    if obj is None or obj.type != "MESH" or front == "AUTO":
        return None
    sign = -1.0 if front.startswith("NEG") else 1.0
    axis = {"X": 0, "Y": 1}[front[-1]]
    world = np.array(obj.matrix_world, dtype=np.float64)
    d = world[:3, axis] * sign
    d[2] = 0
    n = np.linalg.norm(d)
    if n < 1e-9:
        return None
    corners = np.array([list(c) for c in obj.bound_box]) @ world[:3, :3].T + world[:3, 3]
    centre = corners.mean(0)
    centre[2] = corners[:, 2].min() + 0.02
    radius = float(np.linalg.norm(corners[:, :2].max(0) - corners[:, :2].min(0))) / 2
    return centre, centre + d / n * (radius + 0.4)


# --------------------------------------------------------------------------------------
# The character


@dataclass
class Character:
    obj: object
    bone_map: retarget.BoneMap
    rig: retarget.RigRest
    alignment: retarget.RigAlignment
    bone_lengths: np.ndarray   # (21,) metres, world scale


def resolve_bone_map(obj, choice: str = "AUTO") -> retarget.BoneMap:
    retarget.check_armature(obj)
    maps = retarget.load_bone_maps()
    names = [b.name for b in obj.data.bones]
    if choice and choice != "AUTO":
        if choice not in maps:
            raise retarget.RetargetError(f"the bone map '{choice}' does not exist (any more); pick Auto or another map")
        return maps[choice]
    found = retarget.detect_bone_map(names, maps)
    if found is None:
        raise retarget.RetargetError(retarget.unmappable_message(obj.name, names, maps))
    return found


def character(obj, choice: str = "AUTO") -> Character:
    bone_map = resolve_bone_map(obj, choice)
    rig = retarget.read_rig_rest(obj, bone_map)
    tmpl = template_offsets()
    alignment = retarget.align_rest(rig.joint_rest, tmpl)
    _, scale = retarget.world_rotation_and_scale(rig.world)
    lengths = retarget.rig_bone_lengths(alignment, tmpl, float(scale.mean()))
    if not (np.all(lengths > 0) and np.all(lengths < 2.0)):
        raise retarget.RetargetError(
            f"the character '{obj.name}' measures {lengths.sum():.1f} m of bones: is it in centimetres? "
            "Scale the armature object so the character is human-sized in metres")
    return Character(obj, bone_map, rig, alignment, lengths)


# --------------------------------------------------------------------------------------
# Generation


@dataclass
class Inputs:
    """Everything a generation needs, read from Blender up front (no bpy after this)."""

    action: str
    target_name: str
    armature_name: str
    vertices: np.ndarray
    faces: np.ndarray
    start_xy: tuple[float, float]
    facing_deg: float
    front: str
    num_samples: int
    seed: int
    steps: int
    guidance: float
    cfg: float
    duration_s: float
    frame_start: int
    scene_fps: float
    push_to_nla: bool
    bone_lengths: np.ndarray
    device: str = "CPU"
    threads: int = 0
    weights_dir: str | None = None
    character: Character | None = field(default=None, repr=False)
    clean_up_feet: bool = True


def scene_fps(scene) -> float:
    return float(scene.render.fps) / float(scene.render.fps_base or 1.0)


def gather_inputs(context, settings, action: str, *, target=None, armature=None, prefs=None) -> Inputs:
    """Validate the panel's settings against the scene; raise NiftyError/RetargetError."""
    if action not in ACTIONS:
        raise input_error(f"action must be one of {ACTIONS}, got {action!r}")
    target = target if target is not None else default_target(context, settings)
    armature = armature if armature is not None else default_armature(context, settings)
    check_target(target, action)
    if armature is None:
        raise input_error("no character: add one (NIFTY panel > Add NIFTY Character) or pick an armature")
    char = character(armature, getattr(settings, "bone_map", "AUTO"))
    vertices, faces = mesh_world_arrays(target, context.evaluated_depsgraph_get())
    core("generate").check_mesh(vertices, faces)
    if getattr(settings, "start_mode", "CHARACTER") == "EMPTY":
        if settings.start_empty is None:
            raise input_error("Start is set to an Empty but none is picked: pick one or set Start to Character")
        start_xy, facing = start_from_empty(settings.start_empty)
    else:
        start_xy, facing = start_from_armature(armature, char.rig)
    prefs = prefs or {}
    return Inputs(
        action=action, target_name=target.name, armature_name=armature.name,
        vertices=vertices, faces=faces, start_xy=start_xy, facing_deg=facing,
        front=front_to_world(target, settings.object_front),
        num_samples=int(settings.candidates), seed=int(settings.seed), steps=int(settings.steps),
        guidance=float(settings.guidance), cfg=float(settings.cfg), duration_s=float(settings.duration),
        frame_start=int(context.scene.frame_current), scene_fps=scene_fps(context.scene),
        push_to_nla=bool(settings.push_to_nla), bone_lengths=char.bone_lengths,
        device=prefs.get("device", "CPU"), threads=int(prefs.get("threads", 0)),
        weights_dir=prefs.get("weights_dir") or None, character=char,
        clean_up_feet=bool(getattr(settings, "clean_up_feet", True)),
    )


def default_target(context, settings):
    if settings.target is not None:
        return settings.target
    active = context.active_object
    if active is not None and active.type == "MESH" and active.select_get():
        return active
    meshes = [o for o in context.selected_objects if o.type == "MESH"]
    return meshes[0] if meshes else (active if active is not None and active.type != "ARMATURE" else None)


def default_armature(context, settings):
    if settings.character is not None:
        return settings.character
    active = context.active_object
    if active is not None and active.type == "ARMATURE":
        return active
    rigs = [o for o in context.scene.objects if o.type == "ARMATURE"]
    return rigs[0] if len(rigs) == 1 else None


def _generator_name() -> str:
    return os.environ.get(GENERATOR_ENV, "nifty")


class GenerationJob:
    """A generation split into steps for a modal operator (one sampler step per
    :meth:`step`), then :meth:`apply` keys the chosen candidate. Pure Python and core:
    :meth:`step` never touches bpy."""

    def __init__(self, inputs: Inputs):
        self.inputs = inputs
        self.done = 0
        self.total = max(1, inputs.steps)
        self.result = None
        self.cancelled = False
        self.seconds = 0.0
        self._loop = None
        self.generator = _generator_name()

    def _start(self):
        i = self.inputs
        if self.generator == "mocap-standin":
            self._loop = _mocap_standin_steps(i)
            return
        if self.generator != "nifty":
            raise input_error(f"{GENERATOR_ENV}={self.generator!r} is not a generator (use 'nifty')")
        configure_torch(i.device, i.threads)
        gen = core("generate")
        request = gen.GenerationRequest(
            action=i.action, vertices=i.vertices, faces=i.faces, start_xy=tuple(i.start_xy),
            facing_deg=float(i.facing_deg), bone_lengths=tuple(float(x) for x in i.bone_lengths),
            num_samples=i.num_samples, seed=i.seed, steps=i.steps, guidance=i.guidance, cfg=i.cfg,
            front=i.front, weights_dir=_weights_for(i.weights_dir, i.action),
        )
        self._loop = gen.generate_interaction_steps(request)

    def step(self) -> bool:
        """Advance one sampler step; True while more remain."""
        if self.result is not None:
            return False
        t0 = time.perf_counter()
        try:
            if self._loop is None:
                self._start()
            try:
                s = next(self._loop)
                self.done, self.total = int(s.index), int(s.total)
                return True
            except StopIteration as stop:
                self.result = stop.value
                self.done = self.total
                return False
        finally:
            self.seconds += time.perf_counter() - t0

    def run(self, progress=None) -> None:
        while self.step():
            if progress is not None:
                progress(self.done, self.total)

    @property
    def fraction(self) -> float:
        return min(1.0, self.done / max(1, self.total))

    def cancel(self) -> None:
        self.cancelled = True
        if self._loop is not None:
            self._loop.close()
        self._loop = None

    def apply(self, context, candidate: int | None = None):
        """Key the best (or the given) candidate onto the character; returns the Action."""
        if self.result is None:
            raise input_error("the generation has not finished")
        index = self.result.best if candidate is None else int(candidate)
        motion = self.result.motions[index]
        i = self.inputs
        obj = bpy.data.objects.get(i.armature_name)
        if obj is None:
            raise input_error(f"the character '{i.armature_name}' was deleted during the generation")
        name = f"NIFTY {i.action.capitalize()} {i.target_name}"
        return apply_motion(context, obj, motion, name, i.frame_start, i.push_to_nla, i.character,
                            clean_up_feet=i.clean_up_feet)


def rig_joint_positions(char: Character, motion) -> np.ndarray:
    """(F, 22, 3) joint positions of ``motion`` posed on the character's own skeleton
    (its rest offsets, so its feet, not the motion skeleton's), with the motion's root
    translation (world, metres)."""
    import torch

    sk = core("skeleton")
    _, scale = retarget.world_rotation_and_scale(char.rig.world)
    offsets = retarget.rig_offsets(char.alignment, np.asarray(motion.skeleton.offsets), char.bone_lengths,
                                   float(scale.mean()))
    rig_pos, _ = sk.forward_kinematics(torch.from_numpy(motion.rotation_matrices()),
                                       torch.from_numpy(motion.root_translation), offsets)
    return rig_pos.numpy()


def feet_height_correction(char: Character, motion, positions: np.ndarray,
                           rig_pos: np.ndarray | None = None) -> np.ndarray:
    """(F,) vertical shift that keeps the character's own feet at the motion's foot
    heights: the rig's rest offsets differ a little from the skeleton the motion was made
    for, so its lowest foot joint would float or sink by a few centimetres. Smoothed over
    a few frames so that switching the lowest foot does not jitter."""
    sk = core("skeleton")
    if rig_pos is None:
        rig_pos = rig_joint_positions(char, motion)
    feet = [j for j in sk.FOOT_JOINTS if char.alignment.mapped[j]]
    dz = positions[:, feet, 2].min(1) - rig_pos[:, feet, 2].min(1)
    kernel = np.ones(5) / 5
    padded = np.pad(dz, 2, mode="edge")
    return np.convolve(padded, kernel, mode="valid")


def _weights_for(weights_dir: str | None, action: str) -> str | None:
    if weights_dir and os.path.isdir(os.path.join(weights_dir, action)):
        return os.path.join(weights_dir, action)
    return None


def apply_motion(context, obj, motion, action_name: str, frame_start: int, push_to_nla: bool = False,
                 char: Character | None = None, clean_up_feet: bool = False):
    """Resample ``motion`` (a core Motion, world frame) to the scene's frame rate, retarget
    it onto the armature ``obj`` and key it as a new Action. Returns (action, kept).
    ``clean_up_feet``: pin planted feet (see foot_cleanup; the last frame is kept)."""
    char = char or character(obj)
    fps = scene_fps(context.scene)
    motion = core("motion.resample").resample(motion, fps)
    positions, world_rot = motion.forward_kinematics()
    # Scale to the character: a motion made for another skeleton keeps its path shape,
    # scaled about its start on the floor by the ratio of leg lengths.
    ratio = float(char.bone_lengths[[3, 6]].sum() / max(1e-9, motion.skeleton.bone_lengths[[3, 6]].sum()))
    pelvis = motion.root_translation.copy()
    if abs(ratio - 1.0) > 0.01:
        origin = np.array([pelvis[0, 0], pelvis[0, 1], 0.0])
        pelvis = origin + (pelvis - origin) * ratio
    # The motion's rotations are relative to ITS skeleton's rest directions: measure the
    # rig's rest pose against those (the generator's skeletons have the template's).
    alignment = retarget.align_rest(char.rig.joint_rest, np.asarray(motion.skeleton.offsets))
    char = Character(char.obj, char.bone_map, char.rig, alignment, char.bone_lengths)
    rig_pos = rig_joint_positions(char, motion)
    pelvis = pelvis + feet_height_correction(char, motion, positions, rig_pos)[:, None] * np.array([0.0, 0.0, 1.0])
    if clean_up_feet:
        # The character's joints as they will be keyed (its own skeleton on the final
        # pelvis path): hold its planted toes still by leg IK; the last frame stays.
        keyed = rig_pos - motion.root_translation[:, None] + pelvis[:, None]
        world_rot = foot_cleanup.pin_feet(keyed, world_rot, fps).world_rot
    bases, location = retarget.pose_bases(char.rig, alignment, world_rot, pelvis)
    action, kept = retarget.key_action(obj, char.rig, bases, location, frame_start, action_name, push_to_nla,
                                       getattr(char.bone_map, "properties", None))
    last = frame_start + motion.num_frames - 1
    if context.scene.frame_end < last:
        context.scene.frame_end = last
    return action, kept


# --------------------------------------------------------------------------------------
# TEST STAND-IN generator: a captured CMU clip, moved so that it ends on the object.
# Used only when NIFTY_GENERATOR=mocap-standin (tests of keying and retargeting, which
# need a realistic motion ending at the object, not the model).

_STANDIN_CLIPS = {"sit": ("sit/13_01.bvh", "sit/14_27.bvh", "sit/13_02.bvh"),
                  "lift": ()}


@dataclass
class StandInResult:
    motions: tuple
    scores: np.ndarray
    best: int
    fronts: tuple


@dataclass(frozen=True)
class _Step:
    index: int
    total: int


@functools.lru_cache(maxsize=8)
def _load_clip(path: str):
    cmu = core("factory.mocap.cmu")
    folder = core("factory.mocap.cached_set").default_mocap_dir()
    if folder is None:
        raise input_error("the mocap stand-in needs ../shared/mocap/cmu (or NIFTY_MOCAP_DIR)")
    name = os.path.basename(path)[:-4]
    info = cmu.ClipInfo(path, name, name.split("_")[0], path.split("/")[0], "")
    return cmu.load_cmu_clip(folder, info).motion


def _lift_clips() -> tuple[str, ...]:
    folder = core("factory.mocap.cached_set").default_mocap_dir()
    if folder is None:
        return ()
    return tuple(sorted(f"lift/{n}" for n in os.listdir(os.path.join(folder, "lift")) if n.endswith(".bvh")))[:3]


def _seat_estimate(vertices, faces):
    """Height and xy centre of the largest upward-facing surface 0.2-1.0 m up."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = np.linalg.norm(n, axis=1) / 2
    nz = n[:, 2] / np.maximum(2 * area, 1e-12)
    centre = tri.mean(1)
    up = (nz > 0.9) & (centre[:, 2] > 0.15) & (centre[:, 2] < 1.0)
    if not up.any():
        up = nz > 0.9
    if not up.any():
        return float(vertices[:, 2].max()), vertices[:, :2].mean(0)
    bins = np.round(centre[up, 2] / 0.02)
    best = max(set(bins.tolist()), key=lambda b: area[up][bins == b].sum())
    sel = np.where(up)[0][bins == best]
    w = area[sel]
    return float(np.average(centre[sel, 2], weights=w)), np.average(centre[sel, :2], axis=0, weights=w)


def _mocap_standin_steps(i: Inputs):
    """TEST STAND-IN (see above). Yields like the sampler, returns a result."""
    motion_mod = core("motion.motion")
    sk = core("skeleton")
    canonical = core("motion.canonical")
    skeleton = sk.Skeleton.from_bone_lengths(i.bone_lengths)
    paths = _STANDIN_CLIPS["sit"] if i.action == "sit" else _lift_clips()
    if not paths:
        raise input_error("no stand-in clips for this action")
    total = max(1, i.steps)
    rng = np.random.default_rng(i.seed)
    order = rng.permutation(len(paths))
    seat_z, seat_xy = _seat_estimate(i.vertices, i.faces)
    lo, hi = i.vertices.min(0), i.vertices.max(0)
    centre = (lo[:2] + hi[:2]) / 2
    to_start = np.asarray(i.start_xy) - centre
    if np.linalg.norm(to_start) > core("generate").MAX_START_DISTANCE_M:
        raise input_error(f"the character starts {np.linalg.norm(to_start):.1f} m from the object; "
                          "move it within 5 m")
    if i.front != "auto":
        front = np.array({"+x": (1, 0), "-x": (-1, 0), "+y": (0, 1), "-y": (0, -1)}[i.front], dtype=float)
    else:
        front = to_start / max(np.linalg.norm(to_start), 1e-9)
    motions = []
    for k in range(i.num_samples):
        clip = _load_clip(paths[order[k % len(paths)]])
        joints = clip.joints()
        if i.action == "sit":
            # settled: the lowest pelvis among the first two thirds of the clip
            end = int(np.argmin(joints[: max(2, 2 * len(joints) // 3), 0, 2]))
        else:
            wrists = joints[:, [20, 21], 2].mean(1)
            end = int(np.argmin(wrists[: max(2, 2 * len(joints) // 3)]))
        n = int(round(i.duration_s * 30)) + 1
        begin = max(0, end + 1 - n)
        m = clip.slice(begin, end + 1)
        scale = skeleton.pelvis_height() / clip.skeleton.pelvis_height()
        m = motion_mod.Motion(m.rotations, m.root_translation * scale, skeleton, 30.0)
        j = m.joints()
        last_facing = canonical.facing_direction(j[-1])
        want = front if i.action == "sit" else -front
        yaw = math.atan2(want[1], want[0]) - math.atan2(last_facing[1], last_facing[0])
        moved = canonical.FloorTransform(yaw, (0.0, 0.0)).apply_motion(m)
        j = moved.joints()
        if i.action == "sit":
            goal_xy = seat_xy
        else:
            goal_xy = centre + front * (0.25 + 0.5 * float(np.abs(hi[:2] - lo[:2]).max()))
        trans = moved.root_translation.copy()
        trans[:, :2] += goal_xy - trans[-1, :2]
        trans[:, 2] -= j[0][list(sk.FOOT_JOINTS), 2].min()  # feet on the floor at the start
        if i.action == "sit":
            # pelvis 9 cm above the seat at the end, blended in over the last second
            dz = seat_z + 0.09 - trans[-1, 2]
            ramp = np.clip((np.arange(len(trans)) - (len(trans) - 30)) / 30.0, 0.0, 1.0)
            trans[:, 2] += dz * ramp
        motions.append(motion_mod.Motion(moved.rotations, trans, skeleton, 30.0))
    for s in range(total):
        yield _Step(s + 1, total)
    return StandInResult(tuple(motions), np.arange(len(motions), dtype=np.float64), 0,
                         tuple([i.front] * len(motions)))


# --------------------------------------------------------------------------------------
# The viewport preview's data (preview.py draws it; only numpy crosses over)


def skeleton_parents() -> tuple[int, ...]:
    """core's joint parents (-1 for the pelvis), for drawing skeletons."""
    return tuple(int(p) for p in core("skeleton").PARENTS)


def candidate_joints(result) -> np.ndarray:
    """(C, F, 22, 3) float32 world joint positions of a generation's candidates (30 fps).
    Candidates shorter than the longest (the stand-in's clips can be) are padded at the
    start with their first pose, so all end together at the contact."""
    joints = [np.asarray(m.joints(), dtype=np.float32) for m in result.motions]
    frames = max(len(j) for j in joints)
    return np.stack([np.pad(j, ((frames - len(j), 0), (0, 0), (0, 0)), mode="edge") for j in joints])


# --------------------------------------------------------------------------------------
# Creating things: the default character, library objects


def skeleton_rest_joints(shape_skeleton=None) -> np.ndarray:
    sk = core("skeleton")
    skeleton = shape_skeleton or sk.Skeleton.template()
    rest = skeleton.rest_positions()
    return rest - np.array([0.0, 0.0, rest[list(sk.FOOT_JOINTS), 2].min()])


def body_shape():
    """The default body (mesh + weights) from core.body, or None when its asset is missing."""
    try:
        body = core("body")
        return body.load_body_shape()
    except Exception as exc:  # the asset may not be built yet
        if is_user_error(exc) or isinstance(exc, (ImportError, OSError)):
            return None
        raise


def add_character(context, location=(0.0, 0.0, 0.0), name: str = "NIFTY Character", with_body: bool = True):
    """Create the default character: an armature with bones named after our 22 joints,
    T-pose facing +Y (plus the skinned body when core.body's asset is present)."""
    body = body_shape() if with_body else None
    rest = np.asarray(body.rest_joints) if body is not None else skeleton_rest_joints()
    rest = rest - np.array([rest[0, 0], rest[0, 1], 0.0])
    if body is not None:
        rest = rest - np.array([0.0, 0.0, min(0.0, float(np.asarray(body.vertices)[:, 2].min()))])
    arm_data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm_data)
    context.collection.objects.link(obj)
    obj.location = location
    _build_bones(context, obj, rest)
    if body is not None:
        _add_body_mesh(context, obj, body, rest)
    return obj


def _build_bones(context, obj, rest: np.ndarray) -> None:
    view_layer = context.view_layer
    previous_active = view_layer.objects.active
    view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        eb = obj.data.edit_bones
        parents = retarget.PARENTS
        names = retarget.JOINT_NAMES
        children = {j: [c for c in range(22) if parents[c] == j] for j in range(22)}
        created = []
        for j, name in enumerate(names):
            b = eb.new(name)
            head = rest[j]
            kids = children[j]
            if j == 0:
                tail = rest[3]
            elif kids:
                tail = rest[retarget.PRIMARY_CHILD[j]]
            else:
                d = rest[j] - rest[parents[j]]
                tail = rest[j] + d / max(np.linalg.norm(d), 1e-9) * max(0.06, 0.5 * np.linalg.norm(d))
            if name in ("left_foot", "right_foot"):
                tail = rest[j] + np.array([0.0, 0.06, 0.0])
            b.head = head.tolist()
            b.tail = tail.tolist()
            b.roll = 0.0
            created.append(b)
        for j, b in enumerate(created):
            if parents[j] >= 0:
                b.parent = created[parents[j]]
                b.use_connect = False
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
        view_layer.objects.active = previous_active if previous_active is not None else obj


def _add_body_mesh(context, arm_obj, body, rest: np.ndarray) -> None:
    vertices = np.asarray(body.vertices, dtype=np.float64)
    shift = rest[0] - np.asarray(body.rest_joints)[0]
    vertices = vertices + shift
    faces = np.asarray(body.faces, dtype=np.int64)
    mesh = bpy.data.meshes.new(arm_obj.name + " Body")
    mesh.from_pydata(vertices.tolist(), [], faces.tolist())
    mesh.update()
    body_obj = bpy.data.objects.new(arm_obj.name + " Body", mesh)
    context.collection.objects.link(body_obj)
    body_obj.parent = arm_obj
    weights = np.asarray(body.weights)
    for j, name in enumerate(retarget.JOINT_NAMES):
        group = body_obj.vertex_groups.new(name=name)
        idx = np.nonzero(weights[:, j] > 1e-4)[0]
        for v in idx:
            group.add([int(v)], float(weights[v, j]), "REPLACE")
    mod = body_obj.modifiers.new("Armature", "ARMATURE")
    mod.object = arm_obj


def library_kinds(action: str | None = None) -> tuple[str, ...]:
    lib = core("objects.library")
    return tuple(lib.OBJECT_KINDS) if action is None else lib.kinds_for(action)


def add_library_object(context, kind: str, seed: int = 0, location=(0.0, 0.0, 0.0), rotation_z: float = 0.0):
    """A library chair/box/... as a new mesh object (its front is local +Y)."""
    lib = core("objects.library")
    item = lib.make_object(kind, seed)
    mesh = bpy.data.meshes.new(kind.replace("_", " ").title())
    mesh.from_pydata(np.asarray(item.vertices).tolist(), [], np.asarray(item.faces).tolist())
    mesh.update()
    obj = bpy.data.objects.new(mesh.name, mesh)
    context.collection.objects.link(obj)
    obj.location = location
    obj.rotation_euler = (0.0, 0.0, rotation_z)
    return obj, item


# --------------------------------------------------------------------------------------
# Export


def write_bvh(motion, path: str, fps: float | None = None) -> None:
    """Write a core Motion as BVH (our 22 joints, metres -> centimetres, Y up)."""
    bvh = core("io.bvh")
    if fps:
        motion = core("motion.resample").resample(motion, fps)
    sk = core("skeleton")
    # Z-up metres -> Y-up centimetres: x' = x, y' = z, z' = -y
    c = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    local = motion.rotation_matrices()
    local = np.einsum("ij,fkjl,ml->fkim", c, local, c)
    offsets = motion.skeleton.offsets @ c.T * 100.0
    root = motion.root_translation @ c.T * 100.0
    data = bvh.bvh_from_rotations(sk.JOINT_NAMES, sk.PARENTS, offsets, local, root, 1.0 / motion.fps)
    bvh.write_bvh(path, data)
