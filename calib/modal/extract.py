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

from .inputs import band_mask, frequencies, frf_tensor
from .lsfd import lsfd_residues
from .model import ModalModel, modal_basis
from .refine import refine_poles
from .stabilization import StabilizationDiagram, cluster_poles, stabilization

__all__ = ["ModalExtraction", "extract_modes"]


@dataclass(frozen=True, eq=False)
class ModalExtraction:
    """Result of :func:`extract_modes`.

    Attributes
    ----------
    model : ModalModel
        Modes kept, by frequency, with the residues of the first reference's
        FRFs (the only one for 2-D input).
    diagram : StabilizationDiagram
        The stabilization diagram the poles were picked from.
    significance : array, shape (n_modes,)
        Contribution of each kept mode, the largest over the references
        (see :func:`extract_modes`).
    rejected : complex array, shape (n_rejected,)
        Selected poles [rad/s] dropped as insignificant.
    message : str
        Summary.
    models : tuple of ModalModel
        One per reference: the common poles with that reference's residues
        and residuals (``models[0] is model``).
    reference_significance : array, shape (n_refs, n_modes)
        Contribution of each mode to each reference's FRFs.
    mode_shapes : complex array, shape (n_outputs, n_modes)
        Shapes combined over the references: the dominant left singular
        vector of each mode's (n_outputs, n_refs) residue matrix times its
        singular value (for one reference, ``model.mode_shapes``).
    orders : tuple of int arrays
        Per kept mode, the model orders whose poles formed its cluster.
    """

    model: ModalModel
    diagram: StabilizationDiagram
    significance: np.ndarray
    rejected: np.ndarray
    message: str
    models: tuple[ModalModel, ...] = ()
    reference_significance: np.ndarray | None = None
    mode_shapes: np.ndarray | None = None
    orders: tuple[np.ndarray, ...] = ()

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
        models = tuple(self.models) or (self.model,)
        if models[0] is not self.model or any(
            not isinstance(m, ModalModel) or m.n_modes != self.model.n_modes for m in models
        ):
            raise CalibInputError("models: expected ModalModels with model first, same modes")
        object.__setattr__(self, "models", models)
        ref = sig[None] if self.reference_significance is None else self.reference_significance
        ref = np.asarray(ref, dtype=float)
        if ref.shape != (len(models), sig.size):
            raise CalibInputError(
                f"reference_significance: expected shape ({len(models)}, {sig.size})"
            )
        object.__setattr__(self, "reference_significance", ref)
        shapes = self.model.mode_shapes if self.mode_shapes is None else self.mode_shapes
        shapes = np.asarray(shapes, dtype=complex)
        if shapes.shape != self.model.mode_shapes.shape:
            raise CalibInputError(
                f"mode_shapes: expected shape {self.model.mode_shapes.shape}, got {shapes.shape}"
            )
        object.__setattr__(self, "mode_shapes", shapes)
        if self.orders and len(self.orders) != sig.size:
            raise CalibInputError(f"orders: expected {sig.size} arrays, one per mode")
        object.__setattr__(self, "orders", tuple(np.asarray(o, dtype=int) for o in self.orders))

    @property
    def n_refs(self) -> int:
        """Number of references."""
        return len(self.models)


