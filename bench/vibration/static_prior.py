"""The static model's uncertainty for the complete decomposition of ``calbench run``.

The complete decomposition's Jacobian is run I's fit with compliance terms
(the user's static model). Its uncertainty enters the vibration standard
errors through :mod:`calib.vibration.static_errors` (errors in variables,
docs/decomposition.md): the posterior ``(J^T W J + P^-1)^-1`` of every
uncertain static parameter, with ``J, W`` run I's compliance fit's Jacobian
and whitening at its estimate and ``P`` what the user declares before any
calibration:

- the geometry and the transducers: the manufacturer's tolerances, which for
  the A4 lab are the spreads the lab draws its true robot from
  (:class:`bench.static.synthetic.PerturbationSizes`; never the truth's
  values); site coordinates are known (the thesis' precise CRD);
- the compliance terms: a joint gives way under its own weight by about
  :data:`DEFLECTION_ANGLE` or :data:`DEFLECTION_LENGTH` (one standard
  deviation), so ``C_q`` is known to ``deflection / tau_q`` with ``tau_q``
  the rms gravity load on ``q`` over the run's postures (from the user's
  model and mass table), and at least :data:`LOAD_FLOOR` of the largest such
  load on a term of the same kind (angle or length): a joint that gravity
  barely loads is not declared arbitrarily soft.

:func:`with_static_uncertainty` gives the complete decomposition's records
the derivatives of their Jacobians by those parameters
(:func:`calib.vibration.static_errors.jacobian_sensitivity`, all postures at once).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from bench.robot.a4 import a4_posture_plan
from bench.static.synthetic import PerturbationSizes
from bench.vibration.calibration import EE_SITE, with_ee_site
from calib.io import read_measurements
from calib.kinematics.compliance import generalized_forces
from calib.kinematics.model import RobotModel
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel
from calib.vibration.static_errors import (
    ParameterTolerances,
    StaticPosterior,
    jacobian_sensitivity,
    static_posterior,
)

__all__ = [
    "DEFLECTION_ANGLE",
    "DEFLECTION_LENGTH",
    "LOAD_FLOOR",
    "STEP_FRACTION",
    "a4_tolerances",
    "campaign_posterior",
    "run_i_posterior",
    "with_static_uncertainty",
]

#: declared give of a compliant joint under its own weight, one standard deviation
DEFLECTION_ANGLE = 5e-3  # rad
DEFLECTION_LENGTH = 1e-3  # m
#: the smallest load a compliance prior is scaled by, as a share of the largest of its kind
LOAD_FLOOR = 0.1
#: central-difference step of dX/dp, as a fraction of each parameter's prior std
STEP_FRACTION = 0.1


def a4_tolerances(
    model: RobotModel, data: MeasurementSet, sizes: PerturbationSizes | None = None
) -> ParameterTolerances:
    """What the A4's user declares about its static parameters (module doc).

    Parameters
    ----------
    model : RobotModel
        The user's static model (geometry, transducers, compliance terms, masses).
    data : MeasurementSet
        The static run's points, with their declared load (gravity).
    sizes : PerturbationSizes, optional
        The manufacturer's tolerances (default the lab's).

    Returns
    -------
    ParameterTolerances
        Every shape, ``theta0``, ``k`` and compliance parameter; sites are known.
    """
    sz = sizes or PerturbationSizes()
    std: dict[str, float] = {}
    for p in model.parameters:
        if p.kind == "shape":
            if p.component < 3:
                std[p.name] = sz.base_length if p.slot == 1 else sz.length
            elif p.slot == 1:
                std[p.name] = sz.base_angle
            else:
                std[p.name] = sz.alpha if p.component == 3 else sz.tilt
        elif p.kind == "theta0":
            revolute = model.joints[p.slot - 1] == "R"
            std[p.name] = sz.theta0_angle if revolute else sz.theta0_length
        elif p.kind == "k":
            std[p.name] = sz.k_relative * abs(float(model.vector()[p.index]))
    terms = [p for p in model.parameters if p.kind == "compliance"]
    if terms:
        zero = np.zeros((len(data), 3))
        g = zero if data.gravity is None else data.gravity
        tau = generalized_forces(model, data.readings, g, zero, zero)  # (Q, T)
        rms = np.sqrt(np.mean(tau**2, axis=0))
        angle = np.array([model.parameter(p.target).quantity.name == "ANGLE" for p in terms])
        for kind in (True, False):
            if np.any(angle == kind):
                rms[angle == kind] = np.maximum(
                    rms[angle == kind], LOAD_FLOOR * rms[angle == kind].max()
                )
        if np.any(~(rms > 0)):
            raise ValueError("a4_tolerances: no gravity load on any compliance term of a kind")
        for p, t, a in zip(terms, rms, angle, strict=True):
            std[p.name] = (DEFLECTION_ANGLE if a else DEFLECTION_LENGTH) / float(t)
    return ParameterTolerances.from_mapping(std)


def run_i_posterior(
    model: RobotModel, static_folder: str | Path, noise: NoiseModel
) -> StaticPosterior:
    """The posterior of run I's compliance fit, from its saved data (fresh or resumed alike).

    Parameters
    ----------
    model : RobotModel
        Run I's fit with compliance terms.
    static_folder : str or Path
        The static campaign's folder (``run-I-compliance/data.csv``: the run's
        points with the declared gravity).
    noise : NoiseModel
        The fit's declared noise.

    Returns
    -------
    StaticPosterior
    """
    data = read_measurements(Path(static_folder) / "run-I-compliance" / "data.csv", model)
    return static_posterior(model, data, a4_tolerances(model, data), noise=noise)


def with_static_uncertainty(records: Sequence, model: RobotModel, posterior: StaticPosterior):
    """The records with their Jacobians' derivatives by the posterior's parameters.

    Parameters
    ----------
    records : sequence of PostureRecord
        With ``gravity`` and ``names`` (the decomposition's parameters).
    model : RobotModel
        The static model their Jacobians are of (:meth:`PostureRecord.with_static_model`).
    posterior : StaticPosterior
        Its uncertain parameters; the steps are :data:`STEP_FRACTION` of their
        prior standard deviations.

    Returns
    -------
    list of PostureRecord
        ``static_jacobian`` and ``static_tilt``, shape (3, len(names), k) each:
        the derivatives of :meth:`PostureRecord.with_static_model`'s Jacobian,
        at the plan's joint positions (``hold="joints"``: the encoder zeros
        and gains do not move them, so their derivatives are zero).
    """
    if not records:
        return []
    m = with_ee_site(model)
    theta = np.array([a4_posture_plan()[r.posture - 1] for r in records])
    g = np.zeros(3) if records[0].gravity is None else records[0].gravity
    if any(not np.array_equal(g, r.gravity) for r in records):
        raise ValueError("with_static_uncertainty: records of different gravity")
    s = jacobian_sensitivity(
        m,
        m.readings_for(theta),
        EE_SITE,
        params=records[0].names,
        gravity=g,
        wrt=posterior.names,
        steps=STEP_FRACTION * posterior.prior_std,
        # the records' Jacobians are taken at the plan's joint positions whatever the
        # model's theta0 and k (PostureRecord.with_static_model): hold those, not readings
        hold="joints",
    )
    return [
        replace(r, static_jacobian=s.position[i], static_tilt=s.tilt[i])
        for i, r in enumerate(records)
    ]


def campaign_posterior(
    static_dir: Path, sagging: RobotModel, truth: RobotModel, seed: int
) -> StaticPosterior | None:
    """Run I's compliance fit's posterior in a ``calbench run`` (:func:`run_i_posterior`).

    Parameters
    ----------
    static_dir : Path
        The run's ``static`` folder (run I's measurements).
    sagging : RobotModel
        Run I's compliance fit (the complete decomposition's static model).
    truth : RobotModel
        The lab's true robot: only to build the lab whose instruments declare
        the noise (:func:`bench.static.campaign.declared_noise`: the
        instruments' figures, whatever the robot), never as a prior.
    seed : int
        The campaign's seed (its CMA noise setting).

    Returns
    -------
    StaticPosterior or None
        None when run I has no compliance fit.
    """
    if not sagging.compliance:
        return None
    from bench.robot.a4 import a4_nominal
    from bench.static.campaign import StaticCampaignConfig, declared_noise
    from bench.static.lab import a4_lab

    lab = a4_lab(truth, a4_nominal())
    lab = replace(lab, cma=replace(lab.cma, noise=StaticCampaignConfig(seed=seed).cma_noise))
    return run_i_posterior(sagging, static_dir, declared_noise(lab))
