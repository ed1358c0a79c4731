"""Residual vector ``{Y}`` and Jacobian ``[X]`` of a calibration problem.

``Y = sqrt(w) (measured - predicted)`` stacked over calibration points
(eqs. 2.6-2.8) and ``X = dY_predicted / dp`` (eq. 2.11), for position rows
(site coordinates), attitude rows (ZYX Euler angles, wrapped; or the nine
rotation-matrix elements, the thesis' 4x4 form of section 2.3.4).

Row scaling: position rows are expressed in the model file's length unit and
attitude rows in radians, as the thesis' sums of squares are (Table 2.2
mixes inches and radians). Parameters are SI; :class:`Problem` maps the
estimated subset into the full model.

Analytic derivatives use the spatial twist of each parameter: a parameter
``q`` that enters the chain as an elementary rotation about a unit axis
``u`` through ``o`` (or a translation along ``u``) moves every frame after
it by ``omega = u, v = o x u`` (or ``omega = 0, v = u``) per unit ``q``, so a
point ``p`` after it moves by ``omega x p + v`` and the frame's attitude by
``omega``. ``k`` and polynomial terms scale the joint's twist by ``V ** p``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.kinematics.chain import ChainFrames, chain_frames
from calib.kinematics.model import RobotModel
from calib.kinematics.transforms import (
    euler_rate_matrix,
    euler_zyx_from_matrix,
    matrix_from_euler_zyx,
    rot_y,
    rot_z,
    wrap_angle,
)
from calib.static.measurements import MeasurementSet

__all__ = ["Problem", "RowInfo", "parameter_twists"]

ATTITUDE_FORMS = ("euler", "matrix")


@dataclass(frozen=True, eq=False)
class RowInfo:
    """What each residual row is.

    Attributes
    ----------
    point : array of int, shape (n_res,)
        Index of the calibration point (row of the MeasurementSet).
    kind : array of str, shape (n_res,)
        ``"r1" "r2" "r3"`` for position, ``"phi1" .. "phi3"`` for Euler
        angles, ``"R11" .. "R33"`` for matrix elements.
    is_position : array of bool, shape (n_res,)
    """

    point: np.ndarray
    kind: np.ndarray
    is_position: np.ndarray


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` over the first axis (component-major arrays), broadcasting the rest."""
    return np.stack(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def parameter_twists(model: RobotModel, frames: ChainFrames) -> tuple[np.ndarray, np.ndarray]:
    """World-frame twist of every chain parameter at every posture.

    Returns
    -------
    twist : array, shape (6, N, n_params)
        Component-major ``(omega, v)`` per unit change of each parameter [SI];
        zero for site coordinates (handled separately).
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
        local = np.stack([ez, rot_z(alpha) @ ey, rot_z(alpha) @ rot_y(beta) @ ex])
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


@dataclass(frozen=True, eq=False)
class Problem:
    """A calibration problem: a model structure, data, and what is estimated.

    Parameters
    ----------
    model : RobotModel
        Supplies the structure and the values of the parameters not estimated.
    data : MeasurementSet
    estimate : tuple of int
        Indices (into ``model.parameters``) of the estimated parameters.
    use_position, use_attitude : bool
        Which measured quantities enter the residuals.
    attitude_form : {"euler", "matrix"}
        Euler-angle residuals (eq. 2.10, wrapped) or rotation-matrix elements.
    attitude_weight : float
        Extra weight of attitude rows relative to position rows (section 2.3.2).
    """

    model: RobotModel
    data: MeasurementSet
    estimate: tuple[int, ...]
    use_position: bool = True
    use_attitude: bool = True
    attitude_form: str = "euler"
    attitude_weight: float = 1.0

    def __post_init__(self) -> None:
        if self.attitude_form not in ATTITUDE_FORMS:
            raise ValueError(f"attitude_form: expected one of {ATTITUDE_FORMS}")
        if not self.attitude_weight > 0:
            raise ValueError("attitude_weight must be > 0")
        names = {s.name for s in self.model.sites}
        for i, s in enumerate(self.data.site):
            if s not in names:
                raise ValueError(f"{self.data.point_label(i)}: site {s!r} is not in the model")
        if self.data.readings.shape[1] != self.model.n_joints:
            raise ValueError(
                f"{self.data.source}: {self.data.readings.shape[1]} readings per posture for a "
                f"model with {self.model.n_joints} joints"
            )
        _labels, index, readings = self.data.postures()
        order = {s.name: i for i, s in enumerate(self.model.sites)}
        site_index = np.array([order[s] for s in self.data.site], dtype=int)
        link = np.array([s.link for s in self.model.sites], dtype=int)[site_index]
        object.__setattr__(self, "_site_index", site_index)
        object.__setattr__(self, "_posture_index", index)
        object.__setattr__(self, "_posture_readings", readings)
        object.__setattr__(self, "_link", link)
        pos = self.data.has_position & self.use_position
        att = self.data.has_attitude & self.use_attitude
        object.__setattr__(self, "_pos_points", np.flatnonzero(pos))
        object.__setattr__(self, "_att_points", np.flatnonzero(att))
        object.__setattr__(self, "_row_info", self._make_row_info())
        if self.n_residuals == 0:
            raise ValueError(f"{self.data.source}: no measured quantity selected for the fit")

    # -- layout -------------------------------------------------------------
    def _make_row_info(self) -> RowInfo:
        pp, ap = self._pos_points, self._att_points  # type: ignore[attr-defined]
        akinds = (
            ["phi1", "phi2", "phi3"]
            if self.attitude_form == "euler"
            else [f"R{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
        )
        point = np.concatenate([np.repeat(pp, 3), np.repeat(ap, len(akinds))]).astype(int)
        kind = np.array(["r1", "r2", "r3"] * len(pp) + akinds * len(ap), dtype=object)
        is_pos = np.concatenate([np.ones(3 * len(pp), bool), np.zeros(len(akinds) * len(ap), bool)])
        return RowInfo(point, kind, is_pos)

    @property
    def rows(self) -> RowInfo:
        return self._row_info  # type: ignore[attr-defined]

    @property
    def n_residuals(self) -> int:
        return len(self.rows.point)

    @property
    def n_postures(self) -> int:
        return len(self._posture_readings)  # type: ignore[attr-defined]

    @property
    def row_weights(self) -> np.ndarray:
        """Weight of each residual row, shape (n_res,)."""
        w = self.data.weight[self.rows.point].copy()
        w[~self.rows.is_position] *= self.attitude_weight
        return w

    def full_vector(self, x: np.ndarray) -> np.ndarray:
        """All parameter values [SI] with the estimated ones set to ``x``."""
        p = self.model.vector()
        p[list(self.estimate)] = x
        return p

    def initial(self) -> np.ndarray:
        """The estimated parameters' values in ``model`` [SI]."""
        return self.model.vector()[list(self.estimate)]

    # -- evaluation ---------------------------------------------------------
    def _predict(self, model: RobotModel):
        frames = chain_frames(model, self._posture_readings)  # type: ignore[attr-defined]
        q, link = self._posture_index, self._link  # type: ignore[attr-defined]
        T = frames.T_world_slot[link, q]  # (N_points, 4, 4)
        xyz = np.array([s.xyz for s in model.sites]).reshape(-1, 3)[self._site_index]  # type: ignore[attr-defined]
        p_world = np.einsum("nij,nj->ni", T[:, :3, :3], xyz) + T[:, :3, 3]
        return frames, T, p_world

    def residuals(self, x: np.ndarray, model: RobotModel | None = None) -> np.ndarray:
        """Unweighted residuals ``measured - predicted``, shape (n_res,).

        Position rows in the file's length unit, attitude rows in rad.
        """
        m = self.model.with_vector(self.full_vector(x)) if model is None else model
        _, T, p_world = self._predict(m)
        return self._residuals_from(T, p_world)

    def _residuals_from(self, T: np.ndarray, p_world: np.ndarray) -> np.ndarray:
        pp, ap = self._pos_points, self._att_points  # type: ignore[attr-defined]
        L = self.model.length_factor
        r_pos = (self.data.position[pp] - p_world[pp]) / L
        if self.attitude_form == "euler":
            r_att = wrap_angle(self.data.attitude[ap] - euler_zyx_from_matrix(T[ap, :3, :3]))
        else:
            r_att = (matrix_from_euler_zyx(self.data.attitude[ap]) - T[ap, :3, :3]).reshape(-1, 9)
        return np.concatenate([r_pos.ravel(), r_att.ravel()])

    def jacobian(self, x: np.ndarray, method: str = "exact") -> np.ndarray:
        """``X = d predicted / d x``, shape (n_res, n_estimated), unweighted.

        Parameters
        ----------
        x : array, shape (n_estimated,)
            Estimated parameter values [SI].
        method : {"exact", "numeric"}
            Analytic derivatives, or central differences (section 2.3.4).
        """
        if method == "exact":
            return self.residuals_and_jacobian(x)[1]
        if method == "numeric":
            return self.numeric_jacobian(x)
        raise ValueError(f"jacobian method: expected 'exact' or 'numeric', got {method!r}")

    def evaluate(self, x: np.ndarray, method: str = "exact") -> tuple[np.ndarray, np.ndarray]:
        """Residuals and Jacobian (``"exact"`` or ``"numeric"``) at ``x``."""
        if method == "numeric":
            return self.residuals(x), self.numeric_jacobian(x)
        return self.residuals_and_jacobian(x)

    def residuals_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and the analytic Jacobian at ``x`` in one pass."""
        model = self.model.with_vector(self.full_vector(x))
        frames, T, p_world = self._predict(model)
        Y = self._residuals_from(T, p_world)
        est = np.asarray(self.estimate, dtype=int)
        twist, first = parameter_twists(model, frames)
        first = first[est]
        tw_c = twist[:, :, est]  # (6, N, m): one contiguous (N, m) array per component
        q, link = self._posture_index, self._link  # type: ignore[attr-defined]
        pp, ap = self._pos_points, self._att_points  # type: ignore[attr-defined]
        L = self.model.length_factor
        blocks = []
        if len(pp):
            qp = q[pp]
            mask = first[None, :] <= link[pp, None]  # (Np, m)
            wx, wy, wz, vx, vy, vz = (tw_c[c][qp] for c in range(6))
            px, py, pz = (p_world[pp, c, None] for c in range(3))
            # dp = omega x p + v, one component at a time: (Np, 3, m)
            dp = np.empty((len(pp), 3, len(est)))
            dp[:, 0] = (wy * pz - wz * py + vx) * mask
            dp[:, 1] = (wz * px - wx * pz + vy) * mask
            dp[:, 2] = (wx * py - wy * px + vz) * mask
            self._site_columns(dp, pp, T, est)
            blocks.append(dp.reshape(-1, len(est)) / L)
        if len(ap):
            mask = first[None, :] <= link[ap, None]
            omega = np.stack([tw_c[c][q[ap]] * mask for c in range(3)], axis=-1)  # (Na, m, 3)
            R = T[ap, :3, :3]
            if self.attitude_form == "euler":
                E = euler_rate_matrix(euler_zyx_from_matrix(R))
                dphi = np.linalg.solve(E[:, None], omega[..., None])[..., 0]
                blocks.append(dphi.transpose(0, 2, 1).reshape(-1, len(est)))
            else:
                # dR/dq = [omega]x R: column j of dR is omega x (column j of R)
                dRt = np.cross(omega[:, :, None, :], R.transpose(0, 2, 1)[:, None], axis=-1)
                dR = dRt.transpose(0, 1, 3, 2).reshape(len(ap), len(est), 9)
                blocks.append(dR.transpose(0, 2, 1).reshape(-1, len(est)))
        X = np.concatenate(blocks, axis=0) if blocks else np.zeros((0, len(est)))
        return Y, X

    def _site_columns(self, dp, pp, T, est) -> None:
        """Fill in ``dp`` (Np, 3, m): derivatives w.r.t. estimated site coordinates."""
        params = self.model.parameters
        site_of_point = np.array(self.data.site, dtype=object)[pp]
        for col, idx in enumerate(est):
            p = params[idx]
            if p.kind != "site":
                continue
            name = p.name.rsplit(".", 1)[0]
            sel = site_of_point == name
            dp[sel, :, col] = T[pp[sel], :3, p.component]

    def numeric_jacobian(self, x: np.ndarray) -> np.ndarray:
        """Central-difference Jacobian of the predictions (section 2.3.4)."""
        x = np.asarray(x, dtype=float)
        params = [self.model.parameters[i] for i in self.estimate]
        h = np.empty(len(x))
        for j, p in enumerate(params):
            # the step moves a joint by about cbrt(eps) rad or m, as for theta0
            typical = max(abs(x[j]), 1.0)
            if p.kind in ("k", "poly"):
                power = 1 if p.kind == "k" else p.component
                vmax = np.max(np.abs(self.data.readings[:, p.slot - 1])) ** power
                if vmax > 0:
                    typical = max(abs(x[j]), 1.0 / vmax)
            h[j] = np.cbrt(np.finfo(float).eps) * typical
        X = np.empty((self.n_residuals, len(x)))
        for j in range(len(x)):
            xp, xm = x.copy(), x.copy()
            xp[j] += h[j]
            xm[j] -= h[j]
            # residual = measured - predicted, so d(predicted) = -(d residual)
            diff = self.residuals(xm) - self.residuals(xp)
            if self.attitude_form == "euler":
                att = ~self.rows.is_position
                diff[att] = wrap_angle(diff[att])
            X[:, j] = diff / (2.0 * h[j])
        return X
