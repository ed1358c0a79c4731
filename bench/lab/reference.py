"""An independent reference fit: scipy least squares on the URDF's joint origins and offsets.

The lab's identification (calib: shape/pair parameters, Marquardt, analytic
Jacobian, automatic base set) is compared with a fit that shares none of its
code: the unknowns are the URDF quantities themselves, every movable joint's
origin ``xyz``/``rpy`` and zero offset plus the marker tool's placement on the
tip link; the forward kinematics is :func:`bench.lab.urdf_chain.chain_fk`; the
Jacobian is scipy's finite differences; the solver is MINPACK's
Levenberg-Marquardt (``scipy.optimize.least_squares(method="lm")``), whose
pivoted QR copes with the redundant directions (their predictions do not
depend on how they are split). Fixed joints and the base placement need no
unknowns of their own: a rigid error between two movable joints is absorbed
exactly by the next joint's origin.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from bench.lab.perturb import TrueRobot
from bench.lab.truth import Marker
from bench.lab.urdf_chain import MOVABLE, chain_fk

__all__ = ["ReferenceFit", "fit_reference", "predict_markers"]


def predict_markers(robot: TrueRobot, markers: tuple[Marker, ...], V: np.ndarray) -> np.ndarray:
    """Marker positions by the numpy URDF kinematics, shape (N, n_markers, 3) [m].

    Parameters
    ----------
    robot : TrueRobot
        Joint origins, registration, offsets and gains.
    markers : tuple of Marker
    V : array, shape (N, n)
        Joint readings.

    Returns
    -------
    array, shape (N, n_markers, 3)
    """
    T = chain_fk(robot.chain, robot.joint_positions(V), robot.T_world_base) @ robot.T_tip_tool
    return np.stack([T[:, :3, :3] @ m.xyz + T[:, :3, 3] for m in markers], axis=1)


@dataclass(frozen=True, eq=False)
class ReferenceFit:
    """Result of :func:`fit_reference`.

    Attributes
    ----------
    robot : TrueRobot
        The fitted robot (nominal base placement and fixed joints).
    n_unknowns : int
        Number of fitted quantities (7 per movable joint + 6 for the tool).
    rms : float
        RMS of the weighted position residuals at the solution [m].
    nfev : int
        Residual evaluations.
    """

    robot: TrueRobot
    n_unknowns: int
    rms: float
    nfev: int


def _unpack(nominal: TrueRobot, x: np.ndarray) -> TrueRobot:
    chain = nominal.chain
    xyz = np.array([j.xyz for j in chain.joints])
    rpy = np.array([j.rpy for j in chain.joints])
    mov = [i for i, j in enumerate(chain.joints) if j.kind in MOVABLE]
    n = len(mov)
    o = x[: 6 * n].reshape(n, 6)
    xyz[mov], rpy[mov] = o[:, :3], o[:, 3:]
    tool = x[6 * n : 6 * n + 6]
    return replace(
        nominal,
        chain=chain.with_origins(xyz, rpy),
        tool_xyz=tool[:3],
        tool_rpy=tool[3:],
        offsets=x[6 * n + 6 :],
    )


def fit_reference(
    nominal: TrueRobot,
    markers: tuple[Marker, ...],
    V: np.ndarray,
    measured: np.ndarray,
    weights: np.ndarray | None = None,
) -> ReferenceFit:
    """Fit every movable joint's origin and offset and the tool placement to marker positions.

    Parameters
    ----------
    nominal : TrueRobot
        Starting values (the robot as its URDF says).
    markers : tuple of Marker
    V : array, shape (N, n)
        Joint readings of the postures.
    measured : array, shape (N, n_markers, 3)
        Measured marker positions [m] (NaN rows: not seen).
    weights : array, shape (N, n_markers), optional
        Point weights (inverse relative variances).

    Returns
    -------
    ReferenceFit
    """
    mov = nominal.chain.movable
    x0 = np.concatenate(
        [
            *[np.concatenate([j.xyz, j.rpy]) for j in mov],
            nominal.tool_xyz,
            nominal.tool_rpy,
            nominal.offsets,
        ]
    )
    seen = ~np.isnan(measured).any(axis=2)
    w = np.ones(seen.shape) if weights is None else np.asarray(weights, float)
    sw = np.sqrt(w[seen])[:, None]

    def residuals(x: np.ndarray) -> np.ndarray:
        p = predict_markers(_unpack(nominal, x), markers, V)
        return ((p[seen] - measured[seen]) * sw).ravel()

    sol = least_squares(residuals, x0, method="lm", x_scale="jac", xtol=1e-12, ftol=1e-12)
    r = sol.fun
    return ReferenceFit(_unpack(nominal, sol.x), len(x0), float(np.sqrt(np.mean(r**2))), sol.nfev)
