"""The ``calbench-result/1`` record of an identification (RESULT.json).

Contract (documented in the README): ``format``, ``converged``, ``status``,
``message``, ``iterations`` (each with ``iteration``, ``ssq``, ``sigma``,
``lambda`` and the estimated ``parameters``), ``sigma``, ``sigma_r``,
``sigma_phi``, ``ssq``, ``ssq_r``, ``ssq_phi``, ``s``, ``rank``,
``redundant_groups`` (lists of names), ``identifiable_combinations``,
``units``, ``parameters`` (one entry for every model parameter: ``name``,
``number``, ``unit``, ``initial``, ``estimate``, ``estimated``,
``identifiable``, ``std``), ``correlation``, ``outliers``, ``counts``,
``identifiability``, ``excluded`` (gross outliers left out of the fit),
``determined`` (how many parameters the data determine against the model's
structure, which are fixed at their initial values and why) and, when
held-out data were given, ``holdout``.
Values are in the model file's units (converted here from the SI result);
attitude statistics in rad; ``null``
where a value does not exist (the std of a redundant parameter).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.chain import chain_frames
from calib.kinematics.compliance import loaded_frames
from calib.kinematics.model import RobotModel
from calib.static.identify import CalibrationResult
from calib.static.measurements import MeasurementSet
from calib.units import file_value
from calib.version import code_version

__all__ = [
    "HoldoutCheck",
    "holdout_check",
    "parameter_values",
    "position_errors",
    "result_record",
]

RESULT_FORMAT = "calbench-result/1"


def _num(v) -> float | None:
    v = float(v)
    return v if np.isfinite(v) else None


def parameter_values(model: RobotModel) -> dict[str, float]:
    """Every parameter by name, in the model file's units (the truth files' ``parameters``).

    Parameters
    ----------
    model : RobotModel
        The model.

    Returns
    -------
    dict of str to float
        Values in the model file's units.
    """
    f = model.unit_factors()
    return {
        p.name: float(v / f[p.index]) for p, v in zip(model.parameters, model.vector(), strict=True)
    }


def position_errors(model: RobotModel, data: MeasurementSet) -> np.ndarray:
    """Distance between measured and predicted site positions, per point.

    Parameters
    ----------
    model : RobotModel
        The model that predicts.
    data : MeasurementSet
        The measurements [SI].

    Returns
    -------
    array, shape (n_position_points,)
        Distances [m]; points without a measured position are skipped.
    """
    keep = data.has_position
    _labels, index, readings = data.postures()
    if model.compliance:  # deflected under the load the data declare (docs/compliance.md)
        T = loaded_frames(model, readings, *data.posture_loads()).T_world_slot
    else:
        T = chain_frames(model, readings).T_world_slot
    link = np.array([model.site(s).link for s in data.site])
    xyz = np.array([model.site(s).xyz for s in data.site])
    Tp = T[link, index]
    pred = np.einsum("nij,nj->ni", Tp[:, :3, :3], xyz) + Tp[:, :3, 3]
    return np.linalg.norm(data.position - pred, axis=1)[keep]


@dataclass(frozen=True)
class HoldoutCheck:
    """RMS position error [m] on held-out points before and after calibration.

    Attributes
    ----------
    n_points : int
        Held-out points with a measured position.
    rms_before, rms_after : float
        RMS of the 3-D position error [m] with the initial and the calibrated model.
    max_before, max_after : float
        Largest 3-D position error [m] with the initial and the calibrated model.
    """

    n_points: int
    rms_before: float
    rms_after: float
    max_before: float
    max_after: float


def holdout_check(initial: RobotModel, final: RobotModel, data: MeasurementSet) -> HoldoutCheck:
    """Compare the initial and the calibrated model on data not used in the fit.

    Parameters
    ----------
    initial, final : RobotModel
        Initial and calibrated models.
    data : MeasurementSet
        Held-out measurements with positions [SI].

    Returns
    -------
    HoldoutCheck
        RMS and largest position errors [m].
    """
    e0, e1 = position_errors(initial, data), position_errors(final, data)
    if len(e0) == 0:
        raise CalibInputError("held-out data contain no positions", path=data.source)
    return HoldoutCheck(
        len(e0),
        float(np.sqrt(np.mean(e0**2))),
        float(np.sqrt(np.mean(e1**2))),
        float(e0.max()),
        float(e1.max()),
    )


def result_record(
    result: CalibrationResult,
    *,
    holdout: HoldoutCheck | None = None,
    inputs: dict[str, str] | None = None,
) -> dict[str, Any]:
    """The RESULT.json record (module docstring) as plain Python values.

    The SI result is converted to the model file's units here.

    Parameters
    ----------
    result : CalibrationResult
        The identification.
    holdout : HoldoutCheck, optional
        Held-out check to record.
    inputs : dict of str to str, optional
        Input file names to record.

    Returns
    -------
    dict
        JSON-ready values.
    """
    model, model0 = result.model, result.initial_model
    f = model.unit_factors()
    units = model.unit_labels()
    est_col = {idx: c for c, idx in enumerate(result.estimated)}
    v0, v1 = model0.vector(), model.vector()
    params = []
    for p in model.parameters:
        c = est_col.get(p.index)
        ident = bool(result.identifiability.identifiable[c]) if c is not None else False
        std = result.std[c] / f[p.index] if c is not None and ident else None
        params.append(
            {
                "name": p.name,
                "number": p.number,
                "unit": units[p.index],
                "initial": file_value(v0[p.index], f[p.index]),
                "estimate": file_value(v1[p.index], f[p.index]),
                "estimated": c is not None,
                "identifiable": ident,
                "std": _num(std) if std is not None else None,
            }
        )
    n = result.statistics.n_res
    est_f = f[list(result.estimated)]
    iterations = [
        {
            "iteration": lg.iteration,
            "ssq": result.file_ssq(lg.ssq),
            "sigma": float(np.sqrt(result.file_ssq(lg.ssq) / n)),
            "lambda": lg.lam,
            "parameters": {
                name: float(x / fac)
                for name, x, fac in zip(result.estimated_names, lg.x, est_f, strict=True)
            },
        }
        for lg in result.iterations
    ]
    st = result.file_statistics()
    rep = result.identifiability
    corr = result.correlation()
    record: dict[str, Any] = {
        "format": RESULT_FORMAT,
        "code_version": code_version(),
        "inputs": inputs or {},
        "converged": result.converged,
        "status": result.status.name.lower(),
        "message": result.message,
        "warnings": list(result.warnings),
        "jacobian": result.jacobian_method,
        "loss": result.loss,
        "iterations": iterations,
        "ssq": st.ssq,
        "ssq_r": st.ssq_r,
        "ssq_phi": st.ssq_phi,
        "sigma": _num(st.sigma),
        "sigma_r": _num(st.sigma_r),
        "sigma_phi": _num(st.sigma_phi),
        "s": _num(st.s),
        "counts": {
            "postures": result.problem.n_postures,
            "points": len(result.problem.data),
            "residuals": n,
            "position_rows": st.n_position_rows,
            "attitude_rows": st.n_attitude_rows,
            "estimated": len(result.estimated),
            "dof": st.dof,
        },
        "rank": rep.rank,
        "redundant_groups": rep.redundant_groups,
        "identifiable_combinations": [
            {
                "expression": c.expression,
                "names": list(c.names),
                "coefficients": list(c.coefficients),
                "value": c.value,
                "std": _num(c.std),
            }
            for c in result.combinations
        ],
        "site_verdicts": list(result.site_notes),
        "noise_check": None
        if result.noise_check is None
        else {
            "chi2": result.noise_check.chi2,
            "dof": result.noise_check.dof,
            "p_value": result.noise_check.p_value,
        },
        "identifiability": {
            "rank": rep.rank,
            "n_params": rep.n_params,
            "rtol": rep.rtol,
            "min_singular_value": rep.min_singular_value,
            "condition_number": _num(rep.condition_number),
            "groups": [g.describe() for g in rep.groups],
        },
        "units": {
            "length": model.length_unit,
            "angle": model.angle_unit,
            "attitude_residuals": "rad",
            "ssq": f"{model.length_unit}^2 (position rows), rad^2 (attitude rows)",
        },
        "parameters": params,
        "correlation": {
            "names": list(result.estimated_names),
            "matrix": [[_num(v) for v in row] for row in corr],
        },
        "outliers": [
            {"posture": o.posture, "site": o.site, "line": o.line, "t": o.t}
            for o in result.outliers
        ],
        "outlier_threshold": result.outlier_threshold,
        "excluded": [
            {"posture": o.posture, "site": o.site, "line": o.line, "t": o.t}
            for o in result.excluded
        ],
        "determined": None if result.determined is None else result.determined.to_json(),
    }
    if result.base_selection is not None:
        record["base_selection"] = {
            "note": result.selection_note,
            "rank": result.base_selection.rank,
            "candidates": list(result.base_selection.names),
            "groups": [g.describe() for g in result.base_selection.groups],
        }
    if holdout is not None:
        L = model.length_factor
        record["holdout"] = {
            "points": holdout.n_points,
            "rms_before": holdout.rms_before / L,
            "rms_after": holdout.rms_after / L,
            "max_before": holdout.max_before / L,
            "max_after": holdout.max_after / L,
            "unit": model.length_unit,
        }
    return record
