"""LSCF poles: the least-squares complex frequency-domain (PolyMAX) estimator, poly-reference.

:func:`lscf_poles` fits a common-denominator rational model (a right matrix
fraction ``H(z) = B(z) A(z)^-1`` for several references) to FRFs from one
or more inputs to many outputs and returns its poles; :class:`LSCFEstimator`
builds the reduced normal matrices once so that
:func:`calib.modal.stabilization.stabilization` can solve many model orders
cheaply. Pole and FRF-form conventions: :mod:`calib.modal.model`.

Conditioning: the z-domain monomials ``z_k^r`` on the arc a band covers are
nearly dependent at high orders (on 40-70 Hz a 16th-order solve moved a
pole by 5e-6 between one and two BLAS threads). The normal matrices are
therefore built on polynomials orthonormal on the data's frequency lines
(a Householder QR of the monomial basis, nested in the order), in which the
numerator block is the identity; only the root finding goes back to
monomial coefficients, by one triangular solve.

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

from .inputs import frequencies, frf_tensor

__all__ = ["FIT_FORM", "LSCFEstimator", "lscf_poles", "upper_half_index", "upper_half_poles"]

FIT_FORM = "mobility"
"""FRF form in which LSCF fits the data (see :func:`lscf_poles`)."""


class LSCFEstimator:
    """Reduced normal matrices of the poly-reference LSCF estimator, built once.

    z-domain model ``H_o(z) = B_o(z) A(z)^-1`` (``H_o`` the row of output o
    over the ``n_refs`` references, ``A`` an ``n_refs x n_refs`` matrix
    polynomial common to all outputs), ``z_k = exp(j w_k Ts)``,
    ``Ts = 1 / (2 f_max)``, real coefficients of degree n. The linearized
    equation error ``B_o(z_k) - H_o(w_k) A(z_k)``, each reference and then
    each output scaled to unit norm, is written in real polynomials ``q_c``
    orthonormal on the lines (``Re sum_k conj(q_c) q_d = delta_cd``); with
    ``Q[k, c] = q_c(z_k)`` and ``Y_o[k, (c, j)] = -Q[k, c] H_oj(w_k)`` the
    numerators are eliminated in closed form, leaving
    ``M = sum_o (T_o - S_o^T S_o)``, ``S_o = Re(Q^H Y_o)``,
    ``T_o = Re(Y_o^H Y_o)`` acting on the denominator coefficients
    (Guillaume et al. 2003; Verboven 2002 eq. 5.26 with ``R = I``).

    Parameters
    ----------
    f : array, shape (n_freq,)
        Increasing frequencies [Hz], > 0.
    H : complex array, shape (n_outputs, n_freq) or (n_outputs, n_refs, n_freq)
        FRFs (in :data:`FIT_FORM`), finite, no output or reference
        identically zero.
    max_order : int
        Highest model order to be solved, ``(max_order + 1) < n_freq``.

    Attributes
    ----------
    Ts : float
        Sampling period ``1 / (2 max(f))`` of the z-domain model [s].
    n_refs : int
        Number of references (inputs).
    Hess : array, shape (n+1, n)
        Upper Hessenberg recurrence ``z q_c(z) = sum_d q_d(z) Hess[d, c]``.
    q0 : array, shape (n+1,)
        ``q_c(0)``.
    S : array, shape (n_outputs, n+1, (n+1) n_refs)
        ``S_o`` for ``n = max_order`` (columns ordered power-major).
    T : array, shape ((n+1) n_refs, (n+1) n_refs)
        ``sum_o T_o``.
    """

    def __init__(self, f: np.ndarray, H: np.ndarray, max_order: int):
        Hc = H[:, None, :] if H.ndim == 2 else H
        n_out, n_ref, n_freq = Hc.shape
        if n_freq <= max_order + 1:
            raise CalibInputError(
                f"order: expected fewer than the {n_freq - 1} frequency lines, got {max_order}"
            )
        ref_norms = np.linalg.norm(Hc, axis=(0, 2))
        if np.any(ref_norms == 0):
            raise CalibInputError(f"H: reference {int(np.argmin(ref_norms))} is identically zero")
        Hc = Hc / ref_norms[None, :, None]
        norms = np.linalg.norm(Hc, axis=(1, 2))
        if np.any(norms == 0):
            raise CalibInputError(f"H: output {int(np.argmin(norms))} is identically zero")
        Hc = Hc / norms[:, None, None]
        self.n_refs = n_ref
        self.Ts = 1.0 / (2.0 * f[-1])
        m = max_order + 1
        z = np.exp(2j * np.pi * f * self.Ts)
        Q, self.Hess, self.q0 = _arnoldi(z, max_order)
        # S_o[c, (d, l)] = -Re sum_k conj(Q_kc) Q_kd H_ol(k); T from the cross-products of
        # the references summed over outputs (no (n_out, n_freq, m n_ref) array is formed)
        S = np.empty((n_out, m, m, n_ref))
        Qh = Q.conj().T
        for l in range(n_ref):  # batched matrix products (BLAS), not einsum
            S[..., l] = -np.real(Qh[None] @ (Hc[:, l, :, None] * Q[None]))
        self.S = S.reshape(n_out, m, m * n_ref)
        G = np.einsum("ojk,olk->kjl", Hc.conj(), Hc)  # (n_freq, n_ref, n_ref)
        T = np.empty((m, n_ref, m, n_ref))
        for j in range(n_ref):
            for l in range(n_ref):
                T[:, j, :, l] = np.real(Qh @ (G[:, j, l, None] * Q))
        self.T = T.reshape(m * n_ref, m * n_ref)

    def _coefficients(self, n: int) -> np.ndarray:
        """Coefficients ``gamma`` (n+1, n_refs, n_refs) of A in the basis ``q_c``.

        Minimizes the reduced cost subject to ``A(0) = sum_c q_c(0) gamma_c = I``
        (PolyMAX: the coefficient of ``z^0`` is the identity, which makes the
        mathematical poles come out unstable and clears the diagram).
        """
        m, nr = n + 1, self.n_refs
        S = self.S[:, :m, : m * nr]
        Sf = S.reshape(-1, m * nr)
        M = self.T[: m * nr, : m * nr] - Sf.T @ Sf
        C = np.kron(self.q0[:m, None], np.eye(nr))  # (m nr, nr)
        try:
            MiC = np.linalg.solve(M, C)
        except np.linalg.LinAlgError:
            MiC = np.linalg.lstsq(M, C, rcond=None)[0]
        gamma = MiC @ np.linalg.inv(C.T @ MiC)  # (m nr, nr)
        return gamma.reshape(m, nr, nr)

    def poles_participation(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Continuous-time poles of the order-n model and their participation vectors.

        The roots of ``det A(z)`` are the eigenvalues of the block
        confederate matrix of ``A`` in the orthonormal basis (the recurrence
        ``z q_c = sum_d q_d Hess[d, c]`` closed by ``A(z) l = 0``), which
        avoids the ill-conditioned monomial coefficients.

        Parameters
        ----------
        n : int
            Model order, 1 .. ``max_order``.

        Returns
        -------
        poles : complex array, shape (<= n n_refs,)
            ``ln(z_r) / Ts`` [rad/s] for the finite nonzero roots ``z_r`` of
            ``det A(z)``, both members of each conjugate pair and real poles.
        participation : complex array, shape (n_refs, <= n n_refs)
            Unit-norm null vectors ``l_r`` of ``A(z_r)`` (columns): how much
            each reference takes part in the mode (1 for one reference).
        """
        g = self._coefficients(n)
        nr = self.n_refs
        Hs = self.Hess[: n + 1, :n]
        # y_c = q_c(z) l: z y_c = sum_d Hs[d, c] y_d, and y_n = -g_n^-1 sum_{d<n} g_d y_d
        B = np.kron(Hs[:n, :n].T, np.eye(nr))
        last = -Hs[n, n - 1] * np.linalg.solve(g[n], np.concatenate(list(g[:n]), axis=1))
        B[(n - 1) * nr :] += last
        w, V = np.linalg.eig(B)
        w = w.astype(complex)
        L = V[:nr]
        L = L / np.maximum(np.linalg.norm(L, axis=0), 1e-300)
        keep = np.abs(w) > 0
        z, L = w[keep], L[:, keep]
        # a real negative root maps to Im(s) = pi / Ts (+0j: not -pi from a -0 imaginary part)
        z = np.where(z.imag == 0, z.real + 0j, z)
        return np.log(z) / self.Ts, L

    def poles(self, n: int) -> np.ndarray:
        """All continuous-time poles of the order-n model.

        Parameters
        ----------
        n : int
            Model order, 1 .. ``max_order``.

        Returns
        -------
        complex array, shape (<= n n_refs,)
            ``ln(z_r) / Ts`` [rad/s] for the nonzero roots ``z_r`` of the
            denominator, both members of each conjugate pair and real poles.
        """
        return self.poles_participation(n)[0]


