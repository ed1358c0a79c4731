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
from dataclasses import replace

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel
from calib.static.assemble import assemble_result
from calib.static.base import BaseSelection, fit_problem, select_from_problem
from calib.static.determined import Determination, determination
from calib.static.fit_result import (
    THESIS_ITERATION_LIMIT,
    CalibrationResult,
    Combination,
    NoiseCheck,
    Outlier,
)
from calib.static.fitting import Fitter, check_options, ssq_floor
from calib.static.identifiability import analyze
from calib.static.linalg import ScaledSVD, scaled_svd
from calib.static.marquardt import IterationLog
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel, fit_weighting
from calib.static.residuals import Problem, thesis_attitude_weight
from calib.static.screening import exclude, screen
from calib.static.selection import parse_selection
from calib.static.threads import limited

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


@limited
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
    keep_outliers: bool = False,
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
        Family-wise false-alarm rate of the outlier flags (robust scale,
        :mod:`calib.static.outliers`).
    keep_outliers : bool
        ``False`` (default): points flagged as gross outliers are left out and
        the fit repeated without them (:mod:`calib.static.fitting`; they are
        listed in ``CalibrationResult.excluded``). ``True``: every point stays
        in the fit, flagged points are only reported.
    callback : callable, optional
        Receives each accepted :class:`IterationLog` (SI objective) as it is
        accepted (progress display).

    Returns
    -------
    CalibrationResult

    Raises
    ------
    CalibInputError
        For bad options or data, for data that determine no parameter or
        leave no degree of freedom, and for residuals that overflow.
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
    everything = tuple(range(len(model.parameters)))
    probe = _chosen_problem(params, model, data, everything, options)
    if probe is None:
        probe = fit_problem(model, data, everything, **options)  # type: ignore[arg-type]
    data = probe.data
    plain = None
    if params is None or noise is not None:  # a bad noise declaration is refused here
        try:
            plain = fit_weighting(probe, probe.initial(), noise)
        except ValueError as e:
            raise CalibInputError(str(e)) from None
    base_report = None
    note = ""
    check_options(rank_rtol, outlier_alpha)
    if params is None:
        assert plain is not None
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
    fit = Fitter(problem, noise, jacobian, loss, max_iter, ftol, xtol, rank_rtol, callback)
    first = fit(problem, problem.initial(), first=_selection_start(params, fit, problem))
    # the solution's Jacobian factored once: the determination, the screen and the result use it
    svd = scaled_svd(first.sol.X, rank_rtol)
    determined = _determination(problem, params, first.sol.X, rank_rtol, svd)
    _check_determined(problem, determined)
    final, screened = first, None
    excluded: tuple[tuple[int, float], ...] = ()
    if not keep_outliers and first.sol.status.converged:
        screened = screen(fit, first, outlier_alpha, svd)
        if screened.excluded.any():
            final, excluded, why = exclude(fit, first, screened, outlier_alpha)
            if why:
                screened = replace(screened, kept_reason=why)
            elif final is not first:  # the first fit's iterations, then the refit's
                logs = first.logs + tuple(
                    IterationLog(len(first.logs) + k, lg.x, lg.ssq, lg.lam, lg.step, lg.evaluations)
                    for k, lg in enumerate(final.logs[1:])
                )
                final = replace(final, logs=logs)
    return assemble_result(
        final.problem,
        model,
        final.sol,
        final.logs,
        final.apply,
        final.plain,
        final.w_rob,
        jacobian=jacobian,
        loss=loss,
        rtol=rank_rtol,
        alpha=outlier_alpha,
        ssq_floor=ssq_floor(final.problem, final.apply),
        base_report=base_report,
        note=note,
        excluded=tuple(_point(probe.data, i, t) for i, t in excluded),
        screening=screened,
        determined=determined,
        noise=noise,
        point_index=_kept_points(len(probe.data), [i for i, _ in excluded]),
        svd=svd if final is first else None,
    )


