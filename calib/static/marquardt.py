"""Marquardt's nonlinear least-squares algorithm (thesis section 2.3.2, eq. 2.9).

Minimizes ``SSQ = |Y(x)|^2`` where ``Y`` is the (weighted) residual vector
``measured - predicted`` and ``X = d predicted / dx``. Each iteration solves
the damped normal equations of Marquardt (1963) in scaled form,

    (Xs^T Xs + lam I) beta_s = Xs^T Y,     Xs = X D^-1,  beta = D^-1 beta_s,

with ``D = diag(|X_j|)``, so that the step does not depend on the units of
the parameters. ``lam -> 0`` gives the Gauss-Newton step of eq. 2.9;
large ``lam`` a short gradient step. The solve uses the SVD of ``Xs`` and
drops directions with singular values below ``rtol * s_max``: redundant
parameter combinations are then never moved (a minimum-norm step), so a
redundant selection converges to the minimum SSQ without wandering off.

Stopping (checked after each accepted step):

- ``ftol``: relative reduction ``(SSQ_old - SSQ_new) / SSQ_old <= ftol``;
- ``xtol``: scaled step ``|beta_s| <= xtol * (xtol * residual_scale + |D x|)``
  (``residual_scale`` gives the absolute part the unit of the residuals);
- ``SSQ`` below ``ssq_floor`` (noise-free data fitted exactly);
- ``max_iter`` accepted iterations, or ``lam`` growing past ``lam_max``
  without any decrease (no descent left: reported as converged only when the
  reduction a Gauss-Newton step predicts is negligible).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum

import numpy as np

from calib.static.linalg import ScaledSVD, scaled_svd

__all__ = ["IterationLog", "MarquardtResult", "Status", "marquardt"]


class Status(Enum):
    """Why Marquardt's iteration stopped; the value is the sentence shown."""

    CONVERGED_FTOL = "relative SSQ change below ftol"
    CONVERGED_XTOL = "step size below xtol"
    CONVERGED_EXACT = "SSQ at the floor (data fitted exactly)"
    CONVERGED_NO_DESCENT = "no further decrease possible and gradient negligible"
    MAX_ITER = "iteration cap reached before convergence"
    STALLED = "no decrease found although the gradient is not negligible"

    @property
    def converged(self) -> bool:
        """True for the ``CONVERGED_*`` statuses."""
        return self.name.startswith("CONVERGED")


@dataclass(frozen=True)
class IterationLog:
    """One accepted Marquardt iteration (iteration 0 is the initial estimate).

    Attributes
    ----------
    iteration : int
        0 for the initial estimates, then one per accepted step.
    x : array, shape (m,)
        Parameter values after the iteration [SI].
    ssq : float
        Weighted sum of squares (eq. 2.8).
    lam : float
        Marquardt damping used for the accepted step (0 for iteration 0).
    step : float
        Norm of the scaled step ``|beta_s|``.
    evaluations : int
        Residual evaluations so far.
    """

    iteration: int
    x: np.ndarray
    ssq: float
    lam: float
    step: float
    evaluations: int


@dataclass(frozen=True)
class MarquardtResult:
    """Outcome of :func:`marquardt`.

    Attributes
    ----------
    x : array, shape (m,)
        Final estimates.
    Y : array, shape (n,)
        Weighted residuals at ``x``.
    X : array, shape (n, m)
        Weighted Jacobian at ``x``.
    ssq : float
        ``|Y|^2`` (eq. 2.8).
    status : Status
        Why the iteration stopped.
    iterations : tuple of IterationLog
        Accepted iterations, the initial estimate first.
    evaluations : int
        Residual evaluations.
    """

    x: np.ndarray
    Y: np.ndarray
    X: np.ndarray
    ssq: float
    status: Status
    iterations: tuple[IterationLog, ...]
    evaluations: int

    @property
    def converged(self) -> bool:
        """True when the status is a convergence."""
        return self.status.converged

    @property
    def message(self) -> str:
        """The status in words."""
        return self.status.value


def _scaled_step(svd: ScaledSVD, g: np.ndarray, lam: float):
    """Damped step in scaled coordinates from ``g = U^T Y``."""
    s, V = svd.s[svd.keep], svd.Vt[: len(svd.s)][svd.keep].T
    # g @ g is the reduction of SSQ that a full Gauss-Newton step predicts
    return V @ (s / (s**2 + lam) * g), float(g @ g)


