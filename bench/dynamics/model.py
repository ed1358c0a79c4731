"""The compliant A4 for vibration tests: servo-held joints, compliant joints, modes, exact FRFs.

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
  gravity to their static equilibrium (:func:`bench.robot.statics.static_equilibrium`);
  the keyframe ``"equilibrium"`` holds that state. ``qpos0`` stays the
  reference configuration (``ref = 0``, so that ``qpos = theta``).
- ``implicitfast`` at 0.5 ms (docs/facts.md: ``discrete`` multiplies modal
  damping by 2.7-5.4; RK4 is refused by ``mjd_transitionFD``).

Analysis
--------
:func:`linearize` wraps ``mujoco.mjd_transitionFD``; :func:`modes` gives
natural frequencies, damping ratios and mode shapes either from its
discrete poles (``s = log(z) / dt``) or from the continuous model
``M q'' + C q' + K q = 0`` (:func:`mck`); :func:`exact_frf` evaluates
``C (zI - A)^-1 B + D`` through python-control or a direct solve.

Integrator (measured, tests/test_dynamics.py): MuJoCo's Euler family treats
stiffness explicitly (raising a mode's discrete frequency by about
``(omega h)^2 / 24``) and ``implicitfast`` its damping implicitly (lowering it
by about ``zeta omega h``); one mode stepped alone predicts the difference
between the discrete and the continuous modes to 0.05 % of frequency. For the
twelve modes at 0.5 ms: frequencies within 0.15 %, damping ratios within 1.5 %.
The stiffest joints' modes (up to 420 Hz) stay below the explicit-stiffness
stability limit ``omega h < 2`` (637 Hz).

Tuning (:func:`tune_to_table_3_1`) and the committed values
-----------------------------------------------------------
Masses are those of ``a4.xml``; twelve of the sixteen compliant joints have
their stiffness tuned (least squares on log-stiffness) so that, at
:func:`modal_posture` with the servos on, the first twelve natural
frequencies are Table 3.1's (9 ... 88 Hz; within 4 %), the two highest are
dominated by the quill's lateral and longitudinal bending (thesis 3.3.4.3:
"the 71 Hertz mode ... lateral (with respect to the lower arm) first-mode
vibration of the vertical link, and the 90 Hertz mode ... longitudinal"),
the next mode is above 100 Hz (it is a motor mode, 150 Hz) and the gravity
sag of the CRD balls stays below 1 mm. The other four joints are stiff
(modes at 220-420 Hz) but remain coordinates. Each mode's damping is the
strain-weighted mean of its joints' design ratios (1-3 %), servo damping
included. :data:`A4_VIBRATION_COMPLIANCE` is the routine's output (4 digits).

The resulting robot is soft compared with :data:`bench.robot.compliance.A4_STATIC_COMPLIANCE`
(gravity sags the CRD by about 0.9 mm, 5 lbf at ball1 moves it by 1.3-1.5 mm):
Table 3.1's low frequencies with ``a4.xml``'s masses require it
(``k = m omega^2``; the sag of a vertical mode is ``g / omega^2`` whatever
the mass). The thesis reports the A4's drives as harmonic gears "either
directly or through a linkage or chain coupling", which makes soft wrist and
quill drives plausible.
"""

from __future__ import annotations

import re
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np
import scipy.linalg

from bench.robot.a4 import a4_nominal
from bench.robot.compliance import CompliantJoint, add_compliance, parameter_of_joint
from bench.robot.mjcf import build_spec, joint_qpos_addresses, qpos_from_theta
from bench.robot.statics import EquilibriumResult, static_equilibrium
from calib.kinematics.model import RobotModel

__all__ = [
    "A4_VIBRATION_COMPLIANCE",
    "A4_VIBRATION_DESIGN",
    "QUILL_LATERAL",
    "QUILL_LONGITUDINAL",
    "TABLE_3_1_HZ",
    "Equilibrium",
    "JointDesign",
    "LinearModel",
    "Modes",
    "ServoSettings",
    "TuningResult",
    "dynamic_model",
    "dynamic_spec",
    "exact_frf",
    "hold_equilibrium",
    "linearize",
    "mck",
    "modal_posture",
    "modes",
    "tune_to_table_3_1",
]

DEG = np.pi / 180.0
IN = 0.0254
TIMESTEP = 0.0005  # s
#: Thesis Table 3.1: modal frequencies of the GE A4 at the modal-analysis posture [Hz].
TABLE_3_1_HZ = (9.0, 12.0, 15.0, 18.0, 26.0, 31.0, 37.0, 48.0, 52.0, 56.0, 71.0, 88.0)
#: The quill's bending joints: hinges in ``link3`` at the lower arm's end. The
#: frame of ``link3`` has ``y`` along the lower arm, so a hinge about ``y`` moves
#: the quill's end across the lower arm (lateral, ``beta3``) and a hinge about ``x``
#: along it (longitudinal, ``gamma3``).
QUILL_LATERAL = "c3_hinge_y"
QUILL_LONGITUDINAL = "c3_hinge_x"
_KEY = "equilibrium"
_HINGE_SLIDE = {int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)}


# -- the compliance set ----------------------------------------------------------------


@dataclass(frozen=True)
class JointDesign:
    """Design of one compliant joint: its role, damping ratio and tuning start.

    Attributes
    ----------
    slot, kind, axis : as in :class:`~bench.robot.compliance.CompliantJoint`
    role : str
        What physical compliance the joint stands for.
    damping_ratio : float
        Design damping ratio: a mode's damping ratio is the strain-energy
        weighted mean of its joints' ratios (see :func:`tune_to_table_3_1`).
    tuned : bool
        Whether :func:`tune_to_table_3_1` adjusts its stiffness (else fixed).
    stiffness : float
        Start of the tuning (or the fixed value) [N m/rad] or [N/m].
    """

    slot: int
    kind: str
    axis: str
    role: str
    damping_ratio: float
    tuned: bool
    stiffness: float

    @property
    def name(self) -> str:
        return f"c{self.slot}_{self.kind}_{self.axis}"


