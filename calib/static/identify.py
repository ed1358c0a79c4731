"""Static calibration: identify kinematic parameters from measured poses.

:func:`identify` is the thesis' identification phase (section 2.3.2): it
sets up the residuals of eqs. 2.6-2.8 for the chosen measured quantities and
weights, selects the parameters (given, or a base set from
:func:`calib.static.base.select_base`), runs Marquardt's algorithm (eq. 2.9),
and returns the estimates with their covariance (eq. 2.15), the fit
statistics (eqs. 2.12-2.14), studentized residuals and outlier flags, and the
identifiability report at the solution (:mod:`calib.static.fit_result`).
Everything is SI; the thesis' file-unit sums of squares are
``CalibrationResult.file_statistics()``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel
from calib.static.base import BaseSelection, fit_problem, select_from_problem
from calib.static.fit_result import (
    THESIS_ITERATION_LIMIT,
    CalibrationResult,
    Combination,
    NoiseCheck,
    Outlier,
    assemble_result,
)
from calib.static.marquardt import IterationLog, MarquardtResult, marquardt
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel, Weighting, fit_weighting
from calib.static.residuals import Problem
from calib.static.selection import parse_selection

__all__ = [
    "LOSSES",
    "THESIS_ITERATION_LIMIT",
    "CalibrationResult",
    "Combination",
    "NoiseCheck",
    "Outlier",
    "identify",
]

LOSSES = ("linear", "huber", "cauchy")
#: tuning constants giving 95 % efficiency at the Gaussian
_LOSS_C = {"huber": 1.345, "cauchy": 2.385}


def _robust_weights(r: np.ndarray, loss: str) -> np.ndarray:
    """IRLS weights ``psi(u) / u`` with ``u = r / (c * scale)``, MAD scale."""
    scale = 1.4826 * np.median(np.abs(r))
    if scale <= 0:
        return np.ones_like(r)
    u = np.abs(r) / (_LOSS_C[loss] * scale)
    if loss == "huber":
        return np.minimum(1.0, 1.0 / np.maximum(u, 1e-300))
    return 1.0 / (1.0 + u**2)


def _check_selection(selection: BaseSelection, probe: Problem, whitened: bool) -> None:
    """Refuse a base set chosen on other data or with other fit options.

    ``select_base`` and ``identify`` must see the same weighted problem, or the
    chosen set may not be a base set of the fit (``calbench identifiability``
    and ``calbench calibrate`` rely on this).
    """
    chosen = selection.problem
    differences = []
    if chosen.model.parameter_names != probe.model.parameter_names:
        differences.append("model parameters")
    if chosen.n_residuals != probe.n_residuals or not np.array_equal(
        chosen.rows.point, probe.rows.point
    ):
        differences.append("calibration points or measured quantities")
    elif not np.array_equal(chosen.row_weights, probe.row_weights):
        differences.append("weights")
    if chosen.attitude_form != probe.attitude_form:
        differences.append("attitude form")
    if selection.whitened != whitened:
        differences.append("noise declaration")
    if differences:
        raise CalibInputError(
            "params: the BaseSelection was chosen with other "
            + ", ".join(differences)
            + "; call select_base with the same data and options as identify"
        )


def identify(
    model: RobotModel,
    data: MeasurementSet,
    *,
    params: str | Sequence[int] | BaseSelection | None = None,
    jacobian: str = "exact",
    use_position: bool = True,
    use_attitude: bool = True,
    attitude_form: str = "euler",
    attitude_weight: float | None = None,
    site_weights: dict[str, float] | None = None,
    posture_weights: dict[str, float] | None = None,
    noise: NoiseModel | None = None,
    loss: str = "linear",
    max_iter: int = 20,
    ftol: float = 1e-10,
    xtol: float = 1e-10,
    rank_rtol: float = 1e-8,
    outlier_alpha: float = 0.05,
    callback: Callable[[IterationLog], None] | None = None,
) -> CalibrationResult:
    """Identify kinematic parameters (thesis section 2.3.2).

    Parameters
    ----------
    model : RobotModel
        Initial estimates (nominal values) and the structure [SI].
    data : MeasurementSet
        Calibration points [SI].
    params : str, sequence of int or BaseSelection, optional
        Parameters to estimate: a selection specification (``"1-3,7-9,43-46"``,
        names, ``"case:5"``), parameter indices, or a base set from
        :func:`calib.static.base.select_base`. ``None`` chooses a base set
        with ``select_base`` and the options given here, and fixes the rest.
    jacobian : {"exact", "numeric"}
        Analytic partial derivatives or central differences (section 2.3.4).
    use_position, use_attitude : bool
        Which measured quantities enter the fit.
    attitude_form : {"euler", "matrix"}
        The two residual forms of section 2.3.4.
    attitude_weight : float, optional
        Weight of attitude rows relative to position rows [m^2/rad^2];
        default the thesis' convention, one file length unit per radian
        (:func:`calib.static.residuals.thesis_attitude_weight`). Per-point
        weights come from ``data.weight``.
    site_weights, posture_weights : dict, optional
        Extra weight factors by site name and by posture label (section
        2.3.2: a posture or a site that is measured less precisely counts
        less); they multiply ``data.weight``.
    noise : NoiseModel, optional
        Declared measurement noise [SI] (instrument and servo holding):
        residuals are whitened posture by posture (:mod:`calib.static.noise`),
        the covariance is honest for errors correlated within a posture, and
        the result carries a chi-square check of the residuals.
    loss : {"linear", "huber", "cauchy"}
        Robust loss by iteratively reweighted least squares with a MAD scale.
    max_iter : int
        Cap on Marquardt iterations per run (:mod:`calib.static.marquardt`).
    ftol, xtol : float
        Marquardt's relative stopping tolerances; the absolute part of ``xtol``
        is in the model file's length unit, as the thesis' residuals are.
    rank_rtol : float
        Relative singular-value threshold for rank and redundancy.
    outlier_alpha : float
        Family-wise false-alarm rate of the outlier flags.
    callback : callable, optional
        Receives each accepted :class:`IterationLog` (SI objective) as it is
        accepted (progress display).

    Returns
    -------
    CalibrationResult
    """
    if loss not in LOSSES:
        raise CalibInputError(f"loss: expected one of {', '.join(LOSSES)}, got {loss!r}")
    if jacobian not in ("exact", "numeric"):
        raise CalibInputError(f"jacobian: expected 'exact' or 'numeric', got {jacobian!r}")
    options = dict(
        use_position=use_position,
        use_attitude=use_attitude,
        attitude_form=attitude_form,
        attitude_weight=attitude_weight,
        site_weights=site_weights,
        posture_weights=posture_weights,
    )
    probe = fit_problem(model, data, tuple(range(len(model.parameters))), **options)  # type: ignore[arg-type]
    data = probe.data
    try:
        plain = fit_weighting(probe, probe.initial(), noise)
    except ValueError as e:
        raise CalibInputError(str(e)) from None
    base_report = None
    note = ""
    if params is None:
        params = select_from_problem(probe, plain, jacobian, rank_rtol)
    if isinstance(params, BaseSelection):
        _check_selection(params, probe, noise is not None)
        estimated = params.indices
        base_report, note = params.report, params.note
    elif isinstance(params, str):
        estimated = parse_selection(model, params)
    else:
        estimated = tuple(sorted(int(i) for i in params))
    if not estimated:
        raise CalibInputError("--params: no parameter selected")
    problem = probe.with_estimate(estimated)
    m = len(estimated)
    if problem.n_residuals <= m:
        rows = problem.n_residuals // max(problem.n_postures, 1)
        raise CalibInputError(
            f"{data.source}: too few postures for {m} parameters: {problem.n_postures} postures "
            f"give {problem.n_residuals} residuals ({rows} per posture), more than {m} are needed "
            f"(thesis 2.3.1: more than m/6 postures when all six pose quantities are measured)"
        )
    # SI residuals are the thesis' file-unit ones times L (weighted least squares) or
    # the same (whitened): the absolute tolerances scale with them
    scale = 1.0 if noise is not None else model.length_factor

    def run(apply: Weighting, x0: np.ndarray) -> MarquardtResult:
        def fun(x):
            Y, X = problem.evaluate(x, jacobian)
            return apply(Y), apply(X)

        return marquardt(
            fun,
            x0,
            residual=lambda x: apply(problem.residuals(x)),
            max_iter=max_iter,
            ftol=ftol,
            xtol=xtol,
            ssq_floor=_ssq_floor(problem, apply),
            rtol=rank_rtol,
            callback=callback,
            residual_scale=scale,
        )

    sol = run(plain, problem.initial())
    logs = list(sol.iterations)
    if noise is not None and sol.status.converged:
        # the joint derivatives in the noise covariance, taken at the solution
        plain = fit_weighting(problem, sol.x, noise)
        sol = run(plain, sol.x)
        logs += [_renumber(lg, len(logs)) for lg in sol.iterations[1:]]
    apply = plain
    w_rob = np.ones(problem.n_residuals)
    if loss != "linear":
        for _ in range(20):
            w_new = _robust_weights(plain(problem.residuals(sol.x)), loss)
            apply = plain.with_robust(np.sqrt(w_new))
            sol = run(apply, sol.x)
            logs += [_renumber(lg, len(logs)) for lg in sol.iterations[1:]]
            done = np.max(np.abs(w_new - w_rob)) < 1e-6
            w_rob = w_new
            if done:
                break
    return assemble_result(
        problem,
        model,
        sol,
        tuple(logs),
        apply,
        plain,
        w_rob,
        jacobian=jacobian,
        loss=loss,
        rtol=rank_rtol,
        alpha=outlier_alpha,
        ssq_floor=_ssq_floor(problem, apply),
        base_report=base_report,
        note=note,
    )


def _renumber(log: IterationLog, offset: int) -> IterationLog:
    return IterationLog(offset, log.x, log.ssq, log.lam, log.step, log.evaluations)


def _ssq_floor(problem: Problem, apply: Weighting) -> float:
    """SSQ that rounding alone produces: the fit is exact below it.

    The rounding of the larger of one file length unit and the largest
    measured coordinate, on every position row [m]; the same number of
    radians on attitude rows.
    """
    L = problem.model.length_factor
    scale = max(1.0, float(np.nanmax(np.abs(problem.data.position), initial=0.0)) / L)
    unit = np.where(problem.rows.is_position, L, 1.0)
    e = apply(unit * (100.0 * np.finfo(float).eps * scale))
    return float(e @ e)
