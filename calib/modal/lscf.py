"""LSCF poles: the least-squares complex frequency-domain (PolyMAX) estimator, one reference.

:func:`lscf_poles` fits a common-denominator rational model to FRFs from
one input to many outputs and returns its poles; :class:`LSCFEstimator`
builds the reduced normal matrices once so that
:func:`calib.modal.stabilization.stabilization` can solve many model orders
cheaply. Pole and FRF-form conventions: :mod:`calib.modal.model`.

References: P. Guillaume, P. Verboven, S. Vanlanduit, H. Van der Auweraer
and B. Peeters, "A poly-reference implementation of the least-squares
complex frequency-domain estimator", Proc. IMAC XXI, 2003; B. Peeters,
H. Van der Auweraer, P. Guillaume and J. Leuridan, "The PolyMAX
frequency-domain method: a new standard for modal parameter estimation?",
Shock and Vibration 11, 2004, pp. 395-409; P. Verboven, *Frequency-domain
system identification for modal analysis*, PhD thesis, VUB, 2002 (ch. 5).
"""

from __future__ import annotations

import math

import numpy as np

from calib.errors import CalibInputError
from calib.frf.forms import check_form, convert_frf
from calib.validation import integer

from .inputs import frequencies, frf_matrix

__all__ = ["FIT_FORM", "LSCFEstimator", "lscf_poles", "upper_half_poles"]

FIT_FORM = "mobility"
"""FRF form in which LSCF fits the data (see :func:`lscf_poles`)."""


class LSCFEstimator:
    """Reduced normal matrices of the common-denominator LSCF estimator, built once.

    z-domain model ``H_o = B_o(z) / A(z)``, ``z_k = exp(j w_k Ts)``,
    ``Ts = 1 / (2 f_max)`` (the band maps onto the upper half of the unit
    circle), real polynomial coefficients of degree n. The linearized
    equation error ``B_o(z_k) - H_o(w_k) A(z_k)``, with each output scaled to
    unit norm, gives per output ``R = Re(X^H X)``, ``S_o = Re(X^H Y_o)``,
    ``T_o = Re(Y_o^H Y_o)`` (``X[k, r] = z_k^r``, ``Y_o = -diag(H_o) X``);
    eliminating the numerators leaves ``M = sum_o (T_o - S_o^T R^-1 S_o)``
    acting on the denominator coefficients. Guillaume et al. (2003),
    Verboven (2002) eq. 5.26.

    Parameters
    ----------
    f : array, shape (n_freq,)
        Increasing frequencies [Hz], > 0.
    H : complex array, shape (n_outputs, n_freq)
        FRFs (in :data:`FIT_FORM`), finite, no output identically zero.
    max_order : int
        Highest model order to be solved, < n_freq.

    Attributes
    ----------
    Ts : float
        Sampling period ``1 / (2 max(f))`` of the z-domain model [s].
    R, S, T : arrays
        The normal matrices, shapes (n+1, n+1), (n_outputs, n+1, n+1) and
        (n+1, n+1) for n = ``max_order``.
    """

    def __init__(self, f: np.ndarray, H: np.ndarray, max_order: int):
        if f.size <= max_order:
            raise CalibInputError(
                f"order: expected fewer than the {f.size} frequency lines, got {max_order}"
            )
        norms = np.linalg.norm(H, axis=1)
        if np.any(norms == 0):
            raise CalibInputError(f"H: output {int(np.argmin(norms))} is identically zero")
        self.Ts = 1.0 / (2.0 * f[-1])
        theta = 2 * np.pi * f * self.Ts
        X = np.exp(1j * np.outer(theta, np.arange(max_order + 1)))
        Hn = H / norms[:, None]
        self.R = np.real(X.conj().T @ X)
        Y = -Hn[:, :, None] * X[None]  # (O, K, n+1)
        self.S = np.real(np.einsum("kr,okc->orc", X.conj(), Y))
        self.T = np.real(np.einsum("kr,kc,ok->rc", X.conj(), X, np.abs(Hn) ** 2))

    def poles(self, n: int) -> np.ndarray:
        """All continuous-time poles of the order-n model.

        Parameters
        ----------
        n : int
            Model order, 1 .. ``max_order``.

        Returns
        -------
        complex array, shape (<= n,)
            ``ln(z_r) / Ts`` [rad/s] for the nonzero roots ``z_r`` of the
            denominator, both members of each conjugate pair and real poles.
        """
        m = n + 1
        S = self.S[:, :m, :m]
        RinvS = np.linalg.solve(self.R[:m, :m], S)
        M = self.T[:m, :m] - np.einsum("orc,ord->cd", S, RinvS)
        # Constraint alpha_0 = 1 on the coefficient of z^0 (PolyMAX): the
        # mathematical poles then come out unstable and the stabilization
        # diagram clears up (with alpha_n = 1 they are stable and litter it).
        try:
            rest = np.linalg.solve(M[1:, 1:], -M[1:, 0])
        except np.linalg.LinAlgError:
            rest = np.linalg.lstsq(M[1:, 1:], -M[1:, 0], rcond=None)[0]
        alpha = np.concatenate(([1.0], rest))
        # np.roots returns a real array when every root is real; the complex log
        # then maps a negative root to Im(s) = pi / Ts instead of NaN
        z = np.roots(alpha[::-1]).astype(complex)
        z = z[np.abs(z) > 0]
        return np.log(z) / self.Ts


