"""The whole virtual static campaign: preliminary runs, runs I-IV, cases, validation, correction.

``run_static_campaign(config, out_dir)`` returns a
:class:`bench.static.records.StaticCampaignResult` and writes, under ``out_dir``:

- ``run-I`` .. ``run-IV``: ``model.toml`` (the nominal model), ``data.csv`` and
  ``holdout.csv`` (calib formats), ``truth.json`` (every true parameter by
  name in the model file's units, the instrument settings, the seed, the code
  version) and ``result.json`` (the ``calbench calibrate`` contract, automatic
  base set with the declared noise);
- ``preliminary.json`` and ``warmup.png``: the three preliminary runs;
- ``table-2.2.txt``: the convergence table of run I, case 5 (thesis Table 2.2);
- ``residuals.png``: its residual histograms (Figures 2.10-2.11);
- ``residuals-fits.png``: run I's position residuals of case 5, of case 5 with
  the axis tilts and of the automatic base set (docs/residuals.md);
- ``estimates-a1.png``, ``estimates-b2.png``: final estimates across runs and
  cases with two-standard-error bars (Figures 2.8-2.9);
- ``summary.json`` and ``summary.md``: validation against truth per run,
  changes between runs (of the rigid fits and of the compliance fits), the
  correction experiment;
- ``timing.json``: the run's timings (the one file that differs between two
  runs with the same seed; every other file is byte-identical);
- ``calibrated-run-I.xml``: the calibrated robot as MJCF;
- ``run-<N>-compliance/``: the run identified with the lab's compliance terms
  (docs/compliance.md): ``model.toml`` (nominal, with the A4's mass table and
  the terms), ``data.csv`` and ``holdout.csv`` with the declared load, and
  ``result.json``; its figures are in ``summary.json`` under the run, and
  ``compliance-run-<N>.png`` plots its held-out error and its deflections.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from bench.report.figures import plot_estimates, plot_residual_histograms, plot_warmup
from bench.robot.a4 import a4_nominal, a4_random_postures
from bench.robot.mjcf_write import write_mjcf
from bench.static.compliance_figure import plot_compliance_fit
from bench.static.compliance_fit import declare_load, identify_compliance
from bench.static.correction import correction_experiment
from bench.static.experiments import (
    CalibrationRun,
    cma_repeatability,
    collect_run,
    robot_repeatability,
    thesis_runs,
    warmup_drift,
)
from bench.static.lab import StaticLab, a4_lab
from bench.static.records import (
    Comparison,
    Preliminary,
    StaticCampaignResult,
    StaticRun,
)
from bench.static.residual_figure import plot_residual_comparison
from bench.static.residual_shape import residual_fits, residual_shape
from bench.static.summary import summary_markdown
from bench.static.synthetic import PerturbationSizes, perturb
from bench.static.validate import compare_runs, validate
from calib.io import atomic_write_text, write_json, write_measurements, write_model
from calib.static.identify import identify
from calib.static.noise import NoiseModel
from calib.static.results import holdout_check, parameter_values, result_record
from calib.static.selection import THESIS_CASES
from calib.units import INCH
from calib.version import code_version

__all__ = [
    "COMPARISONS",
    "StaticCampaignConfig",
    "StaticCampaignResult",
    "declared_noise",
    "make_lab",
    "run_static_campaign",
    "summary_markdown",
]

COMPARISONS = (
    ("I", "II", "CMA zero shift"),
    ("II", "III", "warm-up (zeroed cold)"),
    ("II", "IV", "5 lb load"),
    ("III", "IV", "thesis' pair: zeroing and load"),
)


@dataclass(frozen=True)
class StaticCampaignConfig:
    """Settings of the campaign.

    Attributes
    ----------
    seed : int
    scenario : {"full", "geometry"}
        ``full``: servos with backlash, warm-up, compliance and gravity;
        ``geometry``: only geometry, offsets and slopes perturbed (CMA noise
        and encoder counts remain).
    plan : {"thesis", "uniform", "optimal"}
        Calibration postures: the 36 of Appendix B, 36 uniform in joint space,
        or 36 chosen from 400 candidates to maximize observability.
    cases : tuple of int
        Table 2.1 cases identified besides the automatic base set.
    cma_noise : float
        CMA repeatability per axis [m].
    n_holdout : int
    """

    seed: int = 20261212
    scenario: str = "full"
    plan: str = "thesis"
    cases: tuple[int, ...] = tuple(THESIS_CASES)
    cma_noise: float = 0.001 * INCH
    n_holdout: int = 30

    def __post_init__(self) -> None:
        if self.scenario not in ("full", "geometry"):
            raise ValueError(f"scenario: 'full' or 'geometry', got {self.scenario!r}")
        if self.plan not in ("thesis", "uniform", "optimal"):
            raise ValueError(f"plan: 'thesis', 'uniform' or 'optimal', got {self.plan!r}")
        bad = [c for c in self.cases if c not in THESIS_CASES]
        if bad:
            raise ValueError(f"cases: Table 2.1 has cases 1-9, got {bad}")


def make_lab(config: StaticCampaignConfig, rng: np.random.Generator) -> StaticLab:
    """The truth (every parameter perturbed) and the lab of the scenario.

    Parameters
    ----------
    config : StaticCampaignConfig
    rng : numpy.random.Generator
        Draws the truth's perturbations (the campaign's first draws).

    Returns
    -------
    StaticLab
        ``truth`` the perturbed A4, ``controller`` the nominal one; CMA noise of
        ``config``; no servo, warm-up, compliance or gravity in the geometry scenario.
    """
    nominal = a4_nominal()
    truth = perturb(nominal, rng, PerturbationSizes())
    lab = a4_lab(truth, nominal)
    lab = replace(lab, cma=replace(lab.cma, noise=config.cma_noise))
    if config.scenario == "geometry":
        lab = replace(lab, servo=None, warmup=None, compliance=(), gravity=False)
    return lab


def declared_noise(lab: StaticLab) -> NoiseModel:
    """What the instrument settings declare: CMA repeatability and servo holding.

    Parameters
    ----------
    lab : StaticLab

    Returns
    -------
    NoiseModel
        ``position`` the CMA noise per axis [m], ``joints`` the servo holding
        jitter per joint [rad or m] (None without servos).
    """
    return NoiseModel(
        position=lab.cma.noise, joints=None if lab.servo is None else lab.servo.jitter
    )


def _plan(config: StaticCampaignConfig, lab: StaticLab, rng: np.random.Generator) -> np.ndarray:
    from bench.static.plans import a4_limits, thesis_plan, uniform_plan
    from calib.static.base import select_base
    from calib.static.plan_design import optimal_plan

    limits = a4_limits()
    if config.plan == "thesis":
        return thesis_plan()
    if config.plan == "uniform":
        return uniform_plan(rng, 36, limits)
    base = select_base(lab.controller, lab.measure(thesis_plan(), rng, noise=False)).indices
    return optimal_plan(lab.controller, uniform_plan(rng, 400, limits), 36, base).theta


def _truth_record(run: CalibrationRun, lab: StaticLab, config: StaticCampaignConfig) -> dict:
    t = run.effective_truth
    cold = lab.truth
    return {
        "format": "calbench-truth/1",
        "code_version": code_version(),
        "seed": config.seed,
        "run": run.spec.name,
        "description": run.spec.description,
        "units": {"length": t.length_unit, "angle": t.angle_unit},
        "parameters": parameter_values(t),
        "cold_parameters": parameter_values(cold),
        "note": "parameters are the effective rigid ones at measurement time in the (shifted) "
        "CMA frame, with half the servo backlash in theta0 for a one-way approach; "
        "compliance and gravity come on top of them",
        "instruments": {
            "cma": {
                "noise_per_axis_m": lab.cma.noise,
                "zero_shift_m": list(map(float, run.spec.cma_shift)),
            },
            "encoders": {"counts_per_rev": 50000, "quill_counts_per_in": 50000},
            "servo": None
            if lab.servo is None
            else {
                "jitter": list(map(float, lab.servo.jitter)),
                "backlash": list(map(float, lab.servo.backlash)),
                "approach": lab.servo.approach,
            },
            "warmup": None
            if lab.warmup is None
            else {
                "time_constant_s": lab.warmup.time_constant_s,
                "growth": lab.warmup.growth,
                "zero_drift": list(map(float, lab.warmup.zero_drift)),
                "t_zero_s": run.spec.t_zero,
                "t_meas_s": run.spec.t_meas,
            },
            "compliance": [asdict(c) | {"parameter": c.parameter} for c in lab.compliance],
            "gravity": lab.gravity,
            "load_N": None if run.spec.load is None else list(map(float, run.spec.load.force)),
        },
        "scenario": config.scenario,
        "plan": config.plan,
    }


def _write_compliance(folder: Path, fit, run: CalibrationRun, lab: StaticLab) -> None:
    """``calbench calibrate`` inputs and result of a run's compliance fit."""
    folder.mkdir(exist_ok=True)
    model = fit.result.initial_model
    write_model(model, folder / "model.toml")
    for d, name in ((run.data, "data.csv"), (run.holdout, "holdout.csv")):
        loaded = declare_load(d, lab, run.spec.load)
        write_measurements(loaded, model, folder / name, float_format="%.8g")
    held = declare_load(run.holdout, lab, run.spec.load)
    record = result_record(
        fit.result,
        holdout=holdout_check(model, fit.result.model, held),
        inputs={"model": "model.toml", "data": "data.csv", "holdout": "holdout.csv"},
    )
    write_json(record, folder / "result.json")


