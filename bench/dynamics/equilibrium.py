"""Static equilibrium of the servo-held compliant robot (with or without a shaker).

The servo joints are held at ``theta``; every other springy hinge or slide
dof settles where its spring balances gravity (and the stinger, when a shaker
is attached). Then each servo's constant force ``biasprm[0]`` is set to what
its joint carries, so that with ``ctrl = theta`` the whole state is at rest:
the steady state of the servo's integral action (or the brake's holding
torque).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import mujoco
import numpy as np

from bench.robot.mjcf import joint_qpos_addresses, qpos_from_theta
from bench.robot.statics import (
    EquilibriumError,
    EquilibriumResult,
    check_finite_state,
    static_equilibrium,
)

__all__ = ["HINGE_SLIDE", "HOLD_TOLERANCE", "Equilibrium", "hold_equilibrium", "servo_actuators"]

#: largest generalized force [N m] or [N] a held equilibrium may leave on any dof
HOLD_TOLERANCE = 1e-6

#: MuJoCo joint types whose ``qpos`` and ``qvel`` coincide (one coordinate each).
HINGE_SLIDE = frozenset({int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)})


@dataclass(frozen=True, eq=False)
class Equilibrium:
    """Static equilibrium of the servo-held robot under gravity.

    Attributes
    ----------
    qpos : array, shape (nq,)
        Servo joints at ``theta``, springy joints settled [rad] or [m].
    ctrl : array, shape (nu,)
        Servo targets ``theta``; other actuators 0.
    hold : array, shape (n_servos,)
        Static force of each servo (its ``biasprm[0]``) [N m] or [N].
    deflection : array, shape (n_springy,)
        Deflections of the springy dofs [rad] or [m].
    residual : float
        Largest generalized force left on any dof [N m] or [N].
    """

    qpos: np.ndarray
    ctrl: np.ndarray
    hold: np.ndarray
    deflection: np.ndarray
    residual: float


def servo_actuators(mj_model: mujoco.MjModel) -> list[tuple[int, int, float]]:
    """The joint-transmission servos ``servo<i>`` of a model.

    Parameters
    ----------
    mj_model : mujoco.MjModel
        Any model; actuators not named ``servo<i>`` are ignored.

    Returns
    -------
    list of (int, int, float)
        ``(actuator id, dof address, gear)`` per servo, in actuator order.
    """
    out = []
    for a in range(mj_model.nu):
        name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or ""
        if re.fullmatch(r"servo\d+", name) is None:
            continue
        if int(mj_model.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT):
            raise ValueError(f"actuator {name!r} must have a joint transmission")
        jid = mj_model.actuator_trnid[a, 0]
        out.append((a, int(mj_model.jnt_dofadr[jid]), float(mj_model.actuator_gear[a, 0])))
    return out


def _settle(mj_model, qpos, ctrl, dofs, tol=1e-9, max_iter=30) -> EquilibriumResult:
    """Newton on the springy ``dofs`` with the full stiffness matrix (held fixed)."""
    data = mujoco.MjData(mj_model)
    data.ctrl[:] = ctrl
    qadr = np.array([mj_model.jnt_qposadr[mj_model.dof_jntid[i]] for i in dofs], dtype=int)

    def residual(q):
        data.qpos[:], data.qvel[:] = q, 0.0
        mujoco.mj_forward(mj_model, data)
        return (data.qfrc_passive + data.qfrc_actuator - data.qfrc_bias)[dofs]

    q = np.asarray(qpos, dtype=float).copy()
    h = 1e-7
    J = np.empty((len(dofs), len(dofs)))
    for k, a in enumerate(qadr):
        qp, qm = q.copy(), q.copy()
        qp[a] += h
        qm[a] -= h
        J[:, k] = (residual(qp) - residual(qm)) / (2 * h)
    r = residual(q)
    it = 0
    while it < max_iter and np.max(np.abs(r), initial=0.0) >= tol:
        q[qadr] -= np.linalg.solve(J, r)
        r = residual(q)
        check_finite_state("held equilibrium", q, r)
        it += 1
    return EquilibriumResult(q, q[qadr].copy(), float(np.max(np.abs(r), initial=0.0)), it)


def hold_equilibrium(mj_model: mujoco.MjModel, theta: np.ndarray) -> Equilibrium:
    """Servo joints at ``theta``, springy joints in static equilibrium; sets the hold forces.

    Every hinge or slide dof with joint stiffness that no servo holds settles
    (:func:`bench.robot.statics.static_equilibrium`; with tendon springs, such as a
    shaker's stinger, whose coupling defeats its diagonal Newton, a Newton
    with the full stiffness matrix); then each servo's constant
    force ``biasprm[0]`` is set **in** ``mj_model`` to what its joint needs,
    so that with ``ctrl = theta`` the whole state is at rest.

    Parameters
    ----------
    mj_model : mujoco.MjModel
        A model of :func:`bench.dynamics.spec.compliant_spec` (possibly with
        more bodies added); its servos' ``actuator_biasprm[:, 0]`` are overwritten.
    theta : array, shape (n,)
        Joint variables [rad] or [m].

    Returns
    -------
    Equilibrium
        The settled state, the servo targets and hold forces.

    Raises
    ------
    EquilibriumError
        When the state becomes non-finite or the residual exceeds
        :data:`HOLD_TOLERANCE`.
    """
    theta = np.asarray(theta, dtype=float)
    servos = servo_actuators(mj_model)
    servo_dofs = {dof for _, dof, _ in servos}
    springy = [
        int(mj_model.jnt_dofadr[j])
        for j in range(mj_model.njnt)
        if mj_model.jnt_stiffness[j] > 0
        and int(mj_model.jnt_type[j]) in HINGE_SLIDE
        and int(mj_model.jnt_dofadr[j]) not in servo_dofs
    ]
    data = mujoco.MjData(mj_model)
    q0 = qpos_from_theta(mj_model, theta)
    ctrl = np.zeros(mj_model.nu)
    adr = joint_qpos_addresses(mj_model, len(theta))
    hold = np.zeros(len(servos))
    for a, dof, _ in servos:
        jname = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, mj_model.dof_jntid[dof])
        num = re.fullmatch(r"joint(\d+)", jname or "")
        if num is None or not 1 <= int(num[1]) <= len(theta):
            raise ValueError(f"servo on joint {jname!r}: expected joint1 .. joint{len(theta)}")
        ctrl[a] = theta[int(num[1]) - 1]
        mj_model.actuator_biasprm[a, 0] = 0.0
    dofs = np.array(springy, dtype=int)
    if np.any(mj_model.tendon_stiffness > 0):  # springs coupling dofs (a stinger)
        eq = _settle(mj_model, q0, ctrl, dofs)
    else:
        eq = static_equilibrium(mj_model, data, q0, dofs, tol=1e-11, check=False)
        if not eq.residual < 1e-9:
            eq = _settle(mj_model, q0, ctrl, dofs)
    data.qpos[:] = eq.qpos
    data.qvel[:] = 0.0
    data.ctrl[:] = ctrl
    mujoco.mj_forward(mj_model, data)
    r = data.qfrc_passive + data.qfrc_actuator - data.qfrc_bias
    for k, (a, dof, gear) in enumerate(servos):
        hold[k] = -r[dof] / gear
        mj_model.actuator_biasprm[a, 0] = hold[k]
    mujoco.mj_forward(mj_model, data)
    r = data.qfrc_passive + data.qfrc_actuator - data.qfrc_bias
    if not np.allclose(eq.qpos[adr], theta, atol=0.0, rtol=0.0):
        raise RuntimeError("servo joints moved during the equilibrium solve")
    residual = float(np.max(np.abs(r)))
    check_finite_state("held equilibrium", eq.qpos, r)
    if not residual <= HOLD_TOLERANCE:
        raise EquilibriumError(
            f"held equilibrium: largest generalized force {residual:.3g} N m (or N) left, more "
            f"than {HOLD_TOLERANCE:g}: the springy joints did not settle (a load or compliance "
            "far out of scale)"
        )
    return Equilibrium(eq.qpos.copy(), ctrl, hold, eq.deflection.copy(), residual)
