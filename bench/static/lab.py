"""The virtual static lab: a MuJoCo A4 with known geometry, servos, warm-up, compliance, a CMA.

Every instrument and effect models what the thesis reports (section
2.3.5), with the thesis' figures as defaults and a ``np.random.Generator``
passed in for every draw:

- CMA (:class:`CMA`): three linear orthogonal axes; its frame is the world
  frame of the calibration; moving its zero (run II) shifts every reading;
  each ball centre is found by probing with a contact bar in the three
  coordinate directions, with a repeatability of 0.001 in per axis;
- encoders (:class:`Servo`): 500 pulses/rev through 100:1 gearing, so the
  controller commands and reads whole counts (50,000 per link revolution);
  the true zero offsets and slopes are those of the truth model;
- servo-held joints with backlash after the encoder: the link sits at the
  commanded count plus a holding jitter and, with a random approach, plus or
  minus half the lost motion; defaults give +/- 0.002 in (one-way approach)
  and +/- 0.008 in (random approach) at the end effector;
- warm-up (:class:`WarmUp`): links grow and encoder zeros drift with a
  first-order time constant from a cold start (about +/- 0.010 in at the end
  effector when fully warm); zeroing re-references the encoders;
- compliance (:mod:`bench.robot.compliance`): stiff joints that deflect under
  gravity and an external load, solved as a static equilibrium
  (:mod:`bench.robot.statics`); a 5 lb horizontal force at the end effector moves
  it by a few thousandths of an inch.

The robot's controller commands postures with its own (nominal) model, as a
real controller does; the recorded readings are the counts it commanded.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

from bench.robot.compliance import (
    A4_COMPLIANCE,
    CompliantJoint,
    add_compliance,
    compliant_dofs,
)
from bench.robot.mjcf import build_spec, joint_qpos_addresses
from bench.robot.statics import static_equilibrium
from calib.kinematics.model import RobotModel
from calib.static.measurements import MeasurementSet
from calib.units import INCH, LBF

__all__ = ["CMA", "LBF", "Load", "Servo", "StaticLab", "WarmUp", "a4_lab"]


@dataclass(frozen=True)
class CMA:
    """Coordinate measuring apparatus.

    Attributes
    ----------
    noise : float
        Repeatability, standard deviation per axis of a ball-centre reading [m]
        (thesis: +/- 0.001 in).
    zero_shift : array, shape (3,)
        Where the CMA's zero has been moved to, in the original CMA frame [m];
        readings are ``p - zero_shift`` (run II).
    """

    noise: float = 0.001 * INCH
    zero_shift: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def read(self, p_world: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Ball centres [m] as the CMA reports them, shape like ``p_world`` (N, 3)."""
        p = np.asarray(p_world, dtype=float)
        return p - self.zero_shift + self.noise * rng.standard_normal(p.shape)


@dataclass(frozen=True)
class Servo:
    """Servo holding of the joints at commanded encoder counts.

    Attributes
    ----------
    jitter : array, shape (n,)
        Standard deviation of the holding error per joint [rad] or [m].
    backlash : array, shape (n,)
        Lost motion between encoder and link, full width [rad] or [m].
    approach : {"one-way", "random"}
        One-way approach always takes up the lost motion on the same side.
    """

    jitter: np.ndarray = field(default_factory=lambda: np.array([1.3e-4, 1.3e-4, 1e-5, 1.3e-4]))
    backlash: np.ndarray = field(default_factory=lambda: np.array([1.1e-3, 1.1e-3, 3e-5, 1.1e-3]))
    approach: str = "one-way"

    def __post_init__(self) -> None:
        if self.approach not in ("one-way", "random"):
            raise ValueError(f"servo approach: 'one-way' or 'random', got {self.approach!r}")

    def offsets(
        self, rng: np.random.Generator, n_postures: int, *, jitter: bool = True
    ) -> np.ndarray:
        """Link position minus commanded position, shape (n_postures, n)."""
        jit = self.jitter * rng.standard_normal((n_postures, len(self.jitter)))
        if not jitter:
            jit = np.zeros_like(jit)
        if self.approach == "one-way":
            side = np.ones((n_postures, len(self.backlash)))
        else:
            side = rng.choice([-1.0, 1.0], size=(n_postures, len(self.backlash)))
        return jit + 0.5 * self.backlash * side


