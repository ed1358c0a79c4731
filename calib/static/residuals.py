"""Residual vector ``{Y}`` and Jacobian ``[X]`` of a calibration problem.

``Y = sqrt(w) (measured - predicted)`` stacked over calibration points
(eqs. 2.6-2.8) and ``X = dY_predicted / dp`` (eq. 2.11), for position rows
(site coordinates), attitude rows (ZYX Euler angles, wrapped; or the nine
rotation-matrix elements, the thesis' 4x4 form of section 2.3.4).

Everything is SI: position rows in metres, attitude rows in radians (Euler
angles) or dimensionless (matrix elements), parameters in m, rad and
reading-unit slopes. :class:`Problem` maps the estimated subset into the
full model. The analytic derivatives come from
:mod:`calib.kinematics.jacobian` (parameter twists); a model with compliance
terms evaluates the deflected chain of :mod:`calib.kinematics.compliance`
under the loads the data declare (docs/compliance.md).

The thesis' sums of squares mix inches and radians (Table 2.2) with equal
weight per file length unit and per radian; that is the default attitude
weight here, ``attitude_weight = length_factor ** 2`` [m^2/rad^2], so that the
SI sums of squares are the thesis' ones times ``length_factor ** 2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.kinematics.chain import ChainFrames, chain_frames, frames_at
from calib.kinematics.compliance import compliant_chain
from calib.kinematics.jacobian import parameter_twists, point_jacobian
from calib.kinematics.model import RobotModel
from calib.kinematics.transforms import (
    euler_rate_matrix,
    euler_zyx_from_matrix,
    matrix_from_euler_zyx,
    wrap_angle,
)
from calib.static.measurements import MeasurementSet
from calib.static.numeric_jacobian import numeric_jacobian

__all__ = ["ATTITUDE_FORMS", "Problem", "RowInfo", "thesis_attitude_weight"]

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
        True for position rows [m], False for attitude rows [rad].
    """

    point: np.ndarray
    kind: np.ndarray
    is_position: np.ndarray


def thesis_attitude_weight(model: RobotModel) -> float:
    """The thesis' attitude weight in SI: one file length unit weighs as one radian.

    Parameters
    ----------
    model : RobotModel
        Supplies the file length unit.

    Returns
    -------
    float
        ``length_factor ** 2`` [m^2/rad^2]: Table 2.2's SSQ adds inches^2
        and rad^2 with weight 1 each (section 2.3.2).
    """
    return model.length_factor**2


#: a problem keeps a copy of its last Jacobian when it has at most this many elements
#: (small fits evaluate again where the last one ended; large ones keep their memory)
CACHED_JACOBIAN_ELEMENTS = 1 << 18


@dataclass(frozen=True, eq=False)
class _Evaluation:
    """The last evaluation of a :class:`Problem` (estimates as bytes)."""

    key: bytes
    estimate: tuple[int, ...]
    model: RobotModel
    frames: ChainFrames
    Y: np.ndarray | None
    X: np.ndarray | None
    p_world: np.ndarray | None = None


def _same_layout(a: RobotModel, b: RobotModel) -> bool:
    """Whether two models give the same residual layout (joints, site names and links)."""
    if a is b:
        return True
    if a.compliance or b.compliance:  # the loads' tau depend on the model's values
        return False
    return a.joints == b.joints and [(s.name, s.link) for s in a.sites] == [
        (s.name, s.link) for s in b.sites
    ]


