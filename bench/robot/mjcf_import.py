"""MJCF in: the chain from base to tip of a MuJoCo model, through MuJoCo's own compiler.

``mujoco.MjSpec`` parses the file and compiles it, so every MJCF feature that
places a body or joint (defaults, ``<frame>``, ``euler``/``axisangle``/...,
``angle="degree"``, ``eulerseq``, includes) is resolved by MuJoCo itself; the
compiled ``body_pos``/``body_quat``, ``jnt_pos``/``jnt_axis`` and ``qpos0``
then become a :class:`calib.io.robot_tree.LinkTree`:

- a body ``B`` at ``X`` (pos, quat in its parent) with one joint at anchor
  ``p``, axis ``a`` and reference ``ref`` moves as ``X Trans(p) Rot(a, q - ref)
  Trans(-p)``: joint origin ``X Trans(p) Rot(a, -ref)``, post ``Trans(-p)``
  (a slide: ``X Trans(-a ref)``), so readings are MuJoCo's ``qpos``;
- several joints on one body become a chain of links ``B__<joint>`` ... ``B``;
- a body without joints is a fixed joint; ``free`` and ``ball`` joints, and
  joints coupled by an ``<equality><joint>`` constraint, are refused on the chain.

calib never imports mujoco, so this reader lives in bench.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from calib.errors import CalibInputError
from calib.io.robot_tree import LinkTree, SiteRequest, TreeJoint, chain_model
from calib.kinematics.model import RobotModel
from calib.kinematics.transforms import transform

__all__ = ["read_mjcf", "read_mjcf_tree"]

_TYPES = {
    mujoco.mjtJoint.mjJNT_HINGE: "hinge",
    mujoco.mjtJoint.mjJNT_SLIDE: "slide",
    mujoco.mjtJoint.mjJNT_BALL: "ball",
    mujoco.mjtJoint.mjJNT_FREE: "free",
}


def _compile(path: str) -> mujoco.MjModel:
    """Compile the file; without its mesh geoms when their files are missing."""
    try:
        spec = mujoco.MjSpec.from_file(path)
    except Exception as exc:  # mujoco raises ValueError with the XML line
        raise CalibInputError(f"MuJoCo cannot read the MJCF: {exc}", path=path) from None
    try:
        return spec.compile()
    except Exception as first:
        if not hasattr(spec, "delete"):  # mujoco < 3.3.1 cannot edit the spec
            raise CalibInputError(f"MuJoCo cannot compile the MJCF: {first}", path=path) from None
        # kinematics do not need meshes: drop mesh and height-field geoms and assets
        for geom in list(spec.geoms):
            if geom.type in (mujoco.mjtGeom.mjGEOM_MESH, mujoco.mjtGeom.mjGEOM_HFIELD):
                spec.delete(geom)
        for asset in [*spec.meshes, *spec.hfields, *spec.textures]:
            spec.delete(asset)
        spec.compiler.boundmass = max(spec.compiler.boundmass, 1e-3)
        spec.compiler.boundinertia = max(spec.compiler.boundinertia, 1e-6)
        try:
            return spec.compile()
        except Exception:
            raise CalibInputError(f"MuJoCo cannot compile the MJCF: {first}", path=path) from None


def _quat_matrix(quat: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, np.asarray(axis, dtype=float), float(angle))
    return _quat_matrix(quat)


def read_mjcf_tree(path: str | os.PathLike) -> LinkTree:
    """The bodies (links) and joints of an MJCF file, compiled by MuJoCo.

    Parameters
    ----------
    path : str or path-like
        The ``.xml`` file.

    Returns
    -------
    LinkTree
        Links named as the bodies (``world`` for the world body), joints as in
        the module doc.

    Raises
    ------
    CalibInputError
        When MuJoCo cannot read or compile the file (its message, one line).
    """
    path = str(path)
    if not Path(path).is_file():
        raise CalibInputError("cannot read the file: No such file or directory", path=path)
    m = _compile(path)
    coupled = set()
    for e in range(m.neq):
        if m.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT:
            coupled.update(int(i) for i in (m.eq_obj1id[e], m.eq_obj2id[e]) if i >= 0)
    names = [m.body(b).name or f"body{b}" for b in range(m.nbody)]
    links: dict[str, int | None] = {}
    joints: list[TreeJoint] = []
    for b in range(1, m.nbody):
        name = names[b]
        if name in links:
            raise CalibInputError(f"<body name={name!r}>: two bodies of that name", path=path)
        links[name] = None
        parent = names[int(m.body_parentid[b])]
        X = transform(_quat_matrix(m.body_quat[b]), m.body_pos[b])
        adr, count = int(m.body_jntadr[b]), int(m.body_jntnum[b])
        if count == 0:
            joints.append(
                TreeJoint(
                    f"{name}_weld",
                    "fixed",
                    parent,
                    name,
                    X,
                    np.array([0.0, 0, 1]),
                    f"<body name={name!r}>",
                )
            )
            continue
        for k, jid in enumerate(range(adr, adr + count)):
            jname = m.joint(jid).name or f"{name}_joint{k + 1}"
            jtype = _TYPES.get(int(m.jnt_type[jid]), "unknown")
            child = name if k == count - 1 else f"{name}__{jname}"
            if child != name:
                links[child] = None
            p, a = m.jnt_pos[jid].copy(), m.jnt_axis[jid].copy()
            ref = float(m.qpos0[m.jnt_qposadr[jid]]) if jtype in ("hinge", "slide") else 0.0
            if jtype == "hinge":
                origin = X @ transform(_axis_rotation(a, -ref), p)
            else:
                origin = X @ transform(np.eye(3), -a * ref)
            lower, upper = -np.inf, np.inf
            if m.jnt_limited[jid]:
                lower, upper = (float(v) for v in m.jnt_range[jid])
            joints.append(
                TreeJoint(
                    jname,
                    jtype,
                    parent,
                    child,
                    origin,
                    a,
                    f"<joint name={jname!r}>",
                    None,
                    lower,
                    upper,
                    mimic=jid in coupled,
                    post=transform(np.eye(3), -p) if jtype == "hinge" else np.eye(4),
                )
            )
            parent, X = child, np.eye(4)
    links = {"world": None, **links}
    return LinkTree(
        path, m.names[: m.names.index(b"\0")].decode() or Path(path).stem, links, tuple(joints)
    )


def read_mjcf(
    path: str | os.PathLike,
    *,
    base: str | None = None,
    tip: str | None = None,
    sites: Sequence[SiteRequest] = (),
    length_unit: str = "m",
    angle_unit: str = "rad",
) -> RobotModel:
    """Import the chain from ``base`` to ``tip`` of an MJCF file (module doc).

    Parameters
    ----------
    path : str or path-like
        The ``.xml`` file.
    base, tip : str, optional
        Bodies; defaults as in :func:`calib.io.robot_tree.chain_model` (base:
        ``world``).
    sites : sequence of SiteRequest
        Measurement sites, coordinates in the body's frame [m].
    length_unit, angle_unit : str, optional
        Units of the model file that will be written.

    Returns
    -------
    RobotModel
        ``k = 1``, ``theta0 = 0``: readings are MuJoCo's ``qpos`` of the joints.

    Raises
    ------
    CalibInputError
        One line naming the file and the body or joint.
    """
    tree = read_mjcf_tree(path)
    return chain_model(
        tree, base=base, tip=tip, sites=sites, length_unit=length_unit, angle_unit=angle_unit
    )
