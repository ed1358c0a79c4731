"""The true robot of the lab: every joint origin, the placements and the offsets perturbed.

Spreads are standard deviations of independent Gaussian draws, stated in
:class:`Spreads`. The perturbation acts where a URDF describes the robot (its
joint origins, :mod:`bench.lab.urdf_chain`), plus the two registration
transforms of docs/design.md: the placement of the robot base in the
instrument's frame and of the marker tool on the tip link.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.lab.urdf_chain import UrdfChain, origin_matrix

__all__ = ["Spreads", "TrueRobot", "perturb_robot"]


@dataclass(frozen=True)
class Spreads:
    """Standard deviations of the truth about the nominal robot [SI].

    Attributes
    ----------
    base_xyz, base_rpy : float
        Placement of the base in the instrument frame: 2 mm, 0.2 deg (what a
        rough registration leaves).
    joint_xyz, joint_rpy : float
        Every joint origin of the chain (fixed joints too): 0.2 mm, 0.02 deg
        (machining and assembly).
    tool_xyz, tool_rpy : float
        The marker tool on the tip link: 0.5 mm, 0.1 deg.
    offset_angle, offset_length : float
        Joint zero offsets (revolute, prismatic): 0.05 deg, 0.05 mm.
    gain : float
        Relative error of the joint gains ``k``: 0 unless asked for (1e-4
        with ``calbench lab --gains``).
    """

    base_xyz: float = 2e-3
    base_rpy: float = np.deg2rad(0.2)
    joint_xyz: float = 2e-4
    joint_rpy: float = np.deg2rad(0.02)
    tool_xyz: float = 5e-4
    tool_rpy: float = np.deg2rad(0.1)
    offset_angle: float = np.deg2rad(0.05)
    offset_length: float = 5e-5
    gain: float = 0.0

    def record(self) -> dict:
        """The spreads as a JSON-ready dict (SI: m, rad, relative)."""
        return {k: float(v) for k, v in self.__dict__.items()}


@dataclass(frozen=True, eq=False)
class TrueRobot:
    """A robot as the lab builds it: chain, registration and transducers.

    Attributes
    ----------
    chain : UrdfChain
        Joint origins (perturbed in the truth).
    base_xyz, base_rpy : array, shape (3,)
        Base placement in the instrument frame [m], [rad] (URDF origin convention).
    tool_xyz, tool_rpy : array, shape (3,)
        Marker tool on the tip link [m], [rad].
    offsets, gains : array, shape (n,)
        Joint position ``q = gain * V + offset`` from the controller reading ``V``.
    """

    chain: UrdfChain
    base_xyz: np.ndarray
    base_rpy: np.ndarray
    tool_xyz: np.ndarray
    tool_rpy: np.ndarray
    offsets: np.ndarray
    gains: np.ndarray

    @classmethod
    def nominal(cls, chain: UrdfChain) -> TrueRobot:
        """The robot as its URDF says: no registration error, ``q = V``."""
        n, z = len(chain.movable), np.zeros(3)
        return cls(chain, z, z, z, z, np.zeros(n), np.ones(n))

    def joint_positions(self, V: np.ndarray) -> np.ndarray:
        """``q = gain * V + offset`` [rad, m], shape like ``V`` (N, n)."""
        return self.gains * np.atleast_2d(np.asarray(V, float)) + self.offsets

    @property
    def T_world_base(self) -> np.ndarray:
        """4x4 placement of the base link in the instrument frame."""
        return origin_matrix(self.base_xyz, self.base_rpy)

    @property
    def T_tip_tool(self) -> np.ndarray:
        """4x4 placement of the marker tool on the tip link."""
        return origin_matrix(self.tool_xyz, self.tool_rpy)

    def record(self) -> dict:
        """The truth as a JSON-ready dict (SI), joints by URDF name."""
        return {
            "base_placement": {"xyz_m": _l(self.base_xyz), "rpy_rad": _l(self.base_rpy)},
            "tool_placement": {"xyz_m": _l(self.tool_xyz), "rpy_rad": _l(self.tool_rpy)},
            "joint_origins": {
                j.name: {"xyz_m": _l(j.xyz), "rpy_rad": _l(j.rpy)} for j in self.chain.joints
            },
            "joint_offsets": {
                j.name: float(o) for j, o in zip(self.chain.movable, self.offsets, strict=True)
            },
            "joint_gains": {
                j.name: float(g) for j, g in zip(self.chain.movable, self.gains, strict=True)
            },
        }


def _l(v: np.ndarray) -> list[float]:
    return [float(x) for x in v]


def perturb_robot(chain: UrdfChain, rng: np.random.Generator, spreads: Spreads) -> TrueRobot:
    """The true robot drawn about the nominal ``chain``.

    Parameters
    ----------
    chain : UrdfChain
        Nominal joint origins.
    rng : numpy.random.Generator
        Draws, in this order: base, joint origins (base to tip, xyz then rpy),
        tool, offsets, gains.
    spreads : Spreads

    Returns
    -------
    TrueRobot
    """
    s = spreads
    base_xyz = s.base_xyz * rng.standard_normal(3)
    base_rpy = s.base_rpy * rng.standard_normal(3)
    xyz = np.array([j.xyz for j in chain.joints])
    rpy = np.array([j.rpy for j in chain.joints])
    xyz = xyz + s.joint_xyz * rng.standard_normal(xyz.shape)
    rpy = rpy + s.joint_rpy * rng.standard_normal(rpy.shape)
    tool_xyz = s.tool_xyz * rng.standard_normal(3)
    tool_rpy = s.tool_rpy * rng.standard_normal(3)
    kinds = [j.kind for j in chain.movable]
    sd = np.array([s.offset_length if k == "prismatic" else s.offset_angle for k in kinds])
    offsets = sd * rng.standard_normal(len(kinds))
    gains = 1.0 + s.gain * rng.standard_normal(len(kinds))
    return TrueRobot(
        chain.with_origins(xyz, rpy), base_xyz, base_rpy, tool_xyz, tool_rpy, offsets, gains
    )
