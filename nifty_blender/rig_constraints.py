"""The constraints of a rig's unmapped bones, as the retarget walk models them (numpy
only; all matrices (F, 4, 4), armature space).

In a control rig (Rigify's generated rig) a mapped control's parent is often a
mechanism bone driven by constraints (``MCH-`` bones copying another control's local or
world transform, following the torso's rotation by half, ...). The walk down the
hierarchy (:func:`nifty_blender.rig_math.pose_bases`) therefore evaluates the
constraints of the unmapped bones that lie between the mapped ones (Copy Transforms /
Rotation / Location in world, pose or local space, the Armature constraint, with their
current influences), so each control's local rotation is measured against where its
parent really is. Constraints that do not move a bone at rest for our purposes (Copy
Scale, Limit Scale, Maintain Volume) are skipped; other kinds (IK, Damped Track,
Stretch To, ...) are not modelled and are treated as doing nothing. Constraints on the
mapped bones themselves are not compensated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .quaternions import matrix_from_quat_wxyz, quat_wxyz_from_matrix

NO_OP_CONSTRAINTS = frozenset({"COPY_SCALE", "LIMIT_SCALE", "MAINTAIN_VOLUME"})


@dataclass(frozen=True)
class BoneConstraint:
    """A pose-bone constraint as the retarget walk models it (see the module docstring).

    kind: Blender's constraint type ("UNSUPPORTED" when it targets something other than
    a bone of this armature). target: index into RigRest.bones (-1: none); targets: the
    Armature constraint's (bone index, weight) pairs. head_tail: the target point's
    distance from the target bone's head along its Y axis (armature units)."""

    kind: str
    name: str = ""
    target: int = -1
    influence: float = 1.0
    owner_space: str = "WORLD"
    target_space: str = "WORLD"
    mix_mode: str = "REPLACE"
    axes: tuple = (True, True, True)
    inverted: bool = False
    use_offset: bool = False
    head_tail: float = 0.0
    targets: tuple = ()

    def target_indices(self) -> tuple[int, ...]:
        return tuple(t for t in (self.target,) + tuple(t for t, _ in self.targets) if t >= 0)


def _to_space(rig, matrix, chain, space):
    """An armature-space matrix of a bone (whose chain is ``chain``) in a constraint space."""
    if space == "POSE":
        return matrix
    if space == "WORLD":
        return np.asarray(rig.world, dtype=np.float64) @ matrix
    if space == "LOCAL":
        return np.linalg.inv(chain) @ matrix
    return None


def _from_space(rig, matrix, chain, space):
    if space == "POSE":
        return matrix
    if space == "WORLD":
        return np.linalg.inv(np.asarray(rig.world, dtype=np.float64)) @ matrix
    if space == "LOCAL":
        return chain @ matrix
    return None


def _split(matrix):
    """(F, 4, 4) -> rotation (F, 3, 3), scale (F, 3), location (F, 3)."""
    scale = np.linalg.norm(matrix[:, :3, :3], axis=1)
    rot = matrix[:, :3, :3] / np.maximum(scale[:, None, :], 1e-12)
    return rot, scale, matrix[:, :3, 3]


def _compose(rot, scale, loc):
    out = np.broadcast_to(np.eye(4), rot.shape[:-2] + (4, 4)).copy()
    out[:, :3, :3] = rot * scale[:, None, :]
    out[:, :3, 3] = loc
    return out


def interpolate(a, b, t):
    """Blender's interp_m4_m4m4: rotations slerped (shortest way), scale and location lerped."""
    ra, sa, la = _split(a)
    rb, sb, lb = _split(b)
    qa, qb = quat_wxyz_from_matrix(ra), quat_wxyz_from_matrix(rb)
    dot = np.sum(qa * qb, axis=-1)
    qb = np.where(dot[:, None] < 0, -qb, qb)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin = np.sin(theta)
    small = sin < 1e-6
    wa = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / np.where(small, 1.0, sin))
    wb = np.where(small, t, np.sin(t * theta) / np.where(small, 1.0, sin))
    q = wa[:, None] * qa + wb[:, None] * qb
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return _compose(matrix_from_quat_wxyz(q), sa + (sb - sa) * t, la + (lb - la) * t)


def _target_point(matrix, head_tail):
    """The target's head moved ``head_tail`` along its Y axis (its tail when 1.0 x length)."""
    if not head_tail:
        return matrix
    out = matrix.copy()
    out[:, :3, 3] += matrix[:, :3, 1] * head_tail
    return out


def constrain(rig, chain, constraints, posed, chains, done):
    """The pose matrix of an unmapped bone after its constraints (start: ``chain``)."""
    matrix = chain
    for c in constraints:
        if c.influence <= 1e-9 or c.kind in NO_OP_CONSTRAINTS:
            continue
        new = None
        if c.kind == "ARMATURE":
            if c.targets and all(done[t] for t, _ in c.targets):
                deform = sum(w * (posed[:, t] @ np.linalg.inv(rig.rest[t])) for t, w in c.targets)
                new = deform @ matrix
                rot, scale, loc = _split(new)
                u, _, vt = np.linalg.svd(rot)
                new = _compose(u @ vt, scale, loc)
        elif c.kind in ("COPY_TRANSFORMS", "COPY_ROTATION", "COPY_LOCATION") and c.target >= 0 and done[c.target]:
            own = _to_space(rig, matrix, chain, c.owner_space)
            tgt = _to_space(rig, _target_point(posed[:, c.target], c.head_tail), chains[c.target], c.target_space)
            if own is not None and tgt is not None:
                result = _mix(c, own, tgt)
                if result is not None:
                    new = _from_space(rig, result, chain, c.owner_space)
        if new is None:
            continue  # not modelled: treated as doing nothing
        matrix = new if c.influence >= 1.0 - 1e-9 else interpolate(matrix, new, c.influence)
    return matrix


def _mix(c: BoneConstraint, own, tgt):
    """One Copy Transforms / Rotation / Location constraint, both matrices in its space."""
    if c.kind == "COPY_TRANSFORMS":
        if c.mix_mode == "REPLACE":
            return tgt.copy()
        if c.mix_mode == "BEFORE_FULL":
            return tgt @ own
        if c.mix_mode == "AFTER_FULL":
            return own @ tgt
        return None
    if c.inverted or (c.kind == "COPY_ROTATION" and not all(c.axes)):
        return None
    r_own, s_own, l_own = _split(own)
    r_tgt, _, l_tgt = _split(tgt)
    if c.kind == "COPY_ROTATION":
        if c.use_offset:
            return None
        if c.mix_mode == "REPLACE":
            rot = r_tgt
        elif c.mix_mode == "BEFORE":
            rot = r_tgt @ r_own
        elif c.mix_mode == "AFTER":
            rot = r_own @ r_tgt
        else:
            return None
        return _compose(rot, s_own, l_own)
    # COPY_LOCATION
    loc = l_own.copy()
    for axis in range(3):
        if c.axes[axis]:
            loc[:, axis] = l_tgt[:, axis] + (l_own[:, axis] if c.use_offset else 0.0)
    return _compose(r_own, s_own, loc)

