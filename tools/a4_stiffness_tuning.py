"""The Table 3.1 stiffness tuning of the compliant A4: the least squares and its result.

The mathematics of the offline tuner (``tools/tune_a4_stiffness.py``, which
describes the method and writes the committed constants): the residuals and
the tuning here; the eigenproblem and the modal damping in
:mod:`a4_stiffness_problem`; the linear statics (sag, run IV deflection) in
:mod:`a4_stiffness_statics`. Their public names are importable from here too.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from a4_stiffness_design import A4_VIBRATION_DESIGN, JointDesign
from a4_stiffness_problem import TuningProblem, modal_strain_damping, tuning_problem
from a4_stiffness_statics import StaticTerms

from bench.dynamics import TABLE_3_1_HZ, ServoSettings
from bench.robot.compliance import CompliantJoint
from calib.kinematics.model import RobotModel

__all__ = [
    "MAX_DEFLECTION",
    "MAX_MODE_HZ",
    "MAX_SAG",
    "N_STARTS",
    "REGULARIZATION",
    "StaticTerms",
    "TuningProblem",
    "TuningResult",
    "modal_strain_damping",
    "residual_function",
    "round_significant",
    "tune_to_table_3_1",
    "tuning_problem",
]

#: Default limit of the gravity sag of a CRD ball at any static posture [m] (docs/a4-model.md).
MAX_SAG = 7.5e-3
#: Default limit of a CRD ball's displacement under run IV's 5 lbf at the modal posture [m].
MAX_DEFLECTION = 2.0e-3
#: Highest natural frequency allowed [Hz]: joint springs are explicit in MuJoCo's
#: ``implicitfast``, stable below ``1 / (pi h)`` = 637 Hz at 0.5 ms (docs/facts.md).
MAX_MODE_HZ = 450.0
#: Default number of least-squares starts, and residual evaluations per start.
N_STARTS = 1
MAX_NFEV = 400
#: Relative tolerances of the least squares (cost and step).
FTOL = 1e-6
#: Pull of each tuned stiffness towards its design value (:func:`residual_function`).
REGULARIZATION = 1.0


@dataclass(frozen=True, eq=False)
class TuningResult:
    """Output of :func:`tune_to_table_3_1`.

    Attributes
    ----------
    compliance : tuple of CompliantJoint
        Tuned stiffness and derived damping, 4 significant digits.
    freq_hz : array, shape (n,)
        Undamped natural frequencies of the tuned model (servos on, at the
        undeflected posture) [Hz], lowest first.
    target_hz : array, shape (n_targets,)
        The targets [Hz].
    dominance : array, shape (2,)
        Strain-energy share of the quill's lateral joint in mode 11 and of its
        longitudinal joint in mode 12 [-].
    sag : float
        Largest gravity sag of the model's sites over the static postures
        (linear, servo joints held, as in the static lab) [m].
    deflection : float
        Largest displacement of a model site under run IV's load at the modal
        posture (linear, servo joints held) [m].
    cost : float
        Final least-squares cost (frequency errors in units of 1 %).
    success : bool
        Every frequency within ``tolerance`` and every soft constraint met
        within 2 % (sag: 5 %).
    message : str
        The largest frequency error and the targets not met.
    nfev : int
        Residual evaluations over all starts.
    seconds : float
        Wall time [s].
    """

    compliance: tuple[CompliantJoint, ...]
    freq_hz: np.ndarray
    target_hz: np.ndarray
    dominance: np.ndarray
    sag: float
    deflection: float
    cost: float
    success: bool
    message: str
    nfev: int
    seconds: float


def round_significant(x: float, digits: int = 4) -> float:
    """``x`` rounded to ``digits`` significant digits (how the constants are committed).

    Parameters
    ----------
    x : float
        Any value.
    digits : int
        Significant digits.

    Returns
    -------
    float
    """
    return float(f"{x:.{digits - 1}e}")


def residual_function(
    problem: TuningProblem,
    max_sag: float,
    min_next_hz: float,
    min_dominance: float,
    max_deflection: float = np.inf,
    regularization: float = 0.0,
) -> Callable[[np.ndarray], np.ndarray]:
    """The least-squares residuals of :func:`tune_to_table_3_1`, in units of 1 %.

    Parameters
    ----------
    problem : TuningProblem
        The eigenproblem.
    max_sag : float
        Largest allowed gravity sag of a site at each static posture [m].
    min_next_hz : float
        Lowest allowed frequency of the first mode above the targets [Hz].
    min_dominance : float
        Smallest strain-energy share of the quill joints in their modes [-].
    max_deflection : float
        Largest allowed displacement of a site under run IV's load at the
        modal posture [m] (default: no limit).
    regularization : float
        Weight of ``log(k / k_design)`` of each tuned joint, in units of 1 %
        of frequency per unit of log-stiffness: with 16 joints and 12 targets
        the frequencies alone leave a family of solutions; the pull towards
        the design table makes the optimum unique (default 0: none).

    Returns
    -------
    callable
        ``residual(x)`` of the tuned log-stiffnesses ``x`` (n_tuned,): an
        array (n_targets + 4 + n_postures,) of the frequency errors
        ``log(f / target)``, the three modal constraints, the deflection's
        and each static posture's sag constraint, divided by 0.01, then the
        regularization terms (n_tuned,).
    """
    nt = len(problem.target_hz)
    x_design = np.log(problem.k_fixed[problem.tuned])

    def residual(x):
        f, strain, _, k = problem.analyse(x)
        sag, deflection = problem.static_response(k[problem.comp])
        dom = np.array([strain[problem.lat, nt - 2], strain[problem.lon, nt - 1]])
        constraints = [
            *np.maximum(0.0, min_dominance - dom),
            max(0.0, np.log(min_next_hz / f[nt])),
            max(0.0, np.log(f[-1] / MAX_MODE_HZ)),
            max(0.0, np.log(np.max(deflection[0]) / max_deflection)),
            *np.maximum(0.0, np.log(sag / max_sag)),
        ]
        errors = np.concatenate([np.log(f[:nt] / problem.target_hz), constraints]) / 0.01
        return np.concatenate([errors, regularization * (x - x_design)])

    return residual


def tune_to_table_3_1(
    model: RobotModel | None = None,
    *,
    design: tuple[JointDesign, ...] = A4_VIBRATION_DESIGN,
    servo: ServoSettings | None = None,
    theta: np.ndarray | None = None,
    target_hz: Sequence[float] = TABLE_3_1_HZ,
    max_sag: float = MAX_SAG,
    max_deflection: float = MAX_DEFLECTION,
    min_next_hz: float = 100.0,
    min_dominance: float = 0.6,
    tolerance: float = 0.05,
    bound_factor: float = 10.0,
    n_starts: int = N_STARTS,
    rng: np.random.Generator | None = None,
) -> TuningResult:
    """Tune the compliant joints' stiffness so that the modes match Table 3.1.

    Least squares (``scipy.optimize.least_squares``, within
    ``bound_factor`` of the design values) on the log-stiffness of the
    joints with ``tuned=True``. Residuals, all in units of 1 % (the
    constraints are soft):

    - ``log(f_i / target_i)`` for the first ``len(target_hz)`` undamped
      natural frequencies;
    - ``max(0, min_dominance - share)`` for the quill's lateral joint in the
      second-highest and its longitudinal joint in the highest target mode;
    - ``max(0, log(min_next_hz / f_next))`` for the next mode;
    - ``max(0, log(deflection / max_deflection))`` for the largest
      displacement of a site under run IV's load (5 lbf along world x at the
      CRD) at ``theta``;
    - ``max(0, log(sag_p / max_sag))`` for the gravity sag of the model's
      sites at ``theta`` and at each posture ``p`` of the static plan.

    Sag and deflection are the linear statics with the chain joints held,
    as in the static lab (:class:`StaticTerms`). The modes are those of
    ``M`` (``mj_fullM``) and ``K`` (springs, servo gains, gravity stiffness)
    at ``theta`` with the compliant joints
    undeflected (the sag changes them by < 0.1 %; :func:`tuning_problem`).
    Starts: the design stiffnesses, then ``n_starts - 1`` log-normal
    perturbations (sigma 0.7) drawn from ``rng``; the lowest cost wins (the
    default is one start: the design table holds the continuation's result,
    docs/a4-model.md). With the defaults the highest-mode limit is active, the
    sag (6.3 mm) and run IV deflection (0.72 mm) are inside their limits and the
    largest frequency error is 0.5 %. Damping: each of the target modes gets the strain-weighted
    mean of its joints' design damping ratios (modal strain energy method),
    the servos' damping included (:func:`modal_strain_damping`).

    Parameters
    ----------
    model : RobotModel, optional
        Default :func:`bench.robot.a4.a4_nominal`.
    design : tuple of JointDesign
        The compliant joints, their design stiffness and damping ratio.
    servo : ServoSettings, optional
        Servos on (default ``ServoSettings()``) or brakes.
    theta : array, shape (4,), optional
        Posture [rad, rad, m, rad]; default :func:`bench.dynamics.modal_posture`.
    target_hz : sequence of float
        Default Table 3.1 [Hz].
    max_sag : float
        Largest allowed gravity sag of a site at any static posture [m].
    max_deflection : float
        Largest allowed displacement of a site under run IV's load at
        ``theta`` [m].
    min_next_hz : float
        Lowest allowed frequency of the first mode above the targets [Hz].
    min_dominance : float
        Smallest strain-energy share of the quill joints in their modes [-].
    tolerance : float
        Largest relative frequency error counted as success [-].
    bound_factor : float
        Each tuned stiffness stays within its design value divided or
        multiplied by this factor.
    n_starts : int
        Number of least-squares starts.
    rng : numpy.random.Generator, optional
        Default ``np.random.default_rng(0)``.

    Returns
    -------
    TuningResult
        The tuned compliance (4 digits) and what it achieves.
    """
    from scipy.optimize import least_squares

    t_start = time.perf_counter()
    rng = np.random.default_rng(0) if rng is None else rng
    problem = tuning_problem(model, design=design, servo=servo, theta=theta, target_hz=target_hz)
    target, nt = problem.target_hz, len(problem.target_hz)
    residual = residual_function(
        problem, max_sag, min_next_hz, min_dominance, max_deflection, REGULARIZATION
    )
    tuned, comp, lat, lon = problem.tuned, problem.comp, problem.lat, problem.lon

    x_design = np.log(problem.k_fixed[tuned])
    lo, hi = x_design - np.log(bound_factor), x_design + np.log(bound_factor)
    best, nfev = None, 0
    for i in range(n_starts):
        x0 = x_design if i == 0 else x_design + rng.normal(0.0, 0.7, len(tuned))
        x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        sol = least_squares(
            residual, x0, bounds=(lo, hi), method="trf", max_nfev=MAX_NFEV, ftol=FTOL, xtol=FTOL
        )
        nfev += sol.nfev
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None, "n_starts must be >= 1"
    f, strain, sag, k = problem.analyse(best.x)
    deflection = float(np.max(problem.static_response(k[comp])[1][0]))
    k_comp = np.array([round_significant(k[e]) for e in comp])
    c_comp = modal_strain_damping(problem, k_comp)
    tuned_joints = tuple(
        CompliantJoint(j.slot, j.kind, j.axis, float(kj), round_significant(cj))
        for j, kj, cj in zip(design, k_comp, c_comp, strict=True)
    )
    dominance = np.array([strain[lat, nt - 2], strain[lon, nt - 1]])
    err = np.max(np.abs(f[:nt] / target - 1))
    met = {
        f"frequencies within {100 * tolerance:g} %": err <= tolerance,
        "quill dominance": bool(np.all(dominance >= min_dominance - 0.02)),
        f"next mode above {min_next_hz:g} Hz": bool(f[nt] >= 0.98 * min_next_hz),
        f"sag below {1e3 * max_sag:g} mm": bool(sag <= 1.05 * max_sag),
        f"run IV deflection below {1e3 * max_deflection:g} mm": bool(
            deflection <= 1.05 * max_deflection
        ),
    }
    success = all(met.values())
    failed = [k for k, v in met.items() if not v]
    message = f"largest frequency error {100 * err:.2f} %; " + (
        "all targets met" if success else "not met: " + ", ".join(failed)
    )
    return TuningResult(
        tuned_joints,
        f,
        target,
        dominance,
        float(sag),
        deflection,
        float(best.cost),
        success,
        message,
        int(nfev),
        time.perf_counter() - t_start,
    )
