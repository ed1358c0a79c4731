"""The truth simulator: MuJoCo's URDF compiler on the perturbed robot.

The perturbed joint origins are written back into the robot's own URDF text
(visual and collision elements dropped, they are not needed and may name mesh
files), MuJoCo compiles it (``MjSpec``, which reads URDF), the base placement
moves the root body, a tool body with one site per marker is added to the tip
link, and ``mj_kinematics`` gives the marker positions. Nothing here uses
calib's kinematics, so an identification is checked against positions it did
not compute itself.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np

from bench.lab.perturb import TrueRobot

__all__ = [
    "Marker",
    "TruthSimulator",
    "compile_urdf",
    "link_positions",
    "registered_urdf",
    "truth_urdf",
]


@dataclass(frozen=True, eq=False)
class Marker:
    """A measured point on the marker tool.

    Attributes
    ----------
    name : str
        Site name (a column prefix in the measurement table).
    xyz : array, shape (3,)
        Position in the tool frame, which is nominally the tip link's frame [m].
    """

    name: str
    xyz: np.ndarray


def _fmt(v: np.ndarray) -> str:
    return " ".join(repr(float(x)) for x in v)


def truth_urdf(robot: TrueRobot) -> str:
    """The robot's URDF text with the (perturbed) joint origins of ``robot.chain``.

    Parameters
    ----------
    robot : TrueRobot

    Returns
    -------
    str
        The original document with every chain joint's ``<origin>`` replaced
        and ``<visual>``/``<collision>`` elements removed; registration,
        offsets and gains are not URDF and are not in it.
    """
    root = ET.fromstring(robot.chain.text)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    by_name = {el.get("name"): el for el in root.findall("joint")}
    for j in robot.chain.joints:
        el = by_name[j.name]
        origin = el.find("origin")
        if origin is None:
            origin = ET.SubElement(el, "origin")
        origin.set("xyz", _fmt(j.xyz))
        origin.set("rpy", _fmt(j.rpy))
    for el in root.findall("mujoco"):
        root.remove(el)
    return ET.tostring(root, encoding="unicode")


def registered_urdf(robot: TrueRobot) -> str:
    """:func:`truth_urdf` with the registration as two fixed joints.

    A new root link ``calbench_instrument`` (the instrument's frame) holds the
    robot's base through the fixed joint ``calbench_base_placement``, and a new
    link ``calbench_tool`` (the marker tool) hangs from the tip through
    ``calbench_tool_placement``. Importing the chain from ``calbench_instrument``
    to ``calbench_tool`` gives the truth in calib's parameters.

    Parameters
    ----------
    robot : TrueRobot

    Returns
    -------
    str
        URDF text.
    """
    root = ET.fromstring(truth_urdf(robot))
    for name, parent, child, xyz, rpy in (
        (
            "calbench_base_placement",
            "calbench_instrument",
            robot.chain.base,
            robot.base_xyz,
            robot.base_rpy,
        ),
        (
            "calbench_tool_placement",
            robot.chain.tip,
            "calbench_tool",
            robot.tool_xyz,
            robot.tool_rpy,
        ),
    ):
        ET.SubElement(root, "link", name=parent if child == robot.chain.base else child)
        j = ET.SubElement(root, "joint", name=name, type="fixed")
        ET.SubElement(j, "parent", link=parent)
        ET.SubElement(j, "child", link=child)
        ET.SubElement(j, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def compile_urdf(text: str) -> mujoco.MjSpec:
    """MuJoCo's spec of a URDF text, fixed-joint links kept as bodies, masses made positive.

    Parameters
    ----------
    text : str
        URDF; its visual and collision elements are dropped (they may name
        mesh files and are not needed for kinematics).

    Returns
    -------
    mujoco.MjSpec
        Not yet compiled; every body without mass gets 1 kg (kinematics ignores
        it, the compiler refuses massless moving bodies).
    """
    root = ET.fromstring(text)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for el in root.findall("mujoco"):
        root.remove(el)
    block = ET.Element("mujoco")
    ET.SubElement(block, "compiler", fusestatic="false", discardvisual="true")
    root.insert(0, block)
    spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    for body in spec.bodies[1:]:
        if body.mass <= 0:
            body.mass, body.inertia, body.explicitinertial = 1.0, [1e-3] * 3, True
    return spec


def link_positions(
    path: str, joints: tuple[str, ...], links: tuple[str, ...], q: np.ndarray
) -> np.ndarray:
    """Origins of URDF links in the URDF's root frame by MuJoCo's URDF compiler.

    Parameters
    ----------
    path : str
        URDF file.
    joints : tuple of str
        Movable joints, in the order of the columns of ``q``.
    links : tuple of str
        Links whose frame origins are wanted (e.g. the fixed links an
        exporter writes for sites).
    q : array, shape (N, len(joints))
        Joint positions [rad, m].

    Returns
    -------
    array, shape (N, len(links), 3)
        [m].
    """
    from pathlib import Path

    m = compile_urdf(Path(path).read_text(encoding="utf-8")).compile()
    d = mujoco.MjData(m)
    adr = [m.joint(j).qposadr[0] for j in joints]
    bid = [m.body(b).id for b in links]
    q = np.atleast_2d(q)
    out = np.empty((len(q), len(links), 3))
    for i, qi in enumerate(q):
        d.qpos[:] = m.qpos0
        d.qpos[adr] = qi
        mujoco.mj_kinematics(m, d)
        out[i] = d.xpos[bid]
    return out


def _quat(rpy: np.ndarray) -> np.ndarray:
    from bench.lab.urdf_chain import origin_matrix

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, origin_matrix(np.zeros(3), rpy)[:3, :3].ravel())
    return q


class TruthSimulator:
    """Marker positions of a robot computed by MuJoCo.

    Parameters
    ----------
    robot : TrueRobot
        Joint origins, registration, offsets and gains.
    markers : tuple of Marker
        Points on the tool.
    """

    def __init__(self, robot: TrueRobot, markers: tuple[Marker, ...]) -> None:
        self.robot = robot
        self.markers = tuple(markers)
        # fixed-joint links stay bodies, so the tip link exists whatever it is
        spec = compile_urdf(truth_urdf(robot))
        root = spec.body(robot.chain.base)
        root.pos, root.quat = robot.base_xyz, _quat(robot.base_rpy)
        tool = spec.body(robot.chain.tip).add_body(
            name="calbench_tool", pos=robot.tool_xyz, quat=_quat(robot.tool_rpy)
        )
        for m in self.markers:
            tool.add_site(name=m.name, pos=m.xyz)
        self.model = spec.compile()
        self._data = mujoco.MjData(self.model)
        self._qadr = np.array(
            [self.model.joint(j.name).qposadr[0] for j in robot.chain.movable], dtype=int
        )
        self._sid = np.array([self.model.site(m.name).id for m in self.markers], dtype=int)

    def positions(self, V: np.ndarray) -> np.ndarray:
        """Marker positions in the instrument frame at controller readings ``V``.

        Parameters
        ----------
        V : array, shape (N, n)
            Joint readings (``q = gain V + offset``).

        Returns
        -------
        array, shape (N, n_markers, 3)
            Exact positions [m].
        """
        q = self.robot.joint_positions(V)
        m, d = self.model, self._data
        out = np.empty((len(q), len(self.markers), 3))
        for i, qi in enumerate(q):
            d.qpos[:] = m.qpos0
            d.qpos[self._qadr] = qi
            mujoco.mj_kinematics(m, d)
            out[i] = d.site_xpos[self._sid]
        return out
