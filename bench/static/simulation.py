"""The thesis' numerical simulation (section 2.3.4) for a six-joint arm.

Bosnik verified his calibration code on models of two real robots in five
phases; :func:`run_simulation` repeats them for a PUMA-560-like arm
(:func:`puma_like_nominal`) at 30 representative postures:

1. forward kinematics of the geometrically perfect (nominal) arm -> poses
   (position and ZYX attitude of the flange frame, eq. 2.10);
2. inverse kinematics (:func:`calib.kinematics.inverse.inverse_kinematics`, full
   attitude) of those poses from perturbed starting joint values, which must
   give back the joint variables;
3. forward kinematics of an imperfect arm (every parameter of the nominal
   model perturbed, :func:`bench.static.synthetic.perturb`) at the same readings,
   i.e. at perturbed joint variables -> poses;
4. inverse kinematics of those poses with the imperfect model (closure);
5. static calibrations from the nominal model (automatic base set) on the
   data of step 1 (nothing to correct) and of step 3, with exact and with
   numeric partial derivatives, with the thesis' "noise randomly distributed
   between +/- 20 % of the nominal voltage and position values" (taken
   literally: every reading and every position coordinate multiplied by
   ``1 + u``, ``u ~ U(-0.2, 0.2)``), and with a realistic instrument noise.

What "the truth" means for a redundant model: the base set leaves the other
parameters at their nominal values, while the imperfect arm has all of them
perturbed. Its exact equivalent in the base-set parametrization is what the
noise-free fit finds (the redundancies are exact symmetries of the chain, so
the fit reproduces every pose to rounding, also on held-out postures); the
noisy estimates are compared with that, in units of their standard errors
(DESIGN.md, "Validation against truth").

Everything is SI inside; the model's file units (mm, deg) only set the
scaling of the position residual rows, as in :mod:`calib.static.residuals`. Every
random draw comes from the ``np.random.Generator`` passed in.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from bench.static.synthetic import perturb
from calib.kinematics.chain import chain_frames
from calib.kinematics.inverse import inverse_kinematics
from calib.kinematics.model import RobotModel, Site
from calib.kinematics.transforms import euler_zyx_from_matrix, matrix_from_euler_zyx, wrap_angle
from calib.static.base import select_base
from calib.static.identify import CalibrationResult, identify
from calib.static.measurements import MeasurementSet
from calib.static.results import position_errors
from calib.units import DEG

__all__ = [
    "FLANGE",
    "PUMA_JOINT_LIMITS",
    "CalibrationRun",
    "IKCheck",
    "SimulationReport",
    "pose_data",
    "puma_like_nominal",
    "run_simulation",
    "simulation_postures",
]

#: name of the measurement site at the origin of the flange frame (slot 7)
FLANGE = "flange"
#: joint travel [rad] (PUMA 560 limits as in Corke's Robotics Toolbox, degrees converted)
PUMA_JOINT_LIMITS = (
    np.array([[-160, 160], [-45, 225], [-225, 45], [-110, 170], [-100, 100], [-266, 266]]) * DEG
)
#: reading units per joint revolution (an encoder of 50,000 counts per revolution, unquantized)
READINGS_PER_REV = 50_000
#: characteristic length [m] that makes joint-Jacobian rotation rows comparable to position rows
_REACH = 0.5


def puma_like_nominal() -> RobotModel:
    """A PUMA-560-like ``RRRRRR`` arm in shape/pair notation, with a flange site.

    The standard Denavit-Hartenberg chain ``prod Rz(theta_i) Tz(d_i) Tx(a_i)
    Rx(alpha_i)`` of the PUMA 560 (Corke's ``p560``: ``a2 = 0.4318``,
    ``a3 = 0.0203``, ``d3 = 0.15005``, ``d4 = 0.4318`` m; ``alpha = 90, 0,
    -90, 90, -90, 0`` deg) maps to shape rows ``S(i+1) = Trans(a_i, 0, d_i)
    Rx(alpha_i)``; ``S1`` places the shoulder in the world (measurement) frame
    at ``(0.8, -0.3, 0.672)`` m, turned 30 deg about z; ``S7`` adds the
    56.25 mm from the wrist centre to the flange. Transducers: ``theta =
    k V`` with ``k = 2 pi / 50000`` rad per reading and zero offsets 0.
    File units mm and deg.

    Returns
    -------
    RobotModel
        One site, :data:`FLANGE`, at the origin of the flange frame (slot 7).
    """
    a = np.array([0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0])
    d = np.array([0.0, 0.0, 0.15005, 0.4318, 0.0, 0.0])
    alpha = np.array([90.0, 0.0, -90.0, 90.0, -90.0, 0.0]) * DEG
    shape = np.zeros((7, 6))
    shape[0] = [0.8, -0.3, 0.672, 30.0 * DEG, 0.0, 0.0]
    shape[1:, 0] = a
    shape[1:, 2] = d
    shape[1:, 5] = alpha
    shape[6, 2] += 0.05625
    return RobotModel(
        "PUMA-560-like",
        "RRRRRR",
        shape,
        np.zeros(6),
        np.full(6, 2 * np.pi / READINGS_PER_REV),
        sites=(Site(FLANGE, 7, np.zeros(3)),),
        length_unit="mm",
        angle_unit="deg",
    )


def _flange_frames(model: RobotModel, theta: np.ndarray):
    fr = chain_frames(model, model.readings_for(theta))
    return fr, fr.T_world_slot[model.site(FLANGE).link]


def simulation_postures(
    model: RobotModel,
    rng: np.random.Generator,
    n: int = 30,
    *,
    limits: np.ndarray = PUMA_JOINT_LIMITS,
    min_sv: float = 0.15,
    min_cos_pitch: float = 0.25,
) -> np.ndarray:
    """Representative postures spanning the workspace, away from singularities.

    Candidates are drawn uniformly in joint space; those near a kinematic
    singularity (smallest singular value of the flange's joint Jacobian,
    position rows divided by 0.5 m, below ``min_sv``) or near the ZYX Euler
    singularity of the flange attitude (``|cos phi2| < min_cos_pitch``,
    where the attitude residuals of eq. 2.10 degenerate) are rejected. From
    the rest, ``n`` are chosen by farthest-point (maximin) selection in joint
    space normalized by the travel, so that they spread over it.

    Parameters
    ----------
    model : RobotModel
        Six-joint model with the :data:`FLANGE` site.
    rng : numpy.random.Generator
    n : int
        Number of postures.
    limits : array, shape (n_joints, 2)
        Joint travel [rad] or [m].
    min_sv, min_cos_pitch : float
        Rejection thresholds (above).

    Returns
    -------
    array, shape (n, n_joints)
        Joint variables [rad] or [m].
    """
    lim = np.asarray(limits, dtype=float)
    if lim.shape != (model.n_joints, 2) or np.any(lim[:, 1] <= lim[:, 0]):
        raise ValueError(
            f"limits: expected shape ({model.n_joints}, 2) with lower < upper, got {lim.shape}"
        )
    if int(n) != n or n < 1:
        raise ValueError(f"n: expected a whole number of postures >= 1, got {n!r}")
    lo, span = lim[:, 0], lim[:, 1] - lim[:, 0]
    theta = lo + span * rng.random((40 * int(n), model.n_joints))
    fr, T = _flange_frames(model, theta)
    p = T[:, :3, 3]
    z = fr.T_world_joint[:, :, :3, 2].transpose(1, 0, 2)  # (N, joints, 3)
    o = fr.T_world_joint[:, :, :3, 3].transpose(1, 0, 2)
    rev = np.array([j == "R" for j in model.joints])[None, :, None]
    Jv = np.where(rev, np.cross(z, p[:, None] - o), z)
    Jw = np.where(rev, z, 0.0)
    s = np.linalg.svd(np.concatenate([Jv / _REACH, Jw], axis=2), compute_uv=False)
    phi = euler_zyx_from_matrix(T[:, :3, :3])
    good = theta[(s[:, -1] > min_sv) & (np.abs(np.cos(phi[:, 1])) > min_cos_pitch)]
    if len(good) < n:
        raise ValueError(
            f"only {len(good)} of {len(theta)} candidate postures are well conditioned; "
            "widen the limits or lower min_sv / min_cos_pitch"
        )
    u = (good - lo) / span
    chosen = [0]
    dist = np.linalg.norm(u - u[0], axis=1)
    for _ in range(int(n) - 1):
        j = int(np.argmax(dist))
        chosen.append(j)
        dist = np.minimum(dist, np.linalg.norm(u - u[j], axis=1))
    return good[chosen]


def pose_data(model: RobotModel, readings: np.ndarray) -> MeasurementSet:
    """Full-pose data of the flange frame: position [m] and ZYX attitude [rad] (eq. 2.10).

    Parameters
    ----------
    model : RobotModel
        The arm that produces the poses.
    readings : array, shape (N, n_joints)
        Transducer readings of each posture.
    """
    V = np.atleast_2d(np.asarray(readings, dtype=float))
    T = chain_frames(model, V).T_world_slot[model.site(FLANGE).link]
    n = len(V)
    return MeasurementSet(
        tuple(str(i + 1) for i in range(n)),
        (FLANGE,) * n,
        V,
        T[:, :3, 3],
        euler_zyx_from_matrix(T[:, :3, :3]),
    )


# -- records --------------------------------------------------------------------------------


@dataclass(frozen=True)
class IKCheck:
    """Inverse kinematics of measured poses back to joint variables (phases 2 and 4).

    Attributes
    ----------
    label : str
    start_spread : float
        Starting values were the true joint variables plus ``U(-spread, spread)`` [rad].
    theta_error : float
        Largest ``|theta_IK - theta|`` over joints and postures [rad] (revolute
        differences wrapped into (-pi, pi]).
    theta_error_unwrapped : float
        The same without wrapping [rad]: a multiple of 2 pi means the solver
        went round a joint once.
    position_error : float
        Largest remaining flange position error [m].
    attitude_error : float
        Largest remaining attitude error (rotation angle) [rad].
    iterations : int
        Gauss-Newton iterations of the batch.
    converged : bool
        Whether the solver reported convergence at every posture.
    n_other_solution : int
        Postures where the solver converged to a different joint solution
        of the same pose (wrapped joint error above 1e-6 rad).
    """

    label: str
    start_spread: float
    theta_error: float
    theta_error_unwrapped: float
    position_error: float
    attitude_error: float
    iterations: int
    converged: bool
    n_other_solution: int


@dataclass(frozen=True, eq=False)
class CalibrationRun:
    """One static calibration of phase 5.

    Attributes
    ----------
    label : str
    jacobian : str
        ``"exact"`` or ``"numeric"`` partial derivatives.
    status : str
        Marquardt status (:class:`calib.static.marquardt.Status` name).
    converged : bool
    iterations : int
        Accepted Marquardt iterations.
    iterations_1pct : int
        First iteration whose SSQ is within 1 % of the final SSQ (the fit
        is practically converged there; 0 when the start already is).
    evaluations : int
        Residual (and Jacobian) evaluations of the last run.
    seconds : float
        Wall time of the closure (identification with the base set given),
        best of the timing repeats [s].
    n_estimated : int
    finite : bool
        Whether every estimate is finite.
    sigma_r : float
        RMS position residual (eq. 2.12) [m].
    sigma_phi : float
        RMS attitude residual (eq. 2.13) [rad].
    holdout_rms : float
        RMS flange position error [m] of the calibrated model against the
        imperfect arm at held-out postures (noise-free).
    max_abs_z : float
        Largest ``|estimate - reference| / std`` over the estimated
        parameters (the reference is the noise-free exact fit); NaN where
        not computed.
    chi2 : float
        ``d^T C^+ d`` of the same differences ``d`` with the estimated
        covariance ``C`` (about ``rank`` for consistent estimates); NaN
        where not computed.
    rank : int
        Rank of the column-scaled Jacobian at the solution.
    estimates : array, shape (n_estimated,)
        The estimated parameters [SI], in the order of the base set.
    std : array, shape (n_estimated,)
        Their standard errors (eq. 2.15) [SI]; NaN for non-identifiable ones.
    """

    label: str
    jacobian: str
    status: str
    converged: bool
    iterations: int
    iterations_1pct: int
    evaluations: int
    seconds: float
    n_estimated: int
    finite: bool
    sigma_r: float
    sigma_phi: float
    holdout_rms: float
    max_abs_z: float
    chi2: float
    rank: int
    estimates: np.ndarray
    std: np.ndarray


@dataclass(frozen=True, eq=False)
class SimulationReport:
    """Every number the five phases measured.

    Attributes
    ----------
    robot : str
    n_postures : int
    n_parameters : int
        Parameters of the full model.
    base : tuple of str
        The automatic base set (estimated parameters).
    attitude_weight : float
        Weight of attitude rows [rad^-2] relative to position rows [mm^-2]:
        ``(position_noise / attitude_noise)^2`` in those units.
    position_noise : float
        Realistic position noise, standard deviation per coordinate [m].
    attitude_noise : float
        Realistic attitude noise, standard deviation per Euler angle [rad].
    literal_noise : float
        Half-width of the relative uniform noise of the literal test (0.2).
    nominal_position_error : float
        RMS flange position difference [m] between the perfect and the
        imperfect arm at the same readings (what calibration must remove).
    nominal_attitude_error : float
        RMS flange rotation angle between them [rad].
    ik_nominal, ik_truth : IKCheck
        Phases 2 and 4.
    nominal_joint_discrepancy : float
        Largest change [rad] of the joint variables that the nominal model
        needs to reach the imperfect arm's poses (phase 4 with the
        uncalibrated model: the error a controller would make).
    perfect : CalibrationRun
        Phase 5 on the data of step 1 (the perfect arm): nothing to correct.
    exact, numeric : CalibrationRun
        Phase 5 on noise-free data of step 3 with exact / numeric derivatives.
    literal : CalibrationRun
        Phase 5 with the literal +/- 20 % noise on readings and positions.
    realistic : CalibrationRun
        Phase 5 with Gaussian noise ``position_noise``, ``attitude_noise``.
    exact_numeric_max_rel_diff : float
        Largest ``|x_exact - x_numeric| / max(|x_exact|, |x_nominal|, 1e-6)``
        over the estimated parameters [SI values].
    numeric_time_ratio : float
        ``numeric.seconds / exact.seconds`` (the thesis found 1.00 to 1.25).
    seconds : float
        Wall time of the whole simulation [s].
    """

    robot: str
    n_postures: int
    n_parameters: int
    base: tuple[str, ...]
    attitude_weight: float
    position_noise: float
    attitude_noise: float
    literal_noise: float
    nominal_position_error: float
    nominal_attitude_error: float
    ik_nominal: IKCheck
    ik_truth: IKCheck
    nominal_joint_discrepancy: float
    perfect: CalibrationRun
    exact: CalibrationRun
    numeric: CalibrationRun
    literal: CalibrationRun
    realistic: CalibrationRun
    exact_numeric_max_rel_diff: float
    numeric_time_ratio: float
    seconds: float

    def text(self) -> str:
        """The report for people."""
        lines = [
            f"Numerical simulation (thesis 2.3.4): {self.robot}, {self.n_postures} postures, "
            f"full flange pose (position + ZYX attitude)",
            f"  model: {self.n_parameters} parameters; automatic base set of {len(self.base)}: "
            + " ".join(self.base),
            f"  imperfect arm vs nominal at the same readings: RMS "
            f"{self.nominal_position_error * 1e3:.3f} mm, "
            f"{np.degrees(self.nominal_attitude_error):.4f} deg",
        ]
        for ik in (self.ik_nominal, self.ik_truth):
            lines.append(
                f"  {ik.label}: start +/- {ik.start_spread:g} rad, {ik.iterations} iterations, "
                f"converged {ik.converged}, {ik.n_other_solution} posture(s) on another "
                f"solution; max joint error {ik.theta_error:.2e} rad "
                f"(unwrapped {ik.theta_error_unwrapped:.2e}), pose error "
                f"{ik.position_error:.2e} m, {ik.attitude_error:.2e} rad"
            )
        lines.append(
            f"  nominal model on the imperfect poses: joint variables off by up to "
            f"{self.nominal_joint_discrepancy:.2e} rad"
        )
        lines.append(
            f"  calibrations (attitude weight {self.attitude_weight:.4g} rad^-2 per mm^-2):"
        )
        for run in (self.perfect, self.exact, self.numeric, self.literal, self.realistic):
            z = ""
            if np.isfinite(run.max_abs_z):
                z = f", max |z| {run.max_abs_z:.2f}, chi2 {run.chi2:.1f} (rank {run.rank})"
            lines.append(
                f"    {run.label} [{run.jacobian}]: {run.status}, {run.iterations} iterations "
                f"(SSQ within 1 % after {run.iterations_1pct}), "
                f"{run.evaluations} evaluations, {run.seconds * 1e3:.1f} ms; sigma_r "
                f"{run.sigma_r:.3g} m, sigma_phi {run.sigma_phi:.3g} rad; held-out RMS "
                f"{run.holdout_rms:.3g} m; finite {run.finite}{z}"
            )
        lines += [
            f"  exact vs numeric derivatives: estimates differ by at most "
            f"{self.exact_numeric_max_rel_diff:.1e} (relative); numeric takes "
            f"{self.numeric_time_ratio:.2f} x the time of exact (thesis: 1.00-1.25)",
            f"  total wall time {self.seconds:.2f} s",
        ]
        return "\n".join(lines)


# -- phases ---------------------------------------------------------------------------------


def _rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle [rad] of ``R_a R_b^T`` for stacks of rotations (N, 3, 3).

    ``atan2(|sin|, cos)`` from the skew and trace parts: accurate near zero,
    where ``arccos`` of the trace loses half the digits.
    """
    dR = R_a @ np.transpose(R_b, (0, 2, 1))
    w = np.stack([dR[:, 2, 1] - dR[:, 1, 2], dR[:, 0, 2] - dR[:, 2, 0], dR[:, 1, 0] - dR[:, 0, 1]])
    cos = (np.einsum("nii->n", dR) - 1.0) / 2.0
    return np.arctan2(0.5 * np.linalg.norm(w, axis=0), cos)


