"""Reading an armature for retargeting: its bones, rest pose, rotation modes and the
constraints of its bones (bpy data -> :class:`~nifty_blender.rig_math.RigRest`)."""

from __future__ import annotations

import numpy as np

from .bone_mapping import BoneMap
from .core_access import RetargetError
from .joints import JOINT_INDEX
from .rig_constraints import NO_OP_CONSTRAINTS, BoneConstraint
from .rig_math import RigRest


def check_armature(obj) -> None:
    """Raise RetargetError for armatures that cannot be keyed."""
    if obj is None or obj.type != "ARMATURE":
        raise RetargetError("choose an armature as the character (NIFTY panel > Character)")
    # A library override is keyed on the override object (its armature data may stay
    # linked: keying writes only the object's animation); a linked object is refused.
    if obj.library is not None:
        lib = obj.library.filepath
        raise RetargetError(
            f"Armature '{obj.name}' is linked from the library {lib!r} and cannot be animated here: "
            "make a library override (Object > Library Override > Make) or make it local, then try again"
        )


def read_rig_rest(obj, bone_map: BoneMap, template_offsets: np.ndarray | None = None) -> RigRest:
    """Read an armature's rest data for ``bone_map`` (raises RetargetError if unmappable)."""
    check_armature(obj)
    bones = obj.data.bones
    names = [b.name for b in bones]
    missing = bone_map.missing(names)
    if missing:
        raise RetargetError(
            f"the bone map '{bone_map.name}' does not fit armature '{obj.name}': it lacks "
            f"{', '.join(missing)}. Pick another bone map or Auto."
        )
    pose = obj.pose.bones
    # Parents first, and the bones a constraint reads before its owner (a constraint in a
    # dependency cycle is evaluated with its target not yet posed: it is then skipped).
    order: list = []
    state: dict = {}  # name -> 1 while visiting, 2 when placed

    def visit(b):
        if state.get(b.name):
            return
        state[b.name] = 1
        if b.parent is not None:
            visit(b.parent)
            if state.get(b.parent.name) != 2:  # reached from the parent's own constraints
                del state[b.name]
                return
        for t in _constraint_bone_targets(obj, pose[b.name]):
            visit(bones[t])
        state[b.name] = 2
        order.append(b)

    while len(order) < len(bones):
        placed = len(order)
        for b in bones:
            visit(b)
        if len(order) == placed:  # cannot happen (parents form a tree); never loop forever
            order += [b for b in bones if state.get(b.name) != 2]
    index = {b.name: i for i, b in enumerate(order)}
    parent = np.array([index[b.parent.name] if b.parent is not None else -1 for b in order], dtype=np.int64)
    rest = np.array([np.array(b.matrix_local) for b in order], dtype=np.float64)
    inherit = np.array([bool(b.use_inherit_rotation) for b in order])
    resolved = bone_map.resolve(names)
    joint_bone = {j: index[b] for j, b in resolved.items()}
    position_bones = dict(resolved)
    for j, b in bone_map.positions.items():
        for pre in bone_map.prefixes:
            if pre + b in index:
                position_bones[j] = pre + b
                break
    joint_rest = np.full((22, 3), np.nan)
    for j, b in position_bones.items():
        joint_rest[JOINT_INDEX[j]] = np.array(bones[b].head_local)
    modes = tuple(pose[b.name].rotation_mode for b in order)
    constraints = tuple(_read_constraints(obj, pose[b.name], index) for b in order)
    if not any(constraints):
        constraints = ()
    prefix = bone_map.prefix_for(names)
    root_bone = -1
    if bone_map.root_bone and prefix + bone_map.root_bone in index:
        # Only a control above the root joint's bone can carry it.
        candidate, a = index[prefix + bone_map.root_bone], joint_bone[bone_map.root]
        while a >= 0 and a != candidate:
            a = int(parent[a])
        if a == candidate:
            root_bone = candidate
    properties = {}
    for bone, props in bone_map.properties.items():
        pb = pose.get(prefix + bone)
        if pb is None:
            continue
        found = {k: float(v) for k, v in props.items() if k in pb.keys() and isinstance(pb[k], (int, float))}
        if found:
            properties[pb.name] = found
    return RigRest(tuple(b.name for b in order), parent, rest, inherit, joint_bone, joint_rest,
                   np.array(obj.matrix_world, dtype=np.float64), bone_map.root, modes,
                   constraints, root_bone, properties)


def _constraint_bone_targets(obj, pose_bone) -> list[str]:
    """Names of this armature's bones that ``pose_bone``'s active constraints read."""
    out = []
    for c in pose_bone.constraints:
        if c.mute:
            continue
        if c.type == "ARMATURE":
            out += [t.subtarget for t in c.targets if t.target == obj and t.subtarget in obj.data.bones]
        elif getattr(c, "target", None) == obj and getattr(c, "subtarget", "") in obj.data.bones:
            out.append(c.subtarget)
    return out


def _read_constraints(obj, pose_bone, index) -> tuple:
    """``pose_bone``'s active constraints as BoneConstraints (their current influences,
    drivers evaluated)."""
    out = []
    for c in pose_bone.constraints:
        if c.mute or not getattr(c, "is_valid", True) or c.influence <= 0.0:
            continue
        axes = tuple(bool(getattr(c, f"use_{a}", True)) for a in "xyz")
        inverted = any(bool(getattr(c, f"invert_{a}", False)) for a in "xyz")
        common = dict(name=c.name, influence=float(c.influence),
                      owner_space=getattr(c, "owner_space", "WORLD"),
                      target_space=getattr(c, "target_space", "WORLD"),
                      mix_mode=getattr(c, "mix_mode", "REPLACE"), axes=axes, inverted=inverted,
                      use_offset=bool(getattr(c, "use_offset", False)))
        if c.type == "ARMATURE":
            targets = [(t.target, t.subtarget, float(t.weight)) for t in c.targets]
            if targets and all(t == obj and sub in index for t, sub, _ in targets):
                out.append(BoneConstraint("ARMATURE", targets=tuple((index[sub], w) for _, sub, w in targets),
                                          **common))
            else:
                out.append(BoneConstraint("UNSUPPORTED", **common))
            continue
        target = getattr(c, "target", None)
        sub = getattr(c, "subtarget", "")
        if target is None or not hasattr(c, "subtarget"):
            out.append(BoneConstraint(c.type if c.type in NO_OP_CONSTRAINTS else "UNSUPPORTED", **common))
        elif target == obj and sub in index:
            head_tail = float(getattr(c, "head_tail", 0.0)) * float(obj.data.bones[sub].length)
            out.append(BoneConstraint(c.type, target=index[sub], head_tail=head_tail, **common))
        else:
            out.append(BoneConstraint("UNSUPPORTED", **common))
    return tuple(out)