#: The sixteen compliant joints (MuJoCo allows 6 dofs per body: 5 + the chain
#: joint in ``link1..link3``). Which ones are tuned into Table 3.1's band was
#: chosen so that no two strongly inertia-coupled coordinates are both soft
#: (e.g. the elbow translation along the upper arm, ``b2``, moves the lower
#: arm like the elbow windup does at an elbow angle of 90 deg); the stiff ones
#: are still coordinates (their parameter vibration is small, as the thesis
#: found for ``b2``). Starting stiffnesses are round engineering guesses.
A4_VIBRATION_DESIGN: tuple[JointDesign, ...] = (
    JointDesign(
        1, "slide", "x", "base mounting, along world x (its softer direction)", 0.02, True, 1e6
    ),
    JointDesign(1, "slide", "y", "base mounting, along world y", 0.02, False, 1.5e7),
    JointDesign(
        1, "hinge", "x", "base tilt about world x (pedestal, base bearing)", 0.02, True, 5e4
    ),
    JointDesign(1, "hinge", "y", "base tilt about world y", 0.02, True, 5e4),
    JointDesign(
        1, "hinge", "z", "waist drive windup (harmonic drive; = theta01)", 0.03, True, 1.4e4
    ),
    JointDesign(2, "slide", "x", "upper arm lateral bending at the elbow", 0.02, True, 2e5),
    JointDesign(2, "slide", "y", "upper arm axial / elbow bearing radial", 0.02, False, 2.5e6),
    JointDesign(2, "slide", "z", "upper arm vertical bending at the elbow", 0.02, False, 5e6),
    JointDesign(
        2, "hinge", "x", "elbow bearing tilt about the axis across the upper arm", 0.02, True, 5e3
    ),
    JointDesign(2, "hinge", "z", "elbow drive windup (harmonic drive; = theta02)", 0.03, True, 4e3),
    JointDesign(3, "slide", "x", "lower arm lateral bending at the quill", 0.02, False, 3e6),
    JointDesign(3, "slide", "y", "lower arm axial / quill bearing along the arm", 0.02, True, 5e5),
    JointDesign(3, "slide", "z", "quill drive axial (screw and chain; = theta03)", 0.03, True, 5e5),
    JointDesign(
        3, "hinge", "x", "quill longitudinal bending (tip along the lower arm)", 0.01, True, 1.5e4
    ),
    JointDesign(
        3, "hinge", "y", "quill lateral bending (tip across the lower arm)", 0.01, True, 1e4
    ),
    JointDesign(
        4, "hinge", "z", "wrist drive windup (harmonic drive and chain; = theta04)", 0.03, True, 1e3
    ),
)

#: The compliant A4 for vibration tests: output of :func:`tune_to_table_3_1`
#: with its defaults (stiffness [N/m] or [N m/rad], damping [N s/m] or
#: [N m s/rad]), in the order of :data:`A4_VIBRATION_DESIGN`. The parameter
#: each joint changes is ``CompliantJoint.parameter`` (``c1_hinge_z`` -> ``alpha1``).
A4_VIBRATION_COMPLIANCE: tuple[CompliantJoint, ...] = (
    CompliantJoint(1, "slide", "x", 486200.0, 93.96),
    CompliantJoint(1, "slide", "y", 15000000.0, 95.37),
    CompliantJoint(1, "hinge", "x", 12770.0, 2.656),
    CompliantJoint(1, "hinge", "y", 117500.0, 4.704),
    CompliantJoint(1, "hinge", "z", 18260.0, 6.001),
    CompliantJoint(2, "slide", "x", 69020.0, 15.12),
    CompliantJoint(2, "slide", "y", 2500000.0, 70.57),
    CompliantJoint(2, "slide", "z", 5000000.0, 348.5),
    CompliantJoint(2, "hinge", "x", 1211.0, 0.7833),
    CompliantJoint(2, "hinge", "z", 4241.0, 1.271),
    CompliantJoint(3, "slide", "x", 3000000.0, 13.72),
    CompliantJoint(3, "slide", "y", 61420.0, 17.5),
    CompliantJoint(3, "slide", "z", 169600.0, 29.85),
    CompliantJoint(3, "hinge", "x", 7960.0, 0.08711),
    CompliantJoint(3, "hinge", "y", 4202.0, 0.05653),
    CompliantJoint(4, "hinge", "z", 162.2, 0.02512),
)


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
    bandwidth_hz : float
        Servo bandwidth referred to the motor [Hz].
    damping_ratio : float
        Servo damping ratio (rotor on servo).
    brake_hz : float
        Natural frequency of the rotor on its locked brake [Hz]; below the
        stability limit ``1 / (pi h)`` of the explicit stiffness (637 Hz at 0.5 ms).
    brake_damping_ratio : float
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
        """``(kp, kv)`` for a joint with reflected rotor inertia ``armature`` [kg m^2] or [kg].

        Returns
        -------
        kp : float
            [N m/rad] or [N/m].
        kv : float
            [N m s/rad] or [N s/m].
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


# -- posture and spec -------------------------------------------------------------------------


def modal_posture() -> np.ndarray:
    """The posture of the thesis' modal analysis (Figure 3.6), ``theta`` [rad, rad, m, rad].

    "A typical posture near the center of the workspace"; the figure (a top
    view) gives no numbers. We take waist 90 deg, elbow -90 deg (lower arm
    at right angles to the upper arm), quill at mid-stroke (3.25 in of its
    0.25 ... 6.25 in) and wrist 200 deg: the ``home`` keyframe of ``a4.xml``.
    """
    return np.array([90.0 * DEG, -90.0 * DEG, 3.25 * IN, 200.0 * DEG])


def _servo_name(i: int) -> str:
    return f"servo{i}"


def _base_spec(
    model: RobotModel,
    compliance: tuple[CompliantJoint, ...],
    servo: ServoSettings,
    sensor_sites: Sequence[str],
    force_sites: Sequence[str],
) -> mujoco.MjSpec:
    """Spec with compliance, servos (no hold torque yet), sensors and force inputs."""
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
            name=_servo_name(i), target=joint.name, trntype=mujoco.mjtTrn.mjTRN_JOINT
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


@dataclass(frozen=True, eq=False)
class Equilibrium:
    """Static equilibrium of the servo-held robot under gravity.

    Attributes
    ----------
    qpos : array, shape (nq,)
        Servo joints at ``theta``, springy joints settled.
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


