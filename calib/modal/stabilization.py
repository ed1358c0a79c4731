"""Stabilization diagram of LSCF models of increasing order, and selection of the physical poles.

:func:`stabilization` solves :class:`calib.modal.lscf.LSCFEstimator` for a
range of model orders and marks each pole stable when a pole of the previous
order has the same frequency (within ``tol_f``) and damping (within
``tol_zeta``); :func:`select_poles` picks the poles stable over several
orders.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.frf.forms import check_form, convert_frf
from calib.validation import integer, number

from .inputs import frequencies, frf_matrix
from .lscf import FIT_FORM, LSCFEstimator, upper_half_poles
from .model import frequency_damping

__all__ = ["StabilizationDiagram", "select_poles", "stabilization"]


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
        object.__setattr__(self, "tol_f", number(self.tol_f, "tol_f", gt=0.0))
        object.__setattr__(self, "tol_zeta", number(self.tol_zeta, "tol_zeta", gt=0.0))
        object.__setattr__(self, "f_min", number(self.f_min, "f_min", gt=0.0))
        object.__setattr__(self, "f_max", number(self.f_max, "f_max", gt=self.f_min))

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
    frf_form: str = "inertance",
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
    frf_form : {"receptance", "mobility", "inertance"}
        Form of ``H``.

    Returns
    -------
    StabilizationDiagram
    """
    f = frequencies(freq_hz)
    Hm = convert_frf(frf_matrix(H, f.size), f, from_form=check_form(frf_form), to_form=FIT_FORM)
    order_list = _orders(orders)
    tol_f = number(tol_f, "tol_f", gt=0.0)
    tol_zeta = number(tol_zeta, "tol_zeta", gt=0.0)
    model = LSCFEstimator(f, Hm, int(order_list[-1]))
    out_order, out_poles, out_sf, out_s, out_run = [], [], [], [], []
    prev: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # frequency, damping, run
    for n in order_list:
        s = upper_half_poles(model.poles(int(n)), model.Ts)
        fr, z = frequency_damping(s)
        sf = np.zeros(s.size, dtype=bool)
        st = np.zeros(s.size, dtype=bool)
        run = np.ones(s.size, dtype=int)
        if prev is not None and prev[0].size and s.size:
            prev_f, prev_z, prev_run = prev
            j = np.argmin(np.abs(fr[:, None] - prev_f[None, :]), axis=1)
            sf = np.abs(fr - prev_f[j]) <= tol_f * prev_f[j]
            st = sf & (np.abs(z - prev_z[j]) <= tol_zeta * np.abs(prev_z[j]))
            run = np.where(st, prev_run[j] + 1, 1)
        out_order.append(np.full(s.size, n))
        out_poles.append(s)
        out_sf.append(sf)
        out_s.append(st)
        out_run.append(run)
        prev = (fr, z, run)
    return StabilizationDiagram(
        orders=order_list,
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
        Poles over the model orders, from :func:`stabilization`.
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
    lo = diagram.f_min if f_min is None else number(f_min, "f_min", ge=0.0)
    hi = diagram.f_max if f_max is None else number(f_max, "f_max", gt=lo)
    zeta_max = number(zeta_max, "zeta_max", gt=0.0, lt=1.0)
    min_stable = integer(min_stable, "min_stable", 1)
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
        picked.append(int(c))
        alive &= np.abs(fr[cand] - fr[c]) > diagram.tol_f * fr[c]
    poles = diagram.poles[picked]
    return poles[np.argsort(np.abs(poles))]
