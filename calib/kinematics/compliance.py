"""Joint compliance as parameters: deflections ``C_q tau_q`` of shape and ``theta0`` parameters.

A compliance term ``C_q`` of the model (:class:`~calib.kinematics.static_terms.ComplianceTerm`)
says that parameter ``q`` is, at each posture, ``q + C_q tau_q``: a stiff
joint of stiffness ``1 / C_q`` that moves the chain exactly as a change of
``q`` does (a drive's windup is ``alpha_i`` or ``theta0_i``, a bearing tilt
``beta_i`` or ``gamma_i``, a pedestal's give ``a_1``, ``b_1``). ``tau_q`` is
the generalized force the joint carries, by virtual work

    tau_q = sum_b m_b g . dp_b/dq + F . dp_F/dq        [N m] or [N]

over the bodies ``b`` moved by ``q`` (the mass table of the model, centres of
mass ``p_b``) and the external force ``F`` at ``p_F`` in the end-effector
frame; ``dp/dq = omega_q x p + v_q`` is the parameter's twist
(:func:`calib.kinematics.jacobian.parameter_twists`). Gravity and the force
are declared per posture by the measurement data.

First-order model (docs/compliance.md): ``tau`` is computed once, from the
model the fit starts from (the nominal geometry; undeflected when its ``C``
are zero, else at the chain its ``C`` deflect), and held fixed, so the
prediction is the rigid chain at the per-posture parameters ``p + C tau``
and is linear in ``C``. The neglected change of ``tau`` with the geometry
error is ``|dp| / L`` of ``C tau`` (the A4's 0.3 in of nominal error over a
27 in reach: about 1 %), with the deflection itself ``|C tau|`` of it
(second order); docs/compliance.md gives the sizes.

Derivatives are exact for this model: a parameter's column is its twist at
the deflected frames, and ``d/dC_q`` is ``tau_q`` times the column of ``q``.
:class:`CompliantChain` is the hook of :class:`calib.static.residuals.Problem`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from calib.kinematics.chain import ChainFrames, _joint_motion, chain_frames
from calib.kinematics.jacobian import _cross, parameter_twists  # the kernel's cross product
from calib.kinematics.model import RobotModel
from calib.kinematics.transforms import rot_y, rot_z, shape_transform

__all__ = [
    "DEFLECTED_ITERATIONS",
    "CompliantChain",
    "compliant_chain",
    "generalized_forces",
    "loaded_frames",
]

#: most fixed-point steps of tau at the deflected chain when the model's C are not all zero
#: (each divides the change by about 1 / |C dtau/dq|, 1e2 or more for a robot)
DEFLECTED_ITERATIONS = 20


def _targets(model: RobotModel) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the compliance parameters and of the parameters they deflect."""
    terms = [p for p in model.parameters if p.kind == "compliance"]
    return (
        np.array([p.index for p in terms], dtype=int),
        np.array([model.parameter(p.target).index for p in terms], dtype=int),
    )


