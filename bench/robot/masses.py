"""The calib model's static tables from MuJoCo: body masses and the lab's compliance truth.

calib never reads MJCF; these functions turn a compiled MuJoCo model into
the mass table of :class:`calib.kinematics.model.RobotModel` (body ``link<i>``
is slot ``i``, body ``ee`` slot ``n + 1``: docs/design.md, "Kinematic
convention"), and the lab's compliant joints into the compliance terms they
are (docs/compliance.md): joint ``c<i>_hinge_z`` of stiffness ``k`` is
``C_alpha<i> = 1 / k``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import replace

import mujoco
import numpy as np

from bench.robot.compliance import CompliantJoint
from bench.robot.mjcf import A4_MJCF, load_spec
from calib.kinematics.model import BodyMass, ComplianceTerm, RobotModel
from calib.kinematics.numbering import compliance_name

__all__ = [
    "a4_mass_table",
    "compliance_truth",
    "mass_table",
    "with_compliance",
    "with_true_compliance",
]


def mass_table(mj_model: mujoco.MjModel, n: int) -> tuple[BodyMass, ...]:
    """Mass and centre of mass of bodies ``link1 .. link<n>`` and ``ee`` as slots 1..n+1.

    Parameters
    ----------
    mj_model : mujoco.MjModel
        A compiled robot of :mod:`bench.robot.mjcf` (its body frames are calib's
        slot frames).
    n : int
        Number of joints.

    Returns
    -------
    tuple of BodyMass
        ``body_mass`` [kg] and ``body_ipos`` (centre of mass in the body frame) [m].
    """
    out = []
    for slot in range(1, n + 2):
        name = "ee" if slot == n + 1 else f"link{slot}"
        bid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_BODY, name)
        if bid < 0:
            raise ValueError(f"mass table: no body {name!r} in the MuJoCo model")
        out.append(
            BodyMass(slot, float(mj_model.body_mass[bid]), np.array(mj_model.body_ipos[bid]))
        )
    return tuple(out)


def a4_mass_table() -> tuple[BodyMass, ...]:
    """The mass table of the A4's MJCF (``bench/robot/models/a4.xml``), read by MuJoCo.

    Returns
    -------
    tuple of BodyMass
        Slots 1..5 [kg, m].
    """
    return mass_table(load_spec(A4_MJCF).compile(), 4)


def compliance_truth(joints: Iterable[CompliantJoint]) -> dict[str, float]:
    """The true compliance ``C = 1 / k`` of each lab joint, by calib parameter name.

    Parameters
    ----------
    joints : iterable of CompliantJoint
        The lab's compliant joints.

    Returns
    -------
    dict of str to float
        ``{"C_alpha1": 1 / k, ...}`` [rad/(N m)] or [m/N].
    """
    return {compliance_name(cj.parameter): 1.0 / cj.stiffness for cj in joints}


def with_compliance(
    model: RobotModel, parameters: Iterable[str], masses: tuple[BodyMass, ...] | None = None
) -> RobotModel:
    """``model`` with compliance terms (value 0) on ``parameters`` and a mass table.

    Parameters
    ----------
    model : RobotModel
        A rigid model.
    parameters : iterable of str
        Shape or ``theta0`` names whose compliance is to be estimated.
    masses : tuple of BodyMass, optional
        Default :func:`a4_mass_table`.

    Returns
    -------
    RobotModel
    """
    table = a4_mass_table() if masses is None else masses
    terms = tuple(ComplianceTerm(p) for p in parameters)
    return replace(model, masses=table, compliance=terms)


def with_true_compliance(
    model: RobotModel, joints: Iterable[CompliantJoint], masses: tuple[BodyMass, ...] | None = None
) -> RobotModel:
    """``model`` with the lab joints' compliance as terms at their true values.

    The lab's static model of its own robot (what no user has): the true
    geometry with ``C = 1 / k`` of every compliant joint (:func:`compliance_truth`).

    Parameters
    ----------
    model : RobotModel
        The lab's true rigid geometry.
    joints : iterable of CompliantJoint
        The lab's compliant joints.
    masses : tuple of BodyMass, optional
        Default :func:`a4_mass_table`.

    Returns
    -------
    RobotModel
    """
    C = compliance_truth(joints)
    out = with_compliance(model, [n[2:] for n in C], masses)  # "C_alpha1" -> "alpha1"
    v = out.vector().copy()
    for name, value in C.items():
        v[out.parameter(name).index] = value
    return out.with_vector(v)
