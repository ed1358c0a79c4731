"""The end-to-end run and its HTML report, opened in a real headless browser."""

from __future__ import annotations

import functools
import json
import os
import re
import shutil
import subprocess
import warnings
from pathlib import Path

import numpy as np
import pytest
from test_report_text import check_claims, check_numbers, markdown_numbers, unquoted_numbers

import bench.pipeline
from bench.cli.main import main
from bench.pipeline import run_all
from bench.vibration.experiments import MODAL_FORMAT
from bench.vibration.shaker_test import Excitation

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
QUICK = Excitation(period_s=2.0, n_periods=2, n_realizations=2)
FLOAT = r"[-+]?\d+(?:\.\d+)?"


#: what the quick run said on its progress printer
PROGRESS: list[str] = []


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    s = run_all(
        out / "run",
        seed=3,
        exc=QUICK,
        postures=(5, 17, 29),
        history=out / "history.sqlite",
        progress=PROGRESS.append,
    ).to_json()
    return out / "run", s


def test_run_reports_the_cpu_time_of_each_stage(quick_run):
    """timing.json and the progress printer: every stage with its CPU, rollout and wall time."""
    out, _ = quick_run
    t = json.loads((out / "timing.json").read_text())
    names = [s["name"] for s in t["stages"]]
    assert names == [
        "static campaign",
        "vibration, 3 postures",
        "vibration, compliance only in a2, b2, c2",
        "decomposition",
        "spectra figures",
        "modal test",
        "history store",
        "tables, summary and report",
    ]
    # the static lab's MuJoCo is no rollout (numba's first compile of the anti-alias FIR may
    # fall in a vibration stage of a fresh checkout, so no share of the stage is asserted)
    simulated = ("vibration, 3 postures", "vibration, compliance only in a2, b2, c2", "modal test")
    for s in t["stages"]:
        assert 0 <= s["rollout_cpu_s"] <= s["cpu_s"] and s["wall_s"] > 0
        assert (s["rollout_cpu_s"] > 0) == (s["name"] in simulated), s
    assert t["rollout_cpu_s"] == pytest.approx(sum(s["rollout_cpu_s"] for s in t["stages"]))
    assert sum(s["cpu_s"] for s in t["stages"]) <= t["cpu_s"]
    assert sum(s["wall_s"] for s in t["stages"]) <= t["total_s"]
    # each stage's line on the progress printer, in order, with the numbers of timing.json
    lines = [m for m in PROGRESS if " s CPU" in m]
    expected = [
        f"{s['name']}: {s['cpu_s']:.1f} s CPU"
        + (f" (of which MuJoCo rollout {s['rollout_cpu_s']:.1f} s)" if s["rollout_cpu_s"] else "")
        + f", {s['wall_s']:.1f} s wall"
        for s in t["stages"]
    ]
    assert lines[:-1] == expected
    assert lines[-1] == (
        f"total: {t['cpu_s']:.1f} s CPU (of which MuJoCo rollout {t['rollout_cpu_s']:.1f} s), "
        f"{t['total_s']:.1f} s wall"
    )


def test_run_writes_report_summary_tables_and_history(quick_run):
    out, _ = quick_run
    assert (out / "report.html").stat().st_size > 50_000  # figures are embedded
    saved = json.loads((out / "summary.json").read_text())
    assert saved["format"] == "calbench-run/1" and saved["seed"] == 3
    assert set(saved["static"]) == {"I", "II", "III", "IV"}
    assert {"a1", "b1", "c1"} <= set(saved["static_changes"]["I->II"])
    assert saved["history"]["sessions"] == 1
    assert (out / "static-estimates.csv").read_text().startswith("name,number,unit")
    assert (out / "parameter-spectra.csv").exists()
    html = (out / "report.html").read_text()
    assert "data:image/png;base64," in html and "<img" in html
    assert "Table 3.1" in html


def test_run_resumes_from_saved_data(quick_run, tmp_path):
    out, s = quick_run
    first = json.loads((out / "timing.json").read_text())["total_s"]
    assert "wall_time_s" not in s  # run metadata is kept out of summary.json
    r = run_all(out, seed=3, exc=QUICK, postures=(5, 17, 29), resume=True)
    again = r.to_json()
    assert again["decomposition"]["explained_median"] == s["decomposition"]["explained_median"]
    assert r.wall_time_s < first
    assert json.loads((out / "timing.json").read_text())["total_s"] == r.wall_time_s


