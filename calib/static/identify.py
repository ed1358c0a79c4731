"""Static calibration: identify kinematic parameters from measured poses.

:func:`identify` is the thesis' identification phase (section 2.3.2): it
sets up the residuals of eqs. 2.6-2.8 for the chosen measured quantities and
weights, selects the parameters (given, or a base set chosen automatically
from the identifiability analysis), runs Marquardt's algorithm (eq. 2.9),
and returns the estimates with their covariance (eq. 2.15), the fit
statistics (eqs. 2.12-2.14), studentized residuals and outlier flags, and the
identifiability report at the solution.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import stats as sp_stats

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel
from calib.static.identifiability import IdentifiabilityReport, analyze, format_combination
from calib.static.marquardt import IterationLog, MarquardtResult, Status, marquardt
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel, whitening_matrix
from calib.static.residuals import Problem
from calib.static.selection import parse_selection, preference_order
from calib.static.sites import site_verdicts
from calib.static.statistics import (
    FitStatistics,
    covariance,
    fit_statistics,
    outlier_threshold,
    studentized_residuals,
)

__all__ = ["CalibrationResult", "Combination", "Outlier", "identify"]

LOSSES = ("linear", "huber", "cauchy")
#: tuning constants giving 95 % efficiency at the Gaussian
_LOSS_C = {"huber": 1.345, "cauchy": 2.385}
#: the thesis reads more iterations than this as a malfunction or data error
THESIS_ITERATION_LIMIT = 6


@dataclass(frozen=True)
class Combination:
    """An identifiable combination of redundant parameters, with its estimate.

    ``value = sum coefficients_j * p_j`` in the model file's units.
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
    """

    chi2: float
    dof: int
    p_value: float


@dataclass(frozen=True)
class Outlier:
    """A calibration point whose studentized residual exceeds the threshold."""

    point: int
    posture: str
    site: str
    line: int
    t: float
    label: str


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Everything an identification produced.

    Parameter values are SI; :meth:`table` and the JSON writer convert to
    the model file's units.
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

    @property
    def converged(self) -> bool:
        return self.status.converged

    @property
    def estimated_names(self) -> tuple[str, ...]:
        return tuple(self.model.parameters[i].name for i in self.estimated)

    @property
    def X(self) -> np.ndarray:
        """Weighted Jacobian at the solution, shape (n_res, n_estimated) [file units / SI]."""
        return self._X  # type: ignore[attr-defined]

    def correlation(self) -> np.ndarray:
        """Correlation matrix of the estimates (NaN rows for non-identifiable ones)."""
        d = np.sqrt(np.diag(self.covariance))
        with np.errstate(invalid="ignore", divide="ignore"):
            c = self.covariance / np.outer(d, d)
        bad = ~self.identifiability.identifiable
        c[bad, :] = np.nan
        c[:, bad] = np.nan
        return c


def _robust_weights(r: np.ndarray, loss: str) -> np.ndarray:
    """IRLS weights ``psi(u) / u`` with ``u = r / (c * scale)``, MAD scale."""
    scale = 1.4826 * np.median(np.abs(r))
    if scale <= 0:
        return np.ones_like(r)
    u = np.abs(r) / (_LOSS_C[loss] * scale)
    if loss == "huber":
        return np.minimum(1.0, 1.0 / np.maximum(u, 1e-300))
    return 1.0 / (1.0 + u**2)


def identify(
    model: RobotModel,
    data: MeasurementSet,
    *,
    params: str | Sequence[int] | None = None,
    jacobian: str = "exact",
    use_position: bool = True,
    use_attitude: bool = True,
    attitude_form: str = "euler",
    attitude_weight: float = 1.0,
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
        Initial estimates (nominal values) and the structure.
    data : MeasurementSet
    params : str or sequence of int, optional
        Parameters to estimate: a selection specification (``"1-3,7-9,43-46"``,
        names, ``"case:5"``) or parameter indices. ``None`` chooses a base set
        of identifiable parameters automatically and fixes the rest.
    jacobian : {"exact", "numeric"}
        Analytic partial derivatives or central differences (section 2.3.4).
    use_position, use_attitude : bool
        Which measured quantities enter the fit.
    attitude_form : {"euler", "matrix"}
        The two residual forms of section 2.3.4.
    attitude_weight : float
        Weight of attitude rows [rad^-2] relative to position rows
        [length_unit^-2]; per-point weights come from ``data.weight``.
    site_weights, posture_weights : dict, optional
        Extra weight factors by site name and by posture label (section
        2.3.2: a posture or a site that is measured less precisely counts
        less); they multiply ``data.weight``.
    noise : NoiseModel, optional
        Declared measurement noise (instrument and servo holding): residuals
        are whitened posture by posture (:mod:`calib.static.noise`), the covariance
        is honest for errors correlated within a posture, and the result
        carries a chi-square check of the residuals against the declaration.
    loss : {"linear", "huber", "cauchy"}
        Robust loss by iteratively reweighted least squares with a MAD scale.
    max_iter, ftol, xtol : Marquardt stopping criteria (:mod:`calib.static.marquardt`).
    rank_rtol : float
        Relative singular-value threshold for rank and redundancy.
    outlier_alpha : float
        Family-wise false-alarm rate of the outlier flags.
    callback : callable, optional
        Receives each accepted :class:`IterationLog` (progress display).
    """
    if loss not in LOSSES:
        raise CalibInputError(f"loss: expected one of {', '.join(LOSSES)}, got {loss!r}")
    if jacobian not in ("exact", "numeric"):
        raise CalibInputError(f"jacobian: expected 'exact' or 'numeric', got {jacobian!r}")
    try:
        data = data.reweighted(site_weights, posture_weights)
    except ValueError as e:
        raise CalibInputError(str(e)) from None
    try:
        probe = Problem(
            model,
            data,
            tuple(range(len(model.parameters))),
            use_position,
            use_attitude,
            attitude_form,
            attitude_weight,
        )
    except ValueError as e:
        if isinstance(e, CalibInputError):
            raise
        raise CalibInputError(str(e)) from None
    names = model.parameter_names
    factors = model.unit_factors()
    sqrt_w = np.sqrt(probe.row_weights)
    try:
        W = None if noise is None else whitening_matrix(probe, probe.initial(), noise)
    except ValueError as e:
        raise CalibInputError(str(e)) from None
    plain = _whitener(sqrt_w, W)
    base_report = None
    note = ""
    first = None
    if params is None:
        Y_all, X_all = probe.evaluate(probe.initial(), jacobian)
        Y_all, X_all = plain(Y_all), plain(X_all)
        base_report = analyze(
            X_all,
            names,
            unit_factors=factors,
            preference=np.array(preference_order(model)),
            rtol=rank_rtol,
        )
        estimated = base_report.base
        note = _base_note(base_report, model)
        first = (Y_all, X_all[:, list(estimated)])
    elif isinstance(params, str):
        estimated = parse_selection(model, params)
    else:
        estimated = tuple(sorted(int(i) for i in params))
    if not estimated:
        raise CalibInputError("--params: no parameter selected")
    problem = Problem(
        model, data, estimated, use_position, use_attitude, attitude_form, attitude_weight
    )
    m = len(estimated)
    if problem.n_residuals <= m:
        rows = problem.n_residuals // max(problem.n_postures, 1)
        raise CalibInputError(
            f"{data.source}: too few postures for {m} parameters: {problem.n_postures} postures "
            f"give {problem.n_residuals} residuals ({rows} per posture), more than {m} are needed "
            f"(thesis 2.3.1: more than m/6 postures when all six pose quantities are measured)"
        )

    def run(apply, x0: np.ndarray, first=None) -> MarquardtResult:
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
            first=first,
        )

    sol = run(plain, problem.initial(), first)
    logs = list(sol.iterations)
    if W is not None and sol.status.converged:
        # the joint derivatives in the noise covariance, taken at the solution
        W = whitening_matrix(problem, sol.x, noise)
        plain = _whitener(sqrt_w, W)
        sol = run(plain, sol.x)
        logs += [_renumber(lg, len(logs)) for lg in sol.iterations[1:]]
    apply = plain
    w_rob = np.ones(problem.n_residuals)
    if loss != "linear":
        for _ in range(20):
            w_new = _robust_weights(plain(problem.residuals(sol.x)), loss)
            apply = _whitener(sqrt_w, W, np.sqrt(w_new))
            sol = run(apply, sol.x)
            logs += [_renumber(lg, len(logs)) for lg in sol.iterations[1:]]
            done = np.max(np.abs(w_new - w_rob)) < 1e-6
            w_rob = w_new
            if done:
                break
    return _finish(
        problem,
        model,
        estimated,
        sol,
        tuple(logs),
        apply,
        plain,
        W is not None,
        w_rob,
        jacobian,
        loss,
        rank_rtol,
        outlier_alpha,
        base_report,
        note,
    )


