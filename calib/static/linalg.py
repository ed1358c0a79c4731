"""Small dense linear-algebra helpers for tall Jacobians.

Calibration Jacobians are tall (tens of thousands of rows, tens of columns).
Everything downstream needs the singular values and right singular vectors
of the column-scaled Jacobian ``Xs = X D^-1``, and sometimes ``U^T y`` or
the leverages. The triangular factor ``R`` of ``Xs = Q R`` has the same
singular values and right singular vectors, so the SVD is taken of ``R``;
``R`` comes from a blocked (TSQR) factorization, several times faster than
one LAPACK call on a very tall matrix, and ``Q`` is never formed: for the
kept singular triplets ``U = Xs V S^-1``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np

__all__ = [
    "NORM_BLOCK_ROWS",
    "ScaledSVD",
    "column_norms",
    "euclidean_column_norms",
    "scaled_svd",
    "scaled_triangular_factor",
    "triangular_factor",
]

#: rows per block of the TSQR factorization
BLOCK_ROWS = 4096
#: rows per block of :func:`euclidean_column_norms`
NORM_BLOCK_ROWS = 2048


def column_norms(X: np.ndarray) -> np.ndarray:
    """Euclidean norm of each column, with zero columns given norm 1.

    Parameters
    ----------
    X : array, shape (n, m)
        A Jacobian.

    Returns
    -------
    array, shape (m,)
        ``D = diag(|X_j|)`` in the unit of ``X``'s columns.
    """
    D = euclidean_column_norms(X)
    D[D == 0] = 1.0
    return D


def euclidean_column_norms(X: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(X, axis=0)``, bit for bit, without a temporary of ``X``'s size.

    numpy sums a C-ordered matrix along axis 0 row after row, so the squares
    of a block of rows, with the running sums as the block's first row, give
    the same sums; other layouts go to numpy itself.

    Parameters
    ----------
    X : array, shape (n, m)
        A matrix.

    Returns
    -------
    array, shape (m,)
        Column norms (zeros stay zero).
    """
    n, m = X.shape if X.ndim == 2 else (0, 0)
    if X.dtype != np.float64 or not X.flags.c_contiguous or n <= NORM_BLOCK_ROWS or m == 0:
        return np.linalg.norm(X, axis=0)
    buf = np.empty((NORM_BLOCK_ROWS + 1, m))
    np.multiply(X[:NORM_BLOCK_ROWS], X[:NORM_BLOCK_ROWS], out=buf[:NORM_BLOCK_ROWS])
    acc = np.add.reduce(buf[:NORM_BLOCK_ROWS], axis=0)
    for a in range(NORM_BLOCK_ROWS, n, NORM_BLOCK_ROWS):
        blk = X[a : a + NORM_BLOCK_ROWS]
        buf[0] = acc
        np.multiply(blk, blk, out=buf[1 : len(blk) + 1])
        acc = np.add.reduce(buf[: len(blk) + 1], axis=0)
    return np.sqrt(acc)


def triangular_factor(X: np.ndarray) -> np.ndarray:
    """``R`` with ``R^T R = X^T X`` (``X`` itself when it is not tall).

    Blocked Householder QR: factor row blocks, stack their ``R`` and factor
    again; as stable as a single QR.

    Parameters
    ----------
    X : array, shape (n, m)
        A tall matrix.

    Returns
    -------
    array, shape (min(n, m), m)
        Upper-triangular ``R`` (or ``X`` when ``n <= m``).
    """
    n, m = X.shape
    if n <= m:
        return X
    if n <= 2 * BLOCK_ROWS:
        return _r_factor(X)
    Rs = [_r_factor(X[i : i + BLOCK_ROWS]) for i in range(0, n, BLOCK_ROWS)]
    return _r_factor(np.vstack(Rs))


