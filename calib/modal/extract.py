"""Modes in a band from measured FRFs: stabilization, pole selection, LSFD, significance.

The chain, as in experimental modal analysis software:

1. :func:`calib.modal.stabilization.stabilization`: the LSCF estimator of
   :func:`calib.modal.lscf.lscf_poles` for a range of model orders, each
   pole marked stable when a pole of the previous order has the same
   frequency (within ``tol_f``) and damping (within ``tol_zeta``);
2. :func:`calib.modal.stabilization.select_poles`: the physical poles,
   stable over several orders;
3. :func:`calib.modal.lsfd.lsfd_residues`: residues (mode shapes) and
   residual terms by linear least squares with the poles fixed, giving a
   :class:`calib.modal.model.ModalModel`;
4. :func:`extract_modes` does all three and drops modes that contribute
   nothing to the FRFs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.frf.forms import check_form
from calib.validation import integer, number

from .inputs import band_mask, frequencies, frf_matrix
from .lsfd import lsfd_residues
from .model import ModalModel, modal_basis
from .stabilization import StabilizationDiagram, select_poles, stabilization

__all__ = ["ModalExtraction", "extract_modes"]


@dataclass(frozen=True, eq=False)
class ModalExtraction:
    """Result of :func:`extract_modes`.

    Attributes
    ----------
    model : ModalModel
        Modes kept, by frequency.
    diagram : StabilizationDiagram
        The stabilization diagram the poles were picked from.
    significance : array, shape (n_modes,)
        Contribution of each kept mode (see :func:`extract_modes`).
    rejected : complex array, shape (n_rejected,)
        Selected poles [rad/s] dropped as insignificant.
    message : str
        Summary.
    """

    model: ModalModel
    diagram: StabilizationDiagram
    significance: np.ndarray
    rejected: np.ndarray
    message: str

    def __post_init__(self) -> None:
        if not isinstance(self.model, ModalModel):
            raise CalibInputError("model: expected a ModalModel")
        if not isinstance(self.diagram, StabilizationDiagram):
            raise CalibInputError("diagram: expected a StabilizationDiagram")
        sig = np.asarray(self.significance, dtype=float)
        if sig.shape != (self.model.n_modes,):
            raise CalibInputError(
                f"significance: expected shape ({self.model.n_modes},), got {sig.shape}"
            )
        object.__setattr__(self, "significance", sig)
        object.__setattr__(self, "rejected", np.asarray(self.rejected, dtype=complex).ravel())


def _significance(model: ModalModel, f: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Per mode: max over outputs of ||mode contribution|| / ||H_o|| over the band."""
    basis = modal_basis(f, model.poles, model.frf_form)
    m = model.n_modes
    A = model.mode_shapes
    contrib = A.real[:, :, None] * basis[None, :m] + A.imag[:, :, None] * basis[None, m : 2 * m]
    ratio = np.linalg.norm(contrib, axis=2) / np.linalg.norm(H, axis=1)[:, None]
    return ratio.max(axis=0)


def extract_modes(
    freq_hz: np.ndarray,
    H: np.ndarray,
    *,
    f_min: float,
    f_max: float,
    max_order: int = 60,
    frf_form: str = "inertance",
    tol_f: float = 0.01,
    tol_zeta: float = 0.05,
    zeta_max: float = 0.2,
    min_stable: int = 5,
    min_significance: float = 0.01,
) -> ModalExtraction:
    """Modes in a band: stabilization diagram, pole selection, LSFD residues.

    The data in ``[f_min, f_max]`` go to :func:`stabilization` with orders
    ``2, 4, ..., max_order``; :func:`select_poles` picks the physical poles;
    :func:`lsfd_residues` (with both residuals) fits the residues on the same
    data. A mode whose contribution is below ``min_significance`` is then
    dropped and the residues refitted: the significance of mode r is
    ``max_o ||c_or|| / ||H_o||``, the norm over the band of its term
    ``c_or(w)`` in the FRF of output o relative to that FRF. Mathematical
    poles that happen to stabilize (typically near the band edges) fit only
    noise and score about the noise level.

    Measured on the 4-DOF chain of ``tests/test_modal.py`` (modes 14, 52, 56
    and 88 Hz, 0.6-3.9 % damping, inertance on 0.125 Hz lines from 2 to
    120 Hz, defaults): noise-free, frequencies within 3e-8, damping within
    2e-6 (relative), FRFs resynthesized to 4e-8; with 1 % complex noise
    (50 seeds), frequencies within 2.2e-4, damping within 1.3 %, diagonal
    MAC above 0.9998. The LSCF equation error is biased under noise (here
    about 1e-4 in frequency for the 56 and 88 Hz modes), well below the
    scatter of most measurements.

    Parameters
    ----------
    freq_hz : array, shape (n_freq,)
        Increasing frequencies [Hz], > 0.
    H : complex array, shape (n_outputs, n_freq) or (n_freq,)
        FRFs from one input; finite in the band.
    f_min, f_max : float
        Band [Hz] for the fit and the modes.
    max_order : int
        Highest model order (>= 4); about 4 times the number of modes in the
        band or more.
    frf_form : {"receptance", "mobility", "inertance"}
        Form of ``H`` and of the model.
    tol_f, tol_zeta : float
        Stability tolerances (relative) of :func:`stabilization`.
    zeta_max, min_stable : float, int
        Selection limits of :func:`select_poles`.
    min_significance : float
        Smallest contribution of a kept mode (>= 0; 0 keeps all).

    Returns
    -------
    ModalExtraction
    """
    f = frequencies(freq_hz, positive=False)  # the band (f_min > 0) leaves out a DC line
    arr = np.asarray(H)
    arr = arr[None, :] if arr.ndim == 1 else arr
    if arr.ndim != 2 or arr.shape[1] != f.size:
        raise CalibInputError(
            f"H: expected shape (n_outputs, {f.size}) to match freq_hz, got {np.shape(H)}"
        )
    keep = band_mask(f, f_min, f_max)
    f, Hc = f[keep], frf_matrix(arr[:, keep], int(np.count_nonzero(keep)))
    max_order = integer(max_order, "max_order", 4)
    min_sig = number(min_significance, "min_significance", ge=0.0)
    form = check_form(frf_form)
    diagram = stabilization(
        f, Hc, range(2, max_order + 1, 2), tol_f=tol_f, tol_zeta=tol_zeta, frf_form=form
    )
    poles = select_poles(diagram, zeta_max=zeta_max, min_stable=min_stable)
    rejected = np.zeros(0, dtype=complex)
    while True:
        model = lsfd_residues(f, Hc, poles, frf_form=form)
        sig = _significance(model, f, Hc)
        weak = sig < min_sig
        if not np.any(weak):
            break
        worst = int(np.argmin(sig))  # drop one at a time: close modes share their contribution
        rejected = np.append(rejected, poles[worst])
        poles = np.delete(poles, worst)
    message = f"{model.n_modes} modes in {f[0]:g} .. {f[-1]:g} Hz, orders 2 .. {max_order}"
    if rejected.size:
        message += f"; {rejected.size} insignificant poles dropped"
    return ModalExtraction(
        model=model, diagram=diagram, significance=sig, rejected=rejected, message=message
    )