def _servo_actuators(mj_model: mujoco.MjModel) -> list[tuple[int, int, float]]:
    """``(actuator id, dof, gear)`` of the joint-transmission servos ``servo<i>``."""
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
        A model of :func:`dynamic_spec` (possibly with more bodies added).
    theta : array, shape (n,)
        Joint variables [rad] or [m].
    """
    theta = np.asarray(theta, dtype=float)
    servos = _servo_actuators(mj_model)
    servo_dofs = {dof for _, dof, _ in servos}
    springy = [
        int(mj_model.jnt_dofadr[j])
        for j in range(mj_model.njnt)
        if mj_model.jnt_stiffness[j] > 0
        and int(mj_model.jnt_type[j]) in _HINGE_SLIDE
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
        eq = static_equilibrium(mj_model, data, q0, dofs, tol=1e-11)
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
    return Equilibrium(eq.qpos.copy(), ctrl, hold, eq.deflection.copy(), float(np.max(np.abs(r))))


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
    spec = _base_spec(model, compliance, servo, tuple(sensor_sites), tuple(force_sites))
    mj_model = spec.compile()
    eq = hold_equilibrium(mj_model, theta)
    for k in range(model.n_joints):
        spec.actuator(_servo_name(k + 1)).biasprm[0] = eq.hold[k]
    spec.add_key(name=_KEY, qpos=eq.qpos, qvel=np.zeros(mj_model.nv), ctrl=eq.ctrl)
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
    """Compiled :func:`dynamic_spec` and its equilibrium ``(mj_model, qpos, ctrl)``.

    ``model`` defaults to :func:`bench.robot.a4.a4_nominal`; the other arguments are
    those of :func:`dynamic_spec`.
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
    return mj_model, *_keyframe(mj_model)


def _keyframe(mj_model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    kid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_KEY, _KEY)
    if kid < 0:
        raise ValueError(f"model has no keyframe {_KEY!r}: pass qpos and ctrl")
    return mj_model.key_qpos[kid].copy(), mj_model.key_ctrl[kid].copy()


# -- linearization ------------------------------------------------------------------------------


def _sensor_rows(mj_model: mujoco.MjModel) -> list[tuple[str, np.ndarray]]:
    rows = []
    for s in range(mj_model.nsensor):
        name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_SENSOR, s) or f"sensor{s}"
        adr, dim = mj_model.sensor_adr[s], mj_model.sensor_dim[s]
        rows.append((name, np.arange(adr, adr + dim)))
    return rows


