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
(docs/design.md, "Validation against truth").

Everything is SI inside; the model's file units (mm, deg) only set the
scaling of the position residual rows, as in :mod:`calib.static.residuals`. Every
random draw comes from the ``np.random.Generator`` passed in.
"""

from __future__ import annotations

import time

import numpy as np

from bench.static.puma import (
    FLANGE,
    PUMA_JOINT_LIMITS,
    READINGS_PER_REV,
    flange_frames,
    pose_data,
    puma_like_nominal,
    simulation_postures,
)
from bench.static.simulation_report import CalibrationRun, IKCheck, SimulationReport
from bench.static.synthetic import perturb
from calib.kinematics.inverse import inverse_kinematics
from calib.kinematics.transforms import matrix_from_euler_zyx, wrap_angle
from calib.static.base import select_base
from calib.static.identify import CalibrationResult, identify
from calib.static.measurements import MeasurementSet
from calib.static.results import position_errors
from calib.units import DEG

__all__ = [
    "FLANGE",
    "PUMA_JOINT_LIMITS",
    "READINGS_PER_REV",
    "CalibrationRun",
    "IKCheck",
    "SimulationReport",
    "pose_data",
    "puma_like_nominal",
    "run_simulation",
    "simulation_postures",
]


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
    _, T = flange_frames(model, ik.theta)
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
