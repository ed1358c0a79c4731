"""Site positions and their derivatives with respect to the model parameters, in SI.

The one parameter Jacobian of the package: the static fit
(:class:`calib.static.residuals.Problem`, eq. 2.11), the vibrational
decomposition, observability and plan design all use :func:`site_jacobian`
or the twists below. Everything is SI: metres of site motion per metre,
radian or reading-unit slope of each parameter.

Analytic derivatives use the spatial twist of each parameter: a parameter
``q`` that enters the chain as an elementary rotation about a unit axis
``u`` through ``o`` (or a translation along ``u``) moves every frame after
it by ``omega = u, v = o x u`` (or ``omega = 0, v = u``) per unit ``q``, so a
point ``p`` after it moves by ``omega x p + v`` and the frame's attitude by
``omega``. ``k`` and polynomial terms scale the joint's twist by ``V ** p``
(eq. 2.4); a site coordinate moves its site along the axis of its link frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from calib.kinematics.chain import ChainFrames, chain_frames, site_positions
from calib.kinematics.model import RobotModel
from calib.kinematics.transforms import rot_y, rot_z

__all__ = [
    "POINT_BLOCK",
    "joint_jacobian",
    "parameter_twists",
    "point_jacobian",
    "site_jacobian",
    "site_positions",
]


#: points per block of :func:`point_jacobian`'s kernel (its temporaries stay in cache)
POINT_BLOCK = 1024


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` over the first axis (component-major arrays), broadcasting the rest."""
    return np.stack(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def parameter_twists(model: RobotModel, frames: ChainFrames) -> tuple[np.ndarray, np.ndarray]:
    """World-frame twist of every chain parameter at every posture.

    Parameters
    ----------
    model : RobotModel
        The model whose parameters are differentiated.
    frames : ChainFrames
        ``chain_frames(model, readings)`` at the ``N`` postures.

    Returns
    -------
    twist : array, shape (6, N, n_params)
        Component-major ``(omega, v)`` per unit change of each parameter
        [rad/SI unit, m/SI unit]; zero for site coordinates (handled by
        :func:`point_jacobian`).
    first_slot : array of int, shape (n_params,)
        The parameter moves the frames of slots ``>= first_slot``; site
        coordinates get ``n + 2`` (they move no frame).
    """
    n = model.n_joints
    N = frames.theta.shape[0]
    ex, ey, ez = np.eye(3)
    twist = np.zeros((6, N, len(model.parameters)))
    # shape parameters, slot by slot: a, b, c translate along the axes of the
    # previous slot's frame; alpha, beta, gamma rotate about the successive
    # axes z, Rz(alpha) y, Rz(alpha) Ry(beta) x through the translated origin
    for i in range(n + 1):
        A = frames.T_world_slot[i]
        R_A = A[:, :3, :3]
        alpha, beta = model.shape[i, 3], model.shape[i, 4]
        origin = (A[:, :3, 3] + R_A @ model.shape[i, :3]).T  # (3, N)
        Rz = rot_z(alpha)  # one rotation for both axes (the same matrix)
        local = np.stack([ez, Rz @ ey, Rz @ rot_y(beta) @ ex])
        u = np.einsum("nij,kj->ink", R_A, local)  # (3, N, 3): axes of alpha, beta, gamma
        twist[3:, :, 6 * i : 6 * i + 3] = R_A.transpose(1, 0, 2)
        twist[:3, :, 6 * i + 3 : 6 * i + 6] = u
        twist[3:, :, 6 * i + 3 : 6 * i + 6] = _cross(origin[:, :, None], u)
    # transducer parameters: the joint's twist times d theta / d parameter
    # (1 for theta0, V for k, V ** p for a polynomial term; eq. 2.4)
    axis = frames.T_world_joint[:, :, :3, 2].transpose(2, 1, 0)  # (3, N, n)
    origin = frames.T_world_joint[:, :, :3, 3].transpose(2, 1, 0)
    rev = np.array([j == "R" for j in model.joints])
    joint = np.concatenate([axis * rev, np.where(rev, _cross(origin, axis), axis)])  # (6, N, n)
    V = frames.readings
    i0 = 6 * (n + 1)
    twist[:, :, i0 : i0 + n] = joint
    twist[:, :, i0 + n : i0 + 2 * n] = joint * V
    for p in model.parameters:
        if p.kind == "poly":
            twist[:, :, p.index] = joint[:, :, p.slot - 1] * V[:, p.slot - 1] ** p.component
    return twist, _first_slots(model)


def _first_slots(model: RobotModel) -> np.ndarray:
    n = model.n_joints
    first = np.full(len(model.parameters), n + 2, dtype=int)
    for p in model.parameters:
        if p.kind != "site":
            first[p.index] = p.slot
    return first


def point_jacobian(
    model: RobotModel,
    frames: ChainFrames,
    twists: tuple[np.ndarray, np.ndarray],
    params: np.ndarray,
    posture: np.ndarray,
    sites: Sequence[str],
) -> tuple[np.ndarray, np.ndarray]:
    """Positions of site points and their parameter derivatives (eq. 2.11).

    The kernel of :func:`site_jacobian` for callers that hold the frames and
    twists already (the static fit evaluates them once per iteration).

    Parameters
    ----------
    model : RobotModel
        The chain and its sites, at the values to linearize about.
    frames : ChainFrames
        Frames at the postures, ``chain_frames(model, readings)``.
    twists : (array, array)
        ``parameter_twists(model, frames)``.
    params : array of int, shape (m,)
        Indices into ``model.parameters`` of the columns wanted.
    posture : array of int, shape (P,)
        Posture (row of ``frames``) of each point.
    sites : sequence of str, length P
        Site name of each point.

    Returns
    -------
    p_world : array, shape (P, 3)
        World position of each point [m].
    dp : array, shape (P, 3, m)
        ``d p_world / d parameter`` [m per SI unit of the parameter].
    """
    est = np.asarray(params, dtype=int)
    q = np.asarray(posture, dtype=int)
    order = {s.name: i for i, s in enumerate(model.sites)}
    try:
        site_index = np.fromiter(map(order.__getitem__, sites), dtype=int, count=len(q))
    except KeyError as e:
        raise ValueError(f"site {e.args[0]!r} is not in the model") from None
    link = np.array([s.link for s in model.sites], dtype=int)[site_index]
    xyz = np.array([s.xyz for s in model.sites]).reshape(-1, 3)[site_index]
    T = frames.T_world_slot[link, q]  # (P, 4, 4)
    p_world = np.einsum("nij,nj->ni", T[:, :3, :3], xyz) + T[:, :3, 3]
    twist, first = twists
    first_est = first[est]
    dp = np.empty((len(q), 3, len(est)))
    # block by block over the points, so that the gathered twists and the
    # products stay in cache (no temporary as large as the Jacobian); every
    # element is the same expression as on whole arrays, so the same number
    for a in range(0, len(q), POINT_BLOCK):
        b = min(a + POINT_BLOCK, len(q))
        qb = q[a:b]
        # (block, m) per component: the posture's twists of the wanted columns
        wx, wy, wz, vx, vy, vz = (twist[c][qb][:, est] for c in range(6))
        mask = first_est[None, :] <= link[a:b, None]  # (block, m)
        px, py, pz = (p_world[a:b, c, None] for c in range(3))
        # dp = omega x p + v, one component at a time
        dp[a:b, 0] = (wy * pz - wz * py + vx) * mask
        dp[a:b, 1] = (wz * px - wx * pz + vy) * mask
        dp[a:b, 2] = (wx * py - wy * px + vz) * mask
    # site coordinates: the point moves along its link frame's axes
    point_site = None
    for col, idx in enumerate(est):
        p = model.parameters[idx]
        if p.kind != "site":
            continue
        if point_site is None:
            point_site = np.asarray(sites, dtype=object)
        sel = point_site == p.name.rsplit(".", 1)[0]
        dp[sel, :, col] = T[sel, :3, p.component]
    return p_world, dp


def _parameter_indices(model: RobotModel, params: Sequence[int] | Sequence[str] | None):
    m = len(model.parameters)
    if params is None:
        return np.arange(m)
    out = []
    for p in params:
        if isinstance(p, str):
            out.append(model.parameter(p).index)
        else:
            i = int(p)
            if not 0 <= i < m:
                raise ValueError(f"params: index {i} outside 0..{m - 1}")
            out.append(i)
    return np.array(out, dtype=int)


def site_jacobian(
    model: RobotModel,
    readings: np.ndarray,
    site: str | Sequence[str],
    *,
    params: Sequence[int] | Sequence[str] | None = None,
) -> np.ndarray:
    """Derivatives of site positions with respect to model parameters (eq. 2.11), SI.

    Parameters
    ----------
    model : RobotModel
        Values at which to linearize.
    readings : array, shape (N, n)
        Transducer readings per posture.
    site : str or sequence of str
        One site name for every posture, or one name per posture (length N).
    params : sequence of int or str, optional
        Parameters (indices into ``model.parameters`` or names) of the
        columns; default all, in model order.

    Returns
    -------
    array, shape (N, 3, m)
        ``d p / d parameter`` of the world position ``p`` [m] of the site at
        each posture, per SI unit of each parameter (m/m, m/rad, m per
        reading-unit slope for ``k``).
    """
    V = np.atleast_2d(np.asarray(readings, dtype=float))
    N = V.shape[0]
    names = [site] * N if isinstance(site, str) else list(site)
    if len(names) != N:
        raise ValueError(f"site: expected one name or {N} (one per posture), got {len(names)}")
    est = _parameter_indices(model, params)
    frames = chain_frames(model, V)
    _, dp = point_jacobian(model, frames, parameter_twists(model, frames), est, np.arange(N), names)
    return dp


def joint_jacobian(
    model: RobotModel, theta: np.ndarray, site: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position and attitude of a site and their Jacobian w.r.t. the joint variables.

    A change of ``theta_j`` moves the chain as one of ``theta0_j`` does, so the
    joint twists are the ``theta0`` columns of :func:`parameter_twists`: the
    site moves by ``omega x p + v`` and turns by ``omega``.

    Parameters
    ----------
    model : RobotModel
        The chain (a polynomial transducer model is ignored: only ``theta`` counts).
    theta : array, shape (N, n)
        Joint variables [rad] or [m].
    site : str
        The site whose motion is wanted.

    Returns
    -------
    p : array, shape (N, 3)
        Site positions [m].
    R : array, shape (N, 3, 3)
        Attitudes of the site's link frame.
    J : array, shape (N, 6, n)
        ``d(p, attitude) / d theta``: position rows [m/rad, m/m], then the
        angular-velocity rows [rad/rad, 0 for prismatic joints].
    """
    s = model.site(site)
    n = model.n_joints
    V = (theta - model.theta0) / model.k  # readings of a linear transducer (d theta = d theta0)
    lin = model
    if model.poly.size:
        lin = RobotModel(
            model.name,
            model.joints,
            model.shape,
            model.theta0,
            model.k,
            sites=model.sites,
            length_unit=model.length_unit,
            angle_unit=model.angle_unit,
        )
    fr = chain_frames(lin, V)
    T = fr.T_world_slot[s.link]
    p = T[:, :3, :3] @ s.xyz + T[:, :3, 3]
    twist, first = parameter_twists(lin, fr)
    cols = slice(6 * (n + 1), 6 * (n + 1) + n)  # theta0_1 .. theta0_n
    moves = first[cols] <= s.link  # joints before the site's link
    omega = twist[:3, :, cols].transpose(1, 0, 2) * moves  # (N, 3, n)
    v = twist[3:, :, cols].transpose(1, 0, 2) * moves
    J = np.empty((len(theta), 6, n))
    J[:, :3] = np.cross(omega, p[:, :, None], axisa=1, axisb=1, axisc=1) + v
    J[:, 3:] = omega
    return p, T[:, :3, :3], J
