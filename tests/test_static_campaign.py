"""The virtual static campaign, closed loop: runs I-IV, identification, validation, correction.

Each campaign runs once per module (about 2 s each) into a temporary folder.
Tolerances come from the identification's own standard errors (z scores,
Bonferroni over the ~24 identifiable parameters of the automatic base set)
or from the declared noise (chi-square of the whitened residuals, noise floor
of the held-out error); each check says how.
"""

from __future__ import annotations

import json
import re
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy import stats

from bench.robot.a4 import a4_nominal
from bench.robot.compliance import A4_COMPLIANCE, CompliantJoint
from bench.robot.mjcf import site_positions_mujoco
from bench.static.campaign import StaticCampaignConfig, make_lab, run_static_campaign
from bench.static.experiments import DEFAULT_CMA_SHIFT, DEFAULT_LOAD, collect_run, thesis_runs
from bench.static.lab import LBF, StaticLab
from bench.static.synthetic import perturb
from calib.io import read_measurements, read_model
from calib.kinematics.chain import site_positions
from calib.static.identify import identify
from calib.static.noise import NoiseModel

IN = 0.0254
RUNS = ("I", "II", "III", "IV")
RUN_FILES = ("model.toml", "data.csv", "holdout.csv", "truth.json", "result.json")
TOP_FILES = (
    "summary.json",
    "summary.md",
    "table-2.2.txt",
    "residuals.png",
    "estimates-a1.png",
    "estimates-b2.png",
    "calibrated-run-I.xml",
)
SHIFT_IN = DEFAULT_CMA_SHIFT / IN
#: z of a single parameter that a correct identification exceeds with probability
#: 1 - Phi(4) * 2 = 6e-5: used for "within 4 standard errors"
Z_DELTA = 4.0


def _campaign(tmp_path_factory, name: str, **changes):
    config = StaticCampaignConfig(cases=(5,), **changes)
    out = tmp_path_factory.mktemp(name)
    summary = run_static_campaign(config, out).summary()
    return config, out, summary


@pytest.fixture(scope="module")
def geometry(tmp_path_factory):
    return _campaign(tmp_path_factory, "geometry", scenario="geometry")


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    return _campaign(tmp_path_factory, "full")


def _json(path: Path) -> dict:
    return json.loads(path.read_text())


# -- geometry scenario: files ------------------------------------------------------------------


