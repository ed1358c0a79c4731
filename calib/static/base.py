"""Base-set selection: which parameters the data can estimate, as a step of its own.

Redundant parameters make ``[X]^T [X]`` singular (thesis sections 2.3.5.3,
2.4, Appendix C). :func:`select_base` evaluates the weighted (or whitened)
Jacobian of the candidates at the initial estimates, exactly as the
identification will weight it, and chooses a maximal identifiable subset by
QR with column pivoting on the column-scaled Jacobian
(:func:`calib.static.identifiability.analyze`). ``calbench identifiability``
and ``calbench calibrate`` both call it, and
:func:`calib.static.identify.identify` accepts its :class:`BaseSelection`,
so the two can never choose differently.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel
from calib.static.determined import Determination, determination
from calib.static.fitting import check_finite
from calib.static.identifiability import IdentifiabilityReport, RedundantGroup, analyze
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel, Weighting, fit_weighting
from calib.static.registration import registration_verdicts
from calib.static.residuals import Problem
from calib.static.selection import parse_selection, preference_order
from calib.static.sites import site_verdicts
from calib.static.threads import limited

__all__ = ["BaseSelection", "fit_problem", "select_base"]


@dataclass(frozen=True, eq=False)
class BaseSelection:
    """A base set of parameters chosen from the identifiability analysis.

    Attributes
    ----------
    rank : int
        Numerical rank of the candidates' column-scaled Jacobian.
    indices : tuple of int
        Chosen parameters (indices into ``model.parameters``), ascending.
    names : tuple of str
        Their names.
    candidates : tuple of int
        The parameters that were analysed.
    fixed : tuple of str
        Candidates left at their initial values.
    groups : tuple of RedundantGroup
        Redundancy groups of the candidates, each with its identifiable
        combinations (coefficients on file-unit values).
    report : IdentifiabilityReport
        The analysis the choice was read from.
    note : str
        The choice in words (printed by ``calbench calibrate``).
    problem : Problem
        The candidates' problem (data with site and posture weights applied).
    jacobian : array, shape (n_res, len(candidates))
        The weighted (or whitened) Jacobian at the initial estimates that was
        analysed [m per SI unit, or per SI unit when whitened].
    whitened : bool
        True when a declared noise whitened the rows.
    determined : Determination
        The rank against the model's structure, and what is fixed and why.
    residuals : array, shape (n_res,), optional
        The weighted residuals at the initial estimates, evaluated with
        ``jacobian`` (:func:`calib.static.identify.identify` starts from them
        and from ``jacobian`` instead of evaluating both again).
    weighting : Weighting, optional
        The row weighting that was applied.
    method : str
        How ``jacobian`` was evaluated (``"exact"`` or ``"numeric"``).
    """

    rank: int
    indices: tuple[int, ...]
    names: tuple[str, ...]
    candidates: tuple[int, ...]
    fixed: tuple[str, ...]
    groups: tuple[RedundantGroup, ...]
    report: IdentifiabilityReport
    note: str
    problem: Problem
    jacobian: np.ndarray
    whitened: bool
    determined: Determination
    residuals: np.ndarray | None = None
    weighting: Weighting | None = None
    method: str = "exact"


def _candidates(model: RobotModel, params) -> tuple[int, ...]:
    if params is None:
        return tuple(range(len(model.parameters)))
    if isinstance(params, str):
        return parse_selection(model, params)
    return tuple(sorted(int(i) for i in params))


def fit_problem(
    model: RobotModel,
    data: MeasurementSet,
    estimate: tuple[int, ...],
    *,
    use_position: bool = True,
    use_attitude: bool = True,
    attitude_form: str = "euler",
    attitude_weight: float | None = None,
    site_weights: dict[str, float] | None = None,
    posture_weights: dict[str, float] | None = None,
) -> Problem:
    """The :class:`Problem` of a fit, with site and posture weights applied.

    Parameters
    ----------
    model : RobotModel
        Structure and initial values.
    data : MeasurementSet
        Calibration points [SI].
    estimate : tuple of int
        Indices of the parameters to estimate.
    use_position, use_attitude, attitude_form, attitude_weight
        As for :class:`Problem` (``attitude_weight`` [m^2/rad^2]).
    site_weights, posture_weights : dict, optional
        Extra weight factors by site name and posture label (section 2.3.2).

    Returns
    -------
    Problem

    Raises
    ------
    CalibInputError
        For unknown sites or postures, or data that do not fit the model.
    """
    try:
        data = data.reweighted(site_weights, posture_weights)
        return Problem(
            model, data, estimate, use_position, use_attitude, attitude_form, attitude_weight
        )
    except ValueError as e:
        if isinstance(e, CalibInputError):
            raise
        raise CalibInputError(str(e)) from None


def select_base(
    model: RobotModel,
    data: MeasurementSet,
    *,
    params: str | Sequence[int] | None = None,
    noise: NoiseModel | None = None,
    jacobian: str = "exact",
    use_position: bool = True,
    use_attitude: bool = True,
    attitude_form: str = "euler",
    attitude_weight: float | None = None,
    site_weights: dict[str, float] | None = None,
    posture_weights: dict[str, float] | None = None,
    rank_rtol: float = 1e-8,
) -> BaseSelection:
    """Choose a base set of identifiable parameters at the initial estimates.

    Parameters
    ----------
    model : RobotModel
        Structure and initial values [SI].
    data : MeasurementSet
        Calibration points [SI].
    params : str or sequence of int, optional
        Candidates: a selection specification (``"1-3,7-9"``, names,
        ``"case:5"``) or parameter indices; default every parameter.
    noise : NoiseModel, optional
        Declared noise: the Jacobian is whitened as the fit will whiten it.
    jacobian : {"exact", "numeric"}
        Analytic derivatives or central differences (section 2.3.4).
    use_position, use_attitude, attitude_form, attitude_weight
        The residuals, as for :func:`calib.static.identify.identify`
        (``attitude_weight`` [m^2/rad^2], default the thesis' convention).
    site_weights, posture_weights : dict, optional
        Extra weight factors by site and posture (section 2.3.2).
    rank_rtol : float
        Relative singular-value threshold for rank and redundancy.

    Returns
    -------
    BaseSelection
    """
    cand = _candidates(model, params)
    if not cand:
        raise CalibInputError("--params: no parameter selected")
    problem = fit_problem(
        model,
        data,
        cand,
        use_position=use_position,
        use_attitude=use_attitude,
        attitude_form=attitude_form,
        attitude_weight=attitude_weight,
        site_weights=site_weights,
        posture_weights=posture_weights,
    )
    try:
        weighting = fit_weighting(problem, problem.initial(), noise)
    except ValueError as e:
        raise CalibInputError(str(e)) from None
    return select_from_problem(problem, weighting, jacobian, rank_rtol)


@limited
def select_from_problem(
    problem: Problem, weighting: Weighting, jacobian: str = "exact", rank_rtol: float = 1e-8
) -> BaseSelection:
    """:func:`select_base` on a prepared problem and weighting.

    Parameters
    ----------
    problem : Problem
        Its ``estimate`` are the candidates.
    weighting : Weighting
        Row scaling of the fit (:func:`calib.static.noise.fit_weighting`).
    jacobian : {"exact", "numeric"}
        How the Jacobian is evaluated.
    rank_rtol : float
        Relative singular-value threshold.

    Returns
    -------
    BaseSelection

    Raises
    ------
    CalibInputError
        For a threshold outside (0, 1) and for data that determine no parameter.
    """
    if not (np.isfinite(rank_rtol) and 0.0 < rank_rtol < 1.0):
        raise CalibInputError(f"rank_rtol: expected a number in (0, 1), got {rank_rtol!r}")
    model = problem.model
    cand = problem.estimate
    if jacobian not in ("exact", "numeric"):
        raise ValueError(f"jacobian method: expected 'exact' or 'numeric', got {jacobian!r}")
    # the residuals come with the exact Jacobian at no cost: the fit starts from both
    Y0, X0 = problem.evaluate(problem.initial(), jacobian)
    X = weighting(X0, own=True)
    del X0
    check_finite(problem.data.source, X, None, " at the initial estimates")
    names = tuple(model.parameters[i].name for i in cand)
    rep = analyze(
        X,
        names,
        unit_factors=model.unit_factors()[list(cand)],
        preference=np.array(preference_order(model))[list(cand)],
        rtol=rank_rtol,
    )
    if rep.rank == 0:
        raise CalibInputError(
            f"{problem.data.source}: the data determine no parameter (the weighted Jacobian is "
            "zero: all weights zero, or a declared noise so large that no measurement counts)"
        )
    chosen = tuple(cand[i] for i in rep.base)
    fixed = tuple(n for i, n in enumerate(names) if i not in set(rep.base))
    return BaseSelection(
        rank=rep.rank,
        indices=chosen,
        names=tuple(model.parameters[i].name for i in chosen),
        candidates=tuple(cand),
        fixed=fixed,
        groups=rep.groups,
        report=rep,
        note=_base_note(rep, model),
        problem=problem,
        jacobian=X,
        whitened=weighting.whitened,
        determined=determination(problem, rep, chosen, rank_rtol),
        residuals=weighting(Y0),
        weighting=weighting,
        method=jacobian,
    )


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
    lines.append("  registration (estimated by default):")
    lines += [f"    {v}" for v in registration_verdicts(rep, model)]
    sites = site_verdicts(rep, model)
    if sites:
        lines.append("  measurement sites with estimated coordinates:")
        lines += [f"    {v}" for v in sites]
    return "\n".join(lines)