def _arnoldi(z: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Real polynomials ``q_0 .. q_n`` orthonormal on the points ``z``, by Arnoldi.

    Inner product ``Re sum_k conj(p(z_k)) q(z_k)`` (real coefficients);
    Vandermonde with Arnoldi (Brubeck, Nakatsukasa and Trefethen, SIAM Review
    63, 2021), Gram-Schmidt applied twice.

    Returns
    -------
    Q : complex array, shape (n_points, n+1)
        ``q_c(z_k)``.
    Hess : array, shape (n+1, n)
        Upper Hessenberg: ``z q_c = sum_{d <= c+1} q_d Hess[d, c]``, c < n.
    q0 : array, shape (n+1,)
        ``q_c(0)``.
    """
    K = z.size
    Q = np.zeros((K, n + 1), dtype=complex)
    Hess = np.zeros((n + 1, n))
    q0 = np.zeros(n + 1)
    Q[:, 0] = 1.0 / math.sqrt(K)
    q0[0] = 1.0 / math.sqrt(K)
    for c in range(n):
        w = z * Q[:, c]
        for _ in range(2):
            h = np.real(Q[:, : c + 1].conj().T @ w)
            w = w - Q[:, : c + 1] @ h
            Hess[: c + 1, c] += h
        Hess[c + 1, c] = np.linalg.norm(w)
        Q[:, c + 1] = w / Hess[c + 1, c]
        q0[c + 1] = -(Hess[: c + 1, c] @ q0[: c + 1]) / Hess[c + 1, c]
    return Q, Hess, q0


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
    return s[upper_half_index(s, Ts)]


def upper_half_index(s: np.ndarray, Ts: float) -> np.ndarray:
    """Indices into ``s`` of :func:`upper_half_poles` (one per pair, by ``|s|``).

    Parameters
    ----------
    s : complex array, shape (n,)
        Poles [rad/s] of a z-domain model of sampling period ``Ts``.
    Ts : float
        Sampling period [s].

    Returns
    -------
    array of int, shape (n_pairs,)
        Indices of the poles with ``0 < Im(s) < pi / Ts``, sorted by ``|s|``.
    """
    # Real z-roots map to Im(s) = 0 or pi / Ts; drop them with a relative margin.
    eps = 1e-9 * math.pi / Ts
    keep = np.flatnonzero((s.imag > eps) & (s.imag < math.pi / Ts - eps))
    return keep[np.argsort(np.abs(s[keep]))]


def lscf_poles(
    freq_hz: np.ndarray, H: np.ndarray, *, order: int, frf_form: str = "inertance"
) -> np.ndarray:
    """Poles of a common-denominator LSCF (PolyMAX) model of one order.

    The FRFs are converted to mobility and fitted over the whole of
    ``freq_hz`` by the linear least-squares z-domain estimator of Guillaume,
    Verboven and Vanlanduit: ``H_o = B_o(z) A(z)^-1`` at
    ``z_k = exp(j w_k Ts)``, ``Ts = 1 / (2 max(freq_hz))``, one denominator
    (a scalar polynomial for one reference, an ``n_refs x n_refs`` matrix
    polynomial for several) of degree ``order`` common to all outputs, real
    coefficients, the lowest coefficient of ``A`` fixed to the identity (the
    PolyMAX choice, which makes the mathematical poles unstable), each
    reference and output scaled to unit norm, the numerators eliminated from
    the normal equations (Verboven 2002, eq. 5.26), built on orthonormal
    polynomials (:class:`LSCFEstimator`). The roots ``z_r`` of
    ``det A`` map to ``s_r = ln(z_r) / Ts``.

    The poles do not depend on the FRF form, but the unweighted least
    squares do: on a 4-DOF chain with 1 % noise, fits of the mobility gave
    pole errors (relative to the half-power bandwidth) about 30 % smaller
    than fits of the receptance or the inertance, hence the conversion.

    Parameters
    ----------
    freq_hz : array, shape (n_freq,)
        Increasing frequencies [Hz], > 0 (need not be evenly spaced).
    H : complex array, shape (n_outputs, n_freq), (n_outputs, n_refs, n_freq) or (n_freq,)
        FRFs from the input(s) to each output, finite.
    order : int
        Degree of the denominator (>= 1): the model has ``order * n_refs``
        poles. Over-specify (2-4 times the number of modes) and use
        :func:`stabilization`.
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
    Hm = convert_frf(frf_tensor(H, f.size), f, from_form=check_form(frf_form), to_form=FIT_FORM)
    n = integer(order, "order", 1)
    model = LSCFEstimator(f, Hm, n)
    return upper_half_poles(model.poles(n), model.Ts)