def test_geometry_campaign_writes_the_folder_layout(geometry):
    _, out, _ = geometry
    for run in RUNS:
        for f in RUN_FILES:
            assert (out / f"run-{run}" / f).is_file(), f"run-{run}/{f}"
    for f in TOP_FILES:
        assert (out / f).is_file(), f
    for png in ("residuals.png", "estimates-a1.png", "estimates-b2.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "table-2.2.txt").read_text().startswith("Run I, case 5")
    md = (out / "summary.md").read_text()
    for heading in ("## Preliminary runs", "## Runs", "## Changes between runs", "## Correction"):
        assert heading in md
    assert _json(out / "summary.json") == json.loads(json.dumps(geometry[2]))


def test_result_json_follows_the_calbench_result_contract(geometry):
    _, out, _ = geometry
    names = list(a4_nominal().parameter_names)
    for run in RUNS:
        rec = _json(out / f"run-{run}" / "result.json")
        assert rec["format"] == "calbench-result/1"
        assert rec["converged"] is True
        assert [p["name"] for p in rec["parameters"]] == names
        est = [p for p in rec["parameters"] if p["estimated"] and p["identifiable"]]
        assert len(est) == rec["rank"] == 24
        assert all(p["std"] is not None and p["std"] > 0 for p in est)
        assert rec["inputs"] == {
            "model": "model.toml",
            "data": "data.csv",
            "holdout": "holdout.csv",
        }


def test_result_json_is_reproduced_from_the_written_files(geometry):
    # what `calbench calibrate` would do with the folder: the files carry everything.
    # data.csv rounds positions to 1e-6 in against 1e-3 in noise: the estimates move
    # by about 1e-3 of their standard errors, so 0.05 std is a generous bound
    config, out, _ = geometry
    folder = out / "run-I"
    model = read_model(folder / "model.toml")
    data = read_measurements(folder / "data.csv", model)
    res = identify(model, data, noise=NoiseModel(position=config.cma_noise))
    rec = {p["name"]: p for p in _json(folder / "result.json")["parameters"]}
    f = model.unit_factors()
    for col, idx in enumerate(res.estimated):
        p = rec[model.parameters[idx].name]
        assert p["estimated"]
        if p["identifiable"]:
            got = res.model.vector()[idx] / f[idx]
            assert abs(got - p["estimate"]) < 0.05 * p["std"], p["name"]
            assert res.std[col] / f[idx] == pytest.approx(p["std"], rel=1e-3)


def test_calibrated_mjcf_has_the_run_I_kinematics(geometry):
    _, out, _ = geometry
    nominal = a4_nominal()
    rec = _json(out / "run-I" / "result.json")
    est = np.array([p["estimate"] for p in rec["parameters"]])
    model = nominal.with_vector(est * nominal.unit_factors())
    m = mujoco.MjModel.from_xml_path(str(out / "calibrated-run-I.xml"))
    V = np.array(
        [[-15972, 19028, 12500, -22222], [1000, -20000, 200000, 30000], [25000, 5000, 0, -4000]],
        dtype=float,
    )
    sites = ("ball1", "ball2", "ball3")
    p_mj = site_positions_mujoco(m, model.joint_values(V), sites)
    p_calib = np.stack([site_positions(model, V, s) for s in sites], axis=1)
    # the file is written in full precision: equal to rounding
    np.testing.assert_allclose(p_mj, p_calib, rtol=0, atol=1e-12)


def test_truth_json_has_every_parameter_the_seed_and_the_instruments(geometry):
    config, out, _ = geometry
    nominal = a4_nominal()
    f = nominal.unit_factors()
    cold = make_lab(config, np.random.default_rng(config.seed)).truth  # the same first draws
    cold_file = dict(zip(nominal.parameter_names, cold.vector() / f, strict=True))
    for spec in thesis_runs():
        t = _json(out / f"run-{spec.name}" / "truth.json")
        assert t["format"] == "calbench-truth/1"
        assert t["seed"] == config.seed and t["run"] == spec.name
        assert list(t["parameters"]) == list(nominal.parameter_names)
        assert len(t["parameters"]) == 38
        assert t["cold_parameters"] == pytest.approx(cold_file, rel=1e-14, abs=1e-14)
        # geometry scenario: the effective truth is the cold one seen from the moved CMA
        want = dict(cold_file)
        for i, name in enumerate(("a1", "b1", "c1")):
            want[name] -= spec.cma_shift[i] / IN
        assert t["parameters"] == pytest.approx(want, rel=1e-14, abs=1e-14)
        ins = t["instruments"]
        assert ins["cma"]["noise_per_axis_m"] == config.cma_noise
        np.testing.assert_allclose(ins["cma"]["zero_shift_m"], spec.cma_shift, rtol=0, atol=0)
        assert ins["servo"] is None and ins["warmup"] is None
        assert ins["compliance"] == [] and ins["gravity"] is False
        assert ins["load_N"] == (None if spec.load is None else [5 * LBF, 0.0, 0.0])
        assert t["scenario"] == "geometry"


# -- geometry scenario: validation -------------------------------------------------------------


def test_geometry_estimates_agree_with_the_expected_ones(geometry):
    # z = (estimate - noise-free estimate) / std, ~24 of them per run. With an honest
    # covariance each is N(0, 1): P(max |z| > 3.5) = 24 * 2 * Phi(-3.5) = 1.1 % per run
    # (Bonferroni), 4.5 % over the four runs at this one seed
    _, _, s = geometry
    for run in RUNS:
        assert s["runs"][run]["max_abs_z_vs_expected"] < 3.5, run


def test_geometry_chi_square_matches_the_declared_noise(geometry):
    # the declared noise is the CMA's exactly (nothing else in this scenario): SSQ / sigma^2
    # is chi-square with the fit's dof, flagged at 1e-3 (4e-3 over the four runs)
    _, _, s = geometry
    for run in RUNS:
        r = s["runs"][run]
        assert not r["flagged"], run
        lo, hi = stats.chi2.ppf([0.0005, 0.9995], r["dof"])
        assert lo < r["chi2"] < hi, run


def test_geometry_holdout_error_is_near_the_noise_floor(geometry):
    # the floor sqrt(3) sigma sqrt(p / m) is the expected RMS prediction error over the
    # calibration postures (mean leverage p / m); the held-out postures are uniform over the
    # joint ranges, partly outside the plan (waist beyond 125 deg + flip, elbow beyond
    # +/-125 deg, quill below 0.5 in), where leverage and so the error are larger; with 30
    # postures the RMS itself scatters by ~10 %
    _, _, s = geometry
    ratios = np.array(
        [s["runs"][r]["holdout_rms_after_in"] / s["runs"][r]["noise_floor_in"] for r in RUNS]
    )
    assert np.sum(ratios < 1.5) >= 3, ratios
    assert np.all(ratios < 2.0), ratios
    # the nominal model misses by tenths of an inch (thesis: sigma 0.29 in before)
    assert all(s["runs"][r]["holdout_rms_before_in"] > 0.1 for r in RUNS)


def test_geometry_run_changes(geometry):
    _, _, s = geometry
    ch = s["changes"]["I->II"]
    assert set(ch["significant"]) == {"a1", "b1", "c1"}
    for i, name in enumerate(("a1", "b1", "c1")):
        p = ch["parameters"][name]
        # moving the CMA zero by +shift moves the base by -shift in its frame
        assert abs(p["delta"] + SHIFT_IN[i]) < Z_DELTA * p["std"], name
        # noise-free data see the shift exactly
        assert p["expected_delta"] == pytest.approx(-SHIFT_IN[i], abs=1e-6)
    # no warm-up, no compliance in this scenario: nothing else moves
    assert s["changes"]["II->III"]["significant"] == []
    assert s["changes"]["II->IV"]["significant"] == []


def test_geometry_correction_improves_accuracy_fifty_fold(geometry):
    _, _, s = geometry
    c = s["correction"]
    assert c["improvement"] >= 50
    assert c["rms_after_in"] < 0.005 < 0.1 < c["rms_before_in"]


# -- chi-square flagging of an effect the model cannot absorb --------------------------------------


def test_chi_square_flags_windup_under_load_and_not_without_it():
    # windup of the three drives under a 5 lb load: a posture-dependent joint offset that
    # no constant kinematic parameter absorbs; without the load (gravity off) the robot
    # is rigid and the residuals are the declared CMA noise
    nominal = a4_nominal()
    rng = np.random.default_rng(31)
    truth = perturb(nominal, rng)
    lab = StaticLab(
        truth,
        nominal,
        servo=None,
        warmup=None,
        gravity=False,
        compliance=(
            CompliantJoint(1, "hinge", "z", 8e4),
            CompliantJoint(2, "hinge", "z", 4e4),
            CompliantJoint(4, "hinge", "z", 1.5e4),
        ),
    )
    runs = {spec.name: spec for spec in thesis_runs()}
    assert runs["IV"].load is DEFAULT_LOAD
    noise = NoiseModel(position=lab.cma.noise)
    checks = {}
    for name in ("II", "IV"):
        run = collect_run(lab, runs[name], rng)
        res = identify(nominal, run.data, noise=noise)
        assert res.converged
        checks[name] = res.noise_check
    assert checks["IV"].p_value < 1e-3, checks["IV"]
    assert checks["II"].p_value > 1e-3, checks["II"]


# -- full scenario -------------------------------------------------------------------------------


def test_full_campaign_cma_shift_changes_only_the_base_position(full):
    _, _, s = full
    ch = s["changes"]["I->II"]
    # everything outside {a1, b1, c1} below the Bonferroni threshold
    assert set(ch["significant"]) == {"a1", "b1", "c1"}
    for i, name in enumerate(("a1", "b1", "c1")):
        p = ch["parameters"][name]
        assert abs(p["delta"] + SHIFT_IN[i]) < Z_DELTA * p["std"], name


def test_full_campaign_warmup_moves_theta01_by_the_expected_drift(full):
    _, _, s = full
    ch = s["changes"]["II->III"]
    # the rigid fits' standard errors carry their model error (the one A4's gravity sag,
    # chi2/dof ~ 30), so the drift is measured at z ~ 2 and no longer passes the Bonferroni
    # threshold; it still agrees with the expected change
    p = ch["parameters"]["theta01"]
    assert p["z"] > 1
    assert abs(p["delta"] - p["expected_delta"]) < Z_DELTA * p["std"]
    # the expected change is the full zero drift of joint 1 (5e-4 rad when warm)
    assert p["expected_delta"] == pytest.approx(np.degrees(5e-4), rel=0.02)


def test_full_campaign_compliance_fits_resolve_the_warmup_and_the_cma_shift(full):
    # the compliance fits fit to the noise, so their standard errors are the noise's and
    # not the sag's: the same changes, on these fits, are measured far above the threshold
    _, _, s = full
    comp = s["changes_compliance"]
    assert list(comp) == list(s["changes"])
    # warm-up II->III: joint 1's zero drifts by the lab's full 5e-4 rad (cold-zeroed run II,
    # warm run III); it is resolvable (expected change many standard errors above the
    # threshold), found significant, and agrees with the expected change
    ch = comp["II->III"]
    assert ch["not_compared"] == []
    p = ch["parameters"]["theta01"]
    assert p["expected_delta"] == pytest.approx(np.degrees(5e-4), rel=0.02)
    assert abs(p["expected_delta"]) / p["std"] > ch["threshold_z"] + Z_DELTA
    assert "theta01" in ch["significant"]
    assert abs(p["delta"] - p["expected_delta"]) < Z_DELTA * p["std"]
    # CMA zero shift I->II: it moves the base position a1 b1 c1 and nothing else; each of
    # the three shifts is larger than the threshold in standard errors, so exactly those
    # three are significant, each agreeing with the shift
    ch = comp["I->II"]
    assert ch["not_compared"] == []
    assert set(ch["significant"]) == {"a1", "b1", "c1"}
    for i, name in enumerate(("a1", "b1", "c1")):
        p = ch["parameters"][name]
        assert abs(SHIFT_IN[i]) / p["std"] > ch["threshold_z"], name
        assert abs(p["delta"] + SHIFT_IN[i]) < Z_DELTA * p["std"], name
    # run IV's horizontal load makes compliance terms identifiable that gravity alone does
    # not (torque about the vertical drive axes: the windup): those pairs compare the
    # common parameters and name the others
    for key in ("II->IV", "III->IV"):
        skipped = comp[key]["not_compared"]
        assert {"C_alpha1", "C_alpha2", "C_alpha4"} <= set(skipped), key
        assert all(n.startswith("C_") for n in skipped), key
        assert not set(skipped) & set(comp[key]["parameters"]), key


def test_full_campaign_load_pushes_the_base_along_x(full):
    _, _, s = full
    ch = s["changes"]["II->IV"]
    assert "a1" in ch["significant"]
    p = ch["parameters"]["a1"]
    assert p["delta"] > 0 and p["expected_delta"] > 0
    # 5 lb over the pedestal's 2e5 N/m is 0.0044 in; the rest of the chain adds to it
    assert abs(p["delta"] - p["expected_delta"]) < Z_DELTA * p["std"]


def test_full_campaign_chi_square_flags_the_rigid_fits_not_the_compliance_fits(full):
    # declared noise: CMA plus servo holding jitter, whitened per posture. The one A4 sags
    # 0.1-0.25 in under gravity (docs/a4-model.md), which the rigid model cannot absorb (the
    # thesis' own run I left sigma_r = 0.031 in, ~15x its repeatability); with the lab's
    # compliance terms every run fits to its noise
    _, _, s = full
    for run in ("I", "II", "III", "IV"):
        r = s["runs"][run]
        assert r["flagged"] and r["p_value"] < 1e-3, run
        c = r["compliance"]
        assert c["p_value"] > 1e-3, run
        assert c["holdout_rms_after_in"] < 2.5 * c["noise_floor_in"], run


def test_full_campaign_correction_reaches_the_calibrated_accuracy(full):
    # the correction runs on run I's (rigid) model: its error on 30 new targets is that
    # model's held-out error (the sag it cannot represent), and ten times better than nominal
    _, _, s = full
    c = s["correction"]
    assert c["improvement"] == pytest.approx(c["rms_before_in"] / c["rms_after_in"])
    assert c["improvement"] >= 10
    assert c["rms_after_in"] == pytest.approx(s["runs"]["I"]["holdout_rms_after_in"], rel=0.25)


def test_full_campaign_truth_records_the_physics(full):
    config, out, _ = full
    iv = _json(out / "run-IV" / "truth.json")["instruments"]
    assert iv["servo"]["approach"] == "one-way"
    assert iv["gravity"] is True
    assert len(iv["compliance"]) == len(A4_COMPLIANCE)
    assert [c["parameter"] for c in iv["compliance"]] == [c.parameter for c in A4_COMPLIANCE]
    assert [c["parameter"] for c in iv["compliance"]][:2] == ["a1", "b1"]
    assert iv["load_N"] == [5 * LBF, 0.0, 0.0]
    iii = _json(out / "run-III" / "truth.json")["instruments"]["warmup"]
    assert iii["t_zero_s"] == 0.0 and iii["t_meas_s"] == 6 * 3600.0
    assert _json(out / "run-III" / "truth.json")["seed"] == config.seed


# -- reproducibility -----------------------------------------------------------------------------


def test_campaign_data_files_are_byte_identical_for_the_same_seed(full, tmp_path_factory):
    config, out, _ = full
    again = tmp_path_factory.mktemp("full-again")
    run_static_campaign(config, again)
    other = tmp_path_factory.mktemp("full-other-seed")
    run_static_campaign(replace(config, seed=config.seed + 1), other)
    for run in ("I", "IV"):
        for f in ("data.csv", "holdout.csv"):
            a = (out / f"run-{run}" / f).read_bytes()
            assert (again / f"run-{run}" / f).read_bytes() == a, f"run-{run}/{f}"
            assert (other / f"run-{run}" / f).read_bytes() != a, f"run-{run}/{f}"


# -- honesty of the declared noise and the covariance over many labs -----------------------------


def _geometry_calibration_p_values(n_labs: int, seed0: int):
    """p-values of the chi-square noise check and of the Mahalanobis distance of the
    estimates from the noise-free ones, for runs I-IV of ``n_labs`` geometry labs."""
    config = StaticCampaignConfig(scenario="geometry")
    p_chi2, p_est = [], []
    for i in range(n_labs):
        rng = np.random.default_rng(seed0 + i)
        lab = make_lab(config, rng)
        noise = NoiseModel(position=lab.cma.noise)
        for spec in thesis_runs():
            run = collect_run(lab, spec, rng, n_holdout=1)
            res = identify(lab.controller, run.data, noise=noise)
            exp = identify(lab.controller, run.data_exact, params=res.estimated, noise=noise)
            assert res.converged and res.identifiability.identifiable.all()
            est = list(res.estimated)
            d = (res.model.vector() - exp.model.vector())[est]
            # (d' C^-1 d) / p with C scaled by the fit's own s^2: F(p, dof)
            m2 = d @ np.linalg.solve(res.covariance, d)
            p, dof = len(est), res.statistics.dof
            p_est.append(stats.f.sf(m2 / p, p, dof))
            p_chi2.append(res.noise_check.p_value)
    return np.array(p_chi2), np.array(p_est)


@pytest.mark.parametrize(
    "n_labs", [20, pytest.param(60, marks=pytest.mark.slow)], ids=["20-labs", "60-labs"]
)
def test_geometry_noise_check_and_covariance_are_honest_over_labs(n_labs):
    # in the geometry scenario the declared noise is exactly the CMA's: the chi-square
    # p-values and the p-values of the estimates' Mahalanobis distance from the noise-free
    # estimates are uniform; Kolmogorov-Smirnov at 1e-3 each (independent labs and runs)
    p_chi2, p_est = _geometry_calibration_p_values(n_labs, 2000)
    assert stats.kstest(p_chi2, "uniform").pvalue > 1e-3
    assert stats.kstest(p_est, "uniform").pvalue > 1e-3


# -- the typed result and the folder it writes --------------------------------------------------


def test_typed_result_is_what_the_folder_records_and_reads_back_exactly(tmp_path):
    from bench.static.records import load_static_campaign

    config = StaticCampaignConfig(scenario="geometry", cases=())
    res = run_static_campaign(config, tmp_path)
    assert json.loads(json.dumps(res.summary())) == _json(tmp_path / "summary.json")
    assert res.markdown() == (tmp_path / "summary.md").read_text()
    assert res.table_2_2() == (tmp_path / "table-2.2.txt").read_text()
    assert list(res.runs) == list(RUNS) and res.final is res.runs["I"].result
    for name, run in res.runs.items():
        saved = _json(tmp_path / f"run-{name}" / "result.json")
        assert json.loads(json.dumps(run.record)) == saved, name
        assert set(run.cases) == {"auto"} and run.cases["auto"] is run.result
    assert [c.key for c in res.comparisons] == ["I->II", "II->III", "II->IV", "III->IV"]
    assert res.changes["I->II"].change.significant == tuple(
        res.summary()["changes"]["I->II"]["significant"]
    )
    # read back without identifying again: run I's model from result.json's estimates,
    # to one unit in the last place (exactly where a number in file units maps back)
    saved = load_static_campaign(tmp_path)
    assert np.allclose(saved.final_model.vector(), res.final.model.vector(), rtol=3e-16, atol=0)
    assert saved.summary() == _json(tmp_path / "summary.json")
    assert saved.final_record == _json(tmp_path / "run-I" / "result.json")
    assert saved.markdown() == res.markdown() and saved.table_2_2() == res.table_2_2()
    # the truth from truth.json's file units: to a few units in the last place
    assert np.allclose(saved.truth.vector(), res.truth.vector(), rtol=1e-14, atol=1e-300)

    def si(m):
        return {p.name: float(x) for p, x in zip(m.parameters, m.vector(), strict=True)}

    exact = load_static_campaign(tmp_path, truth_si=si(res.truth), final_si=si(res.final.model))
    assert np.array_equal(exact.truth.vector(), res.truth.vector())
    assert np.array_equal(exact.final_model.vector(), res.final.model.vector())
    assert load_static_campaign(tmp_path / "nothing") is None


def _readme_static_block() -> list[str]:
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    start = text.index("What the static campaign prints:\n\n```\n") + len(
        "What the static campaign prints:\n\n```\n"
    )
    return [line for line in text[start : text.index("```\n", start)].splitlines() if line]


def test_readme_static_figures_are_the_default_campaigns_output(tmp_path):
    # the README states what `calbench static` prints for the default seed: each of its
    # lines must be a line of the campaign's own rendering, so the figures cannot go stale
    printed = run_static_campaign(StaticCampaignConfig(), tmp_path).markdown().splitlines()
    readme = _readme_static_block()
    assert len(readme) >= 12
    missing = [line for line in readme if line not in printed]
    assert missing == []


# -- one meaning per label; truth markers; the residuals of Figures 2.10-2.11 -----------------


@pytest.fixture(scope="module")
def captured(tmp_path_factory):
    """A geometry campaign whose estimate-figure records are kept (what was drawn)."""
    from bench.report import figures

    drawn: dict[str, dict] = {}
    real = figures.plot_estimate_record

    def keep(record, name, path):
        drawn[name] = json.loads(json.dumps(record))
        return real(record, name, path)

    out = tmp_path_factory.mktemp("captured")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(figures, "plot_estimate_record", keep)
        result = run_static_campaign(StaticCampaignConfig(cases=(5,), scenario="geometry"), out)
    return out, result, drawn


def test_estimate_figures_mark_each_runs_truth_and_no_bar_without_a_std(captured):
    out, result, drawn = captured
    assert set(drawn) == {"a1", "b2"}
    for name, rec in drawn.items():
        assert rec["unit"] == "in"
        for run in RUNS:
            truth = _json(out / f"run-{run}" / "truth.json")["parameters"][name]
            assert rec["runs"][run]["truth"] == truth  # the run's effective truth, file unit
            r = result.runs[run]
            for sel, c in rec["runs"][run]["cases"].items():
                fit = r.cases[sel]
                col = fit.estimated_names.index(name)
                identifiable = bool(fit.identifiability.identifiable[col])
                assert (c["std"] is not None) == (identifiable and np.isfinite(fit.std[col]))
                assert c["converged"] == fit.converged


def test_heldout_labels_go_with_their_numbers(captured, tmp_path, capsys):
    from bench.cli.main import main
    from bench.labels import HELDOUT_EXACT, HELDOUT_READINGS
    from calib.static.results import position_errors

    out, result, _ = captured
    run = result.runs["I"]
    L = result.nominal.length_factor

    def rms(model, data):
        return float(np.sqrt(np.mean(position_errors(model, data) ** 2))) / L

    exact, readings = (
        rms(run.result.model, run.run.holdout_exact),
        rms(run.result.model, run.run.holdout),
    )
    assert abs(exact - readings) > 1e-4  # two quantities, far apart at the printed digits
    # summary.md: the "vs exact" column holds the error against the exact positions
    md = (out / "summary.md").read_text().splitlines()
    header = next(line for line in md if line.startswith("| run |"))
    cols = [c.strip() for c in header.strip("|").split("|")]
    col = cols.index(f"{HELDOUT_EXACT}, before -> after [in]")
    row = next(line for line in md if line.startswith("| I |"))
    after = float([c.strip() for c in row.strip("|").split("|")][col].split("->")[1])
    assert after == pytest.approx(exact, abs=5e-6) and after != pytest.approx(readings, abs=5e-6)
    assert HELDOUT_READINGS not in "\n".join(md)
    # result.json and `calbench calibrate --holdout`: against the readings
    rec = _json(out / "run-I" / "result.json")["holdout"]
    assert rec["rms_after"] == pytest.approx(readings, rel=1e-12)  # file unit, in
    folder = out / "run-I"
    argv = ["calibrate", str(folder / "model.toml"), str(folder / "data.csv"), "--holdout"]
    argv += [str(folder / "holdout.csv"), "--out", str(tmp_path / "r.json")]
    argv += ["--sigma-position", str(result.noise.position)]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    m = re.search(rf"{HELDOUT_READINGS} \(\d+ points from .*\): RMS (\S+) -> (\S+) in", printed)
    assert m, printed
    assert HELDOUT_EXACT not in printed
    own = _json(tmp_path / "r.json")["holdout"]
    assert float(m[2]) == pytest.approx(own["rms_after"], rel=1e-5)
    assert float(m[2]) == pytest.approx(readings, rel=0.05)  # the same fit up to data.csv's digits
    assert abs(float(m[2]) - exact) > 1e-4


def test_campaign_measures_run_I_residuals_of_three_fits(full, captured):
    from bench.static.residual_shape import residual_shape

    _, result, _ = captured
    s = result.summary()["residuals"]
    assert list(s) == ["case 5", "case 5 + axis tilts", "automatic base set"]
    assert s["case 5"] == residual_shape(result.thesis_case).to_json()
    md = result.markdown()
    for name, r in s.items():
        assert f"| {name} | {r['sigma_r']:.5f} | {100 * r['within_2_sigma']:.1f} % | " in md
    # the full lab (seed 20261212): case 5 lobed by the unestimated tilts, the others not
    _, out, summary = full
    f = summary["residuals"]
    p, n = 0.9545, f["case 5"]["n"]
    low = p - 3 * np.sqrt(p * (1 - p) / n)
    assert f["case 5"]["modes"] >= 2 and f["case 5"]["within_2_sigma"] < low
    assert f["case 5"]["z_over_xy"] > 3
    for name in ("case 5 + axis tilts", "automatic base set"):
        assert f[name]["modes"] == 1 and f[name]["z_over_xy"] < 1.5
    assert f["automatic base set"]["within_2_sigma"] >= low
    assert (out / "residuals-fits.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_estimate_figure_has_no_bar_for_an_unidentifiable_estimate(tmp_path, monkeypatch):
    # c2 and c3 shift along parallel vertical axes: estimated together, neither is identifiable
    from bench.report import figures
    from bench.static.plans import thesis_plan
    from bench.static.synthetic import measure_sites, readings_for_postures

    rng = np.random.default_rng(4)
    nominal = a4_nominal()
    truth = perturb(nominal, rng)
    data = measure_sites(truth, readings_for_postures(truth, thesis_plan()), rng, noise=1e-3 * IN)
    fit = identify(nominal, data, params="a1,b1,c1,c2,c3,b2,theta01,theta02,theta03,theta04")
    col = fit.estimated_names.index("c2")
    assert not fit.identifiability.identifiable[col]
    drawn = {}
    monkeypatch.setattr(figures, "plot_estimate_record", lambda rec, n, p: drawn.setdefault(n, rec))
    truth_c2 = truth.vector()[nominal.parameter("c2").index] / IN
    for name in ("c2", "b2"):
        figures.plot_estimates({"I": {"sel": fit}}, name, tmp_path / "e.png", "in", {"I": truth_c2})
    assert drawn["c2"]["runs"]["I"]["cases"]["sel"]["std"] is None
    assert drawn["c2"]["runs"]["I"]["truth"] == truth_c2
    assert drawn["b2"]["runs"]["I"]["cases"]["sel"]["std"] > 0
