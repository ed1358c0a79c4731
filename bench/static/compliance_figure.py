"""The figure of a run identified with compliance terms (``compliance-run-IV.png``).

Left: the held-out error against the exact positions, point by point, of the
rigid fit and of the fit with compliance, with the noise floor. Right: each
term's windup ``C tau`` against the generalized force ``tau`` it carries at
the calibration postures: the estimate with its two-standard-error band and
the lab's truth ``tau / k``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.report.figures import new_figure, save_figure
from bench.static.compliance_fit import ComplianceFit, declare_load
from bench.static.experiments import CalibrationRun
from bench.static.lab import StaticLab
from calib.kinematics.compliance import generalized_forces
from calib.static.identify import CalibrationResult
from calib.static.results import position_errors
from calib.units import INCH

__all__ = ["plot_compliance_fit"]


def plot_compliance_fit(
    fit: ComplianceFit,
    rigid: CalibrationResult,
    run: CalibrationRun,
    lab: StaticLab,
    path: str | Path,
) -> Path:
    """Draw the two panels (module doc) and save them.

    Parameters
    ----------
    fit : ComplianceFit
        The run with compliance terms.
    rigid : CalibrationResult
        The rigid fit of the same data.
    run : CalibrationRun
        The run (its held-out exact positions and calibration postures).
    lab : StaticLab
        Gives the declared gravity.
    path : str or Path
        PNG file.

    Returns
    -------
    Path
    """
    held = declare_load(run.holdout_exact, lab, run.spec.load)
    e_rigid = position_errors(rigid.model, run.holdout_exact) / INCH
    e_fit = position_errors(fit.result.model, held) / INCH
    fig = new_figure((10.0, 4.0))
    ax, bx = fig.subplots(1, 2)
    i = np.arange(len(e_fit))
    ax.plot(i, e_rigid, "x", color="tab:red", ms=4, label="rigid")
    ax.plot(i, e_fit, "o", color="tab:blue", ms=3, label=", ".join(fit.parameters))
    ax.axhline(fit.validation.noise_floor / INCH, color="k", ls="--", lw=1, label="noise floor")
    ax.set_xlabel("held-out point")
    ax.set_ylabel("error against exact position [in]")
    ax.set_title(f"run {run.spec.name}: held-out error")
    ax.legend(fontsize=8)
    data = declare_load(run.data, lab, run.spec.load)
    _labels, _index, readings = data.postures()
    model = fit.result.initial_model
    tau = generalized_forces(model, readings, *data.posture_loads())
    terms = fit.terms()
    names = [p.name for p in model.parameters if p.kind == "compliance"]
    for col, name in enumerate(names):
        if name not in terms:
            continue
        t = terms[name]
        x = np.linspace(min(0.0, tau[:, col].min()), max(0.0, tau[:, col].max()), 50)
        (line,) = bx.plot(x, 1e3 * t["estimate"] * x, lw=1.5, label=f"{name} estimate")
        band = 2e3 * t["std"] * np.abs(x)
        bx.fill_between(
            x,
            1e3 * t["estimate"] * x - band,
            1e3 * t["estimate"] * x + band,
            color=line.get_color(),
            alpha=0.2,
            lw=0,
        )
        bx.plot(
            x,
            1e3 * t["truth"] * x,
            ls="--",
            color=line.get_color(),
            lw=1,
            label=f"{name} lab truth",
        )
        bx.plot(tau[:, col], 1e3 * t["truth"] * tau[:, col], ".", color=line.get_color(), ms=3)
    bx.set_xlabel("generalized force tau at the calibration postures [N m; N for slides]")
    bx.set_ylabel("deflection C tau [mrad; mm for slides]")
    bx.set_title("deflections: estimate (2 standard errors) and truth")
    bx.legend(fontsize=7)
    return save_figure(fig, path)
