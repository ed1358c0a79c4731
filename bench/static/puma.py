"""The PUMA-560-like arm of the thesis' numerical simulation (section 2.3.4): model and data.

:func:`puma_like_nominal` is the six-joint arm, :func:`simulation_postures`
chooses representative postures away from singularities, :func:`pose_data`
gives the full flange pose (position and ZYX attitude, eq. 2.10) the
simulation calibrates from. Everything is SI.
"""

from __future__ import annotations

import numpy as np

from calib.kinematics.chain import ChainFrames, chain_frames
from calib.kinematics.jacobian import joint_jacobian
from calib.kinematics.model import RobotModel, Site
from calib.kinematics.transforms import euler_zyx_from_matrix
from calib.static.measurements import MeasurementSet
from calib.units import DEG

__all__ = [
    "FLANGE",
    "PUMA_JOINT_LIMITS",
    "READINGS_PER_REV",
    "flange_frames",
    "pose_data",
    "puma_like_nominal",
    "simulation_postures",
]

#: name of the measurement site at the origin of the flange frame (slot 7)
FLANGE = "flange"
#: joint travel [rad] (PUMA 560 limits as in Corke's Robotics Toolbox, degrees converted)
PUMA_JOINT_LIMITS = (
    np.array([[-160, 160], [-45, 225], [-225, 45], [-110, 170], [-100, 100], [-266, 266]]) * DEG
)
#: reading units per joint revolution (an encoder of 50,000 counts per revolution, unquantized)
READINGS_PER_REV = 50_000
#: characteristic length [m] that makes joint-Jacobian rotation rows comparable to position rows
_REACH = 0.5


def puma_like_nominal() -> RobotModel:
    """A PUMA-560-like ``RRRRRR`` arm in shape/pair notation, with a flange site.

    The standard Denavit-Hartenberg chain ``prod Rz(theta_i) Tz(d_i) Tx(a_i)
    Rx(alpha_i)`` of the PUMA 560 (Corke's ``p560``: ``a2 = 0.4318``,
    ``a3 = 0.0203``, ``d3 = 0.15005``, ``d4 = 0.4318`` m; ``alpha = 90, 0,
    -90, 90, -90, 0`` deg) maps to shape rows ``S(i+1) = Trans(a_i, 0, d_i)
    Rx(alpha_i)``; ``S1`` places the shoulder in the world (measurement) frame
    at ``(0.8, -0.3, 0.672)`` m, turned 30 deg about z; ``S7`` adds the
    56.25 mm from the wrist centre to the flange. Transducers: ``theta =
    k V`` with ``k = 2 pi / 50000`` rad per reading and zero offsets 0.
    File units mm and deg.

    Returns
    -------
    RobotModel
        One site, :data:`FLANGE`, at the origin of the flange frame (slot 7).
    """
    a = np.array([0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0])
    d = np.array([0.0, 0.0, 0.15005, 0.4318, 0.0, 0.0])
    alpha = np.array([90.0, 0.0, -90.0, 90.0, -90.0, 0.0]) * DEG
    shape = np.zeros((7, 6))
    shape[0] = [0.8, -0.3, 0.672, 30.0 * DEG, 0.0, 0.0]
    shape[1:, 0] = a
    shape[1:, 2] = d
    shape[1:, 5] = alpha
    shape[6, 2] += 0.05625
    return RobotModel(
        "PUMA-560-like",
        "RRRRRR",
        shape,
        np.zeros(6),
        np.full(6, 2 * np.pi / READINGS_PER_REV),
        sites=(Site(FLANGE, 7, np.zeros(3)),),
        length_unit="mm",
        angle_unit="deg",
    )


def flange_frames(model: RobotModel, theta: np.ndarray) -> tuple[ChainFrames, np.ndarray]:
    """Frames of the chain and of the flange at joint variables ``theta``.

    Parameters
    ----------
    model : RobotModel
        Six-joint model with the :data:`FLANGE` site.
    theta : array, shape (N, n_joints)
        Joint variables [rad] or [m].

    Returns
    -------
    frames : ChainFrames
        :func:`calib.kinematics.chain.chain_frames` at the readings of ``theta``.
    T_flange : array, shape (N, 4, 4)
        World pose of the flange's slot frame [m].
    """
    fr = chain_frames(model, model.readings_for(theta))
    return fr, fr.T_world_slot[model.site(FLANGE).link]


