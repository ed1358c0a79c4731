"""The modal model of FRFs from one input to many outputs, and pole conventions.

Conventions. Angular frequency ``w = 2 pi f`` [rad/s]. A pole is
``s = -zeta w_n + j w_n sqrt(1 - zeta^2)`` [rad/s] with the undamped natural
frequency ``w_n = |s|`` and the damping ratio ``zeta = -Re(s) / |s|``; one
pole per complex-conjugate pair (``Im(s) > 0``) is kept. The FRF forms are
those of :mod:`calib.frf.forms`: receptance (displacement / force, [m/N]),
mobility (velocity / force, [(m/s)/N]) and inertance (acceleration / force,
[(m/s^2)/N]): ``H_mob = j w H_rec`` and ``H_ine = (j w)^2 H_rec = -w^2
H_rec``. The modal model is written for the receptance and multiplied by
``(j w)^p``, p = 0, 1, 2 for the three forms:

``H_o(w) = (j w)^p [sum_r (A_or / (j w - s_r) + conj(A_or) / (j w - conj(s_r)))
+ LR_o / (j w)^2 + UR_o]``

with the residues ``A_or`` [(m/N) rad/s], the lower residual ``LR_o``
[(m/N) (rad/s)^2 = 1/kg] (an inverse residual mass: modes below the band)
and the upper residual ``UR_o`` [m/N] (a residual compliance: modes above
the band), both real. For a single reference ``q`` the residues of mode r
are ``A_or = psi_or psi_qr`` with the complex mode shape ``psi`` scaled to
unit modal A; for proportional damping and mass-normalized real modes
``phi``, ``A_or = phi_or phi_qr / (2 j w_d)``, ``w_d = Im(s_r)``
(:meth:`ModalModel.mass_normalized_shapes`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.frf.forms import check_form, convert_frf
from calib.validation import integer

from .inputs import frequencies

__all__ = ["ModalModel", "frequency_damping", "modal_basis", "poles_from"]


def frequency_damping(poles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Undamped natural frequencies and damping ratios of poles.

    Parameters
    ----------
    poles : complex array, shape (n,)
        Poles ``s`` [rad/s].

    Returns
    -------
    frequencies_hz : array, shape (n,)
        ``|s| / (2 pi)`` [Hz].
    damping_ratio : array, shape (n,)
        ``-Re(s) / |s|`` (negative for unstable poles).
    """
    p = np.asarray(poles, dtype=complex)
    wn = np.abs(p)
    return wn / (2 * np.pi), -p.real / wn


def poles_from(frequencies_hz: np.ndarray, damping_ratio: np.ndarray) -> np.ndarray:
    """Poles from undamped natural frequencies and damping ratios.

    Parameters
    ----------
    frequencies_hz : array, shape (n,)
        Undamped natural frequencies ``|s| / (2 pi)`` [Hz].
    damping_ratio : array, shape (n,)
        Damping ratios, in [0, 1).

    Returns
    -------
    complex array, shape (n,)
        ``s = w_n (-zeta + j sqrt(1 - zeta^2))`` [rad/s], ``Im(s) > 0``.
    """
    wn = 2 * np.pi * np.asarray(frequencies_hz, dtype=float)
    z = np.asarray(damping_ratio, dtype=float)
    return wn * (-z + 1j * np.sqrt(1.0 - z**2))


