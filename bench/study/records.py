"""What a study task returns: typed metrics, the estimates against the truth, timing.

The result table (:mod:`bench.study.store`) has one row per task: the task's
coordinates (factor levels, replicate, seed), the fields of its metrics
record (:class:`StaticMetrics` or :class:`WearMetrics`, in declaration
order) and an ``error`` text; a second table holds one row per estimated
parameter (:class:`EstimateRow`). The task's run time is kept apart from
the results, since it is the one column that differs between runs.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

__all__ = [
    "EstimateRow",
    "StaticMetrics",
    "TaskOutcome",
    "WearMetrics",
    "metric_columns",
]


@dataclass(frozen=True)
class StaticMetrics:
    """One calibration task checked against its truth (lengths in m).

    Attributes
    ----------
    holdout_rms_before, holdout_rms_after : float
        RMS distance [m] between predicted and true (noise-free) site
        positions at the held-out postures: nominal and calibrated model.
    holdout_max_after : float
        Largest of those distances for the calibrated model [m].
    noise_floor : float
        The held-out RMS [m] the noise alone leaves, predicted from the
        estimates' covariance ``C``: ``sqrt(trace(J C J^T) / points)`` with
        ``J`` the held-out position Jacobian.
    rank : int
        Numerical rank of the fit.
    n_estimated : int
    iterations : int
        Marquardt iterations (accepted steps).
    converged : bool
    outliers_injected, outliers_flagged : int
        Gross errors put into the data; points the fit flagged.
    chi2_p : float
        p-value of the residual chi-square against the declared noise.
    max_abs_z : float
        Largest ``|estimate - expected| / std`` over the identifiable estimates,
        ``expected`` the same identification from noise-free data.
    z2 : float
        ``d^T C^-1 d`` over the identifiable estimates, ``d = estimate -
        expected`` and ``C`` their covariance: chi-square with ``z2_dof``
        degrees of freedom when the covariance is right.
    z2_dof : int
        Identifiable estimates in ``z2``.
    """

    holdout_rms_before: float
    holdout_rms_after: float
    holdout_max_after: float
    noise_floor: float
    rank: int
    n_estimated: int
    iterations: int
    converged: bool
    outliers_injected: int
    outliers_flagged: int
    chi2_p: float
    max_abs_z: float
    z2: float
    z2_dof: int


@dataclass(frozen=True)
class WearMetrics:
    """One wear scenario (months 0-based).

    Attributes
    ----------
    detected : bool
        A radial parameter (``a2`` or ``b2``) was flagged in a worn month.
    detection_month : int
        First worn month with such a flag (-1: never).
    detection_delay : int
        ``detection_month - onset`` in months (-1: never detected).
    healthy_tested : int
        Healthy months after the baseline (tested for false alarms).
    false_alarms : int
        Of those, months with any flag.
    thrust_flags : int
        Flags of the thrust parameter ``c2`` (which does not change).
    """

    detected: bool
    detection_month: int
    detection_delay: int
    healthy_tested: int
    false_alarms: int
    thrust_flags: int


@dataclass(frozen=True)
class EstimateRow:
    """One estimated parameter of a task [SI].

    Attributes
    ----------
    parameter : str
    estimate : float
    expected : float
        The same identification from the noise-free data of the same postures.
    truth : float
        The true (effective) value; differs from ``expected`` where the
        parameter is not identifiable on its own (redundant groups).
    std : float
        Predicted standard error (NaN where not identifiable).
    """

    parameter: str
    estimate: float
    expected: float
    truth: float
    std: float


@dataclass(frozen=True)
class TaskOutcome:
    """What one task returns to the runner.

    Attributes
    ----------
    task_id : int
    metrics : StaticMetrics or WearMetrics or None
        None when the task failed (``error`` says why).
    estimates : tuple of EstimateRow
    time_s : float
        Wall time of the task [s].
    error : str
        Empty on success.
    """

    task_id: int
    metrics: StaticMetrics | WearMetrics | None
    estimates: tuple[EstimateRow, ...]
    time_s: float
    error: str = ""

    def metric_values(self, kind: str) -> dict[str, Any]:
        """Metric columns by name (None where the task failed)."""
        names = metric_columns(kind)
        if self.metrics is None:
            return dict.fromkeys(names)
        return {n: getattr(self.metrics, n) for n in names}


def metric_columns(kind: str) -> tuple[str, ...]:
    """Metric column names of a study kind, in table order."""
    cls = StaticMetrics if kind == "static" else WearMetrics
    return tuple(f.name for f in fields(cls))