def simulation_postures(
    model: RobotModel,
    rng: np.random.Generator,
    n: int = 30,
    *,
    limits: np.ndarray = PUMA_JOINT_LIMITS,
    min_sv: float = 0.15,
    min_cos_pitch: float = 0.25,
) -> np.ndarray:
    """Representative postures spanning the workspace, away from singularities.

    Candidates are drawn uniformly in joint space; those near a kinematic
    singularity (smallest singular value of the flange's joint Jacobian,
    position rows divided by 0.5 m, below ``min_sv``) or near the ZYX Euler
    singularity of the flange attitude (``|cos phi2| < min_cos_pitch``,
    where the attitude residuals of eq. 2.10 degenerate) are rejected. From
    the rest, ``n`` are chosen by farthest-point (maximin) selection in joint
    space normalized by the travel, so that they spread over it.

    Parameters
    ----------
    model : RobotModel
        Six-joint model with the :data:`FLANGE` site.
    rng : numpy.random.Generator
    n : int
        Number of postures.
    limits : array, shape (n_joints, 2)
        Joint travel [rad] or [m].
    min_sv, min_cos_pitch : float
        Rejection thresholds (above).

    Returns
    -------
    array, shape (n, n_joints)
        Joint variables [rad] or [m].
    """
    lim = np.asarray(limits, dtype=float)
    if lim.shape != (model.n_joints, 2) or np.any(lim[:, 1] <= lim[:, 0]):
        raise ValueError(
            f"limits: expected shape ({model.n_joints}, 2) with lower < upper, got {lim.shape}"
        )
    if int(n) != n or n < 1:
        raise ValueError(f"n: expected a whole number of postures >= 1, got {n!r}")
    lo, span = lim[:, 0], lim[:, 1] - lim[:, 0]
    theta = lo + span * rng.random((40 * int(n), model.n_joints))
    _, R, J = joint_jacobian(model, theta, FLANGE)  # (N, 6, joints)
    s = np.linalg.svd(np.concatenate([J[:, :3] / _REACH, J[:, 3:]], axis=1), compute_uv=False)
    phi = euler_zyx_from_matrix(R)
    good = theta[(s[:, -1] > min_sv) & (np.abs(np.cos(phi[:, 1])) > min_cos_pitch)]
    if len(good) < n:
        raise ValueError(
            f"only {len(good)} of {len(theta)} candidate postures are well conditioned; "
            "widen the limits or lower min_sv / min_cos_pitch"
        )
    u = (good - lo) / span
    chosen = [0]
    dist = np.linalg.norm(u - u[0], axis=1)
    for _ in range(int(n) - 1):
        j = int(np.argmax(dist))
        chosen.append(j)
        dist = np.minimum(dist, np.linalg.norm(u - u[j], axis=1))
    return good[chosen]


def pose_data(model: RobotModel, readings: np.ndarray) -> MeasurementSet:
    """Full-pose data of the flange frame: position [m] and ZYX attitude [rad] (eq. 2.10).

    Parameters
    ----------
    model : RobotModel
        The arm that produces the poses.
    readings : array, shape (N, n_joints)
        Transducer readings of each posture.

    Returns
    -------
    MeasurementSet
        Postures ``"1" .. "N"``, site :data:`FLANGE`, positions (N, 3) [m] and
        ZYX attitudes (N, 3) [rad].
    """
    V = np.atleast_2d(np.asarray(readings, dtype=float))
    T = chain_frames(model, V).T_world_slot[model.site(FLANGE).link]
    n = len(V)
    return MeasurementSet(
        tuple(str(i + 1) for i in range(n)),
        (FLANGE,) * n,
        V,
        T[:, :3, 3],
        euler_zyx_from_matrix(T[:, :3, :3]),
    )
