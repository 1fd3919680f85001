"""Retargeting math: from NIFTY joint rotations to a rig's pose-bone bases (numpy only:
no bpy, no core, no torch; the rig is read by :mod:`nifty_blender.rig_read`).

The motion side comes in as plain numpy arrays, already in Blender's world frame (the
add-on runs forward kinematics in ``core``): for every frame, each of the 22 joints'
world rotation G_j relative to OUR rest pose (the T-pose facing +Y, Z up, the person's
left at -X) and the pelvis position.

How a joint rotation becomes a pose-bone rotation
-------------------------------------------------
A rig's rest pose is generally not our T-pose: it may face -Y (Blender's front view),
stand in an A-pose, have arbitrary bone rolls, and its armature object may be scaled,
rotated or parented. :func:`align_rest` measures, in the armature's space:

* ``A`` (3x3): the rotation from our T-pose frame to the rig's armature space, from the
  rig's hips (left-right) and spine (up) matched against the motion skeleton's (so a rig
  facing -Y, or lying in a Y-up armature space, is handled too);
* ``R_j`` (3x3, in that body frame): the rig's rest pose as a pose of OUR skeleton: the
  rotation that carries our T-pose bone direction of joint j onto the rig's rest bone
  direction (the smallest swing on top of the parent's), so an A-pose shoulder gets a
  downward swing and a T-pose rig gets the identity.

A bone b mapped to joint j then has, in armature space, the pose orientation

    M_b = W^T  G_j  (A R_j)^T  B_b

with W the armature object's world rotation and B_b the bone's rest orientation
(``Bone.matrix_local``): the bone keeps its rest orientation relative to joint j's frame.
The pose-bone basis follows from Blender's parenting rule,
M_b = M_parent P_parent^-1 B_b basis, walked down the hierarchy (unmapped bones stay at
rest). The root bone also gets a location: its head is put where the motion puts the
pelvis, converted through the armature object's full world matrix (scale included).

Control rigs: the constraints of the unmapped bones between mapped ones are evaluated
on the way down (see :mod:`nifty_blender.rig_constraints`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .core_access import RetargetError
from .joints import JOINT_INDEX, PARENTS, PRIMARY_CHILD, UPPER_BODY_JOINTS
from .rig_constraints import constrain


@dataclass(frozen=True)
class RigRest:
    """What retargeting needs to know about an armature's rest pose.

    bones: the armature's bone names, parents before children; parent[i] indexes bones
    (-1 for a root). rest (B, 4, 4): Bone.matrix_local. inherit_rotation (B,) bool.
    joint_bone: our joint -> index into bones (mapped joints only). joint_rest (22, 3):
    rest joint positions in armature space (NaN where unmapped). world (4, 4): the
    armature object's world matrix. constraints: per bone, its BoneConstraints (empty: no
    constraints anywhere). root_bone: the bone keyed with the root motion (-1: the root
    joint's bone). properties: bone -> {custom property: value} keyed into new Actions.
    """

    bones: tuple[str, ...]
    parent: np.ndarray
    rest: np.ndarray
    inherit_rotation: np.ndarray
    joint_bone: dict
    joint_rest: np.ndarray
    world: np.ndarray
    root_joint: str = "pelvis"
    rotation_modes: tuple[str, ...] = ()
    constraints: tuple = ()
    root_bone: int = -1
    properties: dict = field(default_factory=dict)

    def root_bone_index(self) -> int:
        """The bone that gets the root motion (location keys)."""
        return self.root_bone if self.root_bone >= 0 else self.joint_bone[self.root_joint]


def _normalize(v):
    n = np.linalg.norm(v)
    if n < 1e-12:
        raise RetargetError("the rig's rest pose is degenerate (two mapped bones share a head)")
    return v / n


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction a to direction b (3x3)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1.0 + 1e-9:
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def world_rotation_and_scale(world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split a 4x4 world matrix's 3x3 part into a rotation and per-axis scales."""
    m = np.asarray(world, dtype=np.float64)[:3, :3]
    scale = np.linalg.norm(m, axis=0)
    if np.any(scale < 1e-12):
        raise RetargetError("the armature is scaled to zero")
    rot = m / scale
    if np.linalg.det(rot) < 0:
        raise RetargetError(
            "the armature has a negative (mirroring) scale; apply the scale (Ctrl+A > Scale) "
            "or make it positive, then generate again"
        )
    u, _, vt = np.linalg.svd(rot)  # nearest rotation (removes shear from parenting)
    return u @ vt, scale


@dataclass(frozen=True)
class RigAlignment:
    body_frame: np.ndarray      # A (3, 3): our T-pose frame -> the rig's armature space
    rest_align: np.ndarray      # R (22, 3, 3) in the body frame
    joint_rest_canonical: np.ndarray  # (22, 3) rest joints in the body frame, pelvis at 0 (armature units)
    mapped: np.ndarray          # (22,) bool


def align_rest(joint_rest: np.ndarray, template_offsets: np.ndarray) -> RigAlignment:
    """Measure the rig's body frame and rest alignment (see the module docstring).

    joint_rest: (22, 3) armature-space rest joint positions, NaN where unmapped.
    template_offsets: (22, 3) our T-pose offsets (directions matter, not lengths).
    """
    mapped = ~np.isnan(joint_rest[:, 0])
    j = joint_rest
    t_rest = np.zeros((22, 3))
    for k in range(1, 22):
        t_rest[k] = t_rest[PARENTS[k]] + template_offsets[k]
    top = next(JOINT_INDEX[n] for n in UPPER_BODY_JOINTS if mapped[JOINT_INDEX[n]])
    lh, rh = JOINT_INDEX["left_hip"], JOINT_INDEX["right_hip"]

    def frame(left, up):
        up = _normalize(up)
        left = _normalize(left - np.dot(left, up) * up)
        return np.stack([left, np.cross(up, left), up], axis=1)

    # A maps our template's body directions onto the rig's (identity for our own rig).
    body = frame(j[lh] - j[rh], j[top] - j[0]) @ frame(t_rest[lh] - t_rest[rh], t_rest[top] - t_rest[0]).T
    canon = (j - j[0]) @ body  # rows: body-frame coordinates
    def mapped_descendant(k):
        c = PRIMARY_CHILD[k]
        while c != -1 and not mapped[c]:
            c = PRIMARY_CHILD[c]
        return c

    align = np.zeros((22, 3, 3))
    align[0] = np.eye(3)
    for k in range(1, 22):
        parent_align = align[PARENTS[k]]
        c = mapped_descendant(k)
        if not mapped[k] or c == -1:
            align[k] = parent_align
            continue
        ours = parent_align @ (t_rest[c] - t_rest[k])
        theirs = canon[c] - canon[k]
        if np.linalg.norm(theirs) < 1e-9 or np.linalg.norm(ours) < 1e-12:
            align[k] = parent_align
            continue
        align[k] = rotation_between(ours, theirs) @ parent_align
    return RigAlignment(body, align, canon, mapped)


def rig_bone_lengths(alignment: RigAlignment, template_offsets: np.ndarray, scale: float) -> np.ndarray:
    """(21,) bone lengths of our skeleton measured on the rig, metres (world scale).

    Mapped joint pairs are measured along the chain (so a missing spine2 splits
    spine1->spine3 in the template's proportions); joints the rig lacks get template
    lengths scaled to the rig's overall size."""
    canon = alignment.joint_rest_canonical * scale
    mapped = alignment.mapped
    tmpl_len = np.linalg.norm(template_offsets[1:], axis=-1)
    lengths = np.full(21, np.nan)
    for k in range(1, 22):
        if not mapped[k]:
            continue
        # walk up to the nearest mapped ancestor, sharing the distance in template ratio
        chain = [k]
        a = PARENTS[k]
        while a > 0 and not mapped[a]:
            chain.append(a)
            a = PARENTS[a]
        if a < 0:
            continue
        dist = float(np.linalg.norm(canon[k] - canon[a]))
        total = sum(tmpl_len[c - 1] for c in chain)
        for c in chain:
            lengths[c - 1] = dist * tmpl_len[c - 1] / total
    known = ~np.isnan(lengths)
    ratio = float(np.sum(lengths[known]) / np.sum(tmpl_len[known])) if known.any() else 1.0
    lengths[~known] = tmpl_len[~known] * ratio
    return lengths


def rig_offsets(alignment: RigAlignment, template_offsets: np.ndarray, lengths: np.ndarray, scale: float) -> np.ndarray:
    """(22, 3) skeleton offsets (metres, our T-pose frame) that reproduce the rig's own
    rest geometry when posed like our skeleton: a child's rest offset from a mapped
    parent, with the parent's rest alignment undone. Joints whose parent is unmapped get
    the template direction at the measured length."""
    directions = template_offsets / np.maximum(np.linalg.norm(template_offsets, axis=-1, keepdims=True), 1e-12)
    off = np.zeros((22, 3))
    off[1:] = directions[1:] * lengths[:, None]
    canon = alignment.joint_rest_canonical
    for k in range(1, 22):
        p = PARENTS[k]
        if alignment.mapped[k] and alignment.mapped[p]:
            off[k] = alignment.rest_align[p].T @ (canon[k] - canon[p]) * scale
    return off


# --------------------------------------------------------------------------------------
# From world joint rotations to pose-bone bases


def pose_bases(
    rig: RigRest,
    alignment: RigAlignment,
    joint_world_rot: np.ndarray,
    pelvis_world: np.ndarray,
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Per mapped bone, its basis rotations (F, 3, 3); and the root bone's basis location (F, 3).

    joint_world_rot: (F, 22, 3, 3) world rotations relative to our T-pose.
    pelvis_world: (F, 3) world pelvis positions (metres).

    The root bone's location puts the root joint's rest point (carried by the root
    joint's bone) at ``pelvis_world``; when the root bone is a control above that bone
    (Rigify's torso, whose children rotate about other pivots) the location is solved for
    by walking the hierarchy again (one correction is exact for rigid chains).
    """
    frames = joint_world_rot.shape[0]
    w_rot, _ = world_rotation_and_scale(rig.world)
    world = np.asarray(rig.world, dtype=np.float64)
    world_inv = np.linalg.inv(world)
    root_bone = rig.root_bone_index()
    root_joint = JOINT_INDEX[rig.root_joint]
    carrier = rig.joint_bone[rig.root_joint]
    bone_joint = {b: JOINT_INDEX[j] for j, b in rig.joint_bone.items()}
    bone_joint.setdefault(root_bone, root_joint)
    relevant = _relevant_bones(rig, list(bone_joint))
    rest = np.asarray(rig.rest, dtype=np.float64)
    # The root joint's rest point in its bone's frame, and where the motion wants it.
    point = np.linalg.inv(rest[carrier]) @ np.append(rig.joint_rest[root_joint], 1.0)
    target = pelvis_world @ world_inv[:3, :3].T + world_inv[:3, 3]
    tol = 1e-7 * (1.0 + float(np.abs(rig.joint_rest[root_joint]).max()))
    location = np.zeros((frames, 3))
    for attempt in range(4):
        posed, chains, bases = _walk(rig, alignment, joint_world_rot, w_rot, bone_joint, relevant,
                                     root_bone, location)
        error = target - (posed[:, carrier] @ point)[:, :3]
        if attempt == 3 or np.abs(error).max() < tol:
            break
        # A basis location t moves the root bone's subtree by chain_3x3 t.
        location = location + np.linalg.solve(chains[root_bone][:, :3, :3], error[..., None])[..., 0]
    return bases, location


def _relevant_bones(rig: RigRest, needed) -> np.ndarray:
    """(B,) bool: the bones whose pose the mapped bones depend on (themselves, their
    ancestors, and recursively the targets of those bones' constraints)."""
    relevant = np.zeros(len(rig.bones), dtype=bool)
    stack = list(needed)
    while stack:
        b = stack.pop()
        if relevant[b]:
            continue
        relevant[b] = True
        if rig.parent[b] >= 0:
            stack.append(int(rig.parent[b]))
        if rig.constraints:
            for c in rig.constraints[b]:
                stack.extend(c.target_indices())
    return relevant


def _walk(rig, alignment, joint_world_rot, w_rot, bone_joint, relevant, root_bone, root_location):
    """Posed armature-space matrices (F, B, 4, 4) of the relevant bones, parents (and
    constraint targets) first; their chains (where each would be with an identity
    basis); and the mapped bones' basis rotations."""
    frames = joint_world_rot.shape[0]
    nb = len(rig.bones)
    rest = np.asarray(rig.rest, dtype=np.float64)
    body = alignment.body_frame
    posed = np.zeros((frames, nb, 4, 4))
    chains: dict[int, np.ndarray] = {}
    done = np.zeros(nb, dtype=bool)
    bases: dict[str, np.ndarray] = {}
    for b in range(nb):
        if not relevant[b]:
            continue
        p = int(rig.parent[b])
        if p >= 0:
            # L = M_parent P_rest^-1 B_rest: where the bone would be with an identity basis.
            local_rest = np.linalg.inv(rest[p]) @ rest[b]
            chain = posed[:, p] @ local_rest
            if not rig.inherit_rotation[b]:
                chain[:, :3, :3] = np.broadcast_to(rest[b][:3, :3], (frames, 3, 3))
        else:
            chain = np.broadcast_to(rest[b], (frames, 4, 4)).copy()
        j = bone_joint.get(b)
        if j is not None:
            # Desired armature-space orientation M_b = W^T G_j (A R_j)^T B_b.
            offset = (body @ alignment.rest_align[j]).T @ rest[b][:3, :3]
            desired = w_rot.T @ joint_world_rot[:, j] @ offset
            # Normalise out any scale in the chain (bones are unscaled at rest).
            chain_rot = chain[:, :3, :3] / np.linalg.norm(chain[:, :3, :3], axis=1, keepdims=True)
            basis = np.broadcast_to(np.eye(4), (frames, 4, 4)).copy()
            basis[:, :3, :3] = np.swapaxes(chain_rot, -1, -2) @ desired
            if b == root_bone:
                basis[:, :3, 3] = root_location
            bases[rig.bones[b]] = basis[:, :3, :3]
            matrix = chain @ basis
        else:
            constraints = rig.constraints[b] if rig.constraints else ()
            matrix = constrain(rig, chain, constraints, posed, chains, done) if constraints else chain
        posed[:, b] = matrix
        chains[b] = chain
        done[b] = True
    return posed, chains, bases

