"""A capsule approximation of the body, for fast batched collision pruning in torch.

One capsule per bone (parent joint -> child joint, 21 of them), plus one past each end
joint (head, hands, toes: J_k + a (J_k - J_parent), with a fitted so the cap reaches
the farthest vertex of that part). Both endpoints are fixed linear combinations of the
joint positions, so a pose's capsules come from its joints alone.

Which vertices a capsule is fitted to: those whose largest skinning weight is the
bone's parent joint (the joint whose rotation moves that bone); where a joint has
several bones (the pelvis: both hips and the spine; spine3: the neck and both
collars) each of its vertices goes to the nearest of them. Radius: the mean distance
of those vertices to the segment (the least-squares radius for that axis). Measured on
the average_male rest body (mean |capsule signed distance| of a part's vertices): limbs,
neck and head 1.0-1.8 cm, the pelvis 3 cm, the belly and chest 4-5.5 cm (the torso is
wider than deep and its joints lie near the back, so its capsules cut into the sides
and bulge in front). ``segments=3`` cuts every capsule into three along its bone, each
fitted on its own: a tapered, tighter outline for pruning (72 capsules).

``margins`` (per capsule): how far the rest vertices of its part stick out of it (the
largest vertex-to-axis distance minus the radius). The capsules inflated by their
margins contain every rest vertex; inflated by a further ``POSE_ALLOWANCE_M`` they are a
pruning test for posed bodies: a point outside them is outside the body, and the
metrics skip exact mesh queries for it. (A bound at rest; under pose it relies on the
allowance covering skinning bulges, which the tests check on bent poses.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from core.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS

# Allowance for skinning deformation when the capsules (fitted at rest) prune a posed
# body: bent knees and hips bulge a few centimetres beyond their rest outline.
POSE_ALLOWANCE_M = 0.03
_LEAF_JOINTS = tuple(j for j in range(NUM_JOINTS) if j not in PARENTS)


@dataclass(frozen=True, eq=False)
class BodyCapsules:
    """C capsules: endpoint_weights (C, 2, 22) (endpoint e of capsule c =
    endpoint_weights[c, e] @ joints), radii (C,) metres, margins (C,) metres (see the
    module docstring), joint (C,) the joint each capsule belongs to, names (C,)."""

    names: tuple[str, ...]
    joint: tuple[int, ...]
    endpoint_weights: np.ndarray
    radii: np.ndarray
    margins: np.ndarray

    def __post_init__(self):
        for name in ("endpoint_weights", "radii", "margins"):
            a = np.array(getattr(self, name), dtype=np.float64)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def num_capsules(self) -> int:
        return len(self.names)

    def endpoints(self, joints):
        """(..., 22, 3) joints -> (..., C, 2, 3) capsule endpoints (numpy or torch)."""
        if torch.is_tensor(joints):
            w = torch.tensor(self.endpoint_weights, dtype=joints.dtype, device=joints.device)
            return torch.einsum("cej,...jd->...ced", w, joints)
        return np.einsum("cej,...jd->...ced", self.endpoint_weights, np.asarray(joints, dtype=np.float64))

    @property
    def margin(self) -> float:
        """The largest of the per-capsule margins, metres."""
        return float(self.margins.max())

    def inflated(self, allowance: float = POSE_ALLOWANCE_M) -> "BodyCapsules":
        """Capsules grown by their margins plus ``allowance``: a conservative outer bound
        of the body (zero margins)."""
        grown = self.radii + self.margins + allowance
        return BodyCapsules(self.names, self.joint, self.endpoint_weights, grown, np.zeros_like(grown))


def _segment_distance(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((points - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=-1)


def _capsule_axes(joints: np.ndarray) -> list[tuple[str, int, np.ndarray]]:
    """(name, owner joint, endpoint weights (2, 22)) of every capsule before fitting; leaf
    capsules get their far end fitted later (here both ends at the leaf joint)."""
    axes = []
    for c in range(1, NUM_JOINTS):
        rows = np.zeros((2, NUM_JOINTS))
        rows[0, PARENTS[c]] = 1.0
        rows[1, c] = 1.0
        axes.append((f"{JOINT_NAMES[PARENTS[c]]}->{JOINT_NAMES[c]}", PARENTS[c], rows))
    for k in _LEAF_JOINTS:
        rows = np.zeros((2, NUM_JOINTS))
        rows[:, k] = 1.0
        axes.append((f"{JOINT_NAMES[k]}+", k, rows))
    return axes


def fit_capsules(vertices, weights, rest_joints, *, segments: int = 1) -> BodyCapsules:
    """Fit the capsules to a rest body.

    Args:
        vertices: (V, 3) rest vertices; weights: (V, 22); rest_joints: (22, 3).
        segments: capsules per bone, along its length (1: one per bone; 3 gives a
            tapered, tighter outline, which the metrics use for pruning).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    weights = np.asarray(weights, dtype=np.float64)
    joints = np.asarray(rest_joints, dtype=np.float64)
    owner = weights.argmax(axis=1)
    axes = _capsule_axes(joints)
    # Leaf capsules: extend past the end joint along the incoming bone.
    for i, (name, k, rows) in enumerate(axes):
        if k not in _LEAF_JOINTS:
            continue
        part = vertices[owner == k]
        bone = joints[k] - joints[PARENTS[k]]
        length = float(np.linalg.norm(bone))
        axis = bone / length
        reach = float(((part - joints[k]) @ axis).max()) if len(part) else 0.0
        radius = 0.0
        for _ in range(3):  # the cap covers the tip: end the segment one radius short
            end = joints[k] + axis * max(reach - radius, 0.0)
            radius = float(_segment_distance(part, joints[k], end).mean()) if len(part) else 0.0
        alpha = max(reach - radius, 0.0) / length
        rows = rows.copy()
        rows[1, k] = 1.0 + alpha
        rows[1, PARENTS[k]] = -alpha
        axes[i] = (name, k, rows)
    if segments > 1:  # cut every axis into equal pieces (still linear in the joints)
        cut = []
        for name, k, rows in axes:
            for s in range(segments):
                t0, t1 = s / segments, (s + 1) / segments
                piece = np.stack([(1 - t0) * rows[0] + t0 * rows[1], (1 - t1) * rows[0] + t1 * rows[1]])
                cut.append((f"{name}[{s}]", k, piece))
        axes = cut
    # Each vertex goes to the nearest capsule axis of its owner joint (distances are
    # taken to the owner's axes only: 10x less work than every vertex to every axis)
    ends = np.stack([rows @ joints for _, _, rows in axes])  # (C, 2, 3)
    owner_of = np.array([k for _, k, _ in axes])
    dist = np.full((len(vertices), len(axes)), np.inf)  # (V, C), inf off the owner's axes
    for k in np.unique(owner_of):
        mine = np.flatnonzero(owner == k)
        for c in np.flatnonzero(owner_of == k):
            dist[mine, c] = _segment_distance(vertices[mine], ends[c, 0], ends[c, 1])
    nearest = dist.argmin(axis=1)
    names, owners, rows_out, radii, margins = [], [], [], [], []
    for c, (name, k, rows) in enumerate(axes):
        d = dist[nearest == c, c]
        if len(d) == 0:  # a bone no vertex follows mostly (the collars): no capsule
            continue
        names.append(name)
        owners.append(k)
        rows_out.append(rows)
        radii.append(float(d.mean()))
        margins.append(max(float(d.max() - d.mean()), 0.0))
    return BodyCapsules(tuple(names), tuple(owners), np.stack(rows_out), np.array(radii), np.array(margins))


