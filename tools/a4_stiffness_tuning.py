"""The Table 3.1 stiffness tuning of the compliant A4: eigenproblem, least squares, damping.

The mathematics of the offline tuner (``tools/tune_a4_stiffness.py``, which
describes the method and writes the committed constants).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import scipy.linalg
from a4_stiffness_design import A4_VIBRATION_DESIGN, JointDesign

from bench.dynamics import (
    QUILL_LATERAL,
    QUILL_LONGITUDINAL,
    TABLE_3_1_HZ,
    ServoSettings,
    bias_jacobians,
    compliant_spec,
    elastic_elements,
    modal_posture,
)
from bench.robot.a4 import a4_nominal, a4_posture_plan
from bench.robot.compliance import CompliantJoint
from bench.robot.mjcf import qpos_from_theta
from bench.static.experiments import DEFAULT_LOAD
from calib.kinematics.model import RobotModel

__all__ = [
    "MAX_DEFLECTION",
    "MAX_MODE_HZ",
    "MAX_SAG",
    "N_STARTS",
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


@dataclass(frozen=True, eq=False)
class StaticTerms:
    """The linear statics of one posture with the servo joints held (the static lab's case).

    With the compliant coordinates ``q_c`` free and the chain joints held,
    ``(diag(k) + Kb) q_c = gravity + jac_load^T force`` (first order in
    ``q_c``; :func:`bench.robot.statics.static_equilibrium` solves the same
    balance to convergence).

    Attributes
    ----------
    theta : array, shape (4,)
        Posture [rad, rad, m, rad].
    gravity : array, shape (n_design,)
        Gravity's generalized force on the compliant coordinates [N] or [N m].
    Kb : array, shape (n_design, n_design)
        Symmetrized gravity stiffness of the compliant coordinates [N/m, N m/rad ...].
    jac_load : array, shape (3, n_design)
        Translational Jacobian of the load point (the ``ee`` body's origin).
    jac_sites : array, shape (n_sites, 3, n_design)
        Translational Jacobians of the model's sites.
    """

    theta: np.ndarray
    gravity: np.ndarray
    Kb: np.ndarray
    jac_load: np.ndarray
    jac_sites: np.ndarray


@dataclass(frozen=True, eq=False)
class TuningProblem:
    """The undamped eigenproblem of the tuning, set up once.

    ``M`` (``mj_fullM``) and ``K`` (springs, servo gains, gravity stiffness)
    at ``theta`` with the compliant joints undeflected; only the springs'
    diagonal entries change with the stiffnesses.

    Attributes
    ----------
    design : tuple of JointDesign
        The compliant joints, in order.
    target_hz : array, shape (n_targets,)
        Target frequencies [Hz].
    mj_model : mujoco.MjModel
        The compliant model with the design stiffnesses.
    M : array, shape (nv, nv)
        Mass matrix [kg, kg m^2 ...].
    Kb : array, shape (nv, nv)
        Symmetrized gravity stiffness [N/m, N m/rad ...].
    gravity : array, shape (nv,)
        Gravity's generalized force ``-qfrc_bias`` [N] or [N m].
    elements : list of ElasticElement
        :func:`bench.dynamics.elastic_elements` of the model.
    dof : array of int, shape (n_elements,)
        The dof each element acts on.
    k_fixed : array, shape (n_elements,)
        Element stiffnesses of the design [N/m, N m/rad].
    comp : array of int, shape (n_design,)
        Element index of each design joint.
    tuned : array of int, shape (n_tuned,)
        Element index of each tuned joint.
    lat, lon : int
        Element index of :data:`~bench.dynamics.QUILL_LATERAL` and
        :data:`~bench.dynamics.QUILL_LONGITUDINAL`.
    jac : list of array, shape (3, nv)
        Translational Jacobian of each model site [m per unit coordinate].
    statics : tuple of StaticTerms
        The static postures: the modal posture first, then the static plan.
    load : array, shape (3,)
        Run IV's force at the ``ee`` body's origin, world frame [N].
    """

    design: tuple[JointDesign, ...]
    target_hz: np.ndarray
    mj_model: mujoco.MjModel
    M: np.ndarray
    Kb: np.ndarray
    gravity: np.ndarray
    elements: list
    dof: np.ndarray
    k_fixed: np.ndarray
    comp: np.ndarray
    tuned: np.ndarray
    lat: int
    lon: int
    jac: list
    statics: tuple[StaticTerms, ...]
    load: np.ndarray

    def analyse(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """Modes and sag with the tuned joints at log-stiffness ``x``.

        Parameters
        ----------
        x : array, shape (n_tuned,)
            ``log`` of the tuned joints' stiffness [log N/m, log N m/rad].

        Returns
        -------
        f : array, shape (nv,)
            Undamped natural frequencies [Hz], lowest first.
        strain : array, shape (n_elements, nv)
            Strain-energy share of each element in each mode [-].
        sag : float
            Largest linear gravity sag of a model site over :attr:`statics` [m].
        k : array, shape (n_elements,)
            Element stiffnesses [N/m, N m/rad].
        """
        k = self.k_fixed.copy()
        k[self.tuned] = np.exp(x)
        K = self.Kb.copy()
        K[self.dof, self.dof] += k
        w2, V = scipy.linalg.eigh(K, self.M)
        f = np.sqrt(np.abs(w2)) / (2 * np.pi)
        strain = k[:, None] * V[self.dof] ** 2
        strain /= strain.sum(axis=0, keepdims=True)
        sag, _ = self.static_response(k[self.comp])
        return f, strain, float(np.max(sag)), k

    def static_response(self, k_comp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gravity sag and run IV load deflection of the sites at every static posture.

        Parameters
        ----------
        k_comp : array, shape (n_design,)
            Stiffness of each design joint [N/m, N m/rad].

        Returns
        -------
        sag : array, shape (n_postures,)
            Largest gravity displacement of a site at each posture [m].
        deflection : array, shape (n_postures, n_sites)
            Displacement of each site by :attr:`load` at each posture [m].
        """
        sag, load = [], []
        for t in self.statics:
            A = np.diag(k_comp) + t.Kb
            dq = np.linalg.solve(A, np.column_stack([t.gravity, t.jac_load.T @ self.load]))
            sag.append(np.max(np.linalg.norm(t.jac_sites @ dq[:, 0], axis=1)))
            load.append(np.linalg.norm(t.jac_sites @ dq[:, 1], axis=1))
        return np.array(sag), np.array(load)

    def x_of(self, compliance: Sequence[CompliantJoint]) -> np.ndarray:
        """Log-stiffness of the tuned joints of ``compliance`` (same joints as the design).

        Parameters
        ----------
        compliance : sequence of CompliantJoint
            In the order of :attr:`design`.

        Returns
        -------
        array, shape (n_tuned,)
        """
        names = [j.name for j in self.design]
        if [c.name for c in compliance] != names:
            raise ValueError("compliance: expected the design's joints, in its order")
        pairs = zip(compliance, self.design, strict=True)
        return np.log([c.stiffness for c, j in pairs if j.tuned])


def tuning_problem(
    model: RobotModel | None = None,
    *,
    design: tuple[JointDesign, ...] = A4_VIBRATION_DESIGN,
    servo: ServoSettings | None = None,
    theta: np.ndarray | None = None,
    target_hz: Sequence[float] = TABLE_3_1_HZ,
    static_postures: np.ndarray | None = None,
    load: np.ndarray | None = None,
) -> TuningProblem:
    """Set up the eigenproblem and the statics of :func:`tune_to_table_3_1`.

    Parameters
    ----------
    model : RobotModel, optional
        Default :func:`bench.robot.a4.a4_nominal`.
    design : tuple of JointDesign
        The compliant joints and their design stiffness.
    servo : ServoSettings, optional
        Servos on (default ``ServoSettings()``) or brakes.
    theta : array, shape (4,), optional
        Posture [rad, rad, m, rad]; default :func:`bench.dynamics.modal_posture`.
    target_hz : sequence of float
        Target frequencies [Hz]; default Table 3.1.
    static_postures : array, shape (m, 4), optional
        Postures of the static constraints besides ``theta`` (which comes
        first); default the static plan :func:`bench.robot.a4.a4_posture_plan`.
    load : array, shape (3,), optional
        External force at the ``ee`` body's origin [N]; default run IV's
        (:data:`bench.static.experiments.DEFAULT_LOAD`, 5 lbf along world x).

    Returns
    -------
    TuningProblem
    """
    model = a4_nominal() if model is None else model
    servo = ServoSettings() if servo is None else servo
    theta = modal_posture() if theta is None else np.asarray(theta, dtype=float)
    target = np.asarray(target_hz, dtype=float)
    start = tuple(CompliantJoint(j.slot, j.kind, j.axis, j.stiffness) for j in design)
    mj_model = compliant_spec(model, start, servo, (), ()).compile()
    d = mujoco.MjData(mj_model)
    qpos = qpos_from_theta(mj_model, theta)
    d.qpos[:] = qpos
    mujoco.mj_forward(mj_model, d)
    M = np.zeros((mj_model.nv, mj_model.nv))
    mujoco.mj_fullM(mj_model, d, M)
    Kb, _ = bias_jacobians(mj_model, qpos, np.zeros(mj_model.nu), 1e-6)
    Kb = 0.5 * (Kb + Kb.T)
    gravity = -d.qfrc_bias.copy()
    elements = elastic_elements(mj_model, d)
    names = [e[0] for e in elements]
    dof = np.array([int(np.argmax(np.abs(e[2]))) for e in elements])
    k_fixed = np.array([e[3] for e in elements])
    comp = np.array([names.index(j.name) for j in design])
    tuned = np.array([names.index(j.name) for j in design if j.tuned])
    lat, lon = names.index(QUILL_LATERAL), names.index(QUILL_LONGITUDINAL)
    jac = []
    for s in model.sites:
        jp = np.zeros((3, mj_model.nv))
        sid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, s.name)
        mujoco.mj_jacSite(mj_model, d, jp, None, sid)
        jac.append(jp)
    postures = a4_posture_plan() if static_postures is None else np.asarray(static_postures)
    statics = tuple(
        _static_terms(mj_model, model, th, dof[comp]) for th in np.vstack([theta, postures])
    )
    force = np.asarray(DEFAULT_LOAD.force if load is None else load, dtype=float)
    return TuningProblem(
        design,
        target,
        mj_model,
        M,
        Kb,
        gravity,
        elements,
        dof,
        k_fixed,
        comp,
        tuned,
        lat,
        lon,
        jac,
        statics,
        force,
    )


def _static_terms(
    mj_model: mujoco.MjModel, model: RobotModel, theta: np.ndarray, cdof: np.ndarray, eps=1e-6
) -> StaticTerms:
    """:class:`StaticTerms` of one posture (compliant coordinates undeflected)."""
    d = mujoco.MjData(mj_model)
    q = qpos_from_theta(mj_model, theta)
    cols = []
    for k in cdof:
        pair = []
        for h in (eps, -eps):
            d.qpos[:] = q
            d.qpos[k] += h  # hinge and slide joints: qpos and qvel share the layout
            mujoco.mj_forward(mj_model, d)
            pair.append(d.qfrc_bias[cdof].copy())
        cols.append((pair[0] - pair[1]) / (2 * eps))
    Kb = np.array(cols).T
    d.qpos[:] = q
    mujoco.mj_forward(mj_model, d)
    ee = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "ee")
    jl = np.zeros((3, mj_model.nv))
    mujoco.mj_jacBody(mj_model, d, jl, None, ee)
    js = []
    for s in model.sites:
        jp = np.zeros((3, mj_model.nv))
        sid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, s.name)
        mujoco.mj_jacSite(mj_model, d, jp, None, sid)
        js.append(jp[:, cdof])
    return StaticTerms(
        np.asarray(theta, float),
        -d.qfrc_bias[cdof].copy(),
        0.5 * (Kb + Kb.T),
        jl[:, cdof],
        np.array(js),
    )


