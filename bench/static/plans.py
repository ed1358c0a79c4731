"""Posture plans of the bench: the thesis' 36 A4 postures, uniform plans, held-out comparison.

The thesis chose its 36 calibration postures by hand (Appendix B) so that
every joint moves through a wide range. Observability indices and
observability-optimal plans need no simulator and live in
:mod:`calib.static.observability`; this module provides

- :func:`thesis_plan`, :func:`a4_limits` and :func:`uniform_plan` (reference plans);
- :func:`compare_plans`: identify from simulated measurements on each plan
  and score the calibrated model on held-out postures against the truth.

Every random draw comes from a ``np.random.Generator`` passed in.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from bench.robot.a4 import A4_JOINT_LIMITS, A4_LIMITS_UNITS, a4_posture_plan
from bench.static.synthetic import measure_sites, readings_for_postures
from calib.kinematics.model import RobotModel
from calib.static.identify import identify
from calib.static.observability import check_kind
from calib.static.plan_design import (
    check_rng,
    check_theta,
    plan_index,
    site_names,
)
from calib.static.results import position_errors
from calib.units import ANGLE_UNITS, LENGTH_UNITS

__all__ = [
    "PlanScore",
    "a4_limits",
    "compare_plans",
    "thesis_plan",
    "uniform_plan",
]

# -- reference plans ---------------------------------------------------------------------


def a4_limits() -> np.ndarray:
    """Travel of the A4's joint variables in SI, shape (4, 2): [rad, rad, m, rad].

    :data:`bench.robot.a4.A4_JOINT_LIMITS` (deg, deg, in, deg) converted.
    """
    units = {**LENGTH_UNITS, **ANGLE_UNITS}
    f = np.array([units[u] for u in A4_LIMITS_UNITS])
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
    check_rng(rng)
    lim = _check_limits(limits)
    if int(n) != n or n < 1:
        raise ValueError(f"n: expected a whole number of postures >= 1, got {n!r}")
    lo, hi = lim[:, 0], lim[:, 1]
    return lo + (hi - lo) * rng.random((int(n), len(lim)))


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
    check_rng(rng)
    check_kind(index)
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
    names = site_names(nominal, sites)
    hold = check_theta(truth, holdout_theta, "holdout_theta")
    held = measure_sites(
        truth,
        readings_for_postures(truth, hold),
        np.random.default_rng(0),
        noise=0.0,
        sites=names,
    )
    rms_nominal = float(np.sqrt(np.mean(position_errors(nominal, held) ** 2)))
    seeds = rng.integers(0, 2**63 - 1, size=int(repeats))
    out: dict[str, PlanScore] = {}
    for name, theta in plans.items():
        th = check_theta(truth, theta, f"plan {name!r}")
        V = readings_for_postures(truth, th)
        rms, sigma, its, conv = [], [], [], []
        estimated: tuple[int, ...] = ()
        for seed in seeds:
            data = measure_sites(truth, V, np.random.default_rng(seed), noise=noise, sites=names)
            res = identify(nominal, data, params=params)
            estimated = res.estimated
            rms.append(float(np.sqrt(np.mean(position_errors(res.model, held) ** 2))))
            sigma.append(res.statistics.sigma_r)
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
