"""MuJoCo models built from calib parameter sets with ``mujoco.MjSpec``.

The mapping is one to one (docs/design.md, "Kinematic convention"): for a chain
``T = S1 J1 ... Sn Jn S(n+1)`` body ``link<i>`` (``i = 1..n``) sits at
``S_i = Trans(a_i, b_i, c_i) Rz(alpha_i) Ry(beta_i) Rx(gamma_i)`` relative to
its parent (the world for ``link1``, ``link<i-1>`` otherwise) and carries joint
``joint<i>`` (hinge for ``R``, slide for ``P``) at the body origin along local
z, with ``ref = 0`` so that ``qpos = theta``. Body ``ee`` is a child of
``link<n>`` at ``S(n+1)``. A site on slot ``L`` is a child of ``link<L>``
(``ee`` for ``L = n + 1``) at its ``xyz``. The MuJoCo world frame is calib's
world frame (the CMA frame). So the frame of body ``link<i>`` at
``qpos = theta`` is calib's ``T_world_slot(i)`` and ``site_xpos`` is
:func:`calib.kinematics.chain.site_positions`, to rounding.

Joint variables ``theta`` [rad] or [m], not transducer readings, are what the
MuJoCo model holds: ``theta = model.joint_values(V)`` (eq. 2.4).

Other joints that a user adds to these bodies (compliance, say) leave the
frames unchanged while they sit at their reference position.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Sequence
from importlib.resources import files
from pathlib import Path

import mujoco
import numpy as np

from calib.kinematics.model import RobotModel

__all__ = [
    "A4_MJCF",
    "MJCF_DIR",
    "body_poses_mujoco",
    "build_spec",
    "chain_spec",
    "compile_model",
    "joint_qpos_addresses",
    "load_spec",
    "qpos_from_theta",
    "quat_from_euler_zyx",
    "site_positions_mujoco",
]

#: MJCF models shipped as package data (``bench/robot/models/``).
MJCF_DIR = Path(str(files(__package__ or "bench.robot").joinpath("models")))
#: The GE A4 SCARA with its coordinate reference device (sites ball1..ball3).
A4_MJCF = MJCF_DIR / "a4.xml"
#: Joint letters of the A4; ``build_spec(model)`` uses :data:`A4_MJCF` for them.
A4_JOINTS = "RRPR"

_JOINT_TYPES = {"R": mujoco.mjtJoint.mjJNT_HINGE, "P": mujoco.mjtJoint.mjJNT_SLIDE}
_JOINT_LETTER = {v: k for k, v in _JOINT_TYPES.items()}
_JOINT_KIND = {"R": "a hinge (R)", "P": "a slide (P)"}
_SINGLE_DOF = {int(v) for v in _JOINT_TYPES.values()}

# bare chains (chain_spec): display capsules, unit masses
_CHAIN_RADIUS = 0.01  # m
_CHAIN_MASS = 1.0  # kg
_CHAIN_INERTIA = 1e-3  # kg m^2, about each principal axis
_TIMESTEP = 0.0005  # s
_GRAVITY = (0.0, 0.0, -9.81)  # m/s^2, along -z of the world


# -- names ------------------------------------------------------------------------


def _link_name(i: int) -> str:
    return f"link{i}"


def _joint_name(i: int) -> str:
    return f"joint{i}"


def _slot_body_name(slot: int, n: int) -> str:
    """Body holding the frame of shape slot ``slot`` (1..n+1)."""
    return "ee" if slot == n + 1 else _link_name(slot)


# -- rotations ----------------------------------------------------------------------


def quat_from_euler_zyx(phi: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` of ``Rz(phi1) Ry(phi2) Rx(phi3)``.

    The product ``q_z(phi1) q_y(phi2) q_x(phi3)`` of the elementary
    quaternions, w first as MuJoCo stores it; the rotation is that of
    :func:`calib.kinematics.transforms.matrix_from_euler_zyx` (thesis eq. 2.3).

    Parameters
    ----------
    phi : array, shape (..., 3)
        ZYX Euler angles [rad].

    Returns
    -------
    array, shape (..., 4)
    """
    phi = np.asarray(phi, dtype=float)
    cz, sz = np.cos(phi[..., 0] / 2), np.sin(phi[..., 0] / 2)
    cy, sy = np.cos(phi[..., 1] / 2), np.sin(phi[..., 1] / 2)
    cx, sx = np.cos(phi[..., 2] / 2), np.sin(phi[..., 2] / 2)
    return np.stack(
        [
            cx * cy * cz + sx * sy * sz,
            sx * cy * cz - cx * sy * sz,
            cx * sy * cz + sx * cy * sz,
            cx * cy * sz - sx * sy * cz,
        ],
        axis=-1,
    )


