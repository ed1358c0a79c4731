"""Standard errors of the decomposition from the measured noise of the spectra.

The residual scatter of a stacked decomposition (:attr:`Decomposition.scale`)
holds the noise *and* everything one spectrum per parameter cannot fit: above
all the posture-to-posture variation of the true parameter vibration (the
structure and the shaker's force path change with the posture), which the
matrix-weighted truth (:func:`calib.vibration.postures.matrix_weighted_truth`)
absorbs. Standard errors from that scatter overstate the estimate's error
about the matrix-weighted truth (on the A4, 3-7x; docs/decomposition.md).
Given the noise covariance of the measured spectra (the FRF's own, e.g.
:func:`calib.frf.covariance.frf_noise_covariance`), the covariance of the
linear estimate ``beta = P Y`` is ``P Sigma P^T`` (the "sandwich"), whatever
the weights; this module computes it, the Welch-Satterthwaite degrees of
freedom of the resulting variances when ``Sigma`` is itself estimated, and
the expected weighted residual under noise alone (the residual's ratio to it
says how much of the residual is not noise).
"""

from __future__ import annotations

import numpy as np

from calib.errors import CalibInputError

__all__ = [
    "noise_blocks",
    "noise_dof",
    "propagate",
    "residual_expectation",
    "solve_operator",
    "z_rms_range",
]


def noise_blocks(noise: object, n_rows: int, n_freq: int) -> np.ndarray:
    """The noise covariance of the spectra rows as consecutive diagonal blocks.

    Parameters
    ----------
    noise : array_like
        Either variances, real, shape (n_rows, n_freq) (independent rows), or
        block covariances, complex Hermitian, shape (n_blocks, k, k, n_freq)
        with ``n_blocks k = n_rows`` (rows ``b k .. b k + k - 1`` of block
        ``b``, e.g. the x, y, z rows of one posture) [|spectrum unit|^2].

    n_rows, n_freq : int
        Rows and lines of the spectra.

    Returns
    -------
    complex array, shape (n_blocks, k, k, n_freq)

    Raises
    ------
    CalibInputError
        ``"noise: expected shape ..."`` or ``"... finite, with a diagonal >= 0"``.
    """
    a = np.asarray(noise)
    if a.shape == (n_rows, n_freq):
        a = a.astype(complex)[:, None, None, :]
    elif not (a.ndim == 4 and a.shape[1] == a.shape[2] and a.shape[0] * a.shape[1] == n_rows):
        raise CalibInputError(
            f"noise: expected shape ({n_rows}, {n_freq}) (variances) or "
            f"(n_blocks, k, k, {n_freq}) with n_blocks k = {n_rows}, got {a.shape}"
        )
    elif a.shape[3] != n_freq:
        raise CalibInputError(f"noise: expected {n_freq} lines, got {a.shape[3]}")
    a = a.astype(complex)
    diag = np.einsum("bkkf->bkf", a).real
    if not np.all(np.isfinite(a)) or np.any(diag < 0):
        raise CalibInputError("noise: expected finite covariances, with a diagonal >= 0")
    return a


def noise_dof(dof: object, n_blocks: int) -> np.ndarray:
    """Complex degrees of freedom of each block's estimated covariance (inf: known exactly).

    Parameters
    ----------
    dof : None, float or array_like of shape (n_blocks,)
        ``M (P - 1)`` for the period scatter of a robust-method FRF.
    n_blocks : int
        Blocks of the noise covariance.

    Returns
    -------
    array, shape (n_blocks,)
    """
    if dof is None:
        return np.full(n_blocks, np.inf)
    d = np.broadcast_to(np.asarray(dof, dtype=float), (n_blocks,)).copy()
    if np.any(~(d > 0)):
        raise CalibInputError(f"noise_dof: expected values > 0, one or one per block ({n_blocks})")
    return d


def solve_operator(
    U: np.ndarray, inv_s: np.ndarray, Vt: np.ndarray, sw: np.ndarray, D: np.ndarray
) -> np.ndarray:
    """``P`` with ``beta = P Y``: ``D^-1 V S^-1 U^T diag(sqrt(w))``, one per line.

    Parameters
    ----------
    U : array, shape (F, n, k)
        Left singular vectors of ``diag(sqrt(w_f)) X D^-1`` per line.
    inv_s : array, shape (F, k)
        Inverse kept singular values (0 where dropped).
    Vt : array, shape (F, k, m)
        Right singular vectors.
    sw : array, shape (n, F)
        Square roots of the weights.
    D : array, shape (m,)
        Column scales.

    Returns
    -------
    array, shape (F, m, n)
        [SI unit of each parameter per unit of ``Y``].
    """
    P = np.einsum("fkm,fk,fnk->fmn", Vt, inv_s, U)
    return P * sw.T[:, None, :] / D[None, :, None]