def _ik_check(label, model, data, theta_true, rng, spread) -> IKCheck:
    start = theta_true + rng.uniform(-spread, spread, theta_true.shape)
    R_target = matrix_from_euler_zyx(data.attitude)
    ik = inverse_kinematics(
        model, FLANGE, data.position, start, R_target=R_target, tol=1e-13, max_iter=100
    )
    rev = np.array([j == "R" for j in model.joints])
    diff = ik.theta - theta_true
    wrapped = np.where(rev, wrap_angle(diff), diff)
    _, T = _flange_frames(model, ik.theta)
    return IKCheck(
        label,
        spread,
        float(np.max(np.abs(wrapped))),
        float(np.max(np.abs(diff))),
        float(np.max(np.linalg.norm(T[:, :3, 3] - data.position, axis=1))),
        float(np.max(_rotation_angle(T[:, :3, :3], R_target))),
        ik.iterations,
        bool(np.all(ik.converged)),
        int(np.sum(np.max(np.abs(wrapped), axis=1) > 1e-6)),
    )


def _calibrate(nominal, data, base, *, jacobian, weight, repeats, max_iter=20):
    """Identify with the base set given; the best wall time of ``repeats`` runs."""
    best = np.inf
    res = None
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        res = identify(
            nominal,
            data,
            params=base,
            jacobian=jacobian,
            attitude_weight=weight * nominal.length_factor**2,  # [file unit^2/rad^2] -> SI
            max_iter=max_iter,
        )
        best = min(best, time.perf_counter() - t0)
    return res, best


