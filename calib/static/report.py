"""Text reports of an identification: Table 2.2 layout, statistics, Appendix C.

Values are shown in the model file's units; angles of attitude residuals and
the Jacobian entries of angle parameters in radians, as the thesis does.
"""

from __future__ import annotations

import numpy as np

from calib.kinematics.model import Quantity, RobotModel
from calib.static.identify import CalibrationResult

__all__ = [
    "convergence_table",
    "estimates_table",
    "format_xtx",
    "statistics_text",
    "xtx_table",
]


def _fmt(v: float, width: int = 12) -> str:
    if not np.isfinite(v):
        return "-".rjust(width)
    return f"{v:{width}.6g}" if abs(v) >= 1e5 or (0 < abs(v) < 1e-3) else f"{v:{width}.5f}"


def convergence_table(result: CalibrationResult, max_columns: int = 8) -> str:
    """Estimates at every iteration with SSQ and sigma, laid out as Table 2.2.

    Parameters
    ----------
    result : CalibrationResult
        The identification.
    max_columns : int
        With more iterations than this the middle ones are omitted.

    Returns
    -------
    str
        Estimates in the model file's units, SSQ and sigma (eqs. 2.8, 2.14)
        in the file's length unit.
    """
    model = result.model
    f = model.unit_factors()
    units = model.unit_labels()
    logs = list(result.iterations)
    if len(logs) > max_columns:
        logs = logs[: max_columns // 2] + logs[-(max_columns - max_columns // 2) :]
    heads = ["Initial" if lg.iteration == 0 else f"Iter {lg.iteration}" for lg in logs]
    heads[-1] = heads[-1] + "*" if result.converged else heads[-1] + "!"
    width = 12
    lines = ["Parameter".ljust(22) + "".join(h.rjust(width) for h in heads)]
    for col, idx in enumerate(result.estimated):
        p = model.parameters[idx]
        label = f"{p.name} ({units[idx]})".ljust(22)
        lines.append(label + "".join(_fmt(lg.x[col] / f[idx], width) for lg in logs))
    n = result.statistics.n_res
    ssq = [result.file_ssq(lg.ssq) for lg in logs]
    lines.append("SSQ".ljust(22) + "".join(_fmt(v, width) for v in ssq))
    lines.append("sigma".ljust(22) + "".join(_fmt(np.sqrt(v / n), width) for v in ssq))
    mark = "* converged" if result.converged else "! not converged"
    lines.append(f"{mark}: {result.message}")
    return "\n".join(lines)


def statistics_text(result: CalibrationResult) -> str:
    """SSQ, sigma, sigma_r, sigma_phi (eqs. 2.6-2.8, 2.12-2.14) and residual checks.

    Parameters
    ----------
    result : CalibrationResult
        The identification.

    Returns
    -------
    str
        The statistics in the model file's units (attitude in rad).
    """
    s = result.file_statistics()
    L = result.model.length_unit
    prob = result.problem
    lines = [
        f"Postures {prob.n_postures}, calibration points {len(prob.data)}, residuals {s.n_res}, "
        f"parameters estimated {len(result.estimated)} (rank {result.identifiability.rank}), "
        f"jacobian {result.jacobian_method}, loss {result.loss}",
        f"SSQ = {s.ssq:.6g}  (SSQ_r = {s.ssq_r:.6g} {L}^2, SSQ_phi = {s.ssq_phi:.6g} rad^2)",
        f"sigma = {s.sigma:.6g}   sigma_r = {s.sigma_r:.6g} {L}   "
        f"sigma_phi = {s.sigma_phi:.6g} rad",
        f"residual std for the covariance s = {s.s:.6g} ({s.dof} degrees of freedom)",
    ]
    if result.outliers:
        out = {o.point for o in result.excluded}
        lines.append(
            f"outliers (|t| > {result.outlier_threshold:.2f}, robust scale; "
            f"{len(out)} left out of the fit):"
        )
        lines += [
            f"  {o.label}: |t| = {o.t:.1f}" + ("  (left out)" if o.point in out else "")
            for o in result.outliers[:20]
        ]
    else:
        lines.append(
            f"no outliers (largest |t| {np.max(np.abs(result.studentized)):.2f} "
            f"<= {result.outlier_threshold:.2f})"
        )
    lines += [f"sites: {v}" for v in result.site_notes]
    lines += [f"warning: {w}" for w in result.warnings]
    return "\n".join(lines)


def estimates_table(result: CalibrationResult) -> str:
    """Final estimates with standard errors (eq. 2.15), and identifiable combinations.

    Parameters
    ----------
    result : CalibrationResult
        The identification.

    Returns
    -------
    str
        A table in the model file's units.
    """
    model = result.model
    f = model.unit_factors()
    units = model.unit_labels()
    init = result.initial_model.vector()
    vals = model.vector()
    lines = [
        "Parameter".ljust(14)
        + "unit".ljust(14)
        + "initial".rjust(14)
        + "estimate".rjust(14)
        + "std".rjust(12)
        + "  note"
    ]
    for col, idx in enumerate(result.estimated):
        p = model.parameters[idx]
        ident = result.identifiability.identifiable[col]
        std = result.std[col] / f[idx] if ident else float("nan")
        note = "" if ident else "not identifiable (redundant)"
        lines.append(
            p.name.ljust(14)
            + units[idx].ljust(14)
            + _fmt(init[idx] / f[idx], 14)
            + _fmt(vals[idx] / f[idx], 14)
            + _fmt(std, 12)
            + "  "
            + note
        )
    if result.combinations:
        lines.append("identifiable combinations of redundant parameters:")
        for c in result.combinations:
            lines.append(f"  {c.expression} = {c.value:.6g} +/- {c.std:.3g}")
    return "\n".join(lines)


def xtx_table(result: CalibrationResult) -> str:
    """``[X]^T [X]`` at the solution, printed like Appendix C.

    Parameters
    ----------
    result : CalibrationResult
        The identification.

    Returns
    -------
    str
        :func:`format_xtx` of the weighted Jacobian at the solution.
    """
    return format_xtx(
        result.X, result.model, result.estimated, row_scale=np.sqrt(result.objective_scale)
    )


def format_xtx(X: np.ndarray, model: RobotModel, indices, *, row_scale: float | None = None) -> str:
    """``[X]^T [X]`` of a Jacobian ``(n_res, len(indices))``, printed like Appendix C.

    Parameters
    ----------
    X : array, shape (n_res, len(indices))
        Weighted Jacobian; rows [m] (or whitened), columns per SI unit.
    model : RobotModel
        Supplies names and the file's length unit.
    indices : sequence of int
        Parameter index of each column.
    row_scale : float, optional
        Size of one row unit in the rows shown: default ``model.length_factor``
        (SI rows shown in the file's length unit, as the thesis' are); 1 for
        whitened rows.

    Returns
    -------
    str
        The matrix with rows per file length unit and columns per file length
        unit for lengths and per radian for angles, as in the thesis.
    """
    idx = list(indices)
    X = np.asarray(X, dtype=float) / (model.length_factor if row_scale is None else row_scale)
    per_length = (Quantity.LENGTH, Quantity.SLOPE_LENGTH)
    f = np.array(
        [model.length_factor if model.parameters[i].quantity in per_length else 1.0 for i in idx]
    )
    A = (X * f).T @ (X * f)
    names = [model.parameters[i].name for i in idx]
    w = 11
    lines = ["".join(n.rjust(w) for n in names)]
    for i, n in enumerate(names):
        lines.append("".join(f"{v:{w}.4g}" for v in A[i]) + "   " + n)
    return "\n".join(lines)
