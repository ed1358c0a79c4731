"""The static model's uncertainty in the decomposition (calib.vibration.static_errors).

- the tolerances and the posterior: bad input refused; the prior where the data
  say nothing, the data where they determine; the static fit's own covariance;
- ``G`` of :func:`calib.vibration.decompose.decompose`: the estimate's first-order
  change with the Jacobian (its sign), with a common truth and with per-posture truths;
- coverage over static draws from the prior: the total standard errors are honest,
  the noise's alone are not, and one robot's rms |z| stays in its range;
- ``dX/dp`` of the A4's sagged Jacobian: central differences at two steps, and the
  first order at the prior's scale.
"""

from __future__ import annotations

import numpy as np
import pytest

from calib.errors import CalibInputError
from calib.vibration.decompose import decompose
from calib.vibration.postures import matrix_weighted_truth
from calib.vibration.static_errors import (
    ParameterTolerances,
    jacobian_sensitivity,
    one_robot_z_range,
    posterior_covariance,
    static_posterior,
)

# -- tolerances and posterior ------------------------------------------------------------


def test_tolerances_refuse_bad_input():
    from bench.robot.a4 import a4_nominal

    with pytest.raises(CalibInputError, match="expected 2 standard deviations"):
        ParameterTolerances(("a1", "b1"), np.ones(3))
    with pytest.raises(CalibInputError, match="'a1' given twice"):
        ParameterTolerances(("a1", "a1"), np.ones(2))
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(CalibInputError, match="'b1': expected a standard deviation > 0"):
            ParameterTolerances(("a1", "b1"), np.array([1.0, bad]))
    tol = ParameterTolerances.from_mapping({"a1": 1e-3, "zeta9": 1.0})
    with pytest.raises(CalibInputError, match="'zeta9': not in the model"):
        tol.indices(a4_nominal())
    np.testing.assert_array_equal(
        ParameterTolerances(("a1", "b1"), np.array([0.5, np.inf])).precision(), [4.0, 0.0]
    )


def test_posterior_takes_the_prior_where_the_data_say_nothing():
    """``(J^T J + P^-1)^-1``: a direction the data miss keeps the prior's variance."""
    rng = np.random.default_rng(1)
    u = rng.standard_normal((30, 1))
    J = np.hstack([u, u, rng.standard_normal((30, 1))])  # p1 - p2 is not seen
    sd = np.array([0.2, 0.2, 0.5])
    S = posterior_covariance(J, 1 / sd**2)
    np.testing.assert_allclose(S, np.linalg.inv(J.T @ J + np.diag(1 / sd**2)), rtol=1e-10)
    d = np.array([1.0, -1.0, 0.0]) / np.sqrt(2)
    np.testing.assert_allclose(d @ S @ d, 0.2**2, rtol=1e-12)
    # where the data determine, the weak prior does not matter
    S_flat = posterior_covariance(J[:, 1:], np.zeros(2))
    S_weak = posterior_covariance(J[:, 1:], np.full(2, 1e-12))
    np.testing.assert_allclose(S_weak, S_flat, rtol=1e-9)
    with pytest.raises(CalibInputError, match="determined neither by the data nor"):
        posterior_covariance(J, np.zeros(3))
    with pytest.raises(CalibInputError, match="expected a Jacobian"):
        posterior_covariance(J, np.ones(2))


def test_static_posterior_is_the_fits_covariance_where_the_data_determine():
    """Flat priors on the estimated parameters: the identification's own covariance.

    The same ``J^T W J`` as the fit's (its Jacobian at the estimate, whitened by the
    declared noise), up to the fit's residual-variance scale.
    """
    from bench.robot.a4 import a4_nominal, a4_posture_plan
    from bench.static.synthetic import measure_sites, perturb
    from calib.static.base import select_base
    from calib.static.identify import identify
    from calib.static.noise import NoiseModel

    nominal = a4_nominal()
    truth = perturb(nominal, np.random.default_rng(2))
    theta = a4_posture_plan()
    data = measure_sites(truth, truth.readings_for(theta), np.random.default_rng(3), noise=2.5e-5)
    noise = NoiseModel(position=2.5e-5)
    res = identify(nominal, data, params=select_base(nominal, data, noise=noise), noise=noise)
    names = res.estimated_names
    post = static_posterior(
        res.model, data, ParameterTolerances(names, np.full(len(names), np.inf)), noise=noise
    )
    # the fit scales its covariance by the residual variance s^2 (eq. 2.15); the
    # posterior takes the declared noise as known
    s2 = res.statistics.s**2
    assert abs(s2 - 1) < 0.1
    np.testing.assert_allclose(post.covariance * s2, res.covariance, rtol=1e-6, atol=0)
    assert np.all(np.isinf(post.prior_std))


