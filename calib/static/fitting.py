"""One fit of a calibration problem: Marquardt, whitening, robust loss, overflow checks.

:class:`Fitter` runs what :func:`calib.static.identify.identify` asks for on
a problem (or a subset of its points, :func:`restrict`): Marquardt (eq. 2.9)
with the row weighting, the declared noise's whitening relinearized at the
solution, and the robust loss by iteratively reweighted least squares; its
:meth:`Fitter.judge` studentizes every point against a fit with a robust
scale. The screen for gross outliers that uses it is
:mod:`calib.static.screening`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.static.linalg import ScaledSVD, scaled_svd
from calib.static.marquardt import IterationLog, MarquardtResult, marquardt
from calib.static.median import median
from calib.static.noise import NoiseModel, Weighting, fit_weighting
from calib.static.outliers import point_scores, prediction_studentized, robust_row_scales
from calib.static.residuals import Problem

__all__ = [
    "OVERFLOW",
    "Fit",
    "Fitter",
    "check_finite",
    "check_options",
    "restrict",
    "robust_weights",
    "ssq_floor",
]

#: tuning constants giving 95 % efficiency at the Gaussian
LOSS_C = {"huber": 1.345, "cauchy": 2.385}


def check_options(rank_rtol: float, outlier_alpha: float) -> None:
    """Refuse thresholds that make every rank 0 or every point an outlier.

    Parameters
    ----------
    rank_rtol : float
        Relative singular-value threshold, in (0, 1).
    outlier_alpha : float
        Family-wise false-alarm rate, in (0, 1).

    Raises
    ------
    CalibInputError
        Naming the option.
    """
    for name, v in (("rank_rtol", rank_rtol), ("outlier_alpha", outlier_alpha)):
        if not (np.isfinite(v) and 0.0 < v < 1.0):
            raise CalibInputError(f"{name}: expected a number in (0, 1), got {v!r}")


def robust_weights(r: np.ndarray, loss: str) -> np.ndarray:
    """IRLS weights ``psi(u) / u`` with ``u = r / (c * scale)``, MAD scale.

    Parameters
    ----------
    r : array, shape (n_res,)
        Weighted residuals.
    loss : {"huber", "cauchy"}
        The loss.

    Returns
    -------
    array, shape (n_res,)
        Weights in (0, 1].
    """
    scale = 1.4826 * median(np.abs(r))
    if scale <= 0:
        return np.ones_like(r)
    u = np.abs(r) / (LOSS_C[loss] * scale)
    if loss == "huber":
        return np.minimum(1.0, 1.0 / np.maximum(u, 1e-300))
    return 1.0 / (1.0 + u**2)


def ssq_floor(problem: Problem, apply: Weighting) -> float:
    """SSQ that rounding alone produces: the fit is exact below it.

    The rounding of the larger of one file length unit and the largest
    measured coordinate, on every position row [m]; the same number of
    radians on attitude rows.

    Parameters
    ----------
    problem : Problem
        The fitted problem.
    apply : Weighting
        Its row weighting.

    Returns
    -------
    float
        In the unit of the weighted SSQ.
    """
    L = problem.model.length_factor
    scale = max(1.0, float(np.nanmax(np.abs(problem.data.position), initial=0.0)) / L)
    unit = np.where(problem.rows.is_position, L, 1.0)
    e = apply(unit * (100.0 * np.finfo(float).eps * scale))
    return float(e @ e)


def restrict(problem: Problem, keep: np.ndarray) -> Problem:
    """The problem on the points ``keep`` (boolean mask over its data).

    Parameters
    ----------
    problem : Problem
        The full problem.
    keep : array of bool, shape (n_points,)
        Points to keep.

    Returns
    -------
    Problem
    """
    return Problem(
        problem.model,
        problem.data.subset(keep),
        problem.estimate,
        problem.use_position,
        problem.use_attitude,
        problem.attitude_form,
        problem.attitude_weight,
    )


@dataclass(frozen=True, eq=False)
class Fit:
    """One fit: the problem, Marquardt's last run, and its weightings.

    Attributes
    ----------
    problem : Problem
        What was fitted.
    sol : MarquardtResult
        The last Marquardt run.
    logs : tuple of IterationLog
        Every accepted iteration, renumbered in sequence.
    apply, plain : Weighting
        Final weighting with and without the robust weights.
    w_rob : array, shape (n_res,)
        Robust weights (ones for the linear loss).
    """

    problem: Problem
    sol: MarquardtResult
    logs: tuple[IterationLog, ...]
    apply: Weighting
    plain: Weighting
    w_rob: np.ndarray


def _renumber(log: IterationLog, offset: int) -> IterationLog:
    return IterationLog(offset, log.x, log.ssq, log.lam, log.step, log.evaluations)


#: whitenings a :class:`Fitter` keeps for reuse (problem, estimates)
WHITENINGS_KEPT = 4

#: no weighted residual or derivative of a meaningful fit comes near this (m or whitened)
OVERFLOW = 1e100


def check_finite(source: str, Y: np.ndarray, X: np.ndarray | None = None, where: str = "") -> None:
    """Refuse weighted residuals or derivatives that overflow, where they arise.

    Squares of values beyond :data:`OVERFLOW` overflow in the sums of squares
    and column norms that follow; such values come from a weight, a measured
    value or a model value far out of scale, never from a meaningful fit.

    Parameters
    ----------
    source : str
        The data file (for the message).
    Y : array, shape (n_res,)
        Weighted residuals.
    X : array, shape (n_res, m), optional
        Weighted Jacobian.
    where : str
        Where they were evaluated, for the message.

    Raises
    ------
    CalibInputError
    """
    for A in (Y,) if X is None else (Y, X):
        # finite and |A| < OVERFLOW everywhere, without temporaries: a NaN makes min and
        # max NaN and both comparisons false
        if A.size and not (A.min() > -OVERFLOW and A.max() < OVERFLOW):
            raise CalibInputError(
                f"{source}: the weighted residuals or their derivatives{where} overflow (beyond "
                f"{OVERFLOW:g}): a weight, a measured value or a model value is far out of scale"
            )


class Fitter:
    """Runs the fits of one identification (same options, any subset of points).

    Parameters
    ----------
    problem : Problem
        The full problem (its options are reused for subsets).
    noise : NoiseModel, optional
        Declared noise (whitening).
    jacobian, loss : str
        As for :func:`calib.static.identify.identify`.
    max_iter : int
        Iteration cap per Marquardt run.
    ftol, xtol, rank_rtol : float
        Marquardt's tolerances and rank threshold.
    callback : callable, optional
        Receives each accepted iteration.
    """

    def __init__(
        self,
        problem: Problem,
        noise: NoiseModel | None,
        jacobian: str,
        loss: str,
        max_iter: int,
        ftol: float,
        xtol: float,
        rank_rtol: float,
        callback: Callable[[IterationLog], None] | None,
    ) -> None:
        self.problem = problem
        self.noise = noise
        self.jacobian = jacobian
        self.loss = loss
        self.max_iter = max_iter
        self.ftol, self.xtol, self.rtol = ftol, xtol, rank_rtol
        self.callback = callback
        #: rows' studentized residuals, scales, weighted residuals and the fit's
        #: degrees of freedom of the last :meth:`judge`
        self.last_t = self.last_scale = self.last_Y = np.zeros(0)
        self.last_dof = 0
        # SI residuals are the thesis' file-unit ones times L (weighted least squares)
        # or the same (whitened): the absolute tolerances scale with them
        self.scale = 1.0 if noise is not None else problem.model.length_factor
        self._whitenings: list[tuple[Problem, bytes, Weighting]] = []

    def weighting(self, problem: Problem, x: np.ndarray) -> Weighting:
        """The fit's row weighting of ``problem`` at ``x`` (noise linearized there).

        Parameters
        ----------
        problem : Problem
            The (sub)problem.
        x : array, shape (m,)
            Estimates [SI].

        Returns
        -------
        Weighting
        """
        if self.noise is None:
            return fit_weighting(problem, x, None)
        # a whitening depends on the problem and x alone: the detection fit and the
        # judgements ask again for ones the fits computed (each is its own object)
        key = np.asarray(x, dtype=float).tobytes()
        for p, k, w in self._whitenings:
            if p is problem and k == key:
                return w
        try:
            w = fit_weighting(problem, x, self.noise)
            self._whitenings = [*self._whitenings[-(WHITENINGS_KEPT - 1) :], (problem, key, w)]
            return w
        except (ValueError, np.linalg.LinAlgError) as e:
            if isinstance(e, CalibInputError):
                raise
            raise CalibInputError(f"noise: {e}") from None

    def _marquardt(
        self,
        problem: Problem,
        apply: Weighting,
        x0: np.ndarray,
        quiet: bool,
        first: tuple[np.ndarray, np.ndarray] | None = None,
    ):
        def fun(x):
            Y, X = problem.evaluate(x, self.jacobian)
            return apply(Y, own=True), apply(X, own=True)

        first = fun(x0) if first is None else first
        check_finite(problem.data.source, first[0], first[1], " at the initial estimates")
        sol = marquardt(
            fun,
            x0,
            residual=lambda x: apply(problem.residuals(x), own=True),
            max_iter=self.max_iter,
            ftol=self.ftol,
            xtol=self.xtol,
            ssq_floor=ssq_floor(problem, apply),
            rtol=self.rtol,
            callback=None if quiet else self.callback,
            residual_scale=self.scale,
            first=first,
        )
        check_finite(problem.data.source, sol.Y, sol.X, " at the solution")
        return sol

    def __call__(
        self,
        problem: Problem,
        x0: np.ndarray,
        loss: str | None = None,
        *,
        quiet: bool = False,
        first: tuple[Weighting, np.ndarray, np.ndarray] | None = None,
    ) -> Fit:
        """Fit ``problem`` from ``x0`` with the loss (default the identification's).

        Parameters
        ----------
        problem : Problem
            The (sub)problem.
        x0 : array, shape (m,)
            Start [SI].
        loss : str, optional
            Overrides the loss (the Cauchy detection fit).
        quiet : bool
            No progress callback (the screen's detection fit and refits).
        first : (Weighting, array, array), optional
            The weighting at ``x0`` and the weighted residuals (n_res,) and
            Jacobian (n_res, m) it gives there, when the caller has them (the
            base selection evaluated them): not evaluated again.

        Returns
        -------
        Fit
        """
        loss = self.loss if loss is None else loss
        if first is None:
            plain, start = self.weighting(problem, x0), None
        else:
            plain, start = first[0], first[1:]
        sol = self._marquardt(problem, plain, x0, quiet, start)
        logs = list(sol.iterations)
        if self.noise is not None and sol.status.converged:
            # the joint derivatives in the noise covariance, taken at the solution
            plain = self.weighting(problem, sol.x)
            sol = self._marquardt(problem, plain, sol.x, quiet)
            logs += [_renumber(lg, len(logs)) for lg in sol.iterations[1:]]
        apply = plain
        w_rob = np.ones(problem.n_residuals)
        if loss != "linear":
            for _ in range(20):
                w_new = robust_weights(plain(problem.residuals(sol.x)), loss)
                apply = plain.with_robust(np.sqrt(w_new))
                sol = self._marquardt(problem, apply, sol.x, quiet)
                logs += [_renumber(lg, len(logs)) for lg in sol.iterations[1:]]
                done = np.max(np.abs(w_new - w_rob)) < 1e-6
                w_rob = w_new
                if done:
                    break
        return Fit(problem, sol, tuple(logs), apply, plain, w_rob)

    def judge(
        self,
        x: np.ndarray,
        keep: np.ndarray,
        evaluated: tuple[np.ndarray, np.ndarray, bool] | None = None,
        svd: ScaledSVD | None = None,
    ) -> np.ndarray:
        """``max |t|`` of every point of the full problem against a fit of ``keep``.

        Parameters
        ----------
        x : array, shape (m,)
            Estimates of the fit [SI].
        keep : array of bool, shape (n_points,)
            Points that were in the fit.
        evaluated : (Y, X, whitened), optional
            The weighted residuals and Jacobian of the full problem at ``x``
            when the caller has them (a least-squares fit of every point).
        svd : ScaledSVD, optional
            ``scaled_svd`` of the fitted rows of that Jacobian (every point
            fitted), when the caller has it.

        Returns
        -------
        array, shape (n_points,)
            Scores; points in the fit internally studentized, the others by
            their prediction error; robust scale of the fitted rows. The rows'
            ``t``, scales and the fit's degrees of freedom are kept in
            ``last_t``, ``last_scale``, ``last_dof``.
        """
        p = self.problem
        if evaluated is None:
            w = self.weighting(p, x)
            Y, X, whitened = w(p.residuals(x)), w(p.jacobian(x)), w.whitened  # exact: cheap
        else:
            Y, X, whitened = evaluated
        fitted = keep[p.rows.point]
        pos = p.rows.is_position
        if svd is None or evaluated is None or not fitted.all():
            svd = scaled_svd(X[fitted], self.rtol)
        counted = (p.row_weights > 0)[fitted]
        dof = int(counted.sum()) - svd.rank
        s_fit = robust_row_scales(Y[fitted], pos[fitted], dof, whitened=whitened, counted=counted)
        s = np.zeros(len(Y))
        for kind in (pos, ~pos):
            sel = kind[fitted]
            if sel.any():
                s[kind] = s_fit[sel][0]
        t = prediction_studentized(Y, X, fitted, s, self.rtol, svd=svd)
        self.last_t, self.last_scale, self.last_dof, self.last_Y = t, s, dof, Y
        return point_scores(p.rows.point, t, len(p.data))
