"""The :class:`~calib.static.fit_result.CalibrationResult` assembled at Marquardt's solution.

:func:`assemble_result` computes, from one factorization of the weighted
Jacobian at the solution, the identifiability report, the fit statistics
(eqs. 2.12-2.14), the covariance (eq. 2.15) and the standard errors, the
identifiable combinations of redundant parameters, the studentized residuals
against a robust scale and the outlier flags, and the warnings.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from calib.kinematics.model import RobotModel
from calib.static.alerts import data_alerts
from calib.static.determined import Determination
from calib.static.fit_result import (
    THESIS_ITERATION_LIMIT,
    CalibrationResult,
    Combination,
    NoiseCheck,
    Outlier,
)
from calib.static.identifiability import IdentifiabilityReport, analyze, format_combination
from calib.static.linalg import ScaledSVD, scaled_svd
from calib.static.marquardt import IterationLog, MarquardtResult
from calib.static.noise import NoiseModel, Weighting
from calib.static.outliers import robust_row_scales
from calib.static.residuals import Problem
from calib.static.sites import site_verdicts
from calib.static.statistics import (
    covariance,
    fit_statistics,
    outlier_threshold,
    studentized_residuals,
)

__all__ = ["assemble_result"]


def assemble_result(
    problem: Problem,
    model0: RobotModel,
    sol: MarquardtResult,
    logs: tuple[IterationLog, ...],
    apply: Weighting,
    plain: Weighting,
    w_rob: np.ndarray,
    *,
    jacobian: str,
    loss: str,
    rtol: float,
    alpha: float,
    ssq_floor: float,
    base_report: IdentifiabilityReport | None,
    note: str,
    excluded: tuple[Outlier, ...] = (),
    screening=None,
    determined: Determination | None = None,
    noise: NoiseModel | None = None,
    point_index: np.ndarray | None = None,
    svd: ScaledSVD | None = None,
) -> CalibrationResult:
    """Statistics, covariance, outliers and combinations at Marquardt's solution.

    Parameters
    ----------
    problem : Problem
        The fitted problem.
    model0 : RobotModel
        Initial estimates.
    sol : MarquardtResult
        The last Marquardt run; its ``Y``, ``X`` were evaluated at ``sol.x``
        with the weighting ``apply``.
    logs : tuple of IterationLog
        All accepted iterations of the runs.
    apply, plain : Weighting
        The final weighting (robust weights included) and the one without
        robust weights.
    w_rob : array, shape (n_res,)
        Robust weights (ones for the linear loss).
    jacobian, loss : str
        How the fit was run (reported).
    rtol : float
        Rank threshold.
    alpha : float
        Family-wise false-alarm rate of the outlier flags.
    ssq_floor : float
        SSQ that rounding alone produces, in the weighting ``apply``.
    base_report : IdentifiabilityReport, optional
        The automatic base selection's analysis.
    note : str
        The selection note.
    excluded : tuple of Outlier
        Points left out as gross outliers (labels from the full data).
    screening : Screening, optional
        The outlier screen (:func:`calib.static.screening.screen`), for its
        reason to keep flagged points.
    determined : Determination, optional
        What the data determine (:func:`calib.static.determined.determination`).
    noise : NoiseModel, optional
        The declared noise (for the message comparing residuals with it).
    point_index : array of int, shape (n_points,), optional
        Index of each of ``problem``'s points in the data given to ``identify``
        (when points were excluded); default ``arange``.
    svd : ScaledSVD, optional
        ``scaled_svd(sol.X, rtol)`` when the caller has it; the analyses below
        share one factorization of the Jacobian.

    Returns
    -------
    CalibrationResult
    """
    est = list(problem.estimate)
    model = model0.with_vector(problem.full_vector(sol.x))
    Yw, Xw = sol.Y, sol.X
    Y_raw = problem.residuals(sol.x)
    problem.forget()  # the result keeps the problem, not its last frames
    names = tuple(model.parameters[i].name for i in est)
    # one factorization for the identifiability, the covariance and the leverages
    svd = scaled_svd(Xw, rtol) if svd is None else svd
    rep = analyze(Xw, names, unit_factors=model.unit_factors()[est], rtol=rtol, factor=svd)
    # thesis statistics on the data-weighted residuals, the residual scale of the
    # covariance on what the fit minimized
    Y_data = Y_raw * np.sqrt(problem.data.weight[problem.rows.point])
    w_att = float(problem.attitude_weight or 0.0)
    stats_ = fit_statistics(Y_data, problem.rows.is_position, rep.rank, w_att)
    # rows of weight zero carry no information: they are no degrees of freedom
    counted = problem.row_weights > 0
    stats_ = replace(stats_, dof=int(counted.sum()) - rep.rank)
    if stats_.dof <= 0:
        stats_ = replace(stats_, s=float("nan"))
    else:
        stats_ = replace(stats_, s=float(np.sqrt(Yw @ Yw / stats_.dof)))
    cov, _ = covariance(Xw, stats_.s, rtol, svd=svd)
    std = np.where(rep.identifiable, np.sqrt(np.clip(np.diag(cov), 0, None)), np.nan)
    combos = _combinations(rep, model, est, cov)
    exact = float(Yw @ Yw) <= ssq_floor
    noise_check = None
    if plain.whitened:
        # scipy.stats.chi2.sf(x, df) is chdtrc(df, x), bit for bit, without scipy.stats
        from scipy.special import chdtrc

        Yp = plain(Y_raw)
        chi2 = float(Yp @ Yp)
        p_value = float(chdtrc(stats_.dof, chi2)) if stats_.dof > 0 else float("nan")
        noise_check = NoiseCheck(chi2, stats_.dof, p_value)
    # outliers: residuals without robust down-weighting against a robust scale, which
    # the outliers cannot inflate (no masking)
    if stats_.dof > 0 and not exact:
        Yp = plain(Y_raw)
        scale = robust_row_scales(
            Yp, problem.rows.is_position, stats_.dof, whitened=plain.whitened, counted=counted
        )
        t = studentized_residuals(Yp, Xw, scale, rtol, svd=svd)
    else:  # rounding noise only: nothing to studentize against
        t = np.zeros_like(Yw)
    thr = outlier_threshold(len(t), alpha)
    kept_flags = _outliers(problem, t, thr, point_index)
    outliers = tuple(sorted(excluded + kept_flags, key=lambda o: -o.t))
    status = sol.status
    message = status.value
    warnings = []
    if not status.converged:
        message = (
            f"did not converge ({status.value}) after {len(logs) - 1} iterations; the thesis "
            "reads this as a malfunction or a data error. Largest studentized residuals: "
            + "; ".join(_worst_points(problem, t, 5))
        )
    elif len(logs) - 1 > THESIS_ITERATION_LIMIT and loss == "linear":
        warnings.append(
            f"converged only after {len(logs) - 1} iterations (the thesis expects 3-4 and reads "
            f"more than {THESIS_ITERATION_LIMIT} as a malfunction or a data error)"
        )
    if kept_flags:
        warnings.append(
            f"{len(kept_flags)} calibration point(s) with |t| > {thr:.2f} (family-wise "
            f"false-alarm rate {alpha:g}): " + "; ".join(o.label for o in kept_flags[:10])
        )
    if rep.rank < len(est):
        warnings.append(
            f"{len(est) - rep.rank} redundant direction(s) among the estimated parameters: "
            "they were left at their minimum-norm values and have no standard error"
        )
    alerts = data_alerts(
        problem, stats_, noise_check, noise, excluded, screening, determined, status.converged
    )
    warnings += alerts
    res = CalibrationResult(
        problem=problem,
        initial_model=model0,
        model=model,
        estimated=tuple(est),
        status=status,
        message=message,
        iterations=logs,
        statistics=stats_,
        covariance=cov,
        std=std,
        identifiability=rep,
        combinations=combos,
        residuals=Y_raw,
        studentized=t,
        outlier_threshold=thr,
        outliers=outliers,
        jacobian_method=jacobian,
        loss=loss,
        robust_weights=w_rob,
        base_selection=base_report,
        selection_note=note,
        warnings=tuple(warnings),
        site_notes=tuple(site_verdicts(rep, model)),
        noise_check=noise_check,
        excluded=excluded,
        determined=determined,
        alerts=tuple(alerts),
    )
    object.__setattr__(res, "_X", Xw)
    return res


def _combinations(rep, model, est, cov) -> tuple[Combination, ...]:
    out = []
    factors = model.unit_factors()
    values = model.vector()
    for g in rep.groups:
        idx = [est[rep.names.index(n)] for n in g.names]
        col = [rep.names.index(n) for n in g.names]
        for c in g.combinations:
            # c acts on file-unit values; in SI the coefficient is c / factor
            c_si = c / factors[idx]
            value = float(c @ (values[idx] / factors[idx]))
            var = float(c_si @ cov[np.ix_(col, col)] @ c_si)
            out.append(
                Combination(
                    format_combination(c, g.names),
                    g.names,
                    tuple(float(v) for v in c),
                    value,
                    float(np.sqrt(max(var, 0.0))),
                )
            )
    return tuple(out)


def _point_scores(problem: Problem, t: np.ndarray) -> np.ndarray:
    score = np.zeros(len(problem.data))
    np.maximum.at(score, problem.rows.point, np.abs(t))
    return score


def _outliers(problem: Problem, t: np.ndarray, thr: float, index=None) -> tuple[Outlier, ...]:
    score = _point_scores(problem, t)
    order = np.argsort(-score)
    order = order[score[order] > thr]  # the flagged points, in the same order (no loop over all)
    d = problem.data
    index = np.arange(len(d)) if index is None else index
    return tuple(
        Outlier(
            int(index[i]),
            d.posture[i],
            d.site[i],
            int(d.lines[i]),
            float(score[i]),
            d.point_label(int(i)),
        )
        for i in order
    )


def _worst_points(problem: Problem, t: np.ndarray, k: int) -> list[str]:
    score = _point_scores(problem, t)
    order = np.argsort(-score)[:k]
    return [f"{problem.data.point_label(int(i))} |t| = {score[i]:.1f}" for i in order]