def run_static_campaign(
    config: StaticCampaignConfig,
    out_dir: str | Path,
    progress: Callable[[str], None] | None = None,
) -> StaticCampaignResult:
    """Run the whole campaign and write its folder (module docstring).

    Parameters
    ----------
    config : StaticCampaignConfig
    out_dir : str or Path
        Folder to write (created if missing).
    progress : callable, optional
        Called with one line of text per stage.

    Returns
    -------
    StaticCampaignResult
        The lab, the preliminary runs, runs I-IV with their identifications and
        validations, the comparisons and the correction;
        ``result.summary()`` is the ``summary.json`` record written.
    """
    say = progress or (lambda msg: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    timing = {"mujoco_s": 0.0, "identification_s": 0.0}
    rng = np.random.default_rng(config.seed)
    lab = make_lab(config, rng)
    nominal = lab.controller
    noise = declared_noise(lab)
    L = nominal.length_factor

    say("preliminary runs: CMA repeatability, warm-up drift, robot repeatability")
    t0 = time.perf_counter()
    cma = cma_repeatability(lab, rng)
    one = robot_repeatability(lab, rng, approach="one-way")
    rnd = robot_repeatability(lab, rng, approach="random")
    drift = warmup_drift(lab, rng) if lab.warmup is not None else None
    timing["mujoco_s"] += time.perf_counter() - t0
    prelim = Preliminary(
        cma, one, rnd, drift, None if lab.warmup is None else lab.warmup.time_constant_s
    )
    write_json(prelim.to_json(L), out / "preliminary.json")
    if drift is not None:
        plot_warmup(drift.t_s, drift.displacement, drift.time_constant_s, out / "warmup.png")

    plan = _plan(config, lab, rng)
    holdout_theta = a4_random_postures(rng, config.n_holdout)
    runs: dict[str, StaticRun] = {}
    for spec in thesis_runs():
        say(f"run {spec.name}: {spec.description}")
        t0 = time.perf_counter()
        run = collect_run(lab, spec, rng, plan=plan, holdout=holdout_theta)
        timing["mujoco_s"] += time.perf_counter() - t0
        folder = out / f"run-{spec.name}"
        folder.mkdir(exist_ok=True)
        write_model(nominal, folder / "model.toml")
        write_measurements(run.data, nominal, folder / "data.csv", float_format="%.8g")
        write_measurements(run.holdout, nominal, folder / "holdout.csv", float_format="%.8g")
        write_json(_truth_record(run, lab, config), folder / "truth.json")
        t0 = time.perf_counter()
        res = identify(nominal, run.data, noise=noise)
        expected = identify(nominal, run.data_exact, params=res.estimated, noise=noise)
        cases = {"auto": res}
        for c in config.cases:
            cases[f"case {c}"] = identify(nominal, run.data, params=f"case:{c}", noise=noise)
        timing["identification_s"] += time.perf_counter() - t0
        # the noise floor with the measured one-way repeatability (CMA and servo together)
        v = validate(
            res,
            expected,
            nominal=nominal,
            holdout_exact=run.holdout_exact,
            declared_sigma=one.pooled_std,
        )
        record = result_record(
            res,
            holdout=holdout_check(nominal, res.model, run.holdout),
            inputs={"model": "model.toml", "data": "data.csv", "holdout": "holdout.csv"},
        )
        write_json(record, folder / "result.json")
        t0 = time.perf_counter()
        fit = identify_compliance(lab, run, res, noise, one.pooled_std)
        timing["identification_s"] += time.perf_counter() - t0
        if fit is not None:
            _write_compliance(out / f"run-{spec.name}-compliance", fit, run, lab)
            plot_compliance_fit(fit, res, run, lab, out / f"compliance-run-{spec.name}.png")
        runs[spec.name] = StaticRun(run, res, expected, cases, v, record, fit)

    say("comparisons, figures, correction")
    t0 = time.perf_counter()
    thesis_case = identify(nominal, runs["I"].run.data, params="case:5")
    fits = residual_fits(nominal, runs["I"].run.data, runs["I"].result.estimated, thesis_case)
    timing["identification_s"] += time.perf_counter() - t0
    plot_residual_histograms(thesis_case, out / "residuals.png")
    plot_residual_comparison(fits, out / "residuals-fits.png")
    by_case = {name: r.cases for name, r in runs.items()}
    for pname in ("a1", "b2"):
        # each run's effective truth (truth.json), in the file unit as the estimates
        truth = {name: parameter_values(r.run.effective_truth)[pname] for name, r in runs.items()}
        unit = nominal.length_unit
        plot_estimates(by_case, pname, out / f"estimates-{pname}.png", unit, truth=truth)
    comparisons = tuple(
        Comparison(
            a,
            b,
            what,
            compare_runs(runs[a].result, runs[b].result),
            compare_runs(runs[a].expected, runs[b].expected),
        )
        for a, b, what in COMPARISONS
    )
    # the compliance fits fit to the noise (their errors are not inflated by the sag); run
    # IV's load makes more terms identifiable, so those pairs compare the common ones
    compliance_comparisons = tuple(
        Comparison(
            a,
            b,
            what,
            compare_runs(runs[a].compliance.result, runs[b].compliance.result, common=True),
            compare_runs(runs[a].compliance.expected, runs[b].compliance.expected, common=True),
        )
        for a, b, what in COMPARISONS
        if runs[a].compliance is not None and runs[b].compliance is not None
    )
    t0 = time.perf_counter()
    corr = correction_experiment(lab, runs["I"].result.model, a4_random_postures(rng, 30), rng)
    timing["mujoco_s"] += time.perf_counter() - t0
    write_mjcf(runs["I"].result.model, out / "calibrated-run-I.xml")
    result = StaticCampaignResult(
        config,
        lab,
        noise,
        prelim,
        runs,
        thesis_case,
        comparisons,
        corr,
        timing | {"total_s": time.perf_counter() - t_start},
        {name: residual_shape(f) for name, f in fits.items()},
        compliance_comparisons,
    )
    atomic_write_text(out / "table-2.2.txt", result.table_2_2())
    result.write_summary(out)
    # run metadata in a file of its own, so that the others depend on the seed and inputs only
    write_json({"format": "calbench-timing/1", **result.timing}, out / "timing.json")
    t = result.timing
    say(
        f"timing: {t['total_s']:.1f} s total, MuJoCo and instruments {t['mujoco_s']:.1f} s, "
        f"identification {t['identification_s']:.1f} s"
    )
    return result
