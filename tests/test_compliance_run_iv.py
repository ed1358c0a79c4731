"""Run IV with the windup compliances identified (docs/compliance.md), closed loop.

The truth of each term is ``1 / k`` of the lab's compliant joint for its
parameter (imported from the lab, never copied). Tolerances come from the
fit's covariance: estimates within Z standard errors of the truth; the
held-out error against exact positions compared with what the covariance
predicts for it (a chi-square mixture, Satterthwaite's degrees of freedom);
the model error (the same fit to exact data) below the spread of that
held-out error, so that what is left at the held-out postures is the noise's.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from bench.robot.a4 import a4_nominal
from bench.robot.compliance import A4_STATIC_COMPLIANCE
from bench.static.campaign import StaticCampaignConfig, declared_noise, make_lab
from bench.static.compliance_figure import plot_compliance_fit
from bench.static.compliance_fit import (
    declare_load,
    identify_compliance,
    lab_parameters,
    windup_parameters,
)
from bench.static.experiments import collect_run, robot_repeatability, thesis_runs
from bench.static.lab import StaticLab
from bench.static.synthetic import perturb
from bench.static.validate import HoldoutPrediction, holdout_prediction
from calib.static.identify import CalibrationResult, identify
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel
from calib.static.residuals import Problem

#: |z| a correct estimate exceeds with probability 6e-5
Z = 4.0
#: false-alarm rate of the held-out check
ALPHA = 1e-3


def _holdout_check(result: CalibrationResult, held_exact: MeasurementSet) -> tuple[float, float]:
    """(held-out SSQ / its expectation, the 1 - ALPHA bound of that ratio) from the covariance.

    Under a correct model the held-out error against exact positions is the estimates' error
    propagated: e ~ N(0, A), A = X_h Cov X_h^T, so e'e / tr A is a chi-square mixture with about
    k = tr(A)^2 / tr(A^2) degrees of freedom.
    """
    pr = Problem(result.model, held_exact, tuple(result.estimated), use_attitude=False)
    e, X = pr.residuals_and_jacobian(pr.initial())
    A = X @ result.covariance @ X.T
    k = np.trace(A) ** 2 / np.sum(A * A)
    return float(e @ e / np.trace(A)), float(stats.chi2.ppf(1 - ALPHA, k) / k)


def _model_error_is_below_the_noise(model_error: float, check: HoldoutPrediction) -> bool:
    """The model error adds less to the held-out SSQ than one standard deviation of its noise.

    ``n b^2 < sqrt(2 tr A^2)``, with ``tr A = n predicted^2`` and ``tr A^2 = (tr A)^2 / k``.
    """
    return model_error**2 < check.predicted**2 * np.sqrt(2.0 / check.dof)


def _z_rms_bounds(n: int) -> tuple[float, float]:
    """The 1 - ALPHA interval of the rms of n standard normal z."""
    return tuple(np.sqrt(stats.chi2.ppf(q, n) / n) for q in (ALPHA / 2, 1 - ALPHA / 2))


def _committed_lab_and_run_iv():
    """The lab as `calbench static` builds it, its declared noise, repeatability and run IV."""
    config = StaticCampaignConfig()
    lab = make_lab(config, np.random.default_rng(config.seed))
    noise = declared_noise(lab)
    sigma = robot_repeatability(lab, np.random.default_rng(1), approach="one-way").pooled_std
    spec = {s.name: s for s in thesis_runs()}["IV"]
    return lab, noise, sigma, spec


def test_committed_lab_run_iv_with_compliance_is_at_its_noise_and_recovers_the_stiffnesses():
    # the committed lab as `calbench static` builds it (every compliant joint, gravity, servo
    # jitter and backlash, warm-up), one run IV: the held-out error is what the covariance
    # predicts at the held-out postures, the model error is invisible beside it, and every
    # stiffness determined on its own is within Z standard errors of the lab's 1 / k
    lab, noise, sigma, spec = _committed_lab_and_run_iv()
    run = collect_run(lab, spec, np.random.default_rng(7))
    rigid = identify(lab.controller, run.data, noise=noise)
    fit = identify_compliance(lab, run, rigid, noise, sigma)
    assert fit is not None and fit.result.converged
    # the comparison is sound: the held-out postures carry run IV's force as the data do
    held = declare_load(run.holdout_exact, lab, spec.load)
    assert np.array_equal(held.force[0], spec.load.force)
    check = fit.holdout
    assert check == holdout_prediction(fit.result, held)
    assert check.rms == pytest.approx(fit.validation.holdout_rms_after, rel=1e-9)
    assert not check.flagged, check
    assert _model_error_is_below_the_noise(fit.model_error, check), (fit.model_error, check)
    # the same check fails the rigid fit (gravity sag and load, 20x the floor)
    assert holdout_prediction(rigid, run.holdout_exact).flagged
    terms = fit.terms()
    assert {"C_alpha1", "C_alpha2", "C_alpha4", "C_gamma1", "C_beta1"} <= set(terms)
    z = np.array([t["z"] for t in terms.values()])
    assert np.all(np.abs(z) < Z), terms
    lo, hi = _z_rms_bounds(len(z))
    assert lo < np.sqrt(np.mean(z**2)) < hi, z
    for name, t in terms.items():
        cj = next(c for c in lab.compliance if f"C_{c.parameter}" == name)
        assert t["truth"] == 1.0 / cj.stiffness


@pytest.mark.slow
def test_default_campaign_every_run_is_at_its_noise_with_the_stiffnesses_within_their_errors(
    tmp_path,
):
    # `calbench static` at the default seed: every run's compliance fit passes the held-out
    # check and the model-error bound, and the z of all terms determined on their own, over
    # the four runs, are standard normal (each within Z, their rms inside its interval)
    from bench.static.campaign import run_static_campaign

    s = run_static_campaign(StaticCampaignConfig(cases=()), tmp_path).summary()
    z = []
    for name, r in s["runs"].items():
        c = r["compliance"]
        held = c["holdout_check"]
        check = HoldoutPrediction(
            c["holdout_rms_after_in"], c["predicted_holdout_in"], held["dof"], 0.0, False
        )
        assert held["p_value"] > ALPHA and not held["flagged"], (name, held)
        assert _model_error_is_below_the_noise(c["model_error_in"], check), (name, c)
        z += [t["z"] for t in c["terms"].values()]
        assert all(abs(t["z"]) < Z for t in c["terms"].values()), (name, c["terms"])
    lo, hi = _z_rms_bounds(len(z))
    assert lo < float(np.sqrt(np.mean(np.square(z)))) < hi, z


def _windup_lab(seed: int) -> StaticLab:
    """The A4 with its drives' windup (the lab's own joints) and the CMA: no servo jitter."""
    nominal = a4_nominal()
    truth = perturb(nominal, np.random.default_rng(seed))
    windup = tuple(cj for cj in A4_STATIC_COMPLIANCE if cj.kind == "hinge" and cj.axis == "z")
    return StaticLab(truth, nominal, servo=None, warmup=None, compliance=windup)


def test_run_iv_with_windup_identified_returns_to_the_noise_and_recovers_the_stiffness(tmp_path):
    lab = _windup_lab(31)
    rng = np.random.default_rng(32)
    spec = {s.name: s for s in thesis_runs()}["IV"]
    run = collect_run(lab, spec, rng)
    noise = NoiseModel(position=lab.cma.noise)
    rigid = identify(lab.controller, run.data, noise=noise)
    fit = identify_compliance(lab, run, rigid, noise, lab.cma.noise)
    assert fit is not None and fit.parameters == tuple(f"C_{p}" for p in windup_parameters(lab))
    assert {"C_alpha1", "C_alpha2"} <= set(fit.parameters)
    assert rigid.converged and fit.result.converged
    # the rigid fit is flagged, by the noise check and against the fit with compliance
    assert rigid.noise_check.p_value < ALPHA
    assert fit.nested.flagged and fit.nested.dof == len(fit.parameters)
    assert fit.result.noise_check.p_value > ALPHA
    # held-out error against the exact positions: what the covariance predicts, not more
    held = declare_load(run.holdout_exact, lab, spec.load)
    ratio, bound = _holdout_check(fit.result, held)
    assert ratio < bound
    assert _holdout_check(rigid, run.holdout_exact)[0] > bound  # the same check fails the rigid fit
    assert fit.validation.holdout_rms_after < 0.5 * _rigid_holdout(rigid, run)
    # each stiffness: the estimate of C = 1 / k within Z standard errors of the lab's truth
    terms = fit.terms()
    assert set(terms) == set(fit.parameters)
    for name, t in terms.items():
        cj = next(c for c in lab.compliance if f"C_{c.parameter}" == name)
        assert t["truth"] == 1.0 / cj.stiffness
        assert abs(t["z"]) < Z, (name, t)
    # the softest drive (largest windup under the load) is determined, not merely bounded
    soft = max(terms, key=lambda n: terms[n]["truth"])
    assert terms[soft]["std"] < 0.25 * terms[soft]["truth"]
    png = plot_compliance_fit(fit, rigid, run, lab, tmp_path / "compliance.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _rigid_holdout(rigid: CalibrationResult, run) -> float:
    from calib.static.results import position_errors

    return float(np.sqrt(np.mean(position_errors(rigid.model, run.holdout_exact) ** 2)))


def test_a_rigid_lab_gets_no_compliance_fit():
    lab = _windup_lab(33)
    rigid_lab = StaticLab(lab.truth, lab.controller, servo=None, warmup=None, compliance=())
    spec = {s.name: s for s in thesis_runs()}["IV"]
    run = collect_run(rigid_lab, spec, np.random.default_rng(34), n_holdout=2)
    noise = NoiseModel(position=lab.cma.noise)
    assert identify_compliance(rigid_lab, run, None, noise, lab.cma.noise) is None  # type: ignore[arg-type]
    assert windup_parameters(rigid_lab) == () and lab_parameters(rigid_lab) == ()
    assert lab_parameters(lab) == windup_parameters(lab)


@pytest.mark.slow
def test_full_lab_run_iv_over_seeds_recovers_the_compliance_within_its_standard_errors():
    # the full lab: servo jitter (declared), backlash, warm-up, every compliant joint, gravity,
    # all of the lab's joints as terms: held-out error what the covariance predicts, the z of
    # the terms determined on their own standard normal (rms over seeds), the rigid fit flagged
    lab, noise, sigma, spec = _committed_lab_and_run_iv()
    z, ratios, rigid_ratios = [], [], []
    for seed in range(4):
        run = collect_run(lab, spec, np.random.default_rng(100 + seed))
        rigid = identify(lab.controller, run.data, noise=noise)
        fit = identify_compliance(lab, run, rigid, noise, sigma)
        assert fit is not None and fit.result.converged
        z += [t["z"] for t in fit.terms().values()]
        ratio, bound = _holdout_check(fit.result, declare_load(run.holdout_exact, lab, spec.load))
        assert ratio < bound
        ratios.append(fit.validation.holdout_rms_after / fit.validation.noise_floor)
        assert fit.nested.flagged
        rigid_ratios.append(_rigid_holdout(rigid, run) / fit.validation.noise_floor)
    n = len(z)
    rms = float(np.sqrt(np.mean(np.square(z))))
    lo, hi = (np.sqrt(stats.chi2.ppf(q, n) / n) for q in (ALPHA / 2, 1 - ALPHA / 2))
    assert lo < rms < hi, (rms, lo, hi)
    assert np.median(ratios) < 0.6 * np.median(rigid_ratios)


def test_summary_lines_state_the_numbers_of_the_record():
    from bench.static.compliance_text import compliance_lines

    term = {"estimate": 2e-5, "std": 5e-6, "truth": 2.5e-5, "z": -1.0}
    term |= {"stiffness": 5e4, "stiffness_truth": 4e4}
    entry = {
        "parameters": ["C_alpha1"],
        "holdout_rms_after_in": 0.0012,
        "predicted_holdout_in": 0.0011,
        "holdout_check": {"dof": 8.5, "p_value": 0.031, "flagged": False},
        "model_error_in": 0.0002,
        "noise_floor_in": 0.001,
        "chi2": 290.5,
        "dof": 297,
        "p_value": 0.6,
        "nested": {"delta_chi2": 40.0, "dof": 1, "p_value": 2.5e-10, "flagged": True},
        "terms": {"C_alpha1": term},
    }
    runs = {"III": {}, "IV": {"holdout_rms_after_in": 0.003, "noise_floor_in": 0.001}}
    runs["IV"]["compliance"] = entry
    text = "\n".join(compliance_lines(runs))
    for piece in (
        "Run IV with the compliance terms C_alpha1 identified",
        "0.00120 in (its covariance predicts 0.00110 in; p 0.031 over 8.5 degrees of freedom, "
        "not flagged at 0.001), 1.20x the noise floor (3.00x without them); the same fit to the "
        "exact data leaves 0.00020 in (0.20x the floor: the model error)",
        "chi2 290.5 / 297, p 0.6.",
        "delta chi2 40.0 / 1, p 2.5e-10 (flagged at 0.001)",
        "- C_alpha1: stiffness 5e+04 N m/rad (lab truth 4e+04); C = 2e-05 +/- 5e-06 rad/(N m), "
        "1.0 standard errors from the truth",
    ):
        assert piece in text, piece
    entry["nested"]["flagged"] = False
    assert "(not flagged at 0.001)" in "\n".join(compliance_lines(runs))
    entry["holdout_check"] |= {"p_value": 2e-4, "flagged": True}
    assert "p 0.0002 over 8.5 degrees of freedom, flagged at 0.001" in "\n".join(
        compliance_lines(runs)
    )
    assert compliance_lines({"I": {}}) == []
