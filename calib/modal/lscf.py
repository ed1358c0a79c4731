"""Modal parameters from measured FRFs (one input, many outputs): LSCF poles, LSFD residues.

The chain, as in experimental modal analysis software:

1. :func:`stabilization`: the least-squares complex frequency-domain (LSCF)
   estimator of :func:`lscf_poles` for a range of model orders, each pole
   marked stable when a pole of the previous order has the same frequency
   (within ``tol_f``) and damping (within ``tol_zeta``);
2. :func:`select_poles`: the physical poles, stable over several orders;
3. :func:`lsfd_residues`: residues (mode shapes) and residual terms by
   linear least squares with the poles fixed, giving a :class:`ModalModel`;
4. :func:`extract_modes` does all three and drops modes that contribute
   nothing to the FRFs.

Conventions. Angular frequency ``w = 2 pi f`` [rad/s]. A pole is
``s = -zeta w_n + j w_n sqrt(1 - zeta^2)`` [rad/s] with the undamped natural
frequency ``w_n = |s|`` and the damping ratio ``zeta = -Re(s) / |s|``; one
pole per complex-conjugate pair (``Im(s) > 0``) is kept. The FRF forms are
receptance (displacement / force, [m/N]), mobility (velocity / force,
[(m/s)/N]) and accelerance (acceleration / force, [(m/s^2)/N]; the
"inertance" of :mod:`calib.frf.estimate`, accepted as an alias):
``H_mob = j w H_rec`` and ``H_acc = (j w)^2 H_rec = -w^2 H_rec``. The modal
model is written for the receptance and multiplied by ``(j w)^p``, p = 0, 1,
2 for the three forms:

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
from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np

from calib.errors import CalibInputError

__all__ = [
    "FRF_FORMS",
    "ModalExtraction",
    "ModalModel",
    "StabilizationDiagram",
    "convert_frf",
    "extract_modes",
    "frequency_damping",
    "lscf_poles",
    "lsfd_residues",
    "mac",
    "select_poles",
    "stabilization",
]

FRF_FORMS = ("receptance", "mobility", "accelerance")
"""FRF forms; ``"inertance"`` is accepted as an alias of ``"accelerance"``."""

_POWER = {"receptance": 0, "mobility": 1, "accelerance": 2, "inertance": 2}
_FIT_FORM = "mobility"  # form in which LSCF fits the data (see lscf_poles)


# ---------------------------------------------------------------- validation


def _form(frf_form, name: str = "frf_form") -> str:
    if not isinstance(frf_form, str) or frf_form not in _POWER:
        raise CalibInputError(
            f"{name}: expected one of {', '.join(FRF_FORMS)} (or inertance), got {frf_form!r}"
        )
    return "accelerance" if frf_form == "inertance" else frf_form


def _number(
    value, name: str, *, gt: float | None = None, ge: float | None = None, lt: float | None = None
) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise CalibInputError(f"{name}: expected a finite number, got {value!r}")
    bad = (
        (gt is not None and value <= gt)
        or (ge is not None and value < ge)
        or (lt is not None and value >= lt)
    )
    if bad:
        bounds = [f"{op} {b:g}" for op, b in ((">", gt), (">=", ge), ("<", lt)) if b is not None]
        raise CalibInputError(f"{name}: expected a value {' and '.join(bounds)}, got {value!r}")
    return float(value)


def _integer(value, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral) or value < minimum:
        raise CalibInputError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def _freq(freq_hz, name: str = "freq_hz", *, positive: bool = True) -> np.ndarray:
    f = np.asarray(freq_hz)
    if np.iscomplexobj(f) or f.ndim != 1 or f.size == 0:
        raise CalibInputError(f"{name}: expected a non-empty 1-D array of real frequencies [Hz]")
    f = f.astype(float)
    if not np.all(np.isfinite(f)) or np.any(f < 0) or (positive and np.any(f == 0)):
        raise CalibInputError(
            f"{name}: expected finite frequencies > 0 Hz (drop the DC line), "
            f"got {f.min():g} .. {f.max():g}"
        )
    if np.any(np.diff(f) <= 0):
        raise CalibInputError(f"{name}: expected strictly increasing frequencies")
    return f


def _frf(H, n_freq: int, name: str = "H") -> np.ndarray:
    arr = np.asarray(H)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != n_freq or arr.shape[0] == 0:
        raise CalibInputError(
            f"{name}: expected shape (n_outputs, {n_freq}) to match freq_hz, got {np.shape(H)}"
        )
    try:
        arr = arr.astype(complex)
    except (TypeError, ValueError):
        raise CalibInputError(f"{name}: expected an array of numbers") from None
    if not np.all(np.isfinite(arr)):
        raise CalibInputError(
            f"{name}: expected finite values; keep only the excited lines "
            "(e.g. FRFEstimate.lines) before modal analysis"
        )
    return arr


def _poles(poles, name: str = "poles") -> np.ndarray:
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if p.ndim != 1:
        raise CalibInputError(f"{name}: expected a 1-D array of complex poles [rad/s]")
    if not np.all(np.isfinite(p)) or np.any(p.imag <= 0) or np.any(p.real > 0):
        raise CalibInputError(
            f"{name}: expected finite poles with Im(s) > 0 (one per conjugate pair) "
            "and Re(s) <= 0 (stable) [rad/s]"
        )
    if p.size > 1 and np.min(np.abs(p[:, None] - p[None, :]) + np.diag(np.full(p.size, 1.0))) == 0:
        raise CalibInputError(f"{name}: expected distinct poles")
    return p


def _band(f: np.ndarray, f_min, f_max) -> np.ndarray:
    lo = _number(f_min, "f_min", gt=0.0)
    hi = _number(f_max, "f_max", gt=lo)
    keep = (f >= lo) & (f <= hi)
    if np.count_nonzero(keep) < 2:
        raise CalibInputError(
            f"f_min, f_max: fewer than 2 frequency lines in {lo:g} .. {hi:g} Hz "
            f"(data cover {f[0]:g} .. {f[-1]:g} Hz)"
        )
    return keep


def _jw_power(freq_hz: np.ndarray, power: int) -> np.ndarray:
    return (2j * np.pi * freq_hz) ** power


def convert_frf(H: np.ndarray, freq_hz: np.ndarray, *, from_form: str, to_form: str) -> np.ndarray:
    """Convert FRFs between receptance, mobility and accelerance.

    ``H_to = (j w)^(p_to - p_from) H_from`` with p = 0, 1, 2 for receptance,
    mobility, accelerance and ``w = 2 pi freq_hz``.

    Parameters
    ----------
    H : complex array, shape (..., n_freq)
        FRFs in ``from_form`` units ([m/N], [(m/s)/N] or [(m/s^2)/N]).
    freq_hz : array, shape (n_freq,)
        Frequencies [Hz], > 0.
    from_form, to_form : {"receptance", "mobility", "accelerance"}
        Forms of the input and of the result (``"inertance"`` = accelerance).

    Returns
    -------
    complex array, shape (..., n_freq)
    """
    f = _freq(freq_hz)
    p = _POWER[_form(to_form, "to_form")] - _POWER[_form(from_form, "from_form")]
    arr = np.asarray(H, dtype=complex)
    if arr.ndim == 0 or arr.shape[-1] != f.size:
        raise CalibInputError(f"H: expected a last axis of {f.size} frequencies, got {arr.shape}")
    return arr * _jw_power(f, p)


# ---------------------------------------------------------------- poles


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


def _poles_from(frequencies_hz: np.ndarray, damping_ratio: np.ndarray) -> np.ndarray:
    wn = 2 * np.pi * np.asarray(frequencies_hz, dtype=float)
    z = np.asarray(damping_ratio, dtype=float)
    return wn * (-z + 1j * np.sqrt(1.0 - z**2))


class _LSCF:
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
        """All n continuous-time poles [rad/s] of the order-n model."""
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
        z = np.roots(alpha[::-1])
        z = z[np.abs(z) > 0]
        return np.log(z) / self.Ts


def _upper_half(s: np.ndarray, Ts: float) -> np.ndarray:
    """One pole per conjugate pair (Im > 0), sorted by frequency; real roots dropped."""
    # Real z-roots map to Im(s) = 0 or pi / Ts; drop them with a relative margin.
    eps = 1e-9 * math.pi / Ts
    keep = (s.imag > eps) & (s.imag < math.pi / Ts - eps)
    s = s[keep]
    return s[np.argsort(np.abs(s))]


def lscf_poles(
    freq_hz: np.ndarray, H: np.ndarray, *, order: int, frf_form: str = "accelerance"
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
    than fits of the receptance or the accelerance, hence the conversion.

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
    frf_form : {"receptance", "mobility", "accelerance"}
        Form of ``H``.

    Returns
    -------
    complex array, shape (n_pairs,)
        One pole per complex-conjugate pair [rad/s], ``Im(s) > 0``, sorted by
        ``|s|``; real poles are dropped. Physical and mathematical poles
        alike: filter them (``Re(s) < 0``, stability over orders).
    """
    f = _freq(freq_hz)
    Hm = convert_frf(_frf(H, f.size), f, from_form=_form(frf_form), to_form=_FIT_FORM)
    n = _integer(order, "order", 1)
    model = _LSCF(f, Hm, n)
    return _upper_half(model.poles(n), model.Ts)


