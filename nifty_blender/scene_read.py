"""Reading the scene: Blender data -> numpy (no core, no torch).

The target mesh as world-space triangles (read in bulk), whether a target can be used,
where the character starts and faces, the object's front, and which target and
character the panel means when none is picked. Nothing here writes to the scene.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import bpy
import numpy as np

from .core_access import core, input_error, mesh_error

if TYPE_CHECKING:
    from .rig_math import RigRest


def scene_fps(scene) -> float:
    return float(scene.render.fps) / float(scene.render.fps_base or 1.0)


def default_target(context, settings):
    """The picked Target, else the selected mesh (the active one first)."""
    if settings.target is not None:
        return settings.target
    active = context.active_object
    if active is not None and active.type == "MESH" and active.select_get():
        return active
    meshes = [o for o in context.selected_objects if o.type == "MESH"]
    return meshes[0] if meshes else (active if active is not None and active.type != "ARMATURE" else None)


def default_armature(context, settings):
    """The picked Character, else the active armature, else the only one in the scene."""
    if settings.character is not None:
        return settings.character
    active = context.active_object
    if active is not None and active.type == "ARMATURE":
        return active
    rigs = [o for o in context.scene.objects if o.type == "ARMATURE"]
    return rigs[0] if len(rigs) == 1 else None


# --------------------------------------------------------------------------------------
# The target mesh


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


def is_body_of(obj, armature) -> bool:
    """True when ``obj`` is deformed by ``armature`` (an Armature modifier on it, or an
    armature-deform parent): the character's own body, not something to sit on."""
    if armature is None or obj is None:
        return False
    if obj.parent is armature and obj.parent_type == "ARMATURE":
        return True
    return any(m.type == "ARMATURE" and m.object is armature for m in getattr(obj, "modifiers", ()))


def check_target(obj, action: str, armature=None, depsgraph=None) -> None:
    """Raise MeshError/InputError for targets that cannot be used (before any heavy work).
    The faces are counted on the evaluated mesh (modifiers and Geometry Nodes applied: a
    Screw or a node tree on an empty base mesh has faces), as :func:`mesh_world_arrays`
    reads it; ``armature``: the character, whose own body is refused."""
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
    if is_body_of(obj, armature):
        raise input_error(
            f"the target '{obj.name}' is the body of the character '{armature.name}' (it deforms with it): "
            f"pick the object to {verb} as the Target")
    if depsgraph is None:
        depsgraph = bpy.context.evaluated_depsgraph_get()
    mesh = obj.evaluated_get(depsgraph).data
    if len(mesh.polygons) == 0:
        after = " after its modifiers" if len(obj.modifiers) else ""
        raise mesh_error(f"the target '{obj.name}' has no faces{after}: give it a surface (or pick another object)")
    from .core_access import core

    # cheap counts, before the mesh is read: each n-gon makes (corners - 2) triangles
    core("mesh_file").check_mesh_size(len(mesh.vertices), len(mesh.loops) - 2 * len(mesh.polygons),
                                      f"the target '{obj.name}'")


# --------------------------------------------------------------------------------------
# Where the character starts, where the object's front is


def start_from_armature(obj, rig: RigRest) -> tuple[tuple[float, float], float]:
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
    full = np.array(obj.matrix_world, dtype=np.float64)[:3, axis] * sign
    d = full[:2]
    # within 0.06 degrees of vertical (Blender's float32 matrices leave ~1e-8 of a turned axis)
    if np.linalg.norm(d) < 1e-3 * max(float(np.linalg.norm(full)), 1e-12):
        raise input_error(f"the object's front axis {front} points straight up or down; pick another axis")
    if abs(d[0]) > abs(d[1]):
        return "+x" if d[0] > 0 else "-x"
    return "+y" if d[1] > 0 else "-y"


_AUTO_FRONTS: dict = {}   # (object, its placement, its mesh, the start) -> (direction (2,), reason)
AUTO_REASONS = {"back": "away from its back", "long side": "a long side, towards the character",
                "facing the person": "the side towards the character"}


def auto_front(obj, toward_xy=None) -> tuple[np.ndarray, str] | None:
    """The front ``--front auto`` finds for ``obj`` (``core.objects.front``: a backrest
    decides, else the side towards the character): (world xy unit direction, reason), or
    None for an object without faces. Cached per object, placement, mesh and start, so the
    panel can ask on every redraw."""
    if obj is None or obj.type != "MESH":
        return None
    data = obj.data
    first = tuple(data.vertices[0].co) if len(data.vertices) else ()
    key = (obj.name, tuple(map(tuple, obj.matrix_world)), data.name, len(data.vertices), len(data.polygons), first,
           tuple(m.name for m in obj.modifiers), None if toward_xy is None else tuple(np.round(toward_xy, 2)))
    if key not in _AUTO_FRONTS:
        vertices, faces = mesh_world_arrays(obj)
        if len(faces) == 0:
            return None
        found = core("front").estimate_front(vertices, faces, None if toward_xy is None else np.asarray(toward_xy))
        if len(_AUTO_FRONTS) > 32:
            _AUTO_FRONTS.clear()
        _AUTO_FRONTS[key] = (np.asarray(found.direction, dtype=np.float64), found.reason)
    return _AUTO_FRONTS[key]


def front_arrow(obj, front: str, toward_xy=None) -> tuple[np.ndarray, np.ndarray] | None:
    """(start, end) of the arrow drawn in the viewport for the object's front, world; for
    Auto, the front the generator will find (``auto_front``; ``toward_xy``: where the
    character starts)."""
    if obj is None or obj.type != "MESH":
        return None
    world = np.array(obj.matrix_world, dtype=np.float64)
    if front == "AUTO":
        found = auto_front(obj, toward_xy)
        if found is None:
            return None
        d = np.array([found[0][0], found[0][1], 0.0])
    else:
        sign = -1.0 if front.startswith("NEG") else 1.0
        axis = {"X": 0, "Y": 1}[front[-1]]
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