def generalized_forces(
    model: RobotModel,
    readings: np.ndarray,
    gravity: np.ndarray,
    force: np.ndarray,
    force_point: np.ndarray,
    *,
    frames: ChainFrames | None = None,
    twists: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """Generalized force ``tau_q`` on each compliance term's parameter (virtual work).

    Parameters
    ----------
    model : RobotModel
        Geometry, mass table and compliance terms.
    readings : array, shape (Q, n)
        Transducer readings per posture.
    gravity : array, shape (Q, 3)
        Gravitational acceleration in the world frame [m/s^2] (zeros: none).
    force : array, shape (Q, 3)
        External force in the world frame [N] (zeros: none).
    force_point : array, shape (Q, 3)
        Where the force acts, in the end-effector frame (slot ``n + 1``) [m].
    frames, twists : optional
        The chain's frames and parameter twists to evaluate at (a deflected
        chain, :class:`CompliantChain`); default the rigid chain of ``model``.

    Returns
    -------
    array, shape (Q, T)
        ``tau_q`` [N m per rad for angle parameters, N for length parameters],
        one column per compliance term in model order.
    """
    terms, targets = _targets(model)
    V = np.atleast_2d(np.asarray(readings, dtype=float))
    frames = chain_frames(model, V) if frames is None else frames
    twist, first = parameter_twists(model, frames) if twists is None else twists
    omega, v = twist[:3][:, :, targets], twist[3:][:, :, targets]  # (3, Q, T)
    tau = np.zeros((len(V), len(terms)))

    def work(F: np.ndarray, T: np.ndarray, point: np.ndarray) -> np.ndarray:
        p = np.einsum("qij,qj->qi", T[:, :3, :3], point) + T[:, :3, 3]  # (Q, 3)
        vel = _cross(omega, p.T[:, :, None]) + v  # (3, Q, T)
        return np.einsum("qc,cqt->qt", F, vel)

    g = np.asarray(gravity, dtype=float)
    for body in model.masses:
        moved = first[targets] <= body.slot
        if body.mass and moved.any() and np.any(g):
            com = np.broadcast_to(body.com, (len(V), 3))
            tau += work(body.mass * g, frames.T_world_slot[body.slot], com) * moved
    F = np.asarray(force, dtype=float)
    if np.any(F):
        n = model.n_joints
        tau += work(F, frames.T_world_slot[n + 1], np.asarray(force_point, dtype=float))
    return tau


@dataclass(frozen=True, eq=False)
class CompliantChain:
    """The compliance hook of a calibration problem: fixed ``tau``, deflected chain.

    Attributes
    ----------
    tau : array, shape (Q, T)
        Generalized forces per posture and compliance term (:func:`generalized_forces`).
    terms : array of int, shape (T,)
        Indices of the compliance parameters in ``model.parameters``.
    targets : array of int, shape (T,)
        Indices of the parameters they deflect.
    """

    tau: np.ndarray
    terms: np.ndarray
    targets: np.ndarray

    def deflected(self, model: RobotModel) -> tuple[np.ndarray, np.ndarray]:
        """Per-posture shape and joint-offset changes ``C tau`` of ``model``'s values.

        Parameters
        ----------
        model : RobotModel
            Supplies the ``C`` values (same structure as the problem's model).

        Returns
        -------
        shape : array, shape (Q, n + 1, 6)
            Shape parameters at each posture [m, rad].
        dtheta : array, shape (Q, n)
            Joint-variable offsets from deflected ``theta0`` terms [rad, m].
        """
        C = model.vector()[self.terms]
        delta = self.tau * C  # (Q, T)
        Q, n = len(self.tau), model.n_joints
        shape = np.broadcast_to(model.shape, (Q, n + 1, 6)).copy()
        dtheta = np.zeros((Q, n))
        for t, idx in enumerate(self.targets):
            p = model.parameters[idx]
            if p.kind == "shape":
                shape[:, p.slot - 1, p.component] += delta[:, t]
            else:
                dtheta[:, p.slot - 1] += delta[:, t]
        return shape, dtheta

    def frames(self, model: RobotModel, readings: np.ndarray) -> ChainFrames:
        """Frames of the deflected chain (``chain_frames`` with per-posture parameters).

        Parameters
        ----------
        model : RobotModel
            Values (``C`` included) to evaluate.
        readings : array, shape (Q, n)
            Transducer readings of the problem's postures.

        Returns
        -------
        ChainFrames
            As :func:`calib.kinematics.chain.chain_frames`, deflected [m, rad].
        """
        V = np.atleast_2d(np.asarray(readings, dtype=float))
        n, Q = model.n_joints, len(V)
        shape, dtheta = self.deflected(model)
        theta = model.joint_values(V) + dtheta
        S = shape_transform(shape)  # (Q, n + 1, 4, 4)
        T_slot = np.empty((n + 2, Q, 4, 4))
        T_joint = np.empty((n, Q, 4, 4))
        T_slot[0] = np.eye(4)
        for i in range(n):
            T_joint[i] = T_slot[i] @ S[:, i]
            T_slot[i + 1] = T_joint[i] @ _joint_motion(model.joints[i], theta[:, i])
        T_slot[n + 1] = T_slot[n] @ S[:, n]
        return ChainFrames(T_slot, T_joint, theta, V)

    def twists(self, model: RobotModel, frames: ChainFrames) -> tuple[np.ndarray, np.ndarray]:
        """``parameter_twists`` of the deflected chain, with the compliance columns.

        The rigid twists depend on the frames and, for a slot's own ``alpha``
        and ``beta`` axes and origin, on that slot's shape values: those slots
        whose ``a b c alpha beta`` deflect get them per posture. The column of
        ``C_q`` is ``tau_q`` times the twist of ``q``.

        Parameters
        ----------
        model : RobotModel
            Values (``C`` included).
        frames : ChainFrames
            :meth:`frames` of ``model``.

        Returns
        -------
        twist : array, shape (6, Q, n_params)
        first_slot : array of int, shape (n_params,)
            As :func:`calib.kinematics.jacobian.parameter_twists`.
        """
        twist, first = parameter_twists(model, frames)
        shape, _ = self.deflected(model)
        ex, ey, ez = np.eye(3)
        params = [model.parameters[j] for j in self.targets]
        # gamma is the last rotation of its slot: it moves no axis of the slot's own twists
        for i in sorted({p.slot - 1 for p in params if p.kind == "shape" and p.component < 5}):
            A = frames.T_world_slot[i]
            R_A = A[:, :3, :3]
            origin = (A[:, :3, 3] + np.einsum("qij,qj->qi", R_A, shape[:, i, :3])).T
            Rz = rot_z(shape[:, i, 3])
            local = np.stack(
                [np.broadcast_to(ez, (len(Rz), 3)), Rz @ ey, Rz @ rot_y(shape[:, i, 4]) @ ex],
                axis=1,
            )  # (Q, 3 axes, 3)
            u = np.einsum("qij,qkj->iqk", R_A, local)  # (3, Q, 3)
            twist[:3, :, 6 * i + 3 : 6 * i + 6] = u
            twist[3:, :, 6 * i + 3 : 6 * i + 6] = _cross(origin[:, :, None], u)
        twist[:, :, self.terms] = twist[:, :, self.targets] * self.tau[None]
        first = first.copy()
        first[self.terms] = first[self.targets]
        return twist, first


def compliant_chain(
    model: RobotModel,
    readings: np.ndarray,
    gravity: np.ndarray,
    force: np.ndarray,
    force_point: np.ndarray,
) -> CompliantChain | None:
    """The compliance hook for ``model`` at these postures, or None without compliance terms.

    Parameters
    ----------
    model : RobotModel
        The model the fit starts from: ``tau`` is computed from its geometry
        (module doc, first-order model), at the chain its own ``C`` deflect
        when they are not zero.
    readings : array, shape (Q, n)
        Transducer readings per posture.
    gravity, force, force_point : array, shape (Q, 3)
        As for :func:`generalized_forces`.

    Returns
    -------
    CompliantChain or None
        None when the model declares no compliance term (the rigid chain).

    Raises
    ------
    ValueError
        When gravity is declared and the model has compliance terms but no
        mass table (gravity would silently load nothing).
    """
    if not model.compliance:
        return None
    if np.any(gravity) and not model.masses:
        raise ValueError(
            "compliance: the data declare gravity but the model has no mass table "
            "([[mass]] tables of the model file): gravity cannot load the compliance terms"
        )
    terms, targets = _targets(model)
    tau = generalized_forces(model, readings, gravity, force, force_point)
    if np.any(model.vector()[terms]):
        # the model's own compliance deflects the chain: tau where the chain then is, by
        # fixed-point iteration (each step multiplies the error by about |C dtau/dq|, the
        # deflection itself); a fit that starts from C = 0 keeps the first-order tau
        for _ in range(DEFLECTED_ITERATIONS):
            hook = CompliantChain(tau, terms, targets)
            frames = hook.frames(model, readings)
            previous, tau = (
                tau,
                generalized_forces(
                    model,
                    readings,
                    gravity,
                    force,
                    force_point,
                    frames=frames,
                    twists=hook.twists(model, frames),
                ),
            )
            if np.max(np.abs(tau - previous), initial=0.0) <= 1e-13 * np.max(np.abs(tau)):
                break
    return CompliantChain(tau, terms, targets)


def loaded_frames(
    model: RobotModel,
    readings: np.ndarray,
    gravity: np.ndarray,
    force: np.ndarray,
    force_point: np.ndarray,
) -> ChainFrames:
    """Frames of ``model`` under a declared load: deflected by its compliance terms.

    For predictions with a calibrated model (held-out postures): ``tau`` comes
    from the geometry of ``model`` itself. Without compliance terms this is
    :func:`calib.kinematics.chain.chain_frames`.

    Parameters
    ----------
    model : RobotModel
        The model that predicts.
    readings : array, shape (Q, n)
        Transducer readings per posture.
    gravity, force, force_point : array, shape (Q, 3)
        As for :func:`generalized_forces`.

    Returns
    -------
    ChainFrames
        [m, rad].
    """
    hook = compliant_chain(model, readings, gravity, force, force_point)
    return chain_frames(model, readings) if hook is None else hook.frames(model, readings)
