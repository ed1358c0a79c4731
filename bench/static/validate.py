"""Closed-loop validation: identifications against the truth that generated the data.

docs/design.md, "Validation against truth": redundant parameters have no unique
truth, and a physical change that is not a kinematic parameter (a moved CMA
zero, warm-up, a load, gravity sag) changes the *effective* parameters. So
each identification is compared with

- the **expected estimate**: the same identification on the same postures with
  the same physics and no noise; the noisy estimates must agree with it in
  units of their own standard errors;
- **held-out postures**: predicted positions against the exact ones;
- the **declared noise**: a chi-square test of the residuals against the
  measurement noise established by the preliminary runs, so that an effect the
  model cannot absorb is flagged rather than hidden.

Changes between runs are tested the same way: the difference of two
estimates against the standard error of the difference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from calib.kinematics.model import RobotModel
from calib.static.identify import CalibrationResult
from calib.static.measurements import MeasurementSet
from calib.static.residuals import Problem
from calib.static.results import position_errors

__all__ = [
    "HoldoutPrediction",
    "RunChange",
    "Validation",
    "compare_runs",
    "holdout_prediction",
    "validate",
]


@dataclass(frozen=True)
class Validation:
    """One identification checked against its truth.

    Attributes
    ----------
    z : dict
        ``(estimate - expected) / std`` per identifiable estimated parameter.
    holdout_rms_before, holdout_rms_after : float
        RMS position error [m] on held-out postures against the exact positions,
        nominal model and identified model.
    noise_floor : float
        ``sqrt(3) sigma sqrt(p / m)`` [m] with the declared noise ``sigma``.
    chi2, dof, p_value : float, int, float
        ``SSQ / sigma^2`` against chi-square with ``dof`` degrees of freedom.
    declared_sigma : float
        Noise per coordinate [m] the test assumes.
    flagged : bool
        ``p_value < alpha``: the residuals are larger than the noise explains.
    """

    z: dict[str, float]
    holdout_rms_before: float
    holdout_rms_after: float
    noise_floor: float
    chi2: float
    dof: int
    p_value: float
    declared_sigma: float
    flagged: bool

    @property
    def max_abs_z(self) -> float:
        return float(max((abs(v) for v in self.z.values()), default=0.0))


def validate(
    result: CalibrationResult,
    expected: CalibrationResult,
    *,
    nominal: RobotModel,
    holdout_exact: MeasurementSet,
    declared_sigma: float,
    alpha: float = 1e-3,
) -> Validation:
    """Check ``result`` against the noise-free ``expected`` identification.

    Parameters
    ----------
    result : CalibrationResult
        From the noisy data.
    expected : CalibrationResult
        The same selection identified from exact data of the same postures.
    nominal : RobotModel
        Initial model (for the "before" error).
    holdout_exact : MeasurementSet
        Exact positions at held-out postures.
    declared_sigma : float
        Measurement noise per coordinate [m].
    alpha : float
        False-alarm rate of the chi-square flag.
    """
    if result.estimated != expected.estimated:
        raise ValueError("validate: result and expected estimate different parameters")
    z = {}
    for col, idx in enumerate(result.estimated):
        if result.identifiability.identifiable[col] and np.isfinite(result.std[col]):
            d = result.model.vector()[idx] - expected.model.vector()[idx]
            z[result.model.parameters[idx].name] = float(d / result.std[col])
    e0 = position_errors(nominal, holdout_exact)
    e1 = position_errors(result.model, holdout_exact)
    st = result.statistics
    chi2 = st.ssq / declared_sigma**2
    p = float(stats.chi2.sf(chi2, st.dof)) if st.dof > 0 else float("nan")
    floor = np.sqrt(3) * declared_sigma * np.sqrt(result.identifiability.rank / st.n_res)
    return Validation(
        z,
        float(np.sqrt(np.mean(e0**2))),
        float(np.sqrt(np.mean(e1**2))),
        float(floor),
        float(chi2),
        int(st.dof),
        p,
        float(declared_sigma),
        bool(p < alpha),
    )


@dataclass(frozen=True)
class HoldoutPrediction:
    """The held-out error against exact positions beside what the fit's covariance predicts.

    With the model right and the declared noise honest, the error at the
    held-out sites is the estimates' error propagated, ``e ~ N(0, A)`` with
    ``A = X_h Cov X_h^T``, so ``e'e / tr A`` is a mixture of chi-squares,
    approximated by ``chi2(k) / k`` with Satterthwaite's ``k = (tr A)^2 / tr A^2``.
    Unlike the noise floor (an average over the calibration postures) this is the
    expectation at the held-out postures themselves, with its spread: the error
    over 30 postures is a quantity of about ``k`` degrees of freedom.

    Attributes
    ----------
    rms : float
        RMS position error over the held-out points [m].
    predicted : float
        ``sqrt(tr A / n_points)`` [m].
    dof : float
        ``k``.
    p_value : float
        Probability of an error at least this large under the covariance.
    flagged : bool
        ``p_value < alpha``: more error than the estimates' noise explains.
    """

    rms: float
    predicted: float
    dof: float
    p_value: float
    flagged: bool


def holdout_prediction(
    result: CalibrationResult, held_exact: MeasurementSet, alpha: float = 1e-3
) -> HoldoutPrediction:
    """Test the held-out error against exact positions against the fit's covariance.

    Parameters
    ----------
    result : CalibrationResult
        The fit (its model, estimated parameters and covariance) [SI].
    held_exact : MeasurementSet
        Exact positions at held-out postures, with their declared load.
    alpha : float
        False-alarm rate of the flag.

    Returns
    -------
    HoldoutPrediction
    """
    pr = Problem(result.model, held_exact, tuple(result.estimated), use_attitude=False)
    e, X = pr.residuals_and_jacobian(pr.initial())
    A = X @ result.covariance @ X.T
    n_points = len(e) // 3
    tr = float(np.trace(A))
    k = tr**2 / float(np.sum(A * A))
    p = float(stats.chi2.sf(float(e @ e) / tr * k, k))
    return HoldoutPrediction(
        float(np.sqrt(e @ e / n_points)), float(np.sqrt(tr / n_points)), k, p, bool(p < alpha)
    )


@dataclass(frozen=True)
class RunChange:
    """Parameter changes from run A to run B (same selection, or their common part).

    Attributes
    ----------
    names : tuple of str
    delta, std, z : arrays
        Change in the model file's units, its standard error, and their ratio.
    threshold : float
        ``|z|`` above which a change is significant (Bonferroni over the
        parameters at family-wise rate ``alpha``).
    not_compared : tuple of str
        Parameters only one of the runs estimates (``compare_runs(common=True)``).
    """

    names: tuple[str, ...]
    delta: np.ndarray
    std: np.ndarray
    z: np.ndarray
    threshold: float
    not_compared: tuple[str, ...] = ()

    @property
    def significant(self) -> tuple[str, ...]:
        return tuple(n for n, z in zip(self.names, self.z, strict=True) if abs(z) > self.threshold)


def compare_runs(
    a: CalibrationResult, b: CalibrationResult, alpha: float = 0.01, *, common: bool = False
) -> RunChange:
    """Which identifiable parameters changed between two independent runs.

    Parameters
    ----------
    a, b : CalibrationResult
        Fits of the same model (same parameter list) to the two runs.
    alpha : float
        Family-wise false-alarm rate over the compared parameters.
    common : bool
        Compare the parameters both fits estimate when their selections differ
        (e.g. a load makes more compliance terms identifiable): each estimate's
        standard error is its marginal one in its own fit; the others are
        listed in ``not_compared``. Without it, different selections are an error.

    Returns
    -------
    RunChange
    """
    names_a = [p.name for p in a.model.parameters]
    same_model = names_a == [p.name for p in b.model.parameters]
    if a.estimated != b.estimated and not (common and same_model):
        raise ValueError("compare_runs: the runs estimate different parameters")
    col_b = {idx: col for col, idx in enumerate(b.estimated)}
    pairs = [
        (idx, col, col_b[idx])
        for col, idx in enumerate(a.estimated)
        if idx in col_b
        and a.identifiability.identifiable[col]
        and b.identifiability.identifiable[col_b[idx]]
    ]
    idx = np.array([i for i, _, _ in pairs], dtype=int)
    ca = np.array([c for _, c, _ in pairs], dtype=int)
    cb = np.array([c for _, _, c in pairs], dtype=int)
    f = a.model.unit_factors()[idx]
    delta = (b.model.vector()[idx] - a.model.vector()[idx]) / f
    std = np.sqrt(a.std[ca] ** 2 + b.std[cb] ** 2) / f
    names = tuple(names_a[i] for i in idx)
    thr = float(stats.norm.isf(alpha / (2 * max(len(idx), 1))))
    only = tuple(names_a[i] for i in sorted(set(a.estimated) ^ set(b.estimated)))
    return RunChange(names, delta, std, delta / std, thr, only)
