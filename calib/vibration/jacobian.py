"""The Jacobian the vibrational decomposition uses: a calibration problem's measured positions.

Thesis eq. 3.2 takes ``[X]`` from the final iteration of the static
calibration; :func:`measured_site_jacobian` gives its unweighted position rows
(:attr:`CalibrationResult.X` is weighted, so not this).
"""

from __future__ import annotations

import numpy as np

from calib.errors import CalibInputError
from calib.static.residuals import Problem

__all__ = ["measured_site_jacobian"]


def measured_site_jacobian(result_or_problem, x: np.ndarray | None = None) -> np.ndarray:
    """Unweighted Jacobian of a calibration problem's measured site positions, SI.

    The position rows of :meth:`Problem.jacobian` (eq. 2.11), which is SI:
    the rows of :func:`calib.kinematics.jacobian.site_jacobian` for the points
    of the problem with a measured position, stacked.

    Parameters
    ----------
    result_or_problem : Problem or CalibrationResult
        The calibration problem (its measured positions, point by point), or a
        result, whose problem is used.
    x : array, shape (n_estimated,), optional
        Values [SI] of the estimated parameters at which to linearize; default
        the problem's initial values, or the result's estimates (the thesis
        uses the Jacobian of the final static iteration).

    Returns
    -------
    array, shape (3 n_position_points, n_estimated)
        ``d position / d parameter`` [m/m, m/rad, m per reading unit for ``k``],
        rows ``x, y, z`` (world frame) of each point with a measured position,
        in the order of ``problem.data``; attitude rows are left out.
    """
    if isinstance(result_or_problem, Problem):
        problem = result_or_problem
        default = problem.initial()
    else:
        found = getattr(result_or_problem, "problem", None)
        model = getattr(result_or_problem, "model", None)
        if not isinstance(found, Problem) or model is None:
            raise CalibInputError(
                "measured_site_jacobian: expected a calib Problem or CalibrationResult, got "
                f"{type(result_or_problem).__name__}"
            )
        problem = found
        default = model.vector()[list(problem.estimate)]
    xv = default if x is None else np.asarray(x, dtype=float)
    if xv.shape != (len(problem.estimate),):
        raise CalibInputError(
            f"x: expected {len(problem.estimate)} estimated parameter values [SI], "
            f"got shape {xv.shape}"
        )
    pos = problem.rows.is_position
    if not pos.any():
        raise CalibInputError(
            "measured_site_jacobian: the problem has no position rows (use_position=False or "
            "no measured positions)"
        )
    return problem.jacobian(xv)[pos]
