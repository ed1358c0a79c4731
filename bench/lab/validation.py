"""The lab's identification checked against its truth, with tolerances from the covariance.

docs/design.md, "Validation against truth": what the data determine is
compared, never redundant parameters one by one.

- **Held-out error**: the identified model's marker predictions at held-out
  postures against MuJoCo's exact positions. With the estimate error
  ``delta ~ N(0, C)``, ``C = (X^T W X)^-1`` for the declared noise, the
  prediction errors are ``e = J_h delta``; ``|e|^2`` is a weighted sum of
  chi-squares with weights the eigenvalues ``l`` of ``J_h C J_h^T``. Its mean
  gives the expected RMS, and Satterthwaite's scaled chi-square
  (``g chi2_h``, ``g = sum l^2 / sum l``, ``h = (sum l)^2 / sum l^2``) its
  ``1 - alpha`` quantile: the tolerance.
- **Residuals**: the chi-square of the whitened residuals against the
  declared instrument noise (``p >= alpha``).
- **Estimates**: against the same identification on exact data of the same
  postures, in units of their standard errors (Bonferroni bound at ``alpha``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from calib.kinematics.jacobian import site_jacobian
from calib.kinematics.model import RobotModel
from calib.static.identify import CalibrationResult
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel
from calib.static.results import position_errors

__all__ = ["ALPHA", "LabValidation", "heldout_tolerance", "validate_lab"]

#: false-alarm rate of each check
ALPHA = 1e-3


@dataclass(frozen=True)
class LabValidation:
    """Verdicts of :func:`validate_lab`.

    Attributes
    ----------
    holdout_rms_before, holdout_rms_after : float
        RMS 3-D marker error [m] at held-out postures, nominal and identified
        model, against the exact positions.
    holdout_rms_expected, holdout_tolerance : float
        Expected RMS and its ``1 - ALPHA`` bound from the covariance [m].
    chi2, dof, p_value : float, int, float
        Residual chi-square against the declared noise.
    max_abs_z, z_threshold : float
        Largest ``|estimate - exact-data estimate| / std`` and its bound.
    converged : bool
    failures : tuple of str
        What failed (empty: validated).
    """

    holdout_rms_before: float
    holdout_rms_after: float
    holdout_rms_expected: float
    holdout_tolerance: float
    chi2: float
    dof: int
    p_value: float
    max_abs_z: float
    z_threshold: float
    converged: bool
    failures: tuple[str, ...]

    @property
    def passed(self) -> bool:
        """No check failed."""
        return not self.failures

    def record(self) -> dict:
        """JSON-ready dict (SI, and the verdict)."""
        return {
            "holdout_rms_before_m": self.holdout_rms_before,
            "holdout_rms_after_m": self.holdout_rms_after,
            "holdout_rms_expected_m": self.holdout_rms_expected,
            "holdout_tolerance_m": self.holdout_tolerance,
            "chi2": self.chi2,
            "dof": self.dof,
            "p_value": self.p_value,
            "max_abs_z": self.max_abs_z,
            "z_threshold": self.z_threshold,
            "converged": self.converged,
            "alpha": ALPHA,
            "passed": self.passed,
            "failures": list(self.failures),
        }


def heldout_tolerance(
    result: CalibrationResult, holdout: MeasurementSet, alpha: float = ALPHA
) -> tuple[float, float]:
    """Expected RMS of the held-out 3-D errors and its ``1 - alpha`` bound (module doc).

    Parameters
    ----------
    result : CalibrationResult
        A fit with declared noise (its covariance is rescaled to ``s = 1``).
    holdout : MeasurementSet
        Held-out points with positions.
    alpha : float

    Returns
    -------
    expected, bound : float
        [m].
    """
    pts = np.flatnonzero(holdout.has_position)
    J = site_jacobian(
        result.model,
        holdout.readings[pts],
        [holdout.site[i] for i in pts],
        params=result.estimated,
    ).reshape(3 * len(pts), -1)
    s = result.statistics.s
    C = result.covariance / s**2 if result.noise_check is not None else result.covariance
    lam = np.clip(np.linalg.eigvalsh(J @ C @ J.T), 0.0, None)
    total, total2 = float(lam.sum()), float((lam**2).sum())
    g, h = total2 / total, total**2 / total2
    bound = g * float(stats.chi2.isf(alpha, h))
    return float(np.sqrt(total / len(pts))), float(np.sqrt(bound / len(pts)))


def validate_lab(
    result: CalibrationResult,
    expected: CalibrationResult,
    nominal: RobotModel,
    holdout_exact: MeasurementSet,
    noise: NoiseModel,
    alpha: float = ALPHA,
) -> LabValidation:
    """Check an identification against the lab's truth (module doc).

    Parameters
    ----------
    result : CalibrationResult
        From the noisy data, with ``noise`` declared.
    expected : CalibrationResult
        The same selection from exact data of the same postures.
    nominal : RobotModel
        Initial model.
    holdout_exact : MeasurementSet
        Exact marker positions at held-out postures (MuJoCo).
    noise : NoiseModel
        The declaration.
    alpha : float
        False-alarm rate of each check.

    Returns
    -------
    LabValidation
    """
    e0 = position_errors(nominal, holdout_exact)
    e1 = position_errors(result.model, holdout_exact)
    before, after = float(np.sqrt(np.mean(e0**2))), float(np.sqrt(np.mean(e1**2)))
    exp_rms, tol = heldout_tolerance(result, holdout_exact, alpha)
    nc = result.noise_check
    chi2, dof, p = (nc.chi2, nc.dof, nc.p_value) if nc is not None else (np.nan, 0, np.nan)
    z = []
    for col, idx in enumerate(result.estimated):
        if result.identifiability.identifiable[col] and np.isfinite(result.std[col]):
            d = result.model.vector()[idx] - expected.model.vector()[idx]
            z.append(abs(d / result.std[col]))
    zmax = float(max(z, default=0.0))
    thr = float(stats.norm.isf(alpha / (2 * max(len(z), 1))))
    fail = []
    if not result.converged:
        fail.append("the identification did not converge")
    if after > tol:
        fail.append(f"held-out RMS {after:.3g} m above the tolerance {tol:.3g} m")
    if not p >= alpha:
        fail.append(f"residual chi-square p = {p:.3g} < {alpha:g}")
    if zmax > thr:
        fail.append(f"max |z| {zmax:.2f} above {thr:.2f}")
    return LabValidation(
        before,
        after,
        exp_rms,
        tol,
        float(chi2),
        int(dof),
        float(p),
        zmax,
        thr,
        bool(result.converged),
        tuple(fail),
    )
