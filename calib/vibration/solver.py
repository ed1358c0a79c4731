"""Solver core of the vibrational decomposition: input checks and the scaled pseudo-inverse.

:func:`calib.vibration.decompose.decompose` and
:func:`calib.vibration.postures.matrix_weighted_truth` both solve weighted
least-squares problems ``min sum_i w_i |Y_i - X_i beta|^2`` line by line in
column-scaled coordinates ``s_j = D_j beta_j``; :class:`ScaledPinv` holds the
kept singular vectors of such a problem.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.static.identifiability import PROJECTOR_TOL

__all__ = [
    "BATCH_ELEMENTS",
    "ScaledPinv",
    "clean_spectra",
    "line_batches",
    "line_weights",
    "mean_gram_root",
    "parameter_names",
    "per_line_svd",
    "rank_rtol",
    "real_matrix",
    "spectra_matrix",
    "unit_factor_array",
]

BATCH_ELEMENTS = 2_000_000
"""Target number of float64 elements of one batch of per-line weighted Jacobians."""


def real_matrix(a: object, name: str) -> np.ndarray:
    """A finite real 2-D matrix with at least one row and column (a Jacobian).

    Parameters
    ----------
    a : array_like, shape (n_rows, n_params)
        The matrix [m per SI unit of parameter, for a Jacobian].
    name : str
        Argument name, the start of the error message.

    Returns
    -------
    array of float, shape (n_rows, n_params)

    Raises
    ------
    CalibInputError
        ``"<name>: expected a real matrix, ..."``, ``"... shape ..."`` or
        ``"... finite values ..."``.
    """
    arr = np.asarray(a)
    if np.iscomplexobj(arr):
        raise CalibInputError(f"{name}: expected a real matrix, got complex values")
    try:
        arr = arr.astype(float)
    except (TypeError, ValueError):
        raise CalibInputError(f"{name}: expected an array of numbers") from None
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise CalibInputError(f"{name}: expected shape (n_rows, n_params), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise CalibInputError(f"{name}: expected finite values, found NaN or inf")
    return arr


def spectra_matrix(a: object, name: str, n_rows: int) -> np.ndarray:
    """Complex spectra, one row per Jacobian row (non-finite values allowed).

    Parameters
    ----------
    a : array_like, shape (n_rows, n_freq)
        Spectra (receptances [m/N]).
    name : str
        Argument name, the start of the error message.
    n_rows : int
        Rows of the Jacobian.

    Returns
    -------
    complex array, shape (n_rows, n_freq)

    Raises
    ------
    CalibInputError
        ``"<name>: expected shape (<n_rows>, n_freq), ..."``.
    """
    try:
        arr = np.asarray(a).astype(complex)
    except (TypeError, ValueError):
        raise CalibInputError(f"{name}: expected an array of (complex) numbers") from None
    if arr.ndim != 2 or arr.shape[0] != n_rows or arr.shape[1] == 0:
        raise CalibInputError(
            f"{name}: expected shape ({n_rows}, n_freq), one row per Jacobian row, got {arr.shape}"
        )
    return arr


def line_weights(
    weights: object, n_rows: int, n_freq: int, name: str = "weights"
) -> np.ndarray | None:
    """Weights per row, or per row and spectral line, finite and >= 0.

    Parameters
    ----------
    weights : array_like, shape (n_rows,) or (n_rows, n_freq), or None
        Weights (dimensionless, e.g. the coherence, or inverse variances).
    n_rows, n_freq : int
        Rows of the Jacobian and lines of the spectra.
    name : str
        Argument name, the start of the error message.

    Returns
    -------
    array of float, shape (n_rows,) or (n_rows, n_freq), or None
        None when ``weights`` is None (all weights 1).

    Raises
    ------
    CalibInputError
        ``"<name>: expected shape ..."`` or ``"... finite values >= 0 ..."``.
    """
    if weights is None:
        return None
    try:
        w = np.asarray(weights, dtype=float)
    except (TypeError, ValueError):
        raise CalibInputError(f"{name}: expected an array of numbers") from None
    if w.shape not in ((n_rows,), (n_rows, n_freq)):
        raise CalibInputError(
            f"{name}: expected shape ({n_rows},) or ({n_rows}, {n_freq}), got {w.shape}"
        )
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise CalibInputError(f"{name}: expected finite values >= 0 (e.g. coherence)")
    return w


def rank_rtol(rtol: float) -> float:
    """A relative singular-value threshold in (0, 1).

    Parameters
    ----------
    rtol : float
        Threshold relative to the largest singular value.

    Returns
    -------
    float

    Raises
    ------
    CalibInputError
        ``"rtol: expected a value in (0, 1), ..."``.
    """
    r = float(rtol)
    if not (0.0 < r < 1.0):
        raise CalibInputError(f"rtol: expected a value in (0, 1), got {rtol!r}")
    return r


@dataclass(frozen=True, eq=False)
class ScaledPinv:
    """Kept right singular vectors of weighted, column-scaled Jacobians.

    ``G^+ = D^-1 V S^-2 V^T D^-1`` with ``G = X^T W X``; one set (``Vt`` of
    shape (k, m)) or one per line (shape (F, k, m), ``inv_s`` zero where not kept).

    Attributes
    ----------
    Vt : array, shape (k, m) or (F, k, m)
        Kept right singular vectors of ``diag(sqrt(w)) X D^-1``.
    inv_s : array, shape (k,) or (F, k)
        Their inverse singular values (0 where not kept) [SI unit per m].
    D : array, shape (m,)
        Column scales [m per SI unit].
    """

    Vt: np.ndarray
    inv_s: np.ndarray
    D: np.ndarray

    def apply_normal(self, b: np.ndarray) -> np.ndarray:
        """``G^+ b``, the solution of the normal equations ``G beta = b``.

        Parameters
        ----------
        b : array, shape (m, F)
            Right-hand sides ``X^T W Y``, one column per line.

        Returns
        -------
        array, shape (m, F)
            ``beta`` [SI unit of each parameter per unit of ``Y``].
        """
        bs = b / self.D[:, None]
        if self.Vt.ndim == 2:
            t = (self.Vt @ bs) * (self.inv_s**2)[:, None]
            return (self.Vt.T @ t) / self.D[:, None]
        t = np.einsum("fkm,mf->fk", self.Vt, bs) * self.inv_s**2
        return np.einsum("fkm,fk->mf", self.Vt, t) / self.D[:, None]

    def quad(self, A: np.ndarray) -> np.ndarray:
        """Variance factors ``diag(A G^+ A^T)`` of linear combinations.

        Parameters
        ----------
        A : array, shape (q, m)
            Combinations of the parameters (SI), one per row.

        Returns
        -------
        array, shape (q,) or (q, F)
            Per combination (and line); times the residual variance, the
            variance of ``A beta``.
        """
        As = A / self.D
        if self.Vt.ndim == 2:
            return np.sum((As @ self.Vt.T * self.inv_s) ** 2, axis=1)
        t = np.einsum("fkm,qm->qfk", self.Vt, As) * self.inv_s
        return np.sum(t**2, axis=2)

    def estimable(self, A: np.ndarray) -> np.ndarray:
        """Whether each combination is estimable (lies in the kept row space).

        Parameters
        ----------
        A : array, shape (q, m)
            Combinations of the parameters (SI), one per row.

        Returns
        -------
        array of bool, shape (q,) or (q, F)
            Within :data:`calib.static.identifiability.PROJECTOR_TOL`.
        """
        As = A / self.D
        As = As / np.maximum(np.linalg.norm(As, axis=1, keepdims=True), 1e-300)
        kept = (self.inv_s > 0).astype(float)
        if self.Vt.ndim == 2:
            inside = np.sum((As @ self.Vt.T * kept) ** 2, axis=1)
        else:
            inside = np.sum((np.einsum("fkm,qm->qfk", self.Vt, As) * kept) ** 2, axis=2)
        return 1.0 - inside < PROJECTOR_TOL


def line_batches(n_freq: int, n_rows: int, m: int) -> Iterator[slice]:
    """Slices of spectral lines whose stacked Jacobians hold about :data:`BATCH_ELEMENTS`.

    Parameters
    ----------
    n_freq, n_rows, m : int
        Lines, Jacobian rows and parameters.

    Yields
    ------
    slice
        Consecutive lines, covering 0 .. n_freq - 1.
    """
    size = max(1, BATCH_ELEMENTS // max(1, n_rows * m))
    for start in range(0, n_freq, size):
        yield slice(start, min(n_freq, start + size))


def per_line_svd(
    X: np.ndarray, sw: np.ndarray, D: np.ndarray, rtol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thin SVDs of ``diag(sw[:, f]) X_f D^-1`` for the lines of ``sw``.

    Parameters
    ----------
    X : array, shape (n, m) or (F, n, m)
        Unweighted Jacobian [m per SI unit], one for all lines or one per line
        (:func:`calib.vibration.loaded.line_jacobians`).
    sw : array, shape (n, F)
        Square roots of the weights at each of F lines.
    D : array, shape (m,)
        Column scales [m per SI unit].
    rtol : float
        Relative singular-value threshold.

    Returns
    -------
    U : array, shape (F, n, k)
        Left singular vectors, k = min(n, m).
    inv_s : array, shape (F, k)
        Inverse singular values, 0 where dropped.
    Vt : array, shape (F, k, m)
        Right singular vectors.
    """
    Xs = sw.T[:, :, None] * (X / D if X.ndim == 3 else (X / D)[None])
    U, s, Vt = np.linalg.svd(Xs, full_matrices=False)
    smax = s[:, :1]
    keep = (s > rtol * smax) & (smax > 0)
    inv_s = np.where(keep, 1.0 / np.where(keep, s, 1.0), 0.0)
    return U, inv_s, Vt


