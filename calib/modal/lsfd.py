"""LSFD: residues and residual terms of the modal model by linear least squares, poles fixed.

The model equation and units are in :mod:`calib.modal.model`.
"""

from __future__ import annotations

import numpy as np

from calib.errors import CalibInputError
from calib.frf.forms import check_form

from .inputs import frequencies, frf_matrix, pole_array
from .model import ModalModel, frequency_damping, modal_basis

__all__ = ["lsfd_residues"]


def lsfd_residues(
    freq_hz: np.ndarray,
    H: np.ndarray,
    poles: np.ndarray,
    *,
    frf_form: str = "inertance",
    lower_residual: bool = True,
    upper_residual: bool = True,
) -> ModalModel:
    """Least-squares frequency-domain (LSFD) residues and residuals for fixed poles.

    Each output is fitted independently by linear least squares in the real
    unknowns ``Re A_or``, ``Im A_or``, ``LR_o`` and ``UR_o`` of the model of
    the module docstring (``frf_form`` sets the power of ``j w``), with the
    real and imaginary parts of the equations stacked and the columns scaled
    to unit norm.

    Parameters
    ----------
    freq_hz : array, shape (n_freq,)
        Increasing frequencies [Hz], > 0: the fitted band.
    H : complex array, shape (n_outputs, n_freq) or (n_freq,)
        FRFs, finite.
    poles : complex array, shape (n_modes,)
        Poles [rad/s], ``Im > 0``, ``Re <= 0``, distinct (e.g. from
        :func:`select_poles`).
    frf_form : {"receptance", "mobility", "inertance"}
        Form of ``H`` (and of the model).
    lower_residual, upper_residual : bool
        Estimate ``LR`` (modes below the band) and ``UR`` (modes above it);
        otherwise fixed at 0.

    Returns
    -------
    ModalModel
    """
    f = frequencies(freq_hz)
    Hc = frf_matrix(H, f.size)
    p = pole_array(poles)
    form = check_form(frf_form)
    basis = modal_basis(f, p, form)  # (2m + 2, K)
    use = np.ones(basis.shape[0], dtype=bool)
    use[-2] = bool(lower_residual)
    use[-1] = bool(upper_residual)
    G = basis[use].T  # (K, n_unknowns)
    A = np.concatenate([G.real, G.imag])
    scale = np.linalg.norm(A, axis=0)
    rhs = np.concatenate([Hc.real.T, Hc.imag.T])
    if A.shape[0] < A.shape[1]:
        raise CalibInputError(
            f"freq_hz: {f.size} lines are too few for {A.shape[1]} real unknowns per output"
        )
    sol = np.linalg.lstsq(A / scale, rhs, rcond=None)[0] / scale[:, None]  # (n_unknowns, O)
    coef = np.zeros((basis.shape[0], Hc.shape[0]))
    coef[use] = sol
    m = p.size
    fr, z = frequency_damping(p)
    return ModalModel(
        frequencies_hz=fr,
        damping_ratio=np.clip(z, 0.0, None),
        mode_shapes=(coef[:m] + 1j * coef[m : 2 * m]).T,
        lower_residual=coef[-2],
        upper_residual=coef[-1],
        frf_form=form,
    )
