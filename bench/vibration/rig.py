"""The vibration test set-up: compliant A4, shaker at an orientation, accelerometers.

:func:`build_rig` puts together :func:`bench.dynamics.dynamic_spec` (the
compliant, servo-held robot at a posture), the shaker with stinger and load
cell (:mod:`bench.vibration.shaker`) at the end effector, and triaxial accelerometers
at named places, compiles the model, solves the static equilibrium with the
shaker attached and returns a :class:`bench.vibration.shaker_test.Rig`.

Accelerometer locations for the modal test (thesis Figure 3.5, a side view
with 20 locations; the figure gives no coordinates): along the upper arm,
the lower arm, the quill and the end effector, numbered from the base out.
Location 16 (the thesis' figures use it) is on the quill.
"""

from __future__ import annotations

import mujoco
import numpy as np

from bench.dynamics import A4_VIBRATION_COMPLIANCE, ServoSettings, dynamic_spec
from bench.robot.compliance import CompliantJoint
from bench.robot.statics import full_equilibrium
from bench.vibration.accelerometer import AccelerometerRows
from bench.vibration.shaker import (
    ShakerSettings,
    add_accelerometers,
    add_load_cell,
    add_shaker,
    orientation_vector,
)
from bench.vibration.shaker_test import Rig
from calib.kinematics.chain import chain_frames
from calib.kinematics.model import RobotModel

__all__ = [
    "EE_ACCELEROMETER",
    "MODAL_LOCATIONS",
    "accelerometer_rows",
    "build_rig",
    "structure_model",
]

#: the triaxial accelerometer of the calibration runs, "a point near the end effector"
EE_ACCELEROMETER = {"ee": ("ee", (0.0, 0.0, 0.0))}


def _modal_locations() -> dict[str, tuple[str, tuple[float, float, float]]]:
    """Twenty locations: 1-2 on the base link's hub, 3-8 upper arm, 9-13 lower arm,
    14-18 quill, 19-20 the end effector (body, position in its frame [m])."""
    loc: dict[str, tuple[str, tuple[float, float, float]]] = {}
    k = 1
    for z in (0.02, -0.02):
        loc[f"loc{k}"] = ("link1", (0.06, 0.0, z))
        k += 1
    for y in np.linspace(0.05, 0.38, 6):
        loc[f"loc{k}"] = ("link1", (0.0, float(y), 0.05))
        k += 1
    for y in np.linspace(0.04, 0.28, 5):
        loc[f"loc{k}"] = ("link2", (0.0, float(y), -0.05))
        k += 1
    for z in np.linspace(-0.2, 0.0, 5):
        loc[f"loc{k}"] = ("link3", (0.015, 0.0, float(z)))
        k += 1
    for x in (0.05, -0.05):
        loc[f"loc{k}"] = ("ee", (x, 0.0, 0.0))
        k += 1
    return loc


MODAL_LOCATIONS = _modal_locations()


