"""The lab's triaxial accelerometer: the specific force of the simulated motion.

A real accelerometer reads the specific force of the point it is glued to,
``s = R^T (a - g)`` (its axes ``R``, the point's world acceleration ``a``,
gravity ``g``). MuJoCo's ``accelerometer`` sensor does not read the motion
the integrator produces: with ``implicitfast`` it reads the explicit
acceleration ``M^-1 f`` while the state moves by ``(M - h D)^-1 f``, a gain
0.2-0.9 % off the motion per axis (docs/decomposition.md, "Measured").
So the lab records where the site is, not MuJoCo's sensor:

- a ``framepos`` sensor per accelerometer site (world position of the
  point; all of them in one block of rows) and a ``framequat`` sensor per
  body carrying accelerometers (the site frame is the body's frame), both
  position-stage values of state ``k`` at rollout row ``k``
  (:func:`bench.vibration.shaker.add_accelerometers`);
- ``a_k`` from the positions by the centred second-difference stencil of
  :data:`STENCIL_ORDER` (:func:`second_difference_stencil`): its error
  against ``-w^2`` is ``(w h)^8 / 3150`` (3e-8 at 100 Hz and ``h`` = 0.5 ms;
  the 2nd-order stencil's ``(w h)^2 / 12`` is 0.8 %);
- ``s_k = R_k^T (a_k - g)`` with ``R_k`` from the quaternion of the same row.

Time alignment: ``s_k`` is centred on state ``k``, as MuJoCo's accelerometer
at row ``k`` and the load cell's force at row ``k`` are; the stencil needs
``p = STENCIL_ORDER / 2`` rows on each side, which the shaker test simulates
(``p`` steps before its first sample and after its last).

:func:`specific_force` computes ``s`` in one compiled pass over the
rollout's sensor data (numba; :func:`specific_force_reference` is the numpy
form it is tested against). :func:`specific_force_frf` is its exact linear
response: the stencil's discrete response times the positions' FRF, rotated,
plus the gravity-tilt term of the quaternion's FRF.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from functools import cache
from typing import Any

import numpy as np

__all__ = [
    "STENCIL_ORDER",
    "AccelerometerRows",
    "quat_matrix",
    "second_difference_stencil",
    "specific_force",
    "specific_force_frf",
    "specific_force_reference",
    "stencil_response",
]

#: order of accuracy of the centred second difference (9 points)
STENCIL_ORDER = 8


@cache
def _stencil(order: int) -> tuple[float, ...]:
    p = order // 2
    # Taylor conditions sum_j c_j j^m = 2 [m = 2], m = 0, 2, .., 2p (even m; c symmetric)
    A = [[Fraction(j) ** m for j in range(p + 1)] for m in range(0, 2 * p + 1, 2)]
    w = [Fraction(1)] + [Fraction(2)] * p  # c_0 once, c_j and c_-j together
    A = [[a * wj for a, wj in zip(row, w, strict=True)] for row in A]
    b = [Fraction(0)] * (p + 1)
    b[1] = Fraction(2)
    # exact Gaussian elimination (the system is tiny; fractions: no rounding)
    n = p + 1
    M = [[*row, b[i]] for i, row in enumerate(A)]
    for i in range(n):
        piv = next(r for r in range(i, n) if M[r][i] != 0)
        M[i], M[piv] = M[piv], M[i]
        for r in range(n):
            if r != i and M[r][i] != 0:
                f = M[r][i] / M[i][i]
                M[r] = [x - f * y for x, y in zip(M[r], M[i], strict=True)]
    half = [M[i][n] / M[i][i] for i in range(n)]
    return tuple(float(c) for c in half[:0:-1] + half)


def second_difference_stencil(order: int = STENCIL_ORDER) -> np.ndarray:
    """Weights of the centred second difference of the given order of accuracy.

    ``x''(t_k) ~ sum_j c_j x_(k+j) / h^2``, ``j = -p .. p``, ``p = order / 2``
    (order 2: 1, -2, 1; order 8: -1/560, 8/315, -1/5, 8/5, -205/72, ...).

    Parameters
    ----------
    order : int
        Even order of accuracy, 2 to 16.

    Returns
    -------
    array, shape (order + 1,)
        ``c_-p .. c_p`` [-] (divide by ``h^2``).
    """
    if order % 2 or not 2 <= order <= 16:
        raise ValueError(f"stencil order: an even number in 2 .. 16, got {order}")
    return np.array(_stencil(int(order)))


def stencil_response(freq_hz: np.ndarray, dt: float, order: int = STENCIL_ORDER) -> np.ndarray:
    """Exact discrete response of the stencil, ``sum_j c_j exp(j w j h) / h^2``.

    Real (the stencil is symmetric), ``-w^2 (1 + O((w h)^order))``.

    Parameters
    ----------
    freq_hz : array, shape (n_freq,)
        Frequencies [Hz].
    dt : float
        Sample interval ``h`` [s].
    order : int
        Order of the stencil.

    Returns
    -------
    array, shape (n_freq,)
        [1/s^2].
    """
    c = second_difference_stencil(order)
    p = len(c) // 2
    wh = 2 * np.pi * np.asarray(freq_hz, float) * dt
    j = np.arange(1, p + 1)
    # c_0 = -2 sum c_j: c_0 + 2 sum c_j cos(j w h) = -4 sum c_j sin^2(j w h / 2), no cancellation
    return -4 * np.sin(np.multiply.outer(wh, j) / 2) ** 2 @ c[p + 1 :] / dt**2


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of quaternions ``(w, x, y, z)``, the homogeneous quadratic form.

    ``R(q)`` of a unit quaternion; for any ``q`` the quadratic form
    ``q q``-products (no ``1 - 2 (..)`` diagonal), so its derivative in ``q``
    is that of the sensor's four components (:func:`specific_force_frf`).

    Parameters
    ----------
    q : array, shape (..., 4)

    Returns
    -------
    array, shape (..., 3, 3)
        Columns: the frame's axes in the world.
    """
    w, x, y, z = np.moveaxis(np.asarray(q, float), -1, 0)
    return np.stack(
        [
            np.stack([w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z], -1),
        ],
        -2,
    )


