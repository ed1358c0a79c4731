"""The whole virtual static campaign: preliminary runs, runs I-IV, cases, validation, correction.

``run_static_campaign(config, out_dir)`` writes, under ``out_dir``:

- ``run-I`` .. ``run-IV``: ``model.toml`` (the nominal model), ``data.csv`` and
  ``holdout.csv`` (calib formats), ``truth.json`` (every true parameter by
  name in the model file's units, the instrument settings, the seed, the code
  version) and ``result.json`` (the ``calbench calibrate`` contract, automatic
  base set with the declared noise);
- ``preliminary.json`` and ``warmup.png``: the three preliminary runs;
- ``table-2.2.txt``: the convergence table of run I, case 5 (thesis Table 2.2);
- ``residuals.png``: its residual histograms (Figures 2.10-2.11);
- ``estimates-a1.png``, ``estimates-b2.png``: final estimates across runs and
  cases with two-standard-error bars (Figures 2.8-2.9);
- ``summary.json`` and ``summary.md``: validation against truth per run,
  changes between runs, the correction experiment;
- ``calibrated-run-I.xml``: the calibrated robot as MJCF.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from bench.report.figures import plot_residual_histograms, save_figure
from bench.robot.a4 import a4_nominal, a4_random_postures
from bench.robot.mjcf import write_mjcf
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
from bench.static.synthetic import PerturbationSizes, perturb
from bench.static.validate import compare_runs, validate
from calib.io.files import write_json, write_measurements, write_model
from calib.static.identify import CalibrationResult, identify
from calib.static.noise import NoiseModel
from calib.static.report import convergence_table
from calib.static.results import code_version, holdout_check, parameter_values, result_record
from calib.static.selection import THESIS_CASES
from calib.units import INCH

__all__ = ["StaticCampaignConfig", "run_static_campaign"]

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
    """The truth (every parameter perturbed) and the lab of the scenario."""
    nominal = a4_nominal()
    truth = perturb(nominal, rng, PerturbationSizes())
    lab = a4_lab(truth, nominal)
    lab = replace(lab, cma=replace(lab.cma, noise=config.cma_noise))
    if config.scenario == "geometry":
        lab = replace(lab, servo=None, warmup=None, compliance=(), gravity=False)
    return lab


def declared_noise(lab: StaticLab) -> NoiseModel:
    """What the instrument settings declare: CMA repeatability and servo holding."""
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


def _estimates_figure(results: dict, name: str, path: Path, unit: str) -> None:
    """Final estimate of one parameter across runs and cases (thesis Figures 2.8-2.9)."""
    from bench.report.figures import _plt

    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    runs = list(results)
    labels = list(next(iter(results.values())))
    width = 0.8 / max(len(labels), 1)
    for j, sel in enumerate(labels):
        xs, ys, es = [], [], []
        for i, run in enumerate(runs):
            res = results[run][sel]
            if name in res.estimated_names:
                col = res.estimated_names.index(name)
                p = res.model.parameter(name)
                f = res.model.unit_factors()[p.index]
                xs.append(i + (j - len(labels) / 2) * width)
                ys.append(res.model.vector()[p.index] / f)
                std = res.std[col] / f
                es.append(2 * std if np.isfinite(std) else 0.0)
        if xs:
            ax.errorbar(xs, ys, yerr=es, fmt="o", ms=4, capsize=2, label=sel)
    ax.set_xticks(range(len(runs)), [f"run {r}" for r in runs])
    ax.set_ylabel(f"{name} [{unit}]")
    ax.set_title(f"Final estimates of {name} (error bars: 2 standard errors)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=3)
    save_figure(fig, path)


def _warmup_figure(drift, path: Path) -> None:
    from bench.report.figures import _plt

    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    ax.plot(drift.t_s / 3600, np.linalg.norm(drift.displacement, axis=1) / INCH, "o-")
    ax.set_xlabel("time since cold start [h]")
    ax.set_ylabel("distance from the warm position [in]")
    ax.set_title(f"Warm-up drift (fitted time constant {drift.time_constant_s / 60:.0f} min)")
    ax.grid(True, alpha=0.3)
    save_figure(fig, path)


def run_static_campaign(
    config: StaticCampaignConfig,
    out_dir: str | Path,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Run everything and write the folder (module docstring). Returns the summary."""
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
    prelim = {
        "cma": {
            "std_per_axis_in": cma.pooled_std / L,
            "max_deviation_in": float(cma.max_deviation.max() / L),
        },
        "robot_one_way": {
            "std_per_axis_in": one.pooled_std / L,
            "max_deviation_in": float(one.max_deviation.max() / L),
            "iso_rp_in": float(one.iso_rp.max() / L),
        },
        "robot_random": {
            "std_per_axis_in": rnd.pooled_std / L,
            "max_deviation_in": float(rnd.max_deviation.max() / L),
            "iso_rp_in": float(rnd.iso_rp.max() / L),
        },
        "warmup": None
        if drift is None
        else {
            "max_error_in": drift.max_error / L,
            "time_constant_s": drift.time_constant_s,
            "true_time_constant_s": lab.warmup.time_constant_s,
        },
        "convention": "'+/-' figures are per-axis standard deviations of repeated readings "
        "(CMA included for the robot); max_deviation is the largest distance "
        "of a repeat from the mean; iso_rp is ISO 9283 RP",
    }
    write_json(prelim, out / "preliminary.json")
    if drift is not None:
        _warmup_figure(drift, out / "warmup.png")

    plan = _plan(config, lab, rng)
    holdout_theta = a4_random_postures(rng, config.n_holdout)
    runs: dict[str, CalibrationRun] = {}
    main: dict[str, CalibrationResult] = {}
    by_case: dict[str, dict[str, CalibrationResult]] = {}
    validations = {}
    expected_main: dict[str, CalibrationResult] = {}
    for spec in thesis_runs():
        say(f"run {spec.name}: {spec.description}")
        t0 = time.perf_counter()
        run = collect_run(lab, spec, rng, plan=plan, holdout=holdout_theta)
        timing["mujoco_s"] += time.perf_counter() - t0
        runs[spec.name] = run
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
        main[spec.name], by_case[spec.name] = res, cases
        expected_main[spec.name] = expected
        # the noise floor with the measured one-way repeatability (CMA and servo together)
        v = validate(
            res,
            expected,
            nominal=nominal,
            holdout_exact=run.holdout_exact,
            declared_sigma=one.pooled_std,
        )
        validations[spec.name] = v
        record = result_record(
            res,
            holdout=holdout_check(nominal, res.model, run.holdout),
            inputs={"model": "model.toml", "data": "data.csv", "holdout": "holdout.csv"},
        )
        write_json(record, folder / "result.json")

    say("comparisons, figures, correction")
    t0 = time.perf_counter()
    thesis_case = identify(nominal, runs["I"].data, params="case:5")
    timing["identification_s"] += time.perf_counter() - t0
    (out / "table-2.2.txt").write_text(
        "Run I, case 5 (thesis Table 2.2 layout; SSQ in in^2)\n\n"
        + convergence_table(thesis_case)
        + "\n"
    )
    plot_residual_histograms(thesis_case, out / "residuals.png")
    _estimates_figure(by_case, "a1", out / "estimates-a1.png", "in")
    _estimates_figure(by_case, "b2", out / "estimates-b2.png", "in")
    changes = {}
    for a, b, what in COMPARISONS:
        c = compare_runs(main[a], main[b])
        ce = compare_runs(expected_main[a], expected_main[b])
        changes[f"{a}->{b}"] = {
            "what": what,
            "significant": list(c.significant),
            "threshold_z": c.threshold,
            "parameters": {
                n: {
                    "delta": float(d),
                    "std": float(s),
                    "z": float(z),
                    "expected_delta": float(ed),
                    "z_vs_expected": float((d - ed) / s),
                }
                for n, d, s, z, ed in zip(c.names, c.delta, c.std, c.z, ce.delta, strict=True)
            },
        }
    t0 = time.perf_counter()
    corr = correction_experiment(lab, main["I"].model, a4_random_postures(rng, 30), rng)
    timing["mujoco_s"] += time.perf_counter() - t0
    write_mjcf(main["I"].model, out / "calibrated-run-I.xml")
    summary = {
        "format": "calbench-static-summary/1",
        "code_version": code_version(),
        "config": asdict(config),
        "preliminary": prelim,
        "runs": {
            name: {
                "description": runs[name].spec.description,
                "sigma_r_in": main[name].statistics.sigma_r / L,
                "rank": main[name].identifiability.rank,
                "max_abs_z_vs_expected": v.max_abs_z,
                "holdout_rms_before_in": v.holdout_rms_before / L,
                "holdout_rms_after_in": v.holdout_rms_after / L,
                "noise_floor_in": v.noise_floor / L,
                "chi2": main[name].noise_check.chi2,
                "dof": main[name].noise_check.dof,
                "p_value": main[name].noise_check.p_value,
                "flagged": main[name].noise_check.p_value < 1e-3,
                "cases": {
                    sel: {
                        "sigma_r_in": r.statistics.sigma_r / L,
                        "rank": r.identifiability.rank,
                        "converged": r.converged,
                        "p_value": r.noise_check.p_value,
                    }
                    for sel, r in by_case[name].items()
                },
            }
            for name, v in validations.items()
        },
        "changes": changes,
        "correction": {
            "rms_before_in": corr.rms_before / L,
            "rms_after_in": corr.rms_after / L,
            "improvement": corr.improvement,
            "quantization_in": corr.quantization / L,
            "cma_noise_3d_in": corr.cma_noise / L,
            "servo_jitter": None if lab.servo is None else list(map(float, lab.servo.jitter)),
        },
        "timing": timing | {"total_s": time.perf_counter() - t_start},
    }
    write_json(summary, out / "summary.json")
    (out / "summary.md").write_text(summary_markdown(summary))
    return summary


