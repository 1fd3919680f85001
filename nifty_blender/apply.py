"""Applying a generated motion to a character: with Clean Up Feet, core's finishing pass
(soles on the floor, planted feet held still), resampled to the scene's frame rate,
scaled to the character, its feet kept at the motion's heights (its own soles where the
motion's body has its soles: a rig whose mesh reaches further below its foot joints is
raised by the difference), retargeted onto the rig and keyed as a new Action."""

from __future__ import annotations

import numpy as np

from .character import Character, character
from .core_access import core
from .keying import key_action
from .rig_math import align_rest, pose_bases, rig_offsets, world_rotation_and_scale
from .scene_read import scene_fps


def rig_joint_positions(char: Character, motion, root: np.ndarray | None = None) -> np.ndarray:
    """(F, 22, 3) joint positions of ``motion`` posed on the character's own skeleton
    (its rest offsets, so its feet, not the motion skeleton's), with the pelvis path
    ``root`` (F, 3; default the motion's root translation; world, metres)."""
    import torch

    sk = core("skeleton")
    root = motion.root_translation if root is None else np.asarray(root, dtype=np.float64)
    rig_pos, _ = sk.forward_kinematics(torch.from_numpy(motion.rotation_matrices()),
                                       torch.from_numpy(root), character_offsets(char, motion))
    return rig_pos.numpy()


def character_offsets(char: Character, motion) -> np.ndarray:
    """(22, 3) the character's own rest offsets (world metres), in the frame of the
    motion skeleton's rest directions."""
    _, scale = world_rotation_and_scale(char.rig.world)
    return np.asarray(rig_offsets(char.alignment, np.asarray(motion.skeleton.offsets), char.bone_lengths,
                                  float(scale.mean())), dtype=np.float64)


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


MAX_SOLE_CORRECTION_M = 0.10   # beyond this the "soles" found are not feet (a ground plane, a prop)


def rig_sole_depth(char: Character) -> float | None:
    """How far (m, world) the character's own soles lie below its lowest foot joint at
    rest: the lowest undeformed vertex, among the meshes its armature deforms, skinned at
    least half to the bones mapped to the ankles and toes. None when there is no such
    mesh (a bare armature: nothing to put on the floor but its joints)."""
    import bpy

    sk = core("skeleton")
    rig = char.rig
    feet = [j for j in sk.FOOT_JOINTS if sk.JOINT_NAMES[j] in rig.joint_bone]
    if not feet:
        return None
    names = {rig.bones[rig.joint_bone[sk.JOINT_NAMES[j]]] for j in feet}
    world = np.asarray(rig.world, dtype=np.float64)
    joints_z = (rig.joint_rest[feet] @ world[:3, :3].T + world[:3, 3])[:, 2]
    lowest = None
    for obj in bpy.data.objects:
        if obj.type != "MESH" or not any(m.type == "ARMATURE" and m.object == char.obj for m in obj.modifiers):
            continue
        groups = {g.index for g in obj.vertex_groups if g.name in names}
        if not groups:
            continue
        m = np.asarray(obj.matrix_world, dtype=np.float64)
        for v in obj.data.vertices:
            if sum(g.weight for g in v.groups if g.group in groups) >= 0.5:
                z = float(m[2, :3] @ np.asarray(v.co) + m[2, 3])
                lowest = z if lowest is None else min(lowest, z)
    if lowest is None:
        return None
    return float(np.nanmin(joints_z)) - lowest


def sole_correction(char: Character, motion) -> float:
    """Metres to raise the keyed character so that its own soles stand where the motion's
    body's soles stand (the finishing puts those on the floor): its sole depth less the
    motion body's (``core.generate.feet.sole_depth``). 0 for the default character, a
    bare armature, or a depth off by more than ``MAX_SOLE_CORRECTION_M``."""
    depth = rig_sole_depth(char)
    if depth is None:
        return 0.0
    correction = depth - core("finish").sole_depth(motion.skeleton)
    return correction if abs(correction) <= MAX_SOLE_CORRECTION_M else 0.0


def apply_motion(context, obj, motion, action_name: str, frame_start: int, push_to_nla: bool = False,
                 char: Character | None = None, clean_up_feet: bool = False, finishing=None,
                 duration_s: float | None = None):
    """Resample ``motion`` (a core Motion, world frame) to the scene's frame rate, retarget
    it onto the armature ``obj`` and key it as a new Action. Returns (action, kept).
    ``clean_up_feet``: core's finishing pass first (``core.generate.finish``: soles on the
    floor, planted feet held still by leg IK); ``finishing``: (action, object vertices,
    faces), what the pass is told of the object. ``duration_s``: the Action lasts this
    long (``round(duration_s * fps)`` frames; ``core.motion.retime``: the approach
    time-stretched, the interaction at its own speed); None: the motion's own length."""
    char = char or character(obj)
    fps = scene_fps(context.scene)
    if clean_up_feet:
        action, vertices, faces = finishing if finishing is not None else ("lift", None, None)
        motion = core("finish").finish_motion(motion, action, vertices, faces).motion
    if duration_s is None:
        motion = core("resample").resample(motion, fps)
    else:
        motion = core("retime").retime(motion, duration_s, fps)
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
    alignment = align_rest(char.rig.joint_rest, np.asarray(motion.skeleton.offsets))
    char = Character(char.obj, char.bone_map, char.rig, alignment, char.bone_lengths)
    # the character's bones are not the motion's: its legs bent so that a standing foot
    # of the motion stands on the character too (core.generate.hold)
    offsets = character_offsets(char, motion)
    motion, _ = core("hold").hold_feet_on(motion, offsets, pelvis)
    # the character's feet where its pelvis is keyed: on the path scaled to its legs (posed
    # on the motion's own path instead, the default character keyed with a CMU walk, its
    # legs 6% longer than the subject's, was raised by 9.6 cm where 4.9 cm matched the feet,
    # and its soles floated 4.2 cm, median; now -0.5 cm)
    rig_pos = rig_joint_positions(char, motion, pelvis)
    lift = feet_height_correction(char, motion, positions, rig_pos) + sole_correction(char, motion)
    pelvis = pelvis + lift[:, None] * np.array([0.0, 0.0, 1.0])
    if clean_up_feet and finishing is not None and finishing[0] == "lift":
        # the character's arms are not the motion's either: its own wrists put on the
        # object where they reach for it (core.generate.grasp, as keyed)
        motion = core("grasp").finish_grasp(motion, finishing[1], finishing[2], offsets=offsets, root=pelvis)
    world_rot = motion.forward_kinematics()[1]
    bases, location = pose_bases(char.rig, alignment, world_rot, pelvis)
    action, kept = key_action(obj, char.rig, bases, location, frame_start, action_name, push_to_nla,
                              getattr(char.bone_map, "properties", None))
    last = frame_start + motion.num_frames - 1
    if context.scene.frame_end < last:
        context.scene.frame_end = last
    return action, kept

