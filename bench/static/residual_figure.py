"""Final position residuals of several fits side by side (Figure 2.10 and its fixes).

One panel per fit: the pooled ``r1 r2 r3`` histogram with the Gaussian of
``sigma_r`` (eq. 2.13) superimposed, as the thesis draws Figure 2.10, and the
:class:`bench.static.residual_shape.ResidualShape` figures in the title; the
``r3`` residuals are drawn again on their own, since an unmodelled tilt of the
vertical axes shows in them alone (docs/residuals.md).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from bench.report.figures import new_figure, save_figure
from bench.static.residual_shape import residual_shape
from calib.static.identify import CalibrationResult

__all__ = ["plot_residual_comparison"]


def plot_residual_comparison(fits: Mapping[str, CalibrationResult], path: str | Path) -> Path:
    """Histograms of the pooled final position residuals of each fit.

    Parameters
    ----------
    fits : mapping of str to CalibrationResult
        Fits without declared noise (residuals in length units), by label.
    path : str or Path
        PNG file to write.

    Returns
    -------
    Path
        ``path``.
    """
    fig = new_figure((4.6 * len(fits), 3.8))
    axes = fig.subplots(1, len(fits), squeeze=False)[0]
    for ax, (label, res) in zip(axes, fits.items(), strict=True):
        shape = residual_shape(res)
        pos = res.problem.rows.is_position
        r = res.residuals[pos] / res.model.length_factor
        z = res.problem.rows.kind[pos] == "r3"
        unit, s = res.model.length_unit, shape.sigma_r
        edges = np.linspace(-4 * s, 4 * s, 41)
        ax.hist(
            np.clip(r, edges[0], edges[-1]),
            bins=edges,
            density=True,
            alpha=0.55,
            label=f"r1 r2 r3 ({shape.n})",
        )
        # r3 alone, scaled to its share of the pooled density
        w = np.full(int(z.sum()), 1.0 / (len(r) * (edges[1] - edges[0])))
        ax.hist(
            np.clip(r[z], edges[0], edges[-1]),
            bins=edges,
            weights=w,
            histtype="step",
            color="C3",
            label="of which r3",
        )
        x = np.linspace(-4 * s, 4 * s, 200)
        ax.plot(
            x,
            np.exp(-0.5 * (x / s) ** 2) / (s * np.sqrt(2 * np.pi)),
            "k-",
            label=f"Gaussian, sigma_r {s:.3g} {unit}",
        )
        ax.axvline(-2 * s, color="k", ls=":", lw=0.8)
        ax.axvline(2 * s, color="k", ls=":", lw=0.8)
        gx, gy, gz = shape.group_rms
        ax.set_title(
            f"{label}: {100 * shape.within_2_sigma:.1f} % within 2 sigma, "
            f"{shape.modes} mode{'s' if shape.modes != 1 else ''}\n"
            f"rms r1 {gx:.4f}, r2 {gy:.4f}, r3 {gz:.4f} {unit}",
            fontsize=8,
        )
        ax.set_xlabel(f"residual [{unit}]")
        ax.set_ylabel("density")
        ax.legend(fontsize=6, loc="upper left")
    return save_figure(fig, path)
