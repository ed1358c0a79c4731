"""Structural compliance as stiff joints that are small changes of kinematic parameters.

docs/design.md: "compliance represented as stiff, damped joints that are
themselves small changes of named kinematic parameters". A compliant joint
sits in the body of slot ``i``, after the shape transform ``S_i`` and before
the joint ``J_i``, so that its coordinate ``q`` turns ``S_i`` into
``S_i C(q)``. For the A4's slots (no nominal rotation in slots 1-4) that is,
to first order:

============  ======  =================================================
joint         axis    kinematic parameter it changes
============  ======  =================================================
slide         x/y/z   ``a_i`` / ``b_i`` / ``c_i``
hinge         z       ``alpha_i`` (the same as ``theta0_i`` on a revolute
                      joint: windup of the joint's drive)
hinge         y / x   ``beta_i`` / ``gamma_i`` (tilts: bending and
                      bearing compliance)
============  ======  =================================================

The joint's ``parameter`` records the name; the true parameter vibration
(or static deflection) is then a coordinate of the MuJoCo model.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import mujoco
import numpy as np

from calib.kinematics.transforms import euler_zyx_from_matrix, rot_x, rot_y

__all__ = [
    "A4_COMPLIANCE",
    "A4_STATIC_COMPLIANCE",
    "CompliantJoint",
    "add_compliance",
    "compliant_dofs",
    "parameter_of_joint",
]

_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
_PARAM = {
    ("slide", "x"): "a",
    ("slide", "y"): "b",
    ("slide", "z"): "c",
    ("hinge", "z"): "alpha",
    ("hinge", "y"): "beta",
    ("hinge", "x"): "gamma",
}


_NAME = re.compile(r"^c(\d+)_(hinge|slide)_([xyz])$")


def parameter_of_joint(name: str) -> str | None:
    """The parameter a compliant joint named ``c<slot>_<kind>_<axis>`` changes.

    Parameters
    ----------
    name : str
        MuJoCo joint name.

    Returns
    -------
    str or None
        The calib parameter name (``c1_hinge_z`` -> ``"alpha1"``), or None
        when ``name`` is no compliant joint's.
    """
    m = _NAME.match(name)
    return f"{_PARAM[(m[2], m[3])]}{m[1]}" if m else None


@dataclass(frozen=True)
class CompliantJoint:
    """One compliant degree of freedom.

    Attributes
    ----------
    slot : int
        Body slot ``i`` (1..n) whose shape transform it follows.
    kind : {"hinge", "slide"}
        Rotation or translation.
    axis : {"x", "y", "z"}
        Local axis of the frame after ``S_i``.
    stiffness : float
        [N m/rad] for a hinge, [N/m] for a slide.
    damping : float
        [N m s/rad] or [N s/m].
    """

    slot: int
    kind: str
    axis: str
    stiffness: float
    damping: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("hinge", "slide") or self.axis not in _AXES:
            raise ValueError(
                f"compliant joint: kind hinge/slide and axis x/y/z, got {self.kind!r} {self.axis!r}"
            )
        if not self.stiffness > 0 or self.damping < 0:
            raise ValueError("compliant joint: stiffness must be > 0 and damping >= 0")

    @property
    def name(self) -> str:
        """MuJoCo joint name ``c<slot>_<kind>_<axis>``."""
        return f"c{self.slot}_{self.kind}_{self.axis}"

    @property
    def parameter(self) -> str:
        """The kinematic parameter (calib name) this joint changes, to first order."""
        return f"{_PARAM[(self.kind, self.axis)]}{self.slot}"


#: The one compliant A4 of both labs (static: gravity sag, run IV's load; vibration:
#: modes, FRFs): output of the offline tuner ``tools/tune_a4_stiffness.py``
#: (docs/a4-model.md), stiffness [N/m] or [N m/rad], damping [N s/m] or [N m s/rad],
#: in the order of the tuner's design table. The parameter each joint changes is
#: ``CompliantJoint.parameter`` (``c1_hinge_z`` -> ``alpha1``).
A4_COMPLIANCE: tuple[CompliantJoint, ...] = (
    CompliantJoint(1, "slide", "x", 343000.0, 196.5),
    CompliantJoint(1, "slide", "y", 650400.0, 33.57),
    CompliantJoint(1, "hinge", "x", 10850.0, 0.6694),
    CompliantJoint(1, "hinge", "y", 19240.0, 12.14),
    CompliantJoint(1, "hinge", "z", 320300.0, 3.596),
    CompliantJoint(2, "slide", "x", 48660.0, 39.38),
    CompliantJoint(2, "slide", "y", 1811000.0, 261.7),
    CompliantJoint(2, "slide", "z", 13700000.0, 581.4),
    CompliantJoint(2, "hinge", "x", 47230.0, 0.2142),
    CompliantJoint(2, "hinge", "z", 14990.0, 1.494),
    CompliantJoint(3, "slide", "x", 79900.0, 5.87),
    CompliantJoint(3, "slide", "y", 28200.0, 7.62),
    CompliantJoint(3, "slide", "z", 187000.0, 9.518),
    CompliantJoint(3, "hinge", "x", 8919.0, 0.1055),
    CompliantJoint(3, "hinge", "y", 9569.0, 0.5167),
    CompliantJoint(4, "hinge", "z", 161.2, 0.02969),
)

#: The static lab's compliance: the same robot as the vibration lab's (one A4).
A4_STATIC_COMPLIANCE: tuple[CompliantJoint, ...] = A4_COMPLIANCE


def _axis_in_body(cj: CompliantJoint, body: mujoco.MjsBody) -> np.ndarray:
    """Axis in the body frame that makes the joint exactly a change of its parameter.

    The body frame is ``parent Trans(a, b, c) Rz(alpha) Ry(beta) Rx(gamma)``,
    and a joint listed before the body's own joint acts after all of it. So
    that its coordinate changes one shape parameter exactly, for any nominal
    rotation of the slot: translations along the parent's axes become
    ``(Rz Ry Rx)^T e``; ``alpha`` rotates about ``(Ry Rx)^T z``, ``beta``
    about ``Rx^T y``, ``gamma`` about ``x``.
    """
    flat = np.zeros(9)
    mujoco.mju_quat2Mat(flat, np.asarray(body.quat, dtype=float))
    R = flat.reshape(3, 3)
    _, beta, gamma = euler_zyx_from_matrix(R)
    e = np.array(_AXES[cj.axis])
    if cj.kind == "slide":
        return R.T @ e
    if cj.axis == "z":
        return (rot_y(beta) @ rot_x(gamma)).T @ e
    if cj.axis == "y":
        return rot_x(gamma).T @ e
    return e


def add_compliance(spec: mujoco.MjSpec, joints: tuple[CompliantJoint, ...]) -> mujoco.MjSpec:
    """Insert compliant joints before each body's own joint (edits ``spec`` in place).

    The body's main joint is re-created after the compliant ones so that the
    body frame is ``parent S_i C(q) J_i``. At ``q = 0`` every frame is
    unchanged, and keyframes keep their values (0 for the new coordinates).

    Parameters
    ----------
    spec : mujoco.MjSpec
        A robot of :func:`bench.robot.mjcf.build_spec` (bodies ``link<i>``);
        edited in place.
    joints : tuple of CompliantJoint
        The compliant joints, in the order they are inserted per body.

    Returns
    -------
    mujoco.MjSpec
        ``spec`` itself, edited.
    """
    before = spec.compile()
    names = [before.joint(j).name for j in range(before.njnt)]
    keys = [
        (k, dict(zip(names, np.array(k.qpos), strict=False)))
        for k in spec.keys
        if len(k.qpos) == before.nq
    ]
    by_slot: dict[int, list[CompliantJoint]] = {}
    for cj in joints:
        by_slot.setdefault(cj.slot, []).append(cj)
    for slot, items in sorted(by_slot.items()):
        body = spec.body(f"link{slot}")
        if body is None:
            raise ValueError(f"compliance: no body link{slot} in the spec")
        mains = list(body.joints)
        saved = [
            dict(
                name=j.name,
                type=j.type,
                axis=np.array(j.axis),
                pos=np.array(j.pos),
                range=np.array(j.range),
                limited=j.limited,
                ref=j.ref,
                armature=j.armature,
                damping=np.array(j.damping)[0],
                stiffness=np.array(j.stiffness)[0],
                frictionloss=j.frictionloss,
            )
            for j in mains
        ]
        for j in mains:
            spec.delete(j)
        for cj in items:
            jt = mujoco.mjtJoint
            kind = jt.mjJNT_HINGE if cj.kind == "hinge" else jt.mjJNT_SLIDE
            body.add_joint(
                name=cj.name,
                type=kind,
                axis=list(_axis_in_body(cj, body)),
                stiffness=cj.stiffness,
                damping=cj.damping,
            )
        for props in saved:
            body.add_joint(**props)
    if keys:
        after = spec.compile()
        order = [after.joint(j).name for j in range(after.njnt)]
        for key, values in keys:
            key.qpos = [values.get(n, 0.0) for n in order]
    return spec


def compliant_dofs(mj_model: mujoco.MjModel, joints: tuple[CompliantJoint, ...]) -> np.ndarray:
    """Dof addresses of the compliant joints, in the order given.

    Parameters
    ----------
    mj_model : mujoco.MjModel
        A model with the compliant joints.
    joints : tuple of CompliantJoint
        Which joints.

    Returns
    -------
    array of int, shape (len(joints),)
        ``jnt_dofadr`` of each (for hinges and slides also its ``qpos`` address).
    """
    out = []
    for cj in joints:
        jid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, cj.name)
        if jid < 0:
            raise ValueError(f"compliance: joint {cj.name} is not in the model")
        out.append(mj_model.jnt_dofadr[jid])
    return np.array(out, dtype=int)
