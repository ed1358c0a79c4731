"""Vibrational calibration on the virtual lab, checked against the true parameter vibrations.

At each vibration posture the end-effector accelerometer's inertance FRFs
(three axes, in the end-effector frame) are turned into receptances in the
world frame and stacked; with the Jacobian of the final static
identification at those postures, :func:`calib.vibration.decompose.decompose` gives the
vibration spectra of the selected parameters (thesis eqs. 3.2-3.3).

The truth: every compliant joint of the model is a small change of the shape
parameters of its slot, so the true parameter vibration per newton at the
load cell is a linear map of the FRFs of the joints' coordinates in the
linearized model (:func:`parameter_map`). At the undeflected robot the map is
one joint per parameter (:func:`bench.robot.compliance.add_compliance` turns
each joint's axis so); at the rig's equilibrium, where gravity has deflected
the joints, a slot's joints act one after the other about axes the earlier
ones have turned, and each joint's motion is, to first order in those
deflections, a mix of its slot's parameters (docs/decomposition.md). Because
the truth differs from posture to posture, the estimate must equal the
matrix-weighted average of docs/design.md, not any one posture's truth.
"""

from __future__ import annotations

import re
from dataclasses import replace

import mujoco
import numpy as np

from bench.dynamics import LinearModel, frequency_states
from bench.robot.compliance import parameter_of_joint
from bench.vibration.shaker_test import Rig
from calib.frf.forms import convert_frf
from calib.kinematics.model import RobotModel, Site
from calib.kinematics.transforms import (
    euler_rate_matrix,
    euler_zyx_from_matrix,
    matrix_from_euler_zyx,
)
from calib.vibration.loaded import gravity_tilt, loaded_site_jacobian

__all__ = [
    "EE_SITE",
    "parameter_map",
    "parameter_truth",
    "posture_jacobian",
    "posture_jacobians",
    "site_rotation",
    "truth_parameter",
    "with_ee_site",
    "world_receptance",
]


_CHAIN_JOINT = re.compile(r"^joint(\d+)$")
_SLOT = re.compile(r"^c(\d+)_")
_SHAPE = ("a", "b", "c", "alpha", "beta", "gamma")

#: the end-effector origin as a site of a static model: the accelerometer's point
EE_SITE = "vib_ee"


def with_ee_site(model: RobotModel) -> RobotModel:
    """``model`` with the end-effector origin as the site :data:`EE_SITE`.

    The point whose Jacobian the decomposition uses (the accelerometer "near
    the end effector"), and whose derivatives the errors in variables take
    (:func:`bench.vibration.static_prior.with_static_uncertainty`).
    """
    return replace(model, sites=(*model.sites, Site(EE_SITE, model.n_joints + 1, np.zeros(3))))


def truth_parameter(joint: str) -> str | None:
    """The parameter whose vibration a joint of the dynamic model's coordinate is.

    Parameters
    ----------
    joint : str
        MuJoCo joint name.

    Returns
    -------
    str or None
        ``alpha1`` for ``c1_hinge_z`` (:func:`bench.robot.compliance.parameter_of_joint`),
        ``theta0<i>`` for the chain joint ``joint<i>``, None for any other
        (the shaker's).
    """
    found = _CHAIN_JOINT.match(joint)
    return f"theta0{found[1]}" if found else parameter_of_joint(joint)


def _shape_twists(row: np.ndarray) -> np.ndarray:
    """Body twists ``(omega, v)`` of ``S = Trans(a, b, c) Rz Ry Rx`` per unit of each parameter.

    ``S^-1 dS/dp`` for ``p = a, b, c, alpha, beta, gamma`` (calib's slot
    parameters, :func:`calib.kinematics.transforms.shape_transform`), shape (6, 6),
    columns in that order [rad or m per m or rad], in the frame after ``S``.
    """
    phi = row[3:6]
    R = matrix_from_euler_zyx(phi)
    M = np.zeros((6, 6))
    M[3:, :3] = R.T  # a, b, c translate along the axes before S
    M[:3, 3:] = R.T @ euler_rate_matrix(phi)  # the Euler rates' angular velocity, body frame
    return M


def _joint_motion(m: mujoco.MjModel, j: int, q: float) -> np.ndarray:
    """4x4 transform of hinge or slide ``j`` of its body at coordinate ``q``."""
    axis = np.asarray(m.jnt_axis[j], dtype=float)
    T = np.eye(4)
    if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
        T[:3, 3] = axis * q
        return T
    quat, R = np.empty(4), np.empty(9)  # the simulator's own axis-angle rotation
    mujoco.mju_axisAngle2Quat(quat, axis, q)
    mujoco.mju_quat2Mat(R, quat)
    R = R.reshape(3, 3)
    r = np.asarray(m.jnt_pos[j], dtype=float)  # the hinge turns about its anchor
    T[:3, :3], T[:3, 3] = R, r - R @ r
    return T


def _joint_twist(m: mujoco.MjModel, j: int) -> np.ndarray:
    """Body twist ``(omega, v)`` of hinge or slide ``j`` per unit coordinate, its own frame."""
    axis = np.asarray(m.jnt_axis[j], dtype=float)
    if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE:
        return np.concatenate([np.zeros(3), axis])
    return np.concatenate([axis, np.cross(m.jnt_pos[j], axis)])