def scaled_triangular_factor(X: np.ndarray, D: np.ndarray, zero: np.ndarray) -> np.ndarray:
    """``triangular_factor(Xs)`` of ``Xs = X / D`` with the ``zero`` columns set to 0.

    The same blocks, each scaled as it is factored: the same numbers without
    the scaled matrix (a copy of ``X``) held whole.

    Parameters
    ----------
    X : array, shape (n, m)
        A matrix.
    D : array, shape (m,)
        Column scales.
    zero : array of bool, shape (m,)
        Columns set to exactly zero after the scaling.

    Returns
    -------
    array, shape (min(n, m), m)
        As :func:`triangular_factor` of the scaled matrix.
    """

    def scaled(A: np.ndarray) -> np.ndarray:
        B = A / D
        B[:, zero] = 0.0
        return B

    n, m = X.shape
    if n <= m:
        return scaled(X)
    if n <= 2 * BLOCK_ROWS:
        return _r_factor(scaled(X))
    Rs = [_r_factor(scaled(X[i : i + BLOCK_ROWS])) for i in range(0, n, BLOCK_ROWS)]
    return _r_factor(np.vstack(Rs))


def _r_factor(X: np.ndarray) -> np.ndarray:
    """The ``R`` of a Householder QR (``mode="r"`` returns the array itself)."""
    return cast(np.ndarray, np.linalg.qr(X, mode="r"))


@dataclass(frozen=True, eq=False)
class ScaledSVD:
    """SVD of ``Xs = X D^-1`` with ``D = diag(column norms)``.

    Attributes
    ----------
    Xs : array, shape (n, m)
        The column-scaled matrix.
    D : array, shape (m,)
        Column norms of ``X``.
    s : array, shape (k,)
        Singular values, descending (``k = m`` for tall ``X``).
    Vt : array, shape (m, m) or (k, m)
        Right singular vectors (rows).
    keep : array of bool, shape (k,)
        ``s > rtol * s_max``.
    R : array, shape (min(n, m), m), optional
        The triangular factor of ``Xs`` whose SVD this is
        (:func:`triangular_factor`): the expensive part, which other analyses
        of the same matrix reuse (:func:`calib.static.identifiability.analyze`).
    X : array, shape (n, m), optional
        The matrix that was factored (``Xs = X / D``), so that callers can
        tell the factorization of their matrix (no copy).
    norms : array, shape (m,), optional
        ``euclidean_column_norms(X)``: ``D`` before zero norms were set to 1
        (an analysis of the same ``X`` does not sum its squares again).
    """

    Xs: np.ndarray
    D: np.ndarray
    s: np.ndarray
    Vt: np.ndarray
    keep: np.ndarray
    R: np.ndarray | None = None
    X: np.ndarray | None = None
    norms: np.ndarray | None = None

    @property
    def rank(self) -> int:
        """Number of kept singular values."""
        return int(self.keep.sum())

    def project(self, y: np.ndarray) -> np.ndarray:
        """``U^T y`` for the kept singular vectors (``U = Xs V S^-1``).

        Parameters
        ----------
        y : array, shape (n,) or (n, k)
            Vector(s) in the row space of ``X``.

        Returns
        -------
        array, shape (rank,) or (rank, k)
        """
        return (self.Vt[: len(self.s)][self.keep] @ (self.Xs.T @ y)) / self.s[self.keep]

    def leverages(self) -> np.ndarray:
        """Diagonal of the hat matrix of the kept part.

        Returns
        -------
        array, shape (n,)
            Leverages ``h_ii`` in [0, 1] (computed once; a read-only array).
        """
        h = self.__dict__.get("_leverages")
        if h is None:
            U = self.Xs @ (self.Vt[: len(self.s)][self.keep].T / self.s[self.keep])
            h = np.einsum("ij,ij->i", U, U)
            h.flags.writeable = False
            object.__setattr__(self, "_leverages", h)
        return h


def scaled_svd(X: np.ndarray, rtol: float, *, full_v: bool = False) -> ScaledSVD:
    """SVD of the column-scaled ``X``.

    Parameters
    ----------
    X : array, shape (n, m)
        The matrix (e.g. a weighted Jacobian).
    rtol : float
        Singular values at or below ``rtol * s_max`` are not kept.
    full_v : bool
        Return all ``m`` right singular vectors (null space included) even
        when ``n < m``.

    Returns
    -------
    ScaledSVD
    """
    norms = euclidean_column_norms(X)
    D = norms.copy()  # column_norms(X)
    D[D == 0] = 1.0
    Xs = X / D
    R = triangular_factor(Xs)
    _, s, Vt = np.linalg.svd(R, full_matrices=full_v)
    smax = s[0] if s.size and s[0] > 0 else 1.0
    norms.flags.writeable = False
    return ScaledSVD(Xs, D, s, Vt, s > rtol * smax, R, X, norms)