# ---------------------------------------------------------------- stabilization


@dataclass(frozen=True, eq=False)
class StabilizationDiagram:
    """Poles of LSCF models of increasing order, with their stability flags.

    One entry per pole (one per conjugate pair, any damping sign), flattened
    over orders in the order of ``orders`` and, within an order, by
    frequency.

    Attributes
    ----------
    orders : array of int, shape (n_orders,)
        Model orders, increasing.
    order : array of int, shape (n_poles,)
        Model order of each pole.
    poles : complex array, shape (n_poles,)
        Poles [rad/s], ``Im > 0``.
    stable_freq : array of bool, shape (n_poles,)
        The pole of the previous order nearest in frequency is within
        ``tol_f`` (relative) in frequency.
    stable : array of bool, shape (n_poles,)
        ``stable_freq`` and within ``tol_zeta`` (relative) in damping ratio.
    run : array of int, shape (n_poles,)
        Number of consecutive orders, ending at this one, over which the
        pole is tracked ``stable``: 1 if not stable, else the run of the
        matched pole of the previous order plus 1.
    tol_f, tol_zeta : float
        Tolerances used.
    f_min, f_max : float
        Band of the fitted data [Hz].
    """

    orders: np.ndarray
    order: np.ndarray
    poles: np.ndarray
    stable_freq: np.ndarray
    stable: np.ndarray
    run: np.ndarray
    tol_f: float
    tol_zeta: float
    f_min: float
    f_max: float

    def __post_init__(self) -> None:
        orders = np.asarray(self.orders)
        if orders.ndim != 1 or orders.size == 0 or np.any(np.diff(orders) <= 0):
            raise CalibInputError("orders: expected a non-empty increasing 1-D array of orders")
        poles = np.asarray(self.poles, dtype=complex)
        if poles.ndim != 1:
            raise CalibInputError(f"poles: expected shape (n_poles,), got {poles.shape}")
        fields = {
            "order": np.asarray(self.order, dtype=int),
            "stable_freq": np.asarray(self.stable_freq, dtype=bool),
            "stable": np.asarray(self.stable, dtype=bool),
            "run": np.asarray(self.run, dtype=int),
        }
        for name, arr in fields.items():
            if arr.shape != poles.shape:
                raise CalibInputError(f"{name}: expected shape {poles.shape}, got {arr.shape}")
            object.__setattr__(self, name, arr)
        if not np.all(np.isin(fields["order"], orders)):
            raise CalibInputError("order: expected values from orders")
        if np.any(fields["stable"] & ~fields["stable_freq"]) or np.any(fields["run"] < 1):
            raise CalibInputError("stable, run: inconsistent with stable_freq (run >= 1)")
        object.__setattr__(self, "orders", orders.astype(int))
        object.__setattr__(self, "poles", poles)
        object.__setattr__(self, "tol_f", _number(self.tol_f, "tol_f", gt=0.0))
        object.__setattr__(self, "tol_zeta", _number(self.tol_zeta, "tol_zeta", gt=0.0))
        object.__setattr__(self, "f_min", _number(self.f_min, "f_min", gt=0.0))
        object.__setattr__(self, "f_max", _number(self.f_max, "f_max", gt=self.f_min))

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Undamped natural frequency of each pole [Hz]."""
        return frequency_damping(self.poles)[0]

    @property
    def damping_ratio(self) -> np.ndarray:
        """Damping ratio of each pole (negative: unstable, a mathematical pole)."""
        return frequency_damping(self.poles)[1]


def _orders(orders) -> np.ndarray:
    try:
        arr = np.asarray(list(orders) if not isinstance(orders, np.ndarray) else orders)
    except TypeError:
        raise CalibInputError("orders: expected a sequence of integers >= 1") from None
    if (
        arr.ndim != 1
        or arr.size < 2
        or not np.issubdtype(arr.dtype, np.integer)
        or np.any(arr < 1)
        or np.any(np.diff(arr) <= 0)
    ):
        raise CalibInputError(
            "orders: expected at least 2 increasing integers >= 1, e.g. range(2, 61, 2)"
        )
    return arr.astype(int)


def stabilization(
    freq_hz: np.ndarray,
    H: np.ndarray,
    orders: Sequence[int],
    *,
    tol_f: float = 0.01,
    tol_zeta: float = 0.05,
    frf_form: str = "accelerance",
) -> StabilizationDiagram:
    """Stabilization diagram: LSCF poles for each order and their stability.

    The normal matrices are built once for the highest order and sliced for
    the others. A pole of order ``orders[i]`` is compared with the pole of
    order ``orders[i - 1]`` nearest in frequency: "stable in frequency" if
    ``|f - f_prev| <= tol_f f_prev``, "stable" if also
    ``|zeta - zeta_prev| <= tol_zeta |zeta_prev|``.

    Parameters
    ----------
    freq_hz : array, shape (n_freq,)
        Increasing frequencies [Hz], > 0: the fitted band (cut it first).
    H : complex array, shape (n_outputs, n_freq) or (n_freq,)
        FRFs, finite.
    orders : sequence of int
        At least 2 increasing model orders (denominator degrees), e.g.
        ``range(2, 61, 2)``.
    tol_f : float
        Relative frequency tolerance (> 0).
    tol_zeta : float
        Relative damping tolerance (> 0).
    frf_form : {"receptance", "mobility", "accelerance"}
        Form of ``H``.

    Returns
    -------
    StabilizationDiagram
    """
    f = _freq(freq_hz)
    Hm = convert_frf(_frf(H, f.size), f, from_form=_form(frf_form), to_form=_FIT_FORM)
    orders = _orders(orders)
    tol_f = _number(tol_f, "tol_f", gt=0.0)
    tol_zeta = _number(tol_zeta, "tol_zeta", gt=0.0)
    model = _LSCF(f, Hm, int(orders[-1]))
    out_order, out_poles, out_sf, out_s, out_run = [], [], [], [], []
    prev_f = prev_z = prev_run = None
    for n in orders:
        s = _upper_half(model.poles(int(n)), model.Ts)
        fr, z = frequency_damping(s)
        sf = np.zeros(s.size, dtype=bool)
        st = np.zeros(s.size, dtype=bool)
        run = np.ones(s.size, dtype=int)
        if prev_f is not None and prev_f.size and s.size:
            j = np.argmin(np.abs(fr[:, None] - prev_f[None, :]), axis=1)
            sf = np.abs(fr - prev_f[j]) <= tol_f * prev_f[j]
            st = sf & (np.abs(z - prev_z[j]) <= tol_zeta * np.abs(prev_z[j]))
            run = np.where(st, prev_run[j] + 1, 1)
        out_order.append(np.full(s.size, n))
        out_poles.append(s)
        out_sf.append(sf)
        out_s.append(st)
        out_run.append(run)
        prev_f, prev_z, prev_run = fr, z, run
    return StabilizationDiagram(
        orders=orders,
        order=np.concatenate(out_order),
        poles=np.concatenate(out_poles),
        stable_freq=np.concatenate(out_sf),
        stable=np.concatenate(out_s),
        run=np.concatenate(out_run),
        tol_f=tol_f,
        tol_zeta=tol_zeta,
        f_min=float(f[0]),
        f_max=float(f[-1]),
    )


def select_poles(
    diagram: StabilizationDiagram,
    *,
    f_min: float | None = None,
    f_max: float | None = None,
    zeta_max: float = 0.2,
    min_stable: int = 5,
) -> np.ndarray:
    """Physical poles from a stabilization diagram.

    Candidates are the poles with positive damping below ``zeta_max``, a
    frequency in ``[f_min, f_max]`` and ``run >= min_stable`` (tracked
    stable in frequency and damping over at least ``min_stable`` consecutive
    orders). Picked greedily: the candidate with the longest run (ties: the
    highest order), which is the last and best-converged member of its
    track; then every candidate within ``tol_f`` (relative, the diagram's)
    of it in frequency is discarded; repeat. Two modes closer than ``tol_f``
    are therefore seen as one: lower ``tol_f`` for such pairs.

    Parameters
    ----------
    diagram : StabilizationDiagram
    f_min, f_max : float, optional
        Band [Hz]; default the diagram's.
    zeta_max : float
        Largest accepted damping ratio, 0 < zeta_max < 1.
    min_stable : int
        Minimum run of stable orders (>= 1).

    Returns
    -------
    complex array, shape (n_modes,)
        Poles [rad/s], sorted by frequency; possibly empty.
    """
    if not isinstance(diagram, StabilizationDiagram):
        raise CalibInputError(
            f"diagram: expected a StabilizationDiagram, got {type(diagram).__name__}"
        )
    lo = diagram.f_min if f_min is None else _number(f_min, "f_min", ge=0.0)
    hi = diagram.f_max if f_max is None else _number(f_max, "f_max", gt=lo)
    zeta_max = _number(zeta_max, "zeta_max", gt=0.0, lt=1.0)
    min_stable = _integer(min_stable, "min_stable", 1)
    fr, z = diagram.frequencies_hz, diagram.damping_ratio
    cand = np.flatnonzero(
        (diagram.run >= min_stable) & (z > 0) & (z < zeta_max) & (fr >= lo) & (fr <= hi)
    )
    # longest run first, then highest order
    cand = cand[np.lexsort((-diagram.order[cand], -diagram.run[cand]))]
    picked: list[int] = []
    alive = np.ones(cand.size, dtype=bool)
    for i, c in enumerate(cand):
        if not alive[i]:
            continue
        picked.append(c)
        alive &= np.abs(fr[cand] - fr[c]) > diagram.tol_f * fr[c]
    poles = diagram.poles[picked]
    return poles[np.argsort(np.abs(poles))]


# ---------------------------------------------------------------- modal model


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
    frf_form : {"receptance", "mobility", "accelerance"}
        Form of the FRFs the model was fitted to; the default of
        :meth:`synthesize`.
    """

    frequencies_hz: np.ndarray
    damping_ratio: np.ndarray
    mode_shapes: np.ndarray
    lower_residual: np.ndarray
    upper_residual: np.ndarray
    frf_form: str = "accelerance"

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
        object.__setattr__(self, "frf_form", _form(self.frf_form))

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
        return _poles_from(self.frequencies_hz, self.damping_ratio)

    def synthesize(self, freq_hz: np.ndarray, *, frf_form: str | None = None) -> np.ndarray:
        """FRFs of the model.

        Parameters
        ----------
        freq_hz : array, shape (n_freq,)
            Frequencies [Hz], > 0.
        frf_form : {"receptance", "mobility", "accelerance"}, optional
            Default: the model's ``frf_form``.

        Returns
        -------
        complex array, shape (n_outputs, n_freq)
        """
        f = _freq(freq_hz)
        form = self.frf_form if frf_form is None else _form(frf_form)
        basis = _basis(f, self.poles, _POWER[form])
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
        """
        q = _integer(driving_point, "driving_point", 0)
        if q >= self.n_outputs:
            raise CalibInputError(
                f"driving_point: expected an output index < {self.n_outputs}, got {q}"
            )
        A_q = self.mode_shapes[q]
        if np.any(A_q == 0):
            raise CalibInputError("driving_point: a residue of that output is zero")
        wd = self.poles.imag
        return self.mode_shapes * (np.sqrt(2j * wd) / np.sqrt(A_q))[None, :]


def _basis(f: np.ndarray, poles: np.ndarray, power: int) -> np.ndarray:
    """Real-coefficient basis of the modal model, shape (2 n_modes + 2, n_freq).

    Rows: ``Re A_r`` and ``Im A_r`` terms of every mode, then ``LR`` and
    ``UR``, all multiplied by ``(j w)^power``.
    """
    jw = 2j * np.pi * f
    a = 1.0 / (jw[None, :] - poles[:, None])
    b = 1.0 / (jw[None, :] - poles.conj()[:, None])
    rows = np.concatenate([a + b, 1j * (a - b), (1.0 / jw**2)[None], np.ones((1, f.size))])
    return rows * jw[None, :] ** power


def lsfd_residues(
    freq_hz: np.ndarray,
    H: np.ndarray,
    poles: np.ndarray,
    *,
    frf_form: str = "accelerance",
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
    frf_form : {"receptance", "mobility", "accelerance"}
        Form of ``H`` (and of the model).
    lower_residual, upper_residual : bool
        Estimate ``LR`` (modes below the band) and ``UR`` (modes above it);
        otherwise fixed at 0.

    Returns
    -------
    ModalModel
    """
    f = _freq(freq_hz)
    Hc = _frf(H, f.size)
    p = _poles(poles)
    form = _form(frf_form)
    basis = _basis(f, p, _POWER[form])  # (2m + 2, K)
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


def mac(phi_a: np.ndarray, phi_b: np.ndarray) -> np.ndarray:
    """Modal assurance criterion between two sets of (complex) mode shapes.

    ``MAC_ij = |phi_a_i^H phi_b_j|^2 / ((phi_a_i^H phi_a_i) (phi_b_j^H phi_b_j))``,
    in [0, 1], insensitive to a complex scale factor of either vector.

    Parameters
    ----------
    phi_a : array, shape (n_dof, n_a) or (n_dof,)
    phi_b : array, shape (n_dof, n_b) or (n_dof,)
        Mode shapes as columns, on the same DOFs.

    Returns
    -------
    array, shape (n_a, n_b)
    """
    a = np.asarray(phi_a, dtype=complex)
    b = np.asarray(phi_b, dtype=complex)
    a = a[:, None] if a.ndim == 1 else a
    b = b[:, None] if b.ndim == 1 else b
    if a.ndim != 2 or b.ndim != 2 or a.shape[0] != b.shape[0] or a.shape[0] == 0:
        raise CalibInputError(
            f"phi_a, phi_b: expected shapes (n_dof, n_a) and (n_dof, n_b) with the same n_dof, "
            f"got {np.shape(phi_a)} and {np.shape(phi_b)}"
        )
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise CalibInputError("phi_a, phi_b: expected finite values")
    na = np.sum(np.abs(a) ** 2, axis=0)
    nb = np.sum(np.abs(b) ** 2, axis=0)
    if np.any(na == 0) or np.any(nb == 0):
        raise CalibInputError("phi_a, phi_b: expected non-zero mode shapes")
    return np.abs(a.conj().T @ b) ** 2 / np.outer(na, nb)


# ---------------------------------------------------------------- high level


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
    basis = _basis(f, model.poles, _POWER[model.frf_form])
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
    frf_form: str = "accelerance",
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
    and 88 Hz, 0.6-3.9 % damping, accelerance on 0.125 Hz lines from 2 to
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
    frf_form : {"receptance", "mobility", "accelerance"}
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
    f = _freq(freq_hz, positive=False)  # the band (f_min > 0) leaves out a DC line
    arr = np.asarray(H)
    arr = arr[None, :] if arr.ndim == 1 else arr
    if arr.ndim != 2 or arr.shape[1] != f.size:
        raise CalibInputError(
            f"H: expected shape (n_outputs, {f.size}) to match freq_hz, got {np.shape(H)}"
        )
    keep = _band(f, f_min, f_max)
    f, Hc = f[keep], _frf(arr[:, keep], int(np.count_nonzero(keep)))
    max_order = _integer(max_order, "max_order", 4)
    min_sig = _number(min_significance, "min_significance", ge=0.0)
    form = _form(frf_form)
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
