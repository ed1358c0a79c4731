"""Homogeneous transforms, elementary rotations and ZYX Euler angles.

Conventions (see docs/design.md and the thesis, eq. 2.3): a pose ``T_a_b`` maps
coordinates in frame ``b`` to frame ``a`` as ``p_a = T_a_b @ [p_b, 1]``; the
translation sits in ``T[:3, 3]`` (the thesis writes it in the first column of
a matrix acting on ``{1 x y z}``; the content is the same). Attitude is the
ZYX Euler triple ``(phi1, phi2, phi3)`` with ``R = Rz(phi1) Ry(phi2) Rx(phi3)``.
Every function accepts leading batch dimensions.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "euler_rate_matrix",
    "euler_zyx_faithful",
    "euler_zyx_from_matrix",
    "matrix_from_euler_zyx",
    "rot_x",
    "rot_y",
    "rot_z",
    "rotation_z_to",
    "shape_transform",
    "transform",
    "wrap_angle",
]


def rot_z(angle: np.ndarray | float) -> np.ndarray:
    """Rotation matrix about z (the elementary rotations of Appendix A).

    Parameters
    ----------
    angle : float or array, shape (...)
        Rotation angle [rad].

    Returns
    -------
    array, shape (..., 3, 3)
    """
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([c, -s, z, s, c, z, z, z, o], axis=-1).reshape((*np.shape(c), 3, 3))


def rot_y(angle: np.ndarray | float) -> np.ndarray:
    """Rotation matrix about y (the elementary rotations of Appendix A).

    Parameters
    ----------
    angle : float or array, shape (...)
        Rotation angle [rad].

    Returns
    -------
    array, shape (..., 3, 3)
    """
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([c, z, s, z, o, z, -s, z, c], axis=-1).reshape((*np.shape(c), 3, 3))


def rot_x(angle: np.ndarray | float) -> np.ndarray:
    """Rotation matrix about x (the elementary rotations of Appendix A).

    Parameters
    ----------
    angle : float or array, shape (...)
        Rotation angle [rad].

    Returns
    -------
    array, shape (..., 3, 3)
    """
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack([o, z, z, z, c, -s, z, s, c], axis=-1).reshape((*np.shape(c), 3, 3))


def matrix_from_euler_zyx(phi: np.ndarray) -> np.ndarray:
    """Rotation ``Rz(phi1) Ry(phi2) Rx(phi3)`` (thesis eq. 2.3).

    Parameters
    ----------
    phi : array, shape (..., 3)
        ZYX Euler angles [rad].

    Returns
    -------
    array, shape (..., 3, 3)
    """
    phi = np.asarray(phi, dtype=float)
    return rot_z(phi[..., 0]) @ rot_y(phi[..., 1]) @ rot_x(phi[..., 2])


def euler_zyx_from_matrix(R: np.ndarray) -> np.ndarray:
    """ZYX Euler angles ``(phi1, phi2, phi3)`` of a rotation (inverse of eq. 2.3).

    ``phi2`` is in [-pi/2, pi/2]; ``phi1`` and ``phi3`` in (-pi, pi]. At the
    singularity ``|phi2| = pi/2`` only ``phi1 -/+ phi3`` is defined; ``phi3``
    is then returned as 0.

    Parameters
    ----------
    R : array, shape (..., 3, 3)
        Rotation matrices.

    Returns
    -------
    array, shape (..., 3), [rad]
    """
    R = np.asarray(R, dtype=float)
    c2 = np.hypot(R[..., 0, 0], R[..., 1, 0])
    phi2 = np.arctan2(-R[..., 2, 0], c2)  # well conditioned, in [-pi/2, pi/2]
    # at the singularity (c2 ~ sqrt(eps)) (-R12, R22) = (sin, cos) of phi1 -/+ phi3
    sing = c2 < 1e-8
    phi1 = np.where(
        sing, np.arctan2(-R[..., 0, 1], R[..., 1, 1]), np.arctan2(R[..., 1, 0], R[..., 0, 0])
    )
    phi3 = np.where(sing, 0.0, np.arctan2(R[..., 2, 1], R[..., 2, 2]))
    return np.stack([phi1, phi2, phi3], axis=-1)


def euler_zyx_faithful(R: np.ndarray) -> np.ndarray:
    """ZYX Euler angles that rebuild ``R`` to rounding, also next to ``|phi2| = pi/2``.

    :func:`euler_zyx_from_matrix` treats ``cos(phi2) < 1e-8`` as the
    singularity, which moves a frame by up to ``1e-8`` rad; and the
    textbook ``phi3 = atan2(R21, R22)`` has errors ``eps / cos(phi2)`` that do
    not cancel against those of ``phi1``. Here ``phi1`` and ``phi2`` come
    from the first column and ``phi3`` from ``Ry(phi2)^T Rz(phi1)^T R``, a
    rotation about x up to rounding, so ``matrix_from_euler_zyx`` of the
    result differs from ``R`` by a few ``eps`` (robot files such as URDF hold
    pitches of ``1.57079632679``, 3.4e-12 rad from the singularity).

    Parameters
    ----------
    R : array, shape (..., 3, 3)
        Rotation matrices.

    Returns
    -------
    array, shape (..., 3), [rad]
        ``(phi1, phi2, phi3)`` with ``R = Rz(phi1) Ry(phi2) Rx(phi3)``.
    """
    R = np.asarray(R, dtype=float)
    c2 = np.hypot(R[..., 0, 0], R[..., 1, 0])
    phi2 = np.arctan2(-R[..., 2, 0], c2)
    phi1 = np.where(
        c2 > 0.0, np.arctan2(R[..., 1, 0], R[..., 0, 0]), np.arctan2(-R[..., 0, 1], R[..., 1, 1])
    )
    M = np.swapaxes(rot_z(phi1) @ rot_y(phi2), -1, -2) @ R
    phi3 = np.arctan2(M[..., 2, 1] - M[..., 1, 2], M[..., 1, 1] + M[..., 2, 2])
    return np.stack([phi1, phi2, phi3], axis=-1)


def euler_rate_matrix(phi: np.ndarray) -> np.ndarray:
    """Matrix ``E`` with ``omega = E(phi) dphi`` for ZYX Euler angles.

    ``omega`` is the angular velocity in the fixed (outer) frame. Its columns
    are the axes of the three elementary rotations: ``z``, ``Rz(phi1) y`` and
    ``Rz(phi1) Ry(phi2) x``. Singular where ``cos(phi2) = 0``.

    Parameters
    ----------
    phi : array, shape (..., 3), [rad]
        ZYX Euler angles ``phi1 phi2 phi3`` (eq. 2.3).

    Returns
    -------
    array, shape (..., 3, 3)
    """
    phi = np.asarray(phi, dtype=float)
    c1, s1 = np.cos(phi[..., 0]), np.sin(phi[..., 0])
    c2, s2 = np.cos(phi[..., 1]), np.sin(phi[..., 1])
    z, o = np.zeros_like(c1), np.ones_like(c1)
    cols = [
        np.stack([z, z, o], axis=-1),
        np.stack([-s1, c1, z], axis=-1),
        np.stack([c1 * c2, s1 * c2, -s2], axis=-1),
    ]
    return np.stack(cols, axis=-1)


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles into (-pi, pi], for Euler-angle residuals (eq. 2.7).

    Parameters
    ----------
    angle : float or array, shape (...)
        Angles [rad].

    Returns
    -------
    array, shape (...)
        The same angles in (-pi, pi] [rad].
    """
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


