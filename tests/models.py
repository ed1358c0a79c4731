"""Plain builder functions for the robot models used by the tests.

Every builder takes values in the units a person would write them in (inches
and degrees for the GE A4, metres and radians otherwise) and converts them to
SI itself, so the tests do not depend on any unit handling inside ``calib``.
"""

from __future__ import annotations

import numpy as np

from calib.kinematics.model import RobotModel, Site

IN = 0.0254  # metres per inch
DEG = np.pi / 180.0  # radians per degree


def si_shape(shape_file: np.ndarray, length: float, angle: float) -> np.ndarray:
    """Shape rows ``(a, b, c, alpha, beta, gamma)`` in file units -> SI."""
    shape = np.array(shape_file, dtype=float)
    shape[:, :3] *= length
    shape[:, 3:] *= angle
    return shape


def joint_factors(joints: str, length: float, angle: float) -> np.ndarray:
    """SI value per file unit of each joint variable (angle for R, length for P)."""
    return np.array([angle if j == "R" else length for j in joints])


# -- planar and single-joint chains ------------------------------------------------


def planar_2r(l1: float, l2: float) -> RobotModel:
    """Planar 2R arm: ``T = Rz(t1) Trans_x(l1) Rz(t2) Trans_x(l2)``; readings in rad."""
    shape = np.zeros((3, 6))
    shape[1, 0] = l1
    shape[2, 0] = l2
    return RobotModel(
        "planar-2R",
        "RR",
        shape,
        np.zeros(2),
        np.ones(2),
        sites=(Site("tip", 3, np.zeros(3)), Site("elbow", 2, np.zeros(3))),
    )


def single_prismatic(theta0: float = 0.0, k: float = 1.0) -> RobotModel:
    """One prismatic joint with identity shape matrices."""
    return RobotModel(
        "P", "P", np.zeros((2, 6)), [theta0], [k], sites=(Site("tip", 2, np.zeros(3)),)
    )


# -- GE A4 SCARA ------------------------------------------------------------------

#: Table 2.2 initial estimates, inches and degrees, one row per shape slot.
A4_SHAPE_FILE = np.array(
    [
        [15.080, -8.500, 10.540, 0.0, 0.0, 0.0],
        [0.0, 15.750, 0.0, 0.0, 0.0, 0.0],
        [0.0, 11.810, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 1.500, 0.0, 0.0, 0.0],
        [0.875, -0.125, 3.000, 171.0, 0.0, 90.0],
    ]
)
#: theta0 in degrees / inches (joint 3 is prismatic).
A4_THETA0_FILE = np.array([90.0, -117.0, 0.250, 200.0])


def a4(
    shape_file: np.ndarray | None = None,
    theta0_file: np.ndarray | None = None,
    k_file: np.ndarray | None = None,
    poly_file: np.ndarray | None = None,
    sites: tuple[Site, ...] = (),
) -> RobotModel:
    """GE A4 (``RRPR``) from file-unit values (in, deg); readings in deg / in.

    ``k_file`` is in joint file units per reading (1 -> readings are joint
    increments in degrees or inches); ``poly_file[j, d]`` is the coefficient of
    ``V_j ** (d + 2)`` in the same joint file units.
    """
    joints = "RRPR"
    shape_file = A4_SHAPE_FILE if shape_file is None else shape_file
    theta0_file = A4_THETA0_FILE if theta0_file is None else theta0_file
    k_file = np.ones(4) if k_file is None else k_file
    f = joint_factors(joints, IN, DEG)
    poly = np.zeros((4, 0)) if poly_file is None else np.asarray(poly_file) * f[:, None]
    return RobotModel(
        "GE A4",
        joints,
        si_shape(shape_file, IN, DEG),
        np.asarray(theta0_file) * f,
        np.asarray(k_file) * f,
        poly=poly,
        sites=sites,
        length_unit="in",
        angle_unit="deg",
    )


