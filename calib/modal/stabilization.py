"""Stabilization diagram of LSCF models of increasing order, and selection of the physical poles.

:func:`stabilization` solves :class:`calib.modal.lscf.LSCFEstimator` for a
range of model orders and marks each pole stable when a pole of the previous
order has the same frequency (within ``tol_f``), damping (within
``tol_zeta``) and, with several references, participation vector (MAC at
least ``1 - tol_mac``); :func:`select_poles` clusters the poles stable over
several orders and returns one pole per cluster, without any prior
knowledge of the modes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from calib.errors import CalibInputError
from calib.frf.forms import check_form, convert_frf
from calib.validation import integer, number

from .inputs import frequencies, frf_tensor
from .lscf import FIT_FORM, LSCFEstimator, upper_half_index
from .model import frequency_damping, poles_from

__all__ = [
    "PoleClusters",
    "StabilizationDiagram",
    "cluster_poles",
    "select_poles",
    "stabilization",
]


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
    participation : complex array, shape (n_refs, n_poles)
        Unit-norm participation vector of each pole (default: ones, one
        reference).
    tol_mac : float
        Participation tolerance used (``MAC >= 1 - tol_mac``; no effect with
        one reference).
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
    participation: np.ndarray = field(default_factory=lambda: np.zeros((1, 0), dtype=complex))
    tol_mac: float = 0.1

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
        L = np.asarray(self.participation, dtype=complex)
        if L.size == 0 and poles.size:  # not given: one reference
            L = np.ones((1, poles.size), dtype=complex)
        if L.ndim != 2 or L.shape[1] != poles.size:
            raise CalibInputError(
                f"participation: expected shape (n_refs, {poles.size}), got {np.shape(L)}"
            )
        object.__setattr__(self, "participation", L)
        object.__setattr__(self, "tol_mac", number(self.tol_mac, "tol_mac", ge=0.0, lt=1.0))

    @property
    def n_refs(self) -> int:
        """Number of references of the fitted FRFs."""
        return int(self.participation.shape[0])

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
    tol_mac: float = 0.1,
    frf_form: str = "inertance",
) -> StabilizationDiagram:
    """Stabilization diagram: LSCF poles for each order and their stability.

    The normal matrices are built once for the highest order and sliced for
    the others. A pole of order ``orders[i]`` is compared with the pole of
    order ``orders[i - 1]`` nearest in frequency: "stable in frequency" if
    ``|f - f_prev| <= tol_f f_prev``, "stable" if also
    ``|zeta - zeta_prev| <= tol_zeta |zeta_prev|`` and, with several
    references, the MAC of the two participation vectors is at least
    ``1 - tol_mac``.

    Parameters
    ----------
    freq_hz : array, shape (n_freq,)
        Increasing frequencies [Hz], > 0: the fitted band (cut it first).
    H : complex array, shape (n_outputs, n_freq), (n_outputs, n_refs, n_freq) or (n_freq,)
        FRFs, finite; 3-D for several references (poly-reference LSCF).
    orders : sequence of int
        At least 2 increasing model orders (denominator degrees), e.g.
        ``range(2, 61, 2)``.
    tol_f : float
        Relative frequency tolerance (> 0).
    tol_zeta : float
        Relative damping tolerance (> 0).
    tol_mac : float
        Participation tolerance, in [0, 1).
    frf_form : {"receptance", "mobility", "inertance"}
        Form of ``H``.

    Returns
    -------
    StabilizationDiagram
    """
    f = frequencies(freq_hz)
    Hm = convert_frf(frf_tensor(H, f.size), f, from_form=check_form(frf_form), to_form=FIT_FORM)
    order_list = _orders(orders)
    tol_f = number(tol_f, "tol_f", gt=0.0)
    tol_zeta = number(tol_zeta, "tol_zeta", gt=0.0)
    tol_mac = number(tol_mac, "tol_mac", ge=0.0, lt=1.0)
    model = LSCFEstimator(f, Hm, int(order_list[-1]))
    out_order, out_poles, out_sf, out_s, out_run, out_L = [], [], [], [], [], []
    prev = None  # frequency, damping, run, participation of the previous order
    for n in order_list:
        p, L = model.poles_participation(int(n))
        keep = upper_half_index(p, model.Ts)
        s, L = p[keep], L[:, keep]
        fr, z = frequency_damping(s)
        sf = np.zeros(s.size, dtype=bool)
        st = np.zeros(s.size, dtype=bool)
        run = np.ones(s.size, dtype=int)
        if prev is not None and prev[0].size and s.size:
            prev_f, prev_z, prev_run, prev_L = prev
            j = np.argmin(np.abs(fr[:, None] - prev_f[None, :]), axis=1)
            sf = np.abs(fr - prev_f[j]) <= tol_f * prev_f[j]
            st = sf & (np.abs(z - prev_z[j]) <= tol_zeta * np.abs(prev_z[j]))
            if model.n_refs > 1:  # unit vectors: MAC = |l^H l_prev|^2
                st &= np.abs(np.sum(L.conj() * prev_L[:, j], axis=0)) ** 2 >= 1.0 - tol_mac
            run = np.where(st, prev_run[j] + 1, 1)
        out_order.append(np.full(s.size, n))
        out_poles.append(s)
        out_sf.append(sf)
        out_s.append(st)
        out_run.append(run)
        out_L.append(L)
        prev = (fr, z, run, L)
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
        participation=np.concatenate(out_L, axis=1),
        tol_mac=tol_mac,
    )


@dataclass(frozen=True, eq=False)
class PoleClusters:
    """Physical poles picked from a stabilization diagram, one cluster of stable poles each.

    Attributes
    ----------
    poles : complex array, shape (n_modes,)
        Representative pole of each cluster [rad/s] (median frequency and
        median damping ratio of its members), sorted by frequency.
    members : tuple of int arrays
        Per mode, the indices into the diagram's poles of the cluster.
    orders : tuple of int arrays
        Per mode, the model orders of the cluster's members (increasing).
    participation : complex array, shape (n_refs, n_modes)
        Participation vector of the highest-order member of each cluster.
    """

    poles: np.ndarray
    members: tuple[np.ndarray, ...]
    orders: tuple[np.ndarray, ...]
    participation: np.ndarray


def cluster_poles(
    diagram: StabilizationDiagram,
    *,
    f_min: float | None = None,
    f_max: float | None = None,
    zeta_max: float = 0.2,
    min_stable: int = 5,
) -> PoleClusters:
    """Clusters of stable poles in a stabilization diagram: the automatic pole selection.

    Seeds are the poles with positive damping below ``zeta_max``, a
    frequency in ``[f_min, f_max]`` and ``run >= min_stable`` (tracked
    stable in frequency, damping and participation over at least
    ``min_stable`` consecutive orders), taken by decreasing run (ties: the
    highest order). A seed's cluster is, at each order, the stable pole
    (``stable`` flag) nearest to it within ``tol_f`` in frequency and
    ``2 tol_zeta`` in damping ratio (the diagram's tolerances, relative);
    the cluster stands for one mode if it has at least ``min_stable``
    members, and its pole has the median frequency and median damping of
    its members (the median over orders damps the order-to-order scatter of
    noisy poles). Seeds within ``tol_f`` of a kept mode are skipped, so two
    modes closer than ``tol_f`` count as one: lower ``tol_f`` for such
    pairs. No prior knowledge of the modes is used.

    Parameters
    ----------
    diagram : StabilizationDiagram
        Poles over the model orders, from :func:`stabilization`.
    f_min, f_max : float, optional
        Band [Hz]; default the diagram's.
    zeta_max : float
        Largest accepted damping ratio, 0 < zeta_max < 1.
    min_stable : int
        Minimum run of stable orders of a seed and minimum cluster size (>= 1).

    Returns
    -------
    PoleClusters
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
    ok = (z > 0) & (z < zeta_max) & (fr >= lo) & (fr <= hi)
    seeds = np.flatnonzero(ok & (diagram.run >= min_stable))
    seeds = seeds[np.lexsort((-diagram.order[seeds], -diagram.run[seeds]))]
    pool = ok & diagram.stable
    used = np.zeros(fr.size, dtype=bool)
    kept_f: list[float] = []
    clusters: list[np.ndarray] = []
    for c in seeds:
        if used[c] or any(abs(fr[c] - k) <= diagram.tol_f * k for k in kept_f):
            continue
        near = (
            pool
            & ~used
            & (np.abs(fr - fr[c]) <= diagram.tol_f * fr[c])
            & (np.abs(z - z[c]) <= 2 * diagram.tol_zeta * z[c])
        )
        idx = np.flatnonzero(near)
        members = []
        for n in np.unique(diagram.order[idx]):  # the nearest one per order
            at = idx[diagram.order[idx] == n]
            members.append(int(at[np.argmin(np.abs(fr[at] - fr[c]))]))
        if len(members) < min_stable:
            continue
        mem = np.array(members, dtype=int)
        used[mem] = True
        kept_f.append(float(np.median(fr[mem])))
        clusters.append(mem)
    clusters.sort(key=lambda m: float(np.median(fr[m])))
    poles = np.array(
        [poles_from(np.median(fr[m]), np.median(z[m])) for m in clusters], dtype=complex
    ).reshape(-1)
    L = (
        np.stack([diagram.participation[:, m[-1]] for m in clusters], axis=1)
        if clusters
        else (np.zeros((diagram.n_refs, 0), dtype=complex))
    )
    return PoleClusters(
        poles=poles,
        members=tuple(clusters),
        orders=tuple(diagram.order[m] for m in clusters),
        participation=L,
    )


def select_poles(
    diagram: StabilizationDiagram,
    *,
    f_min: float | None = None,
    f_max: float | None = None,
    zeta_max: float = 0.2,
    min_stable: int = 5,
) -> np.ndarray:
    """Physical poles from a stabilization diagram (:func:`cluster_poles`).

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
    return cluster_poles(
        diagram, f_min=f_min, f_max=f_max, zeta_max=zeta_max, min_stable=min_stable
    ).poles