def clean_spectra(Y: np.ndarray, W: np.ndarray, name: str) -> np.ndarray:
    """``Y`` with its non-finite entries zeroed; they are allowed only at zero weight.

    Parameters
    ----------
    Y : complex array, shape (n_rows, n_freq)
        Spectra [m/N].
    W : array, shape (n_rows, n_freq)
        Weights (broadcast).
    name : str
        Argument name, the start of the error message.

    Returns
    -------
    complex array, shape (n_rows, n_freq)

    Raises
    ------
    CalibInputError
        ``"<name>: NaN or inf at row i, line f with nonzero weight ..."``.
    """
    bad = ~np.isfinite(Y)
    if not bad.any():
        return Y
    if np.any(bad & (W > 0)):
        i, f = np.argwhere(bad & (W > 0))[0]
        raise CalibInputError(
            f"{name}: NaN or inf at row {i}, line {f} with nonzero weight (receptance from "
            "inertance is NaN at 0 Hz: drop that line or give it zero weight)"
        )
    return np.where(bad, 0.0, Y)


def parameter_names(names: object, m: int) -> tuple[str, ...]:
    """Distinct parameter names, one per Jacobian column (default ``p1 .. pm``).

    Parameters
    ----------
    names : sequence of str or None
        Given names (None: the defaults).
    m : int
        Jacobian columns.

    Returns
    -------
    tuple of str, length m

    Raises
    ------
    CalibInputError
        ``"names: expected one per Jacobian column ..."`` or ``"... distinct ..."``.
    """
    if names is None:
        return tuple(f"p{j + 1}" for j in range(m))
    out = tuple(str(n) for n in names)  # type: ignore[attr-defined]
    if len(out) != m:
        raise CalibInputError(f"names: expected one per Jacobian column ({m}), got {len(out)}")
    if len(set(out)) != m:
        raise CalibInputError("names: expected distinct parameter names")
    return out


