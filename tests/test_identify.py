"""Identification against known truth: exact recovery, covariance, noise floor, robustness."""

from __future__ import annotations

import numpy as np
import pytest

from bench.robot.a4 import a4_nominal, a4_posture_plan, a4_random_postures
from bench.static.synthetic import measure_sites, perturb, readings_for_postures
from calib.errors import CalibInputError
from calib.static.identify import identify
from calib.static.measurements import MeasurementSet
from calib.static.report import convergence_table, estimates_table
from calib.static.residuals import Problem
from calib.static.results import position_errors
from calib.static.selection import THESIS_CASES, parse_selection

IN = 0.0254
DEG = np.pi / 180
CMA = 0.001 * IN


def a4_data(seed: int, noise: float, *, truth=None, postures=None):
    rng = np.random.default_rng(seed)
    nominal = a4_nominal()
    truth = perturb(nominal, rng) if truth is None else truth
    theta = a4_posture_plan() if postures is None else postures
    V = readings_for_postures(truth, theta)
    return nominal, truth, measure_sites(truth, V, rng, noise=noise)


def perturb_subset(model, indices, rng, scale=1.0):
    """Truth differing from ``model`` only in the given parameters."""
    v = model.vector()
    f = model.unit_factors()
    for i in indices:
        p = model.parameters[i]
        if p.kind == "k":
            v[i] *= 1 + 2e-4 * scale * rng.standard_normal()
        else:
            # 0.05 in or 0.2 deg
            sd = 0.05 * IN if f[i] == IN else 0.2 * DEG
            v[i] += scale * sd * rng.standard_normal()
    return model.with_vector(v)


def base_set(nominal, data):
    return identify(nominal, data, max_iter=1).estimated


# -- exact recovery ----------------------------------------------------------------------


def test_exact_recovery_of_a4_base_set_from_noise_free_data():
    nominal, _, data0 = a4_data(0, 0.0, truth=a4_nominal())
    base = base_set(nominal, data0)
    truth = perturb_subset(nominal, base, np.random.default_rng(3))
    theta = a4_posture_plan()
    # readings from the true transducers, then exact positions
    V = readings_for_postures(truth, theta)
    data = measure_sites(truth, V, np.random.default_rng(4), noise=0.0)
    res = identify(nominal, data, params=base)
    assert res.converged
    err = (res.model.vector() - truth.vector())[list(base)]
    scale = np.where(nominal.unit_factors()[list(base)] == IN, 1.0, 1.0)
    assert np.max(np.abs(err / scale)) < 1e-8
    assert res.statistics.sigma_r / IN < 1e-10
    # strong convergence within a few iterations, as Table 2.2
    assert len(res.iterations) - 1 <= 6


def test_exact_recovery_six_joint_arm_with_full_pose(rng_seed=11):
    from tests.models import six_r_perturbed

    rng = np.random.default_rng(rng_seed)
    truth = six_r_perturbed(rng)
    # nominal: the truth with its parameters moved; full pose of the flange frame measured
    theta = rng.uniform(-np.pi, np.pi, size=(40, 6))
    V = (theta - truth.theta0) / truth.k
    site = "s7_fix"  # on the flange frame (slot 7)
    rows = Problem(truth, _pose_data(truth, V, site), ()).n_residuals
    assert rows == 40 * 6
    data = _pose_data(truth, V, site)
    nominal_guess = truth.with_vector(truth.vector())
    base = identify(nominal_guess, data, max_iter=1).estimated
    start = perturb_subset(truth, base, np.random.default_rng(5), scale=1.0)
    for form in ("euler", "matrix"):
        res = identify(start, data, params=base, attitude_form=form)
        assert res.converged, res.message
        err = res.model.vector()[list(base)] - truth.vector()[list(base)]
        assert np.max(np.abs(err)) < 1e-8, form


