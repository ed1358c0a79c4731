"""Robot-file joints (origin, axis) <-> shape/pair chains, both ways.

A robot file (URDF, MJCF, a DH table) describes joint ``i`` by a fixed
``origin`` ``O_i`` (parent link frame -> joint frame, fixed joints already
folded in) and a unit ``axis`` ``a_i`` in the child link frame; the child link
moves by ``O_i Rot(a_i, q_i)`` (revolute) or ``O_i Trans(a_i q_i)``
(prismatic). With the fixed rotation ``A_i`` that takes ``z`` to ``a_i``
(:func:`~calib.kinematics.transforms.rotation_z_to`), ``Rot(a_i, q) = A_i
Rz(q) A_i^T``, so the chain is the shape/pair chain of thesis eq. 2.2 with

``S_1 = O_1 A_1``, ``S_i = A_(i-1)^T O_i A_i``, ``S_(n+1) = A_n^T T_tip``

(``T_tip``: last child link -> tip link). The frame of slot ``i`` is the child
link's frame turned by ``A_i``. Export inverts this with the zero offsets
folded in: ``O_i = A_(i-1) S_i J_i(theta0_i) A_i^T``, so a file joint position
``q_i = k_i V_i`` gives the calibrated pose (exact for ``k = 1``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from calib.kinematics.model import ChainNames, RobotModel, Site
from calib.kinematics.transforms import (
    euler_zyx_faithful,
    rot_z,
    rotation_z_to,
    shape_transform,
    transform,
)

__all__ = [
    "FileJoint",
    "SiteFrame",
    "chain_names",
    "file_joints",
    "model_from_file_joints",
    "nearest_unit_gain",
    "site_frames",
    "unwritable_terms",
]


@dataclass(frozen=True, eq=False)
class FileJoint:
    """One movable joint of a robot file, fixed joints before it folded in.

    Attributes
    ----------
    name : str
        Joint name in the file.
    kind : str
        ``"R"`` (revolute, continuous, hinge) or ``"P"`` (prismatic, slide).
    child : str
        Name of the link the joint moves.
    origin : array, shape (4, 4)
        Parent link frame -> joint frame at ``q = 0`` [m].
    axis : array, shape (3,)
        Unit axis in the joint (child link) frame.
    lower, upper : float
        Limits of ``q`` [rad] or [m]; ``-inf``/``inf`` when none.
    """

    name: str
    kind: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float = -math.inf
    upper: float = math.inf

    def __post_init__(self) -> None:
        a = np.asarray(self.axis, dtype=float)
        norm = float(np.linalg.norm(a))
        if a.shape != (3,) or not np.isfinite(norm) or norm == 0.0:
            raise ValueError(f"joint {self.name!r}: axis must be a nonzero 3-vector")
        object.__setattr__(self, "axis", a / norm)
        object.__setattr__(self, "origin", np.asarray(self.origin, dtype=float))


@dataclass(frozen=True, eq=False)
class SiteFrame:
    """Where an exporter attaches a site: a fixed child of a file link.

    Attributes
    ----------
    site : Site
        The model's site.
    link : str
        File link the site's fixed joint hangs from.
    origin : array, shape (4, 4)
        Link frame -> site frame (oriented as the site's slot frame) [m].
    """

    site: Site
    link: str
    origin: np.ndarray = field(default_factory=lambda: np.eye(4))


def _shape_row(S: np.ndarray) -> np.ndarray:
    return np.concatenate([S[:3, 3], euler_zyx_faithful(S[:3, :3])])


def _rot4(A: np.ndarray) -> np.ndarray:
    return transform(A, np.zeros(3))


def model_from_file_joints(
    name: str,
    base: str,
    tip: str,
    joints: Sequence[FileJoint],
    tip_origin: np.ndarray,
    sites: Sequence[tuple[str, int, np.ndarray]] = (),
    *,
    length_unit: str = "m",
    angle_unit: str = "rad",
) -> RobotModel:
    """The shape/pair model of a robot file's chain (module doc), ``k = 1``, ``theta0 = 0``.

    Parameters
    ----------
    name : str
        Robot name.
    base, tip : str
        Links whose frames are the world frame and slot ``n + 1``.
    joints : sequence of FileJoint
        The ``n`` movable joints from base to tip.
    tip_origin : array, shape (4, 4)
        Child link of the last joint -> tip link [m].
    sites : sequence of (str, int, array (3,))
        Site name, link index (``i`` = child link of joint ``i``, 1..n, or
        ``n + 1`` = the tip link) and coordinates in that link's frame [m].
    length_unit, angle_unit : str, optional
        Units of the model file that will be written.

    Returns
    -------
    RobotModel
        With :class:`ChainNames` (names, axes, limits) of the file.
    """
    n = len(joints)
    A = [np.eye(3)] + [rotation_z_to(j.axis) for j in joints]
    shape = np.empty((n + 1, 6))
    for i, j in enumerate(joints):
        shape[i] = _shape_row(_rot4(A[i].T) @ j.origin @ _rot4(A[i + 1]))
    shape[n] = _shape_row(_rot4(A[n].T) @ np.asarray(tip_origin, dtype=float))
    model_sites = []
    for site_name, link, xyz in sites:
        x = np.asarray(xyz, dtype=float)
        model_sites.append(Site(site_name, link, A[link].T @ x if link <= n else x))
    chain = ChainNames(
        base,
        tip,
        tuple(j.name for j in joints),
        tuple(j.child for j in joints),
        np.array([j.axis for j in joints]).reshape(n, 3),
        np.array([j.lower for j in joints]),
        np.array([j.upper for j in joints]),
    )
    letters = "".join(j.kind for j in joints)
    return RobotModel(
        name,
        letters,
        shape,
        np.zeros(n),
        np.ones(n),
        sites=tuple(model_sites),
        length_unit=length_unit,
        angle_unit=angle_unit,
        chain=chain,
    )


def chain_names(model: RobotModel) -> ChainNames:
    """``model.chain``, or the names of ``bench.robot.mjcf`` for a model without one.

    Defaults: base ``world``, joints ``joint1 .. joint<n>``, links ``link1 ..
    link<n>``, tip ``ee``, every axis ``z``, no limits.

    Parameters
    ----------
    model : RobotModel
        The robot [SI].

    Returns
    -------
    ChainNames
    """
    if model.chain is not None:
        return model.chain
    n = model.n_joints
    return ChainNames(
        "world",
        "ee",
        tuple(f"joint{i}" for i in range(1, n + 1)),
        tuple(f"link{i}" for i in range(1, n + 1)),
        np.tile([0.0, 0.0, 1.0], (n, 1)),
        np.full(n, -math.inf),
        np.full(n, math.inf),
    )


def file_joints(model: RobotModel) -> tuple[list[FileJoint], np.ndarray]:
    """The model's joints as robot-file joints, zero offsets folded into the origins.

    ``O_i = A_(i-1) S_i J_i(theta0_i) A_i^T`` and ``T_tip = A_n S_(n+1)`` (module
    doc): a file joint position ``q_i`` places the links as the model does at
    ``theta_i = q_i + theta0_i``. Limits are those of ``model.chain`` unchanged:
    they bound the file's joint position, which is the reading (a controller's
    limits do not move when the robot is calibrated).

    Parameters
    ----------
    model : RobotModel
        The robot [SI].

    Returns
    -------
    joints : list of FileJoint
        One per model joint, named by :func:`chain_names`.
    tip_origin : array, shape (4, 4)
        Child link of the last joint -> tip link [m].
    """
    names = chain_names(model)
    n = model.n_joints
    A = [np.eye(3)] + [rotation_z_to(a) for a in names.axes]
    S = shape_transform(model.shape)
    out = []
    for i in range(n):
        J = np.eye(4)
        if model.joints[i] == "R":
            J[:3, :3] = rot_z(model.theta0[i])
        else:
            J[2, 3] = model.theta0[i]
        origin = _rot4(A[i]) @ S[i] @ J @ _rot4(A[i + 1].T)
        out.append(
            FileJoint(
                names.joints[i],
                model.joints[i],
                names.links[i],
                origin,
                names.axes[i],
                names.lower[i],
                names.upper[i],
            )
        )
    return out, _rot4(A[n]) @ S[n]


def site_frames(model: RobotModel) -> list[SiteFrame]:
    """Where each site hangs in an exported file (a fixed child, oriented as its slot).

    A site of slot ``i <= n`` hangs from link ``links[i - 1]`` at ``A_i
    Trans(xyz)``; one of slot ``n + 1`` from the tip link at ``Trans(xyz)``, or,
    when the tip is the last joint's own link, from it at ``T_tip Trans(xyz)``.

    Parameters
    ----------
    model : RobotModel
        The robot [SI].

    Returns
    -------
    list of SiteFrame
        In the order of ``model.sites``.
    """
    names = chain_names(model)
    n = model.n_joints
    _, tip_origin = file_joints(model)
    out = []
    for s in model.sites:
        if s.link <= n:
            X = _rot4(rotation_z_to(names.axes[s.link - 1]))
            link = names.links[s.link - 1]
        elif names.tip == names.links[-1]:
            X, link = tip_origin, names.tip
        else:
            X, link = np.eye(4), names.tip
        out.append(SiteFrame(s, link, X @ transform(np.eye(3), s.xyz)))
    return out


def unwritable_terms(model: RobotModel) -> list[str]:
    """Transducer terms a robot file cannot hold: ``k != 1`` and nonzero polynomial terms.

    Parameters
    ----------
    model : RobotModel
        The robot [SI].

    Returns
    -------
    list of str
        E.g. ``["k2 = 1.0003 (joint 'elbow')"]``; empty when the file is exact.
    """
    names = chain_names(model)
    out = []
    for j in range(model.n_joints):
        if model.k[j] != 1.0:
            out.append(f"k{j + 1} = {float(model.k[j])!r} (joint {names.joints[j]!r})")
        for d in range(model.poly.shape[1]):
            if model.poly[j, d] != 0.0:
                value = float(model.poly[j, d])
                out.append(f"k{j + 1}_{d + 2} = {value!r} (joint {names.joints[j]!r})")
    return out


def nearest_unit_gain(model: RobotModel) -> tuple[RobotModel, list[str]]:
    """The model a robot file can hold (``k = 1``, no polynomial terms), and what changed.

    URDF and MJCF joints have no transducer gain. For an imported model
    (``model.chain`` set) the readings are the file's joint positions, so the
    file should give the pose at ``theta = k V + theta0`` when fed ``q = V``;
    with ``k = 1`` the zero offset is moved by ``(k - 1) V_mid`` (``V_mid`` the
    middle of the joint's range, 0 without limits), which minimizes the
    largest error ``|k - 1| (upper - lower) / 2`` over the range. A model
    without ``chain`` (readings in transducer units) keeps ``theta0``: its
    file holds ``q = theta - theta0``.

    Parameters
    ----------
    model : RobotModel
        The calibrated robot [SI].

    Returns
    -------
    model : RobotModel
        With ``k = 1``, no polynomial terms, adjusted ``theta0`` (imported models).
    notes : list of str
        One sentence per joint that could not be written exactly; empty if exact.
    """
    terms = unwritable_terms(model)
    if not terms:
        return model, []
    n = model.n_joints
    if model.chain is None:
        note = (
            "the file's joint positions are q = theta - theta0 = k V"
            + (" + poly terms" if np.any(model.poly) else "")
            + f" (joint units), not the readings V: {'; '.join(terms)}"
        )
        return replace(model, k=np.ones(n), poly=np.zeros((n, 0))), [note]
    lo, hi = model.chain.lower, model.chain.upper
    bounded = np.isfinite(lo) & np.isfinite(hi)
    mid = np.zeros(n)
    mid[bounded] = (lo[bounded] + hi[bounded]) / 2
    theta0 = model.theta0 + (model.k - 1.0) * mid
    notes = []
    for j in range(n):
        if model.k[j] == 1.0 and not np.any(model.poly[j]):
            continue
        unit = "rad" if model.joints[j] == "R" else "m"
        worst = (
            f"{abs(model.k[j] - 1.0) * (hi[j] - lo[j]) / 2:.3g} {unit} at the range ends"
            if bounded[j]
            else f"{abs(model.k[j] - 1.0):.3g} {unit} per {unit} of joint motion (no limits)"
        )
        extra = " (polynomial terms dropped)" if np.any(model.poly[j]) else ""
        notes.append(
            f"joint {model.chain.joints[j]!r}: k{j + 1} = {float(model.k[j])!r} written as 1 "
            f"with the zero offset moved by {(model.k[j] - 1.0) * mid[j] + 0.0:.6g} {unit}; "
            f"error up to {worst}{extra}"
        )
    return replace(model, k=np.ones(n), poly=np.zeros((n, 0)), theta0=theta0), notes