def _whitener(sw: np.ndarray, W=None, sr: np.ndarray | None = None):
    """``A -> sr * W (sw * A)`` for residual vectors (n,) and Jacobians (n, m)."""

    def apply(A: np.ndarray) -> np.ndarray:
        A = A * (sw if A.ndim == 1 else sw[:, None])
        if W is not None:
            A = W @ A
        if sr is not None:
            A = A * (sr if A.ndim == 1 else sr[:, None])
        return A

    return apply


def _row_scales(problem: Problem, st: FitStatistics) -> np.ndarray:
    """Residual scale of each row: position and attitude rows separately.

    Unless the attitude weight balances them, position and attitude residuals
    have different spreads; one pooled scale would flag the wider kind.
    Each kind's SSQ is shared out over its rows' part of the degrees of freedom.
    """
    pos = problem.rows.is_position
    share = st.dof / st.n_res
    s_r = np.sqrt(st.ssq_r / (st.n_position_rows * share)) if st.n_position_rows else 0.0
    s_phi = np.sqrt(st.ssq_phi / (st.n_attitude_rows * share)) if st.n_attitude_rows else 0.0
    return np.where(pos, s_r, s_phi)


def _renumber(log: IterationLog, offset: int) -> IterationLog:
    return IterationLog(offset, log.x, log.ssq, log.lam, log.step, log.evaluations)


