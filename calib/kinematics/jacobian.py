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

from calib.kinematics.chain import ChainFrames, chain_frames, frames_at, site_positions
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


def _rotated(R: np.ndarray, local: np.ndarray, k: int) -> np.ndarray:
    """``einsum("nij,kj->ink", R_A, local)[:, :, k]``, bit for bit, shape (3, N).

    ``R`` is ``R_A`` component-major, ``R[r, j] = R_A[:, r, j]`` (each row
    contiguous). numpy's einsum sums a three-term product as
    ``(0 + (t0 + t2)) + t1`` (its SIMD lanes); written out on whole columns,
    the same number, without an inner loop of length three.
    """
    L0, L1, L2 = (float(x) for x in local[k])
    out = np.empty((3, R.shape[-1]))
    t = np.empty(R.shape[-1])
    for r in range(3):
        np.multiply(R[r, 0], L0, out=out[r])
        out[r] += np.multiply(R[r, 2], L2, out=t)
        out[r] += 0.0  # (0 + (t0 + t2)): a -0.0 sum becomes +0.0, as 0.0 + sum
        out[r] += np.multiply(R[r, 1], L1, out=t)
    return out


def _put(component: np.ndarray, columns: list[int], values: np.ndarray) -> None:
    """``component[:, c] = values`` for each output column ``c`` of one parameter."""
    for c in columns:  # a plain strided copy (no fancy-index assignment)
        component[:, c] = values


