"""Central-difference Jacobian of a calibration problem's predictions (section 2.3.4).

The reference for the analytic ``[X]`` of
:meth:`calib.static.residuals.Problem.residuals_and_jacobian`, and the
thesis' numeric alternative (``Problem.jacobian(x, "numeric")``). Each step
moves the prediction by about ``cbrt(eps)`` of a joint's rad or m, whatever
the unit of the parameter.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from calib.kinematics.transforms import wrap_angle

if TYPE_CHECKING:  # residuals imports this module at run time
    from calib.static.residuals import Problem

__all__ = ["numeric_jacobian"]


def numeric_jacobian(problem: Problem, x: np.ndarray) -> np.ndarray:
    """Central-difference Jacobian of the predictions of ``problem`` (section 2.3.4).

    Parameters
    ----------
    problem : Problem
        The calibration problem (its residuals are differenced).
    x : array, shape (n_estimated,)
        Estimated parameter values [SI].

    Returns
    -------
    array, shape (n_res, n_estimated)
        ``d predicted / d x`` as :meth:`Problem.jacobian`: position rows
        [m per SI unit], attitude rows [rad per SI unit].
    """
    x = np.asarray(x, dtype=float)
    params = [problem.model.parameters[i] for i in problem.estimate]
    h = np.empty(len(x))
    for j, p in enumerate(params):
        # the step moves a joint by about cbrt(eps) rad or m, as for theta0
        typical = max(abs(x[j]), 1.0)
        if p.kind == "compliance":  # a deflection of about cbrt(eps) rad or m
            col = list(problem._compliance.terms).index(p.index)  # type: ignore[attr-defined]
            tmax = np.max(np.abs(problem._compliance.tau[:, col]))  # type: ignore[attr-defined]
            typical = max(abs(x[j]), 1.0 / tmax) if tmax > 0 else typical
        if p.kind in ("k", "poly"):
            power = 1 if p.kind == "k" else p.component
            vmax = np.max(np.abs(problem.data.readings[:, p.slot - 1])) ** power
            if vmax > 0:
                typical = max(abs(x[j]), 1.0 / vmax)
        h[j] = np.cbrt(np.finfo(float).eps) * typical
    X = np.empty((problem.n_residuals, len(x)))
    for j in range(len(x)):
        xp, xm = x.copy(), x.copy()
        xp[j] += h[j]
        xm[j] -= h[j]
        # residual = measured - predicted, so d(predicted) = -(d residual)
        diff = problem.residuals(xm) - problem.residuals(xp)
        if problem.attitude_form == "euler":
            att = ~problem.rows.is_position
            diff[att] = wrap_angle(diff[att])
        X[:, j] = diff / (2.0 * h[j])
    return X