def _ssq_floor(problem: Problem, apply) -> float:
    """SSQ that rounding alone produces: the fit is exact below it."""
    L = problem.model.length_factor
    scale = max(1.0, float(np.nanmax(np.abs(problem.data.position), initial=0.0)) / L)
    e = apply(np.full(problem.n_residuals, 100.0 * np.finfo(float).eps * scale))
    return float(e @ e)


def _base_note(rep: IdentifiabilityReport, model: RobotModel) -> str:
    chosen = rep.base_names()
    fixed = [n for i, n in enumerate(rep.names) if i not in set(rep.base)]
    lines = [
        f"Automatic base set: {len(chosen)} of {rep.n_params} parameters estimated "
        f"(rank {rep.rank} of the column-scaled Jacobian at the initial estimates, chosen by "
        "QR with column pivoting; ties go to a1 b1 c1, then offsets and slopes, then "
        "lengths, then angles, by thesis number).",
        "  estimated: " + " ".join(chosen),
    ]
    if fixed:
        lines.append("  fixed at their initial values, because the data cannot separate them:")
        for g in rep.groups:
            dropped = [n for n in g.names if n in fixed]
            if dropped:
                kept = [n for n in g.names if n not in fixed]
                carried = f" (carried by {', '.join(kept)})" if kept else ""
                lines.append(f"    {', '.join(dropped)}{carried}; {g.describe()}")
    sites = site_verdicts(rep, model)
    if sites:
        lines.append("  measurement sites with estimated coordinates:")
        lines += [f"    {v}" for v in sites]
    return "\n".join(lines)