@dataclass(frozen=True, eq=False)
class LinearModel:
    """Discrete-time linearization ``x+ = A x + B u``, ``y = C x + D u`` about a state.

    ``x = (dq, dqvel)`` with ``dq`` in the tangent space of ``qpos`` (hinge and
    slide coordinates themselves), ``u`` the actuator controls, ``y`` the
    selected sensor rows.

    Attributes
    ----------
    A : array, shape (2 nv, 2 nv)
    B : array, shape (2 nv, nu)
    C : array, shape (ny, 2 nv)
    D : array, shape (ny, nu)
    dt : float
        Timestep [s].
    qpos, ctrl : arrays
        The state and controls linearized about.
    output_names : tuple of str
        ``"<sensor>.<x|y|z>"`` (or ``"<sensor>[k]"``) per row of ``C``.
    input_names : tuple of str
        Actuator names per column of ``B``.
    mj_model : mujoco.MjModel
        The model (for mode energies and site shapes).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    qpos: np.ndarray
    ctrl: np.ndarray
    output_names: tuple[str, ...]
    input_names: tuple[str, ...]
    mj_model: mujoco.MjModel = field(repr=False)

    def poles_continuous(self) -> np.ndarray:
        """Continuous-time equivalents ``log(z) / dt`` of the eigenvalues of ``A`` [1/s]."""
        z = np.linalg.eigvals(self.A).astype(complex)
        return np.log(z[np.abs(z) > 1e-300]) / self.dt

    def input_index(self, name: str) -> int:
        return self.input_names.index(name)

    def output_indices(self, names: Sequence[str]) -> np.ndarray:
        return np.array([self.output_names.index(n) for n in names], dtype=int)


def linearize(
    mj_model: mujoco.MjModel,
    qpos: np.ndarray | None = None,
    ctrl: np.ndarray | None = None,
    *,
    sensors: Sequence[str] | None = None,
    eps: float = 1e-6,
    centered: bool = True,
) -> LinearModel:
    """``mujoco.mjd_transitionFD`` about a state at rest.

    Parameters
    ----------
    mj_model : mujoco.MjModel
        Any integrator but RK4 (``mjd_transitionFD`` refuses it).
    qpos, ctrl : arrays, optional
        Default: the keyframe ``"equilibrium"`` of :func:`dynamic_spec`.
    sensors : sequence of str, optional
        Names of the sensors whose rows make ``C`` and ``D``; default all.
    eps : float
        Finite-difference step (state tangent space and controls).
    centered : bool
        Centered differences.

    Notes
    -----
    docs/facts.md: ``C`` has shape (nsensordata, 2 nv + na) and ``D`` (nsensordata,
    nu) (the docstring of ``mjd_transitionFD`` swaps them).
    """
    if int(mj_model.opt.integrator) == int(mujoco.mjtIntegrator.mjINT_RK4):
        raise ValueError("mjd_transitionFD does not support the RK4 integrator")
    if mj_model.na:
        raise ValueError("models with actuator activations are not supported here")
    if qpos is None or ctrl is None:
        kq, kc = _keyframe(mj_model)
        qpos = kq if qpos is None else qpos
        ctrl = kc if ctrl is None else ctrl
    qpos = np.asarray(qpos, dtype=float)
    ctrl = np.asarray(ctrl, dtype=float)
    d = mujoco.MjData(mj_model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, 0.0, ctrl
    mujoco.mj_forward(mj_model, d)
    nx = 2 * mj_model.nv
    A = np.zeros((nx, nx))
    B = np.zeros((nx, mj_model.nu))
    C = np.zeros((mj_model.nsensordata, nx))
    D = np.zeros((mj_model.nsensordata, mj_model.nu))
    mujoco.mjd_transitionFD(mj_model, d, eps, centered, A, B, C, D)
    rows, names = [], []
    wanted = None if sensors is None else list(sensors)
    available = _sensor_rows(mj_model)
    if wanted is not None:
        missing = sorted(set(wanted) - {n for n, _ in available})
        if missing:
            raise ValueError(f"model has no sensor named {missing}")
        available = sorted(
            (x for x in available if x[0] in wanted), key=lambda x: wanted.index(x[0])
        )
    for name, idx in available:
        rows.extend(idx)
        labels = "xyz" if len(idx) == 3 else [f"[{k}]" for k in range(len(idx))]
        names.extend(f"{name}.{c}" if len(idx) == 3 else f"{name}{c}" for c in labels)
    rows = np.array(rows, dtype=int)
    inputs = tuple(
        mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"actuator{a}"
        for a in range(mj_model.nu)
    )
    return LinearModel(
        A,
        B,
        C[rows],
        D[rows],
        float(mj_model.opt.timestep),
        qpos.copy(),
        ctrl.copy(),
        tuple(names),
        inputs,
        mj_model,
    )


# -- continuous model -----------------------------------------------------------------------------


def _perturbed(mj_model, d, qpos, k, h):
    v = np.zeros(mj_model.nv)
    v[k] = h
    q = qpos.copy()
    mujoco.mj_integratePos(mj_model, q, v, 1.0)
    d.qpos[:] = q


def _bias_jacobians(mj_model, qpos, ctrl, eps):
    """Centered differences of ``qfrc_bias`` in ``q`` and ``qvel`` at rest, each (nv, nv)."""
    nv = mj_model.nv
    d = mujoco.MjData(mj_model)
    d.ctrl[:] = ctrl
    Kb = np.zeros((nv, nv))
    Cb = np.zeros((nv, nv))
    for k in range(nv):
        cols = []
        for h in (eps, -eps):
            _perturbed(mj_model, d, qpos, k, h)
            d.qvel[:] = 0.0
            mujoco.mj_forward(mj_model, d)
            cols.append(d.qfrc_bias.copy())
        Kb[:, k] = (cols[0] - cols[1]) / (2 * eps)
        cols = []
        for h in (eps, -eps):
            d.qpos[:] = qpos
            d.qvel[:] = 0.0
            d.qvel[k] = h
            mujoco.mj_forward(mj_model, d)
            cols.append(d.qfrc_bias.copy())
        Cb[:, k] = (cols[0] - cols[1]) / (2 * eps)
    return Kb, Cb


def _elements(mj_model: mujoco.MjModel, d: mujoco.MjData):
    """Elastic elements: ``(name, parameter, row (nv,), stiffness, damping)``.

    Joint springs (compliant joints and any other springy joint), joint-transmission
    actuators with affine bias (servos, brakes) and tendons with stiffness or damping.
    ``row`` maps generalized coordinates to the element's deflection.
    """
    nv = mj_model.nv
    out = []
    for j in range(mj_model.njnt):
        if int(mj_model.jnt_type[j]) not in _HINGE_SLIDE:
            continue
        dof = mj_model.jnt_dofadr[j]
        k, c = float(mj_model.jnt_stiffness[j]), float(mj_model.dof_damping[dof])
        if k == 0 and c == 0:
            continue
        name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}"
        param = parameter_of_joint(name) or ""
        row = np.zeros(nv)
        row[dof] = 1.0
        out.append((name, param, row, k, c))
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
        out.append((name, f"theta0{num[1]}" if num else "", row, float(kp), float(kv)))
    for t in range(mj_model.ntendon):
        k, c = float(mj_model.tendon_stiffness[t]), float(mj_model.tendon_damping[t])
        if k == 0 and c == 0:
            continue
        name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_TENDON, t) or f"tendon{t}"
        out.append((name, "", np.asarray(d.ten_J).reshape(mj_model.ntendon, nv)[t].copy(), k, c))
    return out


def mck(
    mj_model: mujoco.MjModel,
    qpos: np.ndarray | None = None,
    ctrl: np.ndarray | None = None,
    *,
    eps: float = 1e-6,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous-time ``M q'' + C q' + K q = B u`` about a state at rest.

    ``M`` from ``mj_fullM``; ``K`` and ``C`` from the model: joint springs and
    dampers, servo gains (``-biasprm[1:3]`` of joint-transmission actuators,
    times gear squared), tendon springs (``k J^T J``), plus the gravity
    (geometric) stiffness ``d qfrc_bias / dq`` by centered differences.

    Returns
    -------
    M, C, K : arrays, shape (nv, nv)
        [kg, kg m^2 ...], [N s/m ...], [N/m, N m/rad ...] in generalized coordinates.
    """
    if qpos is None or ctrl is None:
        kq, kc = _keyframe(mj_model)
        qpos = kq if qpos is None else qpos
        ctrl = kc if ctrl is None else ctrl
    qpos = np.asarray(qpos, dtype=float)
    d = mujoco.MjData(mj_model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, 0.0, ctrl
    mujoco.mj_forward(mj_model, d)
    M = np.zeros((mj_model.nv, mj_model.nv))
    mujoco.mj_fullM(mj_model, d, M)
    K = np.zeros_like(M)
    C = np.zeros_like(M)
    for _, _, row, k, c in _elements(mj_model, d):
        K += k * np.outer(row, row)
        C += c * np.outer(row, row)
    Kb, Cb = _bias_jacobians(mj_model, qpos, ctrl, eps)
    return M, C + Cb, K + Kb


# -- modes ----------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Modes:
    """Oscillatory modes, sorted by natural frequency.

    Attributes
    ----------
    freq_hz : array, shape (n,)
        Natural frequencies ``|s| / 2 pi`` [Hz].
    damping_ratio : array, shape (n,)
        ``-Re(s) / |s|``.
    poles : array, shape (n,), complex
        Continuous-time poles ``s`` (upper half plane) [1/s].
    shapes : array, shape (nv, n), complex
        Mode shapes in generalized coordinates, ``phi^H M phi = 1``, the
        largest mass-weighted component real and positive.
    dof_names : tuple of str
        Joint name of each dof.
    element_names, element_parameters : tuple of str
        Elastic elements (joint springs, servos, tendons) and the calib
        parameter each one changes (compliant joints: their parameter;
        servos: ``theta0<i>``).
    strain_fraction : array, shape (n_elements, n)
        Share of each element in the modal strain energy ``k |row . phi|^2``.
    kinetic_fraction : array, shape (nv, n)
        Share of each dof in the modal kinetic energy ``Re(conj(phi_j) (M phi)_j)``.
    site_names : tuple of str
    site_shapes : array, shape (n_sites, 3, n), complex
        Translation of each site in the world frame per unit modal coordinate [m].
    method : str
        ``"transitionFD"`` (discrete poles, ``log(z) / dt``) or ``"mck"``.
    """

    freq_hz: np.ndarray
    damping_ratio: np.ndarray
    poles: np.ndarray
    shapes: np.ndarray
    dof_names: tuple[str, ...]
    element_names: tuple[str, ...]
    element_parameters: tuple[str, ...]
    strain_fraction: np.ndarray
    kinetic_fraction: np.ndarray
    site_names: tuple[str, ...]
    site_shapes: np.ndarray
    method: str

    def dominant(self, i: int) -> str:
        """Name of the element with the largest share of mode ``i``'s strain energy."""
        return self.element_names[int(np.argmax(self.strain_fraction[:, i]))]

    def fraction(self, element: str, i: int) -> float:
        """Share of ``element`` in the strain energy of mode ``i``."""
        return float(self.strain_fraction[self.element_names.index(element), i])

    def table(self, n: int | None = None, top: int = 3) -> str:
        """Plain-text table: frequency, damping, the ``top`` elements by strain energy."""
        n = len(self.freq_hz) if n is None else min(n, len(self.freq_hz))
        lines = ["mode  f [Hz]  zeta [%]  strain energy"]
        for i in range(n):
            order = np.argsort(self.strain_fraction[:, i])[::-1][:top]
            parts = ", ".join(
                f"{self.element_names[e]} ({self.element_parameters[e] or '-'}) "
                f"{100 * self.strain_fraction[e, i]:.0f} %"
                for e in order
            )
            lines.append(
                f"{i + 1:4d} {self.freq_hz[i]:7.2f} {100 * self.damping_ratio[i]:8.2f}  {parts}"
            )
        return "\n".join(lines)


def _first_order_modes(M, C, K):
    """Eigenpairs of ``[[0, I], [-M^-1 K, -M^-1 C]]``: poles (upper half plane) and shapes."""
    nv = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((nv, nv)), np.eye(nv)], [-Minv @ K, -Minv @ C]])
    s, X = np.linalg.eig(A)
    return s, X[:nv]


