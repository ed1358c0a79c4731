"""URDF in and out, pure Python (``xml.etree``/``expat``), SI like URDF itself.

:func:`read_urdf` reads the chain from ``base`` to ``tip`` into a
:class:`~calib.kinematics.model.RobotModel` (:mod:`calib.io.robot_tree`,
:mod:`calib.kinematics.joint_chain`). URDF's origin ``rpy`` is fixed-axis
roll-pitch-yaw, ``R = Rz(yaw) Ry(pitch) Rx(roll)``: the ZYX triple of
thesis eq. 2.3 in the order ``(phi3, phi2, phi1)``.

:func:`write_urdf` writes a model back with the names of ``model.chain``
(zero offsets folded into the joint origins; each site a fixed child link
named after it). Limits and link geometry: only what the model holds.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from xml.parsers import expat

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.joint_chain import chain_names, file_joints, site_frames
from calib.kinematics.model import RobotModel
from calib.kinematics.transforms import euler_zyx_faithful, matrix_from_euler_zyx, transform

from .atomic import atomic_write_text
from .robot_tree import LinkTree, SiteRequest, TreeJoint, chain_model
from .text import read_text

__all__ = ["parse_xml", "read_urdf", "read_urdf_tree", "urdf_text", "write_urdf"]

_Path = str | os.PathLike
_XACRO = "http://www.ros.org/wiki/xacro"


def parse_xml(text: str, path: str) -> tuple[ET.Element, dict[int, int]]:
    """Parse XML text, remembering the line of every element.

    Parameters
    ----------
    text : str
        The document.
    path : str
        The file, for messages.

    Returns
    -------
    root : xml.etree.ElementTree.Element
    lines : dict of int to int
        ``id(element)`` -> 1-based line of its start tag (valid while ``root`` lives).

    Raises
    ------
    CalibInputError
        If the text is not well-formed XML, with file and line.
    """
    builder = ET.TreeBuilder()
    lines: dict[int, int] = {}
    parser = expat.ParserCreate()

    def start(tag, attrs):
        lines[id(builder.start(tag, attrs))] = parser.CurrentLineNumber

    parser.StartElementHandler = start
    parser.EndElementHandler = builder.end
    parser.CharacterDataHandler = builder.data
    try:
        parser.Parse(text, True)
    except expat.ExpatError as exc:
        msg = f"not well-formed XML: {expat.ErrorString(exc.code)} at column {exc.offset + 1}"
        raise CalibInputError(msg, path=path, line=exc.lineno) from None
    return builder.close(), lines


class _Reader:
    def __init__(self, path: str, lines: dict[int, int]) -> None:
        self.path, self.lines = path, lines

    def fail(self, el: ET.Element, msg: str) -> CalibInputError:
        return CalibInputError(f"{self.describe(el)}: {msg}", path=self.path, line=self.line(el))

    def line(self, el: ET.Element) -> int | None:
        return self.lines.get(id(el))

    @staticmethod
    def describe(el: ET.Element) -> str:
        name = el.get("name")
        return f"<{el.tag} name={name!r}>" if name is not None else f"<{el.tag}>"

    def numbers(self, el: ET.Element, attr: str, count: int, default: str) -> np.ndarray:
        text = el.get(attr, default)
        try:
            vals = [float(t) for t in text.split()]
        except ValueError:
            vals = []
        if len(vals) != count or not all(math.isfinite(v) for v in vals):
            raise self.fail(el, f"{attr}={text!r}: expected {count} finite numbers")
        return np.array(vals)

    def number(self, el: ET.Element, attr: str, default: float) -> float:
        text = el.get(attr)
        if text is None:
            return default
        try:
            v = float(text)
        except ValueError:
            v = math.nan
        if math.isnan(v):
            raise self.fail(el, f"{attr}={text!r}: expected a number")
        return v

    def name(self, el: ET.Element, what: str) -> str:
        name = el.get("name")
        if not name or name != name.strip():
            raise self.fail(el, f'expected a name="..." attribute naming the {what}')
        return name

    def child_link(self, joint: ET.Element, tag: str) -> str:
        found = joint.findall(tag)
        if len(found) != 1 or not found[0].get("link"):
            raise self.fail(joint, f'expected one <{tag} link="..."/> element')
        return str(found[0].get("link"))

    def joint(self, el: ET.Element) -> TreeJoint:
        name = self.name(el, "joint")
        jtype = el.get("type")
        known = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
        if jtype not in known:
            raise self.fail(el, f"type={jtype!r}: expected one of {', '.join(known)}")
        parent, child = self.child_link(el, "parent"), self.child_link(el, "child")
        origin = np.eye(4)
        for o in el.findall("origin"):
            xyz = self.numbers(o, "xyz", 3, "0 0 0")
            rpy = self.numbers(o, "rpy", 3, "0 0 0")
            origin = transform(matrix_from_euler_zyx(rpy[::-1]), xyz)
        axis = np.array([1.0, 0.0, 0.0])  # the URDF default
        for a in el.findall("axis"):
            axis = self.numbers(a, "xyz", 3, "1 0 0")
            if jtype != "fixed" and not np.linalg.norm(axis) > 0:
                raise self.fail(a, "xyz: expected a nonzero axis")
        lower, upper = -math.inf, math.inf
        for lim in el.findall("limit"):
            if jtype in ("revolute", "prismatic"):
                lower, upper = self.number(lim, "lower", 0.0), self.number(lim, "upper", 0.0)
                if lower > upper:
                    raise self.fail(lim, f"lower {lower} > upper {upper}")
        return TreeJoint(
            name,
            str(jtype),
            parent,
            child,
            origin,
            axis,
            self.describe(el),
            self.line(el),
            lower,
            upper,
            mimic=el.find("mimic") is not None,
        )


def read_urdf_tree(path: _Path) -> LinkTree:
    """The links and joints of a URDF file.

    Parameters
    ----------
    path : str or path-like
        The ``.urdf`` file (UTF-8).

    Returns
    -------
    LinkTree

    Raises
    ------
    CalibInputError
        For a file that is not XML or not URDF, or a malformed ``<link>`` or
        ``<joint>``, naming the file, line and element.
    """
    path = str(path)
    root, lines = parse_xml(read_text(path), path)
    r = _Reader(path, lines)
    if root.tag != "robot":
        raise CalibInputError(
            f"expected a URDF <robot> root element, got <{root.tag}>", path=path, line=1
        )
    for el in root.iter():
        if el.tag.startswith(("xacro:", "{" + _XACRO)):
            raise r.fail(el, "xacro macros found; expand the file with `xacro` first")
    links: dict[str, int | None] = {}
    for el in root.findall("link"):
        name = r.name(el, "link")
        if name in links:
            raise r.fail(el, f"link {name!r} is defined twice (first on line {links[name]})")
        links[name] = r.line(el)
    joints: list[TreeJoint] = []
    seen: dict[str, int | None] = {}
    for el in root.findall("joint"):
        j = r.joint(el)
        if j.name in seen:
            raise r.fail(el, f"joint {j.name!r} is defined twice (first on line {seen[j.name]})")
        seen[j.name] = r.line(el)
        joints.append(j)
    if not links:
        raise CalibInputError("<robot>: expected <link> elements, found none", path=path)
    return LinkTree(path, root.get("name") or Path(path).stem, links, tuple(joints))


def read_urdf(
    path: _Path,
    *,
    base: str | None = None,
    tip: str | None = None,
    sites: Sequence[SiteRequest] = (),
    length_unit: str = "m",
    angle_unit: str = "rad",
) -> RobotModel:
    """Import the chain from ``base`` to ``tip`` of a URDF file.

    Revolute and continuous joints become ``R``, prismatic ``P``; every joint
    axis is turned onto z by a fixed rotation absorbed into the neighbouring
    shape transforms, fixed joints are folded into them
    (:mod:`calib.kinematics.joint_chain`). Transducers are nominal: ``k = 1``,
    ``theta0 = 0`` (readings = URDF joint positions, rad or m).

    Parameters
    ----------
    path : str or path-like
        The ``.urdf`` file.
    base, tip : str, optional
        Links: see :func:`calib.io.robot_tree.chain_model` for the defaults.
    sites : sequence of SiteRequest
        Measurement sites (default link: the tip).
    length_unit, angle_unit : str, optional
        Units of the model file that will be written (values are SI inside).

    Returns
    -------
    RobotModel
        With ``chain`` holding the URDF's joint and link names.

    Raises
    ------
    CalibInputError
        One line naming the file and the element (:func:`read_urdf_tree`,
        :func:`calib.io.robot_tree.chain_model`).
    """
    tree = read_urdf_tree(path)
    return chain_model(
        tree, base=base, tip=tip, sites=sites, length_unit=length_unit, angle_unit=angle_unit
    )


# -- writing -------------------------------------------------------------------------


def _num(values) -> str:
    return " ".join(repr(float(v) + 0.0) for v in np.ravel(values))


def _origin(parent: ET.Element, T: np.ndarray) -> None:
    rpy = euler_zyx_faithful(T[:3, :3])[::-1]
    ET.SubElement(parent, "origin", xyz=_num(T[:3, 3]), rpy=_num(rpy))


def _fixed(root: ET.Element, name: str, parent: str, child: str, T: np.ndarray) -> None:
    j = ET.SubElement(root, "joint", name=name, type="fixed")
    ET.SubElement(j, "parent", link=parent)
    ET.SubElement(j, "child", link=child)
    _origin(j, T)


def urdf_text(model: RobotModel, *, comment: str = "") -> str:
    """The model as URDF text (see :func:`write_urdf`).

    Parameters
    ----------
    model : RobotModel
        SI values; names from ``model.chain`` (or :func:`calib.kinematics.joint_chain.chain_names`).
    comment : str, optional
        Written as an XML comment at the top.

    Returns
    -------
    str

    Raises
    ------
    ValueError
        If a site's name (or its joint ``<site>_joint``) is already a link or joint name.
    """
    names = chain_names(model)
    joints, tip_origin = file_joints(model)
    used = {names.base, names.tip, *names.links, *names.joints}
    root = ET.Element("robot", name=model.name)
    ET.SubElement(root, "link", name=names.base)
    parent = names.base
    for j in joints:
        is_r = j.kind == "R"
        limited = math.isfinite(j.lower) and math.isfinite(j.upper)
        jtype = ("revolute" if limited else "continuous") if is_r else "prismatic"
        el = ET.SubElement(root, "joint", name=j.name, type=jtype)
        ET.SubElement(el, "parent", link=parent)
        ET.SubElement(el, "child", link=j.child)
        _origin(el, j.origin)
        ET.SubElement(el, "axis", xyz=_num(j.axis))
        if limited:
            ET.SubElement(
                el, "limit", lower=_num(j.lower), upper=_num(j.upper), effort="0", velocity="0"
            )
        ET.SubElement(root, "link", name=j.child)
        parent = j.child
    if names.tip != names.links[-1]:
        tip_joint = f"{names.links[-1]}_to_{names.tip}"
        if tip_joint in used:
            raise ValueError(f"joint name {tip_joint!r} is already used")
        used.add(tip_joint)
        _fixed(root, tip_joint, parent, names.tip, tip_origin)
        ET.SubElement(root, "link", name=names.tip)
    for sf in site_frames(model):
        joint = f"{sf.site.name}_joint"
        for name in (sf.site.name, joint):
            if name in used:
                raise ValueError(f"site {sf.site.name!r}: name {name!r} is already used")
            used.add(name)
        _fixed(root, joint, sf.link, sf.site.name, sf.origin)
        ET.SubElement(root, "link", name=sf.site.name)
    ET.indent(root, space="  ")
    head = '<?xml version="1.0"?>\n'
    if comment:
        head += f"<!-- {comment.replace('--', '- -')} -->\n"
    return head + ET.tostring(root, encoding="unicode") + "\n"


def write_urdf(model: RobotModel, path: _Path, *, comment: str = "") -> Path:
    """Write the model as a URDF file, atomically.

    Joints keep the names of ``model.chain`` (``joint<i>`` without one); joint
    origins carry the zero offsets ``theta0`` (``O_i = A_(i-1) S_i J_i(theta0_i)
    A_i^T``, :mod:`calib.kinematics.joint_chain`), so URDF joint positions
    ``q = theta - theta0 = k V`` give the model's pose: exact for ``k = 1``,
    which URDF cannot express otherwise (see
    :func:`calib.kinematics.joint_chain.unwritable_terms`). The tip, when
    it is not the last joint's link, is a fixed child; each site a fixed child
    link named after it (joint ``<site>_joint``). Numbers in full precision.
    The file is kinematic only: links carry no inertia or geometry, limits
    carry ``effort="0" velocity="0"`` (calbench does not know them), a joint
    without limits is ``continuous`` (R) or a ``prismatic`` without ``<limit>``.

    Parameters
    ----------
    model : RobotModel
        The (calibrated) robot, SI.
    path : str or path-like
        The ``.urdf`` file to write.
    comment : str, optional
        XML comment written at the top.

    Returns
    -------
    Path
        ``path``.
    """
    text = urdf_text(model, comment=comment)
    atomic_write_text(path, text)
    return Path(path)
