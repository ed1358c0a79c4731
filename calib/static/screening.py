"""The safe default against gross outliers: screen, leave out, fit again.

:func:`screen` and :func:`exclude` are the default treatment of gross
outliers by :func:`calib.static.identify.identify` (docs/outliers.md), on
the fits of :class:`calib.static.fitting.Fitter`:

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
   changing. Clean data raise no flag, and their result is the least-squares fit.

Nothing is excluded when a third or more of the points would be, when the
excluded set does not settle, or when the points kept still spread up to
the bound (then the model, not the points, is wrong: the residuals are
systematic), nor when too few residuals would remain; the result says why.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.static.fitting import Fit, Fitter, restrict, ssq_floor
from calib.static.linalg import ScaledSVD
from calib.static.outliers import contaminated
from calib.static.statistics import outlier_threshold

__all__ = ["GROSS_FACTOR", "MAX_ROUNDS", "Screening", "exclude", "screen"]

#: rounds of exclude-refit-rejudge before the set is taken as it stands
MAX_ROUNDS = 5
#: a flagged point is a gross outlier, and left out, beyond this multiple of the flag bound
GROSS_FACTOR = 2.0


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


def screen(fitter: Fitter, fit: Fit, alpha: float, svd: ScaledSVD | None = None) -> Screening:
    """Flag gross outliers at ``fit`` with a robust scale (module docstring, step 1).

    Parameters
    ----------
    fitter : Fitter
        The identification's fitter.
    fit : Fit
        The converged fit of the full problem.
    alpha : float
        Family-wise false-alarm rate of the flags.
    svd : ScaledSVD, optional
        ``scaled_svd(fit.sol.X, rtol)`` when the caller has it (not refactored).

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
        evaluated = (fit.sol.Y, fit.sol.X, fit.plain.whitened)
        scores = fitter.judge(fit.sol.x, all_in, evaluated, svd=svd)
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
    # scipy.stats.norm.sf(x) is ndtr(-x), bit for bit, without importing scipy.stats
    from scipy.special import ndtr

    n = len(t)
    e = n * 2.0 * (ndtr(-3.0) - ndtr(-threshold))
    count = int(np.count_nonzero((np.abs(t) > 3.0) & (np.abs(t) <= threshold)))
    return count > e + 4.0 * np.sqrt(e) + 2.0
