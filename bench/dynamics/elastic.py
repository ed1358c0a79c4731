"""The elastic elements of a MuJoCo model: joint springs, servos and brakes, tendons.

Each element is a spring-damper whose deflection is a linear function of the
generalized coordinates (:class:`ElasticElement`); :func:`bench.dynamics.mck`
assembles the stiffness and damping matrices from them and the modal
analysis (:mod:`bench.dynamics.modes`) reports each mode's strain energy per
element.
"""

from __future__ import annotations

import re
from typing import NamedTuple

import mujoco
import numpy as np

from bench.robot.compliance import parameter_of_joint

from .equilibrium import HINGE_SLIDE

__all__ = ["ElasticElement", "elastic_elements"]


class ElasticElement(NamedTuple):
    """One spring-damper of a model; its deflection is ``row @ dq``.

    Attributes
    ----------
    name : str
        Joint, actuator or tendon name.
    parameter : str
        The calib parameter its deflection changes (compliant joints: their
        parameter; servos: ``theta0<i>``; else ``""``).
    row : array, shape (nv,)
        Maps generalized coordinates to the element's deflection.
    stiffness : float
        [N m/rad] or [N/m].
    damping : float
        [N m s/rad] or [N s/m].
    """

    name: str
    parameter: str
    row: np.ndarray
    stiffness: float
    damping: float


def elastic_elements(mj_model: mujoco.MjModel, d: mujoco.MjData) -> list[ElasticElement]:
    """Elastic elements of a model: joint springs, servos and brakes, tendons.

    Joint springs (compliant joints and any other springy joint), joint-transmission
    actuators with affine bias (servos, brakes) and tendons with stiffness or damping.

    Parameters
    ----------
    mj_model : mujoco.MjModel
    d : mujoco.MjData
        Data after ``mj_forward`` (tendon Jacobians ``ten_J``).

    Returns
    -------
    list of ElasticElement
        Joints, then actuators, then tendons, each in model order.
    """
    nv = mj_model.nv
    out = []
    for j in range(mj_model.njnt):
        if int(mj_model.jnt_type[j]) not in HINGE_SLIDE:
            continue
        dof = mj_model.jnt_dofadr[j]
        k, c = float(mj_model.jnt_stiffness[j]), float(mj_model.dof_damping[dof])
        if k == 0 and c == 0:
            continue
        name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        param = parameter_of_joint(name) or ""
        row = np.zeros(nv)
        row[dof] = 1.0
        out.append(ElasticElement(name, param, row, k, c))
    for a in range(mj_model.nu):
        kp, kv = -mj_model.actuator_biasprm[a, 1], -mj_model.actuator_biasprm[a, 2]
        affine = int(mj_model.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_AFFINE)
        if not affine or (kp == 0 and kv == 0):
            continue
        name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"actuator{a}"
        if int(mj_model.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT):
            raise ValueError(f"actuator {name!r}: stiffness/damping only for joint transmissions")
        jid = mj_model.actuator_trnid[a, 0]
        jname = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, jid) or ""
        num = re.fullmatch(r"joint(\d+)", jname)
        row = np.zeros(nv)
        row[mj_model.jnt_dofadr[jid]] = mj_model.actuator_gear[a, 0]
        # a servo error is a change of the joint variable, i.e. of theta0_i
        out.append(
            ElasticElement(name, f"theta0{num[1]}" if num else "", row, float(kp), float(kv))
        )
    for t in range(mj_model.ntendon):
        k, c = float(mj_model.tendon_stiffness[t]), float(mj_model.tendon_damping[t])
        if k == 0 and c == 0:
            continue
        name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_TENDON, t) or f"tendon{t}"
        row = np.asarray(d.ten_J).reshape(mj_model.ntendon, nv)[t].copy()
        out.append(ElasticElement(name, "", row, k, c))
    return out