def _significance(model: ModalModel, f: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Per mode: max over outputs of ||mode contribution|| / ||H_o|| over the band."""
    basis = modal_basis(f, model.poles, model.frf_form)
    m = model.n_modes
    A = model.mode_shapes
    contrib = A.real[:, :, None] * basis[None, :m] + A.imag[:, :, None] * basis[None, m : 2 * m]
    ratio = np.linalg.norm(contrib, axis=2) / np.linalg.norm(H, axis=1)[:, None]
    return ratio.max(axis=0)


def _combined_shapes(models: tuple[ModalModel, ...]) -> np.ndarray:
    """Per mode, the dominant left singular vector of the residues over references, scaled."""
    A = np.stack([m.mode_shapes for m in models], axis=1)  # (n_outputs, n_refs, n_modes)
    out = np.zeros((A.shape[0], A.shape[2]), dtype=complex)
    for r in range(A.shape[2]):
        u, sv, _ = np.linalg.svd(A[:, :, r], full_matrices=False)
        out[:, r] = u[:, 0] * sv[0]
    return out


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
    tol_mac: float = 0.1,
    zeta_max: float = 0.2,
    min_stable: int = 5,
    min_significance: float = 0.01,
    refine: bool = False,
) -> ModalExtraction:
    """Modes in a band: stabilization diagram, automatic pole selection, LSFD residues.

    The data in ``[f_min, f_max]`` go to :func:`stabilization` with orders
    ``2, 4, ..., max_order`` (poly-reference LSCF for 3-D ``H``);
    :func:`cluster_poles` picks the physical poles without prior knowledge;
    :func:`lsfd_residues` (with both residuals) fits each reference's
    residues on the same data with the common poles. A mode whose
    contribution is below ``min_significance`` in every reference is then
    dropped and the residues refitted: the significance of mode r in a
    reference is ``max_o ||c_or|| / ||H_o||``, the norm over the band of its
    term ``c_or(w)`` in the FRF of output o relative to that FRF.
    Mathematical poles that happen to stabilize (typically near the band
    edges) fit only noise and score about the noise level. With ``refine``
    the poles kept are then refined by :func:`calib.modal.refine.refine_poles`
    (output-error least squares of the modal model on all FRFs) and the
    residues refitted.

    Measured on the 4-DOF chain of ``tests/test_modal.py`` (modes 14, 52, 56
    and 88 Hz, 0.6-3.9 % damping, inertance on 0.125 Hz lines from 2 to
    120 Hz, defaults): noise-free, frequencies within 2e-9, damping within
    3e-7 (relative), FRFs resynthesized to 7e-9; with 1 % complex noise
    (50 seeds), frequencies within 2.2e-4, damping within 1.3 %, diagonal
    MAC above 0.9998. The LSCF equation error is biased under noise (here
    about 1e-4 in frequency for the 56 and 88 Hz modes), well below the
    scatter of most measurements.

    Parameters
    ----------
    freq_hz : array, shape (n_freq,)
        Increasing frequencies [Hz], > 0.
    H : complex array, shape (n_outputs, n_freq), (n_outputs, n_refs, n_freq) or (n_freq,)
        FRFs from one input, or from ``n_refs`` inputs (references, e.g. shaker
        orientations or locations of separate tests on the same lines);
        finite in the band.
    f_min, f_max : float
        Band [Hz] for the fit and the modes.
    max_order : int
        Highest model order (>= 4); about 4 times the number of modes in the
        band or more (divided by ``n_refs`` with several references).
    frf_form : {"receptance", "mobility", "inertance"}
        Form of ``H`` and of the model.
    tol_f, tol_zeta, tol_mac : float
        Stability tolerances (relative) of :func:`stabilization`.
    zeta_max, min_stable : float, int
        Selection limits of :func:`cluster_poles`.
    min_significance : float
        Smallest contribution of a kept mode (>= 0; 0 keeps all).
    refine : bool
        Refine the kept poles by output-error least squares. It trusts the
        modal model with its two residual terms: on noisy FRFs over a band
        holding the modes it halved the damping errors of the modal test
        (``bench.vibration.modal_test``), but in a narrow band next to
        strong out-of-band modes the residual terms' model error biases it
        (the chain's 52 and 56 Hz poles from exact FRFs on 40-70 Hz moved
        by 6e-6, against 1e-10 without), hence off by default.

    Returns
    -------
    ModalExtraction
    """
    f = frequencies(freq_hz, positive=False)  # the band (f_min > 0) leaves out a DC line
    arr = np.asarray(H)
    arr = arr[None, :] if arr.ndim == 1 else arr
    arr = arr[:, None, :] if arr.ndim == 2 else arr
    if arr.ndim != 3 or arr.shape[-1] != f.size:
        raise CalibInputError(
            f"H: expected shape (n_outputs, {f.size}) or (n_outputs, n_refs, {f.size}) "
            f"to match freq_hz, got {np.shape(H)}"
        )
    keep = band_mask(f, f_min, f_max)
    f, Hc = f[keep], frf_tensor(arr[:, :, keep], int(np.count_nonzero(keep)))
    max_order = integer(max_order, "max_order", 4)
    min_sig = number(min_significance, "min_significance", ge=0.0)
    form = check_form(frf_form)
    diagram = stabilization(
        f,
        Hc,
        range(2, max_order + 1, 2),
        tol_f=tol_f,
        tol_zeta=tol_zeta,
        tol_mac=tol_mac,
        frf_form=form,
    )
    picked = cluster_poles(diagram, zeta_max=zeta_max, min_stable=min_stable)
    poles, orders = picked.poles, list(picked.orders)
    rejected = np.zeros(0, dtype=complex)
    while True:
        models = tuple(lsfd_residues(f, Hc[:, i], poles, frf_form=form) for i in range(Hc.shape[1]))
        ref_sig = np.stack([_significance(m, f, Hc[:, i]) for i, m in enumerate(models)])
        sig = ref_sig.max(axis=0)
        weak = sig < min_sig
        if not np.any(weak):
            break
        worst = int(np.argmin(sig))  # drop one at a time: close modes share their contribution
        rejected = np.append(rejected, poles[worst])
        poles = np.delete(poles, worst)
        del orders[worst]
    if refine and poles.size:
        poles = refine_poles(f, Hc, poles, frf_form=form)
        models = tuple(lsfd_residues(f, Hc[:, i], poles, frf_form=form) for i in range(Hc.shape[1]))
        ref_sig = np.stack([_significance(m, f, Hc[:, i]) for i, m in enumerate(models)])
        sig = ref_sig.max(axis=0)
    model = models[0]
    message = f"{model.n_modes} modes in {f[0]:g} .. {f[-1]:g} Hz, orders 2 .. {max_order}"
    if Hc.shape[1] > 1:
        message += f", {Hc.shape[1]} references"
    if rejected.size:
        message += f"; {rejected.size} insignificant poles dropped"
    return ModalExtraction(
        model=model,
        diagram=diagram,
        significance=sig,
        rejected=rejected,
        message=message,
        models=models,
        reference_significance=ref_sig,
        mode_shapes=_combined_shapes(models),
        orders=tuple(orders),
    )