# -- specs --------------------------------------------------------------------------


def load_spec(path: str | os.PathLike | None = None) -> mujoco.MjSpec:
    """Load an MJCF file into an editable spec; ``path`` defaults to :data:`A4_MJCF`.

    Raises
    ------
    FileNotFoundError
        If the file does not exist (with the path in the message).
    """
    path = A4_MJCF if path is None else Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            errno.ENOENT,
            f"MJCF file not found: {path} (the A4 model is package data: {A4_MJCF})",
            str(path),
        )
    return mujoco.MjSpec.from_file(str(path))


def _set_frame(body: mujoco.MjsBody, shape_row: np.ndarray) -> None:
    """Put ``body`` at ``S = Trans(a, b, c) Rz(alpha) Ry(beta) Rx(gamma)`` of its parent."""
    body.pos = shape_row[:3]
    body.quat = quat_from_euler_zyx(shape_row[3:6])
    # an orientation given as euler/axisangle/... in the XML would override quat
    body.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT


def _chain_body(spec: mujoco.MjSpec, name: str, parent: str) -> mujoco.MjsBody:
    body = spec.body(name)
    if body is None:
        raise ValueError(f"spec has no body {name!r}")
    if body.parent.name != parent:
        raise ValueError(
            f"body {name!r}: expected parent {parent!r}, got {body.parent.name!r} "
            "(the chain must be world > link1 > ... > linkn > ee)"
        )
    if body.frame is not None:
        raise ValueError(f"body {name!r} sits inside a <frame>; put it directly in its parent")
    return body


def build_spec(model: RobotModel, *, spec: mujoco.MjSpec | None = None) -> mujoco.MjSpec:
    """A MuJoCo spec whose kinematics are exactly those of ``model``.

    Sets the frames of ``link1 .. link<n>`` and ``ee`` to the shape transforms
    ``S_1 .. S_(n+1)`` (and of a static body ``base``, when present, to
    ``S_1``), puts every chain joint at its body origin along local z with
    ``ref = 0``, and sets or adds the model's sites on the bodies of their
    slots (a sphere geom of the same name on the same body, such as the A4's
    CRD balls, moves with its site). Masses, inertias, other geoms and joint
    ranges are left as they are.
    ``theta0`` and ``k`` do not enter the spec: MuJoCo holds ``theta``.

    Parameters
    ----------
    model : RobotModel
        Any parameter set in the calib convention [SI].
    spec : mujoco.MjSpec, optional
        Edited in place and returned. Default: :data:`A4_MJCF` for an ``RRPR``
        model, otherwise :func:`chain_spec`'s bare chain.

    Raises
    ------
    ValueError
        If the spec's chain does not match the model: a missing or misplaced
        body or joint, a joint of the wrong type, more chain joints than the
        model has, or an existing site on a body other than its slot's.
    """
    if spec is None:
        if model.joints != A4_JOINTS:
            return chain_spec(model)
        spec = load_spec()
    n = model.n_joints
    if spec.body(_link_name(n + 1)) is not None or spec.joint(_joint_name(n + 1)) is not None:
        raise ValueError(
            f"spec has {_link_name(n + 1)!r} or {_joint_name(n + 1)!r} but the model "
            f"{model.name!r} has {n} joints ({model.joints})"
        )
    # check everything first, so that a mismatch leaves the spec untouched
    chain = []
    parent = spec.worldbody.name
    for i in range(1, n + 1):
        body = _chain_body(spec, _link_name(i), parent)
        joint = spec.joint(_joint_name(i))
        if joint is None:
            raise ValueError(f"spec has no joint {_joint_name(i)!r}")
        if joint.parent.name != body.name:
            raise ValueError(
                f"joint {joint.name!r} belongs to body {joint.parent.name!r}, "
                f"expected {body.name!r}"
            )
        if joint.type != _JOINT_TYPES[model.joints[i - 1]]:
            want = _JOINT_KIND[model.joints[i - 1]]
            got = _JOINT_KIND.get(_JOINT_LETTER.get(joint.type, ""), joint.type.name)
            raise ValueError(
                f"joint {joint.name!r} is {got} in the spec but {want} in the model "
                f"{model.name!r} ({model.joints})"
            )
        chain.append((body, joint))
        parent = body.name
    ee = _chain_body(spec, "ee", parent)
    sites = []
    for s in model.sites:
        body_name = _slot_body_name(s.link, n)
        site = spec.site(s.name)
        if site is not None and site.parent.name != body_name:
            raise ValueError(
                f"site {s.name!r} is on body {site.parent.name!r} in the spec but on slot "
                f"{s.link} ({body_name!r}) in the model"
            )
        if site is not None and site.frame is not None:
            raise ValueError(f"site {s.name!r} sits inside a <frame>")
        sites.append((s, body_name, site))

    for i, (body, joint) in enumerate(chain):
        _set_frame(body, model.shape[i])
        joint.pos = np.zeros(3)
        joint.axis = np.array([0.0, 0.0, 1.0])
        joint.ref = 0.0
    _set_frame(ee, model.shape[n])
    base = spec.body("base")
    if base is not None and base.parent.name == spec.worldbody.name and not base.joints:
        _set_frame(base, model.shape[0])
    for s, body_name, site in sites:
        if site is None:
            spec.body(body_name).add_site(name=s.name, pos=s.xyz)
            continue
        site.pos = s.xyz
        ball = spec.geom(s.name)  # the A4's CRD balls share their sites' names
        if ball is not None and ball.parent.name == body_name and ball.frame is None:
            if ball.type == mujoco.mjtGeom.mjGEOM_SPHERE:
                ball.pos = s.xyz
    return spec


