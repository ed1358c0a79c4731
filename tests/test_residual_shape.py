"""The shape of the final position residuals (Figures 2.10-2.11) and why the lab's had lobes.

docs/residuals.md. The figures are checked against an independent computation
(measured minus predicted site positions of the fitted model), the mode count
against samples of known shape, and the diagnosis against the lab: the lobes
are tilt-like height errors case 5 cannot absorb (the true axis tilts, the
sag of the compliant joints), not an instrument. Tolerances on "within 2
sigma" are three binomial standard errors about the Gaussian 95.45 % for the
324 residuals of a run.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from bench.robot.a4 import a4_nominal
from bench.static.plans import thesis_plan
from bench.static.residual_diagnosis import (
    VARIANTS,
    diagnose,
    diagnosis_table,
    survey_line,
    truth_survey,
)
from bench.static.residual_shape import AXIS_TILTS, ResidualShape, density_modes, residual_shape
from bench.static.synthetic import measure_sites, perturb, readings_for_postures
from calib.kinematics.chain import site_positions
from calib.static.identify import identify
from calib.static.noise import NoiseModel
from calib.static.selection import thesis_case
from calib.units import INCH

DOC = Path(__file__).resolve().parents[1] / "docs" / "residuals.md"
N_RES = 324  # 36 postures x 3 balls x 3 coordinates
P_GAUSS = 0.9545
#: "within 2 sigma" of a Gaussian sample of 324 residuals stays above this (3 standard errors)
WITHIN_LOW = P_GAUSS - 3 * np.sqrt(P_GAUSS * (1 - P_GAUSS) / N_RES)

LAB_AS_IS, NO_SERVO, NO_CMA, RIGID, TILTS_NOMINAL, NOISE_ONLY = (
    VARIANTS[i][0] for i in (0, 2, 5, 6, 7, 8)
)


def _kinematic_fit(noise_in: float = 0.001):
    rng = np.random.default_rng(11)
    nominal = a4_nominal()
    truth = perturb(nominal, rng)
    V = readings_for_postures(truth, thesis_plan())
    data = measure_sites(truth, V, rng, noise=noise_in * INCH)
    return nominal, data, identify(nominal, data, params=thesis_case(nominal, 5))


def test_shape_figures_are_those_of_the_measured_minus_predicted_positions():
    _, data, fit = _kinematic_fit()
    shape = residual_shape(fit)
    # independent: the fitted model's site positions, not the fit's residual vector
    pred = np.array(
        [site_positions(fit.model, data.readings[i : i + 1], s)[0] for i, s in enumerate(data.site)]
    )
    d = (data.position - pred) / INCH  # (N, 3): columns are r1 r2 r3
    sigma = np.sqrt(np.mean(d**2))
    assert shape.n == d.size == N_RES
    assert shape.sigma_r == pytest.approx(sigma, rel=1e-9)
    assert shape.sigma_r == pytest.approx(fit.file_statistics().sigma_r, rel=1e-9)  # eq. 2.13
    assert shape.group_rms == pytest.approx(tuple(np.sqrt(np.mean(d**2, axis=0))), rel=1e-9)
    assert shape.within_2_sigma == np.mean(np.abs(d) <= 2 * sigma)
    x, y, z = shape.group_rms
    assert shape.z_over_xy == pytest.approx(z / np.sqrt((x * x + y * y) / 2))


def test_share_of_gaussian_groups_against_sampled_groups():
    # equivalent groups: the Gaussian 95.45 %; unequal ones: a sample of such groups
    assert ResidualShape(3, 1.0, 0.0, 1, (1.0, 1.0, 1.0)).gaussian_within_2_sigma == (
        pytest.approx(0.9545, abs=1e-4)
    )
    rng = np.random.default_rng(3)
    g = (3.5, 3.0, 1.1)
    m = 200_000
    r = np.concatenate([s * rng.standard_normal(m) for s in g])
    sigma = np.sqrt(np.mean(np.square(g)))
    shape = ResidualShape(3 * m, sigma, 0.0, 1, g)
    share = np.mean(np.abs(r) <= 2 * np.sqrt(np.mean(r**2)))
    assert shape.gaussian_within_2_sigma == pytest.approx(share, abs=4 * np.sqrt(0.06 / (3 * m)))


def test_a_whitened_fit_has_no_shape_in_inches():
    nominal, data, _ = _kinematic_fit()
    fit = identify(nominal, data, params="case:5", noise=NoiseModel(position=0.001 * INCH))
    with pytest.raises(ValueError, match="whitened"):
        residual_shape(fit)


def test_mode_count_of_samples_of_known_shape():
    rng = np.random.default_rng(5)
    counts = [density_modes(rng.standard_normal(N_RES)) for _ in range(300)]
    # docs/residuals.md: "98 % of samples of 324 Gaussian residuals give one"
    assert round(100 * np.mean(np.array(counts) == 1)) == 98
    lobes = np.r_[0.2 * rng.standard_normal(270), 3 + 0.2 * rng.standard_normal(27)]
    lobes = np.r_[lobes, -3 + 0.2 * rng.standard_normal(27)]
    assert density_modes(lobes) == 3
    # one isolated point is not a mode
    assert density_modes(np.r_[rng.standard_normal(N_RES - 1), 8.0]) == 1
    with pytest.raises(ValueError):
        density_modes(np.ones(10))


def _doc_rows() -> dict[str, str]:
    return {
        line.split(" | ")[0].lstrip("| "): line
        for line in DOC.read_text().splitlines()
        if line.startswith("| ") and not line.startswith("| ---")
    }


@pytest.fixture(scope="module")
def diagnosis():
    labels = (LAB_AS_IS, NO_SERVO, NO_CMA, RIGID, TILTS_NOMINAL, NOISE_ONLY)
    return {r.label: r for r in diagnose(labels=labels)}


def test_the_lobes_are_tilt_like_height_errors_not_an_instrument(diagnosis):
    # the lab's Figure 2.10: lobes, below the thesis' share, r3 many times r1 and r2 --
    # with the instruments switched off, and with either source of the tilt-like height
    # error (the true axis tilts, the sag of the compliant joints) left alone
    assert diagnosis[LAB_AS_IS].shape.within_2_sigma < WITHIN_LOW
    for k in (LAB_AS_IS, NO_SERVO, NO_CMA, RIGID, TILTS_NOMINAL):
        s = diagnosis[k].shape
        assert s.modes >= 2 and s.z_over_xy > 3, k
    ok = diagnosis[NOISE_ONLY].shape  # neither: the lab's noise
    assert ok.modes == 1 and ok.within_2_sigma >= WITHIN_LOW and ok.z_over_xy < 1.5
    # the same tilts estimated instead: the lobes go as well
    fit = diagnosis[LAB_AS_IS].fit
    nominal = fit.initial_model
    tilts = tuple(nominal.parameter(n).index for n in AXIS_TILTS)
    both = identify(nominal, fit.problem.data, params=thesis_case(nominal, 5) + tilts)
    s = residual_shape(both)
    assert s.modes == 1 and s.within_2_sigma >= WITHIN_LOW and s.z_over_xy < 1.5


def test_docs_rows_are_the_diagnosis(diagnosis):
    rows = _doc_rows()
    table = diagnosis_table(tuple(diagnosis.values())).splitlines()[2:]
    for label, line in zip(diagnosis, table, strict=True):
        assert rows[label] == line


@pytest.mark.slow
def test_docs_table_is_a_fresh_diagnosis():
    rows = diagnose()
    table = diagnosis_table(rows)
    assert table in DOC.read_text()
    # the text's range for the instrument and physics rows
    within = [r.shape.within_2_sigma for r in rows[:6]]
    m = re.search(r"the (\d+)-(\d+) % within 2 sigma", " ".join(DOC.read_text().split()))
    assert m and (int(m[1]), int(m[2])) == (
        int(np.floor(100 * min(within))),
        int(np.ceil(100 * max(within))),
    )


@pytest.mark.slow
def test_docs_survey_over_ten_truths_is_a_fresh_one():
    text = DOC.read_text()
    for label, shapes in truth_survey(range(20261212, 20261222)).items():
        assert survey_line(label, shapes) in text