def modes(
    source: LinearModel | mujoco.MjModel,
    *,
    qpos: np.ndarray | None = None,
    ctrl: np.ndarray | None = None,
    sites: Sequence[str] = (),
    eps: float = 1e-6,
) -> Modes:
    """Natural frequencies, damping ratios and mode shapes.

    Parameters
    ----------
    source : LinearModel or mujoco.MjModel
        A :class:`LinearModel`: the poles of the discrete model, ``s = log(z) / dt``
        (what the simulation does, integrator included). An ``MjModel``: the
        continuous model of :func:`mck` about ``qpos``, ``ctrl`` (default the
        keyframe ``"equilibrium"``).
    sites : sequence of str
        Sites whose translational mode shapes are wanted (``mj_jacSite``).
    eps : float
        Finite-difference step of the gravity stiffness (``MjModel`` source).

    Returns
    -------
    Modes
        Oscillatory modes only (real poles, and for the discrete model
        negative real ``z``, are left out).
    """
    if isinstance(source, LinearModel):
        mj_model, qpos, ctrl = source.mj_model, source.qpos, source.ctrl
        z, X = np.linalg.eig(source.A)
        s = np.log(z.astype(complex)) / source.dt
        shapes = X[: mj_model.nv]
        method = "transitionFD"
    else:
        mj_model = source
        if qpos is None or ctrl is None:
            kq, kc = _keyframe(mj_model)
            qpos = kq if qpos is None else qpos
            ctrl = kc if ctrl is None else ctrl
        M, C, K = mck(mj_model, qpos, ctrl, eps=eps)
        s, shapes = _first_order_modes(M, C, K)
        method = "mck"
    keep = s.imag > 1e-9 * np.abs(s)
    if method == "transitionFD":  # a negative real z is no oscillation: it sits at Nyquist
        keep &= s.imag < (1 - 1e-9) * np.pi / source.dt
    s, shapes = s[keep], shapes[:, keep]
    order = np.argsort(np.abs(s))
    s, shapes = s[order], shapes[:, order]

    d = mujoco.MjData(mj_model)
    d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, 0.0, ctrl
    mujoco.mj_forward(mj_model, d)
    M = np.zeros((mj_model.nv, mj_model.nv))
    mujoco.mj_fullM(mj_model, d, M)
    # normalize: phi^H M phi = 1, largest mass-weighted component real positive
    mass = np.real(np.einsum("in,ij,jn->n", shapes.conj(), M, shapes))
    shapes = shapes / np.sqrt(mass)
    big = np.argmax(np.abs(shapes) * np.sqrt(np.diag(M))[:, None], axis=0)
    phase = shapes[big, np.arange(shapes.shape[1])]
    shapes = shapes * (np.abs(phase) / phase)

    elements = _elements(mj_model, d)
    rows = np.array([e[2] for e in elements]).reshape(len(elements), mj_model.nv)
    k = np.array([e[3] for e in elements])
    strain = k[:, None] * np.abs(rows @ shapes) ** 2
    strain /= np.maximum(strain.sum(axis=0, keepdims=True), 1e-300)
    kinetic = np.real(shapes.conj() * (M @ shapes))
    kinetic /= kinetic.sum(axis=0, keepdims=True)

    site_shapes = np.zeros((len(sites), 3, shapes.shape[1]), dtype=complex)
    jacp = np.zeros((3, mj_model.nv))
    for i, name in enumerate(sites):
        sid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, name)
        if sid < 0:
            raise ValueError(f"model has no site {name!r}")
        mujoco.mj_jacSite(mj_model, d, jacp, None, sid)
        site_shapes[i] = jacp @ shapes
    dof_names = tuple(
        mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, mj_model.dof_jntid[i]) or ""
        for i in range(mj_model.nv)
    )
    return Modes(
        freq_hz=np.abs(s) / (2 * np.pi),
        damping_ratio=-s.real / np.abs(s),
        poles=s,
        shapes=shapes,
        dof_names=dof_names,
        element_names=tuple(e[0] for e in elements),
        element_parameters=tuple(e[1] for e in elements),
        strain_fraction=strain,
        kinetic_fraction=kinetic,
        site_names=tuple(sites),
        site_shapes=site_shapes,
        method=method,
    )


