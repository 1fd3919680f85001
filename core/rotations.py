"""Rotation conversions, all batched over any leading shape.

Glossary (names say what they convert, ``<to>_from_<from>``):

* ``matrix``     -- rotation matrix, shape (..., 3, 3); acts on column vectors, v' = R v.
* ``sixd``       -- the 6D representation: the first two *columns* of the matrix,
                    concatenated, shape (..., 6) = (R[:, 0], R[:, 1]).
* ``quat``       -- unit quaternion (w, x, y, z), shape (..., 4). Returned with w >= 0.
* ``axis_angle`` -- rotation vector: unit axis times angle in radians, shape (..., 3).
* ``euler``      -- three angles in radians, shape (..., 3), applied as *intrinsic*
                    rotations in the order the string names, as BVH channels do:
                    order "ZXY" means R = Rz(a0) @ Rx(a1) @ Ry(a2).

Every function takes a ``torch.Tensor`` or a ``numpy.ndarray`` and returns the same
kind (numpy in, numpy out, same float dtype), computing in torch.
"""

from __future__ import annotations

import functools

import numpy as np
import torch

_AXIS_INDEX = {"X": 0, "Y": 1, "Z": 2}


def _numpy_in_numpy_out(fn):
    """Let a torch function take numpy arrays: convert in, convert the result back."""

    @functools.wraps(fn)
    def wrapper(x, *args, **kwargs):
        if isinstance(x, np.ndarray):
            dtype = x.dtype if x.dtype in (np.float32, np.float64) else np.float64
            out = fn(torch.from_numpy(np.array(x, dtype=dtype, order="C")), *args, **kwargs)
            return out.numpy()
        return fn(x, *args, **kwargs)

    return wrapper


