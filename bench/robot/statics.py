"""Static equilibrium of a servo-held robot with compliant joints.

The servoed joints are held at their positions; the compliant coordinates
``q_c`` settle where their springs balance gravity and the external load:

    r(q_c) = qfrc_passive - qfrc_bias + qfrc_applied = 0   (rows of q_c, qvel = 0)

``qfrc_bias`` is gravity alone at zero velocity, ``qfrc_passive`` holds the
springs ``-k (q - springref)``, ``qfrc_applied`` the external force mapped by
``mj_applyFT``. Newton's method with the Jacobian ``-K`` (the springs; the
load's own change with ``q_c`` is second order) converges to machine
precision in a few iterations: this is the deflected pose, not a dynamic
transient.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = [
    "EquilibriumError",
    "EquilibriumResult",
    "check_finite_state",
    "full_equilibrium",
    "static_equilibrium",
]


class EquilibriumError(RuntimeError):
    """A static-equilibrium solve that did not reach its stated tolerance, or diverged."""


def check_finite_state(what: str, *arrays: np.ndarray) -> None:
    """Raise when a simulated state holds NaN or inf (a diverged solve or integration).

    Parameters
    ----------
    what : str
        The computation, for the message.
    *arrays : array
        State arrays (qpos, qvel, forces, sensor data).

    Raises
    ------
    EquilibriumError
    """
    for a in arrays:
        # a sum is finite exactly when every term is (NaN and inf propagate; an overflow
        # of finite terms, beyond 1e308, is a divergence too): no temporary of a's size
        with np.errstate(invalid="ignore", over="ignore"):  # inf - inf: the verdict, not a warning
            total = np.add.reduce(a, axis=None)
        if not np.isfinite(total):
            raise EquilibriumError(
                f"{what}: the state became non-finite (NaN or inf): the simulation diverged "
                "(a load or a stiffness far out of scale, or a time step too large)"
            )


@dataclass(frozen=True)
class EquilibriumResult:
    """Deflected configuration.

    Attributes
    ----------
    qpos : array, shape (nq,)
        Every coordinate at equilibrium [rad] or [m].
    deflection : array, shape (n_compliant,)
        Compliant coordinates [rad] or [m].
    residual : float
        Largest remaining generalized force on a compliant dof [N m] or [N].
    iterations : int
        Newton iterations taken.
    """

    qpos: np.ndarray
    deflection: np.ndarray
    residual: float
    iterations: int


def static_equilibrium(
    mj_model: mujoco.MjModel,
    data: mujoco.MjData,
    qpos: np.ndarray,
    dofs: np.ndarray,
    *,
    force: np.ndarray | None = None,
    point_body: tuple[np.ndarray, int] | None = None,
    tol: float = 1e-10,
    max_iter: int = 30,
    check: bool = True,
) -> EquilibriumResult:
    """Solve for the compliant coordinates at fixed servo positions.

    Parameters
    ----------
    mj_model : mujoco.MjModel
        The model.
    data : mujoco.MjData
        Scratch data (overwritten).
    qpos : array, shape (nq,)
        Positions of every coordinate; the compliant ones are the start.
    dofs : array of int
        Dof (= qpos, for hinges and slides) addresses of the compliant joints.
    force : array, shape (3,), optional
        External force [N] in the world frame.
    point_body : (array (3,), int), optional
        Where the force acts: a point given in the body's frame, and the body id.
    tol : float
        Convergence on the largest generalized force residual [N m] or [N].
    max_iter : int
        Largest number of Newton iterations.
    check : bool
        Raise :class:`EquilibriumError` when the residual is still ``>= tol``
        after ``max_iter`` iterations (default); ``False`` returns the last
        iterate for the caller to judge.

    Returns
    -------
    EquilibriumResult
        The deflected configuration (the last iterate if not converged and
        ``check`` is off: see ``residual``).

    Raises
    ------
    EquilibriumError
        When the state becomes non-finite, or (``check``) when the solve does
        not reach ``tol``: a load or deflection beyond what the compliance
        model holds (its Newton step assumes small deflections).
    """
    dofs = np.asarray(dofs, dtype=int)
    qadr = np.array([mj_model.jnt_qposadr[mj_model.dof_jntid[d]] for d in dofs])
    k = np.array([mj_model.jnt_stiffness[mj_model.dof_jntid[d]] for d in dofs])
    data.qpos[:] = qpos
    data.qvel[:] = 0.0
    residual = np.inf
    for it in range(1, max_iter + 1):
        mujoco.mj_forward(mj_model, data)
        data.qfrc_applied[:] = 0.0
        if force is not None and point_body is not None:
            local, body = point_body
            R = data.xmat[body].reshape(3, 3)
            point = data.xpos[body] + R @ local
            mujoco.mj_applyFT(
                mj_model,
                data,
                np.asarray(force, float),
                np.zeros(3),
                point,
                body,
                data.qfrc_applied,
            )
        r = (data.qfrc_passive - data.qfrc_bias + data.qfrc_applied)[dofs]
        check_finite_state("static equilibrium", data.qpos, r)
        residual = float(np.max(np.abs(r))) if len(r) else 0.0
        if residual < tol:
            return EquilibriumResult(data.qpos.copy(), data.qpos[qadr].copy(), residual, it - 1)
        data.qpos[qadr] += r / k
    if check:
        load = "" if force is None else f" under a load of {np.linalg.norm(force):.4g} N"
        raise EquilibriumError(
            f"static equilibrium{load}: largest generalized force {residual:.3g} N m (or N) left "
            f"after {max_iter} iterations, tolerance {tol:g}: the deflection is beyond the "
            "small-deflection compliance model (a load too large, or joints too soft)"
        )
    return EquilibriumResult(data.qpos.copy(), data.qpos[qadr].copy(), residual, max_iter)


def full_equilibrium(
    mj_model: mujoco.MjModel,
    qpos: np.ndarray,
    ctrl: np.ndarray,
    *,
    tol: float = 1e-9,
    max_iter: int = 20,
    eps: float = 1e-7,
    accept: float | None = 1e-6,
) -> EquilibriumResult:
    """Static equilibrium of every dof under springs, actuators (servos) and gravity.

    Newton's method on ``f(q) = qfrc_passive + qfrc_actuator - qfrc_bias`` at
    zero velocity, with the stiffness matrix ``-df/dq`` from central
    differences (hinge and slide joints only: ``qpos`` and ``qvel`` have the
    same layout). Used for the vibration tests, where the servoed joints are
    themselves springs (PD servos) rather than held fixed.

    Parameters
    ----------
    mj_model : mujoco.MjModel
        Hinge and slide joints only (``nq == nv``).
    qpos : array, shape (nq,)
        Start [rad] or [m].
    ctrl : array, shape (nu,)
        Controls held during the solve.
    tol : float
        Convergence on the largest generalized force [N m] or [N].
    max_iter : int
        Largest number of Newton iterations.
    eps : float
        Central-difference step of the stiffness matrix [rad] or [m].
    accept : float, optional
        Raise :class:`EquilibriumError` when the residual is still above this
        [N m] or [N] after ``max_iter`` iterations (``None``: return it).

    Returns
    -------
    EquilibriumResult
        ``deflection`` is the whole ``qpos`` here (every dof is free).

    Raises
    ------
    EquilibriumError
        When the state becomes non-finite or the residual stays above ``accept``.
    """
    if mj_model.nq != mj_model.nv:
        raise ValueError("full_equilibrium: only hinge and slide joints are supported")
    d = mujoco.MjData(mj_model)

    def force(q):
        d.qpos[:] = q
        d.qvel[:] = 0.0
        d.ctrl[:] = ctrl
        mujoco.mj_forward(mj_model, d)
        return d.qfrc_passive + d.qfrc_actuator - d.qfrc_bias

    q = np.array(qpos, dtype=float)
    f = force(q)
    for it in range(1, max_iter + 1):
        if np.max(np.abs(f)) < tol:
            return EquilibriumResult(q, q.copy(), float(np.max(np.abs(f))), it - 1)
        K = np.empty((mj_model.nv, mj_model.nv))
        for j in range(mj_model.nv):
            dq = np.zeros(mj_model.nv)
            dq[j] = eps
            K[:, j] = -(force(q + dq) - force(q - dq)) / (2 * eps)
        q = q + np.linalg.solve(K, f)
        f = force(q)
        check_finite_state("static equilibrium", q, f)
    residual = float(np.max(np.abs(f)))
    if accept is not None and not residual <= accept:
        raise EquilibriumError(
            f"static equilibrium: largest generalized force {residual:.3g} N m (or N) left after "
            f"{max_iter} Newton iterations, more than {accept:g}"
        )
    return EquilibriumResult(q, q.copy(), residual, max_iter)