# -- FRFs -----------------------------------------------------------------------------------------


def exact_frf(
    lin: LinearModel,
    freq_hz: np.ndarray,
    input_index: int,
    output_indices: Sequence[int],
    *,
    method: str = "control",
) -> np.ndarray:
    """Exact FRF of the discrete linear model, ``C (zI - A)^-1 B + D`` at ``z = exp(j 2 pi f dt)``.

    Parameters
    ----------
    lin : LinearModel
    freq_hz : array, shape (n_freq,)
        Frequencies [Hz] (any order), below the Nyquist frequency ``1 / (2 dt)``.
    input_index : int
        Column of ``B`` (actuator).
    output_indices : sequence of int
        Rows of ``C``.
    method : {"control", "direct"}
        python-control (``control.ss`` and ``control.frequency_response``) or
        one linear solve per frequency.

    Returns
    -------
    array, shape (len(output_indices), n_freq), complex
        Output units per input unit (e.g. m/N for a position sensor and a force input).
    """
    f = np.atleast_1d(np.asarray(freq_hz, dtype=float))
    rows = np.asarray(output_indices, dtype=int)
    B = lin.B[:, [input_index]]
    C = lin.C[rows]
    D = lin.D[rows][:, [input_index]]
    if method == "control":
        import control  # lazily: only FRFs need python-control

        order = np.argsort(f)  # frequency_response sorts its frequencies
        sys = control.ss(lin.A, B, C, D, lin.dt)
        resp = control.frequency_response(sys, 2 * np.pi * f[order], squeeze=False)
        H = np.empty((len(rows), len(f)), dtype=complex)
        H[:, order] = np.asarray(resp.complex)[:, 0, :]
        return H
    if method != "direct":
        raise ValueError(f"method: expected 'control' or 'direct', got {method!r}")
    n = lin.A.shape[0]
    H = np.empty((len(rows), len(f)), dtype=complex)
    for k, fk in enumerate(f):
        z = np.exp(2j * np.pi * fk * lin.dt)
        x = np.linalg.solve(z * np.eye(n) - lin.A, B[:, 0])
        H[:, k] = C @ x + D[:, 0]
    return H


