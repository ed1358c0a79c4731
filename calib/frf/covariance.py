"""Noise covariance between the outputs of a robust-method FRF (several realizations).

:func:`calib.frf.robust.estimate_frf_realizations` gives each output's noise
variance from the scatter over periods. The outputs of one test share the
force channel, whose noise enters every FRF of the test through the same
``dF`` (``E = dY - G dF``), so their errors are correlated; a rotation of the
outputs (site frame to world frame) mixes them further. What a least-squares
fit over the outputs needs is the full complex covariance between them,
line by line, which :func:`frf_noise_covariance` gives with the same formula
(its diagonal equals ``var_noise`` of the robust method).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.validation import integer, real_samples

from .arrays import line_indices
from .averaging import periodic_blocks

__all__ = ["FRFNoiseCovariance", "frf_noise_covariance"]


@dataclass(frozen=True, eq=False)
class FRFNoiseCovariance:
    """Complex noise covariance of a realization-averaged FRF between its outputs.

    Attributes
    ----------
    lines : array of int, shape (n_lines,)
        DFT lines the covariance is given on.
    cov : complex array, shape (n_outputs, n_outputs, n_lines)
        ``E[(H_o - E H_o) conj(H_q - E H_q)]`` [|H unit|^2]; Hermitian in the
        first two axes; its diagonal is the robust method's ``var_noise``.
    dof : int
        Complex degrees of freedom of each line's estimate, ``M (P - 1)``
        (realizations times periods less one): the scatter of a variance
        estimate is that of ``chi2(2 dof) / (2 dof)``.
    cov_total : complex array, shape (n_outputs, n_outputs, n_lines)
        The same from the scatter over realizations,
        ``sum_m (G[m] - H) conj(G[m] - H)^T / (M (M - 1))``: noise and the
        stochastic nonlinear distortions (diagonal: ``var_total``).
    dof_total : int
        ``M - 1``.
    """

    lines: np.ndarray
    cov: np.ndarray
    dof: int
    cov_total: np.ndarray
    dof_total: int


def frf_noise_covariance(
    force: np.ndarray,
    response: np.ndarray,
    *,
    period: int,
    skip_periods: int,
    lines: np.ndarray,
) -> FRFNoiseCovariance:
    """Noise covariance between the outputs of the robust-method FRF, from the periods.

    With the notation of :func:`calib.frf.robust.estimate_frf_realizations`
    (``E[m, o, p] = dY - G[m, o] dF`` the deviation of period ``p`` of
    realization ``m``), the covariance of ``H = mean_m G[m]`` between outputs
    ``o`` and ``q`` is
    ``sum_m sum_p E[m, o, p] conj(E[m, q, p]) / (P (P - 1) |mean_p F[m]|^2) / M^2``.

    Parameters
    ----------
    force : array, shape (n_realizations, n_samples)
        Force of each realization [N].
    response : array, shape (n_realizations, n_outputs, n_samples)
        Responses of each realization.
    period : int
        Samples per period.
    skip_periods : int
        Leading (transient) periods of every realization left out.
    lines : array of int
        DFT lines of the FRF (``FRFEstimate.lines``).

    Returns
    -------
    FRFNoiseCovariance
    """
    period = integer(period, "period", 2)
    skip = integer(skip_periods, "skip_periods", 0)
    f = real_samples(force, "force")
    y = real_samples(response, "response")
    if f.ndim != 2 or y.ndim != 3 or y.shape[0] != f.shape[0] or y.shape[2] != f.shape[1]:
        raise CalibInputError(
            "force, response: expected shapes (n_realizations, n_samples) and "
            f"(n_realizations, n_outputs, n_samples), got {f.shape} and {y.shape}"
        )
    idx = line_indices(lines, period // 2 + 1)
    F = periodic_blocks(f, period, skip, "force")[..., idx]  # (M, P, L)
    Y = periodic_blocks(y, period, skip, "response")[..., idx]  # (M, O, P, L)
    M, P = F.shape[0], F.shape[1]
    if P < 2 or M < 2:
        raise CalibInputError(
            f"force: expected at least 2 realizations and 2 periods left, got {M} and {P}"
        )
    Fm = F.mean(axis=1)  # (M, L)
    Ym = Y.mean(axis=2)  # (M, O, L)
    G = Ym / Fm[:, None]
    E = (Y - Ym[:, :, None]) - G[:, :, None] * (F - Fm[:, None])[:, None]  # (M, O, P, L)
    E = E / (np.abs(Fm)[:, None, None] * np.sqrt(P * (P - 1)))
    cov = np.einsum("mopl,mqpl->oql", E, np.conj(E)) / M**2
    dG = G - G.mean(axis=0)
    total = np.einsum("mol,mql->oql", dG, np.conj(dG)) / (M * max(M - 1, 1))
    return FRFNoiseCovariance(idx, cov, M * (P - 1), total, M - 1)
