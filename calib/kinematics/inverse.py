"""Inverse kinematics with a (calibrated) model: the correction phase (thesis 2.3.3).

"During correction, parameter values from the identification phase ... are
inserted as constants into their respective places in the control
algorithm." The control algorithm here is a damped Gauss-Newton solve for
the joint variables that put a site (or a frame) at a requested position
and, optionally, attitude, followed by the transducer model (eq. 2.4)
inverted to give the readings to command.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.kinematics.jacobian import joint_jacobian
from calib.kinematics.model import RobotModel
from calib.kinematics.transforms import wrap_angle

__all__ = ["IKResult", "inverse_kinematics", "readings_for_theta"]


@dataclass(frozen=True)
class IKResult:
    """Joint variables reaching a target.

    Attributes
    ----------
    theta : array, shape (N, n)
        Joint variables [rad] or [m].
    error : array, shape (N,)
        Remaining position error [m] (plus attitude error [rad] when an
        attitude was requested).
    converged : array of bool, shape (N,)
        Whether each target was reached within the tolerance.
    iterations : int
        Newton iterations taken (the largest over the targets).
    """

    theta: np.ndarray
    error: np.ndarray
    converged: np.ndarray
    iterations: int


def inverse_kinematics(
    model: RobotModel,
    site: str,
    p_target: np.ndarray,
    theta_start: np.ndarray,
    *,
    R_target: np.ndarray | None = None,
    yaw_only: bool = False,
    tol: float = 1e-12,
    max_step: float = 0.2,
    max_iter: int = 100,
) -> IKResult:
    """Joint variables that put ``site`` at ``p_target`` (and the attitude at ``R_target``).

    Parameters
    ----------
    model : RobotModel
        The controller's model (nominal or calibrated).
    site : str
        Site of the model to place.
    p_target : array, shape (N, 3)
        Target positions in the world frame [m].
    theta_start : array, shape (N, n)
        Starting joint variables (they select the solution branch, e.g. the
        elbow configuration of a SCARA).
    R_target : array, shape (N, 3, 3), optional
        Target attitudes of the site's frame.
    yaw_only : bool
        Match only the rotation about the world z axis of ``R_target`` (a
        SCARA's fourth degree of freedom).
    tol : float
        Convergence on the error norm [m, rad].
    max_step : float
        Largest change of any joint variable in one iteration [rad] or [m]:
        a Gauss-Newton step far from the solution can otherwise jump to
        another solution branch of the same pose.
    max_iter : int
        Iteration cap.

    Returns
    -------
    IKResult
        Joint variables [rad, m], remaining errors and convergence flags.
    """
    theta = np.array(theta_start, dtype=float, copy=True)
    p_target = np.atleast_2d(p_target)
    N = len(theta)
    lam = 1e-6
    for it in range(1, max_iter + 1):
        p, R, J = joint_jacobian(model, theta, site)
        err = p_target - p
        rows = [err]
        Js = [J[:, :3]]
        if R_target is not None:
            # attitude error as a rotation vector (world frame), small-angle
            dR = R_target @ np.transpose(R, (0, 2, 1))
            w = 0.5 * np.stack(
                [dR[:, 2, 1] - dR[:, 1, 2], dR[:, 0, 2] - dR[:, 2, 0], dR[:, 1, 0] - dR[:, 0, 1]],
                axis=-1,
            )
            if yaw_only:
                yaw = wrap_angle(
                    np.arctan2(R_target[:, 1, 0], R_target[:, 0, 0])
                    - np.arctan2(R[:, 1, 0], R[:, 0, 0])
                )
                rows.append(yaw[:, None])
                Js.append(J[:, 5:6])
            else:
                rows.append(w)
                Js.append(J[:, 3:])
        e = np.concatenate(rows, axis=1)
        A = np.concatenate(Js, axis=1)
        sq = np.sum(e**2, axis=1)
        if np.all(sq < tol**2):
            return IKResult(theta, np.sqrt(sq), np.ones(N, bool), it - 1)
        AtA = np.einsum("nij,nik->njk", A, A)
        Ate = np.einsum("nij,ni->nj", A, e)
        scale = np.einsum("njj->nj", AtA).mean(axis=1)[:, None, None]
        step = np.linalg.solve(AtA + lam * scale * np.eye(A.shape[2]), Ate[..., None])[..., 0]
        big = np.max(np.abs(step), axis=1, keepdims=True)
        theta = theta + step * np.minimum(1.0, max_step / np.maximum(big, 1e-300))
    p, R, _ = joint_jacobian(model, theta, site)
    sq = np.sum((p_target - p) ** 2, axis=1)
    return IKResult(theta, np.sqrt(sq), sq < tol**2, max_iter)


def readings_for_theta(model: RobotModel, theta: np.ndarray, *, counts: bool = True) -> np.ndarray:
    """Readings to command for joint variables (eq. 2.4 inverted; linear transducers).

    Parameters
    ----------
    model : RobotModel
        The controller's model (linear transducers).
    theta : array, shape (N, n)
        Joint variables [rad] or [m].
    counts : bool
        Round the readings to whole encoder counts, as a servo controller
        commands them.

    Returns
    -------
    array, shape (N, n)
        Readings ``V = (theta - theta0) / k`` in reading units.
    """
    V = model.readings_for(theta)
    return np.round(V) if counts else V