def build_rig(
    model: RobotModel,
    theta: np.ndarray,
    *,
    orientation: str = "A",
    servo: ServoSettings | None = None,
    accelerometers: dict[str, tuple[str, tuple[float, float, float]]] | None = None,
    shaker: ShakerSettings | None = None,
    compliance: tuple[CompliantJoint, ...] = A4_VIBRATION_COMPLIANCE,
    gear_friction: float = 0.0,
    mujoco_accelerometer: bool = False,
) -> Rig:
    """The robot at posture ``theta`` with the shaker and accelerometers, at rest.

    Parameters
    ----------
    model : RobotModel
        Kinematic parameters of the robot (e.g. the truth of the lab).
    theta : array, shape (n,)
        Posture (servo targets) [rad, m].
    orientation : {"A", ..., "F"}
        Shaker axis (:func:`bench.vibration.shaker.orientation_vector`).
    servo : ServoSettings, optional
        Servos on (default) or brakes.
    accelerometers : dict, optional
        ``name -> (body, position in the body's frame [m])``; default one at the
        end effector (:data:`EE_ACCELEROMETER`).
    shaker : ShakerSettings, optional
        Physical shaker parameters; default ``ShakerSettings()``.
    compliance : tuple of CompliantJoint
        Compliant joints; default :data:`bench.dynamics.A4_VIBRATION_COMPLIANCE`.
    gear_friction : float
        Dry friction in the drive trains [N m]: MuJoCo ``frictionloss`` on the
        compliant windup joints (hinges about z), the nonlinearity the thesis
        suspects behind its 38 Hz notch ("Coulomb friction and deformation
        between gear teeth"). 0: a linear structure.
    mujoco_accelerometer : bool
        Also MuJoCo's ``accelerometer`` sensors (``Rig.mujoco_accel_rows``),
        for comparisons with the lab's accelerometer; they change no state.

    Returns
    -------
    Rig
        The compiled model at its static equilibrium with the shaker
        attached, and the rows of its load cell and accelerometers.
    """
    theta = np.asarray(theta, dtype=float)
    accelerometers = EE_ACCELEROMETER if accelerometers is None else accelerometers
    spec = dynamic_spec(model, compliance=compliance, servo=servo or ServoSettings(), theta=theta)
    # where the shaker meets the robot: the end-effector frame's origin (on the CRD)
    fr = chain_frames(model, model.readings_for(theta[None]))
    T_ee = fr.T_world_slot[model.n_joints + 1, 0]
    p_axis = fr.T_world_joint[0, 0, :3, 3]
    u = orientation_vector(orientation, T_ee[:3, 3], p_axis)
    add_shaker(
        spec,
        body="ee",
        point=np.zeros(3),
        point_world=T_ee[:3, 3],
        direction=u,
        R_world_body=T_ee[:3, :3],
        settings=shaker,
    )
    add_accelerometers(spec, accelerometers, mujoco_sensor=mujoco_accelerometer)
    if gear_friction:
        for cj in compliance:
            if cj.kind == "hinge" and cj.axis == "z":
                spec.joint(cj.name).frictionloss = float(gear_friction)
    # the robot's equilibrium (servo hold forces set in the spec), then the shaker's
    key = spec.key("equilibrium")
    q_robot, ctrl_robot = np.array(key.qpos), np.array(key.ctrl)
    for k in list(spec.keys):
        spec.delete(k)
    m = spec.compile()
    q0 = np.zeros(m.nq)
    q0[: len(q_robot)] = q_robot  # the shaker's slide comes after the robot's dofs
    ctrl = np.zeros(m.nu)
    ctrl[: len(ctrl_robot)] = ctrl_robot
    eq = full_equilibrium(m, q0, ctrl)
    if eq.residual > 1e-6:
        raise RuntimeError(f"vibration rig: no static equilibrium (residual {eq.residual:g})")
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, "load_cell_force")
    names = [f"{name}.{c}" for name in accelerometers for c in "xyz"]
    mj_rows = (
        _sensor_rows(m, [f"{name}_acc" for name in accelerometers]).ravel()
        if mujoco_accelerometer
        else np.zeros(0, dtype=int)
    )
    shaker_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "shaker")
    # MuJoCo's force sensor reads the force the child (load cell) exerts on... its sign is
    # fixed here by a static push: a positive drive must read as a positive force
    sign = _force_sign(m, eq.qpos, ctrl, shaker_id, int(m.sensor_adr[sid]) + 2)
    return Rig(
        m,
        eq.qpos.copy(),
        np.zeros(m.nv),
        ctrl,
        shaker_id,
        int(m.sensor_adr[sid]) + 2,
        accelerometer_rows(m, accelerometers),
        sign,
        tuple(names),
        push_point=T_ee[:3, 3].copy(),
        push_direction=np.asarray(u, float),
        orientation=orientation,
        mujoco_accel_rows=mj_rows,
    )


def _sensor_rows(m: mujoco.MjModel, sensors: list[str]) -> np.ndarray:
    """``sensordata`` rows of each named sensor, shape (n_sensors, dim)."""
    out = []
    for name in sensors:
        k = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if k < 0:
            raise ValueError(f"vibration rig: no sensor {name!r}")
        out.append(np.arange(m.sensor_adr[k], m.sensor_adr[k] + m.sensor_dim[k]))
    return np.array(out, dtype=int)


