"""Figures of an identification and of the static campaign.

Residual histograms with the Gaussian of the same sigma superimposed are the
thesis' Figures 2.10 (position) and 2.11 (attitude); final estimates across
runs and cases are Figures 2.8-2.9. Every figure is a
:class:`matplotlib.figure.Figure` (the object API: no pyplot state, no
backend switch, nothing global changed by a library call) and is written
atomically through :func:`calib.io.atomic_output`.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from calib.io import atomic_output
from calib.static.identify import CalibrationResult
from calib.units import INCH

__all__ = [
    "new_figure",
    "plot_convergence",
    "plot_estimate_record",
    "plot_estimates",
    "plot_residual_histograms",
    "plot_warmup",
    "save_figure",
]


def new_figure(figsize: tuple[float, float]) -> Any:
    """A figure of the object API, not registered with pyplot.

    Parameters
    ----------
    figsize : tuple of float
        Width and height [inch].

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def save_figure(fig: Any, path: str | Path) -> Path:
    """Save a figure to ``path`` through a temporary file in the same folder.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or Path
        Target; its suffix gives the format (PNG without one).

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    with atomic_output(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format=path.suffix.lstrip(".") or "png")
    return path


def plot_convergence(result: CalibrationResult, path: str | Path) -> Path:
    """SSQ and sigma per iteration (log scale), as Table 2.2 shows them.

    Parameters
    ----------
    result : CalibrationResult
    path : str or Path
        PNG file to write.

    Returns
    -------
    Path
        ``path``.
    """
    it = [lg.iteration for lg in result.iterations]
    ssq = np.array([result.file_ssq(lg.ssq) for lg in result.iterations])  # file units
    fig = new_figure((5.5, 3.5))
    ax = fig.subplots()
    ax.semilogy(it, ssq, "o-", label="SSQ")
    ax.semilogy(it, np.sqrt(ssq / result.statistics.n_res), "s--", label="sigma")
    ax.set_xlabel("iteration")
    ax.set_ylabel(f"SSQ [{result.model.length_unit}^2], sigma [{result.model.length_unit}]")
    ax.set_title("Marquardt convergence" + ("" if result.converged else " (NOT converged)"))
    ax.set_xticks(it)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    return save_figure(fig, path)


def plot_residual_histograms(result: CalibrationResult, path: str | Path) -> Path:
    """Histograms of final position and attitude residuals with a Gaussian overlay.

    Position residuals ``r1 r2 r3`` are pooled, and attitude residuals
    likewise, as in the thesis' Figures 2.10-2.11.

    Parameters
    ----------
    result : CalibrationResult
    path : str or Path
        PNG file to write.

    Returns
    -------
    Path
        ``path``.
    """
    Y = result.residuals  # [m, rad]
    pos = result.problem.rows.is_position
    st, L = result.file_statistics(), result.model.length_factor
    groups = [("position", Y[pos] / L, result.model.length_unit, st.sigma_r)]
    if (~pos).any():
        groups.append(("attitude", Y[~pos], "rad", st.sigma_phi))
    fig = new_figure((5.5 * len(groups), 3.6))
    axes = fig.subplots(1, len(groups), squeeze=False)
    for ax, (label, r, unit, sigma) in zip(axes[0], groups, strict=True):
        bins = max(10, min(40, int(np.sqrt(len(r)) * 1.5)))
        ax.hist(r, bins=bins, density=True, alpha=0.6, label=f"{len(r)} residuals")
        x = np.linspace(-4 * sigma, 4 * sigma, 200)
        ax.plot(
            x,
            np.exp(-0.5 * (x / sigma) ** 2) / (sigma * np.sqrt(2 * np.pi)),
            "k-",
            label=f"Gaussian, sigma = {sigma:.3g} {unit}",
        )
        within = np.mean(np.abs(r) <= 2 * sigma) * 100
        ax.set_title(f"Final {label} residuals ({within:.0f} % within 2 sigma)")
        ax.set_xlabel(f"residual [{unit}]")
        ax.set_ylabel("density")
        ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_estimates(
    results: Mapping[str, Mapping[str, CalibrationResult]],
    name: str,
    path: str | Path,
    unit: str,
    truth: Mapping[str, float] | None = None,
) -> Path:
    """Final estimate of one parameter across runs and cases (thesis Figures 2.8-2.9).

    Parameters
    ----------
    results : mapping
        ``results[run][selection]``: the identification of each run with each
        selection (``"auto"``, ``"case 5"``, ...), the same selections per run.
    name : str
        Parameter name.
    path : str or Path
        PNG file to write.
    unit : str
        Axis label of the parameter's file unit (the model's ``unit_factors``).
    truth : mapping of str to float, optional
        Each run's true value of the parameter in the file unit (a run missing
        from it, or ``truth=None``: no truth marker for that run).

    Returns
    -------
    Path
        ``path`` (:func:`plot_estimate_record` of the estimates and truths).
    """
    runs: dict[str, dict[str, Any]] = {}
    for run, by_sel in results.items():
        cases = {}
        for sel, res in by_sel.items():
            if name in res.estimated_names:
                p = res.model.parameter(name)
                f = res.model.unit_factors()[p.index]
                col = res.estimated_names.index(name)
                std = float(res.std[col] / f)
                # no bar where the parameter is not identifiable (no standard error)
                shown = bool(res.identifiability.identifiable[col]) and np.isfinite(std)
                cases[sel] = {
                    "estimate": float(res.model.vector()[p.index] / f),
                    "std": std if shown else None,
                    "converged": bool(res.converged),
                }
        t = None if truth is None else truth.get(run)
        runs[run] = {"truth": None if t is None else float(t), "cases": cases}
    return plot_estimate_record({"unit": unit, "runs": runs}, name, path)


def plot_estimate_record(record: Mapping[str, Any], name: str, path: str | Path) -> Path:
    """Estimates of one parameter across runs and cases, with each run's truth.

    Two-standard-error bars where the parameter is identifiable; where it is
    estimated but not identifiable (no standard error) the point is drawn
    without a bar (an open marker), never with a zero-length one.

    Parameters
    ----------
    record : mapping
        ``unit`` and ``runs[run]``: ``truth`` (file units, or None) and
        ``cases[selection]``: ``estimate``, ``std`` (None: not identifiable) and
        optionally ``converged`` (False: not drawn, named in the title).
    name : str
        Parameter name.
    path : str or Path
        PNG file to write.

    Returns
    -------
    Path
        ``path``.
    """
    fig = new_figure((6.5, 3.8))
    ax = fig.subplots()
    runs = list(record["runs"])
    labels = list(dict.fromkeys(sel for r in record["runs"].values() for sel in r["cases"]))
    width = 0.8 / max(len(labels), 1)
    no_std = False
    failed = sorted(
        {
            s
            for r in record["runs"].values()
            for s, c in r["cases"].items()
            if not c.get("converged", True)
        }
    )
    for j, sel in enumerate(labels):
        color = f"C{j % 10}"
        xs, ys, es, xn, yn = [], [], [], [], []
        for i, run in enumerate(runs):
            c = record["runs"][run]["cases"].get(sel)
            if c is None or not c.get("converged", True):
                continue  # a fit that did not converge is no estimate
            x = i + (j - len(labels) / 2 + 0.5) * width
            if c["std"] is None:
                xn.append(x)
                yn.append(c["estimate"])
            else:
                xs.append(x)
                ys.append(c["estimate"])
                es.append(2 * c["std"])
        if xs:
            ax.errorbar(xs, ys, yerr=es, fmt="o", ms=4, capsize=2, color=color, label=sel)
        if xn:
            no_std = True
            ax.plot(xn, yn, "o", ms=5, mfc="none", color=color, label=None if xs else sel)
    truths = [
        (i, r["truth"]) for i, r in enumerate(record["runs"].values()) if r["truth"] is not None
    ]
    for k, (i, t) in enumerate(truths):
        ax.hlines(t, i - 0.45, i + 0.45, colors="k", lw=1.5, label="truth" if k == 0 else None)
    ax.set_xticks(range(len(runs)), [f"run {r}" for r in runs])
    ax.set_ylabel(f"{name} [{record['unit']}]")
    note = "; open markers: not identifiable, no error bar" if no_std else ""
    if failed:
        note += f"; not converged, not shown: {', '.join(failed)}"
    ax.set_title(f"Final estimates of {name} (bars: 2 standard errors{note})", fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=3)
    return save_figure(fig, path)


def plot_warmup(t_s: np.ndarray, displacement: np.ndarray, time_constant_s: float, path) -> Path:
    """Distance from the warm position over the hours after a cold start.

    Parameters
    ----------
    t_s : array, shape (m,)
        Time since the cold start [s].
    displacement : array, shape (m, 3)
        Measured position minus the warm one [m].
    time_constant_s : float
        Fitted first-order time constant [s].
    path : str or Path
        PNG file to write.

    Returns
    -------
    Path
        ``path``.
    """
    fig = new_figure((5.5, 3.5))
    ax = fig.subplots()
    ax.plot(np.asarray(t_s) / 3600, np.linalg.norm(displacement, axis=1) / INCH, "o-")
    ax.set_xlabel("time since cold start [h]")
    ax.set_ylabel("distance from the warm position [in]")
    ax.set_title(f"Warm-up drift (fitted time constant {time_constant_s / 60:.0f} min)")
    ax.grid(True, alpha=0.3)
    return save_figure(fig, path)