@pytest.mark.skipif(
    CHROMIUM is None,
    reason="Chromium is not installed (Debian package 'chromium'; .ci/run installs it)",
)
def test_report_opens_in_headless_chromium_without_broken_images_or_errors(quick_run, tmp_path):
    out, _ = quick_run
    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / 'profile'}",
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=10000",
        "--dump-dom",
        (out / "report.html").resolve().as_uri(),
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert 'data-images="ok"' in proc.stdout
    console = [ln for ln in proc.stderr.splitlines() if "CONSOLE" in ln]
    assert console == []
    # the page as the browser built it: every quoted number is summary.json's value, no
    # other number, no None, no raw Markdown; each verdict follows its numbers
    s = json.loads((out / "summary.json").read_text())
    page = check_numbers(proc.stdout, s, out)
    check_claims("".join(page.full), s)


def _wear_flags(tmp_path, sc):
    from bench.vibration.wear import run_wear_scenario

    r = run_wear_scenario(tmp_path / "wear.sqlite", seed=7, sc=sc)
    assert r.sessions == sc.months and r.baseline == sc.baseline_months
    return {(f.taken_at.month, f.parameter) for f in r.flags}


def test_wear_healthy_month_outside_the_baseline_raises_no_flag_and_wear_does(tmp_path):
    # months 1-2 (calendar, 1-based) are the baseline and are not tested; month 3 is healthy
    # and tested; month 4 is the first degraded one (onset 3, 0-based)
    from bench.vibration.wear import WearScenario

    sc = WearScenario(months=4, onset=3, baseline=2)
    flagged = _wear_flags(tmp_path, sc)
    assert not {m for m, _ in flagged} & {3}  # the healthy tested month: no false alarm
    assert ("a2", 4) in {(n, m) for m, n in flagged}  # the degradation, at once
    assert {name for _, name in flagged} <= {"a2", "b2"}


@pytest.mark.slow
def test_wear_scenario_flags_the_radial_parameters_early_and_nothing_else(tmp_path):
    # the default scenario (8 months, wear from month 5) with a baseline of months 1-2:
    # months 3 and 4 are healthy and tested, months 5-8 degraded
    from bench.vibration.wear import WearScenario, run_wear_scenario

    sc = WearScenario(baseline=2)
    r = run_wear_scenario(tmp_path / "wear.sqlite", seed=7, sc=sc)
    flags = [(f.taken_at.month, f.parameter, f.freq_hz) for f in r.flags]
    flagged = {(m, name) for m, name, _ in flags}
    onset_month = sc.onset + 1  # 1-based calendar month of the first degraded session
    tested_healthy = set(range(sc.baseline_months + 1, onset_month))
    assert tested_healthy == {3, 4}
    assert not {m for m, _ in flagged} & tested_healthy  # no false alarm in healthy months
    assert any(name == "a2" and m <= onset_month + 1 for m, name in flagged)  # early
    # the radial parameters first; the thrust direction c2 never on its own: only where the
    # bearing's softened mode has moved (the one A4's first mode couples weakly into c2),
    # beside an a2/b2 flag of the same month within 1 Hz
    first = min(m for m, _ in flagged)
    assert {name for m, name in flagged if m == first} <= {"a2", "b2"}
    radial = [(m, f) for m, name, f in flags if name in ("a2", "b2")]
    for m, name, f in flags:
        if name not in ("a2", "b2"):
            assert any(mo == m and abs(fr - f) <= 1.0 for mo, fr in radial), (m, name, f)


def test_decomposition_against_the_true_parameter_vibrations(quick_run):
    _, s = quick_run
    d = s["decomposition"]
    exact = d["selected_only"]["agreement_where_coherence_above_0.9"]
    # three postures only (6 degrees of freedom per line): the statistical claim is checked
    # with all twelve in the slow test below; here the two cases must be told apart
    biased = d["bias_where_compliance_is_elsewhere_too"]
    assert exact["b2"]["z_rms"] < biased["b2"]["z_rms"]
    assert d["explained_median"] < d["selected_only"]["explained_median"]
    # theta01 added: the analysis of the selection is reported before the solve; its rank
    # and condition number are those of the coherence-weighted, column-scaled Jacobian,
    # computed here independently. Postures 5, 17, 29 differ only in theta1: the end
    # effector is then fixed in link 1's frame, where a base rotation (theta01) moves it
    # along a constant horizontal direction, a combination of a2 and b2: rank 3, not 4
    out, _ = quick_run
    rc = d["redundant_case"]
    assert rc["parameters"] == ["a2", "b2", "c2", "theta01"]
    s = _weighted_singular_values(out, (5, 17, 29), rc["parameters"])
    rank = int(np.sum(s > 1e-8 * s[0]))
    assert rank == 3 and rc["rank"] == rank, s
    assert rc["condition_number"] == pytest.approx(s[0] / s[rank - 1], rel=1e-9)


