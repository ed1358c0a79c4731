"""Forward kinematics of a shape/pair chain, vectorized over postures.

``T_world_slot(i) = S1 J1 ... Si Ji`` for ``i <= n`` and
``S1 J1 ... Sn Jn S(n+1)`` for ``i = n + 1`` (thesis eq. 2.2 with the
shape/pair matrices of Appendix A). The world frame is the frame the
measurements are expressed in (the CMA's frame in the thesis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.kinematics.model import RobotModel
from calib.kinematics.transforms import euler_zyx_from_matrix, shape_transform

__all__ = ["ChainFrames", "chain_frames", "frames_at", "site_positions", "slot_poses"]


@dataclass(frozen=True, eq=False)
class ChainFrames:
    """All frames of a chain at ``N`` postures.

    Attributes
    ----------
    T_world_slot : array, shape (n + 2, N, 4, 4)
        Index 0 is the world frame itself; index ``i`` the frame of slot ``i``.
    T_world_joint : array, shape (n, N, 4, 4)
        Frame of joint ``i + 1`` (after ``S_(i+1)``, before its joint motion);
        its z axis is the joint axis.
    theta : array, shape (N, n)
        Joint variables [rad] or [m].
    readings : array, shape (N, n)
        Transducer readings ``V`` per posture.
    """

    T_world_slot: np.ndarray
    T_world_joint: np.ndarray
    theta: np.ndarray
    readings: np.ndarray


def frames_at(T_world_slot: np.ndarray, slot: np.ndarray, posture: np.ndarray) -> np.ndarray:
    """``T_world_slot[slot, posture]``: the frame of slot ``slot[i]`` at posture ``posture[i]``.

    One slot for every point (sites on one link, the usual case): a gather of
    whole 4 x 4 frames along the postures, the same C-ordered array several
    times faster than the two-index gather.

    Parameters
    ----------
    T_world_slot : array, shape (n + 2, N, 4, 4)
        :attr:`ChainFrames.T_world_slot`.
    slot, posture : array of int, shape (P,)
        Slot and posture of each point.

    Returns
    -------
    array, shape (P, 4, 4)
    """
    if len(slot) and int(slot.min()) == int(slot.max()):
        return T_world_slot[int(slot[0])].take(posture, axis=0)
    return T_world_slot[slot, posture]


def _joint_motion(kind: str, theta: np.ndarray) -> np.ndarray:
    N = theta.shape[0]
    J = np.tile(np.eye(4), (N, 1, 1))
    if kind == "R":
        c, s = np.cos(theta), np.sin(theta)
        J[:, 0, 0], J[:, 0, 1], J[:, 1, 0], J[:, 1, 1] = c, -s, s, c
    else:
        J[:, 2, 3] = theta
    return J


def chain_frames(model: RobotModel, readings: np.ndarray) -> ChainFrames:
    """Frames of every slot and joint at each posture.

    Parameters
    ----------
    model : RobotModel
        The chain.
    readings : array, shape (N, n)
        Transducer readings per posture.

    Returns
    -------
    ChainFrames
        Slot and joint frames [m, rad] at the ``N`` postures.
    """
    V = np.atleast_2d(np.asarray(readings, dtype=float))
    n = model.n_joints
    if V.shape[1] != n:
        raise ValueError(f"readings: expected {n} columns, got {V.shape[1]}")
    N = V.shape[0]
    theta = model.joint_values(V)
    S = shape_transform(model.shape)  # (n + 1, 4, 4)
    T_slot = np.empty((n + 2, N, 4, 4))
    T_joint = np.empty((n, N, 4, 4))
    T_slot[0] = np.eye(4)
    for i in range(n):  # each product written in place (the same matmul, no copy)
        np.matmul(T_slot[i], S[i], out=T_joint[i])
        np.matmul(T_joint[i], _joint_motion(model.joints[i], theta[:, i]), out=T_slot[i + 1])
    np.matmul(T_slot[n], S[n], out=T_slot[n + 1])
    return ChainFrames(T_slot, T_joint, theta, V)


def slot_poses(model: RobotModel, readings: np.ndarray, slot: int | None = None) -> np.ndarray:
    """4x4 pose of one slot's frame in the world (eq. 2.2).

    Parameters
    ----------
    model : RobotModel
        The chain.
    readings : array, shape (N, n)
        Transducer readings per posture.
    slot : int, optional
        Slot ``0 .. n + 1``; default the end effector (``n + 1``).

    Returns
    -------
    array, shape (N, 4, 4)
        ``T_world_slot`` [m].
    """
    slot = model.n_joints + 1 if slot is None else slot
    return chain_frames(model, readings).T_world_slot[slot]


def site_positions(model: RobotModel, readings: np.ndarray, site: str) -> np.ndarray:
    """World position of a named site at each posture (eq. 2.2 applied to the site).

    Parameters
    ----------
    model : RobotModel
        The chain and its sites.
    readings : array, shape (N, n)
        Transducer readings per posture.
    site : str
        Site name.

    Returns
    -------
    array, shape (N, 3)
        Positions in the world frame [m].
    """
    s = model.site(site)
    T = slot_poses(model, readings, s.link)
    return T[:, :3, :3] @ s.xyz + T[:, :3, 3]


def pose_vector(T: np.ndarray) -> np.ndarray:
    """``{r1 r2 r3 phi1 phi2 phi3}`` (eq. 2.10) of poses ``(..., 4, 4)``, shape (..., 6)."""
    return np.concatenate([T[..., :3, 3], euler_zyx_from_matrix(T[..., :3, :3])], axis=-1)
