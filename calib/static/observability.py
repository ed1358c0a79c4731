"""Observability indices of an identification Jacobian (pure numpy).

The calibration literature after the thesis chooses postures that maximize
an *observability index* of the column-scaled Jacobian ``[X]`` (eq. 2.11):
the larger its singular values, the less measurement noise is amplified into
the estimates. :func:`observability_index` gives the three classical
indices; the Gram-matrix forms here serve the plan search of
:mod:`calib.static.plan_design`.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "IMPROVEMENT_RTOL",
    "INDEX_KINDS",
    "RANK_RTOL",
    "check_kind",
    "gram_index",
    "observability_index",
    "regularized_logdet",
    "scaled_gram",
]

#: the observability indices :func:`observability_index` knows
INDEX_KINDS = ("min_sv", "det", "condition")
#: scaled singular values at or below this fraction of the largest count as zero
#: (the rank threshold of :func:`calib.static.identify.identify`)
RANK_RTOL = 1e-8
#: an exchange is kept only when it raises the index by more than this fraction
IMPROVEMENT_RTOL = 1e-9


def check_kind(kind: str) -> None:
    """Refuse an unknown observability index name (:data:`INDEX_KINDS`).

    Parameters
    ----------
    kind : str
        The index name.
    """
    if kind not in INDEX_KINDS:
        raise ValueError(f"index kind: expected one of {', '.join(INDEX_KINDS)}, got {kind!r}")


def _index_from_singular_values(s: np.ndarray, rows, kind: str) -> np.ndarray:
    """Index from singular values ``s`` (..., m) (any order) of a column-scaled Jacobian."""
    s = np.asarray(s, dtype=float)
    s_min, s_max = s.min(axis=-1), s.max(axis=-1)
    if kind == "min_sv":
        return s_min
    if kind == "condition":
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(s_max > 0, s_min / np.where(s_max > 0, s_max, 1.0), 0.0)
    # det: geometric mean of the singular values per square root of the row count
    with np.errstate(divide="ignore"):
        log_mean = np.mean(np.log(np.where(s > 0, s, 1.0)), axis=-1)
    return np.where(s_min > 0, np.exp(log_mean) / np.sqrt(rows), 0.0)


def observability_index(X: np.ndarray, kind: str = "det") -> float:
    """Observability index of an identification Jacobian.

    The columns of ``X`` are first scaled to unit Euclidean norm (as in
    :mod:`calib.static.identifiability`), so the index does not depend on the
    parameters' units; a zero column makes every index 0. With ``s_1 >= ...
    >= s_m`` the singular values of the scaled ``X`` (``s_i = 0`` for
    ``i > rows``):

    - ``"min_sv"``: ``s_m``, the smallest singular value (index O3 of Sun &
      Hollerbach's numbering; Nahvi, Hollerbach & Hayward, "Calibration of a
      parallel robot using multiple kinematic closed loops", ICRA 1994). It
      bounds the worst-case amplification of measurement noise into the
      parameter estimates.
    - ``"det"``: ``(s_1 s_2 ... s_m)^(1/m) / sqrt(rows)`` (O1; Borm & Menq,
      "Determination of optimal measurement configurations for robot
      calibration based on observability measure", IJRR 10(1), 1991), the
      geometric mean of the singular values, i.e. ``det(Xs^T Xs)^(1/(2m))``
      (D-optimality) per root of the number of rows. Borm & Menq divide by
      the root of the number of measurement *configurations*; for a fixed
      number of rows per posture the two differ by a constant factor.
    - ``"condition"``: ``s_m / s_1``, the inverse condition number (O2;
      Driels & Pathre, "Significance of observation strategy on the design
      of robot calibration experiments", J. Robotic Systems 7(2), 1990).

    Larger is better for all three.

    Parameters
    ----------
    X : array, shape (rows, m)
        Jacobian of the measured quantities with respect to the ``m``
        estimated parameters (any units).
    kind : {"min_sv", "det", "condition"}

    Returns
    -------
    float
        The index (dimensionless).
    """
    check_kind(kind)
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 1:
        raise ValueError(f"X: expected a non-empty 2-D Jacobian (rows, params), got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError("X: values must be finite")
    rows, m = X.shape
    norms = np.linalg.norm(X, axis=0)
    if np.any(norms == 0):
        return 0.0
    s = np.zeros(m)
    sv = np.linalg.svd(X / norms, compute_uv=False)
    s[: len(sv)] = sv
    return float(_index_from_singular_values(s, rows, kind))


def scaled_gram(G: np.ndarray) -> np.ndarray:
    """``D^-1 G D^-1`` with ``D = sqrt(diag(G))`` (zero columns stay zero), shape of ``G``.

    Its eigenvalues are the squared singular values of the column-scaled ``X``
    when ``G = X^T X``.

    Parameters
    ----------
    G : array, shape (..., m, m)
        Gram matrices ``X^T X``.

    Returns
    -------
    array, shape (..., m, m)
        Unit-diagonal (dimensionless) Gram matrices.
    """
    d = np.sqrt(np.clip(np.einsum("...ii->...i", G), 0.0, None))
    d = np.where(d > 0, d, 1.0)
    return G / (d[..., :, None] * d[..., None, :])


def regularized_logdet(Gs: np.ndarray, delta: float) -> np.ndarray:
    """``log det(Gs + delta I)`` by batched Cholesky.

    Parameters
    ----------
    Gs : array, shape (..., m, m)
        Scaled Gram matrices (:func:`scaled_gram`).
    delta : float
        Shift of the diagonal, > 0.

    Returns
    -------
    array, shape (...)
    """
    L = np.linalg.cholesky(Gs + delta * np.eye(Gs.shape[-1]))
    return 2.0 * np.sum(np.log(np.einsum("...ii->...i", L)), axis=-1)


def gram_index(G: np.ndarray, rows, kind: str) -> np.ndarray:
    """Index of stacked Gram matrices ``G = X^T X`` (..., m, m); 0 where rank-deficient.

    ``"det"`` uses ``log det(Gs + 1e-12 I)`` (Cholesky, ten times cheaper
    than an eigenvalue decomposition); the tiny shift changes the index of a
    full-rank plan negligibly and ranks rank-deficient plans by their
    nonzero singular values, which guides the greedy start.

    Parameters
    ----------
    G : array, shape (..., m, m)
        Gram matrices ``X^T X`` of plans.
    rows : int or array, shape (...)
        Jacobian rows behind each ``G``.
    kind : {"min_sv", "det", "condition"}
        The index (:func:`observability_index`).

    Returns
    -------
    array, shape (...)
        The index of each plan (dimensionless).
    """
    Gs = scaled_gram(G)
    m = Gs.shape[-1]
    if kind == "det":
        logdet = regularized_logdet(Gs, 1e-12)
        return np.exp(logdet / (2 * m)) / np.sqrt(rows)
    s = np.sqrt(np.clip(np.linalg.eigvalsh(Gs), 0.0, None))  # ascending
    full = s[..., 0] > RANK_RTOL * s[..., -1]
    return np.where(full, _index_from_singular_values(s, rows, kind), 0.0)
