"""Fitting a rest body to another skeleton's bone lengths (and rest bone directions).

Approach: a per-bone affine map, blended through the skinning weights. Each joint k
gets a map  A_k(x) = J'_k + M_k (x - J_k)  from the template's rest joints J to the
target skeleton's rest joints J', with the 3x3 matrix M_k chosen so that it carries
the template's bone(s) out of joint k onto the target's:

* one child c (a limb segment): M_k = Rot(b_c -> b'_c) (s u u^T + g (I - u u^T)), with
  b_c = J_c - J_k, u = b_c / |b_c|, s = |b'_c| / |b_c| the bone's length ratio and g
  the skeleton's overall size ratio (sum of bone lengths). The segment stretches
  along its bone by its own ratio and across it (girth) by the overall ratio, and
  turns to the target's rest direction.
* several children (the pelvis: hips and spine; spine3: neck and collars): the
  least-squares linear map taking every child bone b_c to b'_c, regularised towards
  g I (weight ``_MULTI_CHILD_RIDGE``) so that nearly coplanar children stay stable.
* no child (head, wrists, toes): the incoming bone's rotation and the overall ratio g.

Every vertex moves by the weighted blend  v' = sum_k w_k A_k(v).  Since
A_k(J_k) = J'_k and (for a single child) A_k(J_c) = J'_c, the pieces agree at the
joints: the mesh stays closed and the adapted body's joints are exactly the target
skeleton's rest joints (they are *set* to them; the vertices follow).
"""

from __future__ import annotations

import numpy as np

from core.skeleton import JOINT_INDEX, NUM_JOINTS, PARENTS, Skeleton

HIPS = (JOINT_INDEX["left_hip"], JOINT_INDEX["right_hip"])

_MULTI_CHILD_RIDGE = 1e-4  # m^2; child bones are ~1e-2 m^2, so this barely biases the fit

CHILDREN: tuple[tuple[int, ...], ...] = tuple(
    tuple(c for c in range(NUM_JOINTS) if PARENTS[c] == j) for j in range(NUM_JOINTS)
)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction a (3,) to direction b (3,)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1.0 + 1e-9:  # opposite: turn half a circle about any perpendicular axis
        axis = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def bone_maps(rest_joints: np.ndarray, target_joints: np.ndarray) -> np.ndarray:
    """(22, 3) template rest joints, (22, 3) target rest joints -> (22, 3, 3) M_k."""
    src = np.asarray(rest_joints, dtype=np.float64)
    dst = np.asarray(target_joints, dtype=np.float64)
    parents = list((0,) + PARENTS[1:])
    src_len = np.linalg.norm(src[1:] - src[parents[1:]], axis=-1)
    dst_len = np.linalg.norm(dst[1:] - dst[parents[1:]], axis=-1)
    g = float(dst_len.sum() / src_len.sum())
    maps = np.empty((NUM_JOINTS, 3, 3))
    for k in range(NUM_JOINTS):
        kids = CHILDREN[k]
        if len(kids) == 1:
            b, b2 = src[kids[0]] - src[k], dst[kids[0]] - dst[k]
            u = b / np.linalg.norm(b)
            s = np.linalg.norm(b2) / np.linalg.norm(b)
            stretch = s * np.outer(u, u) + g * (np.eye(3) - np.outer(u, u))
            maps[k] = rotation_between(b, b2) @ stretch
        elif kids:
            b = src[list(kids)] - src[k]  # (C, 3)
            b2 = dst[list(kids)] - dst[k]
            lam = _MULTI_CHILD_RIDGE
            maps[k] = (b2.T @ b + lam * g * np.eye(3)) @ np.linalg.inv(b.T @ b + lam * np.eye(3))
        else:
            p = PARENTS[k]
            maps[k] = g * rotation_between(src[k] - src[p], dst[k] - dst[p])
    return maps


def adapt_rest_body(
    vertices: np.ndarray, weights: np.ndarray, rest_joints: np.ndarray, skeleton: Skeleton
) -> tuple[np.ndarray, np.ndarray]:
    """Re-fit a rest body to ``skeleton``.

    Args:
        vertices: (V, 3) rest vertices; weights: (V, 22); rest_joints: (22, 3).
        skeleton: the target.

    Returns:
        vertices (V, 3) and rest joints (22, 3) of the adapted body: the joints are the
        skeleton's rest positions, placed with the pelvis above the template's pelvis
        (same x, y) and the body's lowest vertex on z = 0 (feet on the floor).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    weights = np.asarray(weights, dtype=np.float64)
    rest_joints = np.asarray(rest_joints, dtype=np.float64)
    target = skeleton.rest_positions() + rest_joints[0]
    # The pelvis joint is a convention, not a body part: a CMU skeleton's root lies ~3 cm
    # below the line of its hips, the template's 1.4 cm above it. The pelvis region is
    # therefore mapped about the hips' midpoint (where both conventions agree the body is),
    # not about the pelvis joint: mapped about the joint, the buttocks followed it and sat
    # 5-9 cm lower under the hips than on the character the user sees.
    src_anchor, dst_anchor = rest_joints.copy(), target.copy()
    src_anchor[0], dst_anchor[0] = rest_joints[list(HIPS)].mean(0), target[list(HIPS)].mean(0)
    maps = bone_maps(src_anchor, dst_anchor)
    # v' = sum_k w_k (J'_k + M_k (v - J_k)), evaluated as one blended affine map per vertex.
    shift = dst_anchor - np.einsum("kij,kj->ki", maps, src_anchor)  # (22, 3)
    blended_m = np.einsum("vk,kij->vij", weights, maps)
    blended_t = weights @ shift
    adapted = np.einsum("vij,vj->vi", blended_m, vertices) + blended_t
    lift = -adapted[:, 2].min()
    adapted[:, 2] += lift
    target = target.copy()
    target[:, 2] += lift
    return adapted, target