@dataclass(frozen=True, eq=False)
class Problem:
    """A calibration problem: a model structure, data, and what is estimated.

    Parameters
    ----------
    model : RobotModel
        Supplies the structure and the values of the parameters not estimated.
    data : MeasurementSet
        The calibration points [SI].
    estimate : tuple of int
        Indices (into ``model.parameters``) of the estimated parameters.
    use_position, use_attitude : bool
        Which measured quantities enter the residuals.
    attitude_form : {"euler", "matrix"}
        Euler-angle residuals (eq. 2.10, wrapped) or rotation-matrix elements.
    attitude_weight : float, optional
        Weight of attitude rows relative to position rows [m^2/rad^2]
        (section 2.3.2); default :func:`thesis_attitude_weight`.
    """

    model: RobotModel
    data: MeasurementSet
    estimate: tuple[int, ...]
    use_position: bool = True
    use_attitude: bool = True
    attitude_form: str = "euler"
    attitude_weight: float | None = None

    def __post_init__(self) -> None:
        if self.attitude_form not in ATTITUDE_FORMS:
            raise ValueError(f"attitude_form: expected one of {ATTITUDE_FORMS}")
        w = self.attitude_weight
        w_att = thesis_attitude_weight(self.model) if w is None else float(w)
        if not (np.isfinite(w_att) and w_att > 0):
            raise ValueError(f"attitude_weight: expected a finite number > 0, got {w_att}")
        object.__setattr__(self, "attitude_weight", w_att)
        object.__setattr__(self, "_w_att", w_att)
        names = {s.name for s in self.model.sites}
        if not set(self.data.site) <= names:  # the first unknown site, named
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
        site_index = np.fromiter(
            map(order.__getitem__, self.data.site), dtype=int, count=len(self.data.site)
        )
        link = np.array([s.link for s in self.model.sites], dtype=int)[site_index]
        object.__setattr__(self, "_site_index", site_index)
        object.__setattr__(self, "_posture_index", index)
        object.__setattr__(self, "_posture_readings", readings)
        object.__setattr__(self, "_link", link)
        hook = None  # a rigid model: the plain chain, unchanged
        if self.model.compliance:
            try:
                hook = compliant_chain(self.model, readings, *self.data.posture_loads())
            except ValueError as e:
                raise ValueError(f"{self.data.source}: {e}") from None
        object.__setattr__(self, "_compliance", hook)
        pos = self.data.has_position & self.use_position
        att = self.data.has_attitude & self.use_attitude
        object.__setattr__(self, "_pos_points", np.flatnonzero(pos))
        sites = self.data.site
        pos_sites = list(sites) if pos.all() else [sites[i] for i in np.flatnonzero(pos)]
        object.__setattr__(self, "_pos_sites", pos_sites)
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
        kind = np.concatenate(  # np.array(["r1", "r2", "r3"] * len(pp) + ...), without the list
            [
                np.tile(np.array(["r1", "r2", "r3"], dtype=object), len(pp)),
                np.tile(np.array(akinds, dtype=object), len(ap)),
            ]
        )
        is_pos = np.concatenate([np.ones(3 * len(pp), bool), np.zeros(len(akinds) * len(ap), bool)])
        return RowInfo(point, kind, is_pos)

    @property
    def rows(self) -> RowInfo:
        """What each residual row is (:class:`RowInfo`)."""
        return self._row_info  # type: ignore[attr-defined]

    @property
    def n_residuals(self) -> int:
        """Number of residual rows."""
        return len(self.rows.point)

    @property
    def n_postures(self) -> int:
        """Number of distinct postures in the data."""
        return len(self._posture_readings)  # type: ignore[attr-defined]

    @property
    def posture_of_row(self) -> np.ndarray:
        """Posture index of each residual row, shape (n_res,)."""
        return self._posture_index[self.rows.point]  # type: ignore[attr-defined]

    @property
    def row_weights(self) -> np.ndarray:
        """Weight of each residual row, shape (n_res,) [1 for position rows, m^2/rad^2]."""
        w = self.data.weight[self.rows.point].copy()
        w[~self.rows.is_position] *= self._w_att  # type: ignore[attr-defined]
        return w

    def full_vector(self, x: np.ndarray) -> np.ndarray:
        """All parameter values with the estimated ones set to ``x``.

        Parameters
        ----------
        x : array, shape (n_estimated,)
            Estimated parameter values [SI].

        Returns
        -------
        array, shape (n_params,)
            Values [SI] in the order of ``model.parameters``.
        """
        p = self.model.vector()
        p[list(self.estimate)] = x
        return p

    def initial(self) -> np.ndarray:
        """The estimated parameters' values in ``model``.

        Returns
        -------
        array, shape (n_estimated,)
            Values [SI].
        """
        return self.model.vector()[list(self.estimate)]

    def with_estimate(self, estimate: tuple[int, ...], model: RobotModel | None = None) -> Problem:
        """The same data and residual options with other estimated parameters.

        Parameters
        ----------
        estimate : tuple of int
            Indices of the parameters to estimate.
        model : RobotModel, optional
            Replaces the model (same structure); default this problem's.

        Returns
        -------
        Problem
        """
        if model is None or _same_layout(model, self.model):
            # the same points, rows and sites: the layout is this problem's, not worked out again
            new = object.__new__(Problem)
            new.__dict__.update(self.__dict__)
            object.__setattr__(new, "estimate", tuple(estimate))
            if model is not None:
                object.__setattr__(new, "model", model)
            return new
        return Problem(
            self.model if model is None else model,
            self.data,
            tuple(estimate),
            self.use_position,
            self.use_attitude,
            self.attitude_form,
            self.attitude_weight,
        )

    # -- evaluation ---------------------------------------------------------
    def _frames(self, model: RobotModel) -> ChainFrames:
        if self._compliance is not None:  # type: ignore[attr-defined]
            return self._compliance.frames(model, self._posture_readings)  # type: ignore[attr-defined]
        return chain_frames(model, self._posture_readings)  # type: ignore[attr-defined]

    def _twists(
        self, model: RobotModel, frames: ChainFrames, est: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The twists of the estimated columns (``est``), in their order."""
        if self._compliance is not None:  # type: ignore[attr-defined]
            twist, first = self._compliance.twists(model, frames)  # type: ignore[attr-defined]
            return twist.take(est, axis=2), first[est]  # C order (the kernel gathers rows)
        return parameter_twists(model, frames, est)

    def _attitude_frames(self, frames: ChainFrames) -> np.ndarray:
        ap = self._att_points  # type: ignore[attr-defined]
        q, link = self._posture_index, self._link  # type: ignore[attr-defined]
        return frames_at(frames.T_world_slot, link[ap], q[ap])

    def _positions(self, model: RobotModel, frames: ChainFrames) -> np.ndarray:
        pp = self._pos_points  # type: ignore[attr-defined]
        q = self._posture_index[pp]  # type: ignore[attr-defined]
        T = frames_at(frames.T_world_slot, self._link[pp], q)  # type: ignore[attr-defined]
        site_index = self._site_index[pp]  # type: ignore[attr-defined]
        xyz = np.array([s.xyz for s in model.sites]).reshape(-1, 3)[site_index]
        return np.einsum("nij,nj->ni", T[:, :3, :3], xyz) + T[:, :3, 3]

    def residuals(self, x: np.ndarray, model: RobotModel | None = None) -> np.ndarray:
        """Unweighted residuals ``measured - predicted`` (eqs. 2.6, 2.7).

        Parameters
        ----------
        x : array, shape (n_estimated,)
            Estimated parameter values [SI].
        model : RobotModel, optional
            Evaluate this model instead of ``x``.

        Returns
        -------
        array, shape (n_res,)
            Position rows [m], attitude rows [rad] (Euler) or matrix elements.
        """
        if model is not None:
            frames = self._frames(model)
            return self._residuals_from(
                self._positions(model, frames), self._attitude_frames(frames)
            )
        last = self._last_at(x)
        if last is not None and last.Y is not None:
            return last.Y.copy()
        m, frames = (last.model, last.frames) if last is not None else self._model_frames(x)
        p_world = self._positions(m, frames)
        Y = self._residuals_from(p_world, self._attitude_frames(frames))
        # the caller may scale Y in place; the positions are the Jacobian's, if it follows
        self._remember(x, m, frames, Y.copy(), None, p_world)
        return Y

    def _residuals_from(self, p_world: np.ndarray, T_att: np.ndarray) -> np.ndarray:
        pp, ap = self._pos_points, self._att_points  # type: ignore[attr-defined]
        r_pos = self.data.position[pp] - p_world
        if self.attitude_form == "euler":
            r_att = wrap_angle(self.data.attitude[ap] - euler_zyx_from_matrix(T_att[:, :3, :3]))
        else:
            r_att = (matrix_from_euler_zyx(self.data.attitude[ap]) - T_att[:, :3, :3]).reshape(
                -1, 9
            )
        return np.concatenate([r_pos.ravel(), r_att.ravel()])

    def jacobian(self, x: np.ndarray, method: str = "exact") -> np.ndarray:
        """``X = d predicted / d x`` (eq. 2.11), unweighted.

        Parameters
        ----------
        x : array, shape (n_estimated,)
            Estimated parameter values [SI].
        method : {"exact", "numeric"}
            Analytic derivatives, or central differences (section 2.3.4).

        Returns
        -------
        array, shape (n_res, n_estimated)
            Position rows [m per SI unit], attitude rows [rad per SI unit].
        """
        if method == "exact":
            return self.residuals_and_jacobian(x)[1]
        if method == "numeric":
            return self.numeric_jacobian(x)
        raise ValueError(f"jacobian method: expected 'exact' or 'numeric', got {method!r}")

    def evaluate(self, x: np.ndarray, method: str = "exact") -> tuple[np.ndarray, np.ndarray]:
        """Residuals and Jacobian at ``x``.

        Parameters
        ----------
        x : array, shape (n_estimated,)
            Estimated parameter values [SI].
        method : {"exact", "numeric"}
            As in :meth:`jacobian`.

        Returns
        -------
        Y : array, shape (n_res,)
            :meth:`residuals`.
        X : array, shape (n_res, n_estimated)
            :meth:`jacobian`.
        """
        if method == "numeric":
            return self.residuals(x), self.numeric_jacobian(x)
        return self.residuals_and_jacobian(x)

    def residuals_and_jacobian(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals and the analytic Jacobian at ``x`` in one pass.

        Parameters
        ----------
        x : array, shape (n_estimated,)
            Estimated parameter values [SI].

        Returns
        -------
        Y : array, shape (n_res,)
            :meth:`residuals` [m, rad].
        X : array, shape (n_res, n_estimated)
            :meth:`jacobian` [m or rad per SI unit].
        """
        last = self._last_at(x)
        if last is not None and last.X is not None:
            return last.Y.copy(), last.X.copy()  # type: ignore[union-attr]
        model, frames = (last.model, last.frames) if last is not None else self._model_frames(x)
        # a trial step's residuals at x (the same frames): its positions and residuals,
        # computed as below, are not computed again
        kept = (
            last if last is not None and last.Y is not None and last.p_world is not None else None
        )
        est = np.asarray(self.estimate, dtype=int)
        twists = self._twists(model, frames, est)
        q = self._posture_index  # type: ignore[attr-defined]
        pp, ap = self._pos_points, self._att_points  # type: ignore[attr-defined]
        sites = self._pos_sites  # type: ignore[attr-defined]
        site_index = self._site_index[pp]  # type: ignore[attr-defined]
        p_world, dp = point_jacobian(
            model,
            frames,
            twists,
            est,
            q[pp],
            sites,
            selected=True,
            site_index=site_index,
            p_world=None if kept is None else kept.p_world,
        )
        T_att = self._attitude_frames(frames)
        Y = self._residuals_from(p_world, T_att) if kept is None else kept.Y.copy()  # type: ignore[union-attr]
        blocks = [dp.reshape(-1, len(est))]
        if len(ap):
            twist, first = twists  # the estimated columns
            mask = first[None, :] <= self._link[ap, None]  # type: ignore[attr-defined]
            tw_c = twist[:3]
            omega = np.stack([tw_c[c][q[ap]] * mask for c in range(3)], axis=-1)  # (Na, m, 3)
            R = T_att[:, :3, :3]
            if self.attitude_form == "euler":
                E = euler_rate_matrix(euler_zyx_from_matrix(R))
                dphi = np.linalg.solve(E[:, None], omega[..., None])[..., 0]
                blocks.append(dphi.transpose(0, 2, 1).reshape(-1, len(est)))
            else:
                # dR/dq = [omega]x R: column j of dR is omega x (column j of R)
                dRt = np.cross(omega[:, :, None, :], R.transpose(0, 2, 1)[:, None], axis=-1)
                dR = dRt.transpose(0, 1, 3, 2).reshape(len(ap), len(est), 9)
                blocks.append(dR.transpose(0, 2, 1).reshape(-1, len(est)))
        # one block (no attitude rows): the reshaped array itself, not a copy of it
        X = blocks[0] if len(blocks) == 1 else np.concatenate(blocks, axis=0)
        small = X.size <= CACHED_JACOBIAN_ELEMENTS
        self._remember(x, model, frames, Y.copy(), X.copy() if small else None, p_world)
        return Y, X

    # -- the last evaluation, for the next call at the same estimates ------------
    def _model_frames(self, x: np.ndarray) -> tuple[RobotModel, ChainFrames]:
        model = self.model.with_vector(self.full_vector(x))
        return model, self._frames(model)

    def _last_at(self, x: np.ndarray) -> _Evaluation | None:
        last = self.__dict__.get("_last")
        key = np.asarray(x, dtype=float).tobytes()
        if last is not None and last.key == key and last.estimate == self.estimate:
            return last
        return None

    def _remember(self, x, model, frames, Y, X, p_world=None) -> None:
        key = np.asarray(x, dtype=float).tobytes()
        last = _Evaluation(key, self.estimate, model, frames, Y, X, p_world)
        object.__setattr__(self, "_last", last)

    def forget(self) -> None:
        """Drop the kept last evaluation (its frames hold memory of the size of the data).

        A problem keeps the model, frames, residuals and (for small problems)
        Jacobian of its last evaluation: a Marquardt step evaluates the
        residuals at a trial point and then, once accepted, the Jacobian
        there; a relinearized or reweighted fit starts where the last ended.
        Each is returned as computed then (copies), so results do not change.
        """
        self.__dict__.pop("_last", None)

    def numeric_jacobian(self, x: np.ndarray) -> np.ndarray:
        """Central-difference Jacobian of the predictions (section 2.3.4).

        Parameters
        ----------
        x : array, shape (n_estimated,)
            Estimated parameter values [SI].

        Returns
        -------
        array, shape (n_res, n_estimated)
            As :meth:`jacobian` (:func:`calib.static.numeric_jacobian.numeric_jacobian`).
        """
        return numeric_jacobian(self, x)