@_numpy_in_numpy_out
def matrix_from_quat(quat: torch.Tensor) -> torch.Tensor:
    """(..., 4) quaternions (w, x, y, z), normalised here -> (..., 3, 3) matrices."""
    q = quat / quat.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    two = 2.0
    m = torch.stack(
        [
            1 - two * (y * y + z * z), two * (x * y - z * w), two * (x * z + y * w),
            two * (x * y + z * w), 1 - two * (x * x + z * z), two * (y * z - x * w),
            two * (x * z - y * w), two * (y * z + x * w), 1 - two * (x * x + y * y),
        ],
        dim=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


@_numpy_in_numpy_out
def quat_from_matrix(matrix: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotation matrices -> (..., 4) unit quaternions (w, x, y, z), w >= 0.

    Uses the largest of the four candidate denominators (Shepperd's method) so that
    it stays accurate near 180-degree rotations.
    """
    m = matrix
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # the ten numbers the four candidates are made of, each computed once: 4*w^2, 4*x^2,
    # 4*y^2, 4*z^2, then the three differences and the three sums of the off-diagonals
    parts = torch.stack(
        [1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22,
         m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1],
         m[..., 1, 0] + m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 2, 1] + m[..., 1, 2]], dim=-1
    )
    # the candidate of the largest square, each proportional to q (Shepperd's four)
    best = parts[..., :4].argmax(dim=-1)
    q = torch.gather(parts, -1, _SHEPPERD.to(best.device)[best])
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return torch.where(q[..., :1] < 0, -q, q)


#: row i: where candidate i's (w, x, y, z) lie in ``quat_from_matrix``'s ten parts
_SHEPPERD = torch.tensor([[0, 4, 5, 6], [4, 1, 7, 8], [5, 7, 2, 9], [6, 8, 9, 3]])


@_numpy_in_numpy_out
def sixd_from_matrix(matrix: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 6): the first two columns, column 0 then column 1."""
    return torch.cat([matrix[..., :, 0], matrix[..., :, 1]], dim=-1)


@_numpy_in_numpy_out
def matrix_from_sixd(sixd: torch.Tensor) -> torch.Tensor:
    """(..., 6) -> (..., 3, 3) by Gram-Schmidt on the two columns (Zhou et al. 2019).

    Any 6 numbers with non-parallel halves give a valid rotation, which is why networks
    predict this representation.
    """
    a, b = sixd[..., :3], sixd[..., 3:]
    c0 = a / a.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    b = b - (c0 * b).sum(-1, keepdim=True) * c0
    c1 = b / b.norm(dim=-1, keepdim=True).clamp_min(1e-8)
    c2 = torch.cross(c0, c1, dim=-1)
    return torch.stack([c0, c1, c2], dim=-1)


@_numpy_in_numpy_out
def quat_from_axis_angle(axis_angle: torch.Tensor) -> torch.Tensor:
    """(..., 3) rotation vectors -> (..., 4) quaternions (w, x, y, z), w >= 0."""
    angle = axis_angle.norm(dim=-1, keepdim=True)
    half = angle / 2
    # sin(half)/angle, with its Taylor series near zero so gradients stay finite.
    small = angle < 1e-6
    safe = torch.where(small, torch.ones_like(angle), angle)
    scale = torch.where(small, 0.5 - angle * angle / 48, torch.sin(half) / safe)
    q = torch.cat([torch.cos(half), axis_angle * scale], dim=-1)
    return torch.where(q[..., :1] < 0, -q, q)


@_numpy_in_numpy_out
def axis_angle_from_quat(quat: torch.Tensor) -> torch.Tensor:
    """(..., 4) quaternions (w, x, y, z) -> (..., 3) rotation vectors, angle in [0, pi]."""
    q = quat / quat.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    q = torch.where(q[..., :1] < 0, -q, q)
    xyz = q[..., 1:]
    sin_half = xyz.norm(dim=-1, keepdim=True)
    angle = 2 * torch.atan2(sin_half, q[..., :1])
    small = sin_half < 1e-6
    safe = torch.where(small, torch.ones_like(sin_half), sin_half)
    scale = torch.where(small, 2.0 / q[..., :1].clamp_min(1e-12), angle / safe)
    return xyz * scale


def matrix_from_axis_angle(axis_angle):
    """(..., 3) rotation vectors -> (..., 3, 3) matrices."""
    return matrix_from_quat(quat_from_axis_angle(axis_angle))


def axis_angle_from_matrix(matrix):
    """(..., 3, 3) matrices -> (..., 3) rotation vectors."""
    return axis_angle_from_quat(quat_from_matrix(matrix))


def _check_order(order: str) -> tuple[int, int, int]:
    order = order.upper()
    if len(order) != 3 or set(order) != {"X", "Y", "Z"}:
        raise ValueError(f"Euler order must be a permutation of 'XYZ', got {order!r}")
    return tuple(_AXIS_INDEX[c] for c in order)  # type: ignore[return-value]


def _matrix_about_axis(axis: int, angle: torch.Tensor) -> torch.Tensor:
    c, s = torch.cos(angle), torch.sin(angle)
    one, zero = torch.ones_like(angle), torch.zeros_like(angle)
    if axis == 0:
        rows = [one, zero, zero, zero, c, -s, zero, s, c]
    elif axis == 1:
        rows = [c, zero, s, zero, one, zero, -s, zero, c]
    else:
        rows = [c, -s, zero, s, c, zero, zero, zero, one]
    return torch.stack(rows, dim=-1).reshape(angle.shape + (3, 3))


@_numpy_in_numpy_out
def matrix_from_euler(euler: torch.Tensor, order: str) -> torch.Tensor:
    """(..., 3) intrinsic Euler angles in radians, in ``order`` -> (..., 3, 3)."""
    axes = _check_order(order)
    m = _matrix_about_axis(axes[0], euler[..., 0])
    m = m @ _matrix_about_axis(axes[1], euler[..., 1])
    return m @ _matrix_about_axis(axes[2], euler[..., 2])


@_numpy_in_numpy_out
def euler_from_matrix(matrix: torch.Tensor, order: str) -> torch.Tensor:
    """(..., 3, 3) -> (..., 3) intrinsic Euler angles in radians for ``order``.

    The middle angle lies in [-pi/2, pi/2]. At gimbal lock (middle angle +-90 degrees)
    the last angle is set to 0 and the first carries the whole remaining rotation.
    """
    i, j, k = _check_order(order)
    parity = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    m = matrix
    sin_b = (parity * m[..., i, k]).clamp(-1.0, 1.0)
    b = torch.asin(sin_b)
    a = torch.atan2(-parity * m[..., j, k], m[..., k, k])
    c = torch.atan2(-parity * m[..., i, j], m[..., i, i])
    # Gimbal lock: cos(b) ~ 0 and the two formulas above divide 0 by 0.
    locked = sin_b.abs() > 1 - 1e-9
    a_locked = torch.atan2(parity * m[..., k, j], m[..., j, j])
    a = torch.where(locked, a_locked, a)
    c = torch.where(locked, torch.zeros_like(c), c)
    return torch.stack([a, b, c], dim=-1)


@_numpy_in_numpy_out
def quat_multiply(q1: torch.Tensor, q2) -> torch.Tensor:
    """Hamilton product q1 * q2 of (..., 4) quaternions (w, x, y, z)."""
    q2 = torch.as_tensor(q2, dtype=q1.dtype)
    w1, x1, y1, z1 = q1.unbind(-1)
    w2, x2, y2, z2 = q2.unbind(-1)
    return torch.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        dim=-1,
    )


@_numpy_in_numpy_out
def quat_slerp(q0: torch.Tensor, q1, t) -> torch.Tensor:
    """Spherical interpolation of (..., 4) quaternions at fractions t (broadcast to (...)).

    Takes the short way (flips q1 when the dot product is negative) and falls back to
    normalised linear interpolation for nearly identical rotations.
    """
    q1 = torch.as_tensor(q1, dtype=q0.dtype)
    t = torch.as_tensor(t, dtype=q0.dtype)[..., None]
    dot = (q0 * q1).sum(-1, keepdim=True)
    q1 = torch.where(dot < 0, -q1, q1)
    dot = dot.abs().clamp(max=1.0)
    theta = torch.acos(dot)
    sin_theta = torch.sin(theta)
    close = sin_theta < 1e-6
    safe = torch.where(close, torch.ones_like(sin_theta), sin_theta)
    w0 = torch.where(close, 1 - t, torch.sin((1 - t) * theta) / safe)
    w1 = torch.where(close, t, torch.sin(t * theta) / safe)
    q = w0 * q0 + w1 * q1
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return torch.where(q[..., :1] < 0, -q, q)


@_numpy_in_numpy_out
def matrix_about_z(angle: torch.Tensor) -> torch.Tensor:
    """(...) angles in radians -> (..., 3, 3) rotations about the world Z (up) axis."""
    return _matrix_about_axis(2, angle)