@dataclass(frozen=True)
class AccelerometerRows:
    """Where an accelerometer's raw values are in ``sensordata``.

    Attributes
    ----------
    pos_rows : array of int, shape (n_sites, 3)
        Rows of each site's ``framepos`` (world position [m]).
    quat_rows : array of int, shape (n_sites, 4)
        Rows of the ``framequat`` (w, x, y, z) of each site's frame (shared
        by the sites of one body).
    gravity : array, shape (3,)
        The model's gravity [m/s^2].
    dt : float
        Timestep of the rows [s].
    order : int
        Order of the stencil.
    """

    pos_rows: np.ndarray
    quat_rows: np.ndarray
    gravity: np.ndarray
    dt: float
    order: int = STENCIL_ORDER

    @property
    def n_outputs(self) -> int:
        """Accelerometer components, ``3 n_sites``."""
        return int(self.pos_rows.size)

    @property
    def pad(self) -> int:
        """Rows the centred stencil needs on each side of a sample, ``order / 2``."""
        return self.order // 2


def specific_force_reference(sens: np.ndarray, acc: AccelerometerRows) -> np.ndarray:
    """:func:`specific_force` in numpy (the reference of the compiled pass).

    Parameters
    ----------
    sens : array, shape (G, N + 2 p, n_sensordata)
        ``rollout`` sensor data, ``p`` extra rows at each end.
    acc : AccelerometerRows

    Returns
    -------
    array, shape (G, N, 3 n_sites)
        ``s_k`` [m/s^2], components ``3 i + (x, y, z)`` of site ``i`` in its frame.
    """
    c = second_difference_stencil(acc.order) / acc.dt**2
    p = acc.pad
    n = sens.shape[1] - 2 * p
    x = sens[:, :, acc.pos_rows.ravel()]
    mid = x[:, p : p + n]
    a = np.zeros_like(mid)
    for j in range(-p, p + 1):
        if j:
            a += c[j + p] * (x[:, p + j : p + j + n] - mid)
    a = a.reshape(*a.shape[:2], -1, 3) - acc.gravity
    R = quat_matrix(sens[:, p : p + n][:, :, acc.quat_rows])  # (G, N, n_sites, 3, 3)
    return np.einsum("gnsji,gnsj->gnsi", R, a).reshape(a.shape[0], n, -1)


