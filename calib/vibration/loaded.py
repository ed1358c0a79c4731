"""What an end-effector accelerometer's receptance is, linearized about the loaded posture.

Two corrections to thesis eq. 3.2 (``{Y} = [X] {beta}`` with the static
Jacobian at the nominal posture), both of first order in the load and
neither in the thesis (docs/decomposition.md):

- **Where the robot is.** Under gravity (and a declared force) the robot
  vibrates about its *sagged* equilibrium, not the nominal posture. A model
  with compliance terms (:mod:`calib.kinematics.compliance`: parameter ``q``
  deflected by ``C_q tau_q``) says where that is; :func:`loaded_site_jacobian`
  takes the site's position and attitude Jacobian there (the twists of the
  deflected chain). Without compliance terms it is the rigid Jacobian.
- **What the accelerometer reads.** An accelerometer measures specific force,
  ``s = R^T (a - g)`` with ``R`` its attitude and ``g`` the gravitational
  acceleration (MuJoCo's accelerometer does too). A small rotation ``dphi``
  (world frame, ``R = (I + [dphi]x) R_0``) changes it by
  ``R_0^T (a - [dphi]x (a - g))``, to first order ``R_0^T (a + dphi x g)``:
  the sensor feels the tilt of gravity. Rotated back to the world and
  divided by ``-w^2``, the "receptance" is ``x + (g x dphi) / w^2``, so with
  ``x = J_pos beta`` and ``dphi = J_rot beta`` the effective Jacobian of a
  line is ``J_pos + [g]x J_rot / w^2`` (:func:`gravity_tilt`,
  :func:`line_jacobians`): 1.4 % of a rotation's column at 6 Hz on the A4
  (``g / w^2`` = 7 mm against an arm of 0.5 m), 0.02 % at 50 Hz.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.chain import chain_frames
from calib.kinematics.compliance import compliant_chain
from calib.kinematics.jacobian import parameter_twists, point_jacobian
from calib.kinematics.model import RobotModel

__all__ = ["SiteJacobian", "gravity_tilt", "line_jacobians", "loaded_site_jacobian"]


@dataclass(frozen=True, eq=False)
class SiteJacobian:
    """Position and attitude derivatives of one site per posture.

    Attributes
    ----------
    position : array, shape (N, 3, m)
        ``d p_world / d parameter`` [m per SI unit of the parameter].
    rotation : array, shape (N, 3, m)
        Small world-frame rotation of the site's frame per parameter
        [rad per SI unit of the parameter].
    """

    position: np.ndarray
    rotation: np.ndarray


def _per_posture(a: object, N: int, name: str) -> np.ndarray:
    v = np.asarray(a, dtype=float)
    if v.shape not in ((3,), (N, 3)) or not np.all(np.isfinite(v)):
        raise CalibInputError(f"{name}: expected 3 finite numbers or shape ({N}, 3), got {v.shape}")
    return np.broadcast_to(v, (N, 3)).copy()


def loaded_site_jacobian(
    model: RobotModel,
    readings: np.ndarray,
    site: str,
    *,
    params: Sequence[str],
    gravity: np.ndarray,
    force: np.ndarray | None = None,
    force_point: np.ndarray | None = None,
) -> SiteJacobian:
    """Jacobian of a site at the chain the model's compliance deflects under the load.

    The frames and parameter twists of
    :class:`calib.kinematics.compliance.CompliantChain` (``tau`` where the
    model's own compliance puts the chain, by fixed-point iteration) replace the
    rigid chain's, so each column is the parameter's twist at the sagged
    posture; a model without compliance terms gives the rigid Jacobian of
    :func:`calib.kinematics.jacobian.site_jacobian`.

    Parameters
    ----------
    model : RobotModel
        Geometry, mass table and compliance terms (e.g. a static fit with
        compliance, docs/compliance.md); never the truth of a lab.
    readings : array, shape (N, n)
        Transducer readings of the postures.
    site : str
        A site of ``model`` (the accelerometer's place).
    params : sequence of str, length m
        Parameters of the columns.
    gravity : array, shape (3,) or (N, 3)
        Gravitational acceleration in the world frame [m/s^2].
    force : array, shape (3,) or (N, 3), optional
        External force on the end effector, world frame [N] (default none).
    force_point : array, shape (3,) or (N, 3), optional
        Where it acts, end-effector frame [m] (default the origin).

    Returns
    -------
    SiteJacobian
        ``position`` and ``rotation``, shape (N, 3, m) each.

    Raises
    ------
    CalibInputError
        For a site or parameter the model does not have, or a load of the
        wrong shape.
    """
    V = np.atleast_2d(np.asarray(readings, dtype=float))
    N = len(V)
    g = _per_posture(gravity, N, "gravity")
    F = _per_posture(np.zeros(3) if force is None else force, N, "force")
    fp = _per_posture(np.zeros(3) if force_point is None else force_point, N, "force_point")
    try:
        est = np.array([model.parameter(p).index for p in params], dtype=int)
    except (KeyError, ValueError) as e:
        raise CalibInputError(f"params: {e}") from None
    sites = {s.name: s for s in model.sites}
    if site not in sites:
        raise CalibInputError(f"site {site!r}: not in the model ({', '.join(sites)})")
    hook = compliant_chain(model, V, g, F, fp)
    if hook is None:
        frames = chain_frames(model, V)
        twists = parameter_twists(model, frames)
    else:
        frames = hook.frames(model, V)
        twists = hook.twists(model, frames)
    _, dp = point_jacobian(model, frames, twists, est, np.arange(N), [site] * N)
    twist, first = twists
    moved = first[est] <= sites[site].link  # (m,)
    rot = twist[:3][:, :, est].transpose(1, 0, 2) * moved  # (N, 3, m)
    return SiteJacobian(dp, rot)


def gravity_tilt(rotation: np.ndarray, gravity: np.ndarray) -> np.ndarray:
    """``g x dphi`` per column: the gravity an accelerometer feels tilt (module doc).

    Parameters
    ----------
    rotation : array, shape (..., 3, m)
        World-frame rotation of the sensor per parameter [rad per SI unit]
        (:attr:`SiteJacobian.rotation`).
    gravity : array, shape (3,)
        Gravitational acceleration in the world frame [m/s^2] (MuJoCo's
        ``opt.gravity``; ``(0, 0, -9.81)`` pointing down).

    Returns
    -------
    array, shape (..., 3, m)
        ``[g]x rotation`` [m/s^2 per SI unit]; divided by ``w^2`` and added to
        the position Jacobian it gives the receptance's Jacobian at ``w``.
    """
    R = np.asarray(rotation, dtype=float)
    g = np.asarray(gravity, dtype=float)
    if R.ndim < 2 or R.shape[-2] != 3 or g.shape != (3,):
        raise CalibInputError(
            "gravity_tilt: expected rotation (..., 3, m) and gravity (3,), "
            f"got {R.shape}, {g.shape}"
        )
    gx = np.array([[0.0, -g[2], g[1]], [g[2], 0.0, -g[0]], [-g[1], g[0], 0.0]])
    return np.einsum("ij,...jm->...im", gx, R)


def line_jacobians(jacobian: np.ndarray, tilt: np.ndarray, freq_hz: np.ndarray) -> np.ndarray:
    """The receptance's Jacobian at every line: ``X + tilt / (2 pi f)^2``.

    Parameters
    ----------
    jacobian : array, shape (n, m)
        Position rows [m per SI unit].
    tilt : array, shape (n, m)
        :func:`gravity_tilt` of the same rows [m/s^2 per SI unit].
    freq_hz : array, shape (F,)
        Lines [Hz], > 0.

    Returns
    -------
    array, shape (F, n, m)
        [m per SI unit].
    """
    f = np.asarray(freq_hz, dtype=float)
    if f.ndim != 1 or np.any(~(f > 0)):
        raise CalibInputError("freq_hz: expected a 1-D array of lines > 0 Hz")
    w2 = (2 * np.pi * f) ** 2
    return np.asarray(jacobian)[None] + np.asarray(tilt)[None] / w2[:, None, None]