def _iterations_to_1pct(res: CalibrationResult) -> int:
    ssq = np.array([lg.ssq for lg in res.iterations])
    return int(np.flatnonzero(ssq <= 1.01 * ssq[-1] + 1e-300)[0])


def _run_record(
    label: str,
    res: CalibrationResult,
    seconds: float,
    holdout: MeasurementSet,
    reference: np.ndarray | None = None,
) -> CalibrationRun:
    est = list(res.estimated)
    x = res.model.vector()[est]
    finite = bool(np.all(np.isfinite(x)))
    z_max = chi2 = float("nan")
    if reference is not None:
        d = x - reference
        z_max = float(np.nanmax(np.abs(d / res.std)))
        chi2 = float(d @ np.linalg.pinv(res.covariance, rcond=1e-12, hermitian=True) @ d)
    # unweighted residuals: position rows in m, attitude rows in rad
    pos = res.problem.rows.is_position
    holdout_rms = (
        float(np.sqrt(np.mean(position_errors(res.model, holdout) ** 2))) if finite else np.nan
    )
    return CalibrationRun(
        label=label,
        jacobian=res.jacobian_method,
        status=res.status.name,
        converged=res.converged,
        iterations=len(res.iterations) - 1,
        iterations_1pct=_iterations_to_1pct(res),
        evaluations=res.iterations[-1].evaluations,
        seconds=seconds,
        n_estimated=len(est),
        finite=finite,
        sigma_r=float(np.sqrt(np.mean(res.residuals[pos] ** 2))),
        sigma_phi=float(np.sqrt(np.mean(res.residuals[~pos] ** 2))),
        holdout_rms=holdout_rms,
        max_abs_z=z_max,
        chi2=chi2,
        rank=res.identifiability.rank,
        estimates=x,
        std=res.std.copy(),
    )


