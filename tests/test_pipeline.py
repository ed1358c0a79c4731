"""The end-to-end run and its HTML report, opened in a real headless browser."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from bench.pipeline import run_all
from bench.vibration.shaker_test import Excitation

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
QUICK = Excitation(period_s=2.0, n_periods=2, n_realizations=2)


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    s = run_all(
        out / "run", seed=3, exc=QUICK, postures=(5, 17, 29), history=out / "history.sqlite"
    )
    return out / "run", s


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
    again = run_all(out, seed=3, exc=QUICK, postures=(5, 17, 29), resume=True)
    assert again["decomposition"]["explained_median"] == s["decomposition"]["explained_median"]
    assert again["wall_time_s"] < s["wall_time_s"]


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


@pytest.mark.slow
def test_wear_scenario_flags_the_radial_parameters_early_and_nothing_else(tmp_path):
    from bench.vibration.wear import run_wear_scenario

    r = run_wear_scenario(tmp_path / "wear.sqlite", seed=7)
    assert r["sessions"] == 8
    flagged = {(t.month, name) for t, name, _, _ in r["flags"]}
    onset_month = r["onset"] + 1  # 1-based calendar month of the first degraded session
    assert all(m >= onset_month for m, _ in flagged)  # no false alarm in healthy months
    assert {name for _, name in flagged} <= {"a2", "b2"}  # never the thrust direction c2
    assert any(name == "a2" and m <= onset_month + 1 for m, name in flagged)  # early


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
    from calib.io.files import read_model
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
def test_with_compliance_only_in_the_selection_the_recovery_is_exact_up_to_noise(tmp_path):
    s = run_all(tmp_path / "run", seed=11)
    d = s["decomposition"]
    exact = d["selected_only"]["agreement_where_coherence_above_0.9"]
    # 12 postures, 33 degrees of freedom per line: |z| rms of a correct estimator ~ 1
    for name in ("a2", "b2", "c2"):
        assert exact[name]["z_rms"] < 1.5, name
    biased = d["bias_where_compliance_is_elsewhere_too"]
    assert max(v["z_rms"] for v in biased.values()) > 2.0