@dataclass(frozen=True, eq=False)
class ModalModel:
    """Modal model of FRFs from one input to several outputs.

    See the module docstring for the model equation and units.

    Attributes
    ----------
    frequencies_hz : array, shape (n_modes,)
        Undamped natural frequencies ``|s_r| / (2 pi)`` [Hz], > 0.
    damping_ratio : array, shape (n_modes,)
        Damping ratios ``-Re(s_r) / |s_r|``, in [0, 1).
    mode_shapes : complex array, shape (n_outputs, n_modes)
        Residues ``A_or`` of the receptance [(m/N) rad/s]: column r is the
        complex mode shape of mode r times ``psi_qr`` (q the input DOF).
    lower_residual : array, shape (n_outputs,)
        ``LR_o`` [1/kg]; zero if not estimated.
    upper_residual : array, shape (n_outputs,)
        ``UR_o`` [m/N]; zero if not estimated.
    frf_form : {"receptance", "mobility", "inertance"}
        Form of the FRFs the model was fitted to; the default of
        :meth:`synthesize`.
    """

    frequencies_hz: np.ndarray
    damping_ratio: np.ndarray
    mode_shapes: np.ndarray
    lower_residual: np.ndarray
    upper_residual: np.ndarray
    frf_form: str = "inertance"

    def __post_init__(self) -> None:
        fr = np.atleast_1d(np.asarray(self.frequencies_hz, dtype=float))
        z = np.atleast_1d(np.asarray(self.damping_ratio, dtype=float))
        if fr.ndim != 1 or not np.all(np.isfinite(fr)) or np.any(fr <= 0):
            raise CalibInputError("frequencies_hz: expected a 1-D array of frequencies > 0 [Hz]")
        if z.shape != fr.shape or not np.all((z >= 0) & (z < 1)):
            raise CalibInputError(
                f"damping_ratio: expected {fr.size} values in [0, 1), like frequencies_hz"
            )
        phi = np.asarray(self.mode_shapes, dtype=complex)
        if phi.ndim != 2 or phi.shape[1] != fr.size or phi.shape[0] == 0:
            raise CalibInputError(
                f"mode_shapes: expected shape (n_outputs, {fr.size}), got {phi.shape}"
            )
        if not np.all(np.isfinite(phi)):
            raise CalibInputError("mode_shapes: expected finite values")
        for name in ("lower_residual", "upper_residual"):
            arr = np.asarray(getattr(self, name))
            if np.iscomplexobj(arr):
                raise CalibInputError(f"{name}: expected real values")
            arr = arr.astype(float)
            if arr.shape != (phi.shape[0],) or not np.all(np.isfinite(arr)):
                raise CalibInputError(
                    f"{name}: expected {phi.shape[0]} finite values (one per output), "
                    f"got shape {arr.shape}"
                )
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "frequencies_hz", fr)
        object.__setattr__(self, "damping_ratio", z)
        object.__setattr__(self, "mode_shapes", phi)
        object.__setattr__(self, "frf_form", check_form(self.frf_form))

    @property
    def n_modes(self) -> int:
        """Number of modes."""
        return self.frequencies_hz.size

    @property
    def n_outputs(self) -> int:
        """Number of outputs."""
        return self.mode_shapes.shape[0]

    @property
    def poles(self) -> np.ndarray:
        """Poles ``s_r`` [rad/s], shape (n_modes,), ``Im > 0``."""
        return poles_from(self.frequencies_hz, self.damping_ratio)

    def synthesize(self, freq_hz: np.ndarray, *, frf_form: str | None = None) -> np.ndarray:
        """FRFs of the model.

        Parameters
        ----------
        freq_hz : array, shape (n_freq,)
            Frequencies [Hz], > 0.
        frf_form : {"receptance", "mobility", "inertance"}, optional
            Default: the model's ``frf_form``.

        Returns
        -------
        complex array, shape (n_outputs, n_freq)
            FRFs in ``frf_form``: [m/N], [(m/s)/N] or [(m/s^2)/N].
        """
        f = frequencies(freq_hz)
        form = self.frf_form if frf_form is None else check_form(frf_form)
        basis = modal_basis(f, self.poles, form)
        coef = np.concatenate(
            [
                self.mode_shapes.real,
                self.mode_shapes.imag,
                self.lower_residual[:, None],
                self.upper_residual[:, None],
            ],
            axis=1,
        )
        return coef @ basis

    def mass_normalized_shapes(self, driving_point: int) -> np.ndarray:
        """Mode shapes scaled from the driving-point residues.

        With ``q = driving_point`` (the output measured at the input DOF,
        same direction), ``phi_or = A_or sqrt(2 j w_d) / sqrt(A_qr)`` with
        ``w_d = Im(s_r)``. For proportional damping these are the
        mass-normalized real modes (imaginary parts ~0, sign of each column
        arbitrary); for non-proportional damping, a complex approximation of
        them. Units: [kg^-1/2] for masses in kg.

        Parameters
        ----------
        driving_point : int
            Index of the driving-point output (0 .. n_outputs - 1).

        Returns
        -------
        complex array, shape (n_outputs, n_modes)
            Mode shapes [kg^-1/2].
        """
        q = integer(driving_point, "driving_point", 0)
        if q >= self.n_outputs:
            raise CalibInputError(
                f"driving_point: expected an output index < {self.n_outputs}, got {q}"
            )
        A_q = self.mode_shapes[q]
        if np.any(A_q == 0):
            raise CalibInputError("driving_point: a residue of that output is zero")
        wd = self.poles.imag
        return self.mode_shapes * (np.sqrt(2j * wd) / np.sqrt(A_q))[None, :]


def modal_basis(f: np.ndarray, poles: np.ndarray, frf_form: str) -> np.ndarray:
    """Real-coefficient basis of the modal model in one FRF form.

    Parameters
    ----------
    f : array, shape (n_freq,)
        Frequencies [Hz], > 0.
    poles : complex array, shape (n_modes,)
        Poles ``s_r`` [rad/s], ``Im > 0``.
    frf_form : {"receptance", "mobility", "inertance"}
        Form of the FRFs the basis synthesizes.

    Returns
    -------
    complex array, shape (2 n_modes + 2, n_freq)
        Rows: the ``Re A_r`` and then the ``Im A_r`` terms of every mode,
        then ``LR`` and ``UR`` (module docstring), converted from receptance
        to ``frf_form`` (:func:`calib.frf.forms.convert_frf`). Coefficients
        in the units of :class:`ModalModel` give FRFs in [m/N], [(m/s)/N] or
        [(m/s^2)/N].
    """
    jw = 2j * np.pi * f
    a = 1.0 / (jw[None, :] - poles[:, None])
    b = 1.0 / (jw[None, :] - poles.conj()[:, None])
    rows = np.concatenate([a + b, 1j * (a - b), (1.0 / jw**2)[None], np.ones((1, f.size))])
    return convert_frf(rows, f, from_form="receptance", to_form=frf_form)