def propagate(P: np.ndarray, blocks: np.ndarray, dof: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Variances of ``P Y`` under the block noise covariance, and their degrees of freedom.

    Parameters
    ----------
    P : array, shape (F, q, n)
        Linear operator per line (rows: parameters or combinations).
    blocks : complex array, shape (n_blocks, k, k, F)
        :func:`noise_blocks`.
    dof : array, shape (n_blocks,)
        :func:`noise_dof`.

    Returns
    -------
    var : array, shape (q, F)
        ``diag(P Sigma P^T)`` [unit of ``P Y`` squared].
    dof_eff : array, shape (q, F)
        Welch-Satterthwaite ``var^2 / sum_b (v_b^2 / dof_b)`` with ``v_b`` block
        ``b``'s share: the estimated variance scatters as ``chi2(2 dof_eff) /
        (2 dof_eff)``; inf for a known covariance.
    """
    nb, k = blocks.shape[0], blocks.shape[1]
    Pb = P.reshape(P.shape[0], P.shape[1], nb, k)
    v = np.einsum("fqbk,bklf,fqbl->qbf", Pb, blocks, Pb).real  # each block's share
    var = v.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        den = np.sum(v**2 / dof[None, :, None], axis=1)
        dof_eff = np.where(den > 0, var**2 / np.where(den > 0, den, 1.0), np.inf)
    return var, dof_eff


def residual_expectation(
    X: np.ndarray, P: np.ndarray, blocks: np.ndarray, w: np.ndarray
) -> np.ndarray:
    """``E sum_i w_i |r_i|^2`` under noise alone, ``r = (I - X P) Y``, per line.

    Parameters
    ----------
    X : array, shape (n, m) or (F, n, m)
        Unweighted Jacobian, one for all lines or one per line.
    P : array, shape (F, m, n)
        :func:`solve_operator`.
    blocks : complex array, shape (n_blocks, k, k, F)
        :func:`noise_blocks`.
    w : array, shape (n, F)
        Weights.

    Returns
    -------
    array, shape (F,)
        ``trace(W (I - X P) Sigma (I - X P)^T)``.
    """
    n = X.shape[-2]
    nb, k = blocks.shape[0], blocks.shape[1]
    XP = np.einsum("fnm,fmj->fnj" if X.ndim == 3 else "nm,fmj->fnj", X, P)
    R = np.eye(n)[None] - XP  # (F, n, n)
    Rb = R.reshape(R.shape[0], n, nb, k)
    diag = np.einsum("fibk,bklf,fibl->if", Rb, blocks, Rb).real
    return np.sum(w * diag, axis=0)


def z_rms_range(dof: np.ndarray, alpha: float = 1e-3) -> tuple[float, float]:
    """Range of ``sqrt(mean |z|^2)`` over lines that a correct estimator stays in.

    At a line whose standard error has ``nu`` complex degrees of freedom
    (:attr:`calib.vibration.decompose.Decomposition.std_dof`), ``|z|^2`` with
    ``z = (estimate - expectation) / std`` for circular complex normal errors
    is F(2, 2 nu) (``chi2(2) / 2`` for ``nu = inf``): mean ``d / (d - 2)``,
    variance ``d^3 / ((d - 2)^2 (d - 4))``, ``d = 2 nu``. The lines are
    independent; the mean of ``|z|^2`` over them is taken as gamma-distributed
    with that mean and variance (exact for known noise, where it is
    ``chi2(2 L) / (2 L)``; a normal approximation would miss the skew of
    the F tails), and the range is its one-sided ``alpha`` quantiles on either side.

    Parameters
    ----------
    dof : array, shape (n_lines,)
        ``nu`` of each line the rms is over (inf: known noise); each > 2.
    alpha : float
        One-sided probability outside each end.

    Returns
    -------
    (float, float)
        Lower and upper limit of the rms of ``|z|``; NaN without lines or
        with a line of ``nu <= 2`` (infinite variance).
    """
    from scipy.special import gammaincinv  # light: scipy.stats is not needed

    nu = np.asarray(dof, dtype=float).ravel()
    if nu.size == 0 or np.any(~(nu > 2)):
        return float("nan"), float("nan")
    d = 2 * nu
    with np.errstate(divide="ignore", invalid="ignore"):
        mean = np.where(np.isinf(d), 1.0, d / (d - 2))
        var = np.where(np.isinf(d), 1.0, d**3 / ((d - 2) ** 2 * (d - 4)))
    m, v = float(mean.mean()), float(var.sum()) / nu.size**2
    shape, scale = m * m / v, v / m
    lo, hi = gammaincinv(shape, alpha) * scale, gammaincinv(shape, 1 - alpha) * scale
    return float(np.sqrt(lo)), float(np.sqrt(hi))
