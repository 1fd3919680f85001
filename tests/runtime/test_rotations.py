import numpy as np
import pytest
import torch

from core import rotations as R


def _random_matrices(n=500, seed=0):
    g = torch.Generator().manual_seed(seed)
    return R.matrix_from_quat(torch.randn(n, 4, generator=g, dtype=torch.float64))


def test_matrices_are_rotations():
    m = _random_matrices()
    eye = torch.eye(3, dtype=torch.float64).expand_as(m)
    assert torch.allclose(m @ m.transpose(-1, -2), eye, atol=1e-12)
    assert torch.allclose(torch.linalg.det(m), torch.ones(len(m), dtype=torch.float64), atol=1e-12)


def test_quat_round_trip_and_sign():
    m = _random_matrices()
    q = R.quat_from_matrix(m)
    assert (q[:, 0] >= 0).all()
    assert torch.allclose(R.matrix_from_quat(q), m, atol=1e-12)


def test_quat_near_180_degrees():
    aa = torch.tensor([[np.pi - 1e-7, 0, 0], [0, np.pi, 0], [0, 0, np.pi]], dtype=torch.float64)
    m = R.matrix_from_axis_angle(aa)
    assert torch.allclose(R.matrix_from_quat(R.quat_from_matrix(m)), m, atol=1e-9)


def test_sixd_round_trip():
    m = _random_matrices()
    d6 = R.sixd_from_matrix(m)
    assert d6.shape == (500, 6)
    assert torch.allclose(R.matrix_from_sixd(d6), m, atol=1e-12)
    # Unnormalised input still gives a rotation whose first column is the direction of a.
    out = R.matrix_from_sixd(d6 * 3.0)
    assert torch.allclose(out, m, atol=1e-12)


def test_axis_angle_round_trip_including_zero():
    m = _random_matrices()
    assert torch.allclose(R.matrix_from_axis_angle(R.axis_angle_from_matrix(m)), m, atol=1e-10)
    zero = torch.zeros(2, 3, dtype=torch.float64)
    assert torch.allclose(R.matrix_from_axis_angle(zero), torch.eye(3, dtype=torch.float64).expand(2, 3, 3))
    assert torch.allclose(R.axis_angle_from_matrix(torch.eye(3, dtype=torch.float64)), torch.zeros(3, dtype=torch.float64))


def test_axis_angle_gradient_finite_at_zero():
    aa = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    R.matrix_from_axis_angle(aa).sum().backward()
    assert torch.isfinite(aa.grad).all()


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_euler_round_trip(order):
    m = _random_matrices()
    assert torch.allclose(R.matrix_from_euler(R.euler_from_matrix(m, order), order), m, atol=1e-12)
    locked = torch.tensor([[0.3, np.pi / 2, 0.4], [0.3, -np.pi / 2, 0.4]], dtype=torch.float64)
    ml = R.matrix_from_euler(locked, order)
    assert torch.allclose(R.matrix_from_euler(R.euler_from_matrix(ml, order), order), ml, atol=1e-9)


def test_euler_is_intrinsic_in_channel_order():
    # ZXY: R = Rz(a) Rx(b) Ry(c).
    a, b, c = 0.3, -0.7, 1.1
    got = R.matrix_from_euler(np.array([a, b, c]), "ZXY")
    want = R.matrix_about_z(np.array(a)) @ R.matrix_from_axis_angle(np.array([b, 0, 0])) @ R.matrix_from_axis_angle(np.array([0, c, 0]))
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_numpy_in_numpy_out_keeps_dtype():
    q = np.array([[1.0, 0, 0, 0]], dtype=np.float32)
    out = R.matrix_from_quat(q)
    assert isinstance(out, np.ndarray) and out.dtype == np.float32
    assert R.matrix_about_z(np.array(0.5)).shape == (3, 3)


def test_slerp_endpoints_midpoint_and_short_way():
    q0 = R.quat_from_axis_angle(np.array([0.0, 0.0, 0.0]))
    q1 = R.quat_from_axis_angle(np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(R.quat_slerp(q0, q1, 0.0), q0, atol=1e-12)
    np.testing.assert_allclose(R.quat_slerp(q0, q1, 1.0), q1, atol=1e-12)
    np.testing.assert_allclose(R.axis_angle_from_quat(R.quat_slerp(q0, q1, 0.5)), [0, 0, 0.5], atol=1e-12)
    # -q1 is the same rotation: slerp must still take the 1-radian way.
    np.testing.assert_allclose(R.axis_angle_from_quat(R.quat_slerp(q0, -q1, 0.25)), [0, 0, 0.25], atol=1e-12)


def test_quat_multiply_matches_matrices():
    m = _random_matrices(50)
    q = R.quat_from_matrix(m)
    prod = R.quat_multiply(q[:25], q[25:])
    assert torch.allclose(R.matrix_from_quat(prod), m[:25] @ m[25:], atol=1e-12)


def test_golden_values():
    # Golden numbers, checked against scipy's independent implementation.
    aa = np.array([0.1, -0.2, 0.3])
    q = R.quat_from_axis_angle(aa)
    np.testing.assert_allclose(q, [0.98255098, 0.04970884, -0.09941769, 0.14912653], atol=1e-8)
    m = R.matrix_from_quat(q)
    np.testing.assert_allclose(R.sixd_from_matrix(m), [0.9357548, 0.28316496, 0.21019171, -0.30293271, 0.95058062, 0.06803132], atol=1e-7)


def test_agrees_with_scipy():
    from scipy.spatial.transform import Rotation

    m = _random_matrices(100).numpy()
    ref = Rotation.from_matrix(m)
    np.testing.assert_allclose(R.axis_angle_from_matrix(m), ref.as_rotvec(), atol=1e-9)
    for order in ("ZXY", "XYZ", "ZYX"):
        np.testing.assert_allclose(R.matrix_from_euler(ref.as_euler(order), order), m, atol=1e-9)
