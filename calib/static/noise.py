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
from typing import TYPE_CHECKING

import numpy as np

from calib.static.residuals import Problem, thesis_attitude_weight

if TYPE_CHECKING:  # scipy.sparse is imported by whitening alone: fits without noise skip it
    import scipy.sparse as sp

__all__ = ["NoiseModel", "Weighting", "fit_weighting", "whitening_matrix"]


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
        if not (np.isfinite(self.position) and self.position > 0):
            raise ValueError(
                f"noise: position standard deviation must be finite and > 0, got {self.position}"
            )
        if not (np.isfinite(self.attitude) and self.attitude >= 0):
            raise ValueError(
                f"noise: attitude standard deviation must be finite and >= 0, got {self.attitude}"
            )
        if self.joints is not None:
            j = np.asarray(self.joints, dtype=float)
            if j.ndim != 1 or np.any(j < 0) or not np.all(np.isfinite(j)):
                raise ValueError("noise: joints must be a vector of standard deviations >= 0")
            object.__setattr__(self, "joints", j)


def whitening_matrix(problem: Problem, x: np.ndarray, noise: NoiseModel) -> sp.csr_matrix:
    """Block-diagonal ``W`` with ``W Sigma W^T = I`` for the residuals of ``problem``.

    ``Sigma_q = diag(sigma^2) + X_theta,q diag(sigma_theta^2) X_theta,q^T``
    for each posture ``q`` (module docstring), factored ``Sigma_q = L_q L_q^T``;
    ``W_q = L_q^-1``.

    Parameters
    ----------
    problem : Problem
        Its residual rows [m, rad].
    x : array, shape (n_estimated,)
        Estimated parameters at which the joint derivatives are taken [SI].
    noise : NoiseModel
        The declared noise [SI].

    Returns
    -------
    scipy.sparse.csr_matrix, shape (n_res, n_res)
        ``W`` [1/m on position rows, 1/rad on attitude rows].
    """
    rows = problem.rows
    var = np.where(rows.is_position, noise.position**2, noise.attitude**2)
    if np.any(var[~rows.is_position] == 0):
        raise ValueError("noise: attitude rows need an attitude standard deviation > 0")
    n_res = problem.n_residuals
    model = problem.model.with_vector(problem.full_vector(x))
    Xt = None
    joints = noise.joints
    if joints is not None:
        if len(joints) != model.n_joints:
            raise ValueError(f"noise: {model.n_joints} joint standard deviations expected")
        # d theta0 = d theta: the theta0 columns are the joint derivatives
        theta0 = tuple(p.index for p in model.parameters if p.kind == "theta0")
        joint_problem = problem.with_estimate(theta0, model)
        Xt = joint_problem.jacobian(joint_problem.initial())
    posture = problem.posture_of_row
    try:
        data_i, row_i, col_i = _blocks(posture, var, Xt, joints)
    except np.linalg.LinAlgError:
        data_i, row_i, col_i = _blocks_one_by_one(problem, posture, var, Xt, joints)
    import scipy.sparse as sp

    return sp.csr_matrix((data_i, (row_i, col_i)), shape=(n_res, n_res))


def _blocks(posture: np.ndarray, var: np.ndarray, Xt, joints):
    """The entries of every posture's ``W_q``, postures of one size factored together.

    The same numbers, in the same order, as :func:`_blocks_one_by_one`: a
    stack of small matrices goes through the same BLAS and LAPACK calls, one
    matrix at a time, as each matrix alone. Raises ``LinAlgError`` when a
    block is not positive definite (the loop then names the posture).
    """
    order = np.argsort(posture, kind="stable")  # rows of each posture, ascending
    _q, starts, counts = np.unique(posture[order], return_index=True, return_counts=True)
    pieces: list[tuple[np.ndarray, np.ndarray, np.ndarray] | None] = [None] * len(starts)
    for size in np.unique(counts):
        g = np.flatnonzero(counts == size)
        R = order[starts[g][:, None] + np.arange(size)]  # (G, size) rows of each posture
        S = var[R][:, :, None] * np.eye(size)  # np.diag of each posture's variances
        if Xt is not None and joints is not None:
            J = Xt[R]  # (G, size, n)
            S = S + (J * joints**2) @ J.transpose(0, 2, 1)
        L = np.linalg.cholesky(S)
        W = np.linalg.solve(L, np.broadcast_to(np.eye(size), S.shape))
        data = W.reshape(len(g), -1)
        rows = np.repeat(R, size, axis=1)  # meshgrid(r, r, indexing="ij"), flattened
        cols = np.tile(R, (1, size))
        for k, j in enumerate(g):
            pieces[j] = (data[k], rows[k], cols[k])
    return tuple(np.concatenate([p[i] for p in pieces]) for i in range(3))  # type: ignore[index]


