"""Offline tuner: the compliant A4's joint stiffnesses that give thesis Table 3.1's modes.

Not part of the product: the vibration lab uses the committed output, the
tuple ``A4_VIBRATION_COMPLIANCE`` in ``bench/dynamics/spec.py``. This script
recomputes it from the design table :data:`A4_VIBRATION_DESIGN` below.

Usage (from the repository root, with the project's venv)::

    python tools/tune_a4_stiffness.py            # tune, print the constants and the report
    python tools/tune_a4_stiffness.py --check    # do the committed constants meet the objective?
    python tools/tune_a4_stiffness.py --write    # tune, rewrite the tuple in bench/dynamics/spec.py

How to update the constants: change the design table (or the targets, the
servo settings, ``mjcf/a4.xml``'s masses) here, run with ``--write``, review
the diff of ``bench/dynamics/spec.py``, then run ``tests/test_tune_a4_stiffness.py``
and ``tests/test_dynamics.py`` (the modal tests pin the resulting
frequencies, dominances and sag). The exit status is 0 only when every target
is met.

The method
----------
Masses are those of ``a4.xml``; twelve of the sixteen compliant joints have
their stiffness tuned (least squares on log-stiffness) so that, at
:func:`bench.dynamics.modal_posture` with the servos on, the first twelve natural
frequencies are Table 3.1's (9 ... 88 Hz; within 4 %), the two highest are
dominated by the quill's lateral and longitudinal bending (thesis 3.3.4.3:
"the 71 Hertz mode ... lateral (with respect to the lower arm) first-mode
vibration of the vertical link, and the 90 Hertz mode ... longitudinal"),
the next mode is above 100 Hz (it is a motor mode, 150 Hz) and the gravity
sag of the CRD balls stays below 1 mm. The other four joints are stiff
(modes at 220-420 Hz) but remain coordinates. Each mode's damping is the
strain-weighted mean of its joints' design ratios (1-3 %), servo damping
included. The committed tuple is the output with the defaults (4 digits).
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import scipy.linalg

from bench.dynamics import (
    A4_VIBRATION_COMPLIANCE,
    QUILL_LATERAL,
    QUILL_LONGITUDINAL,
    TABLE_3_1_HZ,
    ServoSettings,
    bias_jacobians,
    compliant_spec,
    elastic_elements,
    modal_posture,
)
from bench.robot.a4 import a4_nominal
from bench.robot.compliance import CompliantJoint
from bench.robot.mjcf import qpos_from_theta
from calib.io import atomic_write_text
from calib.kinematics.model import RobotModel

__all__ = [
    "A4_VIBRATION_DESIGN",
    "SPEC_PATH",
    "JointDesign",
    "TuningProblem",
    "TuningResult",
    "check_committed",
    "format_constants",
    "main",
    "modal_strain_damping",
    "replace_constants",
    "tune_to_table_3_1",
    "tuning_problem",
]

#: The file holding the committed constants.
SPEC_PATH = Path(__file__).resolve().parents[1] / "bench" / "dynamics" / "spec.py"
_BLOCK = re.compile(
    r"^A4_VIBRATION_COMPLIANCE: tuple\[CompliantJoint, \.\.\.\] = \(\n.*?^\)\n",
    re.MULTILINE | re.DOTALL,
)


@dataclass(frozen=True)
class JointDesign:
    """Design of one compliant joint: its role, damping ratio and tuning start.

    Attributes
    ----------
    slot : int
        As in :class:`~bench.robot.compliance.CompliantJoint`.
    kind : {"hinge", "slide"}
        As in :class:`~bench.robot.compliance.CompliantJoint`.
    axis : {"x", "y", "z"}
        As in :class:`~bench.robot.compliance.CompliantJoint`.
    role : str
        What physical compliance the joint stands for.
    damping_ratio : float
        Design damping ratio [-]: a mode's damping ratio is the strain-energy
        weighted mean of its joints' ratios (see :func:`tune_to_table_3_1`).
    tuned : bool
        Whether :func:`tune_to_table_3_1` adjusts its stiffness (else fixed).
    stiffness : float
        Start of the tuning (or the fixed value) [N m/rad] or [N/m].
    """

    slot: int
    kind: str
    axis: str
    role: str
    damping_ratio: float
    tuned: bool
    stiffness: float

    @property
    def name(self) -> str:
        """MuJoCo joint name ``c<slot>_<kind>_<axis>``."""
        return f"c{self.slot}_{self.kind}_{self.axis}"


#: The sixteen compliant joints (MuJoCo allows 6 dofs per body: 5 + the chain
#: joint in ``link1..link3``). Which ones are tuned into Table 3.1's band was
#: chosen so that no two strongly inertia-coupled coordinates are both soft
#: (e.g. the elbow translation along the upper arm, ``b2``, moves the lower
#: arm like the elbow windup does at an elbow angle of 90 deg); the stiff ones
#: are still coordinates (their parameter vibration is small, as the thesis
#: found for ``b2``). Starting stiffnesses are round engineering guesses.
A4_VIBRATION_DESIGN: tuple[JointDesign, ...] = (
    JointDesign(
        1, "slide", "x", "base mounting, along world x (its softer direction)", 0.02, True, 1e6
    ),
    JointDesign(1, "slide", "y", "base mounting, along world y", 0.02, False, 1.5e7),
    JointDesign(
        1, "hinge", "x", "base tilt about world x (pedestal, base bearing)", 0.02, True, 5e4
    ),
    JointDesign(1, "hinge", "y", "base tilt about world y", 0.02, True, 5e4),
    JointDesign(
        1, "hinge", "z", "waist drive windup (harmonic drive; = theta01)", 0.03, True, 1.4e4
    ),
    JointDesign(2, "slide", "x", "upper arm lateral bending at the elbow", 0.02, True, 2e5),
    JointDesign(2, "slide", "y", "upper arm axial / elbow bearing radial", 0.02, False, 2.5e6),
    JointDesign(2, "slide", "z", "upper arm vertical bending at the elbow", 0.02, False, 5e6),
    JointDesign(
        2, "hinge", "x", "elbow bearing tilt about the axis across the upper arm", 0.02, True, 5e3
    ),
    JointDesign(2, "hinge", "z", "elbow drive windup (harmonic drive; = theta02)", 0.03, True, 4e3),
    JointDesign(3, "slide", "x", "lower arm lateral bending at the quill", 0.02, False, 3e6),
    JointDesign(3, "slide", "y", "lower arm axial / quill bearing along the arm", 0.02, True, 5e5),
    JointDesign(3, "slide", "z", "quill drive axial (screw and chain; = theta03)", 0.03, True, 5e5),
    JointDesign(
        3, "hinge", "x", "quill longitudinal bending (tip along the lower arm)", 0.01, True, 1.5e4
    ),
    JointDesign(
        3, "hinge", "y", "quill lateral bending (tip across the lower arm)", 0.01, True, 1e4
    ),
    JointDesign(
        4, "hinge", "z", "wrist drive windup (harmonic drive and chain; = theta04)", 0.03, True, 1e3
    ),
)


@dataclass(frozen=True, eq=False)
class TuningResult:
    """Output of :func:`tune_to_table_3_1`.

    Attributes
    ----------
    compliance : tuple of CompliantJoint
        Tuned stiffness and derived damping, 4 significant digits.
    freq_hz : array, shape (n,)
        Undamped natural frequencies of the tuned model (servos on, at the
        undeflected posture) [Hz], lowest first.
    target_hz : array, shape (n_targets,)
        The targets [Hz].
    dominance : array, shape (2,)
        Strain-energy share of the quill's lateral joint in mode 11 and of its
        longitudinal joint in mode 12 [-].
    sag : float
        Largest gravity sag of the model's sites (linear, servos holding) [m].
    cost : float
        Final least-squares cost (frequency errors in units of 1 %).
    success : bool
        Every frequency within ``tolerance`` and every soft constraint met
        within 2 % (sag: 5 %).
    message : str
        The largest frequency error and the targets not met.
    nfev : int
        Residual evaluations over all starts.
    seconds : float
        Wall time [s].
    """

    compliance: tuple[CompliantJoint, ...]
    freq_hz: np.ndarray
    target_hz: np.ndarray
    dominance: np.ndarray
    sag: float
    cost: float
    success: bool
    message: str
    nfev: int
    seconds: float


def _round(x: float, digits: int = 4) -> float:
    return float(f"{x:.{digits - 1}e}")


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
            Largest linear gravity sag of the model's sites [m].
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
        cdof = self.dof[self.comp]
        dq = np.zeros(self.mj_model.nv)
        dq[cdof] = np.linalg.solve(K[np.ix_(cdof, cdof)], self.gravity[cdof])
        sag = float(max((np.linalg.norm(jp @ dq) for jp in self.jac), default=0.0))
        return f, strain, sag, k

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
) -> TuningProblem:
    """Set up the eigenproblem of :func:`tune_to_table_3_1`.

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
    return TuningProblem(
        design, target, mj_model, M, Kb, gravity, elements, dof, k_fixed, comp, tuned, lat, lon, jac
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


def _residual_function(problem: TuningProblem, max_sag, min_next_hz, min_dominance):
    nt = len(problem.target_hz)

    def residual(x):
        f, strain, sag, _ = problem.analyse(x)
        dom = np.array([strain[problem.lat, nt - 2], strain[problem.lon, nt - 1]])
        constraints = [
            *np.maximum(0.0, min_dominance - dom),
            max(0.0, np.log(min_next_hz / f[nt])),
            max(0.0, np.log(sag / max_sag)),
        ]
        return np.concatenate([np.log(f[:nt] / problem.target_hz), constraints]) / 0.01

    return residual


def tune_to_table_3_1(
    model: RobotModel | None = None,
    *,
    design: tuple[JointDesign, ...] = A4_VIBRATION_DESIGN,
    servo: ServoSettings | None = None,
    theta: np.ndarray | None = None,
    target_hz: Sequence[float] = TABLE_3_1_HZ,
    max_sag: float = 1.0e-3,
    min_next_hz: float = 100.0,
    min_dominance: float = 0.6,
    tolerance: float = 0.05,
    bound_factor: float = 10.0,
    n_starts: int = 12,
    rng: np.random.Generator | None = None,
) -> TuningResult:
    """Tune the compliant joints' stiffness so that the modes match Table 3.1.

    Least squares (``scipy.optimize.least_squares``, within
    ``bound_factor`` of the design values) on the log-stiffness of the
    joints with ``tuned=True``. Residuals, all in units of 1 % (the
    constraints are soft):

    - ``log(f_i / target_i)`` for the first ``len(target_hz)`` undamped
      natural frequencies;
    - ``max(0, min_dominance - share)`` for the quill's lateral joint in the
      second-highest and its longitudinal joint in the highest target mode;
    - ``max(0, log(min_next_hz / f_next))`` for the next mode;
    - ``max(0, log(sag / max_sag))`` for the gravity sag of the model's sites
      (servos holding, linear).

    The modes are those of ``M`` (``mj_fullM``) and ``K`` (springs, servo
    gains, gravity stiffness) at ``theta`` with the compliant joints
    undeflected (the sag changes them by < 0.1 %; :func:`tuning_problem`).
    Starts: the design stiffnesses, then ``n_starts - 1`` log-normal
    perturbations (sigma 0.7) drawn from ``rng``; the lowest cost wins (the
    defaults reach the same optimum from 12 or 60 starts). With the defaults
    the sag and dominance constraints are active and the largest frequency
    error is 4 %. Damping: each of the target modes gets the strain-weighted
    mean of its joints' design damping ratios (modal strain energy method),
    the servos' damping included (:func:`modal_strain_damping`).

    Parameters
    ----------
    model : RobotModel, optional
        Default :func:`bench.robot.a4.a4_nominal`.
    design : tuple of JointDesign
        The compliant joints, their design stiffness and damping ratio.
    servo : ServoSettings, optional
        Servos on (default ``ServoSettings()``) or brakes.
    theta : array, shape (4,), optional
        Posture [rad, rad, m, rad]; default :func:`bench.dynamics.modal_posture`.
    target_hz : sequence of float
        Default Table 3.1 [Hz].
    max_sag : float
        Largest allowed gravity sag of a site [m].
    min_next_hz : float
        Lowest allowed frequency of the first mode above the targets [Hz].
    min_dominance : float
        Smallest strain-energy share of the quill joints in their modes [-].
    tolerance : float
        Largest relative frequency error counted as success [-].
    bound_factor : float
        Each tuned stiffness stays within its design value divided or
        multiplied by this factor.
    n_starts : int
        Number of least-squares starts.
    rng : numpy.random.Generator, optional
        Default ``np.random.default_rng(0)``.

    Returns
    -------
    TuningResult
        The tuned compliance (4 digits) and what it achieves.
    """
    from scipy.optimize import least_squares

    t_start = time.perf_counter()
    rng = np.random.default_rng(0) if rng is None else rng
    problem = tuning_problem(model, design=design, servo=servo, theta=theta, target_hz=target_hz)
    target, nt = problem.target_hz, len(problem.target_hz)
    residual = _residual_function(problem, max_sag, min_next_hz, min_dominance)
    tuned, comp, lat, lon = problem.tuned, problem.comp, problem.lat, problem.lon

    x_design = np.log(problem.k_fixed[tuned])
    lo, hi = x_design - np.log(bound_factor), x_design + np.log(bound_factor)
    best, nfev = None, 0
    for i in range(n_starts):
        x0 = x_design if i == 0 else x_design + rng.normal(0.0, 0.7, len(tuned))
        x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        sol = least_squares(residual, x0, bounds=(lo, hi), method="trf", max_nfev=400)
        nfev += sol.nfev
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None, "n_starts must be >= 1"
    f, strain, sag, k = problem.analyse(best.x)
    k_comp = np.array([_round(k[e]) for e in comp])
    c_comp = modal_strain_damping(problem, k_comp)
    tuned_joints = tuple(
        CompliantJoint(j.slot, j.kind, j.axis, float(kj), _round(cj))
        for j, kj, cj in zip(design, k_comp, c_comp, strict=True)
    )
    dominance = np.array([strain[lat, nt - 2], strain[lon, nt - 1]])
    err = np.max(np.abs(f[:nt] / target - 1))
    met = {
        f"frequencies within {100 * tolerance:g} %": err <= tolerance,
        "quill dominance": bool(np.all(dominance >= min_dominance - 0.02)),
        f"next mode above {min_next_hz:g} Hz": bool(f[nt] >= 0.98 * min_next_hz),
        f"sag below {1e3 * max_sag:g} mm": bool(sag <= 1.05 * max_sag),
    }
    success = all(met.values())
    failed = [k for k, v in met.items() if not v]
    message = f"largest frequency error {100 * err:.2f} %; " + (
        "all targets met" if success else "not met: " + ", ".join(failed)
    )
    return TuningResult(
        tuned_joints,
        f,
        target,
        dominance,
        float(sag),
        float(best.cost),
        success,
        message,
        int(nfev),
        time.perf_counter() - t_start,
    )


# -- the committed constants ----------------------------------------------------------------------


def format_constants(compliance: Sequence[CompliantJoint]) -> str:
    """The Python source of the committed tuple, as it stands in ``bench/dynamics/spec.py``.

    Parameters
    ----------
    compliance : sequence of CompliantJoint
        Usually :attr:`TuningResult.compliance`.

    Returns
    -------
    str
        ``A4_VIBRATION_COMPLIANCE: tuple[CompliantJoint, ...] = (`` ... ``)``,
        one joint a line, ending with a newline.
    """
    lines = ["A4_VIBRATION_COMPLIANCE: tuple[CompliantJoint, ...] = ("]
    for c in compliance:
        lines.append(
            f'    CompliantJoint({c.slot}, "{c.kind}", "{c.axis}", '
            f"{float(c.stiffness)!r}, {float(c.damping)!r}),"
        )
    return "\n".join([*lines, ")"]) + "\n"


def replace_constants(source: str, compliance: Sequence[CompliantJoint]) -> str:
    """``source`` (the text of ``spec.py``) with the committed tuple replaced.

    Parameters
    ----------
    source : str
        Text of ``bench/dynamics/spec.py``.
    compliance : sequence of CompliantJoint
        The new constants.

    Returns
    -------
    str
        The same text with exactly the tuple's block replaced.
    """
    new, n = _BLOCK.subn(lambda _: format_constants(compliance), source)
    if n != 1:
        raise ValueError(f"expected one A4_VIBRATION_COMPLIANCE block, found {n}")
    return new


def check_committed(
    *,
    tolerance: float = 0.05,
    max_sag: float = 1.0e-3,
    min_next_hz: float = 100.0,
    min_dominance: float = 0.6,
) -> dict[str, bool]:
    """Whether the committed :data:`~bench.dynamics.A4_VIBRATION_COMPLIANCE` meets the objective.

    Without running the optimizer: the committed stiffnesses must meet every
    target of :func:`tune_to_table_3_1` (with its success margins), be a
    stationary point of its cost (one more least-squares run from them
    lowers the cost by less than the 4-digit rounding can), and their
    dampers must be what :func:`modal_strain_damping` derives from them.

    Parameters
    ----------
    tolerance, max_sag, min_next_hz, min_dominance
        As in :func:`tune_to_table_3_1` (the defaults are its defaults).

    Returns
    -------
    dict of str to bool
        One entry per check.
    """
    from scipy.optimize import least_squares

    problem = tuning_problem()
    committed = A4_VIBRATION_COMPLIANCE
    nt = len(problem.target_hz)
    x = problem.x_of(committed)
    f, strain, sag, _ = problem.analyse(x)
    dominance = np.array([strain[problem.lat, nt - 2], strain[problem.lon, nt - 1]])
    residual = _residual_function(problem, max_sag, min_next_hz, min_dominance)
    cost = 0.5 * float(np.sum(residual(x) ** 2))
    refined = least_squares(residual, x, method="trf", max_nfev=50)
    k_comp = np.array([c.stiffness for c in committed])
    c_comp = [_round(c) for c in modal_strain_damping(problem, k_comp)]
    pairs = zip(committed, problem.design, strict=True)
    fixed_ok = all(c.stiffness == j.stiffness for c, j in pairs if not j.tuned)
    return {
        f"frequencies within {100 * tolerance:g} %": bool(
            np.max(np.abs(f[:nt] / problem.target_hz - 1)) <= tolerance
        ),
        "quill dominance": bool(np.all(dominance >= min_dominance - 0.02)),
        f"next mode above {min_next_hz:g} Hz": bool(f[nt] >= 0.98 * min_next_hz),
        f"sag below {1e3 * max_sag:g} mm": bool(sag <= 1.05 * max_sag),
        "fixed joints at their design stiffness": fixed_ok,
        "a stationary point of the cost": bool(refined.cost > cost - 1e-3 * max(cost, 1.0)),
        "dampers from the modal strain energy": c_comp == [c.damping for c in committed],
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: tune and print (default), ``--check`` or ``--write``.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 when every target (or check) is met, else 1.
    """
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--check", action="store_true", help="check the committed constants without tuning"
    )
    group.add_argument(
        "--write", action="store_true", help=f"rewrite the committed tuple in {SPEC_PATH.name}"
    )
    parser.add_argument("--starts", type=int, default=12, help="least-squares starts (default 12)")
    args = parser.parse_args(argv)
    if args.check:
        checks = check_committed()
        for name, ok in checks.items():
            print(f"{'ok  ' if ok else 'FAIL'} {name}")
        return 0 if all(checks.values()) else 1
    result = tune_to_table_3_1(n_starts=args.starts)
    print(format_constants(result.compliance), end="")
    print(
        f"# {result.message}; {result.nfev} evaluations in {result.seconds:.2f} s\n"
        f"# frequencies [Hz]: {np.round(result.freq_hz[: len(result.target_hz) + 1], 2)}\n"
        f"# quill dominance {np.round(result.dominance, 3)}, sag {1e3 * result.sag:.3f} mm"
    )
    if args.write:
        text = SPEC_PATH.read_text(encoding="utf-8")
        new = replace_constants(text, result.compliance)
        if new != text:
            atomic_write_text(SPEC_PATH, new)
            print(f"# wrote {SPEC_PATH}")
        else:
            print(f"# {SPEC_PATH} already holds these constants")
    return 0 if result.success else 1


if __name__ == "__main__":
    sys.exit(main())
