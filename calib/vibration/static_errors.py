"""The static model's uncertainty in the vibrational decomposition (errors in variables).

The decomposition's Jacobian ``X(p)`` (the sagged line Jacobians of
:mod:`calib.vibration.loaded`) is the user's static model's, and ``p`` is an
estimate: the static fit determines some directions of ``p`` to the CMA's
noise, and leaves others (the splits inside its redundant groups, which no
static data separate) where the nominal model put them, uncertain by the
manufacturer's tolerances. A line's estimate ``beta = P Y`` with the wrong
Jacobian is off by, to first order in ``dp = p_hat - p``,

    d beta = G dp,   G = -P [dX/dp_1 beta, ..., dX/dp_k beta]

(``P`` the line's solve operator, :func:`calib.vibration.noise.solve_operator`),
and with ``dp ~ N(0, Sigma_p)`` its covariance gains ``G Sigma_p G^H``
(:func:`calib.vibration.decompose.decompose`'s ``static_*`` arguments).

- :class:`ParameterTolerances`: the declared prior standard deviations of the
  static parameters about the nominal model [SI], a calib input;
- :func:`static_posterior`: ``Sigma_p = (J^T W J + P^-1)^-1`` of the full
  static parameter vector, ``J, W`` the static fit's Jacobian and whitening,
  ``P`` the prior: directions the data determine get the data's uncertainty,
  the others the prior's;
- :func:`jacobian_sensitivity`: ``dX/dp`` of a site's sagged position Jacobian
  and of its gravity tilt, by central differences of
  :func:`calib.vibration.loaded.loaded_site_jacobian`;
- :func:`one_robot_z_range`: the rms ``|z|`` range to expect for one robot.
  The static term is one draw shared by every line, so it does not average
  out over lines: the mean ``|z|^2`` over lines is the noise part (which
  averages) plus the quadratic form ``dp^T M dp`` of that one draw.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel, fit_weighting
from calib.static.residuals import Problem

from .loaded import gravity_tilt, loaded_site_jacobian

__all__ = [
    "JacobianSensitivity",
    "ParameterTolerances",
    "StaticPosterior",
    "jacobian_sensitivity",
    "one_robot_z_range",
    "posterior_covariance",
    "static_posterior",
]


@dataclass(frozen=True, eq=False)
class ParameterTolerances:
    """Declared standard deviations of static parameters about their nominal values.

    What the user knows before any calibration (the manufacturer's tolerances);
    never the values of a lab's truth. A parameter not named is known exactly.

    Attributes
    ----------
    names : tuple of str
        Parameter names of a :class:`~calib.kinematics.model.RobotModel`.
    std : array, shape (len(names),)
        Prior standard deviation of each [SI: m, rad, per reading, m/N ...],
        ``> 0``; ``inf`` for no prior (only the data determine it).

    Raises
    ------
    CalibInputError
        ``"tolerances: ..."`` for a repeated name, a shape that does not match
        the names, or a standard deviation that is not ``> 0`` (``nan``, ``0``,
        negative).
    """

    names: tuple[str, ...]
    std: np.ndarray

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.names)
        std = np.asarray(self.std, dtype=float)
        if std.shape != (len(names),):
            raise CalibInputError(
                f"tolerances: expected {len(names)} standard deviations like the names, "
                f"got shape {std.shape}"
            )
        seen: set[str] = set()
        for n, s in zip(names, std, strict=True):
            if n in seen:
                raise CalibInputError(f"tolerances: parameter {n!r} given twice")
            seen.add(n)
            if not s > 0:
                raise CalibInputError(
                    f"tolerances: parameter {n!r}: expected a standard deviation > 0 "
                    f"(inf: no prior), got {s}"
                )
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "std", std.copy())

    @classmethod
    def from_mapping(cls, std: Mapping[str, float]) -> ParameterTolerances:
        """Tolerances from ``{name: standard deviation [SI]}``.

        Parameters
        ----------
        std : mapping of str to float

        Returns
        -------
        ParameterTolerances
        """
        return cls(tuple(std), np.array([float(v) for v in std.values()]))

    def indices(self, model: RobotModel) -> np.ndarray:
        """Indices of the named parameters in ``model.parameters``, in this order.

        Parameters
        ----------
        model : RobotModel

        Returns
        -------
        array of int, shape (len(names),)

        Raises
        ------
        CalibInputError
            ``"tolerances: parameter 'x': not in the model ..."``.
        """
        known = {p.name: p.index for p in model.parameters}
        missing = [n for n in self.names if n not in known]
        if missing:
            raise CalibInputError(
                f"tolerances: parameter {missing[0]!r}: not in the model {model.name!r}"
            )
        return np.array([known[n] for n in self.names], dtype=int)

    def precision(self) -> np.ndarray:
        """The prior's precision ``P^-1``: ``1 / std^2`` (0 for no prior), shape (n,)."""
        return np.where(np.isinf(self.std), 0.0, 1.0 / self.std**2)


@dataclass(frozen=True, eq=False)
class StaticPosterior:
    """The posterior covariance of the static model's uncertain parameters.

    Attributes
    ----------
    names : tuple of str
        The parameters (those of the tolerances).
    covariance : array, shape (n, n)
        ``(J^T W J + P^-1)^-1`` [SI^2].
    prior_std : array, shape (n,)
        The declared tolerances [SI] (``inf``: no prior).
    """

    names: tuple[str, ...]
    covariance: np.ndarray
    prior_std: np.ndarray

    @property
    def std(self) -> np.ndarray:
        """Posterior standard deviations [SI], shape (n,)."""
        return np.sqrt(np.diag(self.covariance))


def posterior_covariance(weighted_jacobian: np.ndarray, precision: np.ndarray) -> np.ndarray:
    """``(J_w^T J_w + diag(precision))^-1`` from a whitened Jacobian and a diagonal prior.

    Parameters
    ----------
    weighted_jacobian : array, shape (n_res, n)
        ``W^(1/2) J``: the static residuals' Jacobian, whitened by the declared
        noise [1 per SI unit of each parameter].
    precision : array, shape (n,)
        The prior's ``1 / std^2`` (0: no prior) [1 / SI^2].

    Returns
    -------
    array, shape (n, n)
        [SI^2].

    Raises
    ------
    CalibInputError
        When a direction is determined neither by the data nor by the prior
        (the normal matrix is singular), naming the parameters involved.
    """
    J = np.asarray(weighted_jacobian, dtype=float)
    prec = np.asarray(precision, dtype=float)
    if J.ndim != 2 or prec.shape != (J.shape[1],) or np.any(~(prec >= 0)):
        raise CalibInputError(
            f"posterior: expected a Jacobian (n_res, n) and n precisions >= 0, "
            f"got {J.shape} and {prec.shape}"
        )
    # scaled so that the eigenvalues compare parameters of any unit
    H = J.T @ J + np.diag(prec)
    d = np.sqrt(np.diag(H))
    if np.any(~(d > 0)) or not np.all(np.isfinite(H)):
        bad = np.flatnonzero(~(d > 0))
        raise CalibInputError(f"posterior: parameters {bad.tolist()} determined by nothing")
    lam, V = np.linalg.eigh(H / np.outer(d, d))
    if lam[0] <= 1e-12 * lam[-1]:
        raise CalibInputError(
            "posterior: a combination of the parameters "
            f"{np.flatnonzero(np.abs(V[:, 0]) > 0.1).tolist()} is determined neither by "
            "the data nor by the tolerances (give them a prior)"
        )
    return (V / lam) @ V.T / np.outer(d, d)


def static_posterior(
    model: RobotModel,
    data: MeasurementSet,
    tolerances: ParameterTolerances,
    *,
    noise: NoiseModel | None = None,
) -> StaticPosterior:
    """``Sigma_p = (J^T W J + P^-1)^-1`` of the static fit at ``model`` (module doc).

    Parameters
    ----------
    model : RobotModel
        The static fit's model (its geometry, compliance terms and mass table).
    data : MeasurementSet
        The fit's calibration points (with their declared load).
    tolerances : ParameterTolerances
        The uncertain parameters and their prior; every other parameter of
        ``model`` is taken as known.
    noise : NoiseModel, optional
        The fit's declared noise (its whitening); None: the data's weights.

    Returns
    -------
    StaticPosterior
    """
    idx = tolerances.indices(model)
    problem = Problem(model, data, tuple(int(i) for i in idx))
    x = problem.initial()
    Jw = fit_weighting(problem, x, noise)(problem.jacobian(x))
    cov = posterior_covariance(Jw, tolerances.precision())
    return StaticPosterior(tolerances.names, cov, tolerances.std.copy())


@dataclass(frozen=True, eq=False)
class JacobianSensitivity:
    """Derivatives of a site's sagged Jacobian and gravity tilt by the static parameters.

    Attributes
    ----------
    names : tuple of str, length k
        The static parameters differentiated by.
    position : array, shape (N, 3, m, k)
        ``d J_pos / d p_j`` [m per SI unit of the column per SI unit of ``p_j``].
    tilt : array, shape (N, 3, m, k)
        ``d tilt / d p_j`` (:func:`calib.vibration.loaded.gravity_tilt`) [m/s^2 per ...].
    steps : array, shape (k,)
        The central differences' steps [SI unit of ``p_j``].
    """

    names: tuple[str, ...]
    position: np.ndarray
    tilt: np.ndarray
    steps: np.ndarray


def jacobian_sensitivity(
    model: RobotModel,
    readings: np.ndarray,
    site: str,
    *,
    params: Sequence[str],
    gravity: np.ndarray,
    wrt: Sequence[str],
    steps: np.ndarray,
    hold: Literal["readings", "joints"] = "readings",
) -> JacobianSensitivity:
    """``dX/dp``: central differences of the sagged Jacobian and its tilt.

    The Jacobian of :func:`calib.vibration.loaded.loaded_site_jacobian` (with
    the model's compliance deflecting the chain under ``gravity``) and its
    :func:`~calib.vibration.loaded.gravity_tilt`, at ``p +- h_j e_j`` for
    each ``p_j`` of ``wrt``. Choose ``h_j`` a small fraction of ``p_j``'s
    uncertainty (the truncation error is ``O(h^2)``).

    What is held fixed must be what fixes the postures of the Jacobian the
    decomposition uses: a posture given by its transducer readings (a
    controller servoing its encoders: an error in ``theta0`` or ``k`` moves
    the joint) or by its joint positions (a lab that builds its rig at the
    planned joint positions and takes the user's Jacobian there, as
    ``calbench run`` does: ``theta0`` and ``k`` then do not enter the
    Jacobian at all, and holding the readings would give them the derivative
    of a joint motion the data never had; docs/decomposition.md).

    Parameters
    ----------
    model : RobotModel
        The user's static model.
    readings : array, shape (N, n)
        Transducer readings of the postures under ``model`` (with
        ``hold="joints"``: they fix the joint positions ``model`` gives them,
        and each perturbed model gets the readings of those positions,
        :meth:`~calib.kinematics.model.RobotModel.readings_for`).
    site : str
        The accelerometer's site.
    params : sequence of str, length m
        The decomposition's parameters (the Jacobian's columns).
    gravity : array, shape (3,)
        Declared gravitational acceleration, world frame [m/s^2].
    wrt : sequence of str, length k
        The static parameters to differentiate by.
    steps : array, shape (k,)
        ``h_j > 0`` [SI unit of each].
    hold : {"readings", "joints"}
        What fixes the postures while ``p`` moves (see above).

    Returns
    -------
    JacobianSensitivity

    Raises
    ------
    CalibInputError
        ``"steps: ..."`` for steps that are not finite and ``> 0``;
        ``"hold: ..."`` for another value than ``"readings"`` or ``"joints"``.
    ValueError
        ``hold="joints"`` with a model whose transducers have polynomial terms
        (:meth:`~calib.kinematics.model.RobotModel.readings_for` is defined for
        the linear model only).
    """
    g = np.asarray(gravity, dtype=float)
    h = np.asarray(steps, dtype=float)
    if h.shape != (len(wrt),) or np.any(~(h > 0)) or not np.all(np.isfinite(h)):
        raise CalibInputError(f"steps: expected {len(wrt)} finite steps > 0, got {h.shape}")
    if hold not in ("readings", "joints"):
        raise CalibInputError(f"hold: expected 'readings' or 'joints', got {hold!r}")
    idx = ParameterTolerances(tuple(wrt), np.ones(len(wrt))).indices(model)
    v0 = model.vector()
    V = np.atleast_2d(np.asarray(readings, dtype=float))
    theta = model.joint_values(V) if hold == "joints" else None

    def at(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = model.with_vector(v)
        Vm = V if theta is None else m.readings_for(theta)
        J = loaded_site_jacobian(m, Vm, site, params=params, gravity=g)
        return J.position, gravity_tilt(J.rotation, g)

    pos = np.empty((len(V), 3, len(params), len(wrt)))
    tilt = np.empty_like(pos)
    for j, (i, hj) in enumerate(zip(idx, h, strict=True)):
        up, dn = v0.copy(), v0.copy()
        up[i] += hj
        dn[i] -= hj
        (pu, tu), (pd, td) = at(up), at(dn)
        pos[..., j] = (pu - pd) / (2 * hj)
        tilt[..., j] = (tu - td) / (2 * hj)
    return JacobianSensitivity(tuple(wrt), pos, tilt, h.copy())


def one_robot_z_range(
    noise_var: np.ndarray,
    static_gain: np.ndarray,
    covariance: np.ndarray,
    noise_dof: np.ndarray,
    alpha: float = 1e-3,
) -> tuple[float, float, float]:
    """Range of the rms ``|z|`` (total standard errors) over lines for ONE robot.

    With ``z_l = (e_l + g_l dp) / s_l``, ``s_l^2 = n_l + g_l Sigma g_l^H``,
    noise ``e_l`` of variance ``n_l`` (independent over lines, each ``|e|^2 /
    n_l`` as ``F(2, 2 nu_l)``) and one static draw ``dp ~ N(0, Sigma)`` for
    all lines, the mean of ``|z_l|^2`` is

        sum_l (n_l / s_l^2) |e~_l|^2 / L  +  cross terms  +  dp^T M dp,
        M = Re(sum_l g_l^H g_l / s_l^2) / L.

    Its mean is ``mean(n_l / s_l^2 * d_l / (d_l - 2)) + tr(Sigma M)``
    (``d = 2 nu``); its variance the noise part's (as in
    :func:`calib.vibration.noise.z_rms_range`), the cross terms'
    ``sum_l 2 n_l (g_l Sigma g_l^H) / s_l^4 / L^2``, and the quadratic form's
    ``2 tr((Sigma M)^2)``. The range is the one-sided ``alpha`` quantiles of a
    gamma distribution of that mean and variance (for a quadratic form with
    one dominant eigenvalue, a scaled ``chi2(1)``: exact), square-rooted.

    Parameters
    ----------
    noise_var : array, shape (L,)
        ``n_l``, the noise-only variance of each line [unit^2].
    static_gain : complex array, shape (L, k)
        ``g_l``: the line's row of ``G`` [unit per SI unit of ``p``].
    covariance : array, shape (k, k)
        ``Sigma`` of the static parameters [SI^2].
    noise_dof : array, shape (L,)
        ``nu_l`` of the noise variance (inf: known); each > 2.
    alpha : float
        One-sided probability outside each end.

    Returns
    -------
    (float, float, float)
        Lower and upper limit of the rms ``|z|``, and the expected share of
        the static term in ``mean |z|^2`` (``tr(Sigma M)`` over the mean); NaN
        without lines or with a line of ``nu <= 2``.
    """
    from scipy.special import gammaincinv

    n = np.asarray(noise_var, dtype=float)
    G = np.asarray(static_gain, dtype=complex)
    S = np.asarray(covariance, dtype=float)
    nu = np.asarray(noise_dof, dtype=float)
    L = n.size
    if L == 0 or np.any(~(nu > 2)):
        return float("nan"), float("nan"), float("nan")
    svar = np.einsum("lj,jk,lk->l", G, S, G.conj()).real
    s2 = n + svar
    d = 2 * nu
    with np.errstate(divide="ignore", invalid="ignore"):
        fmean = np.where(np.isinf(d), 1.0, d / (d - 2))
        fvar = np.where(np.isinf(d), 1.0, d**3 / ((d - 2) ** 2 * (d - 4)))
    a = n / s2
    M = np.einsum("lj,lk->jk", G.conj() / s2[:, None], G).real / L
    M = (M + M.T) / 2
    SM = S @ M
    quad_mean = float(np.trace(SM))
    mean = float(np.mean(a * fmean)) + quad_mean
    var = (
        float(np.sum(a**2 * fvar)) / L**2
        + float(np.sum(2 * n * svar / s2**2)) / L**2
        + 2 * float(np.trace(SM @ SM))
    )
    shape, scale = mean * mean / var, var / mean
    lo, hi = gammaincinv(shape, alpha) * scale, gammaincinv(shape, 1 - alpha) * scale
    return float(np.sqrt(lo)), float(np.sqrt(hi)), quad_mean / mean