def modal_strain_damping(problem: TuningProblem, k_comp: np.ndarray) -> np.ndarray:
    """Joint dampers that give each mode the strain-weighted mean of its joints' design ratios.

    Modal strain energy method, inverted: with mass-normalized undamped modes
    ``phi_i``, ``zeta_i = phi_i^T C phi_i / (2 omega_i)``; the target of mode
    ``i`` is ``sum_j E_ij zeta_j / sum_j E_ij`` over the compliant joints ``j``
    (``E`` strain shares, ``zeta_j`` design ratios). The servos' own damping
    counts as given. Bounded linear least squares, in units of 0.01 % of
    damping ratio, on the first ``n_targets`` modes, plus a weak pull (weight
    0.1 per relative unit) towards stiffness-proportional dampers
    ``c0_j = 2 zeta_j k_j / omega_j`` (``omega_j``: frequency of the mode
    holding the largest share of joint ``j``'s strain energy), each damper
    kept within ``[0.3, 3] c0_j`` (no joint without damping).

    Parameters
    ----------
    problem : TuningProblem
        The eigenproblem.
    k_comp : array, shape (n_design,)
        Stiffness of each design joint [N/m, N m/rad].

    Returns
    -------
    array, shape (n_design,)
        Damping of each design joint [N s/m, N m s/rad] (not rounded).
    """
    from scipy.optimize import lsq_linear

    comp, dof, design = problem.comp, problem.dof, problem.design
    n_modes = len(problem.target_hz)
    k = np.array([e[3] for e in problem.elements])
    k[comp] = k_comp
    c_other = np.array([e[4] for e in problem.elements])
    c_other[comp] = 0.0
    K = problem.Kb.copy()
    K[dof, dof] += k
    w2, V = scipy.linalg.eigh(K, problem.M)
    omega = np.sqrt(np.abs(w2))
    strain = k[:, None] * V[dof] ** 2
    strain /= strain.sum(axis=0, keepdims=True)
    zeta_design = np.array([j.damping_ratio for j in design])
    share = strain[comp, :n_modes]
    target = (zeta_design @ share) / share.sum(axis=0)
    given = (c_other @ V[dof, :n_modes] ** 2) / (2 * omega[:n_modes])
    A = (V[dof[comp], :n_modes] ** 2 / (2 * omega[:n_modes])).T
    c0 = 2 * zeta_design * k_comp / omega[np.argmax(strain[comp], axis=1)]
    lhs = np.vstack([A / 1e-4, 0.1 * np.diag(1 / c0)])
    rhs = np.concatenate([(target - given) / 1e-4, 0.1 * np.ones(len(comp))])
    return lsq_linear(lhs, rhs, bounds=(0.3 * c0, 3.0 * c0)).x