def _in_frame(T: np.ndarray, xi: np.ndarray) -> np.ndarray:
    """A body twist of the frame before ``T`` expressed in the frame after it."""
    R, p = T[:3, :3], T[:3, 3]
    return np.concatenate([R.T @ xi[:3], R.T @ (xi[3:] + np.cross(xi[:3], p))])


def parameter_map(m: mujoco.MjModel, qpos: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """The parameter vibration per unit motion of each of the rig's joints, at ``qpos``.

    Slot ``i``'s compliant joints sit after its shape transform ``S_i`` (the body
    frame of ``link<i>``, the true geometry) and before its chain joint ``J_i``,
    one after the other: the frame before ``J_i`` is ``F_i = S_i C_1(q_1) ...
    C_k(q_k)`` (:func:`bench.robot.compliance.add_compliance`). Calib names that
    frame ``S_i(p)`` with ``p`` its slot's ``a, b, c, alpha, beta, gamma``; a
    small motion ``dq_j`` of joint ``j`` moves it by the body twist
    ``Ad((C_(j+1) ... C_k)^-1) xi_j dq_j``, which is ``S^-1 dS/dp dp`` for
    ``dp = (S^-1 dS/dp)^-1 Ad(...) xi_j dq_j`` with the derivatives at the
    deflected ``p`` of ``F_i``. At ``q = 0`` this is one joint per parameter
    (the lab turns the axes so); at the deflected equilibrium a joint's motion
    is a mix of its slot's parameters to first order in the deflections of the
    joints after it (docs/decomposition.md). A chain joint ``joint<i>``, after
    all of them, is ``theta0<i>`` exactly.

    Parameters
    ----------
    m : mujoco.MjModel
        A rig (or any model) with compliant joints ``c<slot>_<kind>_<axis>`` in
        the bodies ``link<slot>``, before their chain joints.
    qpos : array, shape (nq,)
        Where the map is taken (the rig's equilibrium).
    names : tuple of str
        Parameter names of the columns; a parameter no joint moves has a zero column.

    Returns
    -------
    array, shape (nv, len(names))
        ``d parameter / d q`` per dof [SI unit of the parameter per rad or m]:
        the parameter vibration is ``map.T @ dq``.

    Raises
    ------
    ValueError
        For a compliant joint outside ``link<slot>`` or after its chain joint.
    """
    q = np.asarray(qpos, dtype=float)
    col = {n: c for c, n in enumerate(names)}
    out = np.zeros((m.nv, len(names)))
    name = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or "" for j in range(m.njnt)]
    for j in range(m.njnt):
        found = _CHAIN_JOINT.match(name[j])
        if found and f"theta0{found[1]}" in col:
            out[m.jnt_dofadr[j], col[f"theta0{found[1]}"]] = 1.0
    for b in range(m.nbody):
        joints = [j for j in range(m.njnt) if m.jnt_bodyid[j] == b]
        comp = [j for j in joints if parameter_of_joint(name[j])]
        if not comp:
            continue
        slot = int(_SLOT.match(name[comp[0]])[1])
        body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, b)
        if body != f"link{slot}" or any(int(_SLOT.match(name[j])[1]) != slot for j in comp):
            raise ValueError(f"compliance: joints {[name[j] for j in comp]} in body {body!r}")
        if comp != joints[: len(comp)]:
            raise ValueError(f"compliance: body {body!r} has a joint before its compliant ones")
        S = np.eye(4)
        quat = np.zeros(9)
        mujoco.mju_quat2Mat(quat, m.body_quat[b])
        S[:3, :3], S[:3, 3] = quat.reshape(3, 3), m.body_pos[b]
        Cs = [_joint_motion(m, j, float(q[m.jnt_qposadr[j]])) for j in comp]
        F = S
        for C in Cs:
            F = F @ C
        row = np.concatenate([F[:3, 3], euler_zyx_from_matrix(F[:3, :3])])
        inv = np.linalg.inv(_shape_twists(row))
        for k, j in enumerate(comp):
            after = np.eye(4)
            for C in Cs[k + 1 :]:
                after = after @ C
            dp = inv @ _in_frame(after, _joint_twist(m, j))
            for c, x in zip(_SHAPE, dp, strict=True):
                if f"{c}{slot}" in col:
                    out[m.jnt_dofadr[j], col[f"{c}{slot}"]] += x
    return out


