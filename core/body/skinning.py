"""Linear blend skinning on the 22-joint skeleton: the functional core of ``core.body``.

A rest body is ``rest_vertices`` (V, 3) in the rest pose whose joints are
``rest_joints`` (22, 3), and ``weights`` (V, 22) (rows sum to 1). Posing it with local
rotations R (..., 22, 3, 3) and a pelvis position t (..., 3):

    FK gives each joint's world rotation G_j and position p_j (``core.skeleton``), with
    the skeleton offsets taken from ``rest_joints``;
    joint j moves a rest point x rigidly:   T_j(x) = G_j (x - rest_joints[j]) + p_j;
    a vertex moves by the blend:            v' = sum_j weights[v, j] T_j(v).

So T_j(rest_joints[j]) = p_j: any point skinned wholly to its own joint (or to its
parent) lands exactly where forward kinematics puts the joint; with identity rotations
and t = rest_joints[0] every T_j is the identity and the rest body comes back.
"""

from __future__ import annotations

import numpy as np
import torch

from core.skeleton import NUM_JOINTS, PARENTS, forward_kinematics


def offsets_from_rest_joints(rest_joints: np.ndarray) -> np.ndarray:
    """(22, 3) rest joint positions -> (22, 3) skeleton offsets (pelvis row zero)."""
    rest_joints = np.asarray(rest_joints, dtype=np.float64)
    offsets = rest_joints - rest_joints[list((0,) + PARENTS[1:])]
    offsets[0] = 0.0
    return offsets


def joint_transforms(
    local_rotations: torch.Tensor, root_translation: torch.Tensor, rest_joints: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Rigid transform of each joint, rest -> posed.

    Args:
        local_rotations: (..., 22, 3, 3).
        root_translation: (..., 3) world pelvis position.
        rest_joints: (22, 3) rest joint positions (any origin: only offsets matter for FK).

    Returns:
        rotations (..., 22, 3, 3) = G_j, translations (..., 22, 3) = p_j - G_j rest_j, and
        the posed joint positions (..., 22, 3) = p_j (forward kinematics).
    """
    dtype = local_rotations.dtype
    rest = rest_joints.to(dtype)
    offsets = rest - rest[list((0,) + PARENTS[1:])]
    offsets = torch.cat([torch.zeros_like(offsets[:1]), offsets[1:]], dim=0)
    positions, rotations = forward_kinematics(local_rotations, root_translation.to(dtype), offsets)
    translations = positions - (rotations @ rest[..., None])[..., 0]
    return rotations, translations, positions


def linear_blend_skinning(
    rest_vertices: torch.Tensor,
    weights: torch.Tensor,
    rotations: torch.Tensor,
    translations: torch.Tensor,
) -> torch.Tensor:
    """Blend the joints' rigid transforms per vertex.

    Args:
        rest_vertices: (V, 3) or (..., V, 3).
        weights: (V, 22), rows summing to 1.
        rotations: (..., 22, 3, 3) and translations (..., 22, 3), from
            :func:`joint_transforms`.

    Returns:
        (..., V, 3) posed vertices, dtype of ``rotations``.
    """
    dtype = rotations.dtype
    if weights.shape[-1] != NUM_JOINTS:
        raise ValueError(f"weights must be (V, {NUM_JOINTS}), got {tuple(weights.shape)}")
    # Blend the 3x4 matrices first (smplx does the same): V x 12 numbers per frame
    # instead of transforming every vertex by all 22 joints.
    affine = torch.cat([rotations, translations[..., None]], dim=-1)  # (..., 22, 3, 4)
    w = weights.to(dtype)
    batch = affine.shape[:-3]
    # One 2-D GEMM (V x 22) @ (22 x batch*12): far faster on a CPU than a batched matmul
    # that broadcasts the weights.
    flat = affine.reshape(-1, NUM_JOINTS, 12).permute(1, 0, 2).reshape(NUM_JOINTS, -1)
    blended = (w @ flat).reshape(w.shape[0], -1, 12).permute(1, 0, 2).reshape(batch + (w.shape[0], 3, 4))
    x = rest_vertices.to(dtype)
    # Column by column, R x + t = R[:, 0] x0 + R[:, 1] x1 + R[:, 2] x2 + t: neither a batch
    # of 3x3 matmuls nor a (..., V, 3, 3) product to sum (both several times slower on a CPU)
    out = blended[..., 0] * x[..., 0:1]
    for k in (1, 2):
        out = out + blended[..., k] * x[..., k:k + 1]
    return out + blended[..., 3]


def skin(
    rest_vertices,
    weights,
    rest_joints,
    local_rotations,
    root_translation,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Pose a rest body. Convenience wrapper over :func:`joint_transforms` and
    :func:`linear_blend_skinning` taking numpy or torch.

    Args:
        rest_vertices (V, 3), weights (V, 22), rest_joints (22, 3),
        local_rotations (..., 22, 3, 3), root_translation (..., 3).

    Returns:
        torch tensors: vertices (..., V, 3) and joints (..., 22, 3), in the dtype of
        ``local_rotations`` (float64 for numpy input).
    """
    rot = _tensor(local_rotations)
    if not rot.is_floating_point():
        rot = rot.double()
    dtype = rot.dtype
    trans = _tensor(root_translation).to(dtype)
    rotations, translations, joints = joint_transforms(rot, trans, _tensor(rest_joints).to(dtype))
    vertices = linear_blend_skinning(_tensor(rest_vertices).to(dtype), _tensor(weights).to(dtype), rotations, translations)
    return vertices, joints


def _tensor(x) -> torch.Tensor:
    if torch.is_tensor(x):
        return x
    x = np.asarray(x)
    # Our arrays are read-only (frozen dataclasses); torch wants writable memory.
    return torch.from_numpy(x if x.flags.writeable and x.flags.c_contiguous else np.array(x))
