"""Observability-optimal posture plans, designed from the nominal model alone (pure numpy).

A real robot's user designs a calibration plan before any measurement: the
Jacobian of the predicted site positions (eq. 2.11, position rows; the
thesis' CMA measurements) does not depend on the measured values. This
module provides

- :func:`plan_jacobian` and :func:`plan_index` (the observability index of
  :mod:`calib.static.observability` of a plan for a model and parameter set);
- :func:`automatic_base_set` (what the identification would estimate);
- :func:`optimal_plan`: greedy forward selection from a candidate set
  followed by DETMAX-like exchange passes (Mitchell 1974).

Every random draw comes from a ``np.random.Generator`` passed in.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from calib.kinematics.chain import chain_frames
from calib.kinematics.jacobian import site_jacobian
from calib.kinematics.model import RobotModel
from calib.static.base import select_base
from calib.static.measurements import MeasurementSet
from calib.static.observability import (
    IMPROVEMENT_RTOL,
    check_kind,
    gram_index,
    observability_index,
    regularized_logdet,
    scaled_gram,
)

__all__ = [
    "OptimalPlan",
    "automatic_base_set",
    "check_rng",
    "check_theta",
    "optimal_plan",
    "plan_index",
    "plan_jacobian",
    "prediction_data",
    "site_names",
]


def check_rng(rng) -> None:
    """Refuse anything but a ``numpy.random.Generator``.

    Parameters
    ----------
    rng : object
        The generator to check.

    Raises
    ------
    ValueError
        When ``rng`` is not a Generator.
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError(
            f"rng: expected a numpy.random.Generator (np.random.default_rng(seed)), "
            f"got {type(rng).__name__}"
        )


# -- Jacobians of plans -----------------------------------------------------------------


def site_names(model: RobotModel, sites: Sequence[str] | None) -> tuple[str, ...]:
    """Checked names of the sites measured at every posture.

    Parameters
    ----------
    model : RobotModel
        Its sites.
    sites : sequence of str, optional
        Names; default every site of the model.

    Returns
    -------
    tuple of str
    """
    names = tuple(s.name for s in model.sites) if sites is None else tuple(sites)
    if not names:
        raise ValueError(f"sites: model {model.name!r} has no measurement site")
    known = {s.name for s in model.sites}
    for name in names:
        if name not in known:
            raise ValueError(
                f"sites: {name!r} is not a site of model {model.name!r} "
                f"(sites: {', '.join(sorted(known)) or 'none'})"
            )
    if len(set(names)) != len(names):
        raise ValueError("sites: each site may be named once")
    return names


def check_theta(model: RobotModel, theta, what: str) -> np.ndarray:
    """Checked joint variables of a plan.

    Parameters
    ----------
    model : RobotModel
        Supplies the number of joints.
    theta : array_like, shape (N, n_joints)
        Joint variables [rad] or [m].
    what : str
        Name used in error messages.

    Returns
    -------
    array, shape (N, n_joints)
    """
    th = np.asarray(theta, dtype=float)
    if th.ndim != 2 or th.shape[1] != model.n_joints or th.shape[0] < 1:
        raise ValueError(
            f"{what}: expected joint variables of shape (N, {model.n_joints}), got {th.shape}"
        )
    if not np.all(np.isfinite(th)):
        raise ValueError(f"{what}: joint variables must be finite")
    return th


def _check_params(model: RobotModel, params) -> tuple[int, ...]:
    est = tuple(int(i) for i in params)
    if not est:
        raise ValueError("params: select at least one parameter")
    if len(set(est)) != len(est):
        raise ValueError("params: each parameter index may appear once")
    bad = [i for i in est if not 0 <= i < len(model.parameters)]
    if bad:
        raise ValueError(
            f"params: index {bad[0]} out of range; model {model.name!r} has "
            f"{len(model.parameters)} parameters (indices 0..{len(model.parameters) - 1})"
        )
    return tuple(sorted(est))


def prediction_data(model: RobotModel, theta: np.ndarray, sites: tuple[str, ...]) -> MeasurementSet:
    """A MeasurementSet holding the model's own predicted site positions.

    Parameters
    ----------
    model : RobotModel
        The model that predicts.
    theta : array, shape (N, n_joints)
        Joint variables [rad] or [m]; readings ``model.readings_for(theta)``.
    sites : tuple of str
        Sites at every posture.

    Returns
    -------
    MeasurementSet
        ``N len(sites)`` points, posture-major, positions [m].
    """
    V = model.readings_for(theta)
    T = chain_frames(model, V).T_world_slot
    post, site, rows, pos = [], [], [], []
    for q in range(len(V)):
        for name in sites:
            s = model.site(name)
            Tq = T[s.link, q]
            post.append(str(q))
            site.append(name)
            rows.append(V[q])
            pos.append(Tq[:3, :3] @ s.xyz + Tq[:3, 3])
    return MeasurementSet(tuple(post), tuple(site), np.array(rows), np.array(pos))


