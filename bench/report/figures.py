"""Figures of an identification: convergence and residual histograms.

Residual histograms with the Gaussian of the same sigma superimposed are the
thesis' Figures 2.10 (position) and 2.11 (attitude). Matplotlib runs with the
Agg backend (files only, no display); every figure is written atomically.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from calib.io.files import atomic_output
from calib.static.identify import CalibrationResult

__all__ = ["plot_convergence", "plot_residual_histograms", "save_figure"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path) -> Path:
    """Save a figure to ``path`` through a temporary file in the same folder."""
    path = Path(path)
    try:
        with atomic_output(path) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight", format=path.suffix.lstrip(".") or "png")
    finally:
        _plt().close(fig)
    return path


def plot_convergence(result: CalibrationResult, path: str | Path) -> Path:
    """SSQ and sigma per iteration (log scale), as Table 2.2 shows them."""
    plt = _plt()
    it = [lg.iteration for lg in result.iterations]
    ssq = np.array([result.file_ssq(lg.ssq) for lg in result.iterations])  # file units
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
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
    """
    plt = _plt()
    Y = result.residuals  # [m, rad]
    pos = result.problem.rows.is_position
    st, L = result.file_statistics(), result.model.length_factor
    groups = [("position", Y[pos] / L, result.model.length_unit, st.sigma_r)]
    if (~pos).any():
        groups.append(("attitude", Y[~pos], "rad", st.sigma_phi))
    fig, axes = plt.subplots(1, len(groups), figsize=(5.5 * len(groups), 3.6), squeeze=False)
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