# -- tuning ---------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TuningResult:
    """Output of :func:`tune_to_table_3_1`.

    Attributes
    ----------
    compliance : tuple of CompliantJoint
        Tuned stiffness and derived damping, 4 significant digits.
    freq_hz : array, shape (n,)
        Undamped natural frequencies of the tuned model (servos on, at the
        undeflected posture) [Hz], lowest first.
    target_hz : array, shape (12,)
    dominance : array, shape (2,)
        Strain-energy share of the quill's lateral joint in mode 11 and of its
        longitudinal joint in mode 12.
    sag : float
        Largest gravity sag of the model's sites (linear, servos holding) [m].
    cost : float
        Final least-squares cost (frequency errors in units of 1 %).
    success : bool
        Every frequency within ``tolerance`` and every soft constraint met
        within 2 % (sag: 5 %).
    message : str
    nfev : int
        Residual evaluations over all starts.
    seconds : float
    """

    compliance: tuple[CompliantJoint, ...]
    freq_hz: np.ndarray
    target_hz: np.ndarray
    dominance: np.ndarray
    sag: float
    cost: float
    success: bool
    message: str
    nfev: int
    seconds: float


def _round(x: float, digits: int = 4) -> float:
    return float(f"{x:.{digits - 1}e}")


def _modal_strain_damping(mj_model, M, Kb, elements, dof, comp, k_comp, design, n_modes):
    """Joint dampers that give each mode the strain-weighted mean of its joints' design ratios.

    Modal strain energy method, inverted: with mass-normalized undamped modes
    ``phi_i``, ``zeta_i = phi_i^T C phi_i / (2 omega_i)``; the target of mode
    ``i`` is ``sum_j E_ij zeta_j / sum_j E_ij`` over the compliant joints ``j``
    (``E`` strain shares, ``zeta_j`` design ratios). The servos' own damping
    counts as given. Bounded linear least squares, in units of 0.01 % of
    damping ratio, on the first ``n_modes`` modes, plus a weak pull (weight
    0.1 per relative unit) towards stiffness-proportional dampers
    ``c0_j = 2 zeta_j k_j / omega_j`` (``omega_j``: frequency of the mode
    holding the largest share of joint ``j``'s strain energy), each damper
    kept within ``[0.3, 3] c0_j`` (no joint without damping).
    """
    from scipy.optimize import lsq_linear

    k = np.array([e[3] for e in elements])
    k[comp] = k_comp
    c_other = np.array([e[4] for e in elements])
    c_other[comp] = 0.0
    K = Kb.copy()
    K[dof, dof] += k
    w2, V = scipy.linalg.eigh(K, M)
    omega = np.sqrt(np.abs(w2))
    strain = k[:, None] * V[dof] ** 2
    strain /= strain.sum(axis=0, keepdims=True)
    zeta_design = np.array([j.damping_ratio for j in design])
    share = strain[comp, :n_modes]
    target = (zeta_design @ share) / share.sum(axis=0)
    given = (c_other @ V[dof, :n_modes] ** 2) / (2 * omega[:n_modes])
    A = (V[dof[comp], :n_modes] ** 2 / (2 * omega[:n_modes])).T
    c0 = 2 * zeta_design * k_comp / omega[np.argmax(strain[comp], axis=1)]
    lhs = np.vstack([A / 1e-4, 0.1 * np.diag(1 / c0)])
    rhs = np.concatenate([(target - given) / 1e-4, 0.1 * np.ones(len(comp))])
    return lsq_linear(lhs, rhs, bounds=(0.3 * c0, 3.0 * c0)).x


