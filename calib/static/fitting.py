"""One fit of a calibration problem, and the safe default against gross outliers.

:class:`Fitter` runs what :func:`calib.static.identify.identify` asks for on
a problem: Marquardt (eq. 2.9) with the row weighting, the declared noise's
whitening relinearized at the solution, and the robust loss by iteratively
reweighted least squares. :func:`screen` and :func:`exclude` are the default
treatment of gross outliers (docs/outliers.md):

1. flags against a robust scale at the fit (:mod:`calib.static.outliers`);
   when the least-squares fit shows contamination (a flag, or its scale
   far above the robust one), a detection fit with Cauchy's loss from the
   least-squares solution, whose weights give gross errors no pull, and the
   flags at that fit;
2. the gross outliers, points beyond ``GROSS_FACTOR`` times the flag bound
   (about 7.6 for 324 residuals: no Gaussian error reaches it, the chance is
   1e-11, and the lab's non-Gaussian tails stay below it, while a mistyped
   digit, a wrong ball or a bumped probe lands far beyond it), are left out
   and the fit repeated on the rest with the requested loss; points between
   the two bounds stay in, flagged;
3. every point, in or out, is judged again against the refit (a point left
   out by its prediction error), until the set of excluded points stops
   changing. Clean data raise no flag, and their result is that of step 0.

Nothing is excluded when a third or more of the points would be, when the
excluded set does not settle, or when the points kept still spread up to
the bound (then the model, not the points, is wrong: the residuals are
systematic), nor when too few residuals would remain; the result says why.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.static.linalg import scaled_svd
from calib.static.marquardt import IterationLog, MarquardtResult, marquardt
from calib.static.noise import NoiseModel, Weighting, fit_weighting
from calib.static.outliers import (
    contaminated,
    point_scores,
    prediction_studentized,
    robust_row_scales,
)
from calib.static.residuals import Problem
from calib.static.statistics import outlier_threshold

__all__ = [
    "OVERFLOW",
    "Fit",
    "Fitter",
    "Screening",
    "check_finite",
    "check_options",
    "exclude",
    "restrict",
    "screen",
    "ssq_floor",
]

#: tuning constants giving 95 % efficiency at the Gaussian
LOSS_C = {"huber": 1.345, "cauchy": 2.385}
#: rounds of exclude-refit-rejudge before the set is taken as it stands
MAX_ROUNDS = 5
#: a flagged point is a gross outlier, and left out, beyond this multiple of the flag bound
GROSS_FACTOR = 2.0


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
    scale = 1.4826 * np.median(np.abs(r))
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
        if A.size and not (np.all(np.isfinite(A)) and np.max(np.abs(A)) < OVERFLOW):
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
        try:
            return fit_weighting(problem, x, self.noise)
        except (ValueError, np.linalg.LinAlgError) as e:
            if isinstance(e, CalibInputError):
                raise
            raise CalibInputError(f"noise: {e}") from None

    def _marquardt(self, problem: Problem, apply: Weighting, x0: np.ndarray, quiet: bool):
        def fun(x):
            Y, X = problem.evaluate(x, self.jacobian)
            return apply(Y), apply(X)

        first = fun(x0)
        check_finite(problem.data.source, first[0], first[1], " at the initial estimates")
        sol = marquardt(
            fun,
            x0,
            residual=lambda x: apply(problem.residuals(x)),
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
        self, problem: Problem, x0: np.ndarray, loss: str | None = None, *, quiet: bool = False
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

        Returns
        -------
        Fit
        """
        loss = self.loss if loss is None else loss
        plain = self.weighting(problem, x0)
        sol = self._marquardt(problem, plain, x0, quiet)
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


@dataclass(frozen=True)
class Screening:
    """Outcome of the screen for gross outliers.

    Attributes
    ----------
    excluded : array of bool, shape (n_points,)
        Points to leave out.
    scores : array, shape (n_points,)
        ``max |t|`` of each point at the screening fit (robust scale).
    threshold : float
        The flag bound on ``|t|`` (Bonferroni, family-wise rate ``alpha``).
    gross : float
        ``GROSS_FACTOR * threshold``: points beyond it are gross outliers.
    detection : bool
        True when a Cauchy detection fit was run (the least-squares fit was
        contaminated).
    kept_reason : str
        Why flagged points were nonetheless kept ("" when none were).
    """

    excluded: np.ndarray
    scores: np.ndarray
    threshold: float
    gross: float
    detection: bool
    kept_reason: str = ""


