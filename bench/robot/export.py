"""MJCF of any RobotModel, with the names of the robot file it came from.

The counterpart of :func:`calib.io.urdf.write_urdf` for MuJoCo: one body per
link of ``model.chain`` (``link1 .. link<n>`` without one), each at its joint
origin ``O_i = A_(i-1) S_i J_i(theta0_i) A_i^T`` relative to its parent with
its joint (hinge or slide, named as in the file) at the body origin along the
file's axis (:mod:`calib.kinematics.joint_chain`). So ``qpos`` is the file's
joint position ``q = theta - theta0 = k V``: a controller feeding the same
readings gets the calibrated pose (exact for ``k = 1``). The tip, when it is
not the last joint's link, is a fixed child body; each site an MJCF site of
the same name oriented as its slot frame. Unit masses keep the model
simulable; geoms are display-only (no contacts). Only attributes that MuJoCo
3.3.0 already parses are written, and every number in full precision.

This module is separate from :func:`bench.robot.mjcf_write.write_mjcf`, which writes
the A4's lab model with ``qpos = theta``.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from calib.io.atomic import atomic_write_text
from calib.kinematics.joint_chain import chain_names, file_joints, site_frames
from calib.kinematics.model import RobotModel
from calib.kinematics.transforms import euler_zyx_faithful

__all__ = ["mjcf_text", "quat_from_matrix", "write_robot_mjcf"]

_RADIUS = 0.01  # m, display capsules and markers
_MASS = 1.0  # kg per moving body
_INERTIA = 1e-3  # kg m^2 about each principal axis
_SITE_SIZE = 0.005  # m


def _num(values) -> str:
    return " ".join(repr(float(v) + 0.0) for v in np.ravel(values))


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` of a rotation matrix, ``w >= 0``.

    Through the ZYX Euler angles (thesis eq. 2.3) and the product of the three
    elementary quaternions, as :func:`bench.robot.mjcf.quat_from_euler_zyx`.

    Parameters
    ----------
    R : array, shape (3, 3)

    Returns
    -------
    array, shape (4,)
    """
    phi = euler_zyx_faithful(R)
    cz, sz = math.cos(phi[0] / 2), math.sin(phi[0] / 2)
    cy, sy = math.cos(phi[1] / 2), math.sin(phi[1] / 2)
    cx, sx = math.cos(phi[2] / 2), math.sin(phi[2] / 2)
    q = np.array(
        [
            cx * cy * cz + sx * sy * sz,
            sx * cy * cz - cx * sy * sz,
            cx * sy * cz + sx * cy * sz,
            cx * cy * sz - sx * sy * cz,
        ]
    )
    return -q if q[0] < 0 else q


def _place(el: ET.Element, T: np.ndarray) -> None:
    el.set("pos", _num(T[:3, 3]))
    el.set("quat", _num(quat_from_matrix(T[:3, :3])))


def _inertial(body: ET.Element) -> None:
    ET.SubElement(body, "inertial", pos="0 0 0", mass=_num(_MASS), diaginertia=_num([_INERTIA] * 3))


def _capsule(body: ET.Element, name: str, to: np.ndarray) -> None:
    if np.linalg.norm(to) > 2 * _RADIUS:
        ET.SubElement(
            body, "geom", name=name, type="capsule", fromto=_num([0, 0, 0, *to]), size=_num(_RADIUS)
        )


def mjcf_text(model: RobotModel, *, comment: str = "") -> str:
    """The model as MJCF text (see :func:`write_robot_mjcf`).

    Parameters
    ----------
    model : RobotModel
        SI values; names from ``model.chain`` or the defaults of
        :func:`calib.kinematics.joint_chain.chain_names`.
    comment : str, optional
        Written as an XML comment at the top.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        If a site, link or joint name is used twice.
    """
    names = chain_names(model)
    joints, tip_origin = file_joints(model)
    root = ET.Element("mujoco", model=model.name)
    if comment:
        root.append(ET.Comment(f" {comment.replace('--', '- -')} "))
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep="0.0005", gravity="0 0 -9.81")
    default = ET.SubElement(root, "default")
    ET.SubElement(default, "geom", contype="0", conaffinity="0", rgba="0.6 0.6 0.7 1")
    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", pos="0 0 3", dir="0 0 -1", directional="true")
    bodies: dict[str, ET.Element] = {}
    parent = world
    if names.base != "world":
        parent = ET.SubElement(world, "body", name=names.base)
        bodies[names.base] = parent
    for i, j in enumerate(joints):
        body = ET.SubElement(parent, "body", name=j.child)
        _place(body, j.origin)
        jel = ET.SubElement(body, "joint", name=j.name, type="hinge" if j.kind == "R" else "slide")
        jel.set("pos", "0 0 0")
        jel.set("axis", _num(j.axis))
        if math.isfinite(j.lower) and math.isfinite(j.upper):
            jel.set("range", _num([j.lower, j.upper]))
        _inertial(body)
        nxt = joints[i + 1].origin if i + 1 < len(joints) else tip_origin
        _capsule(body, f"{j.child}_link", nxt[:3, 3])
        bodies[j.child] = body
        parent = body
    if names.tip != names.links[-1]:
        tip = ET.SubElement(parent, "body", name=names.tip)
        _place(tip, tip_origin)
        bodies[names.tip] = tip
    ET.SubElement(
        bodies[names.tip], "geom", name=f"{names.tip}_marker", type="sphere", size=_num(_RADIUS)
    )
    used = {*names.joints, *bodies}
    for sf in site_frames(model):
        if sf.site.name in used:
            raise ValueError(f"site {sf.site.name!r}: the name is already a body or joint")
        used.add(sf.site.name)
        site = ET.SubElement(bodies[sf.link], "site", name=sf.site.name, size=_num(_SITE_SIZE))
        _place(site, sf.origin)
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def write_robot_mjcf(model: RobotModel, path: str | os.PathLike, *, comment: str = "") -> Path:
    """Write any RobotModel as an MJCF file (module doc), atomically.

    Parameters
    ----------
    model : RobotModel
        The (calibrated) robot, SI.
    path : str or path-like
        The ``.xml`` file to write.
    comment : str, optional
        XML comment written at the top.

    Returns
    -------
    Path
        ``path``.
    """
    atomic_write_text(path, mjcf_text(model, comment=comment))
    return Path(path)