def marquardt(
    fun: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    *,
    residual: Callable[[np.ndarray], np.ndarray] | None = None,
    max_iter: int = 20,
    ftol: float = 1e-10,
    xtol: float = 1e-10,
    ssq_floor: float = 1e-28,
    lam0: float = 1e-3,
    lam_max: float = 1e12,
    rtol: float = 1e-8,
    callback: Callable[[IterationLog], None] | None = None,
    first: tuple[np.ndarray, np.ndarray] | None = None,
    residual_scale: float = 1.0,
) -> MarquardtResult:
    """Run Marquardt's algorithm.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> (Y, X)``: residuals ``measured - predicted``, shape (n,),
        and Jacobian ``d predicted / dx``, shape (n, m); both weighted.
    x0 : array, shape (m,)
        Initial estimates.
    residual : callable, optional
        ``residual(x) -> Y`` alone, used to test trial steps cheaply;
        defaults to ``fun(x)[0]``.
    max_iter : int
        Cap on accepted iterations.
    ftol, xtol, ssq_floor : float
        Stopping tolerances (module docstring). When no damping gives a
        decrease, the run counts as converged if the reduction a full
        Gauss-Newton step predicts is below ``max(ftol * SSQ, ssq_floor)``.
    lam0, lam_max : float
        Initial damping and the damping at which the search gives up.
    rtol : float
        Singular values of the scaled Jacobian below ``rtol * s_max`` are dropped.
    callback : callable, optional
        Called with each :class:`IterationLog` as it is accepted (progress).
    first : (Y, X), optional
        ``fun(x0)`` when the caller has it already.
    residual_scale : float
        Size of one residual unit, for the absolute part of the ``xtol``
        test (the step ``|beta_s|`` has the unit of the residuals): e.g. the
        model file's length unit [m] when residuals in metres are to stop as
        the thesis' residuals in that unit do.

    Returns
    -------
    MarquardtResult
        The solution ``x`` (m,), its residuals ``Y`` (n,) and Jacobian ``X``
        (n, m), ``SSQ``, the stopping status and the iteration log.
    """
    res = residual if residual is not None else (lambda x: fun(x)[0])
    x = np.array(x0, dtype=float)
    Y, X = fun(x) if first is None else first
    evals = 1
    ssq = float(Y @ Y)
    logs = [IterationLog(0, x.copy(), ssq, 0.0, 0.0, evals)]
    if callback:
        callback(logs[0])
    lam = lam0
    status = Status.MAX_ITER
    if ssq <= ssq_floor:
        return MarquardtResult(x, Y, X, ssq, Status.CONVERGED_EXACT, tuple(logs), evals)
    for it in range(1, max_iter + 1):
        svd = scaled_svd(X, rtol)
        D = svd.D
        g = svd.project(Y)
        accepted = False
        while lam <= lam_max:
            beta_s, predicted = _scaled_step(svd, g, lam)
            x_new = x + beta_s / D
            Y_new = res(x_new)
            evals += 1
            ssq_new = float(Y_new @ Y_new)
            if np.isfinite(ssq_new) and ssq_new < ssq:
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            negligible = predicted <= max(ftol * ssq, ssq_floor)
            status = Status.CONVERGED_NO_DESCENT if negligible else Status.STALLED
            break
        step = float(np.linalg.norm(beta_s))
        size = float(np.linalg.norm(D * x))
        reduction = (ssq - ssq_new) / ssq
        x = x_new
        del svd, X  # the factorization and the Jacobian of the step: not kept beside the new one
        Y, X = fun(x)
        evals += 1
        ssq = float(Y @ Y)
        logs.append(IterationLog(it, x.copy(), ssq, lam, step, evals))
        if callback:
            callback(logs[-1])
        lam = max(lam / 10.0, 1e-12)
        if ssq <= ssq_floor:
            status = Status.CONVERGED_EXACT
            break
        if reduction <= ftol:
            status = Status.CONVERGED_FTOL
            break
        if step <= xtol * (xtol * residual_scale + size):
            status = Status.CONVERGED_XTOL
            break
    return MarquardtResult(x, Y, X, ssq, status, tuple(logs), evals)