def accelerometer_rows(
    m: mujoco.MjModel, accelerometers: dict[str, tuple[str, tuple[float, float, float]]]
) -> AccelerometerRows:
    """Where the accelerometers' positions and attitudes are in a compiled rig's ``sensordata``.

    Parameters
    ----------
    m : mujoco.MjModel
        A model whose accelerometers :func:`bench.vibration.shaker.add_accelerometers` added.
    accelerometers : dict
        ``name -> (body, position in the body's frame [m])``.

    Returns
    -------
    AccelerometerRows
        The rows of ``<name>_pos`` and ``<body>_attitude`` per site, the
        model's gravity and timestep.
    """
    return AccelerometerRows(
        pos_rows=_sensor_rows(m, [f"{n}_pos" for n in accelerometers]).reshape(-1, 3),
        quat_rows=_sensor_rows(m, [f"{b}_attitude" for b, _ in accelerometers.values()]).reshape(
            -1, 4
        ),
        gravity=np.array(m.opt.gravity, dtype=float),
        dt=float(m.opt.timestep),
    )


def _force_sign(m: mujoco.MjModel, qpos, ctrl, shaker: int, row: int) -> float:
    """+1 or -1 so that a push of the shaker towards the robot reads positive."""
    d = mujoco.MjData(m)
    d.qpos[:], d.ctrl[:] = qpos, ctrl
    mujoco.mj_forward(m, d)
    base = d.sensordata[row]
    # move the armature towards the robot: the stinger is compressed and pushes
    jid = m.actuator_trnid[shaker, 0]
    d.qpos[m.jnt_qposadr[jid]] += 1e-5
    mujoco.mj_forward(m, d)
    return 1.0 if d.sensordata[row] - base > 0 else -1.0


def structure_model(
    model: RobotModel,
    theta: np.ndarray,
    *,
    accelerometers: dict[str, tuple[str, tuple[float, float, float]]],
    servo: ServoSettings | None = None,
    compliance: tuple[CompliantJoint, ...] = A4_VIBRATION_COMPLIANCE,
    shaker: ShakerSettings | None = None,
) -> tuple[mujoco.MjModel, np.ndarray, np.ndarray]:
    """The structure a modal test measures: the robot with the load cell, without the shaker.

    An inertance measured against the load cell's force is an FRF of the
    structure beyond the load cell: the shaker's armature and stinger drop out
    of it, so its modes are those of this model, not of the rig with the shaker.

    Parameters
    ----------
    model : RobotModel
        Kinematic parameters of the robot [SI].
    theta : array, shape (n,)
        Posture (servo targets) [rad, m].
    accelerometers : dict
        ``name -> (body, position in the body's frame [m])``.
    servo : ServoSettings, optional
        Servos on (default) or brakes.
    compliance : tuple of CompliantJoint
        Compliant joints; default :data:`bench.dynamics.A4_VIBRATION_COMPLIANCE`.
    shaker : ShakerSettings, optional
        Gives the load cell's mass; default ``ShakerSettings()``.

    Returns
    -------
    mj_model : mujoco.MjModel
        The compiled structure.
    qpos : array, shape (nq,)
        Its static equilibrium [rad] or [m].
    ctrl : array, shape (nu,)
        Controls at equilibrium (servo targets).
    """
    s = shaker or ShakerSettings()
    spec = dynamic_spec(
        model, compliance=compliance, servo=servo or ServoSettings(), theta=np.asarray(theta, float)
    )
    add_load_cell(spec.body("ee"), np.zeros(3), s)
    add_accelerometers(spec, accelerometers)
    key = spec.key("equilibrium")
    q0, ctrl = np.array(key.qpos), np.array(key.ctrl)
    for k in list(spec.keys):
        spec.delete(k)
    m = spec.compile()
    eq = full_equilibrium(m, q0, ctrl)
    return m, eq.qpos.copy(), ctrl