def chain_spec(model: RobotModel) -> mujoco.MjSpec:
    """A bare MuJoCo chain for any 1..6-joint model, built from scratch.

    Each body gets a unit mass (``1 kg``, ``1e-3 kg m^2`` about each axis at
    its origin), a thin capsule to the next body's origin and a short cylinder
    along its joint axis; geoms do not collide. Timestep 0.5 ms, gravity
    ``-9.81 m/s^2`` along world z. Joints are unlimited.
    """
    n = model.n_joints
    spec = mujoco.MjSpec()
    spec.modelname = model.name
    spec.compiler.degree = False
    spec.compiler.saveinertial = True  # keep the unit inertias in written files
    spec.option.timestep = _TIMESTEP
    spec.option.gravity = np.array(_GRAVITY)
    parent = spec.worldbody
    for i in range(1, n + 2):
        name = _slot_body_name(i, n)
        body = parent.add_body(name=name)
        body.mass = _CHAIN_MASS
        body.inertia = np.full(3, _CHAIN_INERTIA)
        body.ipos = np.zeros(3)
        body.explicitinertial = True
        if i <= n:
            body.add_joint(name=_joint_name(i), type=_JOINT_TYPES[model.joints[i - 1]])
            body.add_geom(
                name=f"{name}_axis",
                type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                fromto=[0, 0, -2 * _CHAIN_RADIUS, 0, 0, 2 * _CHAIN_RADIUS],
                size=[1.5 * _CHAIN_RADIUS, 0, 0],
                contype=0,
                conaffinity=0,
            )
            nxt = model.shape[i, :3]  # origin of the next body in this one
            if np.linalg.norm(nxt) > 2 * _CHAIN_RADIUS:
                body.add_geom(
                    name=f"{name}_link",
                    type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                    fromto=[0, 0, 0, *nxt],
                    size=[_CHAIN_RADIUS, 0, 0],
                    contype=0,
                    conaffinity=0,
                )
        else:
            body.add_geom(
                name="ee_marker",
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[_CHAIN_RADIUS, 0, 0],
                contype=0,
                conaffinity=0,
            )
        parent = body
    return build_spec(model, spec=spec)


def compile_model(model: RobotModel, *, spec: mujoco.MjSpec | None = None) -> mujoco.MjModel:
    """``build_spec(model, spec=spec).compile()``."""
    return build_spec(model, spec=spec).compile()


