"""Elementary rotations, ZYX Euler angles (thesis eq. 2.3) and shape matrices."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from calib.kinematics.transforms import (
    euler_rate_matrix,
    euler_zyx_from_matrix,
    matrix_from_euler_zyx,
    rot_x,
    rot_y,
    rot_z,
    shape_transform,
    transform,
    wrap_angle,
)

C30 = np.sqrt(3.0) / 2.0  # cos 30 deg
S30 = 0.5  # sin 30 deg
A30 = np.pi / 6.0


def eq_2_3(phi: np.ndarray) -> np.ndarray:
    """Thesis eq. 2.3 written out element by element."""
    c1, c2, c3 = np.cos(phi)
    s1, s2, s3 = np.sin(phi)
    return np.array(
        [
            [c1 * c2, c1 * s2 * s3 - s1 * c3, c1 * s2 * c3 + s1 * s3],
            [s1 * c2, s1 * s2 * s3 + c1 * c3, s1 * s2 * c3 - c1 * s3],
            [-s2, c2 * s3, c2 * c3],
        ]
    )


def skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def homogeneous(R: np.ndarray | None = None, p: np.ndarray | None = None) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


# -- elementary rotations ------------------------------------------------------------


def test_rot_x_30deg():
    expected = np.array([[1.0, 0.0, 0.0], [0.0, C30, -S30], [0.0, S30, C30]])
    assert_allclose(rot_x(A30), expected, rtol=0, atol=1e-15)


def test_rot_y_30deg():
    expected = np.array([[C30, 0.0, S30], [0.0, 1.0, 0.0], [-S30, 0.0, C30]])
    assert_allclose(rot_y(A30), expected, rtol=0, atol=1e-15)


def test_rot_z_30deg():
    expected = np.array([[C30, -S30, 0.0], [S30, C30, 0.0], [0.0, 0.0, 1.0]])
    assert_allclose(rot_z(A30), expected, rtol=0, atol=1e-15)


def test_rot_z_moves_x_axis_towards_y():
    """A positive rotation about z turns x into y (right-handed)."""
    assert_allclose(rot_z(np.pi / 2) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    assert_allclose(rot_x(np.pi / 2) @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], atol=1e-15)
    assert_allclose(rot_y(np.pi / 2) @ [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], atol=1e-15)


@pytest.mark.parametrize("rot", [rot_x, rot_y, rot_z])
def test_elementary_rotation_batch_shape(rot):
    angles = np.random.default_rng(1).uniform(-4, 4, (2, 5))
    R = rot(angles)
    assert R.shape == (2, 5, 3, 3)
    for idx in np.ndindex(2, 5):
        assert_array_equal(R[idx], rot(angles[idx]))


# -- ZYX Euler angles ----------------------------------------------------------------


def test_matrix_from_euler_zyx_is_eq_2_3():
    rng = np.random.default_rng(2)
    for phi in rng.uniform(-np.pi, np.pi, (50, 3)):
        assert_allclose(matrix_from_euler_zyx(phi), eq_2_3(phi), rtol=0, atol=1e-15)


def test_matrix_from_euler_zyx_at_hand_worked_angles():
    """phi = (90, 0, 90) deg: Rz(90) Rx(90) maps x->y, y->z, z->x."""
    R = matrix_from_euler_zyx(np.array([np.pi / 2, 0.0, np.pi / 2]))
    expected = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    assert_allclose(R, expected, rtol=0, atol=1e-15)


def test_euler_round_trip():
    rng = np.random.default_rng(3)
    n = 2000
    phi = np.column_stack(
        [
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3, n),
            rng.uniform(-np.pi, np.pi, n),
        ]
    )
    back = euler_zyx_from_matrix(matrix_from_euler_zyx(phi))
    # near |phi2| = pi/2 the split of phi1/phi3 loses ~eps / cos(phi2) digits
    assert_allclose(back, phi, rtol=0, atol=1e-11)
    assert np.all(np.abs(back[:, 1]) <= np.pi / 2)


def test_euler_from_matrix_ranges():
    rng = np.random.default_rng(4)
    phi = euler_zyx_from_matrix(matrix_from_euler_zyx(rng.uniform(-10, 10, (500, 3))))
    assert np.all((phi[:, [0, 2]] > -np.pi) & (phi[:, [0, 2]] <= np.pi))
    assert np.all(np.abs(phi[:, 1]) <= np.pi / 2)


def test_euler_from_matrix_represents_any_rotation():
    """Angles outside the principal ranges give a different triple, same matrix."""
    rng = np.random.default_rng(5)
    phi = rng.uniform(-10, 10, (500, 3))
    R = matrix_from_euler_zyx(phi)
    assert_allclose(matrix_from_euler_zyx(euler_zyx_from_matrix(R)), R, rtol=0, atol=1e-13)


@pytest.mark.parametrize("phi2", [np.pi / 2, -np.pi / 2])
def test_euler_from_matrix_at_exact_singularity(phi2):
    """Documented: at |phi2| = pi/2 only phi1 -/+ phi3 is defined, phi3 is returned as 0.

    The matrix here is built exactly (``cos(phi2)`` is 0, not 6e-17, as it is
    for a measured or symbolically composed rotation). The first column of R is
    then exactly zero, ``arctan2(R21, R11)`` returns 0, and the rotation about
    z is lost: ``euler_zyx_from_matrix`` returns ``(0, phi2, 0)`` for every
    ``Rz(0.3) Ry(+-pi/2)``. FAILS with the current calib/transforms.py.
    """
    s = np.sign(phi2)
    Ry = np.array([[0.0, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, 0.0]])  # Ry(+-pi/2), exact
    R = rot_z(0.3) @ Ry
    phi = euler_zyx_from_matrix(R)
    assert_allclose(phi, [0.3, phi2, 0.0], rtol=0, atol=1e-15)
    assert_allclose(matrix_from_euler_zyx(phi), R, rtol=0, atol=1e-15)


def test_euler_round_trip_at_singularity_with_rounding():
    """``Rz(a) Ry(pi/2)`` composed in floating point: R31 = -1, R32/R33 are ~1e-17 noise.

    ``arctan2(R32, R33)`` and ``arctan2(R21, R11)`` of noise give arbitrary
    phi3 and phi1 whose difference is not ``a``: the returned angles describe
    a rotation up to ~1 away from R (the documented behaviour is phi3 = 0 and
    phi1 carrying ``a``). FAILS with the current calib/transforms.py.
    """
    rng = np.random.default_rng(11)
    for a, c in rng.uniform(-3, 3, (10, 2)):
        R = rot_x(c) @ rot_x(-c) @ rot_z(a) @ rot_y(np.pi / 2) @ rot_z(c) @ rot_z(-c)
        assert abs(R[2, 0] + 1.0) < 1e-15
        phi = euler_zyx_from_matrix(R)
        assert_allclose(matrix_from_euler_zyx(phi), R, rtol=0, atol=1e-12)
        assert_allclose(phi, [a, np.pi / 2, 0.0], rtol=0, atol=1e-12)


def test_euler_batch_shapes():
    rng = np.random.default_rng(6)
    phi = rng.uniform(-1.2, 1.2, (4, 5, 3))
    R = matrix_from_euler_zyx(phi)
    assert R.shape == (4, 5, 3, 3)
    assert_allclose(R[2, 3], eq_2_3(phi[2, 3]), rtol=0, atol=1e-15)
    back = euler_zyx_from_matrix(R)
    assert back.shape == (4, 5, 3)
    assert_allclose(back, phi, rtol=0, atol=1e-13)
    E = euler_rate_matrix(phi)
    assert E.shape == (4, 5, 3, 3)
    assert_allclose(E[1, 4], euler_rate_matrix(phi[1, 4]), rtol=0, atol=0)
    assert matrix_from_euler_zyx(phi[0, 0]).shape == (3, 3)
    assert euler_zyx_from_matrix(R[0, 0]).shape == (3,)


# -- wrap_angle ----------------------------------------------------------------------


def test_wrap_angle_boundaries():
    assert wrap_angle(np.pi) == np.pi
    assert wrap_angle(-np.pi) == np.pi
    assert_allclose(wrap_angle(3 * np.pi / 2), -np.pi / 2, rtol=0, atol=1e-15)
    assert_allclose(wrap_angle(-3 * np.pi / 2), np.pi / 2, rtol=0, atol=1e-15)
    assert wrap_angle(0.0) == 0.0
    assert_allclose(wrap_angle(2 * np.pi + 0.25), 0.25, rtol=0, atol=1e-15)
    assert_allclose(wrap_angle(-0.25 - 4 * np.pi), -0.25, rtol=0, atol=1e-14)


def test_wrap_angle_random():
    rng = np.random.default_rng(7)
    a = rng.uniform(-30, 30, (40, 25))
    w = wrap_angle(a)
    assert w.shape == a.shape
    assert np.all((w > -np.pi) & (w <= np.pi))
    turns = (a - w) / (2 * np.pi)
    assert_allclose(turns, np.round(turns), rtol=0, atol=1e-12)


# -- euler_rate_matrix ---------------------------------------------------------------


def test_euler_rate_matrix_hand_worked():
    """At phi = (30 deg, 30 deg, *): columns z, Rz(phi1) y, Rz(phi1) Ry(phi2) x."""
    E = euler_rate_matrix(np.array([A30, A30, 1.0]))
    expected = np.array(
        [
            [0.0, -S30, C30 * C30],
            [0.0, C30, S30 * C30],
            [1.0, 0.0, -S30],
        ]
    )
    assert_allclose(E, expected, rtol=0, atol=1e-15)


def test_euler_rate_matrix_finite_difference():
    """d/dt R(phi + t dphi) R(phi)^T at t = 0 is skew(E(phi) dphi) (fixed-frame omega)."""
    rng = np.random.default_rng(8)
    h = 1e-3
    for _ in range(20):
        phi = rng.uniform(-1.3, 1.3, 3) * [2.4, 1.0, 2.4]
        dphi = rng.normal(size=3)
        R0T = matrix_from_euler_zyx(phi).T

        def central(step, phi=phi, dphi=dphi, R0T=R0T):
            Rp = matrix_from_euler_zyx(phi + step * dphi)
            Rm = matrix_from_euler_zyx(phi - step * dphi)
            return (Rp - Rm) @ R0T / (2 * step)

        d1, d2 = central(h), central(h / 2)
        W = (4 * d2 - d1) / 3  # Richardson: O(h^4)
        omega = euler_rate_matrix(phi) @ dphi
        assert_allclose(W, skew(omega), rtol=0, atol=1e-10)


# -- shape matrices ------------------------------------------------------------------


def test_shape_transform_by_hand():
    rng = np.random.default_rng(9)
    for _ in range(20):
        a, b, c = rng.uniform(-1, 1, 3)
        alpha, beta, gamma = rng.uniform(-np.pi, np.pi, 3)
        ca, sa, cb, sb, cg, sg = (f(x) for x in (alpha, beta, gamma) for f in (np.cos, np.sin))
        trans = homogeneous(p=[a, b, c])
        Rz = homogeneous(np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]]))
        Ry = homogeneous(np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]]))
        Rx = homogeneous(np.array([[1, 0, 0], [0, cg, -sg], [0, sg, cg]]))
        expected = trans @ Rz @ Ry @ Rx
        S = shape_transform(np.array([a, b, c, alpha, beta, gamma]))
        assert S.shape == (4, 4)
        assert_allclose(S, expected, rtol=0, atol=1e-15)


def test_shape_transform_hand_worked_a4_tool():
    """A4 slot 5: Trans(0.875, -0.125, 3) Rz(171 deg) Rx(90 deg)."""
    c, s = np.cos(np.radians(171)), np.sin(np.radians(171))
    S = shape_transform(np.array([0.875, -0.125, 3.0, np.radians(171), 0.0, np.pi / 2]))
    # Rz(171) Rx(90): columns Rz x, z, -Rz y
    expected = np.array(
        [
            [c, 0.0, s, 0.875],
            [s, 0.0, -c, -0.125],
            [0.0, 1.0, 0.0, 3.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    assert_allclose(S, expected, rtol=0, atol=1e-15)


def test_shape_transform_batch_shape():
    rng = np.random.default_rng(10)
    shape = rng.uniform(-1, 1, (3, 2, 6))
    S = shape_transform(shape)
    assert S.shape == (3, 2, 4, 4)
    assert_allclose(S[1, 0], shape_transform(shape[1, 0]), rtol=0, atol=0)
    assert_array_equal(S[..., 3, :], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (3, 2, 4)))


def test_transform_layout_and_broadcast():
    R = rot_z(np.array([0.1, 0.2]))
    p = np.array([1.0, 2.0, 3.0])
    T = transform(R, p)
    assert T.shape == (2, 4, 4)
    assert_array_equal(T[:, :3, :3], R)
    assert_array_equal(T[:, :3, 3], [p, p])
    assert_array_equal(T[:, 3], [[0, 0, 0, 1], [0, 0, 0, 1]])