def tune_to_table_3_1(
    model: RobotModel | None = None,
    *,
    design: tuple[JointDesign, ...] = A4_VIBRATION_DESIGN,
    servo: ServoSettings = ServoSettings(),
    theta: np.ndarray | None = None,
    target_hz: Sequence[float] = TABLE_3_1_HZ,
    max_sag: float = 1.0e-3,
    min_next_hz: float = 100.0,
    min_dominance: float = 0.6,
    tolerance: float = 0.05,
    bound_factor: float = 10.0,
    n_starts: int = 12,
    rng: np.random.Generator | None = None,
) -> TuningResult:
    """Tune the compliant joints' stiffness so that the modes match Table 3.1.

    Least squares (``scipy.optimize.least_squares``, within
    ``bound_factor`` of the design values) on the log-stiffness of the
    joints with ``tuned=True``. Residuals, all in units of 1 % (the
    constraints are soft):

    - ``log(f_i / target_i)`` for the first ``len(target_hz)`` undamped
      natural frequencies;
    - ``max(0, min_dominance - share)`` for the quill's lateral joint in the
      second-highest and its longitudinal joint in the highest target mode;
    - ``max(0, log(min_next_hz / f_next))`` for the next mode;
    - ``max(0, log(sag / max_sag))`` for the gravity sag of the model's sites
      (servos holding, linear).

    The modes are those of ``M`` (``mj_fullM``) and ``K`` (springs, servo
    gains, gravity stiffness) at ``theta`` with the compliant joints
    undeflected (the sag changes them by < 0.1 %). Starts: the design
    stiffnesses, then ``n_starts - 1`` log-normal perturbations (sigma 0.7)
    drawn from ``rng``; the lowest cost wins (the defaults reach the same
    optimum from 12 or 60 starts). With the defaults the sag and dominance
    constraints are active and the largest frequency error is 4 %.
    Damping: each of the target modes gets the strain-weighted mean of its
    joints' design damping ratios (modal strain energy method), the servos'
    damping included (see ``_modal_strain_damping``).

    Parameters
    ----------
    model : RobotModel, optional
        Default :func:`bench.robot.a4.a4_nominal`.
    design : tuple of JointDesign
    servo : ServoSettings
    theta : array, optional
        Default :func:`modal_posture`.
    target_hz : sequence of float
        Default Table 3.1 [Hz].
    max_sag : float
        [m].
    min_next_hz : float
        Lowest allowed frequency of the first mode above the targets [Hz].
    min_dominance : float
    tolerance : float
        Largest relative frequency error counted as success.
    bound_factor : float
        Each tuned stiffness stays within its design value divided or
        multiplied by this factor.
    n_starts : int
    rng : numpy.random.Generator, optional
        Default ``np.random.default_rng(0)``.
    """
    from scipy.optimize import least_squares

    t_start = time.perf_counter()
    model = a4_nominal() if model is None else model
    theta = modal_posture() if theta is None else np.asarray(theta, dtype=float)
    rng = np.random.default_rng(0) if rng is None else rng
    target = np.asarray(target_hz, dtype=float)
    nt = len(target)
    start = tuple(CompliantJoint(j.slot, j.kind, j.axis, j.stiffness) for j in design)
    mj_model = _base_spec(model, start, servo, (), ()).compile()
    d = mujoco.MjData(mj_model)
    qpos = qpos_from_theta(mj_model, theta)
    d.qpos[:] = qpos
    mujoco.mj_forward(mj_model, d)
    M = np.zeros((mj_model.nv, mj_model.nv))
    mujoco.mj_fullM(mj_model, d, M)
    Kb, _ = _bias_jacobians(mj_model, qpos, np.zeros(mj_model.nu), 1e-6)
    Kb = 0.5 * (Kb + Kb.T)
    gravity = -d.qfrc_bias.copy()
    elements = _elements(mj_model, d)
    names = [e[0] for e in elements]
    dof = np.array([int(np.argmax(np.abs(e[2]))) for e in elements])
    k_fixed = np.array([e[3] for e in elements])
    comp = np.array([names.index(j.name) for j in design])
    tuned = np.array([names.index(j.name) for j in design if j.tuned])
    lat, lon = names.index(QUILL_LATERAL), names.index(QUILL_LONGITUDINAL)
    cdof = dof[comp]
    jac = []
    for s in model.sites:
        jp = np.zeros((3, mj_model.nv))
        sid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, s.name)
        mujoco.mj_jacSite(mj_model, d, jp, None, sid)
        jac.append(jp)

    def analyse(x):
        k = k_fixed.copy()
        k[tuned] = np.exp(x)
        K = Kb.copy()
        K[dof, dof] += k
        w2, V = scipy.linalg.eigh(K, M)
        f = np.sqrt(np.abs(w2)) / (2 * np.pi)
        strain = k[:, None] * V[dof] ** 2
        strain /= strain.sum(axis=0, keepdims=True)
        dq = np.zeros(mj_model.nv)
        dq[cdof] = np.linalg.solve(K[np.ix_(cdof, cdof)], gravity[cdof])
        sag = max((np.linalg.norm(jp @ dq) for jp in jac), default=0.0)
        return f, strain, sag, k

    def residual(x):
        f, strain, sag, _ = analyse(x)
        dom = np.array([strain[lat, nt - 2], strain[lon, nt - 1]])
        constraints = [
            *np.maximum(0.0, min_dominance - dom),
            max(0.0, np.log(min_next_hz / f[nt])),
            max(0.0, np.log(sag / max_sag)),
        ]
        return np.concatenate([np.log(f[:nt] / target), constraints]) / 0.01

    x_design = np.log(k_fixed[tuned])
    lo, hi = x_design - np.log(bound_factor), x_design + np.log(bound_factor)
    best, nfev = None, 0
    for i in range(n_starts):
        x0 = x_design if i == 0 else x_design + rng.normal(0.0, 0.7, len(tuned))
        x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        sol = least_squares(residual, x0, bounds=(lo, hi), method="trf", max_nfev=400)
        nfev += sol.nfev
        if best is None or sol.cost < best.cost:
            best = sol
    f, strain, sag, k = analyse(best.x)
    k_comp = np.array([_round(k[e]) for e in comp])
    c_comp = _modal_strain_damping(mj_model, M, Kb, elements, dof, comp, k_comp, design, nt)
    tuned_joints = tuple(
        CompliantJoint(j.slot, j.kind, j.axis, float(kj), _round(cj))
        for j, kj, cj in zip(design, k_comp, c_comp, strict=True)
    )
    dominance = np.array([strain[lat, nt - 2], strain[lon, nt - 1]])
    err = np.max(np.abs(f[:nt] / target - 1))
    met = {
        f"frequencies within {100 * tolerance:g} %": err <= tolerance,
        "quill dominance": bool(np.all(dominance >= min_dominance - 0.02)),
        f"next mode above {min_next_hz:g} Hz": bool(f[nt] >= 0.98 * min_next_hz),
        f"sag below {1e3 * max_sag:g} mm": bool(sag <= 1.05 * max_sag),
    }
    success = all(met.values())
    failed = [k for k, v in met.items() if not v]
    message = f"largest frequency error {100 * err:.2f} %; " + (
        "all targets met" if success else "not met: " + ", ".join(failed)
    )
    return TuningResult(
        tuned_joints,
        f,
        target,
        dominance,
        float(sag),
        float(best.cost),
        success,
        message,
        int(nfev),
        time.perf_counter() - t_start,
    )