def parameter_truth(
    rig: Rig, lin: LinearModel, freq_hz: np.ndarray, names: tuple[str, ...]
) -> np.ndarray:
    """True parameter FRFs per unit load-cell force.

    Compliant joints are named ``c<slot>_<kind>_<axis>`` and change the
    parameters of their slot (:func:`parameter_map`, at the rig's equilibrium;
    at the undeflected robot one each,
    :attr:`bench.robot.compliance.CompliantJoint.parameter`); the chain joint
    ``joint<i>``, held by its servo or brake, gives way too, and its coordinate
    is a vibration of ``theta0<i>`` (the joint variable at a fixed reading); a
    parameter no joint changes has a true vibration of zero.

    Parameters
    ----------
    rig : Rig
    lin : LinearModel
        The rig linearized at its equilibrium.
    freq_hz : array, shape (n_freq,)
    names : tuple of str
        Parameter names.

    Returns
    -------
    complex array, shape (len(names), n_freq)
        [SI unit of the parameter / N].
    """
    m = rig.model
    # one batched solve of (zI - A) x = B u for every line serves the force and the joints
    X = frequency_states(lin, freq_hz, rig.shaker_index)  # (n_freq, n_states)
    Hf = rig.force_sign * (X @ lin.C[rig.force_row] + lin.D[rig.force_row, rig.shaker_index])
    return (X[:, : m.nv] @ parameter_map(m, rig.qpos, names)).T / Hf


def world_receptance(
    H: np.ndarray, outputs: tuple[str, ...], freq_hz: np.ndarray, rig: Rig, site: str = "ee"
) -> np.ndarray:
    """Receptance of an accelerometer site in the world frame, shape (3, n_freq) [m/N].

    Parameters
    ----------
    H : array, shape (n_outputs, n_freq)
        Inertance [(m/s^2)/N] of the outputs, at ``freq_hz``.
    outputs : tuple of str
        ``"<site>.<x|y|z>"`` per row of ``H`` (axes of the site's frame).
    freq_hz : array, shape (n_freq,)
    rig : Rig
        Gives the site's attitude at the test's equilibrium.
    site : str
        Accelerometer site name.

    Returns
    -------
    complex array, shape (3, n_freq)
        ``R @ H_site / (-w^2)`` with ``R`` the site-to-world rotation [m/N].
    """
    rows = [outputs.index(f"{site}.{c}") for c in "xyz"]
    rec = convert_frf(H[rows], freq_hz, from_form="inertance", to_form="receptance")
    return site_rotation(rig, site) @ rec


def site_rotation(rig: Rig, site: str = "ee") -> np.ndarray:
    """Rotation from an accelerometer site's frame to the world frame at the rig's equilibrium.

    Parameters
    ----------
    rig : Rig
    site : str
        Site name.

    Returns
    -------
    array, shape (3, 3)
        ``site_xmat`` of the site [-].
    """
    d = mujoco.MjData(rig.model)
    d.qpos[:] = rig.qpos
    mujoco.mj_kinematics(rig.model, d)
    sid = mujoco.mj_name2id(rig.model, mujoco.mjtObj.mjOBJ_SITE, site)
    return d.site_xmat[sid].reshape(3, 3).copy()


def posture_jacobians(
    model: RobotModel, theta: np.ndarray, names: tuple[str, ...], gravity: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The end-effector accelerometer's Jacobian where the model says the robot sags, and its tilt.

    :func:`calib.vibration.loaded.loaded_site_jacobian` of the end-effector
    origin: with a model that has compliance terms and a mass table (a static
    fit with compliance, docs/compliance.md) the Jacobian is taken at the
    posture its compliance deflects under ``gravity``; a rigid model gives the
    nominal posture's. The tilt term is
    :func:`calib.vibration.loaded.gravity_tilt` of its attitude rows. The
    unloaded Jacobian (rigid chain, no sag) decides what is identifiable
    (:func:`calib.vibration.decompose.decompose`'s ``structure``).

    Parameters
    ----------
    model : RobotModel
        The user's static model (never the lab's truth).
    theta : array, shape (n_joints,)
        Joint positions [rad or m].
    names : tuple of str
    gravity : array, shape (3,)
        Declared gravitational acceleration, world frame [m/s^2] (zeros: none).

    Returns
    -------
    jacobian : array, shape (3, len(names))
        [m per SI unit of each parameter].
    tilt : array, shape (3, len(names))
        [m/s^2 per SI unit]; zero without gravity.
    unloaded : array, shape (3, len(names))
        The rigid chain's Jacobian at the posture (no compliance, no load)
        [m per SI unit].
    """
    m = with_ee_site(model)
    g = np.asarray(gravity, dtype=float)
    V = m.readings_for(np.atleast_2d(theta))
    J = loaded_site_jacobian(m, V, EE_SITE, params=names, gravity=g)
    rigid = replace(m, compliance=())
    J0 = loaded_site_jacobian(rigid, V, EE_SITE, params=names, gravity=np.zeros(3))
    return J.position[0], gravity_tilt(J.rotation[0], g), J0.position[0]


def posture_jacobian(model: RobotModel, theta: np.ndarray, names: tuple[str, ...]) -> np.ndarray:
    """Jacobian of the end-effector origin's world position w.r.t. named parameters.

    The Jacobian of the static model (the thesis uses the final static
    iteration's) at the posture ``theta``, unloaded (no sag):
    :func:`posture_jacobians` without gravity.

    Parameters
    ----------
    model : RobotModel
    theta : array, shape (n_joints,)
        Joint positions [rad or m].
    names : tuple of str

    Returns
    -------
    array, shape (3, len(names))
        [m per SI unit of each parameter].
    """
    return posture_jacobians(model, theta, names, np.zeros(3))[2]