def parameter_twists(
    model: RobotModel, frames: ChainFrames, columns: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """World-frame twist of every chain parameter at every posture.

    Parameters
    ----------
    model : RobotModel
        The model whose parameters are differentiated.
    frames : ChainFrames
        ``chain_frames(model, readings)`` at the ``N`` postures.
    columns : array of int, shape (m,), optional
        Indices into ``model.parameters`` of the columns wanted, in this
        order; default every parameter in model order. Each column is the
        same number either way (the fit asks for the estimated ones only).

    Returns
    -------
    twist : array, shape (6, N, m)
        Component-major ``(omega, v)`` per unit change of each parameter
        [rad/SI unit, m/SI unit]; zero for site coordinates (handled by
        :func:`point_jacobian`).
    first_slot : array of int, shape (m,)
        The parameter moves the frames of slots ``>= first_slot``; site
        coordinates get ``n + 2`` (they move no frame).
    """
    n = model.n_joints
    N = frames.theta.shape[0]
    params = model.parameters
    cols = np.arange(len(params)) if columns is None else np.asarray(columns, dtype=int)
    twist = np.zeros((6, N, len(cols)))
    wanted: dict[int, list[int]] = {}
    for out_col, idx in enumerate(cols.tolist()):
        wanted.setdefault(idx, []).append(out_col)
    ex, ey, ez = np.eye(3)
    # shape parameters, slot by slot: a, b, c translate along the axes of the
    # previous slot's frame; alpha, beta, gamma rotate about the successive
    # axes z, Rz(alpha) y, Rz(alpha) Ry(beta) x through the translated origin
    for i in range(n + 1):
        here = [j for j in range(6) if 6 * i + j in wanted]
        if not here:
            continue
        A = frames.T_world_slot[i]
        R_A = A[:, :3, :3]
        R = np.ascontiguousarray(R_A.transpose(1, 2, 0))  # (3, 3, N): contiguous rows
        if any(j >= 3 for j in here):
            alpha, beta = model.shape[i, 3], model.shape[i, 4]
            origin = (A[:, :3, 3] + R_A @ model.shape[i, :3]).T  # (3, N)
            Rz = rot_z(alpha)  # one rotation for both axes (the same matrix)
            local = np.stack([ez, Rz @ ey, Rz @ rot_y(beta) @ ex])
        for j in here:
            c = wanted[6 * i + j]
            if j < 3:  # translation along axis j: v is that axis
                for r in range(3):
                    _put(twist[3 + r], c, R[r, j])
                continue
            u = _rotated(R, local, j - 3)  # (3, N): the rotation axis
            v = _cross(origin, u)
            for r in range(3):
                _put(twist[r], c, u[r])
                _put(twist[3 + r], c, v[r])
    # transducer parameters: the joint's twist times d theta / d parameter
    # (1 for theta0, V for k, V ** p for a polynomial term; eq. 2.4)
    V = frames.readings
    i0 = 6 * (n + 1)
    joint_cols: dict[int, list[tuple[list[int], np.ndarray | None]]] = {}
    for idx, c in wanted.items():
        p = params[idx]
        if i0 <= idx < i0 + n:
            joint_cols.setdefault(idx - i0, []).append((c, None))
        elif i0 + n <= idx < i0 + 2 * n:
            joint_cols.setdefault(idx - i0 - n, []).append((c, V[:, idx - i0 - n]))
        elif p.kind == "poly":
            joint_cols.setdefault(p.slot - 1, []).append((c, V[:, p.slot - 1] ** p.component))
    for j, uses in joint_cols.items():
        axis = frames.T_world_joint[j, :, :3, 2].T  # (3, N)
        if model.joints[j] == "R":
            joint = np.concatenate([axis * True, _cross(frames.T_world_joint[j, :, :3, 3].T, axis)])
        else:
            joint = np.concatenate([axis * False, axis])
        for c, factor in uses:
            col = joint if factor is None else joint * factor
            for r in range(6):
                _put(twist[r], c, col[r])
    return twist, _first_slots(model)[cols]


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
    *,
    selected: bool = False,
    site_index: np.ndarray | None = None,
    p_world: np.ndarray | None = None,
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
        ``parameter_twists(model, frames)``, or with ``selected``
        ``parameter_twists(model, frames, params)`` (the wanted columns only).
    params : array of int, shape (m,)
        Indices into ``model.parameters`` of the columns wanted.
    posture : array of int, shape (P,)
        Posture (row of ``frames``) of each point.
    sites : sequence of str, length P
        Site name of each point.
    selected : bool
        The twists hold the columns of ``params`` only, in that order.
    site_index : array of int, shape (P,), optional
        Index into ``model.sites`` of each point's site, when the caller has it.
    p_world : array, shape (P, 3), optional
        The points' world positions [m] when the caller has them, computed as
        here (the static fit's trial step evaluated them at these frames).

    Returns
    -------
    p_world : array, shape (P, 3)
        World position of each point [m].
    dp : array, shape (P, 3, m)
        ``d p_world / d parameter`` [m per SI unit of the parameter].
    """
    est = np.asarray(params, dtype=int)
    q = np.asarray(posture, dtype=int)
    if site_index is None:
        order = {s.name: i for i, s in enumerate(model.sites)}
        try:
            site_index = np.fromiter(map(order.__getitem__, sites), dtype=int, count=len(q))
        except KeyError as e:
            raise ValueError(f"site {e.args[0]!r} is not in the model") from None
    link = np.array([s.link for s in model.sites], dtype=int)[site_index]
    T = None
    if p_world is None:
        xyz = np.array([s.xyz for s in model.sites]).reshape(-1, 3)[site_index]
        T = frames_at(frames.T_world_slot, link, q)  # (P, 4, 4)
        p_world = np.einsum("nij,nj->ni", T[:, :3, :3], xyz) + T[:, :3, 3]
    twist, first = twists
    if not selected:
        twist, first = twist.take(est, axis=2), first[est]  # C order: fast gathers below
    m = len(est)
    dp = np.empty((len(q), 3, m))
    # every point moves with every column when no column starts after the first link
    # (the usual case, sites on the last link): the mask would multiply by one
    unmasked = len(q) == 0 or m == 0 or int(first.max()) <= int(link.min())
    # block by block over the points, so that the gathered twists and the
    # products stay in cache (no temporary as large as the Jacobian); every
    # element is the same expression as on whole arrays, so the same number
    blk = min(POINT_BLOCK, max(len(q), 1))
    t1, t2 = np.empty((blk, m)), np.empty((blk, m))
    for a in range(0, len(q), POINT_BLOCK):
        b = min(a + POINT_BLOCK, len(q))
        k = b - a
        # (6, block, m): the posture's twists of the wanted columns, one gather
        w = twist.take(q[a:b], axis=1)
        wx, wy, wz, vx, vy, vz = w
        px, py, pz = (p_world[a:b, c, None] for c in range(3))
        u1, u2 = t1[:k], t2[:k]
        # the mask as 0.0 / 1.0 (a boolean multiplies as that float; no casting loop)
        mask = None if unmasked else (first[None, :] <= link[a:b, None]).astype(float)
        # dp = (omega x p + v) * mask, one component at a time, as
        # ``(wy * pz - wz * py + vx) * mask`` evaluates it
        for c, (f1, g1, f2, g2, v) in enumerate(
            ((wy, pz, wz, py, vx), (wz, px, wx, pz, vy), (wx, py, wy, px, vz))
        ):
            np.multiply(f1, g1, out=u1)
            np.multiply(f2, g2, out=u2)
            np.subtract(u1, u2, out=u1)
            if mask is None:
                np.add(u1, v, out=dp[a:b, c])
            else:
                np.add(u1, v, out=u1)
                np.multiply(u1, mask, out=dp[a:b, c])
    # site coordinates: the point moves along its link frame's axes
    point_site = None
    for col, idx in enumerate(est):
        p = model.parameters[idx]
        if p.kind != "site":
            continue
        if point_site is None:
            point_site = np.asarray(sites, dtype=object)
        if T is None:
            T = frames_at(frames.T_world_slot, link, q)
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