def _weighted_singular_values(out, postures, names):
    """Singular values of ``sqrt(w) X D^-1`` from the run's files and the kinematics.

    ``X``: end-effector origin Jacobian of the static estimates (static-estimates.csv on
    the run-I model) at each vibration posture; ``w``: mean coherence of each row over the
    analysed lines (the saved FRF files).
    """
    import csv
    from dataclasses import replace

    from bench.robot.a4 import a4_posture_plan
    from calib.io import read_model
    from calib.kinematics.jacobian import site_jacobian
    from calib.kinematics.model import Site

    model = read_model(out / "static" / "run-I" / "model.toml")
    v, f = model.vector(), model.unit_factors()
    with open(out / "static-estimates.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            i = model.parameter(row["name"]).index
            v[i] = float(row["estimate"]) * f[i]
    model = model.with_vector(v)
    model = replace(model, sites=(*model.sites, Site("ee0", model.n_joints + 1, np.zeros(3))))
    X, w = [], []
    for k in postures:
        V = model.readings_for(a4_posture_plan()[k - 1][None])
        X.append(site_jacobian(model, V, "ee0", params=names)[0])
        z = np.load(out / "vibration" / f"posture-{k:02d}.npz")
        w.append(np.clip(z["coherence"][:, z["lines"]], 0, 1).mean(axis=1))
    Xw = np.vstack(X) * np.sqrt(np.concatenate(w))[:, None]
    return np.linalg.svd(Xw / np.linalg.norm(Xw, axis=0), compute_uv=False)


@pytest.mark.slow
def test_decomposition_standard_errors_are_honest_and_the_bias_is_named(tmp_path):
    from bench.cli.main import main

    assert main(["run", "--out", str(tmp_path / "run"), "--seed", "11", "--quiet"]) == 0
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    d = s["decomposition"]

    def within(v, field="z_rms"):
        lo, hi = v["z_rms_honest_range"]
        return lo < v[field] < hi

    # compliance only in a2 b2 c2, joints on brakes: standard errors from the FRFs'
    # noise; a2 and c2 within the range of a correct estimator (12 postures, about 180
    # lines). b2 carries the brakes' give (theta01, theta02 are not in the selection)
    exact = d["selected_only"]["agreement_where_coherence_above_0.9"]
    for name in ("a2", "c2"):
        assert exact[name]["z_lines"] >= 50 and within(exact[name]), (name, exact[name])
    # every compliance selected: against the estimator's expectation (the decomposition
    # of the exact FRFs) every identifiable parameter and combination is within its range;
    # against the matrix-weighted truth the Jacobian's bias shows (docs/decomposition.md)
    c = d["complete"]
    entries = list(c["identifiable"].values()) + c["combinations"]
    assert len(c["identifiable"]) >= 5 and c["groups"]
    for v in entries:
        assert v["z_lines"] >= 50 and within(v, "z_rms_vs_expectation"), v
    assert max(v["z_rms_vs_truth"] for v in entries) > max(
        v["z_rms_honest_range"][1] for v in entries
    )
    assert all(v["bias_relative_median"] < 0.1 for v in entries)
    # the lab's check: with its own static model the same estimator recovers the truth
    # within its standard errors; what run I's fit adds is that fit's error
    lab = d["complete_true_static"]
    for v in list(lab["identifiable"].values()) + lab["combinations"]:
        assert within(v, "z_rms_vs_truth"), v
    assert lab["z_rms_vs_truth_range"][1] < c["z_rms_vs_truth_range"][1]
    biased = d["bias_where_compliance_is_elsewhere_too"]
    assert max(v["z_rms"] for v in biased.values()) > 2.0


def test_report_and_summary_md_quote_only_the_numbers_of_summary_json(quick_run):
    # the written files, without a browser (the Chromium test reads the built page)
    out, _ = quick_run
    s = json.loads((out / "summary.json").read_text())
    page = check_numbers((out / "report.html").read_text(), s, out)
    text = "".join(page.full)
    check_claims(text, s)
    md = (out / "summary.md").read_text()
    assert "None" not in md and "nan" not in md.split()
    check_claims(md, s)
    # summary.md says what the page says: the same numbers
    assert markdown_numbers(md) == sorted(unquoted_numbers(text))
    # Table 2.1's cases, non-convergence included, and damping in the modal table
    assert set(s["static_cases"]["I"]) == {"auto"} | {f"case {c}" for c in range(1, 10)}
    assert "Table 2.1" in text and "identified damping [%]" in text
    for name in ("a1", "b2"):
        runs = s["static_estimates"][name]["runs"]
        assert set(runs) == {"I", "II", "III", "IV"}
        truth = json.loads((out / "static" / "run-II" / "truth.json").read_text())
        assert runs["II"]["truth"] == truth["parameters"][name]
        assert (out / f"estimates-{name}.png").stat().st_size > 10_000


def test_rms_z_ranges_are_those_of_an_honest_estimator(quick_run):
    # the range the report judges rms |z| against, checked here independently: per line
    # |z|^2 is F(2, 2 nu) with nu the degrees of freedom of that line's standard error
    # (from the FRFs' noise: two realizations give one per posture), so the range lies
    # between the ranges of all lines at the smallest and at the largest nu; it is
    # undefined (None) when a line has nu <= 2 (F(2, 4) or heavier has no variance)
    from calib.vibration.noise import z_rms_range

    _, s = quick_run
    d = s["decomposition"]
    assert d["rows_per_line"] == 9  # three postures, three rows each
    for key in ("bias_where_compliance_is_elsewhere_too", "selected_only"):
        agree = d[key] if key.startswith("bias") else d[key]["agreement_where_coherence_above_0.9"]
        for v in agree.values():
            assert v["z_rms"] is not None
            nu_min, nu_max, n = v["z_dof_min"], v["z_dof_max"], v["z_lines"]
            assert 1.0 <= nu_min <= nu_max <= 2 * 3  # one or two per posture, 3 postures
            if nu_min <= 2:
                assert v["z_rms_honest_range"] is None
                continue
            lo, hi = v["z_rms_honest_range"]
            # (the range itself: Monte Carlo in tests/test_vibration_decomposition.py)
            at_max = z_rms_range(np.full(n, nu_max), d["z_alpha"])[1]
            at_min = z_rms_range(np.full(n, nu_min), d["z_alpha"])[1]
            assert at_max * (1 - 1e-12) <= hi <= at_min * (1 + 1e-12)
            assert lo < 1 < hi


def test_every_file_of_the_run_has_the_usual_mode(quick_run):
    out, _ = quick_run
    umask = os.umask(0)
    os.umask(umask)
    files = [p for p in out.rglob("*") if p.is_file()]
    assert any(p.name == "calibrated-run-I.xml" for p in files) and len(files) > 30
    modes = {p.relative_to(out).as_posix(): p.stat().st_mode & 0o777 for p in files}
    assert {k: m for k, m in modes.items() if m != 0o666 & ~umask} == {}


def test_modal_identification_of_the_run_raises_no_warning(quick_run):
    # the run's own modal FRFs identified again with every warning an error (a log of a
    # non-positive pole used to warn on every modal run)
    from bench.vibration.modal_test import identify_modes

    out, s = quick_run
    refs = [np.load(out / f"modal-frf-{o}.npz") for o in s["modal"]["orientations"]]
    lines = refs[0]["lines"]
    H = np.stack([z["H"][:, lines] for z in refs], axis=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit = identify_modes(refs[0]["freq_hz"][lines], H, max_order=s["modal"]["max_order"])
    np.testing.assert_allclose(
        np.sort(fit.model.frequencies_hz), sorted(s["modal"]["frequencies_hz"]), rtol=1e-9
    )


def test_run_command_keeps_the_history_store_inside_out(quick_run, capsys, monkeypatch):
    # without --history the store is DIR/history.sqlite, as --help says; nothing is
    # written beside DIR
    out, _ = quick_run
    before = sorted(p.name for p in out.parent.iterdir())
    monkeypatch.setattr(
        bench.pipeline,
        "run_all",
        functools.partial(bench.pipeline.run_all, exc=QUICK, postures=(5, 17, 29)),
    )
    assert main(["run", "--out", str(out), "--seed", "3", "--resume", "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[4].startswith(f"history: session 1 of 1 in {out / 'history.sqlite'};")
    assert (out / "history.sqlite").is_file()
    assert sorted(p.name for p in out.parent.iterdir()) == before
    assert main(["run", "--help"]) == 0
    assert "default DIR/history.sqlite" in re.sub(r"\s+", " ", capsys.readouterr().out)


def test_run_command_resumed_prints_the_readme_lines(quick_run, capsys, monkeypatch):
    # last in this file: it records a second session and rewrites the quick run's summary
    out, _ = quick_run
    history = out.parent / "history.sqlite"
    monkeypatch.setattr(
        bench.pipeline,
        "run_all",
        functools.partial(bench.pipeline.run_all, exc=QUICK, postures=(5, 17, 29)),
    )
    argv = [
        "run",
        "--out",
        str(out),
        "--seed",
        "3",
        "--resume",
        "--history",
        str(history),
        "--quiet",
    ]
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    s = json.loads((out / "summary.json").read_text())
    m = re.fullmatch(
        rf"static: held-out error vs exact {FLOAT} -> ({FLOAT}) in \(run I\), ({FLOAT}) in with "
        r"the compliance terms; changes: I->II .*",
        lines[0],
    )
    assert m, lines[0]
    run_i = json.loads((out / "static" / "summary.json").read_text())["runs"]["I"]
    assert m[1] == f"{run_i['holdout_rms_after_in']:.5f}"
    assert m[2] == f"{run_i['compliance']['holdout_rms_after_in']:.5f}"
    assert "I->II a1, b1, c1" in lines[0]
    assert lines[1].startswith("modes identified: ") and "(thesis: 9, 12, 15," in lines[1]
    assert lines[1].count(",") >= len(s["modal"]["matches"]) - 1
    assert re.fullmatch(
        r"decomposition a2 b2 c2: explains \d+ % of the end effector's vibration "
        r"\(compliance everywhere\), \d+ % when the compliance is exactly there",
        lines[2],
    )
    # Figure 3.13's figures as summary.json has them (postures 5, 17, 29: one elbow sign)
    (c,) = s["decomposition"]["figure_3_13"].values()
    assert lines[3] == (
        f"Figure 3.13, theta01 with a2 b2 c2: project postures condition number "
        f"{c['condition_number']:.3g}, a2 b2 explain R^2 {c['theta01_share_by_a2_b2']:.4f} "
        "of the theta01 column (exactly redundant)"
    )
    # the session of the fixture and this one: two in the store
    assert lines[4].startswith(f"history: session 2 of 2 in {history}; flags: ")
    assert re.fullmatch(rf"wrote {out}/report.html and summary.json \(\d+ s\)", lines[5])
    assert s["modal"]["format"] == MODAL_FORMAT and "error_percent" in s["modal"]["matches"][0]
    assert json.loads((out / "modal.json").read_text()) == s["modal"]


@pytest.mark.slow
def test_readme_main_job_lines_are_what_calbench_run_prints(tmp_path, capsys, monkeypatch):
    # the README quotes what `calbench run` prints on the embedded default: the same
    # lines, computed now (history path as the README's, relative to the working folder)
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--quiet"]) == 0
    printed = capsys.readouterr().out.splitlines()
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    start = text.index("prints:\n\n```\nstatic: ") + len("prints:\n\n```\n")
    readme = text[start : text.index("```\n", start)].splitlines()
    assert readme == printed[: len(readme)]
    # and the default run's report quotes only its summary's numbers, verdicts included
    out = tmp_path / "reports" / "run-20261212"
    summary = json.loads((out / "summary.json").read_text())
    page = check_numbers((out / "report.html").read_text(), summary, out)
    check_claims("".join(page.full), summary)
    check_claims((out / "summary.md").read_text(), summary)
    # docs/decomposition.md's table of the complete decomposition is this run's
    from bench.report.complete import complete_markdown

    docs = (Path(__file__).resolve().parents[1] / "docs" / "decomposition.md").read_text()
    assert complete_markdown(summary["decomposition"]["complete"]) in docs
    lab = summary["decomposition"]["complete_true_static"]
    assert complete_markdown(lab) in docs
    for v in list(lab["identifiable"].values()) + lab["combinations"]:
        lo, hi = v["z_rms_honest_range"]
        assert lo < v["z_rms_vs_truth"] < hi, v
