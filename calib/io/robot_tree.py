"""A robot file's link tree, and the one base-to-tip chain calbench calibrates.

URDF (:mod:`calib.io.urdf`) and MJCF (``bench.robot.mjcf_import``) both read
into a :class:`LinkTree`; :func:`chain_model` picks the chain from ``base`` to
``tip``, folds fixed joints into the origins around the movable ones and
builds the shape/pair model (:mod:`calib.kinematics.joint_chain`). Every
problem is a one-line :class:`CalibInputError` naming the file and the element.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.joint_chain import FileJoint, model_from_file_joints
from calib.kinematics.model import RobotModel

__all__ = ["LinkTree", "SiteRequest", "TreeJoint", "chain_model"]

#: joint types of a tree and the shape/pair letter of the movable ones
MOVABLE = {"revolute": "R", "continuous": "R", "hinge": "R", "prismatic": "P", "slide": "P"}


@dataclass(frozen=True, eq=False)
class TreeJoint:
    """A joint of the file: the parent link moves the child by ``origin J(q) post``.

    Attributes
    ----------
    name : str
        Joint name.
    type : str
        ``revolute``, ``continuous``, ``prismatic``, ``fixed`` (URDF) or
        ``hinge``, ``slide`` (MJCF); anything else (``floating``, ``planar``,
        ``ball``, ``free``) is refused on the chain.
    parent, child : str
        Link names.
    origin : array, shape (4, 4)
        Parent link frame -> joint frame at ``q = 0`` [m].
    axis : array, shape (3,)
        Joint axis in the joint frame.
    element : str
        How messages name the joint, e.g. ``"<joint name='elbow'>"``.
    line : int or None
        Line of the element in the file.
    lower, upper : float
        Limits of ``q`` [rad] or [m] (infinite: none).
    mimic : bool
        Whether the joint copies another one (refused on the chain).
    post : array, shape (4, 4)
        Joint frame after the motion -> child link frame (MJCF joint anchors).
    """

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    element: str
    line: int | None = None
    lower: float = -math.inf
    upper: float = math.inf
    mimic: bool = False
    post: np.ndarray = field(default_factory=lambda: np.eye(4))


@dataclass(frozen=True)
class SiteRequest:
    """A site asked for on import (``--site NAME=x,y,z[@LINK]``).

    Attributes
    ----------
    name : str
        Site name.
    xyz : tuple of float
        Coordinates in the link's frame [m].
    link : str or None
        Link of the file; ``None`` for the tip.
    """

    name: str
    xyz: tuple[float, float, float]
    link: str | None = None


@dataclass(frozen=True, eq=False)
class LinkTree:
    """Links and joints of a robot file.

    Attributes
    ----------
    path : str
        The file, for messages.
    name : str
        Robot name.
    links : dict of str to int or None
        Link name -> line of its element.
    joints : tuple of TreeJoint
        Every joint, in file order.
    """

    path: str
    name: str
    links: dict[str, int | None]
    joints: tuple[TreeJoint, ...]

    def fail(self, message: str, line: int | None = None) -> CalibInputError:
        """A :class:`CalibInputError` naming the file (and line)."""
        return CalibInputError(message, path=self.path, line=line)

    def parent_joint(self) -> dict[str, TreeJoint]:
        """Child link -> the joint that moves it (each link has at most one)."""
        out: dict[str, TreeJoint] = {}
        for j in self.joints:
            for end in (j.parent, j.child):
                if end not in self.links:
                    raise self.fail(f"{j.element}: link {end!r} is not defined", j.line)
            if j.child in out:
                first = out[j.child].element
                raise self.fail(
                    f"{j.element}: link {j.child!r} already has parent joint {first}; "
                    "expected a tree",
                    j.line,
                )
            out[j.child] = j
        return out


def _path_up(tree: LinkTree, parents: dict[str, TreeJoint], link: str) -> list[TreeJoint]:
    """Joints from the root down to ``link``."""
    out: list[TreeJoint] = []
    seen = {link}
    while link in parents:
        j = parents[link]
        out.append(j)
        link = j.parent
        if link in seen:
            raise tree.fail(f"{j.element}: the joints form a loop through link {link!r}", j.line)
        seen.add(link)
    return out[::-1]


def _movable_count(path: list[TreeJoint]) -> int:
    return sum(j.type in MOVABLE for j in path)


def _pick_base(tree: LinkTree, parents: dict[str, TreeJoint], base: str | None) -> str:
    if base is not None:
        if base not in tree.links:
            raise tree.fail(f"--base {base!r}: no such link (links: {_some(tree.links)})")
        return base
    roots = [name for name in tree.links if name not in parents]
    if not roots:  # every link has a parent: the joints form a loop
        _path_up(tree, parents, next(iter(tree.links)))
    if len(roots) != 1:
        raise tree.fail(f"several root links ({_some(roots)}); pick one with --base")
    return roots[0]


def _some(names) -> str:
    names = list(names)
    return ", ".join(names[:8]) + (f", ... ({len(names)} in all)" if len(names) > 8 else "")


def _pick_tip(tree: LinkTree, parents: dict[str, TreeJoint], base: str, tip: str | None) -> str:
    if tip is not None:
        if tip not in tree.links:
            raise tree.fail(f"--tip {tip!r}: no such link (links: {_some(tree.links)})")
        return tip
    has_child = {j.parent for j in tree.joints}
    leaves = []
    for name in tree.links:
        if name in has_child:
            continue
        path = _path_up(tree, parents, name)
        parents_on_path = [j.parent for j in path]
        if base in parents_on_path:
            start = parents_on_path.index(base)
            leaves.append((_movable_count(path[start:]), name))
    if not leaves:
        raise tree.fail(f"link {base!r} has no child links; name the tip with --tip")
    most = max(c for c, _ in leaves)
    best = [name for c, name in leaves if c == most]
    if len(best) != 1:
        raise tree.fail(
            f"several chains from {base!r} with {most} movable joints end in {_some(best)}; "
            "pick one with --tip"
        )
    return best[0]


def _chain(tree: LinkTree, parents: dict[str, TreeJoint], base: str, tip: str) -> list[TreeJoint]:
    path = _path_up(tree, parents, tip)
    above = [j.parent for j in path]
    if tip == base or base not in above:
        raise tree.fail(
            f"--tip {tip!r}: the link is not below --base {base!r} "
            f"(the branch from {base!r} does not lead to the tip)"
        )
    path = path[above.index(base) :]
    for j in path:
        if j.mimic:
            raise tree.fail(
                f"{j.element}: mimic joints are not supported on the calibrated chain "
                "(each joint needs its own reading)",
                j.line,
            )
        if j.type != "fixed" and j.type not in MOVABLE:
            raise tree.fail(
                f"{j.element}: {j.type} joints are not supported on the chain from {base!r} to "
                f"{tip!r}; expected revolute, continuous, prismatic or fixed (pick another "
                "--base/--tip)",
                j.line,
            )
    if _movable_count(path) == 0:
        raise tree.fail(f"no movable joint between {base!r} and {tip!r}")
    return path


def _site_place(
    tree: LinkTree, parents: dict[str, TreeJoint], chain: list[TreeJoint], site: SiteRequest
) -> tuple[int, np.ndarray]:
    """Slot and the transform (slot's joint frame -> site link) of a requested site."""
    link = site.link
    assert link is not None
    if link not in tree.links:
        raise tree.fail(f"--site {site.name}@{link}: no such link (links: {_some(tree.links)})")
    on_chain = {j.child: i for i, j in enumerate(chain)}
    base = chain[0].parent
    T = np.eye(4)
    while link not in on_chain:
        if link == base:
            raise tree.fail(
                f"--site {site.name}@{site.link}: the link is fixed to the base {base!r} and "
                "does not move with the robot; expected a link of the chain"
            )
        j = parents.get(link)
        if j is None or j.type != "fixed":
            why = f"joint {j.name!r} moves it" if j is not None else "it is not connected"
            raise tree.fail(
                f"--site {site.name}@{site.link}: the link is on a branch that does not lead "
                f"to the tip ({why})"
            )
        T = j.origin @ j.post @ T
        link = j.parent
    # walk back down the chain to the last movable joint at or above ``link``
    i = on_chain[link]
    while chain[i].type == "fixed":
        j = chain[i]
        T = j.origin @ j.post @ T
        i -= 1
        if i < 0:
            raise tree.fail(
                f"--site {site.name}@{site.link}: the link is fixed to the base {base!r}; "
                "expected a link that moves"
            )
    slot = sum(j.type in MOVABLE for j in chain[: i + 1])
    return slot, chain[i].post @ T


def chain_model(
    tree: LinkTree,
    *,
    base: str | None = None,
    tip: str | None = None,
    sites: Sequence[SiteRequest] = (),
    length_unit: str = "m",
    angle_unit: str = "rad",
) -> RobotModel:
    """The shape/pair model of the chain from ``base`` to ``tip`` of a link tree.

    Parameters
    ----------
    tree : LinkTree
        The file's links and joints.
    base : str, optional
        Link whose frame is the world frame; default the tree's single root.
    tip : str, optional
        Link whose frame is slot ``n + 1``; default the one leaf below ``base``
        with the most movable joints on its path.
    sites : sequence of SiteRequest
        Sites on the tip (``link=None``) or on a link fixed to a chain link.
    length_unit, angle_unit : str, optional
        Units of the model file that will be written.

    Returns
    -------
    RobotModel
        ``k = 1``, ``theta0 = 0``, names of the file (:class:`ChainNames`).

    Raises
    ------
    CalibInputError
        For a missing link, a tip not below the base, a floating, planar or
        mimic joint on the chain, a loop, a link with two parents.
    """
    parents = tree.parent_joint()
    base = _pick_base(tree, parents, base)
    tip = _pick_tip(tree, parents, base, tip)
    chain = _chain(tree, parents, base, tip)
    joints: list[FileJoint] = []
    T = np.eye(4)  # last joint's frame (after its motion) -> current link
    for j in chain:
        if j.type == "fixed":
            T = T @ j.origin @ j.post
            continue
        try:
            fj = FileJoint(j.name, MOVABLE[j.type], j.child, T @ j.origin, j.axis, j.lower, j.upper)
        except ValueError as exc:
            raise tree.fail(f"{j.element}: {exc}", j.line) from None
        joints.append(fj)
        T = j.post
    n = len(joints)
    placed = []
    for s in sites:
        if s.link is None or s.link == tip:
            placed.append((s.name, n + 1, np.array(s.xyz, dtype=float)))
            continue
        slot, X = _site_place(tree, parents, chain, s)
        placed.append((s.name, slot, X[:3, :3] @ np.array(s.xyz) + X[:3, 3]))
    names = [s.name for s in sites]
    for s in sites:
        if names.count(s.name) > 1:
            raise tree.fail(f"--site {s.name}: the name is given twice")
        if s.name in tree.links or s.name in {j.name for j in tree.joints}:
            raise tree.fail(f"--site {s.name}: the name is already a link or joint of the file")
    try:
        return model_from_file_joints(
            tree.name,
            base,
            tip,
            joints,
            T,
            placed,
            length_unit=length_unit,
            angle_unit=angle_unit,
        )
    except ValueError as exc:
        raise tree.fail(str(exc)) from None
