"""The linear statics of the A4 stiffness tuning: sag and run IV deflection, chain joints held.

The static lab's case, to first order in the compliant coordinates: the
terms of each posture (:class:`StaticTerms`, from MuJoCo at the undeflected
posture) and the batched solve of the balance for given joint stiffnesses
(:func:`static_response`). Used by :class:`a4_stiffness_problem.TuningProblem`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from bench.robot.mjcf import qpos_from_theta
from calib.kinematics.model import RobotModel

__all__ = ["StaticTerms", "stack_statics", "static_response", "static_terms"]


@dataclass(frozen=True, eq=False)
class StaticTerms:
    """The linear statics of one posture with the servo joints held (the static lab's case).

    With the compliant coordinates ``q_c`` free and the chain joints held,
    ``(diag(k) + Kb) q_c = gravity + jac_load^T force`` (first order in
    ``q_c``; :func:`bench.robot.statics.static_equilibrium` solves the same
    balance to convergence).

    Attributes
    ----------
    theta : array, shape (4,)
        Posture [rad, rad, m, rad].
    gravity : array, shape (n_design,)
        Gravity's generalized force on the compliant coordinates [N] or [N m].
    Kb : array, shape (n_design, n_design)
        Symmetrized gravity stiffness of the compliant coordinates [N/m, N m/rad ...].
    jac_load : array, shape (3, n_design)
        Translational Jacobian of the load point (the ``ee`` body's origin).
    jac_sites : array, shape (n_sites, 3, n_design)
        Translational Jacobians of the model's sites.
    """

    theta: np.ndarray
    gravity: np.ndarray
    Kb: np.ndarray
    jac_load: np.ndarray
    jac_sites: np.ndarray


def static_terms(
    mj_model: mujoco.MjModel, model: RobotModel, theta: np.ndarray, cdof: np.ndarray, eps=1e-6
) -> StaticTerms:
    """:class:`StaticTerms` of one posture (compliant coordinates undeflected)."""
    d = mujoco.MjData(mj_model)
    q = qpos_from_theta(mj_model, theta)
    cols = []
    for k in cdof:
        pair = []
        for h in (eps, -eps):
            d.qpos[:] = q
            d.qpos[k] += h  # hinge and slide joints: qpos and qvel share the layout
            mujoco.mj_forward(mj_model, d)
            pair.append(d.qfrc_bias[cdof].copy())
        cols.append((pair[0] - pair[1]) / (2 * eps))
    Kb = np.array(cols).T
    d.qpos[:] = q
    mujoco.mj_forward(mj_model, d)
    ee = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, "ee")
    jl = np.zeros((3, mj_model.nv))
    mujoco.mj_jacBody(mj_model, d, jl, None, ee)
    js = []
    for s in model.sites:
        jp = np.zeros((3, mj_model.nv))
        sid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, s.name)
        mujoco.mj_jacSite(mj_model, d, jp, None, sid)
        js.append(jp[:, cdof])
    return StaticTerms(
        np.asarray(theta, float),
        -d.qfrc_bias[cdof].copy(),
        0.5 * (Kb + Kb.T),
        jl[:, cdof],
        np.array(js),
    )


def stack_statics(
    statics: Sequence[StaticTerms],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``statics`` stacked over the postures, for :func:`static_response`.

    Parameters
    ----------
    statics : sequence of StaticTerms
        One per posture (``P`` postures).

    Returns
    -------
    Kb : array, shape (P, n_design, n_design)
    gravity : array, shape (P, n_design)
    jac_load : array, shape (P, 3, n_design)
    jac_sites : array, shape (P, n_sites, 3, n_design)
    """
    return (
        np.array([t.Kb for t in statics]),
        np.array([t.gravity for t in statics]),
        np.array([t.jac_load for t in statics]),
        np.array([t.jac_sites for t in statics]),
    )


def static_response(
    stacked: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    k_comp: np.ndarray,
    load: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Gravity sag and load deflection of the sites at every posture of ``stacked``.

    Solves ``(diag(k) + Kb) q_c = [gravity, jac_load^T load]`` at every
    posture (:class:`StaticTerms`) and maps ``q_c`` to the sites.

    Parameters
    ----------
    stacked : tuple of array
        :func:`stack_statics` of the ``P`` postures.
    k_comp : array, shape (n_design,)
        Stiffness of each design joint [N/m, N m/rad].
    load : array, shape (3,)
        Force at the ``ee`` body's origin, world frame [N].

    Returns
    -------
    sag : array, shape (P,)
        Largest gravity displacement of a site at each posture [m].
    deflection : array, shape (P, n_sites)
        Displacement of each site by ``load`` at each posture [m].
    """
    Kb, gravity, jac_load, jac_sites = stacked
    A = Kb + np.diag(k_comp)  # (P, n, n): every posture in one batched solve
    rhs = np.stack([gravity, np.einsum("pcn,c->pn", jac_load, load)], axis=2)
    dq = np.linalg.solve(A, rhs)  # (P, n, 2)
    u = np.einsum("pscn,pnk->pksc", jac_sites, dq)  # (P, 2, sites, 3)
    dist = np.linalg.norm(u, axis=3)
    return dist[:, 0].max(axis=1), dist[:, 1]