# -- G: the estimate's change with the Jacobian --------------------------------------------


def _problem(rng, n_post=8, m=4, k=3, F=30):
    """A linear family ``X(p) = X0 + sum_j D_j p_j`` of stacked 3-row postures."""
    n = 3 * n_post
    X0 = rng.standard_normal((n, m))
    D = 0.05 * rng.standard_normal((n, m, k))
    beta = rng.standard_normal((m, F)) + 1j * rng.standard_normal((m, F))
    return X0, D, beta


def test_static_gain_is_the_estimates_first_order_change():
    """``G dp`` = the change of the estimate with the Jacobian ``X(dp)`` (noise-free)."""
    rng = np.random.default_rng(4)
    X0, D, beta = _problem(rng)
    n, F = X0.shape[0], beta.shape[1]
    dp = 1e-4 * rng.standard_normal(D.shape[2])
    Xu = X0 + D @ dp
    Y = X0 @ beta
    noise = np.full((n, F), 1e-6)
    dec = decompose(Xu, Y, noise=noise, static_jacobian=D, static_covariance=np.eye(3))
    change = dec.spectra - beta  # X0's own decomposition is beta exactly
    pred = np.einsum("fmj,j->mf", dec.static_gain, dp)
    err = np.linalg.norm(change - pred) / np.linalg.norm(pred)
    assert err < 1e-3, err  # second order in dp (the sign of G: err = 2)
    # with the gravity tilt: each line's Jacobian X + T / w^2 and its derivative
    f = np.geomspace(2.0, 50.0, F)
    T0, DT = 40 * rng.standard_normal(X0.shape), 2 * rng.standard_normal(D.shape)
    Yt = np.einsum("fnm,mf->nf", X0[None] + T0[None] / ((2 * np.pi * f) ** 2)[:, None, None], beta)
    dec = decompose(
        Xu,
        Yt,
        noise=noise,
        tilt=T0 + DT @ dp,
        freq_hz=f,
        static_jacobian=D,
        static_tilt=DT,
        static_covariance=np.eye(3),
    )
    pred = np.einsum("fmj,j->mf", dec.static_gain, dp)
    err = np.linalg.norm(dec.spectra - beta - pred) / np.linalg.norm(pred)
    assert err < 1e-3, err
    # with per-posture truths the error about the matrix-weighted truth of X(dp)
    deltas = [beta + 0.3 * rng.standard_normal(beta.shape) for _ in range(n // 3)]
    Y = np.concatenate([X0[3 * p : 3 * p + 3] @ d for p, d in enumerate(deltas)])
    rows = np.concatenate([np.broadcast_to(d, (3, *d.shape)) for d in deltas])
    dec = decompose(
        Xu, Y, noise=noise, static_jacobian=D, static_covariance=np.eye(3), static_spectra=rows
    )
    wt = matrix_weighted_truth([Xu[3 * p : 3 * p + 3] for p in range(n // 3)], deltas).spectra
    pred = np.einsum("fmj,j->mf", dec.static_gain, dp)
    err = np.linalg.norm(dec.spectra - wt - pred) / np.linalg.norm(pred)
    assert err < 1e-3, err
    # the estimate's own G is not that error here: the truth moves with the Jacobian too
    own = decompose(Xu, Y, noise=noise, static_jacobian=D, static_covariance=np.eye(3))
    wrong = np.einsum("fmj,j->mf", own.static_gain, dp)
    assert np.linalg.norm(dec.spectra - wt - wrong) / np.linalg.norm(pred) > 0.1
    with pytest.raises(CalibInputError, match="static_spectra: expected"):
        decompose(
            Xu,
            Y,
            noise=noise,
            static_jacobian=D,
            static_covariance=np.eye(3),
            static_spectra=rows[:, :, :3],
        )
    with pytest.raises(CalibInputError, match="give both, with noise"):
        decompose(Xu, Y, static_jacobian=D, static_covariance=np.eye(3))
    with pytest.raises(CalibInputError, match="static_covariance: expected"):
        decompose(Xu, Y, noise=noise, static_jacobian=D, static_covariance=np.eye(2))


def test_total_standard_errors_cover_static_draws_from_the_prior():
    """Static errors drawn from Sigma_p: |z| with the total std has mean square 1 over draws.

    Without the static term it is 1.8-4.5 times too large. For each draw (one robot)
    the rms |z| over lines stays in :func:`one_robot_z_range` (alpha 0.01 per side)
    about as often as it should.
    """
    rng = np.random.default_rng(5)
    X0, D, beta = _problem(rng, F=40)
    n, F = X0.shape[0], beta.shape[1]
    k = D.shape[2]
    A = rng.standard_normal((k, k))
    Sigma = 0.3 * (A @ A.T / k + np.eye(k))
    sig2 = np.full((n, F), 1e-2)
    L = np.linalg.cholesky(Sigma)
    ms_tot, ms_noise, outside = [], [], 0
    R = 300
    for _ in range(R):
        dp = L @ rng.standard_normal(k)
        e = np.sqrt(sig2 / 2) * (rng.standard_normal((n, F)) + 1j * rng.standard_normal((n, F)))
        dec = decompose(
            X0 + D @ dp, X0 @ beta + e, noise=sig2, static_jacobian=D, static_covariance=Sigma
        )
        z2 = np.abs(dec.spectra - beta) ** 2
        ms_tot.append(np.mean(z2 / dec.std**2, axis=1))
        ms_noise.append(np.mean(z2 / dec.std_noise**2, axis=1))
        lo, hi, _ = one_robot_z_range(
            dec.std_noise[0] ** 2, dec.static_gain[:, 0], Sigma, np.full(F, np.inf), 0.01
        )
        rms = np.sqrt(ms_tot[-1][0])
        outside += not lo < rms < hi
    ms_tot, ms_noise = np.array(ms_tot), np.array(ms_noise)
    mean, sem = ms_tot.mean(axis=0), ms_tot.std(axis=0) / np.sqrt(R)
    assert np.all(np.abs(mean - 1) < 4 * sem + 0.02), (mean, sem)
    assert np.all(ms_noise.mean(axis=0) > 1.5), ms_noise.mean(axis=0)  # 1.8-4.5
    # 2 % expected outside; binomial(300, 0.02) exceeds 16 with probability < 1e-3
    assert outside <= 16, outside


# -- dX/dp of the A4 --------------------------------------------------------------------------


def test_jacobian_sensitivity_of_the_a4s_sagged_jacobian():
    """Central differences at h and h/2 agree; first order holds at the prior's scale."""
    from dataclasses import replace

    from bench.pipeline import COMPLETE
    from bench.robot.a4 import a4_nominal, a4_posture_plan
    from calib.kinematics.model import Site
    from calib.vibration.loaded import gravity_tilt, loaded_site_jacobian
    from tests.test_vibration_loaded import compliant_truth

    model = compliant_truth(a4_nominal())
    model = replace(model, sites=(*model.sites, Site("acc", 5, np.zeros(3))))
    V = model.readings_for(a4_posture_plan()[[4, 18, 30]])
    g = np.array([0.0, 0.0, -9.81])
    wrt = ("a3", "a4", "alpha2", "gamma1", "theta02", "k2", "C_gamma1")
    # the lab's tolerances (k: relative), C_gamma1 a tenth of its value
    k2 = abs(model.vector()[model.parameter("k2").index])
    sd = np.array([7.6e-4, 7.6e-4, 8.7e-3, 3.5e-3, 8.7e-3, 2e-4 * k2, 1e-5])
    s1 = jacobian_sensitivity(model, V, "acc", params=COMPLETE, gravity=g, wrt=wrt, steps=0.1 * sd)
    s2 = jacobian_sensitivity(model, V, "acc", params=COMPLETE, gravity=g, wrt=wrt, steps=0.05 * sd)
    for a, b in ((s1.position, s2.position), (s1.tilt, s2.tilt)):
        rel = np.abs(a - b).max(axis=(0, 1, 2)) / np.abs(a).max(axis=(0, 1, 2))
        assert np.all(rel < 1e-4), dict(zip(wrt, rel, strict=True))
    # a prior-sized step: the first order predicts the change to a few per cent
    dp = sd * np.random.default_rng(6).standard_normal(len(sd))
    v = model.vector().copy()
    for name, x in zip(wrt, dp, strict=True):
        v[model.parameter(name).index] += x

    def at(m):
        J = loaded_site_jacobian(m, V, "acc", params=COMPLETE, gravity=g)
        return J.position, gravity_tilt(J.rotation, g)

    (p0, t0), (p1, t1) = at(model), at(model.with_vector(v))
    pred = s1.position @ dp
    assert np.linalg.norm(p1 - p0 - pred) < 0.05 * np.linalg.norm(p1 - p0)
    assert np.linalg.norm(t1 - t0 - s1.tilt @ dp) < 0.05 * np.linalg.norm(t1 - t0)
    with pytest.raises(CalibInputError, match="steps: expected 7 finite steps"):
        jacobian_sensitivity(model, V, "acc", params=COMPLETE, gravity=g, wrt=wrt, steps=sd[:3])


def test_with_static_uncertainty_is_the_derivative_of_the_decompositions_jacobian():
    """``dX/dp`` of ``calbench run``: central differences of ``with_static_model``'s Jacobian.

    The records' Jacobians are taken at the plan's joint positions whatever the
    model's encoder zeros and gains, so their derivatives are zero; holding the
    readings instead gave them the derivative of a joint motion (a prior of
    0.5 deg on theta0) that the data never had, and the first order with the
    actual static error did not predict the estimate's error (docs/decomposition.md).
    """
    from bench.pipeline import COMPLETE
    from bench.robot.a4 import a4_nominal
    from bench.vibration.session import PostureRecord
    from bench.vibration.static_prior import with_static_uncertainty
    from calib.vibration.static_errors import StaticPosterior
    from tests.test_vibration_loaded import compliant_truth

    model = compliant_truth(a4_nominal())
    g = np.array([0.0, 0.0, -9.81])
    z = np.zeros((3, 1))
    recs = [
        PostureRecord(p, np.ones(1), ("x", "y", "z"), z, z, z, 1, 0, names=COMPLETE, gravity=g)
        for p in (5, 19, 31)
    ]
    wrt = ("theta02", "k2", "theta04", "a3", "alpha2", "C_gamma1")
    sd = np.array([8.7e-3, 2e-4 * abs(model.k[1]), 8.7e-3, 7.6e-4, 8.7e-3, 1e-5])
    post = StaticPosterior(wrt, np.diag(sd**2), sd)
    got = with_static_uncertainty(recs, model, post)
    v0 = model.vector()
    for j, name in enumerate(wrt):
        h = 0.1 * sd[j]
        up, dn = v0.copy(), v0.copy()
        up[model.parameter(name).index] += h
        dn[model.parameter(name).index] -= h
        for r, rg in zip(recs, got, strict=True):
            ru, rd = (
                r.with_static_model(model.with_vector(up)),
                r.with_static_model(model.with_vector(dn)),
            )
            for fd, d in (
                ((ru.jacobian - rd.jacobian) / (2 * h), rg.static_jacobian[..., j]),
                ((ru.tilt - rd.tilt) / (2 * h), rg.static_tilt[..., j]),
            ):
                scale = max(np.abs(fd).max(), np.abs(d).max())
                assert np.abs(fd - d).max() <= 1e-9 * scale + 1e-12, (name, r.posture)
        if name.startswith(("theta0", "k")):  # the joints do not move: no derivative
            assert not np.any(got[0].static_jacobian[..., j]), name
    with pytest.raises(CalibInputError, match="hold: expected 'readings' or 'joints'"):
        from calib.vibration.static_errors import jacobian_sensitivity

        jacobian_sensitivity(
            model,
            model.readings_for(np.zeros((1, 4))),
            "ee",
            params=COMPLETE,
            gravity=g,
            wrt=wrt,
            steps=sd,
            hold="angles",
        )
