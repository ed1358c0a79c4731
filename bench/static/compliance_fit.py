"""Runs I-IV with the lab's compliance identified as parameters (docs/compliance.md).

The lab's compliant joints deflect under gravity (every run) and under run
IV's 5 lb horizontal force by ``tau / k``, an amount that changes from
posture to posture: no constant kinematic parameter absorbs it, so the rigid
fit's held-out error stays well above the noise floor. Identifying the
compliance terms ``C_q`` of the lab's joints (the drives' windup ``alpha_i``,
the tilts ``beta_i gamma_i``, the slides ``a_i b_i c_i``) with the geometry,
from the same data with the load declared, removes it:

- :func:`declare_load` adds the run's gravity and force to its measurements
  (what a lab notebook says was applied);
- :func:`identify_compliance` fits the nominal model with the A4's mass table
  (read from its MJCF by MuJoCo) and the compliance terms (automatic base set:
  what the data cannot separate is fixed and grouped), refits once so that
  ``tau`` is taken at the fitted chain, validates it as the rigid fit is
  validated (expected estimate, held-out error, noise check), tests its
  held-out error against what its covariance predicts
  (:func:`bench.static.validate.holdout_prediction`) and measures its model
  error (the held-out error of the same fit to exact data), and tests the
  rigid fit against it: the chi-square difference of the two nested fits
  (:class:`NestedCheck`).

The truth of ``C_q`` is ``1 / k`` of the lab's compliant joint for ``q``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy import stats

from bench.robot.masses import a4_mass_table, compliance_truth, with_compliance
from bench.static.experiments import CalibrationRun
from bench.static.lab import Load, StaticLab
from bench.static.validate import HoldoutPrediction, Validation, holdout_prediction, validate
from calib.static.base import select_base
from calib.static.identify import CalibrationResult, identify
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel
from calib.static.results import position_errors

__all__ = [
    "ComplianceFit",
    "NestedCheck",
    "declare_load",
    "identify_compliance",
    "lab_parameters",
    "nested_check",
    "windup_parameters",
]


def lab_parameters(lab: StaticLab) -> tuple[str, ...]:
    """The parameters the lab's compliant joints change, in the lab's order.

    Parameters
    ----------
    lab : StaticLab

    Returns
    -------
    tuple of str
        E.g. ``("a1", "b1", "gamma1", ...)``; empty for a rigid lab.
    """
    return tuple(dict.fromkeys(cj.parameter for cj in lab.compliance))


def windup_parameters(lab: StaticLab) -> tuple[str, ...]:
    """The parameters of the lab's drive-windup joints (hinges about z): ``alpha<i>``.

    Parameters
    ----------
    lab : StaticLab

    Returns
    -------
    tuple of str
        E.g. ``("alpha1", "alpha2", "alpha4")``; empty for a rigid lab.
    """
    return tuple(cj.parameter for cj in lab.compliance if cj.kind == "hinge" and cj.axis == "z")


def declare_load(data: MeasurementSet, lab: StaticLab, load: Load | None) -> MeasurementSet:
    """``data`` with the gravity and the external force of its run declared.

    Parameters
    ----------
    data : MeasurementSet
        Measurements of the lab.
    lab : StaticLab
        Its gravity is MuJoCo's (``opt.gravity`` of the lab's model), or none.
    load : Load, optional
        The run's force [N, world frame] at its point of the end-effector frame [m].

    Returns
    -------
    MeasurementSet
    """
    N = len(data)
    g = lab.mujoco_model(lab.truth).opt.gravity.copy() if lab.gravity else np.zeros(3)
    force = np.zeros(3) if load is None else np.asarray(load.force, dtype=float)
    point = np.zeros(3) if load is None else np.asarray(load.point, dtype=float)
    return replace(
        data,
        gravity=np.tile(g, (N, 1)),
        force=np.tile(force, (N, 1)),
        force_point=np.tile(point, (N, 1)),
    )


@dataclass(frozen=True)
class NestedCheck:
    """Chi-square difference of a fit without and with the compliance terms.

    With the declared noise right and the compliance absent, ``delta_chi2``
    follows chi-square with ``dof`` (the rank the terms add) degrees of freedom.

    Attributes
    ----------
    delta_chi2 : float
    dof : int
    p_value : float
    flagged : bool
        ``p_value < alpha``: the fit without compliance leaves what it explains.
    """

    delta_chi2: float
    dof: int
    p_value: float
    flagged: bool


def nested_check(
    rigid: CalibrationResult, compliant: CalibrationResult, alpha: float = 1e-3
) -> NestedCheck:
    """Test the rigid fit against the one with compliance terms (same points, same noise).

    Parameters
    ----------
    rigid, compliant : CalibrationResult
        Whitened fits (a noise declared) of the same data.
    alpha : float
        False-alarm rate.

    Returns
    -------
    NestedCheck
    """
    a, b = rigid.noise_check, compliant.noise_check
    if a is None or b is None:
        raise ValueError("nested_check: both fits need a declared noise")
    dof = compliant.identifiability.rank - rigid.identifiability.rank
    same = [o.point for o in rigid.excluded] == [o.point for o in compliant.excluded]
    d = float(a.chi2 - b.chi2)
    p = float(stats.chi2.sf(d, dof)) if same and dof > 0 else float("nan")
    return NestedCheck(d, int(dof), p, bool(p < alpha))


@dataclass(frozen=True, eq=False)
class ComplianceFit:
    """A run identified with compliance terms, checked against the lab's truth.

    Attributes
    ----------
    parameters : tuple of str
        The compliance terms (``C_alpha1`` ...).
    result, expected : CalibrationResult
        From the noisy data and from the exact data (same parameters).
    validation : Validation
        As for the rigid fit (held-out error against the exact positions).
    truth : dict of str to float
        ``1 / k`` of the lab's joints [rad/(N m)].
    nested : NestedCheck
        The rigid fit of the same data against this one.
    holdout : HoldoutPrediction
        ``validation``'s held-out error against what ``result``'s covariance
        predicts at the held-out postures.
    model_error : float
        RMS held-out error of ``expected`` against the exact positions [m]: what
        the model leaves without noise (first-order ``tau``, the order in which
        a slot's deflections compose, whatever the terms cannot represent).
    groups : dict of str to tuple of str
        For each estimated term that trades with other parameters (a
        redundancy group of the automatic base set), the group: its estimate
        is a combination, compared with the expected estimate, not with its
        own truth.
    """

    parameters: tuple[str, ...]
    result: CalibrationResult
    expected: CalibrationResult
    validation: Validation
    truth: dict[str, float]
    nested: NestedCheck
    holdout: HoldoutPrediction
    model_error: float
    groups: dict[str, tuple[str, ...]]

    def terms(self) -> dict[str, dict[str, float]]:
        """Estimate, standard error, truth and z of each identifiable term on its own [SI].

        Terms in a redundancy group (:attr:`groups`) are left out: their
        estimates are combinations, checked against the expected estimate
        (``validation.z``).

        Returns
        -------
        dict of str to dict
            ``estimate``, ``std``, ``truth``, ``z = (estimate - truth) / std``,
            ``stiffness`` and ``stiffness_truth`` (``1 / C``) [N m/rad or N/m].
        """
        res = self.result
        out = {}
        for col, idx in enumerate(res.estimated):
            p = res.model.parameters[idx]
            if p.kind != "compliance" or not res.identifiability.identifiable[col]:
                continue
            if p.name in self.groups:
                continue
            c, s, t = float(res.model.vector()[idx]), float(res.std[col]), self.truth[p.name]
            out[p.name] = {
                "estimate": c,
                "std": s,
                "truth": t,
                "z": (c - t) / s,
                "stiffness": 1.0 / c if c else float("inf"),
                "stiffness_truth": 1.0 / t,
            }
        return out

    def to_json(self, L: float) -> dict[str, Any]:
        """The ``summary.json`` entry (lengths in file units per ``L`` metres, C in SI).

        Parameters
        ----------
        L : float
            Metres per file length unit.

        Returns
        -------
        dict
        """
        v, nc = self.validation, self.result.noise_check
        assert nc is not None
        return {
            "parameters": list(self.parameters),
            "holdout_rms_after_in": v.holdout_rms_after / L,
            "predicted_holdout_in": self.holdout.predicted / L,
            "holdout_check": {
                "dof": self.holdout.dof,
                "p_value": self.holdout.p_value,
                "flagged": self.holdout.flagged,
            },
            "model_error_in": self.model_error / L,
            "noise_floor_in": v.noise_floor / L,
            "max_abs_z_vs_expected": v.max_abs_z,
            "chi2": nc.chi2,
            "dof": nc.dof,
            "p_value": nc.p_value,
            "converged": self.result.converged,
            "nested": {
                "delta_chi2": self.nested.delta_chi2,
                "dof": self.nested.dof,
                "p_value": self.nested.p_value,
                "flagged": self.nested.flagged,
            },
            "terms": self.terms(),
            "combinations": {k: list(v) for k, v in self.groups.items()},
        }


def identify_compliance(
    lab: StaticLab,
    run: CalibrationRun,
    rigid: CalibrationResult,
    noise: NoiseModel,
    declared_sigma: float,
    parameters: tuple[str, ...] | None = None,
    refits: int = 1,
) -> ComplianceFit | None:
    """Identify a loaded run with compliance terms and check it (module doc).

    Parameters
    ----------
    lab : StaticLab
        The lab (its compliant joints give the truth).
    run : CalibrationRun
        A run with its noisy and exact data.
    rigid : CalibrationResult
        The rigid fit of ``run.data`` with ``noise`` (for the nested check).
    noise : NoiseModel
        Declared noise of both fits.
    declared_sigma : float
        Noise per coordinate of the noise floor [m] (as for the rigid run).
    parameters : tuple of str, optional
        Parameters given compliance terms; default :func:`lab_parameters`
        (every compliant joint of the lab).
    refits : int
        Fits repeated from the previous solution, so that ``tau`` is taken
        at the fitted geometry and where its compliance puts the chain
        (docs/compliance.md: the first-order model's error shrinks from
        ``|dp| / L`` to second order).

    Returns
    -------
    ComplianceFit or None
        None for a rigid lab.
    """
    params = lab_parameters(lab) if parameters is None else parameters
    if not params:
        return None
    model = with_compliance(lab.controller, params, a4_mass_table())
    data, exact, held = (
        declare_load(d, lab, run.spec.load) for d in (run.data, run.data_exact, run.holdout_exact)
    )
    selection = select_base(model, data, noise=noise)
    res = identify(model, data, params=selection, noise=noise)
    for _ in range(refits):  # tau again, where the fitted chain is (its geometry, its deflection)
        res = identify(res.model, data, params=res.estimated, noise=noise)
    start = res.initial_model
    expected = identify(start, exact, params=res.estimated, noise=noise)
    v = validate(res, expected, nominal=model, holdout_exact=held, declared_sigma=declared_sigma)
    truth = compliance_truth(cj for cj in lab.compliance if cj.parameter in params)
    names = tuple(f"C_{p}" for p in params)
    check = holdout_prediction(res, held)
    e = position_errors(expected.model, held)
    model_error = float(np.sqrt(np.mean(e**2)))
    estimated = {res.model.parameters[i].name for i in res.estimated}
    groups = {
        n: g.names
        for g in selection.groups
        if len(g.names) > 1
        for n in g.names
        if n.startswith("C_") and n in estimated
    }
    nested = nested_check(rigid, res)
    return ComplianceFit(names, res, expected, v, truth, nested, check, model_error, groups)