def upper_half_poles(s: np.ndarray, Ts: float) -> np.ndarray:
    """One pole per conjugate pair (Im > 0), sorted by frequency; real roots dropped.

    Parameters
    ----------
    s : complex array, shape (n,)
        Poles [rad/s] of a z-domain model of sampling period ``Ts``.
    Ts : float
        Sampling period [s]; real z-roots map to ``Im(s) = 0`` or ``pi / Ts``.

    Returns
    -------
    complex array, shape (n_pairs,)
        [rad/s], sorted by ``|s|``.
    """
    # Real z-roots map to Im(s) = 0 or pi / Ts; drop them with a relative margin.
    eps = 1e-9 * math.pi / Ts
    keep = (s.imag > eps) & (s.imag < math.pi / Ts - eps)
    s = s[keep]
    return s[np.argsort(np.abs(s))]


def lscf_poles(
    freq_hz: np.ndarray, H: np.ndarray, *, order: int, frf_form: str = "inertance"
) -> np.ndarray:
    """Poles of a common-denominator LSCF (PolyMAX, single reference) model of one order.

    The FRFs are converted to mobility and fitted over the whole of
    ``freq_hz`` by the linear least-squares z-domain estimator of Guillaume,
    Verboven and Vanlanduit: ``H_o = B_o(z) / A(z)`` at
    ``z_k = exp(j w_k Ts)``, ``Ts = 1 / (2 max(freq_hz))``, one denominator
    of degree ``order`` common to all outputs, real coefficients, the lowest
    coefficient of ``A`` fixed to 1 (the PolyMAX choice, which makes the
    mathematical poles unstable), each output scaled to unit norm, the
    numerators eliminated from the normal equations (Verboven 2002, eq.
    5.26). The roots ``z_r`` of ``A`` map to ``s_r = ln(z_r) / Ts``.

    The poles do not depend on the FRF form, but the unweighted least
    squares do: on a 4-DOF chain with 1 % noise, fits of the mobility gave
    pole errors (relative to the half-power bandwidth) about 30 % smaller
    than fits of the receptance or the inertance, hence the conversion.

    Parameters
    ----------
    freq_hz : array, shape (n_freq,)
        Increasing frequencies [Hz], > 0 (need not be evenly spaced).
    H : complex array, shape (n_outputs, n_freq) or (n_freq,)
        FRFs from the one input to each output, finite.
    order : int
        Degree of the denominator (>= 1): the model has ``order`` poles, so
        at most ``order // 2`` modes. Over-specify (2-4 times the number of
        modes) and use :func:`stabilization`.
    frf_form : {"receptance", "mobility", "inertance"}
        Form of ``H``.

    Returns
    -------
    complex array, shape (n_pairs,)
        One pole per complex-conjugate pair [rad/s], ``Im(s) > 0``, sorted by
        ``|s|``; real poles are dropped. Physical and mathematical poles
        alike: filter them (``Re(s) < 0``, stability over orders).
    """
    f = frequencies(freq_hz)
    Hm = convert_frf(frf_matrix(H, f.size), f, from_form=check_form(frf_form), to_form=FIT_FORM)
    n = integer(order, "order", 1)
    model = LSCFEstimator(f, Hm, n)
    return upper_half_poles(model.poles(n), model.Ts)
