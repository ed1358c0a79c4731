"""The result of an identification (assembled by :mod:`calib.static.assemble`).

:class:`CalibrationResult` holds everything :func:`calib.static.identify.identify`
produced, in SI: estimates and their covariance (eq. 2.15), the fit
statistics (eqs. 2.12-2.14), studentized residuals and outlier flags, the
identifiable combinations of redundant parameters and the identifiability
report at the solution. :meth:`CalibrationResult.file_statistics` converts
the statistics to the model file's units for the thesis' tables.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from calib.kinematics.model import RobotModel
from calib.static.determined import Determination
from calib.static.identifiability import IdentifiabilityReport
from calib.static.marquardt import IterationLog, Status
from calib.static.residuals import Problem
from calib.static.statistics import (
    FitStatistics,
)

__all__ = ["THESIS_ITERATION_LIMIT", "CalibrationResult", "Combination", "NoiseCheck", "Outlier"]

#: the thesis reads more iterations than this as a malfunction or data error
THESIS_ITERATION_LIMIT = 6


@dataclass(frozen=True)
class Combination:
    """An identifiable combination of redundant parameters, with its estimate.

    Attributes
    ----------
    expression : str
        ``sum c_j p_j`` in words, e.g. ``"c2 + c3"``.
    names : tuple of str
        The parameters ``p_j``.
    coefficients : tuple of float
        ``c_j``, acting on the parameters in the model file's units.
    value : float
        ``sum c_j p_j`` at the estimates, in the model file's units.
    std : float
        Its standard error (eq. 2.15 propagated), same unit.
    """

    expression: str
    names: tuple[str, ...]
    coefficients: tuple[float, ...]
    value: float
    std: float


@dataclass(frozen=True)
class NoiseCheck:
    """Chi-square test of the whitened residuals against the declared noise.

    ``chi2 = |W Y|^2`` follows chi-square with ``dof`` degrees of freedom when
    the declared noise is right and the model complete; a small ``p_value``
    says the residuals hold something the noise does not explain.

    Attributes
    ----------
    chi2 : float
        Sum of squares of the whitened residuals [dimensionless].
    dof : int
        Degrees of freedom ``n_res - rank``.
    p_value : float
        Upper tail probability of ``chi2``.
    """

    chi2: float
    dof: int
    p_value: float


@dataclass(frozen=True)
class Outlier:
    """A calibration point whose studentized residual exceeds the threshold.

    Attributes
    ----------
    point : int
        Row of the MeasurementSet.
    posture, site : str
        Its posture label and site name.
    line : int
        Line of the measurements file.
    t : float
        Largest ``|t|`` of its residual rows.
    label : str
        The point in words.
    """

    point: int
    posture: str
    site: str
    line: int
    t: float
    label: str


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Everything an identification produced, SI.

    Attributes
    ----------
    problem : Problem
        The residuals that were fitted.
    initial_model, model : RobotModel
        Initial estimates and the calibrated model.
    estimated : tuple of int
        Indices of the estimated parameters.
    status : Status
        Why Marquardt stopped; ``message`` says it in words.
    message : str
        Why Marquardt stopped, in words.
    iterations : tuple of IterationLog
        ``x`` [SI] and ``ssq`` of the fitted objective (m^2, or dimensionless
        when whitened) of each accepted iteration.
    statistics : FitStatistics
        SI statistics; :meth:`file_statistics` in the file's units.
    covariance : array, shape (m, m)
        Of the estimates (eq. 2.15) [SI].
    std : array, shape (m,)
        Standard errors [SI]; NaN for non-identifiable parameters.
    identifiability : IdentifiabilityReport
        At the solution.
    combinations : tuple of Combination
        Identifiable combinations of the redundant groups, with values and
        standard errors [SI].
    residuals : array, shape (n_res,)
        Unweighted residuals at the solution [m, rad].
    studentized : array, shape (n_res,)
        Internally studentized residuals (dimensionless).
    outlier_threshold : float
        Two-sided Bonferroni bound on ``|studentized|`` (5 % family-wise).
    outliers : tuple of Outlier
        Calibration points whose studentized residual (robust scale) exceeds
        the bound, the excluded ones included; ``point`` indexes the data
        given to ``identify``.
    jacobian_method, loss : str
        ``exact`` or ``numeric``; ``linear``, ``huber`` or ``cauchy``.
    robust_weights : array, shape (n_res,)
        Final IRLS weights of the robust loss (ones for ``linear``).
    base_selection : IdentifiabilityReport, optional
        The analysis that chose the base set (automatic selection only).
    selection_note : str
        How the estimated set was chosen, in words.
    warnings, site_notes : tuple of str
        Conditioning and convergence warnings; verdicts on estimated sites.
    noise_check : NoiseCheck, optional
        Present when a noise was declared (whitened fit).
    excluded : tuple of Outlier
        Points left out of the fit as gross outliers (``point`` indexes the
        data given to ``identify``; ``t`` against the final fit, by prediction error).
    determined : Determination, optional
        How many parameters the data determine, against the model's structure,
        and which are fixed at their initial values and why.
    alerts : tuple of str
        The warnings a user must not miss (excluded points, data that determine
        fewer parameters than the structure allows, residuals many times the
        noise); also in ``warnings``. The command line repeats them on stderr.
    """

    problem: Problem
    initial_model: RobotModel
    model: RobotModel
    estimated: tuple[int, ...]
    status: Status
    message: str
    iterations: tuple[IterationLog, ...]
    statistics: FitStatistics
    covariance: np.ndarray
    std: np.ndarray
    identifiability: IdentifiabilityReport
    combinations: tuple[Combination, ...]
    residuals: np.ndarray
    studentized: np.ndarray
    outlier_threshold: float
    outliers: tuple[Outlier, ...]
    jacobian_method: str
    loss: str
    robust_weights: np.ndarray
    base_selection: IdentifiabilityReport | None = None
    selection_note: str = ""
    warnings: tuple[str, ...] = field(default=())
    site_notes: tuple[str, ...] = field(default=())
    noise_check: NoiseCheck | None = None
    excluded: tuple[Outlier, ...] = field(default=())
    determined: Determination | None = None
    alerts: tuple[str, ...] = field(default=())

    @property
    def converged(self) -> bool:
        """True when Marquardt converged."""
        return self.status.converged

    @property
    def estimated_names(self) -> tuple[str, ...]:
        """Names of the estimated parameters."""
        return tuple(self.model.parameters[i].name for i in self.estimated)

    @property
    def X(self) -> np.ndarray:
        """Weighted Jacobian at the solution, shape (n_res, n_estimated) [m per SI unit]."""
        return self._X  # type: ignore[attr-defined]

    @property
    def objective_scale(self) -> float:
        """SSQ of the fitted objective per SSQ in the file's units.

        ``length_factor ** 2`` for weighted least squares (the residuals are
        metres where the thesis' are file units), 1 for a whitened fit (both
        dimensionless).
        """
        return 1.0 if self.noise_check is not None else self.initial_model.length_factor**2

    def file_ssq(self, ssq: float) -> float:
        """An SSQ of the fitted objective (e.g. an iteration's) in the file's units.

        Parameters
        ----------
        ssq : float
            SSQ of the fitted objective [m^2, or dimensionless when whitened].

        Returns
        -------
        float
            ``ssq / objective_scale`` (Table 2.2's SSQ).
        """
        return ssq / self.objective_scale

    def file_statistics(self) -> FitStatistics:
        """:attr:`statistics` in the model file's units (Table 2.2, RESULT.json).

        Position sums in ``length_unit^2``, attitude sums in rad^2 times the
        attitude weight in the thesis' convention ``[length_unit^2/rad^2]``, as
        the thesis writes them; ``s`` in the unit of the fitted residuals.

        Returns
        -------
        FitStatistics
        """
        st = self.statistics
        L = self.initial_model.length_factor
        w_file = float(self.problem.attitude_weight or 0.0) / L**2
        return replace(
            st,
            ssq=st.ssq / L**2,
            ssq_r=st.ssq_r / L**2,
            ssq_phi=st.ssq_phi * w_file,
            sigma=st.sigma / L,
            sigma_r=st.sigma_r / L,
            sigma_phi=st.sigma_phi * np.sqrt(w_file),
            s=st.s / np.sqrt(self.objective_scale),
        )

    def correlation(self) -> np.ndarray:
        """Correlation matrix of the estimates.

        Returns
        -------
        array, shape (m, m)
            Dimensionless; NaN rows and columns for non-identifiable parameters.
        """
        d = np.sqrt(np.diag(self.covariance))
        with np.errstate(invalid="ignore", divide="ignore"):
            c = self.covariance / np.outer(d, d)
        bad = ~self.identifiability.identifiable
        c[bad, :] = np.nan
        c[:, bad] = np.nan
        return c