@cache
def _kernel() -> Any:
    """The numba kernel (cached on disk); None without numba."""
    try:
        import numba
    except ImportError:
        return None

    @numba.njit(cache=True, nogil=True, fastmath=False)
    def kernel(sens, p0, C, quat, body, c, g, p, out):  # pragma: no cover - compiled
        # the positions are rows p0 .. p0 + C - 1: contiguous reads, SIMD across them
        G, N, _ = out.shape
        S = C // 3
        nb = quat.shape[0]
        a = np.empty(C)
        R = np.empty((nb, 9))  # each body's rotation, once per sample
        for gi in range(G):
            for t in range(N):
                k = t + p
                x0 = sens[gi, k, p0 : p0 + C]
                for q in range(C):
                    a[q] = 0.0
                for j in range(1, p + 1):
                    cj = c[p + j]
                    xp = sens[gi, k + j, p0 : p0 + C]
                    xm = sens[gi, k - j, p0 : p0 + C]
                    for q in range(C):
                        a[q] += cj * ((xp[q] - x0[q]) + (xm[q] - x0[q]))
                for b in range(nb):
                    w = sens[gi, k, quat[b, 0]]
                    x = sens[gi, k, quat[b, 1]]
                    y = sens[gi, k, quat[b, 2]]
                    z = sens[gi, k, quat[b, 3]]
                    R[b, 0] = w * w + x * x - y * y - z * z
                    R[b, 1] = 2 * (x * y - w * z)
                    R[b, 2] = 2 * (x * z + w * y)
                    R[b, 3] = 2 * (x * y + w * z)
                    R[b, 4] = w * w - x * x + y * y - z * z
                    R[b, 5] = 2 * (y * z - w * x)
                    R[b, 6] = 2 * (x * z - w * y)
                    R[b, 7] = 2 * (y * z + w * x)
                    R[b, 8] = w * w - x * x - y * y + z * z
                for i in range(S):
                    b = body[i]
                    ax = a[3 * i] - g[0]
                    ay = a[3 * i + 1] - g[1]
                    az = a[3 * i + 2] - g[2]
                    out[gi, t, 3 * i] = R[b, 0] * ax + R[b, 3] * ay + R[b, 6] * az
                    out[gi, t, 3 * i + 1] = R[b, 1] * ax + R[b, 4] * ay + R[b, 7] * az
                    out[gi, t, 3 * i + 2] = R[b, 2] * ax + R[b, 5] * ay + R[b, 8] * az

    return kernel