def plan_jacobian(
    model: RobotModel,
    theta: np.ndarray,
    params: Sequence[int],
    *,
    sites: Sequence[str] | None = None,
) -> np.ndarray:
    """Position Jacobian (eq. 2.11, position rows) of a plan at the model's values.

    Parameters
    ----------
    model : RobotModel
        Model at whose parameter values the Jacobian is taken (nominal).
    theta : array, shape (N, n_joints)
        Joint variables of the plan [rad] or [m]; readings are
        ``model.readings_for(theta)``.
    params : sequence of int
        Indices (into ``model.parameters``) of the estimated parameters.
    sites : sequence of str, optional
        Sites measured at every posture (default: all sites of the model).

    Returns
    -------
    array, shape (3 N n_sites, len(params))
        ``d position / d parameter`` [m per SI unit], rows posture-major, then
        site, then x, y, z.
    """
    th = check_theta(model, theta, "theta")
    est = _check_params(model, params)
    return _plan_blocks(model, th, est, site_names(model, sites)).reshape(-1, len(est))


def _plan_blocks(model, theta, est, names) -> np.ndarray:
    """Site Jacobians of a plan, shape (N, n_sites, 3, m) [m per SI unit]."""
    V = model.readings_for(theta)
    return np.stack([site_jacobian(model, V, s, params=est) for s in names], axis=1)


def plan_index(
    model: RobotModel,
    theta: np.ndarray,
    params: Sequence[int],
    *,
    sites: Sequence[str] | None = None,
    kind: str = "det",
) -> float:
    """Observability index (:func:`observability_index`) of a plan.

    Parameters
    ----------
    model, theta, params, sites
        As for :func:`plan_jacobian`.
    kind : {"min_sv", "det", "condition"}
        The index.

    Returns
    -------
    float
        The index (dimensionless).
    """
    check_kind(kind)
    return observability_index(plan_jacobian(model, theta, params, sites=sites), kind)


def automatic_base_set(
    model: RobotModel, theta: np.ndarray, *, sites: Sequence[str] | None = None
) -> tuple[int, ...]:
    """The base set :func:`calib.static.base.select_base` chooses on this plan.

    The automatic selection (rank of the column-scaled Jacobian, QR with
    column pivoting) on the model's own noise-free position predictions, at
    the model's values: what ``identify(model, data)`` estimates.

    Parameters
    ----------
    model : RobotModel
        The nominal model.
    theta : array, shape (N, n_joints)
        Joint variables of the plan [rad] or [m].
    sites : sequence of str, optional
        Sites measured (default all).

    Returns
    -------
    tuple of int
        Parameter indices, sorted.
    """
    th = check_theta(model, theta, "theta")
    return select_base(model, prediction_data(model, th, site_names(model, sites))).indices


# -- optimal plans ----------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class OptimalPlan:
    """Postures chosen from a candidate set to maximize an observability index.

    Attributes
    ----------
    indices : tuple of int
        Rows of the candidate set chosen, in the order of :attr:`theta`.
    theta : array, shape (n, n_joints)
        Joint variables of the plan [rad] or [m].
    kind : str
        The maximized index (:data:`INDEX_KINDS`).
    index : float
        Its value for the plan, from the SVD of the stacked Jacobian.
    greedy_index : float
        Its value after greedy forward selection, before any exchange.
    history : tuple of float
        The index after greedy selection, then after every accepted exchange
        (non-decreasing; from the scaled Gram matrices).
    passes : int
        Exchange passes run (a pass without an improvement ends the search).
    swaps : int
        Exchanges accepted.
    params : tuple of int
        Indices of the parameters whose Jacobian was scored.
    sites : tuple of str
        Sites measured at every posture.
    """

    indices: tuple[int, ...]
    theta: np.ndarray
    kind: str
    index: float
    greedy_index: float
    history: tuple[float, ...]
    passes: int
    swaps: int
    params: tuple[int, ...]
    sites: tuple[str, ...]


def _candidate_grams(model, cand, est, names) -> tuple[np.ndarray, np.ndarray]:
    """Per-posture Gram matrices ``A_q^T A_q`` (N, m, m) and row counts (N,)."""
    J = _plan_blocks(model, cand, est, names)  # (N, n_sites, 3, m)
    A = J.reshape(len(cand), -1, len(est))
    H = np.einsum("qri,qrj->qij", A, A)
    return H, np.full(len(cand), A.shape[1], dtype=int)