def _pose_data(model, V, site):
    from calib.kinematics.chain import chain_frames
    from calib.kinematics.transforms import euler_zyx_from_matrix

    s = model.site(site)
    T = chain_frames(model, V).T_world_slot[s.link]
    pos = T[:, :3, :3] @ s.xyz + T[:, :3, 3]
    att = euler_zyx_from_matrix(T[:, :3, :3])
    n = len(V)
    return MeasurementSet(tuple(str(i) for i in range(n)), (site,) * n, V, pos, att)


# -- statistics against truth ------------------------------------------------------------


def _true_std(truth, data, base, sigma):
    """Standard errors [SI] from the true Jacobian [m/SI] and the noise ``sigma`` [m]."""
    prob = Problem(truth, data, base)
    X = prob.jacobian(prob.initial())
    cov = np.linalg.inv(X.T @ X) * sigma**2
    return np.sqrt(np.diag(cov))


def test_noisy_estimates_within_three_std_and_std_matches_true_jacobian():
    nominal, _, data0 = a4_data(0, 0.0, truth=a4_nominal())
    base = base_set(nominal, data0)
    truth = perturb_subset(nominal, base, np.random.default_rng(7))
    V = readings_for_postures(truth, a4_posture_plan())
    data = measure_sites(truth, V, np.random.default_rng(8), noise=CMA)
    res = identify(nominal, data, params=base)
    assert res.converged
    err = (res.model.vector() - truth.vector())[list(base)]
    z = err / res.std
    assert np.all(np.abs(z) < 3.0), z
    ref = _true_std(truth, data, base, CMA)
    assert np.all(np.abs(res.std / ref - 1.0) < 0.2)


def test_covariance_describes_the_scatter_over_many_seeds():
    nominal, _, data0 = a4_data(0, 0.0, truth=a4_nominal())
    base = base_set(nominal, data0)
    truth = perturb_subset(nominal, base, np.random.default_rng(9))
    V = readings_for_postures(truth, a4_posture_plan())
    zs = []
    for seed in range(30):
        data = measure_sites(truth, V, np.random.default_rng(100 + seed), noise=CMA)
        res = identify(nominal, data, params=base)
        zs.append((res.model.vector() - truth.vector())[list(base)] / res.std)
    z = np.array(zs)
    # 30 x 24 standardized errors: their spread must be 1 if the covariance is right
    assert 0.85 < z.std() < 1.15
    assert abs(z.mean()) < 0.15


# -- the A4 with everything perturbed --------------------------------------------------


def test_a4_automatic_base_set_reaches_the_noise_floor():
    nominal, truth, data = a4_data(1, CMA)
    res = identify(nominal, data)
    assert res.converged
    assert res.identifiability.rank == len(res.estimated)
    rms_fit = np.sqrt(3) * res.statistics.sigma_r / IN  # 3-D RMS [in]
    assert rms_fit == pytest.approx(np.sqrt(3) * 0.001, rel=0.2)
    rng = np.random.default_rng(99)
    V = readings_for_postures(truth, a4_random_postures(rng, 200))
    held = measure_sites(truth, V, rng, noise=0.0)
    rms_before = np.sqrt(np.mean(position_errors(nominal, held) ** 2)) / IN
    rms_after = np.sqrt(np.mean(position_errors(res.model, held) ** 2)) / IN
    assert rms_before > 0.1  # the nominal model is off by tenths of an inch
    assert rms_after < 0.5 * rms_fit  # well under the fit RMS
    floor = np.sqrt(3) * 0.001 * np.sqrt(res.identifiability.rank / res.statistics.n_res)
    assert rms_after < 2.0 * floor
    # the choice is explained
    assert "c1 + c2 + c3 + c4 + c5 + theta03" in res.selection_note
    assert "b3 + b4" in res.selection_note


def test_numeric_jacobian_converges_to_the_same_estimate():
    nominal, _, data = a4_data(2, CMA)
    a = identify(nominal, data, params="case:2")
    b = identify(nominal, data, params="case:2", jacobian="numeric")
    assert a.converged and b.converged
    assert b.statistics.ssq == pytest.approx(a.statistics.ssq, rel=1e-9)
    ident = a.identifiability.identifiable
    da = a.model.vector()[list(a.estimated)][ident]
    db = b.model.vector()[list(b.estimated)][ident]
    assert np.allclose(da, db, atol=1e-9)