def transform(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Homogeneous 4x4 transform(s) from a rotation and a translation.

    Parameters
    ----------
    R : array, shape (..., 3, 3)
        Rotation.
    p : array, shape (..., 3)
        Translation [m].

    Returns
    -------
    array, shape (..., 4, 4)
        ``[[R, p], [0, 1]]``, batch shapes broadcast.
    """
    R = np.asarray(R, dtype=float)
    p = np.asarray(p, dtype=float)
    batch = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    T = np.zeros((*batch, 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def shape_transform(shape: np.ndarray) -> np.ndarray:
    """Shape matrix ``S = Trans(a, b, c) Rz(alpha) Ry(beta) Rx(gamma)`` (Appendix A).

    Parameters
    ----------
    shape : array, shape (..., 6)
        ``(a, b, c)`` [m] and ``(alpha, beta, gamma)`` [rad].

    Returns
    -------
    array, shape (..., 4, 4)
    """
    shape = np.asarray(shape, dtype=float)
    return transform(matrix_from_euler_zyx(shape[..., 3:6]), shape[..., 0:3])


def rotation_z_to(axis: np.ndarray) -> np.ndarray:
    """The fixed rotation ``A`` that takes ``z`` to a joint axis: ``A @ [0, 0, 1] = axis``.

    ``A = I + [v]x + [v]x^2 / (1 + a_z)`` with ``v = z x axis`` (the shortest
    turn), for ``a_z >= 0``; for ``a_z < 0`` it is ``Rx(pi)`` times the turn of
    ``Rx(pi)^T axis``, so ``z -> z`` gives ``I`` and ``z -> -z`` gives
    ``Rx(pi)`` exactly. Importers absorb ``A`` into the shape transforms around
    a joint so that the joint turns (or slides) about z (thesis section 2.2).

    Parameters
    ----------
    axis : array, shape (3,)
        Unit vector.

    Returns
    -------
    array, shape (3, 3)
    """
    x, y, z = (float(v) for v in np.asarray(axis, dtype=float))
    flip = z < 0.0
    if flip:
        y, z = -y, -z
    K = np.array([[0.0, 0.0, x], [0.0, 0.0, y], [-x, -y, 0.0]])
    A = np.eye(3) + K + (K @ K) / (1.0 + z)
    return np.diag([1.0, -1.0, -1.0]) @ A if flip else A