def run_simulation(
    rng: np.random.Generator,
    *,
    n_postures: int = 30,
    start_spread: float = 0.2,
    literal_noise: float = 0.2,
    position_noise: float = 5e-5,
    attitude_noise: float = 0.01 * DEG,
    timing_repeats: int = 3,
) -> SimulationReport:
    """Run the five phases of thesis section 2.3.4 on the PUMA-560-like arm.

    Parameters
    ----------
    rng : numpy.random.Generator
        Source of the postures, the imperfect arm, the IK starting values and
        the noise.
    n_postures : int
        Calibration postures (the thesis used 30); as many again are drawn
        as held-out postures.
    start_spread : float
        IK starting values are the joint variables plus ``U(-spread, spread)`` [rad].
    literal_noise : float
        Half-width of the relative uniform noise of the literal test (0.2 for
        the thesis' +/- 20 %).
    position_noise : float
        Realistic position noise, standard deviation per coordinate [m]
        (default 0.05 mm).
    attitude_noise : float
        Realistic attitude noise, standard deviation per Euler angle [rad]
        (default 0.01 deg).
    timing_repeats : int
        The exact and numeric closures are timed as the best of this many runs.

    Returns
    -------
    SimulationReport
    """
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng: expected a numpy.random.Generator, got {type(rng).__name__}")
    if not 0 <= literal_noise < 1:
        raise ValueError(f"literal_noise: expected a fraction in [0, 1), got {literal_noise!r}")
    if not (position_noise > 0 and attitude_noise > 0):
        raise ValueError("position_noise and attitude_noise must be > 0 [m], [rad]")
    t_start = time.perf_counter()
    nominal = puma_like_nominal()
    L = nominal.length_factor
    weight = float((position_noise / L / attitude_noise) ** 2)
    theta = simulation_postures(nominal, rng, n_postures)
    theta_hold = simulation_postures(nominal, rng, n_postures)

    # 1. the perfect arm: readings that command theta, and the poses they give
    V = nominal.readings_for(theta)
    data_perfect = pose_data(nominal, V)
    # 2. closure on the perfect arm
    ik_nominal = _ik_check(
        "phase 2, IK of the perfect arm", nominal, data_perfect, theta, rng, start_spread
    )
    # 3. the imperfect arm at the same readings: perturbed joint variables and geometry
    truth = perturb(nominal, rng)
    data = pose_data(truth, V)
    theta_truth = truth.joint_values(V)
    # 4. closure on the imperfect arm, with its own model, and with the nominal one
    ik_truth = _ik_check(
        "phase 4, IK of the imperfect arm", truth, data, theta_truth, rng, start_spread
    )
    ik_nom = inverse_kinematics(
        nominal,
        FLANGE,
        data.position,
        theta,
        R_target=matrix_from_euler_zyx(data.attitude),
        tol=1e-13,
        max_iter=100,
    )
    discrepancy = float(np.max(np.abs(wrap_angle(ik_nom.theta - theta))))
    holdout = pose_data(truth, nominal.readings_for(theta_hold))

    # 5. calibrations from the nominal model
    probe = select_base(nominal, data, attitude_weight=weight * L**2)
    base = probe.indices
    res, t = _calibrate(nominal, data_perfect, base, jacobian="exact", weight=weight, repeats=1)
    perfect = _run_record("step 1 data (perfect arm)", res, t, pose_data(nominal, V))
    res_e, t_e = _calibrate(
        nominal, data, base, jacobian="exact", weight=weight, repeats=timing_repeats
    )
    res_n, t_n = _calibrate(
        nominal, data, base, jacobian="numeric", weight=weight, repeats=timing_repeats
    )
    reference = res_e.model.vector()[list(base)]
    exact = _run_record("step 3 data, noise-free", res_e, t_e, holdout)
    numeric = _run_record("step 3 data, noise-free", res_n, t_n, holdout)
    x_n = res_n.model.vector()[list(base)]
    scale = np.maximum(np.maximum(np.abs(reference), np.abs(nominal.vector()[list(base)])), 1e-6)
    rel = float(np.max(np.abs(reference - x_n) / scale))

    # the literal +/- 20 % test: readings and positions times 1 + U(-a, a)
    a = literal_noise
    noisy = MeasurementSet(
        data.posture,
        data.site,
        V * (1.0 + rng.uniform(-a, a, V.shape)),
        data.position * (1.0 + rng.uniform(-a, a, data.position.shape)),
        data.attitude,
    )
    res, t = _calibrate(
        nominal, noisy, base, jacobian="exact", weight=weight, repeats=1, max_iter=200
    )
    literal = _run_record(f"step 3 data, +/- {100 * a:g} % noise", res, t, holdout)

    # realistic instruments: Gaussian noise on positions and attitudes
    realistic_data = MeasurementSet(
        data.posture,
        data.site,
        V,
        data.position + position_noise * rng.standard_normal(data.position.shape),
        data.attitude + attitude_noise * rng.standard_normal(data.attitude.shape),
    )
    res, t = _calibrate(nominal, realistic_data, base, jacobian="exact", weight=weight, repeats=1)
    label = f"step 3 data, noise {position_noise * 1e3:g} mm, {np.degrees(attitude_noise):g} deg"
    realistic = _run_record(label, res, t, holdout, reference)

    dR = _rotation_angle(
        matrix_from_euler_zyx(data.attitude), matrix_from_euler_zyx(data_perfect.attitude)
    )
    return SimulationReport(
        robot=nominal.name,
        n_postures=len(theta),
        n_parameters=len(nominal.parameters),
        base=probe.names,
        attitude_weight=weight,
        position_noise=position_noise,
        attitude_noise=attitude_noise,
        literal_noise=literal_noise,
        nominal_position_error=float(
            np.sqrt(np.mean(np.sum((data.position - data_perfect.position) ** 2, axis=1)))
        ),
        nominal_attitude_error=float(np.sqrt(np.mean(dR**2))),
        ik_nominal=ik_nominal,
        ik_truth=ik_truth,
        nominal_joint_discrepancy=discrepancy,
        perfect=perfect,
        exact=exact,
        numeric=numeric,
        literal=literal,
        realistic=realistic,
        exact_numeric_max_rel_diff=rel,
        numeric_time_ratio=t_n / t_e,
        seconds=time.perf_counter() - t_start,
    )
