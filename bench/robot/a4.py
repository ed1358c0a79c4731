"""The GE A4 SCARA: nominal model, joint limits and posture plans.

Nominal values are the initial estimates of thesis Table 2.2 (docs/design.md):
joints R R P R with vertical axes; upper arm ``b2 = 15.750 in``, lower arm
``b3 = 11.810 in``, quill offset ``c4 = 1.500 in``; end-effector frame
``a5 0.875, b5 -0.125, c5 3.000 in, alpha5 171 deg, gamma5 90 deg``; base
``a1 15.080, b1 -8.500, c1 10.540 in`` in the CMA frame; zero offsets
``theta01 90 deg, theta02 -117 deg, theta03 0.250 in, theta04 200 deg``.

Transducers: 500-pulse/rev optical encoders through 100:1 gearing, 50,000
counts per link revolution (thesis 2.4), so ``k = 360 / 50000 deg/count``
for the revolute joints. The quill's screw is not given in the thesis; we
take 50,000 counts per inch of travel (``k3 = 2e-5 in/count``).

The coordinate reference device (thesis Figure 2.6) carries three 1/2 in
balls on thin rods of different lengths on a circular base: their centres
are 2.5 in from the axis of the end-effector frame, 120 deg apart, at
heights 1.0, 1.5 and 2.0 in. The drawing gives no numbers; these are ours.
"""

from __future__ import annotations

import numpy as np

from calib.kinematics.model import RobotModel, Site
from calib.units import DEG, INCH

__all__ = [
    "A4_JOINT_LIMITS",
    "A4_LIMITS_UNITS",
    "a4_nominal",
    "a4_posture_plan",
    "a4_random_postures",
]

COUNTS_PER_REV = 50_000
K_REVOLUTE = 2 * np.pi / COUNTS_PER_REV  # rad/count
K_QUILL = 2e-5 * INCH  # m/count

#: travel of the joint variables theta (not readings): deg, deg, in, deg. The
#: thesis gives none; these span the A4's workspace (Figure 2.4) about the
#: nominal zero offsets.
A4_JOINT_LIMITS = np.array([[-30.0, 220.0], [-145.0, 145.0], [0.25, 6.25], [20.0, 380.0]])
A4_LIMITS_UNITS = ("deg", "deg", "in", "deg")


def _crd_sites() -> tuple[Site, ...]:
    sites = []
    for i, h in enumerate((1.0, 1.5, 2.0)):
        ang = 2 * np.pi * i / 3
        xyz = np.array([2.5 * np.cos(ang), 2.5 * np.sin(ang), h]) * INCH
        sites.append(Site(f"ball{i + 1}", 5, xyz))
    return tuple(sites)


def a4_nominal(length_unit: str = "in", angle_unit: str = "deg") -> RobotModel:
    """The A4 with the thesis' nominal values and the three CRD balls."""
    shape = np.zeros((5, 6))
    shape[0, :3] = np.array([15.080, -8.500, 10.540]) * INCH
    shape[1, 1] = 15.750 * INCH
    shape[2, 1] = 11.810 * INCH
    shape[3, 2] = 1.500 * INCH
    shape[4, :3] = np.array([0.875, -0.125, 3.000]) * INCH
    shape[4, 3] = 171.0 * DEG
    shape[4, 5] = 90.0 * DEG
    theta0 = np.array([90.0 * DEG, -117.0 * DEG, 0.250 * INCH, 200.0 * DEG])
    k = np.array([K_REVOLUTE, K_REVOLUTE, K_QUILL, K_REVOLUTE])
    return RobotModel(
        "GE A4",
        "RRPR",
        shape,
        theta0,
        k,
        sites=_crd_sites(),
        length_unit=length_unit,
        angle_unit=angle_unit,
    )


def _to_si(theta: np.ndarray) -> np.ndarray:
    """Joint variables (deg, deg, in, deg) to SI."""
    return np.asarray(theta, dtype=float) * np.array([DEG, DEG, INCH, DEG])


def a4_posture_plan() -> np.ndarray:
    """The 36 calibration postures: nine groups of four (cf. thesis Appendix B).

    Each group reaches one of nine wrist locations spread over the workspace
    (three waist angles times three elbow angles) with both elbow
    configurations (the lower arm mirrored about the line from the shoulder
    to the wrist) and, for each, two quill heights and two wrist angles, so
    that every joint moves through a wide range.

    Returns
    -------
    array, shape (36, 4)
        Joint variables ``theta`` [rad, rad, m, rad].
    """
    L1, L2 = 15.750, 11.810
    rows = []
    for waist in (-25.0, 60.0, 125.0):
        for elbow in (20.0, 72.0, 125.0):
            e = np.radians(elbow)
            # the mirrored elbow reaches the same wrist point
            flip = 2.0 * np.degrees(np.arctan2(L2 * np.sin(e), L1 + L2 * np.cos(e)))
            for mirrored, quill, wrist in (
                (0, 0.5, 40.0),
                (0, 4.5, 220.0),
                (1, 2.0, 130.0),
                (1, 6.0, 350.0),
            ):
                t1 = waist + (flip if mirrored else 0.0)
                t2 = -elbow if mirrored else elbow
                rows.append([t1, t2, quill, wrist])
    return _to_si(np.array(rows))


def a4_random_postures(rng: np.random.Generator, n: int) -> np.ndarray:
    """Joint variables uniform within :data:`A4_JOINT_LIMITS` [SI], shape (n, 4)."""
    lo, hi = A4_JOINT_LIMITS[:, 0], A4_JOINT_LIMITS[:, 1]
    return _to_si(lo + (hi - lo) * rng.random((n, 4)))