def screen(fitter: Fitter, fit: Fit, alpha: float) -> Screening:
    """Flag gross outliers at ``fit`` with a robust scale (module docstring, step 1).

    Parameters
    ----------
    fitter : Fitter
        The identification's fitter.
    fit : Fit
        The converged fit of the full problem.
    alpha : float
        Family-wise false-alarm rate of the flags.

    Returns
    -------
    Screening
    """
    p = fitter.problem
    n_pts = len(p.data)
    thr = outlier_threshold(p.n_residuals, alpha)
    gross = GROSS_FACTOR * thr
    if float(fit.sol.Y @ fit.sol.Y) <= ssq_floor(p, fit.apply):
        return Screening(np.zeros(n_pts, bool), np.zeros(n_pts), thr, gross, False)
    all_in = np.ones(n_pts, bool)
    detection = False
    if fitter.loss == "linear":
        # the least-squares fit's own residuals and Jacobian (its weighting, no robust part)
        scores = fitter.judge(fit.sol.x, all_in, (fit.sol.Y, fit.sol.X, fit.plain.whitened))
        counted = p.row_weights > 0
        Y, s_rob = fitter.last_Y[counted], fitter.last_scale[counted]
        if (scores > thr).any() or contaminated(
            Y, s_rob, fitter.last_dof, p.rows.is_position[counted]
        ):
            detection = True
            det = fitter(p, fit.sol.x, loss="cauchy", quiet=True)
            if det.sol.status.converged:
                scores = fitter.judge(det.sol.x, all_in)
    else:
        scores = fitter.judge(fit.sol.x, all_in)
    flagged = scores > gross
    reason = ""
    if 3 * int(flagged.sum()) >= n_pts:
        reason = (
            f"{int(flagged.sum())} of {n_pts} points are gross outliers, a third or more: the "
            "model, not the points, does not describe the data (swapped or mislabelled columns, "
            "wrong units or sites, an incomplete parameter selection?)"
        )
    elif flagged.any() and restrict(p, ~flagged).n_residuals <= len(p.estimate):
        reason = "too few residuals would remain for the estimated parameters"
    if reason:
        return Screening(np.zeros(n_pts, bool), scores, thr, gross, detection, reason)
    return Screening(flagged, scores, thr, gross, detection)


def exclude(fitter: Fitter, fit: Fit, screened: Screening, alpha: float):
    """Leave the flagged points out, refit, and judge again (module docstring, steps 2-3).

    Parameters
    ----------
    fitter : Fitter
        The identification's fitter.
    fit : Fit
        The fit of the full problem (its solution starts the refit).
    screened : Screening
        The screen's outcome; ``excluded`` has at least one point.
    alpha : float
        Family-wise false-alarm rate.

    Returns
    -------
    fit : Fit
        The fit without the excluded points.
    excluded : tuple of (int, float)
        Excluded points (indices into the full data) with ``|t|`` against the final fit.
    kept_reason : str
        Why the flagged points were kept after all ("" when they were excluded):
        the flagged set did not settle, a third or more of the points, or the
        kept points' residuals spread up to the bound (systematic misfit).
    """
    p = fitter.problem
    out = screened.excluded.copy()
    x, refit, used, scores = fit.sol.x, fit, None, screened.scores
    stable = False
    for _ in range(MAX_ROUNDS):
        sub = restrict(p, ~out)
        if sub.n_residuals <= len(p.estimate):
            break
        candidate = fitter(sub, x, quiet=True)
        if not candidate.sol.status.converged:
            break
        refit, used, x = candidate, out.copy(), candidate.sol.x
        scores = fitter.judge(x, ~out)
        new = scores > screened.gross
        if np.array_equal(new, out):
            stable = True
            break
        if not new.any():
            return fit, (), ""
        out = new
    reason = ""
    if used is None:
        reason = "the fit without them did not converge"
    elif not stable:
        reason = (
            "the flagged set kept changing as points were left out: the residuals are "
            "systematic, not a few gross errors (an incomplete parameter selection?)"
        )
    elif 3 * int(used.sum()) >= len(used):
        reason = (
            f"{int(used.sum())} of {len(used)} points, a third or more: the model, not the "
            "points, does not describe the data"
        )
    elif _systematic_tail(fitter.last_t[~used[p.rows.point]], screened.gross):
        reason = (
            "the points kept have too many residuals just below the bound: the residuals are "
            "systematic, not a few gross errors (an incomplete parameter selection?)"
        )
    if reason or used is None:
        return fit, (), reason
    idx = np.flatnonzero(used)
    return refit, tuple((int(i), float(scores[i])) for i in idx), ""


def _systematic_tail(t: np.ndarray, threshold: float) -> bool:
    """Whether more rows lie between 3 and the bound than Gaussian errors put there.

    Gross outliers stand apart from a Gaussian bulk; the residuals of a model
    that cannot fit the data spread up to the bound and beyond. Allowed:
    the expected count ``e`` plus ``4 sqrt(e) + 2``.
    """
    from scipy import stats  # lazy: scipy.stats is slow to import

    n = len(t)
    e = n * 2.0 * (stats.norm.sf(3.0) - stats.norm.sf(threshold))
    count = int(np.count_nonzero((np.abs(t) > 3.0) & (np.abs(t) <= threshold)))
    return count > e + 4.0 * np.sqrt(e) + 2.0