def residual_function(
    problem: TuningProblem,
    max_sag: float,
    min_next_hz: float,
    min_dominance: float,
    max_deflection: float = np.inf,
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

    Returns
    -------
    callable
        ``residual(x)`` of the tuned log-stiffnesses ``x`` (n_tuned,): an
        array (n_targets + 4 + n_postures,) of the frequency errors
        ``log(f / target)``, the three modal constraints, the deflection's
        and each static posture's sag constraint, divided by 0.01.
    """
    nt = len(problem.target_hz)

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
        return np.concatenate([np.log(f[:nt] / problem.target_hz), constraints]) / 0.01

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
    as in the static lab (:class:`StaticTerms`). The modes are those of ``M`` (``mj_fullM``) and ``K`` (springs, servo
    gains, gravity stiffness) at ``theta`` with the compliant joints
    undeflected (the sag changes them by < 0.1 %; :func:`tuning_problem`).
    Starts: the design stiffnesses, then ``n_starts - 1`` log-normal
    perturbations (sigma 0.7) drawn from ``rng``; the lowest cost wins (the
    defaults reach the same optimum from 12 or 60 starts). With the defaults
    the sag and dominance constraints are active and the largest frequency
    error is 4 %. Damping: each of the target modes gets the strain-weighted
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
    residual = residual_function(problem, max_sag, min_next_hz, min_dominance, max_deflection)
    tuned, comp, lat, lon = problem.tuned, problem.comp, problem.lat, problem.lon

    x_design = np.log(problem.k_fixed[tuned])
    lo, hi = x_design - np.log(bound_factor), x_design + np.log(bound_factor)
    best, nfev = None, 0
    for i in range(n_starts):
        x0 = x_design if i == 0 else x_design + rng.normal(0.0, 0.7, len(tuned))
        x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        sol = least_squares(residual, x0, bounds=(lo, hi), method="trf", max_nfev=MAX_NFEV)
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
