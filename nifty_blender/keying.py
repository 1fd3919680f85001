"""Keying: pose-bone bases written into a new Action (bpy F-curves), slotted on Blender
4.4+ (required in 5.0), through the legacy ``Action.fcurves`` on 4.2/4.3. A new Action
never replaces existing animation: the one it displaces is kept with a fake user, or the
new one goes onto an NLA track."""

from __future__ import annotations

import numpy as np

from .quaternions import continuous_quaternions, quat_wxyz_from_matrix
from .rig_math import RigRest


def _ensure_channelbag(action, slot):
    """The channel bag for ``slot`` (4.4+ layered actions), creating layer and strip."""
    if not action.layers:
        layer = action.layers.new("Layer")
    else:
        layer = action.layers[0]
    strip = layer.strips[0] if layer.strips else layer.strips.new(type="KEYFRAME")
    return strip.channelbag(slot, ensure=True)


class ActionWriter:
    """Writes F-curves into a new Action, slotted (Blender 4.4+, required in 5.0) or,
    on 4.2/4.3, through the legacy ``Action.fcurves``."""

    def __init__(self, action, id_name: str):
        self.action = action
        self.slot = None
        if hasattr(action, "slots"):
            self.slot = action.slots.new(id_type="OBJECT", name=id_name)
            self._curves = _ensure_channelbag(action, self.slot).fcurves
            self._groups = _ensure_channelbag(action, self.slot).groups
        else:  # Blender < 4.4
            self._curves = action.fcurves
            self._groups = action.groups

    def curve(self, data_path: str, index: int, group: str):
        fc = self._curves.new(data_path, index=index)
        grp = self._groups.get(group) or self._groups.new(group)
        fc.group = grp
        return fc

    def write(self, data_path: str, values: np.ndarray, frames: np.ndarray, group: str) -> None:
        """values (F, C): one F-curve per column."""
        values = np.asarray(values, dtype=np.float64)
        if values.ndim == 1:
            values = values[:, None]
        for c in range(values.shape[1]):
            fc = self.curve(data_path, c, group)
            kp = fc.keyframe_points
            kp.add(len(frames))
            co = np.empty((len(frames), 2), dtype=np.float32)
            co[:, 0] = frames
            co[:, 1] = values[:, c]
            kp.foreach_set("co", co.ravel())
            kp.foreach_set("interpolation", [2] * len(frames))  # LINEAR: dense keys, no overshoot
            fc.update()

    def assign(self, obj, push_to_nla: bool, frame_start: int):
        """Make the action play on ``obj``; keep any action it had (fake user)."""
        anim = obj.animation_data or obj.animation_data_create()
        kept = None
        if push_to_nla:
            track = anim.nla_tracks.new()
            track.name = self.action.name
            strip = track.strips.new(self.action.name, int(frame_start), self.action)
            if self.slot is not None and hasattr(strip, "action_slot"):
                strip.action_slot = self.slot
            return kept
        if anim.action is not None and anim.action is not self.action:
            kept = anim.action
            kept.use_fake_user = True
        anim.action = self.action
        if self.slot is not None and hasattr(anim, "action_slot"):
            anim.action_slot = self.slot
        return kept


def _euler_values(basis_rot: np.ndarray, mode: str) -> np.ndarray:
    from mathutils import Matrix

    out = np.zeros((basis_rot.shape[0], 3))
    prev = None
    for f in range(basis_rot.shape[0]):
        e = Matrix(basis_rot[f].tolist()).to_euler(mode, prev) if prev is not None else Matrix(basis_rot[f].tolist()).to_euler(mode)
        out[f] = e[:]
        prev = e
    return out


def key_action(
    obj,
    rig: RigRest,
    bases: dict[str, np.ndarray],
    root_location: np.ndarray,
    frame_start: int,
    action_name: str,
    push_to_nla: bool = False,
    extra_properties: dict | None = None,
):
    """Create a new Action on ``obj`` with the bases keyed from ``frame_start``.

    Returns (action, kept_action_or_None)."""
    import bpy

    frames = frame_start + np.arange(root_location.shape[0], dtype=np.float64)
    action = bpy.data.actions.new(action_name)
    writer = ActionWriter(action, obj.name)
    mode_of = dict(zip(rig.bones, rig.rotation_modes))
    for bone, rot in bases.items():
        path = f'pose.bones["{bone}"]'
        mode = mode_of.get(bone, "QUATERNION")
        if mode == "QUATERNION":
            writer.write(path + ".rotation_quaternion", continuous_quaternions(quat_wxyz_from_matrix(rot)), frames, bone)
        elif mode == "AXIS_ANGLE":
            q = continuous_quaternions(quat_wxyz_from_matrix(rot))
            angle = 2 * np.arccos(np.clip(q[:, 0], -1, 1))
            axis = q[:, 1:] / np.maximum(np.linalg.norm(q[:, 1:], axis=-1, keepdims=True), 1e-12)
            axis[np.linalg.norm(q[:, 1:], axis=-1) < 1e-12] = [0, 1, 0]
            writer.write(path + ".rotation_axis_angle", np.concatenate([angle[:, None], axis], 1), frames, bone)
        else:
            writer.write(path + ".rotation_euler", _euler_values(rot, mode), frames, bone)
    root_bone = rig.bones[rig.root_bone_index()]
    writer.write(f'pose.bones["{root_bone}"].location', root_location, frames, root_bone)
    # Custom properties (the rig's IK/FK switches), one key each: only those the bones have.
    keyed: dict[str, dict] = {}
    for source in (rig.properties, extra_properties or {}):
        for bone, props in source.items():
            pb = obj.pose.bones.get(bone)
            if pb is None:
                continue
            for key, value in props.items():
                if key in pb.keys():
                    keyed.setdefault(bone, {})[key] = float(value)
    for bone, props in keyed.items():
        for key, value in props.items():
            writer.write(f'pose.bones["{bone}"]["{key}"]', np.full(1, value), frames[:1], bone)
    kept = writer.assign(obj, push_to_nla, frame_start)
    return action, kept