def _kept_points(n: int, excluded: list[int]) -> np.ndarray:
    """``np.setdiff1d(np.arange(n), excluded)`` (indices in range) without ``np.unique``.

    The same sorted int array; ``np.unique``'s first call imports ``numpy.ma``.
    """
    keep = np.ones(n, bool)
    keep[np.asarray(excluded, dtype=np.intp)] = False
    return np.flatnonzero(keep)


def _chosen_problem(params, model, data, everything, options) -> Problem | None:
    """The base selection's problem when it is the one ``identify`` would build, else None.

    Same model and data objects, every parameter a candidate, no extra weights
    and the same residual options: building it again would give the same
    rows, weights and layout.
    """
    if not isinstance(params, BaseSelection):
        return None
    chosen = params.problem
    w = options["attitude_weight"]
    same = (
        chosen.model is model
        and chosen.data is data
        and chosen.estimate == everything
        and not options["site_weights"]
        and not options["posture_weights"]
        and chosen.use_position == options["use_position"]
        and chosen.use_attitude == options["use_attitude"]
        and chosen.attitude_form == options["attitude_form"]
        and chosen.attitude_weight == (thesis_attitude_weight(model) if w is None else float(w))
    )
    return chosen if same else None


def _selection_start(params, fit: Fitter, problem: Problem):
    """The base selection's weighted residuals and Jacobian at the start, for the fit.

    Used when they are what the fit would evaluate: the same evaluation
    method and the same weighting at the initial estimates (every column of
    the fit's Jacobian is a column of the selection's, computed alike).
    """
    if not isinstance(params, BaseSelection) or params.residuals is None:
        return None
    if params.method != fit.jacobian or params.weighting is None:
        return None
    chosen = params.problem
    if not np.array_equal(problem.initial(), chosen.initial()[_columns(chosen, problem)]):
        return None
    plain = fit.weighting(problem, problem.initial())
    given = params.weighting
    if not _same_weighting(plain, given):
        return None
    # take: the same C-ordered copy as fancy indexing, four times faster on a tall matrix
    X = np.ascontiguousarray(np.take(params.jacobian, _columns(chosen, problem), axis=1))
    return plain, params.residuals.copy(), X


def _columns(chosen: Problem, problem: Problem) -> list[int]:
    where = {p: i for i, p in enumerate(chosen.estimate)}
    return [where[p] for p in problem.estimate]


def _same_weighting(a, b) -> bool:
    if not np.array_equal(a.sw, b.sw) or (a.W is None) != (b.W is None) or a.sr is not None:
        return False
    if a.W is None:
        return True
    return a.W.shape == b.W.shape and (a.W != b.W).nnz == 0


def _point(d: MeasurementSet, i: int, t: float) -> Outlier:
    return Outlier(i, d.posture[i], d.site[i], int(d.lines[i]), t, d.point_label(i))


def _check_determined(problem: Problem, determined: Determination) -> None:
    """No parameter determined, or no degree of freedom left: an input error."""
    src = problem.data.source
    if determined.rank == 0:
        raise CalibInputError(
            f"{src}: the data determine no parameter (the weighted Jacobian is zero: all "
            "weights zero, or a declared noise so large that no measurement counts)"
        )
    rows = int(np.count_nonzero(problem.row_weights > 0))
    if rows <= determined.rank:
        raise CalibInputError(
            f"{src}: no degrees of freedom left: {rows} residuals of nonzero weight for "
            f"{determined.rank} determined parameter directions ({problem.n_postures} postures); "
            "the fit would reproduce the data exactly and say nothing about its errors: "
            "measure more postures"
        )


def _determination(
    problem: Problem, params, X: np.ndarray, rtol: float, svd: ScaledSVD
) -> Determination:
    """What the data determine among the candidates (automatic base set or the selection).

    For a given selection, from the fitted Jacobian ``X`` of its columns
    (``svd`` its factorization).
    """
    if isinstance(params, BaseSelection):
        return params.determined
    names = tuple(problem.model.parameters[i].name for i in problem.estimate)
    factors = problem.model.unit_factors()[list(problem.estimate)]
    rep = analyze(X, names, unit_factors=factors, rtol=rtol, factor=svd)
    return determination(problem, rep, problem.estimate, rtol)