def summary_markdown(s: dict) -> str:
    """The summary as a Markdown report."""
    c = s["config"]
    lines = [
        f"# Virtual static campaign (seed {c['seed']}, scenario {c['scenario']}, plan {c['plan']})",
        "",
        "## Preliminary runs",
        "",
        f"- CMA repeatability: {s['preliminary']['cma']['std_per_axis_in']:.4f} in per axis "
        "(thesis +/- 0.001 in)",
        f"- robot repeatability, one-way approach: "
        f"{s['preliminary']['robot_one_way']['std_per_axis_in']:.4f} in (thesis +/- 0.002 in)",
        f"- robot repeatability, random approach: "
        f"{s['preliminary']['robot_random']['std_per_axis_in']:.4f} in (thesis +/- 0.008 in)",
    ]
    w = s["preliminary"]["warmup"]
    if w:
        lines.append(
            f"- warm-up: {w['max_error_in']:.4f} in from cold to warm (thesis +/- 0.010 "
            f"in), time constant {w['time_constant_s'] / 60:.0f} min fitted "
            f"({w['true_time_constant_s'] / 60:.0f} min true)"
        )
    lines += [
        "",
        "## Runs (automatic base set, declared noise)",
        "",
        "| run | sigma_r [in] | max abs z vs expected | held-out RMS before -> after [in] "
        "| noise floor [in] | chi2 / dof | p | flagged |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in s["runs"].items():
        lines.append(
            f"| {name} | {r['sigma_r_in']:.5f} | {r['max_abs_z_vs_expected']:.2f} | "
            f"{r['holdout_rms_before_in']:.4f} -> {r['holdout_rms_after_in']:.5f} | "
            f"{r['noise_floor_in']:.5f} | {r['chi2']:.1f} / {r['dof']} | {r['p_value']:.3g} | "
            f"{'yes' if r['flagged'] else 'no'} |"
        )
    lines += ["", "## Changes between runs", ""]
    for key, ch in s["changes"].items():
        sig = ch["significant"]
        detail = ", ".join(
            f"{n} {ch['parameters'][n]['delta']:+.4g} (z {ch['parameters'][n]['z']:.1f}, "
            f"expected {ch['parameters'][n]['expected_delta']:+.4g})"
            for n in sig
        )
        lines.append(f"- {key} ({ch['what']}): {detail or 'no significant change'}")
    cr = s["correction"]
    lines += [
        "",
        "## Correction (calibrated inverse kinematics, run I model)",
        "",
        f"- RMS error on 30 requested targets: {cr['rms_before_in']:.4f} in with the "
        f"nominal controller, {cr['rms_after_in']:.5f} in calibrated "
        f"({cr['improvement']:.0f}x better)",
        f"- what remains: encoder quantization {cr['quantization_in']:.5f} in RMS, CMA "
        f"noise {cr['cma_noise_3d_in']:.5f} in RMS (3-D)"
        + ("" if cr["servo_jitter"] is None else ", servo holding jitter, backlash and compliance"),
        "",
        f"Timing: {s['timing']['total_s']:.1f} s total, MuJoCo and instruments "
        f"{s['timing']['mujoco_s']:.1f} s, identification "
        f"{s['timing']['identification_s']:.1f} s.",
        "",
    ]
    return "\n".join(lines)
