"""Gross outliers: flagged against a robust scale (no masking), left out and the fit repeated.

The reference is the same identification on the same data without the
corrupted points' errors (the clean fit): with 2 or 30 gross errors (0.5 in)
among the 108 points of the shipped A4 example, the default result's held-out
error is within 5 % of the clean fit's (the issue's criterion; the held-out
error is dominated by the held-out points' own 0.001 in CMA noise, so the
estimates are also compared in standard errors), and exactly the corrupted
points are named. ``keep_outliers`` keeps every point in the fit (least
squares, the old behaviour) and only flags them. On clean data nothing moves.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from bench.cli.main import main
from bench.examples import A4_EXAMPLE_DIR
from calib.io import read_measurements, read_model
from calib.static.identify import identify
from calib.static.measurements import MeasurementSet
from calib.static.outliers import prediction_studentized, robust_row_scales
from calib.static.results import holdout_check, position_errors, result_record

IN = 0.0254
MODEL, DATA, HOLDOUT = (A4_EXAMPLE_DIR / f for f in ("model.toml", "data.csv", "holdout.csv"))


@pytest.fixture(scope="module")
def example():
    model = read_model(MODEL)
    return model, read_measurements(DATA, model), read_measurements(HOLDOUT, model)


@pytest.fixture(scope="module")
def clean(example):
    model, data, held = example
    res = identify(model, data)
    return res, holdout_check(model, res.model, held).rms_after


def corrupt(data: MeasurementSet, n: int, size: float, seed: int = 1):
    """``n`` points moved by ``size`` [m] in random directions."""
    rng = np.random.default_rng(seed)
    idx = np.sort(rng.choice(len(data), n, replace=False))
    d = rng.standard_normal((n, 3))
    pos = data.position.copy()
    pos[idx] += size * d / np.linalg.norm(d, axis=1)[:, None]
    dirty = MeasurementSet(
        data.posture, data.site, data.readings, pos, source=data.source, lines=data.lines
    )
    return dirty, idx


@pytest.mark.parametrize("n_bad", [2, 30])
def test_default_fit_is_within_5_percent_of_the_clean_fit_and_names_the_outliers(
    example, clean, n_bad
):
    model, data, held = example
    ref, rms_clean = clean
    dirty, idx = corrupt(data, n_bad, 0.5 * IN)
    res = identify(model, dirty)
    assert res.converged
    assert sorted(o.point for o in res.excluded) == list(idx)
    assert sorted(o.line for o in res.excluded) == sorted(int(data.lines[i]) for i in idx)
    rms = holdout_check(model, res.model, held).rms_after
    assert rms < 1.05 * rms_clean
    # the estimates: the clean points' fit against the all-points fit differ by
    # sd = std * sqrt(n_all / n_kept - 1) (nested least squares); 4 sd is 6e-5 per parameter
    sd = np.sqrt(len(data) / (len(data) - n_bad) - 1)
    z = (res.model.vector() - ref.model.vector())[list(ref.estimated)] / ref.std
    assert np.max(np.abs(z)) < 4 * sd
    # RESULT.json and the stderr alert name them, with file and line
    rec = result_record(res)
    assert sorted(e["line"] for e in rec["excluded"]) == sorted(int(data.lines[i]) for i in idx)
    assert any(f"{data.source}:{data.lines[idx[0]]}" in a for a in res.alerts)
    # least squares over every point is far off: the protection is what makes the difference
    kept = identify(model, dirty, keep_outliers=True)
    assert kept.excluded == ()
    assert holdout_check(model, kept.model, held).rms_after > 5 * rms_clean


def test_thirty_outliers_do_not_mask_each_other(example):
    """With the least-squares scale none of the 30 was flagged; the robust scale flags them all."""
    model, data, _ = example
    dirty, idx = corrupt(data, 30, 0.5 * IN)
    kept = identify(model, dirty, keep_outliers=True)
    assert set(idx) <= {o.point for o in kept.outliers}


def test_clean_data_results_do_not_move(example, clean):
    """Nothing is flagged on clean data: the default is least squares over every point."""
    model, data, _ = example
    ref, _ = clean
    kept = identify(model, data, keep_outliers=True)
    assert ref.excluded == () and ref.outliers == ()
    np.testing.assert_array_equal(ref.model.vector(), kept.model.vector())
    assert ref.statistics.ssq == kept.statistics.ssq and ref.statistics.s == kept.statistics.s


def test_a_few_sigma_point_is_flagged_but_not_excluded(example):
    """Between the flag bound and twice it a point is reported, not removed (lab tails)."""
    model, data, _ = example
    ref = identify(model, data)
    thr = ref.outlier_threshold
    pos = data.position.copy()
    # residual scale ~ the CMA's 0.001 in per axis: 1.5 x the bound on one coordinate
    pos[40, 0] += 1.5 * thr * 0.001 * IN
    bumped = MeasurementSet(data.posture, data.site, data.readings, pos, lines=data.lines)
    res = identify(model, bumped)
    assert res.excluded == ()
    assert 40 in {o.point for o in res.outliers}


def test_scara_two_half_millimetre_outliers():
    """The SCARA campaign (mm, 0.025 mm CMA, sites estimated) with two 0.5 mm gross errors."""
    from tests.test_sites import SIGMA, campaign

    nominal, _truth, data, held = campaign(6, SIGMA)
    ref = identify(nominal, data)
    dirty, idx = corrupt(data, 2, 0.5e-3, seed=2)
    res = identify(nominal, dirty)

    def rms(r):
        return float(np.sqrt(np.mean(position_errors(r.model, held) ** 2)))

    assert sorted(o.point for o in res.excluded) == list(idx)
    assert rms(res) < 1.05 * rms(ref)
    assert rms(identify(nominal, dirty, keep_outliers=True)) > 1.5 * rms(ref)


@pytest.mark.parametrize("case", [2, 5])
def test_systematic_misfit_is_not_trimmed(example, case):
    """An incomplete selection (thesis cases) leaves systematic residuals: nothing excluded.

    Case 5 flags a third of the points or more; in case 2 the flagged set does not settle
    as points are left out.
    """
    model, data, _ = example
    res = identify(model, data, params=f"case:{case}")
    kept = identify(model, data, params=f"case:{case}", keep_outliers=True)
    assert res.excluded == ()
    assert any("outliers not excluded" in a for a in res.alerts)
    np.testing.assert_array_equal(res.model.vector(), kept.model.vector())
    assert len(res.outliers) > 0  # the misfit is visible in the flags


def test_prediction_studentization_of_a_left_out_row_is_its_exact_standard_error():
    """Against a brute-force reference: fit without row i, predict it, divide by its sd."""
    rng = np.random.default_rng(3)
    X = rng.standard_normal((40, 3))
    Y = X @ np.array([1.0, -2.0, 0.5]) + rng.standard_normal(40)
    fitted = np.ones(40, bool)
    fitted[[5, 17]] = False
    beta = np.linalg.lstsq(X[fitted], Y[fitted], rcond=None)[0]
    r = Y - X @ beta
    s = np.ones(40)
    t = prediction_studentized(r, X, fitted, s, 1e-10)
    inv = np.linalg.inv(X[fitted].T @ X[fitted])
    for i in range(40):
        h = X[i] @ inv @ X[i]
        expected = r[i] / np.sqrt(1 + h) if not fitted[i] else r[i] / np.sqrt(1 - h)
        assert t[i] == pytest.approx(expected, rel=1e-10)


def test_robust_scale_is_unmoved_by_gross_errors():
    rng = np.random.default_rng(4)
    e = rng.standard_normal(3000)
    pos = np.ones(3000, bool)
    s0 = robust_row_scales(e, pos, 3000, whitened=False)[0]
    e[:600] += 1e3  # 20 % gross errors
    s1 = robust_row_scales(e, pos, 3000, whitened=False)[0]
    # MAD of a Gaussian sample: relative sd 1.17/sqrt(n); 20 % contamination moves it by
    # Phi^-1(0.75 / 0.8) / Phi^-1(0.75) - 1 = 0.36 at most
    assert abs(s0 - 1) < 4 * 1.17 / np.sqrt(3000)
    assert s1 < 1.4 * s0


def test_cli_names_the_excluded_points_and_keep_outliers_keeps_them(tmp_path, capsys):
    rows = DATA.read_text().splitlines()
    bad_lines = (5, 40)  # file lines (the header is line 1)
    for ln in bad_lines:
        cells = rows[ln - 1].split(",")
        cells[6] = f"{float(cells[6]) + 0.5:.6f}"
        rows[ln - 1] = ",".join(cells)
    data = tmp_path / "dirty.csv"
    data.write_text("\n".join(rows) + "\n")
    out = tmp_path / "R.json"
    rc = main(["calibrate", str(MODEL), str(data), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 0
    rec = json.loads(out.read_text())
    assert sorted(e["line"] for e in rec["excluded"]) == list(bad_lines)
    for ln in bad_lines:
        assert f"{data}:{ln}" in err
    assert "gross outlier" in err
    out2 = tmp_path / "K.json"
    argv = ["calibrate", str(MODEL), str(data), "--out", str(out2), "--quiet", "--keep-outliers"]
    rc = main(argv)
    assert rc == 0
    capsys.readouterr()
    rec2 = json.loads(out2.read_text())
    assert rec2["excluded"] == []
    assert {e["line"] for e in rec2["outliers"]} >= set(bad_lines)
    assert rec2["sigma_r"] > 10 * rec["sigma_r"]


@pytest.mark.slow
def test_docs_table_is_what_the_code_computes():
    """docs/outliers.md quotes held-out errors: each row is recomputed here."""
    from pathlib import Path

    from tests.test_sites import SIGMA, campaign

    text = (Path(__file__).resolve().parents[1] / "docs" / "outliers.md").read_text()
    variants = (
        {},
        {"keep_outliers": True},
        {"loss": "huber", "keep_outliers": True},
        {"loss": "cauchy", "keep_outliers": True},
    )

    def row(label, nominal, clean, dirty, held, unit, factor):
        def rms(m):
            return float(np.sqrt(np.mean(position_errors(m, held) ** 2))) / factor

        vals = [rms(identify(nominal, clean).model)]
        vals += [rms(identify(nominal, dirty, **kw).model) for kw in variants]
        return f"| {label} | " + " | ".join(f"{v:#.3g} {unit}" for v in vals) + " |"

    model = read_model(MODEL)
    data, held = read_measurements(DATA, model), read_measurements(HOLDOUT, model)
    for n in (2, 30):
        dirty, _ = corrupt(data, n, 0.5 * IN)
        assert row(f"A4, {n} of 108 gross", model, data, dirty, held, "in", IN) in text
    nominal, _truth, sdata, sheld = campaign(6, SIGMA)
    sdirty, _ = corrupt(sdata, 2, 0.5e-3, seed=2)
    assert row("SCARA, 2 of 120 gross", nominal, sdata, sdirty, sheld, "mm", 1e-3) in text


def test_statistics_text_marks_the_points_left_out(example):
    from calib.static.report import statistics_text

    model, data, _ = example
    dirty, _ = corrupt(data, 2, 0.5 * IN)
    text = statistics_text(identify(model, dirty))
    assert "2 left out of the fit" in text
    assert text.count("(left out)") == 2
