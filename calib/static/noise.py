"""Declared measurement noise and the whitening it implies (generalized weighting).

The thesis weights residuals to reduce the effect of less precise postures or
sites (section 2.3.2). When the noise of the instruments is known, the
statistically right weighting is its inverse covariance. Two sources matter
on a real robot:

- the measuring instrument: independent errors per coordinate (a CMA's
  repeatability ``sigma_p``, an attitude sensor's ``sigma_phi``);
- the robot's own holding error: a servo holds each joint within
  ``sigma_theta`` of the commanded count, which moves *every* site of a
  posture together. Its covariance in the residuals of posture ``q`` is
  ``X_theta,q diag(sigma_theta^2) X_theta,q^T`` with ``X_theta`` the
  derivatives of the predictions with respect to the joint variables.

Each posture's block ``Sigma_q`` is factored, ``Sigma_q = L_q L_q^T``, and the
residuals and Jacobian rows of the posture are multiplied by ``L_q^-1``.
Then the residuals are unit-variance and uncorrelated when the declaration
is right: ``SSQ`` follows a chi-square distribution with the fit's degrees
of freedom, and the covariance of the estimates is honest even though the
errors of one posture are correlated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from calib.static.residuals import Problem

__all__ = ["NoiseModel", "whitening_matrix"]


@dataclass(frozen=True)
class NoiseModel:
    """Declared noise of the measurements.

    Attributes
    ----------
    position : float
        Standard deviation of a measured coordinate [m].
    attitude : float
        Standard deviation of a measured Euler angle or matrix element [rad]
        (0 when no attitude is measured).
    joints : array, shape (n,), optional
        Standard deviation of each joint variable about its commanded value
        [rad] or [m] (servo holding error).
    """

    position: float
    attitude: float = 0.0
    joints: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not self.position > 0:
            raise ValueError("noise: position standard deviation must be > 0")
        if self.attitude < 0:
            raise ValueError("noise: attitude standard deviation must be >= 0")
        if self.joints is not None:
            j = np.asarray(self.joints, dtype=float)
            if j.ndim != 1 or np.any(j < 0) or not np.all(np.isfinite(j)):
                raise ValueError("noise: joints must be a vector of standard deviations >= 0")
            object.__setattr__(self, "joints", j)


def whitening_matrix(problem: Problem, x: np.ndarray, noise: NoiseModel) -> sp.csr_matrix:
    """Block-diagonal ``W`` with ``W Sigma W^T = I`` for the residuals of ``problem``.

    Parameters
    ----------
    problem : Problem
        Its rows are in the file's length unit (position) and rad (attitude).
    x : array
        Estimated parameters at which the joint derivatives are taken [SI].
    noise : NoiseModel
    """
    rows = problem.rows
    L = problem.model.length_factor
    var = np.where(rows.is_position, (noise.position / L) ** 2, noise.attitude**2)
    if np.any(var[~rows.is_position] == 0):
        raise ValueError("noise: attitude rows need an attitude standard deviation > 0")
    n_res = problem.n_residuals
    model = problem.model.with_vector(problem.full_vector(x))
    Xt = None
    if noise.joints is not None:
        if len(noise.joints) != model.n_joints:
            raise ValueError(f"noise: {model.n_joints} joint standard deviations expected")
        # d theta0 = d theta: the theta0 columns are the joint derivatives
        theta0 = tuple(p.index for p in model.parameters if p.kind == "theta0")
        joint_problem = Problem(
            model,
            problem.data,
            theta0,
            problem.use_position,
            problem.use_attitude,
            problem.attitude_form,
            problem.attitude_weight,
        )
        Xt = joint_problem.jacobian(joint_problem.initial())
    posture = problem._posture_index[rows.point]  # type: ignore[attr-defined]
    data_i, row_i, col_i = [], [], []
    for q in np.unique(posture):
        r = np.flatnonzero(posture == q)
        S = np.diag(var[r])
        if Xt is not None:
            J = Xt[r]
            S = S + (J * noise.joints**2) @ J.T
        Lq = np.linalg.cholesky(S)
        Wq = np.linalg.solve(Lq, np.eye(len(r)))
        rr, cc = np.meshgrid(r, r, indexing="ij")
        data_i.append(Wq.ravel())
        row_i.append(rr.ravel())
        col_i.append(cc.ravel())
    return sp.csr_matrix(
        (np.concatenate(data_i), (np.concatenate(row_i), np.concatenate(col_i))),
        shape=(n_res, n_res),
    )
