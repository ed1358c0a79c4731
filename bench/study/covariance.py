"""Calibration of the covariance: predicted standard errors against the spread over replicates.

For every cell of the study (tasks that share all factor levels and differ
only in the replicate) and every estimated parameter, the deviation of each
replicate's estimate from its expected value (the same identification from
noise-free data, :mod:`bench.study.static_task`) divided by its predicted
standard error is ``z``. If the covariance is right, ``z`` has unit variance:
the spread of the estimates over replicates equals the predicted standard
error. Per parameter, the within-cell variance of ``z`` is pooled over the
cells (``sum (z - mean_cell z)^2 / sum (R_cell - 1)``); its square root is
``observed / predicted``, and the sampling band follows from chi-square with
the pooled degrees of freedom.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bench.study.design import Task
from bench.study.records import TaskOutcome

__all__ = [
    "ASSESS_DOF",
    "CellSpread",
    "CovarianceCalibration",
    "covariance_calibration",
    "write_covariance",
]

#: pooled degrees of freedom a parameter needs before "within 20 %" is decided for it: the
#: ratio's sampling error is about 1 / sqrt(2 dof), so 100 puts 20 % three sampling errors away
ASSESS_DOF = 100


@dataclass(frozen=True)
class CellSpread:
    """One parameter in one cell.

    Attributes
    ----------
    parameter : str
    cell : tuple
        The factor levels.
    replicates : int
    observed : float
        Standard deviation over replicates of ``estimate - expected`` [SI].
    predicted : float
        RMS over replicates of the predicted standard error [SI].
    """

    parameter: str
    cell: tuple
    replicates: int
    observed: float
    predicted: float


@dataclass(frozen=True)
class CovarianceCalibration:
    """Observed spread over predicted standard error, per parameter, pooled over cells.

    Attributes
    ----------
    parameters : tuple of str
    ratio : array, shape (p,)
        ``observed spread / predicted standard error`` (1 when the covariance is right).
    dof : array of int, shape (p,)
        Pooled degrees of freedom ``sum (R_cell - 1)``.
    band : array, shape (p, 2)
        The central 95 % interval of ``ratio`` when the covariance is right
        (``sqrt(chi2(dof) / dof)``).
    cells : tuple of CellSpread
    """

    parameters: tuple[str, ...]
    ratio: np.ndarray
    dof: np.ndarray
    band: np.ndarray
    cells: tuple[CellSpread, ...]

    @property
    def assessed(self) -> np.ndarray:
        """Mask of the parameters with at least :data:`ASSESS_DOF` pooled degrees of freedom."""
        return self.dof >= ASSESS_DOF

    def worst(self) -> float:
        """Largest ``|predicted / observed - 1|`` over the :attr:`assessed` parameters."""
        r = self.ratio[self.assessed]
        return float(np.max(np.abs(1.0 / r - 1.0))) if len(r) else float("nan")


def covariance_calibration(
    tasks: Sequence[Task], outcomes: dict[int, TaskOutcome], *, min_dof: int = 2
) -> CovarianceCalibration:
    """Pool ``z = (estimate - expected) / std`` over replicates and cells, per parameter.

    Tasks that failed, did not converge, or give a parameter no finite
    standard error are left out for that parameter.

    Parameters
    ----------
    tasks : sequence of Task
    outcomes : dict of int to TaskOutcome
    min_dof : int
        Parameters with fewer pooled degrees of freedom are left out (the
        automatic base set may choose a parameter in a few tasks only).

    Returns
    -------
    CovarianceCalibration
    """
    from scipy import stats

    # (parameter, cell) -> list of (deviation, std)
    groups: dict[tuple[str, tuple], list[tuple[float, float]]] = {}
    order: list[str] = []
    for t in tasks:
        o = outcomes.get(t.task_id)
        if o is None or o.metrics is None or not getattr(o.metrics, "converged", False):
            continue
        cell = tuple((k, repr(v)) for k, v in t.factors)
        for e in o.estimates:
            if np.isfinite(e.std) and e.std > 0:
                if e.parameter not in order:
                    order.append(e.parameter)
                groups.setdefault((e.parameter, cell), []).append((e.estimate - e.expected, e.std))
    ss = dict.fromkeys(order, 0.0)
    dof = dict.fromkeys(order, 0)
    cells = []
    for (p, cell), vals in groups.items():
        if len(vals) < 2:
            continue
        d = np.array([v[0] for v in vals])
        s = np.array([v[1] for v in vals])
        z = d / s
        ss[p] += float(np.sum((z - z.mean()) ** 2))
        dof[p] += len(z) - 1
        cells.append(
            CellSpread(p, cell, len(z), float(np.std(d, ddof=1)), float(np.sqrt(np.mean(s**2))))
        )
    names = tuple(p for p in order if dof[p] >= max(min_dof, 1))
    k = np.array([dof[p] for p in names], dtype=int)
    ratio = np.array([np.sqrt(ss[p] / dof[p]) for p in names])
    band = (
        np.column_stack(
            [np.sqrt(stats.chi2.ppf(0.025, k) / k), np.sqrt(stats.chi2.ppf(0.975, k) / k)]
        )
        if len(k)
        else np.zeros((0, 2))
    )
    kept = tuple(c for c in cells if c.parameter in names)
    return CovarianceCalibration(names, ratio, k, band, kept)


def write_covariance(cc: CovarianceCalibration, path) -> None:
    """Write ``covariance.csv``: one row per parameter of :class:`CovarianceCalibration`.

    Columns: parameter, dof, observed/predicted, predicted/observed, the
    95 % sampling band of the first, assessed (``true``/``false``).

    Parameters
    ----------
    cc : CovarianceCalibration
    path : str or Path
    """
    from calib.io import atomic_write_text

    lines = [
        "parameter,dof,observed_over_predicted,predicted_over_observed,band_low,band_high,assessed"
    ]
    for i, p in enumerate(cc.parameters):
        r = float(cc.ratio[i])
        lo, hi = (float(v) for v in cc.band[i])
        flag = "true" if cc.assessed[i] else "false"
        lines.append(f"{p},{int(cc.dof[i])},{r!r},{1.0 / r!r},{lo!r},{hi!r},{flag}")
    atomic_write_text(path, "\n".join(lines) + "\n")
