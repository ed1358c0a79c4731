"""The thesis' numerical simulation (section 2.3.4) on a PUMA-560-like arm."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from bench.static.simulation import (
    FLANGE,
    PUMA_JOINT_LIMITS,
    pose_data,
    puma_like_nominal,
    run_simulation,
    simulation_postures,
)
from calib.kinematics.chain import chain_frames
from calib.kinematics.transforms import matrix_from_euler_zyx

SEED = 0


@pytest.fixture(scope="module")
def report():
    return run_simulation(np.random.default_rng(SEED), timing_repeats=1)


def _dh(theta, d, a, alpha):
    """Textbook standard-DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def test_puma_like_model_is_the_puma_560_dh_chain():
    model = puma_like_nominal()
    a = [0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0]
    d = [0.0, 0.0, 0.15005, 0.4318, 0.0, 0.0]
    alpha = np.radians([90.0, 0.0, -90.0, 90.0, -90.0, 0.0])
    theta = np.random.default_rng(1).uniform(-3, 3, (5, 6))
    T = chain_frames(model, model.readings_for(theta)).T_world_slot[7]
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    base = np.array([[c, -s, 0, 0.8], [s, c, 0, -0.3], [0, 0, 1, 0.672], [0, 0, 0, 1.0]])
    flange = np.eye(4)
    flange[2, 3] = 0.05625
    for q in range(len(theta)):
        ref = base
        for i in range(6):
            ref = ref @ _dh(theta[q, i], d[i], a[i], alpha[i])
        np.testing.assert_allclose(T[q], ref @ flange, atol=1e-14)


def test_simulation_postures_are_seeded_inside_limits_and_well_conditioned():
    model = puma_like_nominal()
    a = simulation_postures(model, np.random.default_rng(4), 30)
    b = simulation_postures(model, np.random.default_rng(4), 30)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (30, 6)
    assert np.all(a >= PUMA_JOINT_LIMITS[:, 0]) and np.all(a <= PUMA_JOINT_LIMITS[:, 1])
    # the flange attitude stays away from the ZYX Euler singularity
    phi = pose_data(model, model.readings_for(a)).attitude
    assert np.all(np.abs(np.cos(phi[:, 1])) > 0.25)
    # and they spread over the travel of every joint
    span = (a.max(axis=0) - a.min(axis=0)) / np.diff(PUMA_JOINT_LIMITS, axis=1)[:, 0]
    assert np.all(span > 0.6)


def test_pose_data_round_trips_the_flange_pose():
    model = puma_like_nominal()
    theta = simulation_postures(model, np.random.default_rng(2), 5)
    data = pose_data(model, model.readings_for(theta))
    T = chain_frames(model, data.readings).T_world_slot[7]
    assert data.site == (FLANGE,) * 5
    np.testing.assert_allclose(data.position, T[:, :3, 3], atol=1e-15)
    np.testing.assert_allclose(matrix_from_euler_zyx(data.attitude), T[:, :3, :3], atol=1e-15)


def test_ik_round_trips_recover_the_joint_variables(report):
    for ik in (report.ik_nominal, report.ik_truth):
        assert ik.converged, ik.label
        assert ik.n_other_solution == 0, ik.label
        assert ik.theta_error < 1e-10, ik.label
        assert ik.position_error < 1e-12 and ik.attitude_error < 1e-12, ik.label
    # the imperfect arm is far from the nominal one: calibration has work to do
    assert report.nominal_position_error > 1e-3
    assert report.nominal_joint_discrepancy > 1e-3


def test_perfect_arm_data_need_no_correction(report):
    run = report.perfect
    assert run.converged and run.status == "CONVERGED_EXACT" and run.iterations == 0


def test_exact_and_numeric_derivatives_converge_to_the_same_estimates(report):
    e, n = report.exact, report.numeric
    assert e.converged and n.converged
    assert e.iterations <= 6 and n.iterations <= 6
    # every estimated parameter is identifiable
    assert e.rank == e.n_estimated == len(report.base) and n.rank == n.n_estimated
    nominal = puma_like_nominal()
    idx = [nominal.parameter(name).index for name in report.base]
    scale = np.maximum(np.abs(e.estimates), np.abs(nominal.vector()[idx]))
    np.testing.assert_array_less(np.abs(e.estimates - n.estimates), 1e-8 * scale)
    assert report.exact_numeric_max_rel_diff < 1e-8
    # the noise-free fit is an exact reparametrization of the imperfect arm
    for run in (e, n):
        assert run.sigma_r < 1e-9 and run.sigma_phi < 1e-9
        assert run.holdout_rms < 1e-9
    assert e.seconds > 0 and n.seconds > 0 and report.numeric_time_ratio > 0


def test_literal_twenty_percent_noise_still_converges(report):
    run = report.literal
    assert report.literal_noise == 0.2
    assert run.converged, run.status
    assert run.finite and np.all(np.isfinite(run.estimates))
    # ... to a fit that is of course useless: tens of millimetres off
    assert run.holdout_rms > 1e-2


def test_realistic_noise_recovers_the_identifiable_truth(report):
    run = report.realistic
    assert run.converged and run.rank == run.n_estimated
    assert np.all(np.isfinite(run.std))
    assert run.max_abs_z < 3.0
    # the differences as a whole are consistent with their covariance
    assert run.chi2 < stats.chi2.ppf(0.999, run.rank)
    # the fit residuals are the instrument noise
    assert 0.7 < run.sigma_r / report.position_noise < 1.3
    assert 0.7 < run.sigma_phi / report.attitude_noise < 1.3
    assert run.holdout_rms < 2 * report.position_noise


def test_report_text_names_every_phase(report):
    text = report.text()
    for key in ("phase 2", "phase 4", "exact", "numeric", "+/- 20 % noise", "noise 0.05 mm"):
        assert key in text
    assert report.seconds < 10


def test_run_simulation_rejects_bad_input():
    with pytest.raises(ValueError, match="Generator"):
        run_simulation(0)
    with pytest.raises(ValueError, match="literal_noise"):
        run_simulation(np.random.default_rng(0), literal_noise=1.5)