def unit_factor_array(unit_factors: object, m: int) -> np.ndarray:
    """SI value per file-unit value of each parameter (ones by default), finite and > 0.

    Parameters
    ----------
    unit_factors : array_like of shape (m,), or None
        Given factors (None: ones).
    m : int
        Parameters.

    Returns
    -------
    array, shape (m,)

    Raises
    ------
    CalibInputError
        ``"unit_factors: expected m finite values > 0 ..."``.
    """
    if unit_factors is None:
        return np.ones(m)
    f = np.asarray(unit_factors, dtype=float)
    if f.shape != (m,) or not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise CalibInputError(
            f"unit_factors: expected {m} finite values > 0 (SI value per file-unit value)"
        )
    return f


def mean_gram_root(Xf: np.ndarray, W: np.ndarray) -> np.ndarray:
    """A square matrix whose Gram matrix is the mean over lines of ``X_f^T W_f X_f``.

    The triangular factor of the lines' weighted Jacobians stacked (and scaled
    by ``1 / sqrt(F)``), accumulated batch by batch: a QR keeps the small
    singular values that forming the Gram matrix would lose (its rounding is
    ``1e-16`` of the largest squared, ``1e-8`` of the largest singular value).

    Parameters
    ----------
    Xf : array, shape (F, n, m)
        Per-line Jacobians.
    W : array, shape (n, 1) or (n, F)
        Weights.

    Returns
    -------
    array, shape (min(m, F n), m)
        ``R`` with ``R^T R = mean_f X_f^T diag(W_f) X_f``: the identifiability
        report depends on that Gram matrix only.
    """
    F, n, m = Xf.shape
    sw = np.sqrt(np.broadcast_to(W, (n, F)))
    R = np.zeros((0, m))
    for sl in line_batches(F, n, m):
        block = (sw[:, sl].T[:, :, None] * Xf[sl]).reshape(-1, m)
        R = np.asarray(np.linalg.qr(np.vstack([R, block]), mode="r"))
    return R / np.sqrt(F)
