"""The compliant A4 for vibration tests, built with MjSpec: compliance, servos, sensors, inputs.

Structural compliance is a set of stiff, damped MuJoCo joints, each one a
small change of a named kinematic parameter of calib
(:class:`bench.robot.compliance.CompliantJoint`): a compliant joint in body
``link<i>`` turns the shape transform ``S_i`` into ``S_i C(q)``, so its
coordinate *is* the vibration of ``a_i``, ``b_i``, ``c_i``, ``alpha_i``,
``beta_i`` or ``gamma_i`` (docs/design.md, "The virtual lab"). The true parameter
vibration is then a coordinate of the model and the vibrational
identification (thesis 3.3.2, eq. 3.3) can be checked against it exactly.

The model (:func:`dynamic_spec`)
--------------------------------
- Kinematics of any calib parameter set (:func:`bench.robot.mjcf.build_spec`),
  masses and armatures of ``bench/robot/models/a4.xml`` (not changed here), the
  compliant joints of :data:`A4_VIBRATION_COMPLIANCE`, gravity on.
- Servos (:class:`ServoSettings`): a PD position servo on each chain joint
  (``servo<i>``, a MuJoCo ``general`` actuator with affine bias, the same as
  a ``position`` actuator with ``kp`` and ``kv``). The gains follow from a
  bandwidth referred to the motor: ``kp = J_m (2 pi f)^2``,
  ``kv = 2 zeta J_m 2 pi f`` with ``J_m`` the joint's armature (the
  reflected rotor inertia of ``a4.xml``). "Servos off" is the robot on its
  brakes: the motor side is locked, modelled by the same actuator with much
  stiffer gains (a brake is a stiff, lightly damped torsion spring on the
  motor shaft), so that the state layout is the same in both modes.
- The static load on each servo (gravity on the quill, mostly) is carried by
  a constant term ``biasprm[0]``: the steady state of the servo's integral
  action (or the brake's holding torque). With ``ctrl = theta`` the servo
  joints then sit exactly at ``theta`` and the compliant joints sag under
  gravity to their static equilibrium (:func:`bench.dynamics.equilibrium.hold_equilibrium`);
  the keyframe ``"equilibrium"`` holds that state. ``qpos0`` stays the
  reference configuration (``ref = 0``, so that ``qpos = theta``).
- ``implicitfast`` at 0.5 ms (docs/facts.md: ``discrete`` multiplies modal
  damping by 2.7-5.4; RK4 is refused by ``mjd_transitionFD``).

The committed stiffnesses
-------------------------
:data:`A4_VIBRATION_COMPLIANCE` is the output (4 digits) of the offline
tuner ``tools/tune_a4_stiffness.py``: twelve of the sixteen compliant joints
have their stiffness tuned so that, at :func:`modal_posture` with the servos
on, the first twelve natural frequencies are Table 3.1's (9 ... 88 Hz; within
4 %), the two highest are dominated by the quill's lateral and longitudinal
bending (thesis 3.3.4.3), the next mode is above 100 Hz and the gravity sag
of the CRD balls stays below 1 mm; each mode's damping is the strain-weighted
mean of its joints' design ratios (1-3 %). The script's docstring says how to
update the constants.

The resulting robot is soft compared with :data:`bench.robot.compliance.A4_STATIC_COMPLIANCE`
(gravity sags the CRD by about 0.9 mm, 5 lbf at ball1 moves it by 1.3-1.5 mm):
Table 3.1's low frequencies with ``a4.xml``'s masses require it
(``k = m omega^2``; the sag of a vertical mode is ``g / omega^2`` whatever
the mass). The thesis reports the A4's drives as harmonic gears "either
directly or through a linkage or chain coupling", which makes soft wrist and
quill drives plausible.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from bench.robot.a4 import a4_nominal
from bench.robot.compliance import A4_COMPLIANCE, CompliantJoint, add_compliance
from bench.robot.mjcf import build_spec
from calib.kinematics.model import RobotModel
from calib.units import DEG, INCH

from .equilibrium import hold_equilibrium

__all__ = [
    "A4_VIBRATION_COMPLIANCE",
    "EQUILIBRIUM_KEY",
    "QUILL_LATERAL",
    "QUILL_LONGITUDINAL",
    "TABLE_3_1_HZ",
    "TIMESTEP",
    "ServoSettings",
    "compliant_spec",
    "dynamic_model",
    "dynamic_spec",
    "equilibrium_keyframe",
    "modal_posture",
    "servo_name",
]

#: Timestep of the vibration models [s].
TIMESTEP = 0.0005
#: Thesis Table 3.1: modal frequencies of the GE A4 at the modal-analysis posture [Hz].
TABLE_3_1_HZ = (9.0, 12.0, 15.0, 18.0, 26.0, 31.0, 37.0, 48.0, 52.0, 56.0, 71.0, 88.0)
#: The quill's bending joints: hinges in ``link3`` at the lower arm's end. The
#: frame of ``link3`` has ``y`` along the lower arm, so a hinge about ``y`` moves
#: the quill's end across the lower arm (lateral, ``beta3``) and a hinge about ``x``
#: along it (longitudinal, ``gamma3``).
QUILL_LATERAL = "c3_hinge_y"
QUILL_LONGITUDINAL = "c3_hinge_x"
#: Name of the keyframe holding the static equilibrium of :func:`dynamic_spec`.
EQUILIBRIUM_KEY = "equilibrium"

#: The compliant A4 for vibration tests: output of ``tools/tune_a4_stiffness.py``
#: with its defaults (stiffness [N/m] or [N m/rad], damping [N s/m] or
#: [N m s/rad]), in the order of the tuner's design table. The parameter
#: each joint changes is ``CompliantJoint.parameter`` (``c1_hinge_z`` -> ``alpha1``).
A4_VIBRATION_COMPLIANCE: tuple[CompliantJoint, ...] = A4_COMPLIANCE


# -- servos ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class ServoSettings:
    """How the chain joints are held: PD position servos ("on") or brakes.

    Gains are referred to the motor: ``kp = J_m (2 pi f)^2`` and
    ``kv = 2 zeta J_m (2 pi f)`` with ``J_m`` the joint's armature, so ``f`` is
    the natural frequency of the rotor on its servo with the link held. With
    150 Hz every motor mode lies above the 100 Hz band of the thesis' tests
    and the servo adds little compliance in series with the structure (the
    thesis found servos on/off made little difference, Figure 3.7).

    Attributes
    ----------
    mode : {"on", "brakes"}
        Servos on, or the motors locked on their brakes.
    bandwidth_hz : float
        Servo bandwidth referred to the motor [Hz].
    damping_ratio : float
        Servo damping ratio (rotor on servo) [-].
    brake_hz : float
        Natural frequency of the rotor on its locked brake [Hz]; below the
        stability limit ``1 / (pi h)`` of the explicit stiffness (637 Hz at 0.5 ms).
    brake_damping_ratio : float
        Damping ratio of the rotor on its brake [-].
    """

    mode: str = "on"
    bandwidth_hz: float = 150.0
    damping_ratio: float = 0.7
    brake_hz: float = 300.0
    brake_damping_ratio: float = 0.05

    def __post_init__(self) -> None:
        if self.mode not in ("on", "brakes"):
            raise ValueError(f"servo mode: expected 'on' or 'brakes', got {self.mode!r}")
        for name in ("bandwidth_hz", "brake_hz"):
            if not getattr(self, name) > 0:
                raise ValueError(f"servo {name} must be > 0")
        for name in ("damping_ratio", "brake_damping_ratio"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"servo {name} must be >= 0")

    def gains(self, armature: float) -> tuple[float, float]:
        """Servo (or brake) gains for a joint with reflected rotor inertia ``armature``.

        Parameters
        ----------
        armature : float
            Reflected rotor inertia of the joint [kg m^2] (revolute) or [kg]
            (prismatic); must be > 0.

        Returns
        -------
        kp : float
            Stiffness ``J_m (2 pi f)^2`` [N m/rad] or [N/m].
        kv : float
            Damping ``2 zeta J_m (2 pi f)`` [N m s/rad] or [N s/m].
        """
        if not armature > 0:
            raise ValueError(
                "servo gains are referred to the motor: the joint needs an armature > 0"
            )
        f, zeta = (
            (self.bandwidth_hz, self.damping_ratio)
            if self.mode == "on"
            else (self.brake_hz, self.brake_damping_ratio)
        )
        w = 2 * np.pi * f
        return armature * w**2, 2 * zeta * armature * w


def servo_name(i: int) -> str:
    """Name of the servo actuator of chain joint ``i`` (1-based): ``"servo<i>"``.

    Parameters
    ----------
    i : int
        Joint number, 1 .. n.

    Returns
    -------
    str
    """
    return f"servo{i}"


# -- posture and spec -------------------------------------------------------------------------


def modal_posture() -> np.ndarray:
    """The posture of the thesis' modal analysis (Figure 3.6).

    "A typical posture near the center of the workspace"; the figure (a top
    view) gives no numbers. We take waist 90 deg, elbow -90 deg (lower arm
    at right angles to the upper arm), quill at mid-stroke (3.25 in of its
    0.25 ... 6.25 in) and wrist 200 deg: the ``home`` keyframe of ``a4.xml``.

    Returns
    -------
    array, shape (4,)
        Joint variables ``theta`` [rad, rad, m, rad].
    """
    return np.array([90.0 * DEG, -90.0 * DEG, 3.25 * INCH, 200.0 * DEG])


def compliant_spec(
    model: RobotModel,
    compliance: tuple[CompliantJoint, ...],
    servo: ServoSettings,
    sensor_sites: Sequence[str],
    force_sites: Sequence[str],
) -> mujoco.MjSpec:
    """Spec with compliance, servos (no hold torque yet), sensors and force inputs.

    The model of :func:`dynamic_spec` before its static equilibrium: the
    servos' ``biasprm[0]`` are 0 and there is no keyframe (those of the MJCF
    file are dropped: their ``qpos`` would not fit the compliant joints).

    Parameters
    ----------
    model : RobotModel
        Kinematic parameters [SI].
    compliance : tuple of CompliantJoint
        Compliant joints (:func:`bench.robot.compliance.add_compliance`).
    servo : ServoSettings
        Servos on or brakes.
    sensor_sites : sequence of str
        Sites that get a ``framepos`` sensor ``<site>_pos`` (world position [m]).
    force_sites : sequence of str
        Sites that get three ``motor`` actuators ``<site>_fx``, ``_fy``, ``_fz``
        (an ideal force [N] along the world axes).

    Returns
    -------
    mujoco.MjSpec
        ``implicitfast``, timestep :data:`TIMESTEP`; actuators ``servo1 ..
        servo<n>`` then the force inputs.
    """
    spec = build_spec(model)
    for key in list(spec.keys):  # a4.xml's "home" has the rigid robot's qpos layout
        spec.delete(key)
    add_compliance(spec, compliance)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.timestep = TIMESTEP
    for i in range(1, model.n_joints + 1):
        joint = spec.joint(f"joint{i}")
        kp, kv = servo.gains(float(joint.armature))
        act = spec.add_actuator(
            name=servo_name(i), target=joint.name, trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.gainprm[0] = kp
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.biasprm[:3] = [0.0, -kp, -kv]
    if force_sites:
        spec.worldbody.add_site(name="world_ref")
        for site in force_sites:
            if spec.site(site) is None:
                raise ValueError(f"force site {site!r} is not in the spec")
            for c, axis in enumerate("xyz"):
                gear = np.zeros(6)
                gear[c] = 1.0
                spec.add_actuator(
                    name=f"{site}_f{axis}",
                    target=site,
                    trntype=mujoco.mjtTrn.mjTRN_SITE,
                    refsite="world_ref",
                    gear=gear,
                )
    for site in sensor_sites:
        if spec.site(site) is None:
            raise ValueError(f"sensor site {site!r} is not in the spec")
        spec.add_sensor(
            name=f"{site}_pos",
            type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            objname=site,
        )
    return spec


def dynamic_spec(
    model: RobotModel,
    *,
    compliance: tuple[CompliantJoint, ...] = A4_VIBRATION_COMPLIANCE,
    servo: ServoSettings = ServoSettings(),
    theta: np.ndarray | None = None,
    sensor_sites: Sequence[str] = (),
    force_sites: Sequence[str] = (),
) -> mujoco.MjSpec:
    """The compliant, servo-held robot at a posture, in static equilibrium.

    Parameters
    ----------
    model : RobotModel
        Kinematic parameters (any A4 parameter set) [SI].
    compliance : tuple of CompliantJoint
        Compliant joints; default :data:`A4_VIBRATION_COMPLIANCE`.
    servo : ServoSettings
        Servos on or brakes.
    theta : array, shape (n,), optional
        Posture [rad] or [m]; default :func:`modal_posture`. It is the servo
        target (``ctrl``) and, with the sag of the compliant joints, the
        keyframe ``"equilibrium"``.
    sensor_sites : sequence of str
        Sites that get a ``framepos`` sensor ``<site>_pos`` (world position [m]).
    force_sites : sequence of str
        Sites that get three ``motor`` actuators ``<site>_fx``, ``_fy``, ``_fz``:
        an ideal force [N] along the world axes (inputs for exact FRFs).

    Returns
    -------
    mujoco.MjSpec
        ``implicitfast``, timestep 0.5 ms, gravity on; actuators ``servo1 ..
        servo<n>`` (their ``biasprm[0]`` holds the static load) then the force
        inputs; keyframe ``"equilibrium"`` with ``qpos``, ``qvel = 0``, ``ctrl``
        (the only one: the keyframes of the MJCF file are dropped, their
        ``qpos`` would not fit the compliant joints).
    """
    theta = modal_posture() if theta is None else np.asarray(theta, dtype=float)
    if theta.shape != (model.n_joints,):
        raise ValueError(f"theta: expected shape ({model.n_joints},), got {theta.shape}")
    spec = compliant_spec(model, compliance, servo, tuple(sensor_sites), tuple(force_sites))
    mj_model = spec.compile()
    eq = hold_equilibrium(mj_model, theta)
    for k in range(model.n_joints):
        spec.actuator(servo_name(k + 1)).biasprm[0] = eq.hold[k]
    spec.add_key(name=EQUILIBRIUM_KEY, qpos=eq.qpos, qvel=np.zeros(mj_model.nv), ctrl=eq.ctrl)
    return spec


def dynamic_model(
    model: RobotModel | None = None,
    *,
    compliance: tuple[CompliantJoint, ...] = A4_VIBRATION_COMPLIANCE,
    servo: ServoSettings = ServoSettings(),
    theta: np.ndarray | None = None,
    sensor_sites: Sequence[str] = (),
    force_sites: Sequence[str] = (),
) -> tuple[mujoco.MjModel, np.ndarray, np.ndarray]:
    """Compiled :func:`dynamic_spec` and its equilibrium.

    Parameters
    ----------
    model : RobotModel, optional
        Kinematic parameters [SI]; default :func:`bench.robot.a4.a4_nominal`.
    compliance, servo, theta, sensor_sites, force_sites
        As in :func:`dynamic_spec`.

    Returns
    -------
    mj_model : mujoco.MjModel
        The compiled model.
    qpos : array, shape (nq,)
        Equilibrium positions [rad] or [m].
    ctrl : array, shape (nu,)
        Equilibrium controls (servo targets ``theta``; force inputs 0).
    """
    spec = dynamic_spec(
        a4_nominal() if model is None else model,
        compliance=compliance,
        servo=servo,
        theta=theta,
        sensor_sites=sensor_sites,
        force_sites=force_sites,
    )
    mj_model = spec.compile()
    return mj_model, *equilibrium_keyframe(mj_model)


def equilibrium_keyframe(mj_model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """State of the keyframe ``"equilibrium"`` of a :func:`dynamic_spec` model.

    Parameters
    ----------
    mj_model : mujoco.MjModel
        A model with the keyframe :data:`EQUILIBRIUM_KEY`.

    Returns
    -------
    qpos : array, shape (nq,)
        Equilibrium positions [rad] or [m].
    ctrl : array, shape (nu,)
        Equilibrium controls.
    """
    kid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_KEY, EQUILIBRIUM_KEY)
    if kid < 0:
        raise ValueError(f"model has no keyframe {EQUILIBRIUM_KEY!r}: pass qpos and ctrl")
    return mj_model.key_qpos[kid].copy(), mj_model.key_ctrl[kid].copy()