# -- redundant selections ---------------------------------------------------------------


def test_redundant_case_5_converges_to_minimum_ssq_without_blowing_up():
    nominal, _, data = a4_data(3, CMA)
    res = identify(nominal, data, params="case:5")
    assert res.converged
    names = res.estimated_names
    ident = dict(zip(names, res.identifiability.identifiable, strict=True))
    assert not ident["c2"] and not ident["c3"]
    assert not ident["theta01"]
    assert ident["a1"] and ident["b1"]
    # no standard error for what is not identifiable
    assert np.all(np.isnan(res.std[~res.identifiability.identifiable]))
    assert np.all(np.isfinite(res.std[res.identifiability.identifiable]))
    # minimum-norm steps: redundant partners move together (c2 and c3 as in Table 2.2)
    c2 = res.model.parameter("c2").index
    c3 = res.model.parameter("c3").index
    assert res.model.vector()[c2] == pytest.approx(res.model.vector()[c3], abs=1e-6 * IN)
    # nothing wanders off: every estimate within an inch / a few degrees of nominal
    d = (res.model.vector() - nominal.vector())[list(res.estimated)]
    assert np.all(np.abs(d) < 0.1)
    # the minimum: a non-redundant subset spanning the same space reaches the same SSQ
    sub = [res.estimated[i] for i in res.identifiability.base]
    res_b = identify(nominal, data, params=sub)
    assert res.statistics.ssq == pytest.approx(res_b.statistics.ssq, rel=1e-6)
    # combinations of the redundant ones are reported with standard errors
    assert res.combinations and all(np.isfinite(c.std) for c in res.combinations)


def test_table_2_1_cases_have_the_thesis_sizes():
    m = a4_nominal()
    sizes = {c: len(parse_selection(m, f"case:{c}")) for c in THESIS_CASES}
    assert sizes == {1: 23, 2: 19, 3: 22, 4: 25, 5: 28, 6: 14, 7: 17, 8: 7, 9: 10}
    names = [m.parameters[i].name for i in parse_selection(m, "case:8")]
    assert names == ["alpha1", "beta1", "gamma1", "theta01", "theta02", "theta03", "theta04"]


def test_convergence_table_has_the_table_2_2_layout():
    nominal, _, data = a4_data(3, CMA)
    res = identify(nominal, data, params="case:5")
    text = convergence_table(res)
    lines = text.splitlines()
    assert lines[0].split()[:2] == ["Parameter", "Initial"]
    assert lines[1].startswith("a1 (in)")
    assert any(line.startswith("alpha3 (deg)") for line in lines)
    assert any(line.startswith("SSQ") for line in lines)
    assert any(line.startswith("sigma") for line in lines)
    assert len([ln for ln in lines if "(in)" in ln or "(deg)" in ln]) == 28
    # initial column shows the thesis' initial estimates
    assert "15.08000" in lines[1] and "-117.00000" in text
    assert "not identifiable" in estimates_table(res)


# -- data handling ------------------------------------------------------------------------


def test_weights_remove_a_bad_point():
    nominal, _truth, data = a4_data(4, CMA)
    pos = data.position.copy()
    pos[5] += 0.2 * IN
    bad = MeasurementSet(data.posture, data.site, data.readings, pos)
    w = np.ones(len(data))
    w[5] = 0.0
    zero = MeasurementSet(data.posture, data.site, data.readings, pos, weight=w)
    clean = MeasurementSet(data.posture, data.site, data.readings, data.position, weight=w)
    # least squares over every point (keep_outliers: the default would leave point 5 out)
    r_bad = identify(nominal, bad, keep_outliers=True)
    r_zero = identify(nominal, zero)
    r_clean = identify(nominal, clean)
    assert r_bad.statistics.ssq > 10 * r_zero.statistics.ssq
    assert np.allclose(r_zero.model.vector(), r_clean.model.vector(), atol=1e-12)
    # the safe default finds and leaves out the bad point: the zero-weight estimate
    r_default = identify(nominal, bad)
    assert [o.point for o in r_default.excluded] == [5]
    assert np.allclose(r_default.model.vector(), r_zero.model.vector(), atol=1e-12)


