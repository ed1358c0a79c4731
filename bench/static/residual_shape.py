"""The shape of a fit's final position residuals: what Figures 2.10-2.11 show.

The thesis (section 2.4) reads its residual histograms for three things: the
distribution is not bimodal, 95 % or more of the residuals lie within two
standard deviations (``sigma_r``, eq. 2.13), and the three groups ``r1 r2 r3``
have "commonly equivalent" standard deviations, which is why they are pooled.
:func:`residual_shape` measures each of them from a
:class:`calib.static.identify.CalibrationResult`:

- the share of pooled position residuals with ``|r| <= 2 sigma_r``;
- the number of modes of their kernel density with the normal-reference
  bandwidth ``h = 1.06 s n^(-1/5)`` (``s`` their standard deviation), counting
  local maxima at least :data:`MODE_FLOOR` of the highest; an isolated point
  raises the density by about 1 % of a Gaussian sample's peak, so a counted
  mode is a lobe of several residuals (for 324 Gaussian residuals, 98 % of
  samples give one mode);
- the RMS of each group ``r1 r2 r3`` (the world x, y, z coordinates), and the
  share within ``2 sigma_r`` that Gaussian groups of those RMS would give.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.kinematics.model import RobotModel
from calib.static.identify import CalibrationResult, identify
from calib.static.measurements import MeasurementSet
from calib.static.selection import thesis_case

__all__ = [
    "AXIS_TILTS",
    "MODE_FLOOR",
    "THESIS_SIGMA_R_IN",
    "ResidualShape",
    "density_modes",
    "residual_fits",
    "residual_shape",
]

#: the tilts of the A4's vertical axes that Table 2.1's case 5 leaves at their nominal
#: values: the base (joint 1) against the CMA's z axis, and joint 2 against joint 1
AXIS_TILTS = ("beta1", "gamma1", "beta2", "gamma2")

#: thesis Table 2.2, run I case 5: position residual deviation sigma_r [in]
THESIS_SIGMA_R_IN = 0.03071

#: a local maximum of the density counts as a mode from this fraction of the highest
MODE_FLOOR = 0.05


def density_modes(r: np.ndarray, floor: float = MODE_FLOOR, grid: int = 2000) -> int:
    """Modes of the Gaussian kernel density of ``r`` at the normal-reference bandwidth.

    Parameters
    ----------
    r : array, shape (n,)
        Residuals (any unit), ``n >= 2`` and not all equal.
    floor : float
        A local maximum counts when its density is at least ``floor`` times the highest.
    grid : int
        Points of the evaluation grid over ``[min - 3 h, max + 3 h]``.

    Returns
    -------
    int
        Number of modes (1 for a unimodal sample).
    """
    r = np.asarray(r, dtype=float).ravel()
    s = r.std()
    if len(r) < 2 or not s > 0:
        raise ValueError("density_modes: expected at least two different residuals")
    h = 1.06 * s * len(r) ** -0.2
    x = np.linspace(r.min() - 3 * h, r.max() + 3 * h, grid)
    d = np.zeros(grid)
    for chunk in np.array_split(r, max(1, len(r) // 256)):  # grid x 256 at a time
        d += np.exp(-0.5 * ((x[:, None] - chunk[None, :]) / h) ** 2).sum(axis=1)
    peak = (d[1:-1] > d[:-2]) & (d[1:-1] >= d[2:]) & (d[1:-1] >= floor * d.max())
    return int(peak.sum())


@dataclass(frozen=True)
class ResidualShape:
    """Figures of a fit's pooled final position residuals (file length unit).

    Attributes
    ----------
    n : int
        Number of position residuals.
    sigma_r : float
        ``sqrt(SSQ_r / n)`` (eq. 2.13) [file length unit].
    within_2_sigma : float
        Share of residuals with ``|r| <= 2 sigma_r`` (0..1); a Gaussian gives 0.954.
    modes : int
        :func:`density_modes` of the pooled residuals.
    group_rms : tuple of float
        RMS of ``r1``, ``r2``, ``r3`` [file length unit].
    """

    n: int
    sigma_r: float
    within_2_sigma: float
    modes: int
    group_rms: tuple[float, float, float]

    @property
    def z_over_xy(self) -> float:
        """RMS of ``r3`` over the RMS of ``r1`` and ``r2`` together (1: equivalent groups)."""
        x, y, z = self.group_rms
        return float(z / np.sqrt((x**2 + y**2) / 2))

    @property
    def gaussian_within_2_sigma(self) -> float:
        """Share within ``2 sigma_r`` if each group were Gaussian with its RMS (equal sizes).

        ``mean_g erf(2 sigma_r / (sqrt(2) s_g))``: 0.954 for equivalent groups,
        less when they differ (pooling a narrow group with wide ones).
        """
        from math import erf, sqrt

        return float(np.mean([erf(2 * self.sigma_r / (sqrt(2) * g)) for g in self.group_rms]))

    def to_json(self) -> dict:
        """The figures as a JSON-ready dict (lengths in the file unit)."""
        return {
            "n": self.n,
            "sigma_r": self.sigma_r,
            "within_2_sigma": self.within_2_sigma,
            "modes": self.modes,
            "group_rms": list(self.group_rms),
            "z_over_xy": self.z_over_xy,
            "gaussian_within_2_sigma": self.gaussian_within_2_sigma,
        }


def residual_shape(result: CalibrationResult) -> ResidualShape:
    """Measure the pooled final position residuals of a fit (module docstring).

    Parameters
    ----------
    result : CalibrationResult
        A fit with position rows and without declared noise, so that its
        residuals are in metres (as the thesis' Figures 2.10-2.11 are in inches).

    Returns
    -------
    ResidualShape
        In the model file's length unit.
    """
    if result.noise_check is not None:
        raise ValueError("residual_shape: a whitened fit has no residuals in length units")
    rows = result.problem.rows
    pos = rows.is_position
    if not pos.any():
        raise ValueError("residual_shape: the fit has no position residuals")
    L = result.model.length_factor
    r = result.residuals[pos] / L
    kind = rows.kind[pos]
    sigma = float(np.sqrt(np.mean(r**2)))
    groups = tuple(float(np.sqrt(np.mean(r[kind == k] ** 2))) for k in ("r1", "r2", "r3"))
    return ResidualShape(
        len(r),
        sigma,
        float(np.mean(np.abs(r) <= 2 * sigma)),
        density_modes(r),
        (groups[0], groups[1], groups[2]),
    )


def residual_fits(
    nominal: RobotModel,
    data: MeasurementSet,
    base_set: tuple[int, ...],
    case5: CalibrationResult | None = None,
) -> dict[str, CalibrationResult]:
    """Run I's fits whose residuals docs/residuals.md compares, without declared noise.

    Parameters
    ----------
    nominal : RobotModel
        The initial model.
    data : MeasurementSet
        The calibration points [SI].
    base_set : tuple of int
        Parameter indices of the automatic base set (from the noise-declared fit).
    case5 : CalibrationResult, optional
        The case-5 fit when already made (the campaign's Table 2.2 fit).

    Returns
    -------
    dict of str to CalibrationResult
        ``"case 5"`` (Table 2.1, the thesis' Figures 2.10-2.11), ``"case 5 + axis
        tilts"`` (with :data:`AXIS_TILTS`) and ``"automatic base set"``.
    """
    c5 = thesis_case(nominal, 5)
    tilts = tuple(nominal.parameter(n).index for n in AXIS_TILTS)
    return {
        "case 5": case5 if case5 is not None else identify(nominal, data, params=c5),
        "case 5 + axis tilts": identify(nominal, data, params=c5 + tilts),
        "automatic base set": identify(nominal, data, params=tuple(base_set)),
    }