def optimal_plan(
    model: RobotModel,
    candidates: np.ndarray,
    n: int,
    params: Sequence[int],
    *,
    sites: Sequence[str] | None = None,
    index: str = "det",
    rng: np.random.Generator | None = None,
    exchange_passes: int = 3,
) -> OptimalPlan:
    """Choose ``n`` of the candidate postures that maximize an observability index.

    The Jacobian rows of every candidate (three position rows per site) are
    computed once at the model's parameter values; the plan's Jacobian is
    then represented by the sum of the candidates' Gram matrices
    ``A_q^T A_q`` (m x m), so scoring a plan costs one small Cholesky
    factorization (``"det"``) or symmetric eigenvalue problem (the others),
    batched over all candidates at each step.

    1. Greedy forward selection: add the candidate that maximizes the index.
       While no candidate yet gives a plan of full rank, ``"min_sv"`` and
       ``"condition"`` are all zero and ``log det(Gs + 1e-6 I)`` of the
       column-scaled Gram matrix ``Gs`` is maximized instead; ``"det"`` is
       computed with a ``1e-12`` shift of ``Gs`` and needs no such switch.
    2. Exchange passes (DETMAX-like, after Mitchell 1974): for each chosen
       posture in turn, try every unchosen candidate in its place and keep
       the best swap when it raises the index (by more than a fraction
       :data:`IMPROVEMENT_RTOL`). A pass without any improvement ends the
       search; the index never decreases.

    Postures are distinct rows of ``candidates``.

    Parameters
    ----------
    model : RobotModel
        Model at whose values the Jacobian is taken (the nominal model);
        readings are ``model.readings_for(theta)``.
    candidates : array, shape (N_cand, n_joints)
        Candidate joint variables [rad] or [m].
    n : int
        Number of postures to choose, ``3 n n_sites >= len(params)``.
    params : sequence of int
        Indices (into ``model.parameters``) of the parameters to observe,
        e.g. an automatic base set (:func:`automatic_base_set`).
    sites : sequence of str, optional
        Sites measured at every posture (default: all sites of the model).
    index : {"min_sv", "det", "condition"}
        The index to maximize (:func:`observability_index`).
    rng : numpy.random.Generator, optional
        Shuffles the order in which each exchange pass visits the chosen
        postures; ``None`` visits them in order of selection.
    exchange_passes : int
        Maximum number of exchange passes (0: greedy selection only).

    Returns
    -------
    OptimalPlan
    """
    check_kind(index)
    cand = check_theta(model, candidates, "candidates")
    est = _check_params(model, params)
    names = site_names(model, sites)
    if rng is not None:
        check_rng(rng)
    if int(exchange_passes) != exchange_passes or exchange_passes < 0:
        raise ValueError(f"exchange_passes: expected a whole number >= 0, got {exchange_passes!r}")
    n_cand = len(cand)
    if int(n) != n or not 1 <= n <= n_cand:
        raise ValueError(f"n: expected a whole number of postures in 1..{n_cand}, got {n!r}")
    n = int(n)
    if 3 * len(names) * n < len(est):
        raise ValueError(
            f"n: {n} postures with {len(names)} site(s) give {3 * len(names) * n} position rows, "
            f"fewer than the {len(est)} parameters to observe"
        )
    H, rows = _candidate_grams(model, cand, est, names)

    chosen: list[int] = []
    free = np.ones(n_cand, bool)
    G = np.zeros(H.shape[1:])
    n_rows = 0
    for _ in range(n):
        trial = G[None] + H
        value = gram_index(trial, n_rows + rows, index)
        if np.any(free & (value > 0)):
            score = np.where(free, value, -np.inf)
        else:  # no full-rank plan yet: raise the rank first
            score = np.where(free, regularized_logdet(scaled_gram(trial), 1e-6), -np.inf)
        best = int(np.argmax(score))
        chosen.append(best)
        free[best] = False
        G = G + H[best]
        n_rows += rows[best]
    current = float(gram_index(G, n_rows, index))
    greedy = current
    history = [current]
    passes = swaps = 0
    for _ in range(int(exchange_passes)):
        passes += 1
        improved = False
        order = np.arange(n) if rng is None else rng.permutation(n)
        for pos in order:
            out = chosen[pos]
            G_minus = H[chosen].sum(axis=0) - H[out]
            r_minus = n_rows - rows[out]
            value = gram_index(G_minus[None] + H, r_minus + rows, index)
            score = np.where(free, value, -np.inf)
            best = int(np.argmax(score))
            if score[best] > current * (1.0 + IMPROVEMENT_RTOL) and score[best] > 0:
                free[out], free[best] = True, False
                chosen[pos] = best
                n_rows = r_minus + rows[best]
                current = float(score[best])
                history.append(current)
                swaps += 1
                improved = True
        if not improved:
            break
    theta = cand[chosen]
    final = plan_index(model, theta, est, sites=names, kind=index)
    return OptimalPlan(
        tuple(chosen),
        theta,
        index,
        final,
        greedy,
        tuple(history),
        passes,
        swaps,
        est,
        names,
    )
