"""The eigenproblem of the A4 stiffness tuning, set up once, and the joints' modal damping.

:class:`TuningProblem` holds the mass and gravity stiffness of the compliant
A4 at the modal posture (MuJoCo), the elastic elements and the static terms
of the static postures (:mod:`a4_stiffness_statics`);
:func:`modal_strain_damping` derives the joint dampers from the tuned
stiffnesses. The least squares that use them: :mod:`a4_stiffness_tuning`.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import scipy.linalg
from a4_stiffness_design import A4_VIBRATION_DESIGN, JointDesign
from a4_stiffness_statics import StaticTerms, stack_statics, static_response, static_terms

from bench.dynamics import (
    QUILL_LATERAL,
    QUILL_LONGITUDINAL,
    TABLE_3_1_HZ,
    ServoSettings,
    bias_jacobians,
    compliant_spec,
    elastic_elements,
    modal_posture,
)
from bench.robot.a4 import a4_nominal, a4_posture_plan
from bench.robot.compliance import CompliantJoint
from bench.robot.mjcf import qpos_from_theta
from bench.static.experiments import DEFAULT_LOAD
from calib.kinematics.model import RobotModel

__all__ = ["TuningProblem", "modal_strain_damping", "tuning_problem"]


@dataclass(frozen=True, eq=False)
class TuningProblem:
    """The undamped eigenproblem of the tuning, set up once.

    ``M`` (``mj_fullM``) and ``K`` (springs, servo gains, gravity stiffness)
    at ``theta`` with the compliant joints undeflected; only the springs'
    diagonal entries change with the stiffnesses.

    Attributes
    ----------
    design : tuple of JointDesign
        The compliant joints, in order.
    target_hz : array, shape (n_targets,)
        Target frequencies [Hz].
    mj_model : mujoco.MjModel
        The compliant model with the design stiffnesses.
    M : array, shape (nv, nv)
        Mass matrix [kg, kg m^2 ...].
    Kb : array, shape (nv, nv)
        Symmetrized gravity stiffness [N/m, N m/rad ...].
    gravity : array, shape (nv,)
        Gravity's generalized force ``-qfrc_bias`` [N] or [N m].
    elements : list of ElasticElement
        :func:`bench.dynamics.elastic_elements` of the model.
    dof : array of int, shape (n_elements,)
        The dof each element acts on.
    k_fixed : array, shape (n_elements,)
        Element stiffnesses of the design [N/m, N m/rad].
    comp : array of int, shape (n_design,)
        Element index of each design joint.
    tuned : array of int, shape (n_tuned,)
        Element index of each tuned joint.
    lat, lon : int
        Element index of :data:`~bench.dynamics.QUILL_LATERAL` and
        :data:`~bench.dynamics.QUILL_LONGITUDINAL`.
    jac : list of array, shape (3, nv)
        Translational Jacobian of each model site [m per unit coordinate].
    statics : tuple of StaticTerms
        The static postures: the modal posture first, then the static plan.
    load : array, shape (3,)
        Run IV's force at the ``ee`` body's origin, world frame [N].
    """

    design: tuple[JointDesign, ...]
    target_hz: np.ndarray
    mj_model: mujoco.MjModel
    M: np.ndarray
    Kb: np.ndarray
    gravity: np.ndarray
    elements: list
    dof: np.ndarray
    k_fixed: np.ndarray
    comp: np.ndarray
    tuned: np.ndarray
    lat: int
    lon: int
    jac: list
    statics: tuple[StaticTerms, ...]
    load: np.ndarray

    def analyse(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """Modes and sag with the tuned joints at log-stiffness ``x``.

        Parameters
        ----------
        x : array, shape (n_tuned,)
            ``log`` of the tuned joints' stiffness [log N/m, log N m/rad].

        Returns
        -------
        f : array, shape (nv,)
            Undamped natural frequencies [Hz], lowest first.
        strain : array, shape (n_elements, nv)
            Strain-energy share of each element in each mode [-].
        sag : float
            Largest linear gravity sag of a model site over :attr:`statics` [m].
        k : array, shape (n_elements,)
            Element stiffnesses [N/m, N m/rad].
        """
        k = self.k_fixed.copy()
        k[self.tuned] = np.exp(x)
        K = self.Kb.copy()
        K[self.dof, self.dof] += k
        w2, V = scipy.linalg.eigh(K, self.M)
        f = np.sqrt(np.abs(w2)) / (2 * np.pi)
        strain = k[:, None] * V[self.dof] ** 2
        strain /= strain.sum(axis=0, keepdims=True)
        sag, _ = self.static_response(k[self.comp])
        return f, strain, float(np.max(sag)), k

    def static_response(self, k_comp: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gravity sag and run IV load deflection of the sites at every static posture.

        Parameters
        ----------
        k_comp : array, shape (n_design,)
            Stiffness of each design joint [N/m, N m/rad].

        Returns
        -------
        sag : array, shape (n_postures,)
            Largest gravity displacement of a site at each posture [m].
        deflection : array, shape (n_postures, n_sites)
            Displacement of each site by :attr:`load` at each posture [m].
        """
        return static_response(self._stacked, k_comp, self.load)

    @functools.cached_property
    def _stacked(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:attr:`statics` stacked over the postures (:func:`stack_statics`)."""
        return stack_statics(self.statics)

    def x_of(self, compliance: Sequence[CompliantJoint]) -> np.ndarray:
        """Log-stiffness of the tuned joints of ``compliance`` (same joints as the design).

        Parameters
        ----------
        compliance : sequence of CompliantJoint
            In the order of :attr:`design`.

        Returns
        -------
        array, shape (n_tuned,)
        """
        names = [j.name for j in self.design]
        if [c.name for c in compliance] != names:
            raise ValueError("compliance: expected the design's joints, in its order")
        pairs = zip(compliance, self.design, strict=True)
        return np.log([c.stiffness for c, j in pairs if j.tuned])


def tuning_problem(
    model: RobotModel | None = None,
    *,
    design: tuple[JointDesign, ...] = A4_VIBRATION_DESIGN,
    servo: ServoSettings | None = None,
    theta: np.ndarray | None = None,
    target_hz: Sequence[float] = TABLE_3_1_HZ,
    static_postures: np.ndarray | None = None,
    load: np.ndarray | None = None,
) -> TuningProblem:
    """Set up the eigenproblem and the statics of :func:`tune_to_table_3_1`.

    Parameters
    ----------
    model : RobotModel, optional
        Default :func:`bench.robot.a4.a4_nominal`.
    design : tuple of JointDesign
        The compliant joints and their design stiffness.
    servo : ServoSettings, optional
        Servos on (default ``ServoSettings()``) or brakes.
    theta : array, shape (4,), optional
        Posture [rad, rad, m, rad]; default :func:`bench.dynamics.modal_posture`.
    target_hz : sequence of float
        Target frequencies [Hz]; default Table 3.1.
    static_postures : array, shape (m, 4), optional
        Postures of the static constraints besides ``theta`` (which comes
        first); default the static plan :func:`bench.robot.a4.a4_posture_plan`.
    load : array, shape (3,), optional
        External force at the ``ee`` body's origin [N]; default run IV's
        (:data:`bench.static.experiments.DEFAULT_LOAD`, 5 lbf along world x).

    Returns
    -------
    TuningProblem
    """
    model = a4_nominal() if model is None else model
    servo = ServoSettings() if servo is None else servo
    theta = modal_posture() if theta is None else np.asarray(theta, dtype=float)
    target = np.asarray(target_hz, dtype=float)
    start = tuple(CompliantJoint(j.slot, j.kind, j.axis, j.stiffness) for j in design)
    mj_model = compliant_spec(model, start, servo, (), ()).compile()
    d = mujoco.MjData(mj_model)
    qpos = qpos_from_theta(mj_model, theta)
    d.qpos[:] = qpos
    mujoco.mj_forward(mj_model, d)
    M = np.zeros((mj_model.nv, mj_model.nv))
    mujoco.mj_fullM(mj_model, d, M)
    Kb, _ = bias_jacobians(mj_model, qpos, np.zeros(mj_model.nu), 1e-6)
    Kb = 0.5 * (Kb + Kb.T)
    gravity = -d.qfrc_bias.copy()
    elements = elastic_elements(mj_model, d)
    names = [e[0] for e in elements]
    dof = np.array([int(np.argmax(np.abs(e[2]))) for e in elements])
    k_fixed = np.array([e[3] for e in elements])
    comp = np.array([names.index(j.name) for j in design])
    tuned = np.array([names.index(j.name) for j in design if j.tuned])
    lat, lon = names.index(QUILL_LATERAL), names.index(QUILL_LONGITUDINAL)
    jac = []
    for s in model.sites:
        jp = np.zeros((3, mj_model.nv))
        sid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, s.name)
        mujoco.mj_jacSite(mj_model, d, jp, None, sid)
        jac.append(jp)
    postures = a4_posture_plan() if static_postures is None else np.asarray(static_postures)
    statics = tuple(
        static_terms(mj_model, model, th, dof[comp]) for th in np.vstack([theta, postures])
    )
    force = np.asarray(DEFAULT_LOAD.force if load is None else load, dtype=float)
    return TuningProblem(
        design,
        target,
        mj_model,
        M,
        Kb,
        gravity,
        elements,
        dof,
        k_fixed,
        comp,
        tuned,
        lat,
        lon,
        jac,
        statics,
        force,
    )


def modal_strain_damping(problem: TuningProblem, k_comp: np.ndarray) -> np.ndarray:
    """Joint dampers that give each mode the strain-weighted mean of its joints' design ratios.

    Modal strain energy method, inverted: with mass-normalized undamped modes
    ``phi_i``, ``zeta_i = phi_i^T C phi_i / (2 omega_i)``; the target of mode
    ``i`` is ``sum_j E_ij zeta_j / sum_j E_ij`` over the compliant joints ``j``
    (``E`` strain shares, ``zeta_j`` design ratios). The servos' own damping
    counts as given. Bounded linear least squares, in units of 0.01 % of
    damping ratio, on the first ``n_targets`` modes, plus a weak pull (weight
    0.1 per relative unit) towards stiffness-proportional dampers
    ``c0_j = 2 zeta_j k_j / omega_j`` (``omega_j``: frequency of the mode
    holding the largest share of joint ``j``'s strain energy), each damper
    kept within ``[0.3, 3] c0_j`` (no joint without damping).

    Parameters
    ----------
    problem : TuningProblem
        The eigenproblem.
    k_comp : array, shape (n_design,)
        Stiffness of each design joint [N/m, N m/rad].

    Returns
    -------
    array, shape (n_design,)
        Damping of each design joint [N s/m, N m s/rad] (not rounded).
    """
    from scipy.optimize import lsq_linear

    comp, dof, design = problem.comp, problem.dof, problem.design
    n_modes = len(problem.target_hz)
    k = np.array([e[3] for e in problem.elements])
    k[comp] = k_comp
    c_other = np.array([e[4] for e in problem.elements])
    c_other[comp] = 0.0
    K = problem.Kb.copy()
    K[dof, dof] += k
    w2, V = scipy.linalg.eigh(K, problem.M)
    omega = np.sqrt(np.abs(w2))
    strain = k[:, None] * V[dof] ** 2
    strain /= strain.sum(axis=0, keepdims=True)
    zeta_design = np.array([j.damping_ratio for j in design])
    share = strain[comp, :n_modes]
    target = (zeta_design @ share) / share.sum(axis=0)
    given = (c_other @ V[dof, :n_modes] ** 2) / (2 * omega[:n_modes])
    A = (V[dof[comp], :n_modes] ** 2 / (2 * omega[:n_modes])).T
    c0 = 2 * zeta_design * k_comp / omega[np.argmax(strain[comp], axis=1)]
    lhs = np.vstack([A / 1e-4, 0.1 * np.diag(1 / c0)])
    rhs = np.concatenate([(target - given) / 1e-4, 0.1 * np.ones(len(comp))])
    return lsq_linear(lhs, rhs, bounds=(0.3 * c0, 3.0 * c0)).x