def specific_force(sens: np.ndarray, acc: AccelerometerRows) -> np.ndarray:
    """The accelerometers' reading ``s_k = R_k^T (a_k - g)`` from a rollout's sensor data.

    ``a_k = sum_j c_j (x_(k+j) - x_k) / h^2`` (the stencil sums to zero; the
    differences keep the small vibration exact where the site's position is
    large), ``R_k`` the rotation of the quaternion of row ``k``. Equal to
    :func:`specific_force_reference` to rounding (tests/test_accelerometer.py).

    Parameters
    ----------
    sens : array, shape (G, N + 2 p, n_sensordata)
        ``rollout`` sensor data with ``p = acc.pad`` extra rows at each end.
    acc : AccelerometerRows

    Returns
    -------
    array, shape (G, N, 3 n_sites), C-contiguous (time-major)
        ``s_k`` [m/s^2] for the rows ``p .. p + N - 1`` of ``sens``.
    """
    kernel = _kernel()
    sens = np.asarray(sens, dtype=float)
    p = acc.pad
    if sens.ndim != 3 or sens.shape[1] <= 2 * p:
        raise ValueError(f"accelerometer: expected (G, N + {2 * p}, rows) sensor data")
    rows = acc.pos_rows.ravel()
    p0 = int(rows[0]) if rows.size else 0
    if kernel is None or not np.array_equal(rows, np.arange(p0, p0 + rows.size)):
        # no numba, or positions not in one block (bench.vibration.shaker.add_accelerometers
        # writes them so): the numpy form
        return np.ascontiguousarray(specific_force_reference(sens, acc))
    c = second_difference_stencil(acc.order) / acc.dt**2
    out = np.empty((sens.shape[0], sens.shape[1] - 2 * p, acc.n_outputs))
    # the rotation once per body: sites of one body share their quaternion's rows
    quat, body = np.unique(acc.quat_rows, axis=0, return_inverse=True)
    kernel(
        np.ascontiguousarray(sens),
        p0,
        rows.size,
        np.ascontiguousarray(quat, dtype=np.int64),
        np.ascontiguousarray(body.ravel(), dtype=np.int64),
        c,
        np.asarray(acc.gravity, float),
        p,
        out,
    )
    return out


def specific_force_frf(
    acc: AccelerometerRows,
    C: np.ndarray,
    D: np.ndarray,
    X: np.ndarray,
    freq_hz: np.ndarray,
    q0: np.ndarray,
) -> np.ndarray:
    """Exact linear response of :func:`specific_force` to a state response.

    ``s = R^T (a - g)`` about rest (``a_0 = 0``, ``R_0`` from ``q0``) is, to
    first order, ``R_0^T S(z) P(z) - (dR/dq . dq(z))^T g``: ``S`` the stencil's
    exact discrete response (:func:`stencil_response`), ``P`` the positions'
    FRF ``C_pos X + D_pos`` and ``dq`` the quaternions' ``C_quat X + D_quat``
    (the rows of a linearization, ``mjd_transitionFD``). The second term is the
    gravity tilt (docs/decomposition.md).

    Parameters
    ----------
    acc : AccelerometerRows
    C : array, shape (n_sensordata, n_states)
        Output matrix of all sensor rows.
    D : array, shape (n_sensordata,)
        Feedthrough of the input.
    X : array, shape (n_freq, n_states), complex
        State per unit input at each frequency
        (:func:`bench.dynamics.frequency_states`).
    freq_hz : array, shape (n_freq,)
        Frequencies [Hz] of ``X``.
    q0 : array, shape (n_sites, 4)
        Each site's quaternion at rest.

    Returns
    -------
    array, shape (3 n_sites, n_freq), complex
        Specific force per unit input [m/s^2 per input unit].
    """
    S = stencil_response(freq_hz, acc.dt, acc.order)
    out = np.empty((acc.n_outputs, len(S)), dtype=complex)
    g = np.asarray(acc.gravity, float)
    for i, (pr, qr) in enumerate(zip(acc.pos_rows, acc.quat_rows, strict=True)):
        P = C[pr] @ X.T + D[pr][:, None]  # (3, F)
        dq = C[qr] @ X.T + D[qr][:, None]  # (4, F)
        R0 = quat_matrix(q0[i])
        # d(R^T g)/dq_m: R is quadratic in q, so the central difference of step 1 is exact
        e = np.eye(4)
        G = np.stack(
            [(quat_matrix(q0[i] + e[m]) - quat_matrix(q0[i] - e[m])).T @ g / 2 for m in range(4)],
            axis=1,
        )  # (3, 4)
        out[3 * i : 3 * i + 3] = R0.T @ (S * P) - G @ dq
    return out
