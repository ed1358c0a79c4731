"""Fit statistics, covariance of the estimates, and outlier detection.

The thesis' measures (eqs. 2.6-2.8, 2.12-2.14) generalized to any number of
sites and measured quantities: ``sigma = (SSQ / n_res)^(1/2)`` where the
thesis writes ``6 n`` for ``n`` postures with full poses, and ``sigma_r``,
``sigma_phi`` over the position and attitude rows alone. The covariance is
eq. 2.15, ``[V] = (X^T X)^-1 s^2``, with two deliberate refinements: the
residual variance ``s^2 = SSQ / (n_res - rank)`` is corrected for the
degrees of freedom the fit used, and the inverse is taken on the
identifiable subspace only (a pseudo-inverse of the column-scaled normal
matrix), so redundant parameters get no variance while every identifiable
parameter and combination gets its exact one. The thesis' suggestion to sum
the covariances of the successive updates is not used: the final
iteration's covariance is the one that describes the converged estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.static.linalg import ScaledSVD, scaled_svd

__all__ = [
    "FitStatistics",
    "covariance",
    "fit_statistics",
    "outlier_threshold",
    "studentized_residuals",
]


@dataclass(frozen=True)
class FitStatistics:
    """Sums of squares and mean residual deviations, SI.

    Attributes
    ----------
    ssq : float
        ``SSQ_r + w_phi SSQ_phi`` (eq. 2.8) with the attitude weight ``w_phi``
        [m^2/rad^2] [m^2].
    ssq_r : float
        Weighted sum of squares of the position rows (eq. 2.6) [m^2].
    ssq_phi : float
        Weighted sum of squares of the attitude rows (eq. 2.7), without the
        attitude weight [rad^2].
    sigma : float
        ``sqrt(SSQ / n_res)`` (eq. 2.14) [m].
    sigma_r : float
        ``sqrt(SSQ_r / n_position_rows)`` (eq. 2.12) [m]; NaN without rows.
    sigma_phi : float
        ``sqrt(SSQ_phi / n_attitude_rows)`` (eq. 2.13) [rad]; NaN without rows.
    s : float
        ``sqrt(SSQ / (n_res - rank))``, the residual standard deviation
        used for the covariance (of the whitened residuals when a noise was
        declared: then dimensionless).
    n_res, n_position_rows, n_attitude_rows, dof : int
        Rows, position rows, attitude rows, and ``n_res - rank``.
    """

    ssq: float
    ssq_r: float
    ssq_phi: float
    sigma: float
    sigma_r: float
    sigma_phi: float
    s: float
    n_res: int
    n_position_rows: int
    n_attitude_rows: int
    dof: int


def fit_statistics(
    Y_weighted: np.ndarray, is_position: np.ndarray, rank: int, attitude_weight: float = 1.0
) -> FitStatistics:
    """Statistics of data-weighted residuals ``sqrt(w) Y`` (eqs. 2.6-2.8, 2.12-2.14).

    Parameters
    ----------
    Y_weighted : array, shape (n_res,)
        Residuals times the square roots of the data weights, without the
        attitude weight [m, rad].
    is_position : array of bool, shape (n_res,)
        Which rows are position rows.
    rank : int
        Number of identifiable directions fitted.
    attitude_weight : float
        Weight of the attitude rows in ``SSQ`` [m^2/rad^2].

    Returns
    -------
    FitStatistics
    """
    Y = np.asarray(Y_weighted, dtype=float)
    pos = np.asarray(is_position, dtype=bool)
    ssq_r = float(Y[pos] @ Y[pos])
    ssq_phi = float(Y[~pos] @ Y[~pos])
    ssq = ssq_r + attitude_weight * ssq_phi
    n_r, n_phi = int(pos.sum()), int((~pos).sum())

    def rms(total, rows):
        return float(np.sqrt(total / rows)) if rows else float("nan")

    dof = len(Y) - rank
    s = float(np.sqrt(ssq / dof)) if dof > 0 else float("nan")
    return FitStatistics(
        ssq,
        ssq_r,
        ssq_phi,
        rms(ssq, len(Y)),
        rms(ssq_r, n_r),
        rms(ssq_phi, n_phi),
        s,
        len(Y),
        n_r,
        n_phi,
        dof,
    )


def covariance(
    X_weighted: np.ndarray, s: float, rtol: float = 1e-8, svd: ScaledSVD | None = None
) -> tuple[np.ndarray, int]:
    """Covariance of the estimates (eq. 2.15) on the identifiable subspace.

    Parameters
    ----------
    X_weighted : array, shape (n_res, m)
        Weighted Jacobian with respect to the estimated parameters [SI].
    s : float
        Residual standard deviation.
    rtol : float
        Rank threshold on the column-scaled singular values.
    svd : ScaledSVD, optional
        ``scaled_svd(X_weighted, rtol)`` when the caller has it.

    Returns
    -------
    cov : array, shape (m, m)
        ``D^-1 Vr Sr^-2 Vr^T D^-1 s^2`` [SI]; exact for identifiable
        parameters and for combinations orthogonal to the null space.
    rank : int
    """
    svd = scaled_svd(X_weighted, rtol) if svd is None else svd
    V = svd.Vt[: len(svd.s)][svd.keep].T / svd.s[svd.keep]
    cov_s = V @ V.T * s**2
    return cov_s / np.outer(svd.D, svd.D), svd.rank


def studentized_residuals(
    Y_weighted: np.ndarray,
    X_weighted: np.ndarray,
    s: float | np.ndarray,
    rtol: float = 1e-8,
    svd: ScaledSVD | None = None,
) -> np.ndarray:
    """Internally studentized residuals ``Y_i / (s_i sqrt(1 - h_ii))``.

    ``h_ii`` are the leverages, the diagonal of the hat matrix of the
    identifiable part of the weighted Jacobian; ``s`` is one residual scale
    or one per row (rows of a zero scale get 0).

    Parameters
    ----------
    Y_weighted : array, shape (n_res,)
        Weighted residuals.
    X_weighted : array, shape (n_res, m)
        Weighted Jacobian.
    s : float or array, shape (n_res,)
        Residual scale, in the unit of ``Y_weighted``.
    rtol : float
        Rank threshold on the column-scaled singular values.
    svd : ScaledSVD, optional
        ``scaled_svd(X_weighted, rtol)`` when the caller has it.

    Returns
    -------
    array, shape (n_res,)
        Studentized residuals [dimensionless].
    """
    s = np.broadcast_to(np.asarray(s, dtype=float), np.shape(Y_weighted))
    if not np.any(s > 0):
        return np.zeros_like(Y_weighted)
    h = (scaled_svd(X_weighted, rtol) if svd is None else svd).leverages()
    with np.errstate(divide="ignore", invalid="ignore"):
        t = Y_weighted / (s * np.sqrt(np.clip(1.0 - h, 1e-12, None)))
    return np.where(s > 0, t, 0.0)


def outlier_threshold(n: int, alpha: float = 0.05) -> float:
    """Two-sided Bonferroni bound on ``|t|`` for ``n`` studentized residuals.

    A point is flagged when any of its rows exceeds it; with Gaussian noise
    the chance that a clean data set raises any flag is at most ``alpha``.

    Parameters
    ----------
    n : int
        Number of studentized residuals.
    alpha : float
        Family-wise false-alarm rate.

    Returns
    -------
    float
        The bound on ``|t|``.
    """
    # scipy.stats.norm.isf(q) is -scipy.special.ndtri(q), bit for bit, and so is
    # calib.static.normal.ndtri, which spares the fit the import of scipy.special
    from calib.static.normal import ndtri

    return float(-ndtri(alpha / (2.0 * max(n, 1))))