def test_robust_loss_resists_and_flags_gross_errors():
    nominal, _truth, data = a4_data(5, CMA)
    pos = data.position.copy()
    bad_points = [4, 40, 77]
    pos[bad_points, 0] += 0.05 * IN  # 50 sigma
    dirty = MeasurementSet(data.posture, data.site, data.readings, pos)
    clean = identify(nominal, data)
    base = clean.estimated
    lin = identify(nominal, dirty, params=base, keep_outliers=True)  # plain least squares
    flagged = {o.point for o in lin.outliers}
    assert set(bad_points) <= flagged  # they do not pass unnoticed
    for loss in ("huber", "cauchy"):
        rob = identify(nominal, dirty, params=base, loss=loss)
        assert set(bad_points) <= {o.point for o in rob.outliers}
        err = (rob.model.vector() - clean.model.vector())[list(base)]
        lin_err = (lin.model.vector() - clean.model.vector())[list(base)]
        # the robust estimate stays near the clean one, far closer than least squares
        assert np.max(np.abs(err / clean.std)) < 1.0, loss
        assert np.linalg.norm(err / clean.std) < 0.25 * np.linalg.norm(lin_err / clean.std)


def test_clean_data_raise_no_outlier_flags():
    nominal, _, data = a4_data(6, CMA)
    res = identify(nominal, data)
    assert res.outliers == ()


def test_non_convergence_names_the_worst_points():
    nominal, _, data = a4_data(7, CMA)
    pos = data.position.copy()
    pos[10] += 1.0 * IN
    bad = MeasurementSet(
        data.posture,
        data.site,
        data.readings,
        pos,
        source="run.csv",
        lines=np.arange(2, len(data) + 2),
    )
    res = identify(nominal, bad, max_iter=1)
    assert not res.converged
    assert "did not converge" in res.message
    assert f"posture {data.posture[10]}, site {data.site[10]} (run.csv:12)" in res.message


def test_too_few_postures_is_an_input_error():
    nominal, _, data = a4_data(8, CMA)
    few = data.subset(np.arange(6))  # 2 postures x 3 balls = 18 residuals
    with pytest.raises(CalibInputError, match="too few postures for 23 parameters"):
        identify(nominal, few, params="case:1")


def test_position_only_and_attitude_only_fits():
    from tests.models import six_r_perturbed

    rng = np.random.default_rng(21)
    truth = six_r_perturbed(rng)
    theta = rng.uniform(-np.pi, np.pi, size=(40, 6))
    V = (theta - truth.theta0) / truth.k
    data = _pose_data(truth, V, "s7_fix")
    for use in ("position", "attitude"):
        kw = {"use_position": use == "position", "use_attitude": use == "attitude"}
        base = identify(truth, data, max_iter=1, **kw).estimated
        start = perturb_subset(truth, base, np.random.default_rng(2), scale=0.5)
        res = identify(start, data, params=base, **kw)
        assert res.converged
        assert np.max(np.abs(res.model.vector() - truth.vector())) < 1e-8
        if use == "attitude":
            # attitude alone sees no translation: no length parameter is estimated
            assert all(res.model.parameters[i].quantity.value != "length" for i in base)


def test_site_and_posture_weights_multiply_point_weights():
    nominal, _, data = a4_data(9, CMA)
    res = identify(nominal, data, site_weights={"ball2": 0.0}, posture_weights={"3": 0.0})
    keep = np.array(
        [s != "ball2" and p != "3" for s, p in zip(data.site, data.posture, strict=True)]
    )
    ref = identify(nominal, data.subset(keep), params=res.estimated)
    assert np.allclose(res.model.vector(), ref.model.vector(), atol=1e-12)
    with pytest.raises(CalibInputError, match="no site 'ball9'"):
        identify(nominal, data, site_weights={"ball9": 1.0})