# -- joint variables and kinematics ------------------------------------------------------


def joint_qpos_addresses(mj_model: mujoco.MjModel, n: int) -> np.ndarray:
    """``qpos`` addresses of ``joint1 .. joint<n>``, shape (n,), int.

    Raises
    ------
    ValueError
        If a joint is missing or is not a hinge or slide.
    """
    adr = np.empty(n, dtype=int)
    for i in range(1, n + 1):
        jid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, _joint_name(i))
        if jid < 0:
            raise ValueError(f"MuJoCo model has no joint {_joint_name(i)!r}")
        if int(mj_model.jnt_type[jid]) not in _SINGLE_DOF:
            raise ValueError(f"joint {_joint_name(i)!r} is neither a hinge nor a slide")
        adr[i - 1] = mj_model.jnt_qposadr[jid]
    return adr


def qpos_from_theta(
    mj_model: mujoco.MjModel, theta: np.ndarray, *, qpos: np.ndarray | None = None
) -> np.ndarray:
    """Full ``qpos`` vectors with the chain joints set to ``theta``.

    Parameters
    ----------
    mj_model : mujoco.MjModel
    theta : array, shape (..., n)
        Joint variables of ``joint1 .. joint<n>`` [rad] or [m].
    qpos : array, shape (nq,), optional
        Values of the other coordinates; default ``mj_model.qpos0``.

    Returns
    -------
    array, shape (..., nq)
    """
    theta = np.asarray(theta, dtype=float)
    adr = joint_qpos_addresses(mj_model, theta.shape[-1])
    base = mj_model.qpos0 if qpos is None else np.asarray(qpos, dtype=float)
    if base.shape != (mj_model.nq,):
        raise ValueError(f"qpos: expected shape ({mj_model.nq},), got {base.shape}")
    out = np.broadcast_to(base, (*theta.shape[:-1], mj_model.nq)).copy()
    out[..., adr] = theta
    return out


def _object_ids(mj_model: mujoco.MjModel, kind: mujoco.mjtObj, names) -> np.ndarray:
    ids = np.array([mujoco.mj_name2id(mj_model, kind, name) for name in names], dtype=int)
    missing = [name for name, i in zip(names, ids, strict=True) if i < 0]
    if missing:
        raise ValueError(f"MuJoCo model has no {kind.name[6:].lower()} named {missing}")
    return ids


def _kinematics(mj_model: mujoco.MjModel, theta: np.ndarray):
    """Yield ``data`` after ``mj_kinematics`` at each row of ``theta`` (N, n)."""
    data = mujoco.MjData(mj_model)
    for q in qpos_from_theta(mj_model, np.atleast_2d(theta)):
        data.qpos[:] = q
        mujoco.mj_kinematics(mj_model, data)
        yield data


def site_positions_mujoco(
    mj_model: mujoco.MjModel, theta: np.ndarray, site_names: Sequence[str]
) -> np.ndarray:
    """World positions of sites computed by MuJoCo (``mj_kinematics``).

    Parameters
    ----------
    mj_model : mujoco.MjModel
    theta : array, shape (N, n) or (n,)
        Joint variables [rad] or [m] of ``joint1 .. joint<n>``.
    site_names : sequence of str

    Returns
    -------
    array, shape (N, len(site_names), 3)
        ``site_xpos`` [m] in the world (CMA) frame.
    """
    ids = _object_ids(mj_model, mujoco.mjtObj.mjOBJ_SITE, list(site_names))
    return np.array([d.site_xpos[ids] for d in _kinematics(mj_model, theta)])


def body_poses_mujoco(mj_model: mujoco.MjModel, theta: np.ndarray, body: str) -> np.ndarray:
    """Pose ``T_world_body`` of a body computed by MuJoCo, shape (N, 4, 4).

    ``theta`` as in :func:`site_positions_mujoco`; the rotation is ``xmat``
    and the translation ``xpos`` [m].
    """
    (bid,) = _object_ids(mj_model, mujoco.mjtObj.mjOBJ_BODY, [body])
    rows = []
    for d in _kinematics(mj_model, theta):
        T = np.eye(4)
        T[:3, :3] = d.xmat[bid].reshape(3, 3)
        T[:3, 3] = d.xpos[bid]
        rows.append(T)
    return np.array(rows)
