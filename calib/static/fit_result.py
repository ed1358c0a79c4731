"""The result of an identification and its assembly at the solution.

:class:`CalibrationResult` holds everything :func:`calib.static.identify.identify`
produced, in SI: estimates and their covariance (eq. 2.15), the fit
statistics (eqs. 2.12-2.14), studentized residuals and outlier flags, the
identifiable combinations of redundant parameters and the identifiability
report at the solution. :meth:`CalibrationResult.file_statistics` converts
the statistics to the model file's units for the thesis' tables.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from calib.kinematics.model import RobotModel
from calib.static.alerts import data_alerts
from calib.static.determined import Determination
from calib.static.identifiability import IdentifiabilityReport, analyze, format_combination
from calib.static.linalg import ScaledSVD, scaled_svd
from calib.static.marquardt import IterationLog, MarquardtResult, Status
from calib.static.noise import NoiseModel, Weighting
from calib.static.outliers import robust_row_scales
from calib.static.residuals import Problem
from calib.static.sites import site_verdicts
from calib.static.statistics import (
    FitStatistics,
    covariance,
    fit_statistics,
    outlier_threshold,
    studentized_residuals,
)

__all__ = ["CalibrationResult", "Combination", "NoiseCheck", "Outlier", "assemble_result"]

#: the thesis reads more iterations than this as a malfunction or data error
THESIS_ITERATION_LIMIT = 6


@dataclass(frozen=True)
class Combination:
    """An identifiable combination of redundant parameters, with its estimate.

    Attributes
    ----------
    expression : str
        ``sum c_j p_j`` in words, e.g. ``"c2 + c3"``.
    names : tuple of str
        The parameters ``p_j``.
    coefficients : tuple of float
        ``c_j``, acting on the parameters in the model file's units.
    value : float
        ``sum c_j p_j`` at the estimates, in the model file's units.
    std : float
        Its standard error (eq. 2.15 propagated), same unit.
    """

    expression: str
    names: tuple[str, ...]
    coefficients: tuple[float, ...]
    value: float
    std: float


@dataclass(frozen=True)
class NoiseCheck:
    """Chi-square test of the whitened residuals against the declared noise.

    ``chi2 = |W Y|^2`` follows chi-square with ``dof`` degrees of freedom when
    the declared noise is right and the model complete; a small ``p_value``
    says the residuals hold something the noise does not explain.

    Attributes
    ----------
    chi2 : float
        Sum of squares of the whitened residuals [dimensionless].
    dof : int
        Degrees of freedom ``n_res - rank``.
    p_value : float
        Upper tail probability of ``chi2``.
    """

    chi2: float
    dof: int
    p_value: float


@dataclass(frozen=True)
class Outlier:
    """A calibration point whose studentized residual exceeds the threshold.

    Attributes
    ----------
    point : int
        Row of the MeasurementSet.
    posture, site : str
        Its posture label and site name.
    line : int
        Line of the measurements file.
    t : float
        Largest ``|t|`` of its residual rows.
    label : str
        The point in words.
    """

    point: int
    posture: str
    site: str
    line: int
    t: float
    label: str


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Everything an identification produced, SI.

    Attributes
    ----------
    problem : Problem
        The residuals that were fitted.
    initial_model, model : RobotModel
        Initial estimates and the calibrated model.
    estimated : tuple of int
        Indices of the estimated parameters.
    status : Status
        Why Marquardt stopped; ``message`` says it in words.
    message : str
        Why Marquardt stopped, in words.
    iterations : tuple of IterationLog
        ``x`` [SI] and ``ssq`` of the fitted objective (m^2, or dimensionless
        when whitened) of each accepted iteration.
    statistics : FitStatistics
        SI statistics; :meth:`file_statistics` in the file's units.
    covariance : array, shape (m, m)
        Of the estimates (eq. 2.15) [SI].
    std : array, shape (m,)
        Standard errors [SI]; NaN for non-identifiable parameters.
    identifiability : IdentifiabilityReport
        At the solution.
    combinations : tuple of Combination
        Identifiable combinations of the redundant groups, with values and
        standard errors [SI].
    residuals : array, shape (n_res,)
        Unweighted residuals at the solution [m, rad].
    studentized : array, shape (n_res,)
        Internally studentized residuals (dimensionless).
    outlier_threshold : float
        Two-sided Bonferroni bound on ``|studentized|`` (5 % family-wise).
    outliers : tuple of Outlier
        Calibration points whose studentized residual (robust scale) exceeds
        the bound, the excluded ones included; ``point`` indexes the data
        given to ``identify``.
    jacobian_method, loss : str
        ``exact`` or ``numeric``; ``linear``, ``huber`` or ``cauchy``.
    robust_weights : array, shape (n_res,)
        Final IRLS weights of the robust loss (ones for ``linear``).
    base_selection : IdentifiabilityReport, optional
        The analysis that chose the base set (automatic selection only).
    selection_note : str
        How the estimated set was chosen, in words.
    warnings, site_notes : tuple of str
        Conditioning and convergence warnings; verdicts on estimated sites.
    noise_check : NoiseCheck, optional
        Present when a noise was declared (whitened fit).
    excluded : tuple of Outlier
        Points left out of the fit as gross outliers (``point`` indexes the
        data given to ``identify``; ``t`` against the final fit, by prediction error).
    determined : Determination, optional
        How many parameters the data determine, against the model's structure,
        and which are fixed at their initial values and why.
    alerts : tuple of str
        The warnings a user must not miss (excluded points, data that determine
        fewer parameters than the structure allows, residuals many times the
        noise); also in ``warnings``. The command line repeats them on stderr.
    """

    problem: Problem
    initial_model: RobotModel
    model: RobotModel
    estimated: tuple[int, ...]
    status: Status
    message: str
    iterations: tuple[IterationLog, ...]
    statistics: FitStatistics
    covariance: np.ndarray
    std: np.ndarray
    identifiability: IdentifiabilityReport
    combinations: tuple[Combination, ...]
    residuals: np.ndarray
    studentized: np.ndarray
    outlier_threshold: float
    outliers: tuple[Outlier, ...]
    jacobian_method: str
    loss: str
    robust_weights: np.ndarray
    base_selection: IdentifiabilityReport | None = None
    selection_note: str = ""
    warnings: tuple[str, ...] = field(default=())
    site_notes: tuple[str, ...] = field(default=())
    noise_check: NoiseCheck | None = None
    excluded: tuple[Outlier, ...] = field(default=())
    determined: Determination | None = None
    alerts: tuple[str, ...] = field(default=())

    @property
    def converged(self) -> bool:
        """True when Marquardt converged."""
        return self.status.converged

    @property
    def estimated_names(self) -> tuple[str, ...]:
        """Names of the estimated parameters."""
        return tuple(self.model.parameters[i].name for i in self.estimated)

    @property
    def X(self) -> np.ndarray:
        """Weighted Jacobian at the solution, shape (n_res, n_estimated) [m per SI unit]."""
        return self._X  # type: ignore[attr-defined]

    @property
    def objective_scale(self) -> float:
        """SSQ of the fitted objective per SSQ in the file's units.

        ``length_factor ** 2`` for weighted least squares (the residuals are
        metres where the thesis' are file units), 1 for a whitened fit (both
        dimensionless).
        """
        return 1.0 if self.noise_check is not None else self.initial_model.length_factor**2

    def file_ssq(self, ssq: float) -> float:
        """An SSQ of the fitted objective (e.g. an iteration's) in the file's units.

        Parameters
        ----------
        ssq : float
            SSQ of the fitted objective [m^2, or dimensionless when whitened].

        Returns
        -------
        float
            ``ssq / objective_scale`` (Table 2.2's SSQ).
        """
        return ssq / self.objective_scale

    def file_statistics(self) -> FitStatistics:
        """:attr:`statistics` in the model file's units (Table 2.2, RESULT.json).

        Position sums in ``length_unit^2``, attitude sums in rad^2 times the
        attitude weight in the thesis' convention ``[length_unit^2/rad^2]``, as
        the thesis writes them; ``s`` in the unit of the fitted residuals.

        Returns
        -------
        FitStatistics
        """
        st = self.statistics
        L = self.initial_model.length_factor
        w_file = float(self.problem.attitude_weight or 0.0) / L**2
        return replace(
            st,
            ssq=st.ssq / L**2,
            ssq_r=st.ssq_r / L**2,
            ssq_phi=st.ssq_phi * w_file,
            sigma=st.sigma / L,
            sigma_r=st.sigma_r / L,
            sigma_phi=st.sigma_phi * np.sqrt(w_file),
            s=st.s / np.sqrt(self.objective_scale),
        )

    def correlation(self) -> np.ndarray:
        """Correlation matrix of the estimates.

        Returns
        -------
        array, shape (m, m)
            Dimensionless; NaN rows and columns for non-identifiable parameters.
        """
        d = np.sqrt(np.diag(self.covariance))
        with np.errstate(invalid="ignore", divide="ignore"):
            c = self.covariance / np.outer(d, d)
        bad = ~self.identifiability.identifiable
        c[bad, :] = np.nan
        c[:, bad] = np.nan
        return c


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
        if score[i] > thr
    )


def _worst_points(problem: Problem, t: np.ndarray, k: int) -> list[str]:
    score = _point_scores(problem, t)
    order = np.argsort(-score)[:k]
    return [f"{problem.data.point_label(int(i))} |t| = {score[i]:.1f}" for i in order]