@dataclass(frozen=True)
class WarmUp:
    """Thermal growth of the links and drift of the encoder zeros from a cold start.

    Attributes
    ----------
    time_constant_s : float
    growth : float
        Relative growth of the arm lengths (slots 2 .. n) when fully warm.
    zero_drift : array, shape (n,)
        Drift of each encoder zero when fully warm [rad] or [m].
    """

    time_constant_s: float = 2400.0
    growth: float = 3.7e-4
    zero_drift: np.ndarray = field(default_factory=lambda: np.array([5e-4, -5e-4, 1e-5, 6e-4]))

    def fraction(self, t_s: float) -> float:
        return float(1.0 - np.exp(-max(t_s, 0.0) / self.time_constant_s))


@dataclass(frozen=True)
class Load:
    """A constant external force at a point of the end-effector frame.

    Attributes
    ----------
    force : array, shape (3,)
        [N] in the world frame (thesis run IV: 5 lb horizontal).
    point : array, shape (3,)
        Point of application in the end-effector frame [m].
    """

    force: np.ndarray
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))


WARM = 6 * 3600.0  # s: "after warm-up"


@dataclass(frozen=True, eq=False)
class StaticLab:
    """A virtual A4 and its instruments.

    Attributes
    ----------
    truth : RobotModel
        True geometry (cold) and transducers.
    controller : RobotModel
        The model the robot controller uses to command postures (nominal).
    cma, servo, warmup : instruments and effects (``warmup=None``: none)
    compliance : tuple of CompliantJoint
        Empty for a rigid robot.
    gravity : bool
    """

    truth: RobotModel
    controller: RobotModel
    cma: CMA = field(default_factory=CMA)
    servo: Servo | None = field(default_factory=Servo)
    warmup: WarmUp | None = field(default_factory=WarmUp)
    compliance: tuple[CompliantJoint, ...] = A4_COMPLIANCE
    gravity: bool = True

    # -- the robot's state ---------------------------------------------------------
    def effective_truth(self, *, t_meas: float = WARM, t_zero: float = WARM) -> RobotModel:
        """True rigid parameters at measurement time ``t_meas`` after zeroing at ``t_zero``.

        Arm lengths (slots 2 .. n) grow with the warm-up; the encoder zeros
        read ``theta0 + drift(t_meas) - drift(t_zero)`` because zeroing
        re-references them.
        """
        m = self.truth
        if self.warmup is None:
            return m
        w = self.warmup
        shape = m.shape.copy()
        shape[1 : m.n_joints, :3] *= 1.0 + w.growth * w.fraction(t_meas)
        drift = w.zero_drift * (w.fraction(t_meas) - w.fraction(t_zero))
        return replace(m, shape=shape, theta0=m.theta0 + drift)

    def mujoco_model(self, rigid: RobotModel) -> mujoco.MjModel:
        """The MuJoCo model of a rigid parameter set with this lab's compliance."""
        spec = build_spec(rigid)
        if self.compliance:
            add_compliance(spec, self.compliance)
        if not self.gravity:
            spec.option.gravity = [0.0, 0.0, 0.0]
        return spec.compile()

    def command(self, theta: np.ndarray) -> np.ndarray:
        """Encoder counts the controller commands for joint variables (its own model)."""
        return np.round(self.controller.readings_for(np.atleast_2d(theta)))

    # -- measuring -----------------------------------------------------------------
    def measure(
        self,
        theta_cmd: np.ndarray,
        rng: np.random.Generator,
        *,
        t_meas: float = WARM,
        t_zero: float = WARM,
        load: Load | None = None,
        approach: str | None = None,
        sites: tuple[str, ...] | None = None,
        labels: list[str] | None = None,
        noise: bool = True,
    ) -> MeasurementSet:
        """Drive to each commanded posture and measure the balls with the CMA.

        Parameters
        ----------
        theta_cmd : array, shape (N, n)
            Postures requested from the controller [rad, m].
        rng : numpy.random.Generator
        t_meas, t_zero : float
            Time since the cold start of the measurement and of the last
            zeroing [s] (default: both after warm-up).
        load : Load, optional
        approach : {"one-way", "random"}, optional
            Overrides the servo's approach.
        noise : bool
            ``False`` gives the exact positions (no servo jitter, no CMA noise;
            backlash stays): the "expected effect" of docs/design.md.
        """
        return self.measure_counts(
            self.command(theta_cmd),
            rng,
            t_meas=t_meas,
            t_zero=t_zero,
            load=load,
            approach=approach,
            sites=sites,
            labels=labels,
            noise=noise,
        )

    def measure_counts(
        self,
        V: np.ndarray,
        rng: np.random.Generator,
        *,
        t_meas: float = WARM,
        t_zero: float = WARM,
        load: Load | None = None,
        approach: str | None = None,
        sites: tuple[str, ...] | None = None,
        labels: list[str] | None = None,
        noise: bool = True,
    ) -> MeasurementSet:
        """As :meth:`measure`, for postures given as commanded encoder counts ``V`` (N, n)."""
        V = np.atleast_2d(np.asarray(V, dtype=float))
        rigid = self.effective_truth(t_meas=t_meas, t_zero=t_zero)
        p_world = self.site_positions(
            rigid, V, rng, load=load, approach=approach, sites=sites, noise=noise
        )
        names = sites or tuple(s.name for s in rigid.sites)
        N, k = len(V), len(names)
        pos = p_world.reshape(N * k, 3)
        pos = self.cma.read(pos, rng) if noise else pos - self.cma.zero_shift
        labels = labels or [str(i + 1) for i in range(N)]
        return MeasurementSet(
            tuple(lab for lab in labels for _ in range(k)),
            tuple(names) * N,
            np.repeat(V, k, axis=0),
            pos,
        )

    def site_positions(
        self,
        rigid: RobotModel,
        V: np.ndarray,
        rng: np.random.Generator,
        *,
        load: Load | None = None,
        approach: str | None = None,
        sites: tuple[str, ...] | None = None,
        noise: bool = True,
    ) -> np.ndarray:
        """World positions of the sites at encoder counts ``V``, shape (N, k, 3) [m]."""
        names = sites or tuple(s.name for s in rigid.sites)
        theta = rigid.joint_values(np.atleast_2d(V))
        if self.servo is not None:
            servo = self.servo if approach is None else replace(self.servo, approach=approach)
            theta = theta + servo.offsets(rng, len(theta), jitter=noise)
        m = self.mujoco_model(rigid)
        d = mujoco.MjData(m)
        adr = joint_qpos_addresses(m, rigid.n_joints)
        dofs = compliant_dofs(m, self.compliance) if self.compliance else np.zeros(0, int)
        sid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in names]
        ee = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "ee")
        out = np.empty((len(theta), len(names), 3))
        for q, th in enumerate(theta):
            qpos = m.qpos0.copy()
            qpos[adr] = th
            if len(dofs):
                pb = (np.asarray(load.point, float), ee) if load is not None else None
                eq = static_equilibrium(
                    m, d, qpos, dofs, force=None if load is None else load.force, point_body=pb
                )
                d.qpos[:] = eq.qpos
            else:
                d.qpos[:] = qpos
            mujoco.mj_kinematics(m, d)
            out[q] = d.site_xpos[sid]
        return out


def a4_lab(truth: RobotModel, controller: RobotModel, **changes) -> StaticLab:
    """The A4 lab with the thesis' instrument figures; keyword arguments override fields."""
    return StaticLab(truth=truth, controller=controller, **changes)
