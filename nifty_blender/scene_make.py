"""Making things in the scene: the default character (an armature with bones named
after NIFTY's 22 joints, plus its skinned body when core's body asset is installed) and
the library objects (chairs, boxes, ...)."""

from __future__ import annotations

import bpy
import numpy as np

from .core_access import core, is_user_error
from .joints import JOINT_NAMES, PARENTS, PRIMARY_CHILD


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
        parents = PARENTS
        names = JOINT_NAMES
        children = {j: [c for c in range(22) if parents[c] == j] for j in range(22)}
        created = []
        for j, name in enumerate(names):
            b = eb.new(name)
            head = rest[j]
            kids = children[j]
            if j == 0:
                tail = rest[3]
            elif kids:
                tail = rest[PRIMARY_CHILD[j]]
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
    for j, name in enumerate(JOINT_NAMES):
        group = body_obj.vertex_groups.new(name=name)
        idx = np.nonzero(weights[:, j] > 1e-4)[0]
        for v in idx:
            group.add([int(v)], float(weights[v, j]), "REPLACE")
    mod = body_obj.modifiers.new("Armature", "ARMATURE")
    mod.object = arm_obj


def library_kinds(action: str | None = None) -> tuple[str, ...]:
    lib = core("library")
    return tuple(lib.OBJECT_KINDS) if action is None else lib.kinds_for(action)


def add_library_object(context, kind: str, seed: int = 0, location=(0.0, 0.0, 0.0), rotation_z: float = 0.0):
    """A library chair/box/... as a new mesh object (its front is local +Y)."""
    lib = core("library")
    item = lib.make_object(kind, seed)
    mesh = bpy.data.meshes.new(kind.replace("_", " ").title())
    mesh.from_pydata(np.asarray(item.vertices).tolist(), [], np.asarray(item.faces).tolist())
    mesh.update()
    obj = bpy.data.objects.new(mesh.name, mesh)
    context.collection.objects.link(obj)
    obj.location = location
    obj.rotation_euler = (0.0, 0.0, rotation_z)
    return obj, item