def _finish(
    problem,
    model0,
    estimated,
    sol,
    logs,
    apply,
    plain,
    whitened,
    w_rob,
    jacobian,
    loss,
    rtol,
    alpha,
    base_report,
    note,
) -> CalibrationResult:
    est = list(estimated)
    model = model0.with_vector(problem.full_vector(sol.x))
    # the last Marquardt evaluation was at the solution, with these weights
    Yw, Xw = sol.Y, sol.X
    Y_raw = problem.residuals(sol.x)
    names = tuple(model.parameters[i].name for i in est)
    factors = model.unit_factors()[est]
    rep = analyze(Xw, names, unit_factors=factors, rtol=rtol)
    # thesis statistics on the data-weighted residuals (file units), the residual
    # scale of the covariance on what the fit minimized
    Y_data = Y_raw * np.sqrt(problem.row_weights)
    stats_ = fit_statistics(Y_data, problem.rows.is_position, rep.rank)
    if stats_.dof > 0:
        stats_ = replace(stats_, s=float(np.sqrt(Yw @ Yw / stats_.dof)))
    cov, _ = covariance(Xw, stats_.s, rtol)
    std = np.where(rep.identifiable, np.sqrt(np.clip(np.diag(cov), 0, None)), np.nan)
    combos = _combinations(rep, model, est, cov)
    # outliers: residuals without robust down-weighting against the fit's scale
    exact = float(Yw @ Yw) <= _ssq_floor(problem, apply)
    noise_check = None
    if whitened:
        Yp = plain(Y_raw)
        chi2 = float(Yp @ Yp)
        noise_check = NoiseCheck(chi2, stats_.dof, float(sp_stats.chi2.sf(chi2, stats_.dof)))
    if stats_.dof > 0 and not exact:
        if whitened:
            t = studentized_residuals(plain(Y_raw), Xw, stats_.s, rtol)
        else:
            t = studentized_residuals(Y_data, Xw, _row_scales(problem, stats_), rtol)
    else:  # rounding noise only: nothing to studentize against
        t = np.zeros_like(Yw)
    thr = outlier_threshold(len(t), alpha)
    outliers = _outliers(problem, t, thr)
    status = sol.status
    message = status.value
    warnings = []
    if not status.converged:
        worst = _worst_points(problem, t, 5)
        message = (
            f"did not converge ({status.value}) after {len(logs) - 1} iterations; the thesis "
            "reads this as a malfunction or a data error. Largest studentized residuals: "
            + "; ".join(worst)
        )
    elif len(logs) - 1 > THESIS_ITERATION_LIMIT and loss == "linear":
        warnings.append(
            f"converged only after {len(logs) - 1} iterations (the thesis expects 3-4 and reads "
            f"more than {THESIS_ITERATION_LIMIT} as a malfunction or a data error)"
        )
    if outliers:
        warnings.append(
            f"{len(outliers)} calibration point(s) with |t| > {thr:.2f} (family-wise false-alarm "
            f"rate {alpha:g}): " + "; ".join(o.label for o in outliers[:10])
        )
    if rep.rank < len(est):
        warnings.append(
            f"{len(est) - rep.rank} redundant direction(s) among the estimated parameters: "
            "they were left at their minimum-norm values and have no standard error"
        )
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


def _outliers(problem: Problem, t: np.ndarray, thr: float) -> tuple[Outlier, ...]:
    score = _point_scores(problem, t)
    order = np.argsort(-score)
    d = problem.data
    return tuple(
        Outlier(
            int(i), d.posture[i], d.site[i], int(d.lines[i]), float(score[i]), d.point_label(int(i))
        )
        for i in order
        if score[i] > thr
    )


def _worst_points(problem: Problem, t: np.ndarray, k: int) -> list[str]:
    score = _point_scores(problem, t)
    order = np.argsort(-score)[:k]
    return [f"{problem.data.point_label(int(i))} |t| = {score[i]:.1f}" for i in order]
