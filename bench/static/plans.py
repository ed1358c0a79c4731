"""Posture plans: the thesis' 36 A4 postures, uniform plans, and observability-optimal plans.

The thesis chose its 36 calibration postures by hand (Appendix B) so that
every joint moves through a wide range. The later calibration literature
chooses postures that maximize an *observability index* of the identification
Jacobian ``[X]`` (eq. 2.11): the larger the singular values of the
column-scaled Jacobian, the less the measurement noise is amplified into
the estimates. This module provides

- :func:`thesis_plan` and :func:`uniform_plan` (reference plans);
- :func:`observability_index` (three classical indices) and
  :func:`plan_index` (the index of a plan for a model and a parameter set);
- :func:`optimal_plan`: greedy forward selection from a candidate set
  followed by DETMAX-like exchange passes;
- :func:`compare_plans`: identify from simulated measurements on each plan
  and score the calibrated model on held-out postures against the truth.

Jacobian rows are site *positions* (three rows per site and posture), the
measurements of the thesis' CMA; the Jacobian of the predictions does not
depend on the measured values, so a plan can be scored before any
measurement is taken.

Every random draw comes from a ``np.random.Generator`` passed in.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from bench.robot.a4 import A4_JOINT_LIMITS, A4_LIMITS_UNITS, a4_posture_plan
from bench.static.synthetic import measure_sites, readings_for_postures
from calib.kinematics.chain import chain_frames
from calib.kinematics.model import RobotModel
from calib.static.identify import identify
from calib.static.measurements import MeasurementSet
from calib.static.residuals import Problem
from calib.static.results import position_errors

__all__ = [
    "INDEX_KINDS",
    "OptimalPlan",
    "PlanScore",
    "a4_limits",
    "automatic_base_set",
    "compare_plans",
    "observability_index",
    "optimal_plan",
    "plan_index",
    "plan_jacobian",
    "thesis_plan",
    "uniform_plan",
]

#: the observability indices :func:`observability_index` knows
INDEX_KINDS = ("min_sv", "det", "condition")
#: scaled singular values at or below this fraction of the largest count as zero
#: (the rank threshold of :func:`calib.static.identify.identify`)
RANK_RTOL = 1e-8
#: an exchange is kept only when it raises the index by more than this fraction
IMPROVEMENT_RTOL = 1e-9

_UNIT_SI = {"deg": np.pi / 180.0, "rad": 1.0, "in": 0.0254, "m": 1.0, "mm": 1e-3}


# -- reference plans ---------------------------------------------------------------------


def a4_limits() -> np.ndarray:
    """Travel of the A4's joint variables in SI, shape (4, 2): [rad, rad, m, rad].

    :data:`bench.robot.a4.A4_JOINT_LIMITS` (deg, deg, in, deg) converted.
    """
    f = np.array([_UNIT_SI[u] for u in A4_LIMITS_UNITS])
    return A4_JOINT_LIMITS * f[:, None]


def thesis_plan() -> np.ndarray:
    """The 36 calibration postures of the GE A4 (cf. thesis Appendix B).

    Returns
    -------
    array, shape (36, 4)
        Joint variables ``theta`` [rad, rad, m, rad]; see
        :func:`bench.robot.a4.a4_posture_plan`.
    """
    return a4_posture_plan()


def _check_limits(limits) -> np.ndarray:
    lim = np.asarray(limits, dtype=float)
    if lim.ndim != 2 or lim.shape[1] != 2 or lim.shape[0] < 1:
        raise ValueError(f"limits: expected shape (n_joints, 2), got {lim.shape}")
    if not np.all(np.isfinite(lim)):
        raise ValueError("limits: values must be finite")
    bad = np.flatnonzero(lim[:, 1] <= lim[:, 0])
    if bad.size:
        j = int(bad[0])
        raise ValueError(
            f"limits: joint {j + 1} has lower limit {lim[j, 0]:g} >= upper limit {lim[j, 1]:g}"
        )
    return lim


def _check_rng(rng) -> None:
    if not isinstance(rng, np.random.Generator):
        raise ValueError(
            f"rng: expected a numpy.random.Generator (np.random.default_rng(seed)), "
            f"got {type(rng).__name__}"
        )


def uniform_plan(rng: np.random.Generator, n: int, limits: np.ndarray) -> np.ndarray:
    """Postures drawn uniformly in joint space.

    Parameters
    ----------
    rng : numpy.random.Generator
    n : int
        Number of postures, >= 1.
    limits : array, shape (n_joints, 2)
        Lower and upper travel of each joint variable [rad] or [m].

    Returns
    -------
    array, shape (n, n_joints)
        Joint variables ``theta`` [rad] or [m], each inside its limits.
    """
    _check_rng(rng)
    lim = _check_limits(limits)
    if int(n) != n or n < 1:
        raise ValueError(f"n: expected a whole number of postures >= 1, got {n!r}")
    lo, hi = lim[:, 0], lim[:, 1]
    return lo + (hi - lo) * rng.random((int(n), len(lim)))


# -- observability indices --------------------------------------------------------------


def _check_kind(kind: str) -> None:
    if kind not in INDEX_KINDS:
        raise ValueError(f"index kind: expected one of {', '.join(INDEX_KINDS)}, got {kind!r}")


def _index_from_singular_values(s: np.ndarray, rows, kind: str) -> np.ndarray:
    """Index from singular values ``s`` (..., m) (any order) of a column-scaled Jacobian."""
    s = np.asarray(s, dtype=float)
    s_min, s_max = s.min(axis=-1), s.max(axis=-1)
    if kind == "min_sv":
        return s_min
    if kind == "condition":
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(s_max > 0, s_min / np.where(s_max > 0, s_max, 1.0), 0.0)
    # det: geometric mean of the singular values per square root of the row count
    with np.errstate(divide="ignore"):
        log_mean = np.mean(np.log(np.where(s > 0, s, 1.0)), axis=-1)
    return np.where(s_min > 0, np.exp(log_mean) / np.sqrt(rows), 0.0)


def observability_index(X: np.ndarray, kind: str = "det") -> float:
    """Observability index of an identification Jacobian.

    The columns of ``X`` are first scaled to unit Euclidean norm (as in
    :mod:`calib.static.identifiability`), so the index does not depend on the
    parameters' units; a zero column makes every index 0. With ``s_1 >= ...
    >= s_m`` the singular values of the scaled ``X`` (``s_i = 0`` for
    ``i > rows``):

    - ``"min_sv"``: ``s_m``, the smallest singular value (index O3 of Sun &
      Hollerbach's numbering; Nahvi, Hollerbach & Hayward, "Calibration of a
      parallel robot using multiple kinematic closed loops", ICRA 1994). It
      bounds the worst-case amplification of measurement noise into the
      parameter estimates.
    - ``"det"``: ``(s_1 s_2 ... s_m)^(1/m) / sqrt(rows)`` (O1; Borm & Menq,
      "Determination of optimal measurement configurations for robot
      calibration based on observability measure", IJRR 10(1), 1991), the
      geometric mean of the singular values, i.e. ``det(Xs^T Xs)^(1/(2m))``
      (D-optimality) per root of the number of rows. Borm & Menq divide by
      the root of the number of measurement *configurations*; for a fixed
      number of rows per posture the two differ by a constant factor.
    - ``"condition"``: ``s_m / s_1``, the inverse condition number (O2;
      Driels & Pathre, "Significance of observation strategy on the design
      of robot calibration experiments", J. Robotic Systems 7(2), 1990).

    Larger is better for all three.

    Parameters
    ----------
    X : array, shape (rows, m)
        Jacobian of the measured quantities with respect to the ``m``
        estimated parameters (any units).
    kind : {"min_sv", "det", "condition"}

    Returns
    -------
    float
        The index (dimensionless).
    """
    _check_kind(kind)
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[0] < 1 or X.shape[1] < 1:
        raise ValueError(f"X: expected a non-empty 2-D Jacobian (rows, params), got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError("X: values must be finite")
    rows, m = X.shape
    norms = np.linalg.norm(X, axis=0)
    if np.any(norms == 0):
        return 0.0
    s = np.zeros(m)
    sv = np.linalg.svd(X / norms, compute_uv=False)
    s[: len(sv)] = sv
    return float(_index_from_singular_values(s, rows, kind))


def _scaled_gram(G: np.ndarray) -> np.ndarray:
    """``D^-1 G D^-1`` with ``D = sqrt(diag(G))`` (zero columns stay zero), shape of ``G``.

    Its eigenvalues are the squared singular values of the column-scaled ``X``
    when ``G = X^T X``.
    """
    d = np.sqrt(np.clip(np.einsum("...ii->...i", G), 0.0, None))
    d = np.where(d > 0, d, 1.0)
    return G / (d[..., :, None] * d[..., None, :])


def _regularized_logdet(Gs: np.ndarray, delta: float) -> np.ndarray:
    """``log det(Gs + delta I)`` by batched Cholesky, shape ``Gs.shape[:-2]``."""
    L = np.linalg.cholesky(Gs + delta * np.eye(Gs.shape[-1]))
    return 2.0 * np.sum(np.log(np.einsum("...ii->...i", L)), axis=-1)


def _gram_index(G: np.ndarray, rows, kind: str) -> np.ndarray:
    """Index of stacked Gram matrices ``G = X^T X`` (..., m, m); 0 where rank-deficient.

    ``"det"`` uses ``log det(Gs + 1e-12 I)`` (Cholesky, ten times cheaper
    than an eigenvalue decomposition); the tiny shift changes the index of a
    full-rank plan negligibly and ranks rank-deficient plans by their
    nonzero singular values, which guides the greedy start.
    """
    Gs = _scaled_gram(G)
    m = Gs.shape[-1]
    if kind == "det":
        logdet = _regularized_logdet(Gs, 1e-12)
        return np.exp(logdet / (2 * m)) / np.sqrt(rows)
    s = np.sqrt(np.clip(np.linalg.eigvalsh(Gs), 0.0, None))  # ascending
    full = s[..., 0] > RANK_RTOL * s[..., -1]
    return np.where(full, _index_from_singular_values(s, rows, kind), 0.0)


# -- Jacobians of plans -----------------------------------------------------------------


def _site_names(model: RobotModel, sites: Sequence[str] | None) -> tuple[str, ...]:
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


def _check_theta(model: RobotModel, theta, what: str) -> np.ndarray:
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


def _prediction_data(model: RobotModel, theta: np.ndarray, sites: tuple[str, ...]):
    """A MeasurementSet holding the model's own predicted site positions."""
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


def _problem(model, theta, params, sites) -> Problem:
    data = _prediction_data(model, theta, sites)
    return Problem(model, data, params, use_attitude=False)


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
        Rows in the model file's length unit per SI parameter unit, posture-major.
    """
    th = _check_theta(model, theta, "theta")
    est = _check_params(model, params)
    prob = _problem(model, th, est, _site_names(model, sites))
    return prob.jacobian(prob.initial())


def plan_index(
    model: RobotModel,
    theta: np.ndarray,
    params: Sequence[int],
    *,
    sites: Sequence[str] | None = None,
    kind: str = "det",
) -> float:
    """Observability index (:func:`observability_index`) of a plan.

    Parameters are those of :func:`plan_jacobian`; ``kind`` selects the index.
    """
    _check_kind(kind)
    return observability_index(plan_jacobian(model, theta, params, sites=sites), kind)


def automatic_base_set(
    model: RobotModel, theta: np.ndarray, *, sites: Sequence[str] | None = None
) -> tuple[int, ...]:
    """The base set :func:`calib.static.identify.identify` would choose on this plan.

    Identification with ``params=None`` on noise-free position data of the
    model itself: the automatic selection (rank of the column-scaled
    Jacobian, QR with column pivoting) at the model's values.

    Returns
    -------
    tuple of int
        Parameter indices, sorted.
    """
    th = _check_theta(model, theta, "theta")
    data = _prediction_data(model, th, _site_names(model, sites))
    return identify(model, data, max_iter=1).estimated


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


def _candidate_grams(prob: Problem, n_cand: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-posture Gram matrices ``A_q^T A_q`` (N, m, m) and row counts (N,)."""
    X = prob.jacobian(prob.initial())
    _labels, point_posture, _V = prob.data.postures()
    row_posture = point_posture[prob.rows.point]
    H = np.zeros((n_cand, X.shape[1], X.shape[1]))
    np.add.at(H, row_posture, X[:, :, None] * X[:, None, :])
    return H, np.bincount(row_posture, minlength=n_cand)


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
    _check_kind(index)
    cand = _check_theta(model, candidates, "candidates")
    est = _check_params(model, params)
    names = _site_names(model, sites)
    if rng is not None:
        _check_rng(rng)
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
    H, rows = _candidate_grams(_problem(model, cand, est, names), n_cand)

    chosen: list[int] = []
    free = np.ones(n_cand, bool)
    G = np.zeros(H.shape[1:])
    n_rows = 0
    for _ in range(n):
        trial = G[None] + H
        value = _gram_index(trial, n_rows + rows, index)
        if np.any(free & (value > 0)):
            score = np.where(free, value, -np.inf)
        else:  # no full-rank plan yet: raise the rank first
            score = np.where(free, _regularized_logdet(_scaled_gram(trial), 1e-6), -np.inf)
        best = int(np.argmax(score))
        chosen.append(best)
        free[best] = False
        G = G + H[best]
        n_rows += rows[best]
    current = float(_gram_index(G, n_rows, index))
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
            value = _gram_index(G_minus[None] + H, r_minus + rows, index)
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


# -- held-out comparison ----------------------------------------------------------------


@dataclass(frozen=True)
class PlanScore:
    """How well a plan calibrates: identification on it, scored on held-out postures.

    Attributes
    ----------
    name : str
    n_postures : int
    index_kind : str
    index : float
        Observability index of the plan for the estimated parameters, at
        the nominal values.
    n_estimated : int
        Parameters estimated (the automatic base set unless given).
    holdout_rms : float
        Mean over repeats of the RMS distance [m] between the calibrated
        model's predicted site positions and the true (noise-free) ones at
        the held-out postures.
    holdout_rms_each : tuple of float
        The RMS [m] of each repeat.
    holdout_rms_nominal : float
        The same RMS [m] for the nominal (uncalibrated) model.
    fit_sigma : float
        Mean over repeats of the fit's ``sigma_r`` (eq. 2.12, position rows) [m].
    converged : bool
        Whether every repeat converged.
    iterations : tuple of int
        Marquardt iterations of each repeat.
    """

    name: str
    n_postures: int
    index_kind: str
    index: float
    n_estimated: int
    holdout_rms: float
    holdout_rms_each: tuple[float, ...]
    holdout_rms_nominal: float
    fit_sigma: float
    converged: bool
    iterations: tuple[int, ...]


def compare_plans(
    truth: RobotModel,
    nominal: RobotModel,
    plans: Mapping[str, np.ndarray],
    rng: np.random.Generator,
    *,
    noise: float,
    holdout_theta: np.ndarray,
    params: str | Sequence[int] | None = None,
    repeats: int = 2,
    index: str = "det",
    sites: Sequence[str] | None = None,
) -> dict[str, PlanScore]:
    """Calibrate on each plan with simulated measurements; score on held-out postures.

    For every plan and repeat: encoder readings at the plan's joint variables
    (:func:`bench.static.synthetic.readings_for_postures` with the true transducers),
    site positions measured with Gaussian noise
    (:func:`bench.static.synthetic.measure_sites`), identification from the nominal
    model (:func:`calib.static.identify.identify`), and the RMS position error of
    the calibrated model against the noise-free truth at ``holdout_theta``
    (:func:`calib.static.results.position_errors`).

    Each repeat draws its noise from its own generator, seeded from ``rng``;
    a plan's repeats are independent, and the same repeat uses the same
    seed for every plan (common random numbers).

    Parameters
    ----------
    truth : RobotModel
        The true robot that produces the measurements.
    nominal : RobotModel
        Initial estimates of the identification (same structure as ``truth``).
    plans : mapping of str to array, shape (N_plan, n_joints)
        Joint variables [rad] or [m] of each plan, by name.
    rng : numpy.random.Generator
    noise : float
        Standard deviation of each measured coordinate [m], >= 0.
    holdout_theta : array, shape (N_hold, n_joints)
        Held-out joint variables [rad] or [m].
    params : str or sequence of int, optional
        Parameters to estimate (as :func:`calib.static.identify.identify`);
        ``None`` uses its automatic base set.
    repeats : int
        Noise seeds per plan, >= 1.
    index : {"min_sv", "det", "condition"}
        The observability index reported.
    sites : sequence of str, optional
        Sites measured (default: all sites of the model).

    Returns
    -------
    dict of str to PlanScore
        In the order of ``plans``.
    """
    _check_rng(rng)
    _check_kind(index)
    if truth.n_joints != nominal.n_joints or truth.joints != nominal.joints:
        raise ValueError(
            f"truth ({truth.joints}) and nominal ({nominal.joints}) must have the same joints"
        )
    if not np.isfinite(noise) or noise < 0:
        raise ValueError(f"noise: expected a standard deviation >= 0 [m], got {noise!r}")
    if int(repeats) != repeats or repeats < 1:
        raise ValueError(f"repeats: expected a whole number >= 1, got {repeats!r}")
    if not plans:
        raise ValueError("plans: give at least one plan")
    names = _site_names(nominal, sites)
    hold = _check_theta(truth, holdout_theta, "holdout_theta")
    held = measure_sites(
        truth,
        readings_for_postures(truth, hold),
        np.random.default_rng(0),
        noise=0.0,
        sites=names,
    )
    rms_nominal = float(np.sqrt(np.mean(position_errors(nominal, held) ** 2)))
    seeds = rng.integers(0, 2**63 - 1, size=int(repeats))
    L = nominal.length_factor
    out: dict[str, PlanScore] = {}
    for name, theta in plans.items():
        th = _check_theta(truth, theta, f"plan {name!r}")
        V = readings_for_postures(truth, th)
        rms, sigma, its, conv = [], [], [], []
        estimated: tuple[int, ...] = ()
        for seed in seeds:
            data = measure_sites(truth, V, np.random.default_rng(seed), noise=noise, sites=names)
            res = identify(nominal, data, params=params)
            estimated = res.estimated
            rms.append(float(np.sqrt(np.mean(position_errors(res.model, held) ** 2))))
            sigma.append(res.statistics.sigma_r * L)
            its.append(len(res.iterations) - 1)
            conv.append(res.converged)
        out[name] = PlanScore(
            name=name,
            n_postures=len(th),
            index_kind=index,
            index=plan_index(nominal, th, estimated, sites=names, kind=index),
            n_estimated=len(estimated),
            holdout_rms=float(np.mean(rms)),
            holdout_rms_each=tuple(rms),
            holdout_rms_nominal=rms_nominal,
            fit_sigma=float(np.mean(sigma)),
            converged=all(conv),
            iterations=tuple(its),
        )
    return out
