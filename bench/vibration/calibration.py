"""Vibrational calibration on the virtual lab, checked against the true parameter vibrations.

At each vibration posture the end-effector accelerometer's inertance FRFs
(three axes, in the end-effector frame) are turned into receptances in the
world frame and stacked; with the Jacobian of the final static
identification at those postures, :func:`calib.vibration.decompose.decompose` gives the
vibration spectra of the selected parameters (thesis eqs. 3.2-3.3).

The truth: every compliant joint of the model is a small change of one named
parameter, so the true parameter vibration per newton at the load cell is
the FRF of that joint's coordinate in the linearized model (summed over the
joints that change the same parameter). Because it differs from posture to
posture, the estimate must equal the matrix-weighted average of docs/design.md,
not any one posture's truth.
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
from calib.vibration.loaded import gravity_tilt, loaded_site_jacobian

__all__ = [
    "parameter_truth",
    "posture_jacobian",
    "posture_jacobians",
    "site_rotation",
    "truth_parameter",
    "world_receptance",
]


_CHAIN_JOINT = re.compile(r"^joint(\d+)$")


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


def parameter_truth(
    rig: Rig, lin: LinearModel, freq_hz: np.ndarray, names: tuple[str, ...]
) -> np.ndarray:
    """True parameter FRFs per unit load-cell force.

    Compliant joints are named ``c<slot>_<kind>_<axis>`` and change the
    parameter of :attr:`bench.robot.compliance.CompliantJoint.parameter`; the
    chain joint ``joint<i>``, held by its servo or brake, gives way too, and its
    coordinate is a vibration of ``theta0<i>`` (the joint variable at a fixed
    reading); a parameter no joint changes has a true vibration of zero.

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
    out = np.zeros((len(names), len(freq_hz)), complex)
    for j in range(m.njnt):
        param = truth_parameter(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or "")
        if param in names:
            out[names.index(param)] += X[:, m.jnt_dofadr[j]] / Hf
    return out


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
    m = replace(model, sites=(*model.sites, Site("vib_ee", model.n_joints + 1, np.zeros(3))))
    g = np.asarray(gravity, dtype=float)
    V = m.readings_for(np.atleast_2d(theta))
    J = loaded_site_jacobian(m, V, "vib_ee", params=names, gravity=g)
    rigid = replace(m, compliance=())
    J0 = loaded_site_jacobian(rigid, V, "vib_ee", params=names, gravity=np.zeros(3))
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
