"""Pole refinement: nonlinear least squares of the modal model on the FRFs, residues eliminated.

The LSCF poles come from a linearized equation error, which noise biases
(the damping ratios most). :func:`refine_poles` starts from them and
minimizes the output error of the modal model of :mod:`calib.modal.model`
itself, ``sum |H - H_model|^2`` over every FRF (each scaled to unit norm)
and line, over the poles only: for given poles the residues and residuals
are the linear least-squares (LSFD) solution, so they are eliminated
(variable projection, Golub and Pereyra 1973). This is the step commercial
tools add after PolyMAX (e.g. the "maximum-likelihood modal model"
refinement); here unweighted.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from calib.errors import CalibInputError
from calib.frf.forms import check_form, convert_frf

from .inputs import frequencies, frf_tensor, pole_array
from .lscf import FIT_FORM
from .model import frequency_damping, modal_basis, poles_from

__all__ = ["refine_poles"]


def refine_poles(
    freq_hz: np.ndarray,
    H: np.ndarray,
    poles: np.ndarray,
    *,
    frf_form: str = "inertance",
    max_iterations: int = 20,
) -> np.ndarray:
    """Poles refined by nonlinear least squares of the modal model, residues eliminated.

    The FRFs are converted to mobility (as LSCF fits them) and each is scaled
    to unit norm over the band; with the poles ``s_r`` parametrized by
    ``f_r = f_r0 exp(a_r)`` and ``zeta_r = zeta_r0 exp(b_r)``, the residual
    is the misfit of the LSFD solution (residues and both residuals of
    every FRF for those poles, one linear solve for all FRFs), minimized by
    :func:`scipy.optimize.least_squares` (trust region, finite-difference
    Jacobian).

    Parameters
    ----------
    freq_hz : array, shape (n_freq,)
        Increasing frequencies [Hz], > 0: the fitted band.
    H : complex array, shape (n_outputs, n_freq) or (n_outputs, n_refs, n_freq)
        FRFs, finite.
    poles : complex array, shape (n_modes,)
        Starting poles [rad/s], ``Im > 0``, ``Re < 0`` (e.g. from
        :func:`calib.modal.stabilization.cluster_poles`).
    frf_form : {"receptance", "mobility", "inertance"}
        Form of ``H``.
    max_iterations : int
        Iteration limit (Jacobian evaluations) of the solver.

    Returns
    -------
    complex array, shape (n_modes,)
        Refined poles [rad/s], in the order given; the starting poles if the
        fit did not lower the misfit.
    """
    f = frequencies(freq_hz)
    Y = convert_frf(frf_tensor(H, f.size), f, from_form=check_form(frf_form), to_form=FIT_FORM)
    p0 = pole_array(poles)
    if p0.size == 0:
        return p0
    f0, z0 = frequency_damping(p0)
    if np.any(z0 <= 0):
        raise CalibInputError("poles: expected damped poles (Re(s) < 0) to refine")
    Y = Y.reshape(-1, f.size)
    Y = Y / np.linalg.norm(Y, axis=1, keepdims=True)
    rhs = np.concatenate([Y.real.T, Y.imag.T])  # (2 n_freq, n_frf)
    m = p0.size
    if rhs.shape[0] < 2 * m + 2:
        raise CalibInputError(f"freq_hz: {f.size} lines are too few for {m} modes")

    def misfit(x: np.ndarray) -> np.ndarray:
        p = poles_from(f0 * np.exp(x[:m]), np.minimum(z0 * np.exp(x[m:]), 0.99))
        G = modal_basis(f, p, FIT_FORM).T
        A = np.concatenate([G.real, G.imag])
        Q = np.linalg.qr(A / np.linalg.norm(A, axis=0))[0]  # columns scaled: well conditioned
        return (rhs - Q @ (Q.T @ rhs)).ravel()

    x0 = np.zeros(2 * m)
    sol = least_squares(
        misfit,
        x0,
        x_scale=np.r_[np.full(m, 1e-3), np.full(m, 0.05)],
        diff_step=1e-6,
        max_nfev=int(max_iterations),
    )
    if not np.all(np.isfinite(sol.x)) or sol.cost >= 0.5 * np.sum(misfit(x0) ** 2):
        return p0
    return poles_from(f0 * np.exp(sol.x[:m]), np.minimum(z0 * np.exp(sol.x[m:]), 0.99))
