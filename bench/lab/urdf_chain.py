"""The lab's own reading of a URDF chain, and its forward kinematics in plain numpy.

This is deliberately *not* calib's kinematics nor the calibration importer
(:mod:`calib.io.urdf`): the virtual lab perturbs the robot where the URDF
describes it (the joint origins), simulates it with MuJoCo's URDF compiler,
and fits it independently with this module's forward kinematics, so that the
identification is checked against computations it did not make itself.

URDF conventions (ROS REP 103 / the URDF specification): a joint's
``<origin xyz rpy>`` is the pose of the child link in the parent link's
frame at zero joint position, ``R = Rz(yaw) Ry(pitch) Rx(roll)``; a revolute
or continuous joint rotates the child about ``<axis>`` (in the joint frame)
by ``q`` [rad], a prismatic one translates it by ``q`` [m] along the axis.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from calib.errors import CalibInputError

__all__ = ["ChainJoint", "UrdfChain", "chain_fk", "origin_matrix", "read_chain"]

MOVABLE = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True, eq=False)
class ChainJoint:
    """One joint of the chain from base to tip.

    Attributes
    ----------
    name, kind, parent, child : str
        URDF joint name, type (``revolute``, ``continuous``, ``prismatic`` or
        ``fixed``) and the links it connects.
    xyz, rpy : array, shape (3,)
        Origin of the child in the parent's frame [m], [rad].
    axis : array, shape (3,)
        Unit joint axis in the joint frame.
    limits : tuple of float or None
        ``(lower, upper)`` [rad or m] of a revolute or prismatic joint.
    """

    name: str
    kind: str
    parent: str
    child: str
    xyz: np.ndarray
    rpy: np.ndarray
    axis: np.ndarray
    limits: tuple[float, float] | None


@dataclass(frozen=True, eq=False)
class UrdfChain:
    """The serial chain of a URDF between two links.

    Attributes
    ----------
    robot : str
        The URDF's robot name.
    base, tip : str
        First and last link.
    joints : tuple of ChainJoint
        From base to tip, fixed joints included.
    source : str
        File name for messages.
    text : str
        The URDF text the chain was read from.
    """

    robot: str
    base: str
    tip: str
    joints: tuple[ChainJoint, ...]
    source: str
    text: str

    @property
    def movable(self) -> tuple[ChainJoint, ...]:
        """The revolute, continuous and prismatic joints, base to tip."""
        return tuple(j for j in self.joints if j.kind in MOVABLE)

    def with_origins(self, xyz: np.ndarray, rpy: np.ndarray) -> UrdfChain:
        """A copy with every joint origin of the chain replaced.

        Parameters
        ----------
        xyz, rpy : array, shape (len(joints), 3)
            New origins [m], [rad], in the order of :attr:`joints`.

        Returns
        -------
        UrdfChain
        """
        joints = tuple(
            replace(j, xyz=np.array(x, float), rpy=np.array(r, float))
            for j, x, r in zip(self.joints, xyz, rpy, strict=True)
        )
        return replace(self, joints=joints)


def _floats(text: str | None, n: int, what: str, src: str) -> np.ndarray:
    if text is None:
        return np.zeros(n)
    try:
        v = np.array([float(t) for t in text.split()])
    except ValueError:
        raise CalibInputError(f"{what}: expected {n} numbers, got {text!r}", path=src) from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise CalibInputError(f"{what}: expected {n} finite numbers, got {text!r}", path=src)
    return v


def _joint(el: ET.Element, src: str) -> ChainJoint:
    name = el.get("name", "")
    kind = el.get("type", "")
    where = f"joint {name!r}"
    if kind not in (*MOVABLE, "fixed"):
        raise CalibInputError(
            f"{where}: type {kind!r} is not supported by the lab (revolute, continuous, "
            "prismatic or fixed)",
            path=src,
        )
    parent, child = el.find("parent"), el.find("child")
    if parent is None or child is None:
        raise CalibInputError(f"{where}: expected <parent link=...> and <child link=...>", path=src)
    origin = el.find("origin")
    xyz = _floats(None if origin is None else origin.get("xyz"), 3, f"{where} origin xyz", src)
    rpy = _floats(None if origin is None else origin.get("rpy"), 3, f"{where} origin rpy", src)
    ax = el.find("axis")
    axis = _floats("1 0 0" if ax is None else ax.get("xyz", "1 0 0"), 3, f"{where} axis xyz", src)
    if kind in MOVABLE:
        norm = float(np.linalg.norm(axis))
        if norm == 0.0:
            raise CalibInputError(f"{where}: axis xyz is zero", path=src)
        axis = axis / norm
    lim = el.find("limit")
    limits = None
    if kind in ("revolute", "prismatic") and lim is not None:
        lo = _floats(lim.get("lower", "0"), 1, f"{where} limit lower", src)[0]
        hi = _floats(lim.get("upper", "0"), 1, f"{where} limit upper", src)[0]
        limits = (float(lo), float(hi))
    return ChainJoint(
        name, kind, parent.get("link", ""), child.get("link", ""), xyz, rpy, axis, limits
    )


def read_chain(path: str | Path, tip: str, base: str | None = None) -> UrdfChain:
    """The chain of a URDF from ``base`` (default: the root link) to ``tip``.

    Parameters
    ----------
    path : str or Path
        The URDF file.
    tip : str
        Last link of the chain.
    base : str, optional
        First link; default the tree's root.

    Returns
    -------
    UrdfChain

    Raises
    ------
    CalibInputError
        For a file that is not URDF, a missing link or a tip not below the base.
    """
    src = str(path)
    text = Path(path).read_text(encoding="utf-8")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise CalibInputError(f"not a URDF file: XML error {exc}", path=src) from None
    if root.tag != "robot":
        raise CalibInputError(
            f"not a URDF file: root element <{root.tag}>, expected <robot>", path=src
        )
    links = {el.get("name") for el in root.findall("link")}
    by_child = {}
    for el in root.findall("joint"):
        j = _joint(el, src)
        by_child[j.child] = j
    for name, what in ((tip, "tip"), (base, "base")):
        if name is not None and name not in links:
            raise CalibInputError(
                f"{what} link {name!r} not found (links: {', '.join(sorted(map(str, links)))})",
                path=src,
            )
    chain: list[ChainJoint] = []
    link = tip
    while link != base and link in by_child:
        j = by_child[link]
        chain.append(j)
        link = j.parent
    if base is not None and link != base:
        raise CalibInputError(f"link {tip!r} is not below link {base!r}", path=src)
    if not any(j.kind in MOVABLE for j in chain):
        raise CalibInputError(f"no movable joint between {link!r} and {tip!r}", path=src)
    return UrdfChain(root.get("name", ""), link, tip, tuple(reversed(chain)), src, text)


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def origin_matrix(xyz: np.ndarray, rpy: np.ndarray) -> np.ndarray:
    """The 4x4 transform of a URDF ``<origin xyz rpy>``.

    Parameters
    ----------
    xyz : array, shape (3,)
        Translation [m].
    rpy : array, shape (3,)
        Roll, pitch, yaw [rad]: ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

    Returns
    -------
    array, shape (4, 4)
    """
    T = np.eye(4)
    T[:3, :3] = _rpy_matrix(np.asarray(rpy, float))
    T[:3, 3] = xyz
    return T


def _motion(axis: np.ndarray, q: np.ndarray, prismatic: bool) -> np.ndarray:
    """Batched ``(N, 4, 4)`` joint motion: rotation by Rodrigues' formula, or translation."""
    N = len(q)
    M = np.tile(np.eye(4), (N, 1, 1))
    if prismatic:
        M[:, :3, 3] = q[:, None] * axis
        return M
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s, c = np.sin(q)[:, None, None], np.cos(q)[:, None, None]
    M[:, :3, :3] = np.eye(3) + s * K + (1 - c) * (K @ K)
    return M


def chain_fk(chain: UrdfChain, q: np.ndarray, T_world_base: np.ndarray | None = None) -> np.ndarray:
    """Pose of the tip link in the world at joint positions ``q``.

    Parameters
    ----------
    chain : UrdfChain
    q : array, shape (N, n_movable)
        Joint positions [rad, m] in the order of :attr:`UrdfChain.movable`.
    T_world_base : array, shape (4, 4), optional
        Placement of the base link in the world (default identity).

    Returns
    -------
    array, shape (N, 4, 4)
        ``T_world_tip``.
    """
    q = np.atleast_2d(np.asarray(q, float))
    T = np.tile(np.eye(4) if T_world_base is None else T_world_base, (len(q), 1, 1))
    i = 0
    for j in chain.joints:
        T = T @ origin_matrix(j.xyz, j.rpy)
        if j.kind in MOVABLE:
            T = T @ _motion(j.axis, q[:, i], j.kind == "prismatic")
            i += 1
    return T