def a4_perturbed(rng: np.random.Generator) -> RobotModel:
    """The A4 with every parameter perturbed (no value exactly zero), cubic transducers.

    Sites: one estimated and one fixed on link 2 (the forearm), one estimated
    and one fixed on the end effector (slot 5).
    """
    shape = A4_SHAPE_FILE + rng.uniform(-1, 1, (5, 6)) * np.array([0.2, 0.2, 0.2, 2, 2, 2])
    theta0 = A4_THETA0_FILE + rng.uniform(-2, 2, 4)
    k = 1.0 + rng.uniform(-0.02, 0.02, 4)
    # contributions of ~1e-3 .. 1e-2 degree at readings of ~100 units
    poly = np.column_stack([rng.uniform(-1e-5, 1e-5, 4), rng.uniform(-1e-7, 1e-7, 4)])
    sites = (
        Site("fore_est", 2, np.array([1.2, 3.4, -0.7]) * IN, estimate=True),
        Site("fore_fix", 2, np.array([-0.9, 5.1, 0.4]) * IN),
        Site("tool_est", 5, np.array([0.6, -0.8, 2.2]) * IN, estimate=True),
        Site("tool_fix", 5, np.array([-0.3, 0.2, 1.1]) * IN),
    )
    return a4(shape, theta0, k, poly, sites)


# -- six-joint chains ---------------------------------------------------------------


def dh_shape(a: np.ndarray, d: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Shape rows of a standard-DH arm ``prod Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``.

    ``S1 = I`` and ``S(i+1) = Trans(a_i, 0, d_i) Rx(alpha_i)``.
    """
    n = len(a)
    shape = np.zeros((n + 1, 6))
    shape[1:, 0] = a
    shape[1:, 2] = d
    shape[1:, 5] = alpha
    return shape


def _random_sites(rng: np.random.Generator, links: tuple[int, ...]) -> tuple[Site, ...]:
    """An estimated and a fixed site on each of ``links``."""
    sites = []
    for link in links:
        sites.append(Site(f"s{link}_est", link, rng.uniform(-0.1, 0.1, 3), estimate=True))
        sites.append(Site(f"s{link}_fix", link, rng.uniform(-0.1, 0.1, 3)))
    return tuple(sites)


def six_r_perturbed(rng: np.random.Generator) -> RobotModel:
    """UR5-like ``RRRRRR`` arm (standard DH nominal) with every parameter perturbed.

    Readings are in [rad] scaled by ``k`` near 1; quadratic and cubic terms.
    """
    a = np.array([0.0, -0.425, -0.39225, 0.0, 0.0, 0.0])
    d = np.array([0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823])
    alpha = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])
    shape = dh_shape(a, d, alpha)
    shape += rng.uniform(-1, 1, shape.shape) * np.array([0.01, 0.01, 0.01, 0.02, 0.02, 0.02])
    poly = np.column_stack([rng.uniform(-0.01, 0.01, 6), rng.uniform(-0.005, 0.005, 6)])
    return RobotModel(
        "UR-like",
        "RRRRRR",
        shape,
        rng.uniform(-0.5, 0.5, 6),
        1.0 + rng.uniform(-0.05, 0.05, 6),
        poly=poly,
        sites=_random_sites(rng, (2, 4, 7)),
        length_unit="mm",
        angle_unit="rad",
    )


def rprprr_random(rng: np.random.Generator) -> RobotModel:
    """Mixed ``RPRPRR`` chain with a random general geometry (m, rad)."""
    joints = "RPRPRR"
    shape = np.column_stack(
        [
            rng.uniform(-0.3, 0.3, (7, 3)),
            rng.uniform(-np.pi, np.pi, (7, 1)),
            rng.uniform(-1.2, 1.2, (7, 1)),
            rng.uniform(-np.pi, np.pi, (7, 1)),
        ]
    )
    theta0 = np.where(np.array(list(joints)) == "R", rng.uniform(-1, 1, 6), rng.uniform(0, 0.2, 6))
    # readings: revolute in 'counts' of 1/1000 rad, prismatic in mm-like units
    k = np.where(np.array(list(joints)) == "R", 1e-3, 1e-4) * (1.0 + rng.uniform(-0.05, 0.05, 6))
    # at |V| ~ 3000 counts the V**2 and V**3 terms add ~3e-3 and ~3e-4 of k V
    poly = np.column_stack([k * rng.uniform(-1e-6, 1e-6, 6), k * rng.uniform(-3e-11, 3e-11, 6)])
    return RobotModel(
        "RPRPRR",
        joints,
        shape,
        theta0,
        k,
        poly=poly,
        sites=_random_sites(rng, (2, 5, 7)),
        length_unit="m",
        angle_unit="rad",
    )
