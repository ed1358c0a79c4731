"""The robots a study can calibrate: what a task needs to know of one, for any arm.

A study task never names the A4: it asks :func:`robot_setup` for a
:class:`RobotSetup` (nominal model, joint travel, an optional reference plan,
the spread of the truth about the nominal, the servo of the MuJoCo lab and
its compliance) and works from that alone. The A4 is built in; any robot
given as a ``calbench-model/1`` file with its joint travel in the study's
``[robots.NAME]`` table (an imported URDF or DH table written out as a model
file, issue 10) slots in the same way, with a rigid MuJoCo chain built from
its model (:func:`bench.robot.mjcf.build_spec`), no servo holding error and
no compliance unless registered with :func:`register_robot`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache

import numpy as np

from bench.study.spec import RobotFile
from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel

__all__ = ["RobotSetup", "register_robot", "robot_setup"]


@dataclass(frozen=True, eq=False)
class RobotSetup:
    """Everything a study task needs of a robot.

    Attributes
    ----------
    name : str
    nominal : RobotModel
        Initial estimates and the controller's model [SI].
    limits : array, shape (n_joints, 2)
        Travel of each joint variable [rad] or [m].
    reference_plan : array, shape (N, n_joints), optional
        The robot's hand-chosen plan (the A4: thesis Appendix B) [rad, m].
    perturbation : PerturbationSizes, optional
        Spread of the truth about the nominal (default
        :class:`bench.static.synthetic.PerturbationSizes`).
    servo : Servo, optional
        Servo holding of the MuJoCo lab (None: joints exactly at the command).
    compliance : tuple
        Compliant joints of the MuJoCo lab (:mod:`bench.robot.compliance`).
    """

    name: str
    nominal: RobotModel
    limits: np.ndarray
    reference_plan: np.ndarray | None = None
    perturbation: object | None = None
    servo: object | None = None
    compliance: tuple = field(default=())


_REGISTRY: dict[str, Callable[[], RobotSetup]] = {}


def register_robot(name: str, factory: Callable[[], RobotSetup]) -> None:
    """Make a robot available to studies by name (``robot = "NAME"``).

    Parameters
    ----------
    name : str
    factory : callable
        Returns the :class:`RobotSetup`; called once per process.
    """
    _REGISTRY[name] = factory
    if "_cached" in globals():
        _cached.cache_clear()


def _a4() -> RobotSetup:
    from bench.robot.a4 import a4_nominal
    from bench.robot.compliance import A4_STATIC_COMPLIANCE
    from bench.static.lab import Servo
    from bench.static.plans import a4_limits, thesis_plan

    return RobotSetup(
        "a4",
        a4_nominal(),
        a4_limits(),
        reference_plan=thesis_plan(),
        servo=Servo(),
        compliance=A4_STATIC_COMPLIANCE,
    )


register_robot("a4", _a4)


def _from_file(rf: RobotFile) -> RobotSetup:
    from calib.io import read_measurements, read_model
    from calib.units import ANGLE_UNITS, LENGTH_UNITS

    model = read_model(rf.model)
    if len(rf.limits) != model.n_joints:
        raise CalibInputError(
            f"robots.{rf.name}.limits: expected {model.n_joints} joints (as {rf.model}), "
            f"got {len(rf.limits)}"
        )
    length = LENGTH_UNITS[model.length_unit]
    angle = ANGLE_UNITS[model.angle_unit]
    f = np.array([angle if j == "R" else length for j in model.joints])
    limits = np.asarray(rf.limits, dtype=float) * f[:, None]
    plan = None
    if rf.plan is not None:
        _labels, _index, V = read_measurements(rf.plan, model).postures()
        plan = model.joint_values(V)
    return RobotSetup(rf.name, model, limits, reference_plan=plan)


@cache
def _cached(name: str, rf: RobotFile | None) -> RobotSetup:
    if rf is not None:
        return _from_file(rf)
    if name not in _REGISTRY:
        raise CalibInputError(
            f"robot {name!r}: expected one of {', '.join(sorted(_REGISTRY))} or a "
            f"[robots.{name}] table in the study file"
        )
    return _REGISTRY[name]()


def robot_setup(name: str, robots: dict[str, RobotFile] | None = None) -> RobotSetup:
    """The setup of a robot by name (cached per process).

    Parameters
    ----------
    name : str
        ``"a4"``, a registered name, or a key of ``robots``.
    robots : dict of str to RobotFile, optional
        The study's ``[robots.NAME]`` tables.

    Returns
    -------
    RobotSetup
    """
    rf = (robots or {}).get(name)
    return _cached(name, rf)
