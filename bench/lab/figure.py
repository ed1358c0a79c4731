"""The lab's figure: held-out marker errors before and after calibration."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from bench.report.figures import new_figure, save_figure
from calib.static.results import position_errors

if TYPE_CHECKING:
    from bench.lab.run import LabResult

__all__ = ["plot_heldout_errors"]


def plot_heldout_errors(res: LabResult, path: str | Path) -> Path:
    """3-D error of every held-out marker, nominal and calibrated, log scale [mm].

    Parameters
    ----------
    res : LabResult
    path : str or Path
        PNG file (written atomically).

    Returns
    -------
    Path
    """
    mm = 1e3
    e0 = position_errors(res.nominal, res.holdout_exact) * mm
    e1 = position_errors(res.result.model, res.holdout_exact) * mm
    v = res.validation
    fig = new_figure((7.0, 3.8))
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(1, len(e0) + 1)
    ax.semilogy(
        x, e0, "o", ms=3, color="tab:red", label=f"nominal (RMS {v.holdout_rms_before * mm:.3g} mm)"
    )
    ax.semilogy(
        x,
        e1,
        "o",
        ms=3,
        color="tab:blue",
        label=f"calibrated (RMS {v.holdout_rms_after * mm:.3g} mm)",
    )
    ax.axhline(
        v.holdout_rms_expected * mm, color="tab:blue", ls=":", label="expected RMS (covariance)"
    )
    ax.axhline(v.holdout_tolerance * mm, color="k", ls="--", lw=0.8, label="tolerance on the RMS")
    ax.set_xlabel("held-out point (posture, marker)")
    ax.set_ylabel("3-D error against the truth [mm]")
    ax.set_title(f"{res.nominal.name}: {res.instrument.name}, {res.config.postures} postures")
    ax.legend(fontsize=7, loc="center right")
    fig.tight_layout()
    return save_figure(fig, path)
