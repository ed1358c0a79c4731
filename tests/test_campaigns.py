"""Long Monte Carlo campaigns (``pytest -m slow``)."""

from __future__ import annotations

import numpy as np
import pytest

from bench.robot.a4 import a4_nominal, a4_posture_plan
from bench.static.synthetic import measure_sites, perturb, readings_for_postures
from calib.static.identify import identify
from calib.static.results import position_errors

IN = 0.0254
CMA = 0.001 * IN


@pytest.mark.slow
def test_coverage_of_95_percent_intervals_over_300_data_sets():
    nominal = a4_nominal()
    V0 = readings_for_postures(nominal, a4_posture_plan())
    base = identify(
        nominal, measure_sites(nominal, V0, np.random.default_rng(0), noise=0.0), max_iter=1
    ).estimated
    rng = np.random.default_rng(1)
    v = nominal.vector()
    v[list(base)] += 1e-3 * rng.standard_normal(len(base)) * np.abs(v[list(base)]).clip(0.01)
    truth = nominal.with_vector(v)
    V = readings_for_postures(truth, a4_posture_plan())
    inside = []
    for seed in range(300):
        data = measure_sites(truth, V, np.random.default_rng(1000 + seed), noise=CMA)
        res = identify(nominal, data, params=base)
        assert res.converged
        z = (res.model.vector() - truth.vector())[list(base)] / res.std
        inside.append(np.abs(z) < 1.959964)
    frac = np.mean(inside)
    # 7200 intervals: a binomial 95 % +/- 3 standard deviations (0.0077)
    assert abs(frac - 0.95) < 0.008


@pytest.mark.slow
def test_automatic_base_set_holdout_error_tracks_the_noise_floor_over_seeds():
    ratios = []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        nominal = a4_nominal()
        truth = perturb(nominal, rng)
        data = measure_sites(truth, readings_for_postures(truth, a4_posture_plan()), rng, noise=CMA)
        res = identify(nominal, data)
        assert res.converged
        Vh = readings_for_postures(truth, a4_posture_plan())
        held = measure_sites(truth, Vh, rng, noise=0.0)
        rms = np.sqrt(np.mean(position_errors(res.model, held) ** 2))
        floor = np.sqrt(3) * CMA * np.sqrt(res.identifiability.rank / res.statistics.n_res)
        ratios.append(rms / floor)
    # on the calibration postures themselves the mean squared prediction error is exactly
    # the floor when the model is complete: its ratio averages 1
    assert 0.85 < np.sqrt(np.mean(np.square(ratios))) < 1.15