def _blocks_one_by_one(problem: Problem, posture: np.ndarray, var: np.ndarray, Xt, joints):
    """:func:`_blocks` posture by posture, naming the first block that cannot be factored."""
    labels = problem.data.postures()[0]
    data_i, row_i, col_i = [], [], []
    for q in np.unique(posture):
        r = np.flatnonzero(posture == q)
        S = np.diag(var[r])
        if Xt is not None and joints is not None:
            J = Xt[r]
            S = S + (J * joints**2) @ J.T
        try:
            Lq = np.linalg.cholesky(S)
        except np.linalg.LinAlgError:
            raise ValueError(
                f"noise: the declared covariance of posture {labels[q]} is not positive definite "
                "(standard deviations too small for double precision?)"
            ) from None
        Wq = np.linalg.solve(Lq, np.eye(len(r)))
        rr, cc = np.meshgrid(r, r, indexing="ij")
        data_i.append(Wq.ravel())
        row_i.append(rr.ravel())
        col_i.append(cc.ravel())
    return np.concatenate(data_i), np.concatenate(row_i), np.concatenate(col_i)


class Weighting:
    """The row scaling of a fit: ``A -> sr * W (sw * A)``.

    Without declared noise ``sw = sqrt(row_weights)`` (data weights, and the
    attitude weight [m^2/rad^2] on attitude rows) and the weighted residuals
    are in metres. With declared noise the residuals are whitened, ``W``
    (:func:`whitening_matrix`), and so dimensionless; the data weights and the
    attitude weight relative to the thesis' (``thesis_attitude_weight``) are
    then extra factors ``sw`` before the whitening.

    Parameters
    ----------
    sw : array, shape (n_res,)
        Square roots of the row weights before the whitening.
    W : scipy.sparse matrix, shape (n_res, n_res), optional
        Whitening matrix.
    sr : array, shape (n_res,), optional
        Square roots of robust (IRLS) weights, after the whitening.
    """

    def __init__(self, sw: np.ndarray, W: sp.csr_matrix | None = None, sr=None) -> None:
        self.sw = np.asarray(sw, dtype=float)
        self.W = W
        self.sr = None if sr is None else np.asarray(sr, dtype=float)
        # unit weights (the usual file): x * 1.0 is x, bit for bit (signed zeros, NaN too)
        self._unit = bool(np.all(self.sw == 1.0))

    @property
    def whitened(self) -> bool:
        """True when the rows are whitened by a declared noise."""
        return self.W is not None

    def with_robust(self, sr: np.ndarray) -> Weighting:
        """The same weighting followed by robust weights.

        Parameters
        ----------
        sr : array, shape (n_res,)
            Square roots of the IRLS weights.

        Returns
        -------
        Weighting
        """
        return Weighting(self.sw, self.W, sr)

    def __call__(self, A: np.ndarray, *, own: bool = False) -> np.ndarray:
        """Apply the weighting.

        Parameters
        ----------
        A : array, shape (n_res,) or (n_res, m)
            Residuals [m, rad] or Jacobian rows.
        own : bool
            The caller gives ``A`` away (a freshly evaluated Jacobian): it is
            scaled in place instead of copied (the same numbers).

        Returns
        -------
        array, same shape
            Weighted rows [m], or whitened rows [dimensionless].
        """
        sw = self.sw if A.ndim == 1 else self.sw[:, None]
        mine = own and A.dtype == np.float64 and A.flags.writeable
        if self._unit and A.dtype == np.float64 and A.shape[0] == len(self.sw):
            if not mine and self.W is None:  # A * 1.0 is a copy of A
                A = A.copy(order="K")
        elif mine and self.W is None:
            A = np.multiply(A, sw, out=A)
        else:
            A = A * sw
        if self.W is not None:
            A = self.W @ A
        if self.sr is not None:  # A is a new array here: scaled in place
            np.multiply(A, self.sr if A.ndim == 1 else self.sr[:, None], out=A)
        return A


def fit_weighting(problem: Problem, x: np.ndarray, noise: NoiseModel | None) -> Weighting:
    """The row scaling of a fit of ``problem`` (:class:`Weighting`).

    Parameters
    ----------
    problem : Problem
        Rows and weights.
    x : array, shape (n_estimated,)
        Estimated parameters [SI] at which a noise's joint term is linearized.
    noise : NoiseModel, optional
        Declared noise; ``None`` for weighted least squares.

    Returns
    -------
    Weighting
    """
    if noise is None:
        return Weighting(np.sqrt(problem.row_weights))
    rel = problem.row_weights.copy()
    rel[~problem.rows.is_position] /= thesis_attitude_weight(problem.model)
    return Weighting(np.sqrt(rel), whitening_matrix(problem, x, noise))
