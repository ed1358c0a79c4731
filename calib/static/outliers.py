"""Outlier flags against a robust scale, and the points a safe fit excludes.

Least squares lets a few gross errors pull the estimates, and a residual
scale computed from the same residuals grows with them, so that outliers
hide each other (masking): with 30 gross errors among 108 points none
exceeded a bound measured in the least-squares ``s``. The flags here use a
scale that the outliers cannot inflate, the median absolute deviation of
the weighted (or whitened) residuals, ``1.4826 MAD``, corrected for the
degrees of freedom the fit used, one scale per kind of row (position,
attitude) unless a declared noise whitened them to one unit.

A point (a site within a posture, all its residual rows) is flagged when any
of its studentized residuals ``r_i / (s_rob sqrt(1 - h_ii))`` exceeds the
two-sided Bonferroni bound of :func:`calib.static.statistics.outlier_threshold`.
A point left out of a fit is judged by its prediction error,
``r_i / (s_rob sqrt(1 + h_i))`` with ``h_i`` the variance of the prediction
in units of ``s^2`` (docs/outliers.md).
"""

from __future__ import annotations

import numpy as np

from calib.static.linalg import ScaledSVD, scaled_svd
from calib.static.median import median

__all__ = [
    "MAD_TO_SIGMA",
    "contaminated",
    "point_scores",
    "prediction_studentized",
    "robust_row_scales",
]

#: ``sigma = 1.4826 MAD`` for Gaussian errors
MAD_TO_SIGMA = 1.482602218505602
#: a least-squares scale this many times the robust one says the data are contaminated
CONTAMINATION_RATIO = 1.5


def _mad_scale(r: np.ndarray, share: float) -> float:
    if r.size == 0:
        return 0.0
    return float(MAD_TO_SIGMA * median(np.abs(r)) / np.sqrt(share))


def robust_row_scales(
    Y: np.ndarray,
    is_position: np.ndarray,
    dof: int,
    *,
    whitened: bool,
    counted: np.ndarray | None = None,
) -> np.ndarray:
    """Robust residual scale of each row (``1.4826 MAD``, dof-corrected).

    Parameters
    ----------
    Y : array, shape (n_res,)
        Weighted residuals [m, or m on attitude rows times the attitude
        weight's root] or whitened residuals [dimensionless].
    is_position : array of bool, shape (n_res,)
        Which rows are position rows.
    dof : int
        ``n_res - rank`` of the fit; the residuals of a fit are smaller than
        the errors by about ``sqrt(dof / n_res)``, which is undone here.
    whitened : bool
        One scale for all rows (they share the unit of the declared noise);
        otherwise position and attitude rows each get their own.
    counted : array of bool, shape (n_res,), optional
        Rows that enter the scale (default all): rows of weight zero carry
        no residual and would shrink the median.

    Returns
    -------
    array, shape (n_res,)
        Scale of each row, in the unit of ``Y``.
    """
    Y = np.asarray(Y, dtype=float)
    pos = np.asarray(is_position, dtype=bool)
    use = np.ones(len(Y), bool) if counted is None else np.asarray(counted, dtype=bool)
    share = max(dof, 1) / max(int(use.sum()), 1)
    if whitened:
        return np.full(len(Y), _mad_scale(Y[use], share))
    return np.where(pos, _mad_scale(Y[pos & use], share), _mad_scale(Y[~pos & use], share))


def point_scores(point_of_row: np.ndarray, t: np.ndarray, n_points: int) -> np.ndarray:
    """Largest ``|t|`` over the rows of each point.

    Parameters
    ----------
    point_of_row : array of int, shape (n_res,)
        Point (row of the MeasurementSet) of each residual row.
    t : array, shape (n_res,)
        Studentized residuals.
    n_points : int
        Number of points.

    Returns
    -------
    array, shape (n_points,)
        ``max |t|`` per point (0 for points without rows).
    """
    score = np.zeros(n_points)
    np.maximum.at(score, np.asarray(point_of_row, dtype=int), np.abs(t))
    return score


def prediction_studentized(
    Y: np.ndarray,
    X: np.ndarray,
    fitted: np.ndarray,
    scale: np.ndarray,
    rtol: float,
    svd: ScaledSVD | None = None,
) -> np.ndarray:
    """Studentized residuals of every row against a fit of some of them.

    Rows in the fit get ``Y_i / (s_i sqrt(1 - h_ii))`` (internally
    studentized), rows left out ``Y_i / (s_i sqrt(1 + h_i))`` with
    ``h_i = x_i^T (X_f^T X_f)^+ x_i`` (the prediction error of a row the fit
    did not see).

    Parameters
    ----------
    Y : array, shape (n_res,)
        Weighted residuals of all rows at the fit's estimates.
    X : array, shape (n_res, m)
        Weighted Jacobian of all rows at the estimates.
    fitted : array of bool, shape (n_res,)
        Rows that were in the fit.
    scale : array, shape (n_res,)
        Residual scale of each row (unit of ``Y``); rows of scale 0 get 0.
    rtol : float
        Rank threshold on the column-scaled singular values.
    svd : ScaledSVD, optional
        ``scaled_svd(X[fitted], rtol)`` when the caller has it.

    Returns
    -------
    array, shape (n_res,)
        Studentized residuals [dimensionless].
    """
    fitted = np.asarray(fitted, dtype=bool)
    svd = scaled_svd(X[fitted], rtol) if svd is None else svd
    if svd.X is X and fitted.all():
        h = svd.leverages()  # every row fitted: the leverages of the factored matrix
    else:
        # h_i = |x_i D^-1 V S^-1|^2 over the kept directions
        A = (X / svd.D) @ (svd.Vt[: len(svd.s)][svd.keep].T / svd.s[svd.keep])
        h = np.einsum("ij,ij->i", A, A)
    factor = np.where(fitted, np.clip(1.0 - h, 1e-12, None), 1.0 + h)
    s = np.asarray(scale, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = Y / (s * np.sqrt(factor))
    return np.where(s > 0, t, 0.0)


def contaminated(Y: np.ndarray, robust: np.ndarray, dof: int, is_position: np.ndarray) -> bool:
    """Whether the least-squares scale exceeds the robust one by far (masking).

    Parameters
    ----------
    Y : array, shape (n_res,)
        Weighted residuals of a least-squares fit.
    robust : array, shape (n_res,)
        :func:`robust_row_scales` of the same rows.
    dof : int
        Degrees of freedom of the fit.
    is_position : array of bool, shape (n_res,)
        Row kinds (each kind is compared on its own).

    Returns
    -------
    bool
        True when, for a kind of rows, ``s_LS > CONTAMINATION_RATIO * s_rob``:
        for Gaussian errors the two agree within a few per cent.
    """
    share = max(dof, 1) / max(len(Y), 1)
    for rows in (is_position, ~np.asarray(is_position, dtype=bool)):
        if not rows.any():
            continue
        s_ls = np.sqrt(Y[rows] @ Y[rows] / (rows.sum() * share))
        s_rob = float(robust[rows][0])
        if s_ls > CONTAMINATION_RATIO * s_rob:
            return True
    return False