def capsule_signed_distance(points, joints, capsules: BodyCapsules, *, chunk: int = 4096):
    """Signed distance to the union of the body's capsules (negative inside).

    Args:
        points: (..., N, 3), torch (differentiable) or numpy.
        joints: (..., 22, 3) posed joint positions, same kind; leading shape equal to
            the points' or broadcastable to it.
        capsules: from :func:`fit_capsules`.
        chunk: points per step (bounds the (..., chunk, C, 3) temporaries).

    Returns:
        (..., N), torch in the dtype of ``points`` for torch input, else float64 numpy
        (numpy is the faster choice for one pose and a few thousand points on a CPU).
    """
    if not torch.is_tensor(points):
        return _capsule_signed_distance_numpy(np.asarray(points, dtype=np.float64), np.asarray(joints, dtype=np.float64), capsules, chunk)
    ends = capsules.endpoints(joints.to(points.dtype))  # (..., C, 2, 3)
    a = ends[..., 0, :].unsqueeze(-3)  # (..., 1, C, 3)
    ab = (ends[..., 1, :] - ends[..., 0, :]).unsqueeze(-3)
    ab_sq = (ab * ab).sum(-1).clamp_min(1e-12)
    radii = torch.tensor(capsules.radii, dtype=points.dtype, device=points.device)
    out = []
    for s in range(0, points.shape[-2], chunk):
        p = points[..., s:s + chunk, :].unsqueeze(-2)  # (..., n, 1, 3)
        ap = p - a
        t = ((ap * ab).sum(-1) / ab_sq).clamp(0.0, 1.0)
        d = (ap - t[..., None] * ab).norm(dim=-1) - radii  # (..., n, C)
        out.append(d.min(dim=-1).values)
    if not out:
        return points.new_zeros(points.shape[:-1])
    return torch.cat(out, dim=-1)


def _capsule_signed_distance_numpy(points: np.ndarray, joints: np.ndarray, capsules: BodyCapsules, chunk: int) -> np.ndarray:
    ends = capsules.endpoints(joints)  # (..., C, 2, 3)
    a = ends[..., 0, :][..., None, :, :]  # (..., 1, C, 3)
    ab = (ends[..., 1, :] - ends[..., 0, :])[..., None, :, :]
    ab_sq = np.maximum((ab * ab).sum(-1), 1e-12)
    out = []
    for s in range(0, points.shape[-2], chunk):
        ap = points[..., s:s + chunk, None, :] - a  # (..., n, C, 3)
        t = np.clip((ap * ab).sum(-1) / ab_sq, 0.0, 1.0)
        d = np.linalg.norm(ap - t[..., None] * ab, axis=-1) - capsules.radii
        out.append(d.min(axis=-1))
    if not out:
        return np.zeros(points.shape[:-1])
    return np.concatenate(out, axis=-1)
