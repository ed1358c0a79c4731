"""The warnings about the data a user must not miss (``CalibrationResult.alerts``).

Points left out as gross outliers (or flagged and kept, and why), data that
determine fewer parameters than the model's structure allows
(:mod:`calib.static.determined`), and residuals far above the noise: more
than ``NOISE_RATIO_LIMIT`` times a declared noise, or, without one, more than
``SPREAD_RATIO_LIMIT`` of the RMS spread of the measured positions
(docs/outliers.md). The command line repeats them on stderr.
"""

from __future__ import annotations

import numpy as np

from calib.static.determined import Determination
from calib.static.noise import NoiseModel
from calib.static.residuals import Problem
from calib.static.statistics import FitStatistics

__all__ = ["NOISE_RATIO_LIMIT", "SPREAD_RATIO_LIMIT", "data_alerts"]

#: residuals this many times the declared noise (s of the whitened residuals) are reported
NOISE_RATIO_LIMIT = 3.0
#: without a declaration: position residuals above this share of the measured positions'
#: spread mean the model does not describe the data (a calibrated arm reaches ~1e-4)
SPREAD_RATIO_LIMIT = 0.002


def data_alerts(
    problem: Problem,
    st: FitStatistics,
    noise_check,
    noise: NoiseModel | None,
    excluded: tuple,
    screening,
    determined: Determination | None,
    converged: bool,
) -> list[str]:
    """The warnings the command line repeats on stderr (``CalibrationResult.alerts``).

    Residuals against the noise are judged only for a converged fit (an
    unconverged one says so in its message).

    Parameters
    ----------
    problem : Problem
        The fitted problem.
    st : FitStatistics
        Its statistics [SI].
    noise_check : NoiseCheck, optional
        The chi-square check of a declared noise.
    noise : NoiseModel, optional
        The declared noise.
    excluded : tuple of Outlier
        Points left out.
    screening : Screening, optional
        The outlier screen (its threshold and why flagged points were kept).
    determined : Determination, optional
        What the data determine.
    converged : bool
        Whether the fit converged.

    Returns
    -------
    list of str
        One sentence per alert.
    """
    out = []
    if excluded:
        thr = screening.gross if screening is not None else float("nan")
        out.append(
            f"{len(excluded)} gross outlier(s) left out of the fit and the fit repeated (|t| > "
            f"{thr:.2f} against a robust scale; --keep-outliers keeps them): "
            + "; ".join(f"{o.label} |t| = {o.t:.1f}" for o in excluded[:20])
            + (f"; and {len(excluded) - 20} more" if len(excluded) > 20 else "")
        )
    if screening is not None and screening.kept_reason:
        out.append(f"outliers not excluded: {screening.kept_reason}")
    if determined is not None and determined.warning():
        out.append(str(determined.warning()))
    if not converged:
        return out
    if noise_check is not None and st.dof > 0:
        ratio = float(np.sqrt(noise_check.chi2 / noise_check.dof))
        if ratio > NOISE_RATIO_LIMIT:
            out.append(
                f"the residuals are {ratio:.3g} times the declared noise (chi2 "
                f"{noise_check.chi2:.4g} on {noise_check.dof} degrees of freedom): the model, "
                "the data or the noise declaration is wrong"
            )
    elif noise is None and st.n_position_rows and np.isfinite(st.sigma_r):
        pos = problem.data.position[problem.data.has_position]
        spread = float(np.sqrt(np.mean(np.sum((pos - pos.mean(axis=0)) ** 2, axis=1))))
        if spread > 0 and st.sigma_r > SPREAD_RATIO_LIMIT * spread:
            L, unit = problem.model.length_factor, problem.model.length_unit
            out.append(
                f"the position residuals (sigma_r {st.sigma_r / L:.4g} {unit}) are "
                + _share(st.sigma_r / spread)
                + " of the spread of the measured positions "
                f"({spread / L:.4g} {unit} RMS): the model does not describe the data (swapped or "
                "mislabelled columns, wrong units, wrong sites?)"
            )
    return out


def _share(ratio: float) -> str:
    return f"{ratio:.1%}" if ratio < 1 else f"{ratio:.3g} times"
