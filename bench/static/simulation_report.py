"""Records of the thesis' numerical simulation (section 2.3.4): IK checks, calibrations, report."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CalibrationRun", "IKCheck", "SimulationReport"]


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
        """The report for people.

        Returns
        -------
        str
            Multi-line text: the set-up, the IK checks, one line per calibration.
        """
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
                f"{run.sigma_r:.3g} m, sigma_phi {run.sigma_phi:.3g} rad; held-out error vs exact "
                f"{run.holdout_rms:.3g} m; finite {run.finite}{z}"
            )
        lines += [
            f"  exact vs numeric derivatives: estimates differ by at most "
            f"{self.exact_numeric_max_rel_diff:.1e} (relative); numeric takes "
            f"{self.numeric_time_ratio:.2f} x the time of exact (thesis: 1.00-1.25)",
            f"  total wall time {self.seconds:.2f} s",
        ]
        return "\n".join(lines)
