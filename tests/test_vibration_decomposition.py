"""Vibrational decomposition (thesis 3.3.2, eq. 3.3): calib.vibration.decompose.

Random Jacobians check the algebra and the statistics; the GE A4 geometry
(ball1 at the thesis' 12 vibration postures 5-8, 17-20, 29-32) checks the
model interface and what the thesis says about a2 and theta01 (Figure 3.13).
"""

from __future__ import annotations

import numpy as np
import pytest

from bench.robot.a4 import a4_nominal, a4_posture_plan
from calib.errors import CalibInputError
from calib.frf.forms import convert_frf
from calib.kinematics.chain import site_positions
from calib.kinematics.jacobian import site_jacobian as kin_site_jacobian
from calib.static.identify import identify
from calib.static.measurements import MeasurementSet
from calib.static.residuals import Problem
from calib.vibration.decompose import decompose, measured_site_jacobian
from calib.vibration.postures import matrix_weighted_truth, stack_postures

N_ROWS, N_PAR, N_FREQ = 36, 5, 200
#: column scales as a unit change would give them (m/in, m/deg, ...)
SCALES = np.array([1.0, 0.0254, 3.0, 0.2, 0.5])
FREQ = np.linspace(1.0, 100.0, N_FREQ)  # Hz
THESIS_POSTURES = (5, 6, 7, 8, 17, 18, 19, 20, 29, 30, 31, 32)  # 1-based, Appendix B


def complex_normal(rng, shape, sigma=1.0):
    """Circular complex Gaussian with ``E|e|^2 = sigma^2``."""
    return sigma * (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / np.sqrt(2)


def random_case(seed=1, n=N_ROWS, m=N_PAR):
    rng = np.random.default_rng(seed)
    X = rng.standard_normal((n, m)) * SCALES[:m]
    delta = complex_normal(rng, (m, N_FREQ))
    return rng, X, delta


def sdof(f_hz, fn, zeta=0.02, static=1e-7):
    """Receptance-like single-DOF spectrum ``static / (1 - r^2 + 2 j zeta r)`` [SI / N]."""
    r = f_hz / fn
    return static / (1.0 - r**2 + 2j * zeta * r)


def rel_err(est, true):
    """Largest relative error per line, ``|est - true| / |true|`` over the parameters."""
    return np.max(np.linalg.norm(est - true, axis=0) / np.linalg.norm(true, axis=0))


# -- exact recovery ------------------------------------------------------------------------


def test_exact_recovery_without_noise():
    rng, X, delta = random_case()
    Y = X @ delta
    dec = decompose(X, Y)
    assert dec.spectra.shape == (N_PAR, N_FREQ) and dec.std.shape == (N_PAR, N_FREQ)
    assert rel_err(dec.spectra, delta) < 1e-12
    np.testing.assert_allclose(dec.explained, 1.0, atol=1e-12)
    assert np.max(np.abs(dec.residual)) < 1e-12 * np.max(np.abs(Y))
    assert dec.identifiable.all() and (dec.rank == N_PAR).all()
    assert (dec.dof == N_ROWS - N_PAR).all()
    # eq. 3.3 on the real and the imaginary parts separately is the same solve
    beta_re = np.linalg.solve(X.T @ X, X.T @ Y.real)
    beta_im = np.linalg.solve(X.T @ X, X.T @ Y.imag)
    assert rel_err(dec.spectra, beta_re + 1j * beta_im) < 1e-12

    # per-line coherence weights: still exact
    coherence = rng.uniform(0.5, 1.0, (N_ROWS, N_FREQ))
    dec_w = decompose(X, Y, weights=coherence)
    assert rel_err(dec_w.spectra, delta) < 1e-12
    # the per-line path agrees with the one-SVD path when weights do not vary per line
    w_row = rng.uniform(0.5, 2.0, N_ROWS)
    Yn = Y + complex_normal(rng, Y.shape, 0.01)
    a = decompose(X, Yn, weights=w_row)
    b = decompose(X, Yn, weights=np.repeat(w_row[:, None], N_FREQ, axis=1))
    assert rel_err(a.spectra, b.spectra) < 1e-12
    np.testing.assert_allclose(a.std, b.std, rtol=1e-10)
    np.testing.assert_allclose(a.explained, b.explained, rtol=1e-10)


def test_standard_errors_match_the_scatter():
    _, X, delta = random_case(seed=2)
    Y = X @ delta
    sigma = 0.05
    est, std = [], []
    for seed in range(300):
        rng = np.random.default_rng(1000 + seed)
        dec = decompose(X, Y + complex_normal(rng, Y.shape, sigma))
        est.append(dec.spectra)
        std.append(dec.std)
    est, std = np.array(est), np.array(std)
    spread = np.sqrt(np.mean(np.abs(est - delta) ** 2, axis=0))  # (N_PAR, N_FREQ)
    ratio = spread / std.mean(axis=0)
    # per parameter and line: 300 seeds leave a sampling error of 1 / (2 sqrt(300)) = 2.9 %
    # on each of the 1000 ratios, so all within 10 % would be a 3.4-sigma event for the
    # largest; ask for 99 % of them within 10 % and for the scatter of the ratios to be
    # that sampling error
    assert np.mean(np.abs(ratio - 1) < 0.1) >= 0.99
    assert np.std(ratio) < 0.035 and abs(np.median(ratio) - 1) < 0.01
    # pooled over the lines per parameter, much tighter
    pooled = np.sqrt(np.mean(spread**2, axis=1) / np.mean(std.mean(axis=0) ** 2, axis=1))
    np.testing.assert_allclose(pooled, 1.0, atol=0.03)
    # the standard errors are those of (X^T X)^-1 sigma^2
    theory = sigma * np.sqrt(np.diag(np.linalg.inv(X.T @ X)))
    np.testing.assert_allclose(std.mean(axis=(0, 2)), theory, rtol=0.02)
    # z-scores ~ N(0, 1) in the real and in the imaginary part
    z = np.sqrt(2) * (est - delta) / std
    for part in (z.real, z.imag):
        assert 0.9 < np.std(part) < 1.1
        assert abs(np.mean(part)) < 0.02


def test_per_line_weights_give_honest_standard_errors():
    """Inverse-variance weights that vary per line (coherence-like)."""
    rng, X, delta = random_case(seed=3)
    sigma = rng.uniform(0.01, 0.1, (N_ROWS, N_FREQ))
    W = 1.0 / sigma**2
    z = []
    for seed in range(100):
        r = np.random.default_rng(5000 + seed)
        dec = decompose(X, X @ delta + complex_normal(r, sigma.shape) * sigma, weights=W)
        z.append(np.sqrt(2) * dec.z_scores(delta))
    z = np.array(z)
    for part in (z.real, z.imag):
        assert 0.9 < np.std(part) < 1.1


# -- redundancy ----------------------------------------------------------------------------


def test_exactly_redundant_column_is_reported_and_tamed():
    rng, X4, delta = random_case(seed=4, m=4)
    c = -40.0
    X = np.column_stack([X4, c * X4[:, 0]])  # p5 = c p1: like a2 and theta01
    delta = np.vstack([delta, complex_normal(rng, (1, N_FREQ))])
    Y = X @ delta + complex_normal(rng, (N_ROWS, N_FREQ), 1e-3)
    dec = decompose(X, Y)
    rep = dec.identifiability
    assert rep.rank == 4
    assert rep.redundant_groups == [["p1", "p5"]]
    assert dec.identifiable.tolist() == [False, True, True, True, False]
    assert np.isnan(dec.std[[0, 4]]).all() and np.isfinite(dec.std[1:4]).all()
    (combo,) = dec.combinations
    np.testing.assert_allclose(combo.coefficients, [1.0, c], rtol=1e-10)
    assert combo.label == "p1 - 40 p5"
    truth = delta[0] + c * delta[4]
    # minimum norm in scaled coordinates: both take half of the combination
    np.testing.assert_allclose(dec.spectra[0], combo.spectrum / 2, rtol=1e-10)
    np.testing.assert_allclose(c * dec.spectra[4], combo.spectrum / 2, rtol=1e-10)
    assert np.all(np.abs(dec.spectra[0]) <= np.abs(combo.spectrum))
    assert np.all(np.abs(c * dec.spectra[4]) <= np.abs(combo.spectrum))
    # the combination is what the data determine: the true one, within its own std
    zc = (combo.spectrum - truth) / combo.std
    assert np.sqrt(np.mean(np.abs(zc) ** 2)) < 1.3
    # ... and it is exactly the first parameter of the model without the redundant column
    reduced = decompose(X4, Y)
    np.testing.assert_allclose(combo.spectrum, reduced.spectra[0], rtol=1e-9)
    np.testing.assert_allclose(combo.std, reduced.std[0], rtol=1e-9)
    np.testing.assert_allclose(dec.spectra[1:4], reduced.spectra[1:], rtol=1e-9)
    # noise free: the combination's spectrum equals the true combination
    exact = decompose(X, X @ delta)
    assert rel_err(exact.combinations[0].spectrum[None], truth[None]) < 1e-12
    assert rel_err(exact.spectra[1:4], delta[1:4]) < 1e-12
    # file units change the written coefficients, not the SI spectrum
    f = np.array([0.0254, 1.0, 1.0, 1.0, np.pi / 180])
    dec_f = decompose(X, Y, unit_factors=f, names=("a2", "b", "c", "d", "theta01"))
    (cf,) = dec_f.combinations
    np.testing.assert_allclose(cf.coefficients, [1.0, c * (np.pi / 180) / 0.0254], rtol=1e-10)
    np.testing.assert_allclose(cf.coefficients_si, [1.0, c], rtol=1e-10)
    np.testing.assert_allclose(cf.spectrum, combo.spectrum, rtol=1e-12)


def test_near_redundant_column_is_ill_conditioned():
    """Thesis Figure 3.13: a nearly redundant parameter blows the estimates up.

    p1 hardly vibrates (like a lateral dimension), the others do; the data carry
    1 % noise. Adding p4, nearly parallel to p1, leaves the selection full rank
    but amplifies the noise along the weak direction by ``1 / s_min``.
    """
    rng = np.random.default_rng(5)
    X3 = rng.standard_normal((N_ROWS, 3)) * SCALES[:3]
    delta3 = complex_normal(rng, (3, N_FREQ)) * np.array([[1e-3], [1.0], [1.0]])
    q = np.linalg.qr(np.column_stack([X3, rng.standard_normal(N_ROWS)]))[0][:, 3]
    u1 = X3[:, 0] / np.linalg.norm(X3[:, 0])
    Y = X3 @ delta3 + complex_normal(rng, (N_ROWS, N_FREQ), 0.01)
    d3 = decompose(X3, Y)
    truth4 = np.vstack([delta3, np.zeros((1, N_FREQ))])
    out = {}
    for rho in (0.9999, 0.999999):
        col = 50.0 * np.linalg.norm(X3[:, 0]) * (rho * u1 + np.sqrt(1 - rho**2) * q)
        d4 = decompose(np.column_stack([X3, col]), Y)  # cosine of columns 1 and 4 = rho
        rep = d4.identifiability
        assert rep.rank == 4 and not rep.groups  # full rank: nothing is "redundant"
        # condition number ~ sqrt((1 + rho) / (1 - rho)) for a pair of unit columns
        assert rep.condition_number == pytest.approx(np.sqrt((1 + rho) / (1 - rho)), rel=0.05)
        # the errors are large, but honest: consistent with the reported std
        z = d4.z_scores(truth4)
        assert 0.8 < np.sqrt(np.mean(np.abs(z) ** 2)) < 1.25
        out[rho] = (
            rep.condition_number,
            np.mean(np.abs(d4.spectra[0])) / np.mean(np.abs(d3.spectra[0])),
            np.mean(d4.std[0]) / np.mean(d3.std[0]),
        )
    # correlation 0.9999 gives a condition number of only ~141: flag > 1e3 needs 1 - 1e-6
    assert out[0.9999][0] < 1e3 < out[0.999999][0]
    # |p1| grows by about two orders of magnitude at 0.9999 and nearly three at 1 - 1e-6,
    # its std likewise (x 70 and x 700)
    assert out[0.9999][1] > 30 and out[0.999999][1] > 300
    assert out[0.9999][2] > 50 and out[0.999999][2] > 500
    # the well-separated parameters are hardly affected
    np.testing.assert_allclose(
        np.mean(d4.std[1:3], axis=1), np.mean(d3.std[1:3], axis=1), rtol=0.05
    )


# -- the A4 --------------------------------------------------------------------------------


def a4_problem(params, theta=None, site="ball1"):
    model = a4_nominal()
    if theta is None:
        theta = a4_posture_plan()[[p - 1 for p in THESIS_POSTURES]]
    V = model.readings_for(theta)
    n = len(V)
    pos = site_positions(model, V, site)
    data = MeasurementSet(tuple(f"P{i}" for i in range(n)), (site,) * n, V, pos)
    est = tuple(model.parameter(p).index for p in params)
    return model, Problem(model, data, est, use_attitude=False)


@pytest.fixture(scope="module")
def a4_abc():
    return a4_problem(("a2", "b2", "c2"))


def test_site_jacobian_is_in_metres(a4_abc):
    model, prob = a4_abc
    X = measured_site_jacobian(prob)
    assert X.shape == (3 * len(THESIS_POSTURES), 3)
    # Problem.jacobian is SI: its position rows are these rows, and the kinematics' ones
    np.testing.assert_array_equal(X, prob.jacobian(prob.initial()))
    J = kin_site_jacobian(model, prob.data.readings, "ball1", params=["a2", "b2", "c2"])
    np.testing.assert_allclose(X, J.reshape(-1, 3), rtol=1e-14)
    # against central differences of the site positions in metres
    V = prob.data.readings
    for col, j in enumerate(prob.estimate):
        h = 1e-6
        p = model.vector()
        up, dn = p.copy(), p.copy()
        up[j] += h
        dn[j] -= h
        d = (
            site_positions(model.with_vector(up), V, "ball1")
            - site_positions(model.with_vector(dn), V, "ball1")
        ) / (2 * h)
        np.testing.assert_allclose(X[:, col], d.ravel(), atol=1e-8)


def test_site_jacobian_from_a_calibration_result(a4_abc):
    model, prob = a4_abc
    res = identify(model, prob.data, params=list(prob.estimate), use_attitude=False)
    X = measured_site_jacobian(res)
    np.testing.assert_allclose(
        X, measured_site_jacobian(res.problem, res.model.vector()[[6, 7, 8]])
    )
    # result.X is weighted (unit weights here) and SI: at the solution it is this Jacobian
    np.testing.assert_allclose(res.X, X, rtol=1e-8)
    with pytest.raises(CalibInputError, match="expected 3 estimated"):
        measured_site_jacobian(prob, np.zeros(2))
    with pytest.raises(CalibInputError, match="Problem or CalibrationResult"):
        measured_site_jacobian(np.zeros((3, 3)))


def test_a4_twelve_postures_exact_recovery(a4_abc):
    model, prob = a4_abc
    X = measured_site_jacobian(prob)
    truth = np.array([sdof(FREQ, 26.0), sdof(FREQ, 48.0, static=5e-8), sdof(FREQ, 71.0)])
    # posture by posture, stacked as the thesis' 12 vibration postures
    Xs = [X[3 * p : 3 * p + 3] for p in range(12)]
    Ys = [Xp @ truth for Xp in Xs]
    Xst, Yst, W = stack_postures(Xs, Ys)
    assert W is None
    np.testing.assert_array_equal(Xst, X)
    f = model.unit_factors()[list(prob.estimate)]
    dec = decompose(Xst, Yst, names=("a2", "b2", "c2"), unit_factors=f)
    assert dec.identifiable.all() and not dec.combinations
    assert rel_err(dec.spectra, truth) < 1e-12
    np.testing.assert_allclose(np.abs(dec.spectrum("a2")), np.abs(truth[0]), rtol=1e-12)
    # the resonances sit where they were put
    peaks = [FREQ[np.argmax(np.abs(dec.spectrum(p)))] for p in ("a2", "b2", "c2")]
    np.testing.assert_allclose(peaks, [26.0, 48.0, 71.0], atol=0.5)


def test_a4_theta01_with_a2_is_correlated_not_redundant():
    """What the numbers say about thesis Figure 3.13 on this geometry.

    theta01 moves ball1 by ``z x r`` (r from the waist axis), a2 by a fixed
    vector of the upper-arm frame. They would be exactly redundant (with b2)
    only if the arm beyond the upper arm kept its shape, i.e. theta2 and theta4
    fixed. The thesis' vibration postures mirror the elbow (+-72 deg) and turn
    the wrist, so on ball1's position the selection (a2, b2, c2, theta01) is full
    rank and well conditioned (condition number 3.8); a2 and theta01 columns
    have cosine -0.87 (std of a2 about doubled, not a thousandfold).
    """
    sel = ("a2", "b2", "c2", "theta01")
    model, prob = a4_problem(sel)
    X = measured_site_jacobian(prob)
    f = model.unit_factors()[list(prob.estimate)]
    truth = np.array(
        [sdof(FREQ, 26.0), sdof(FREQ, 48.0), sdof(FREQ, 71.0), np.zeros(N_FREQ, complex)]
    )
    dec = decompose(X, X @ truth, names=sel, unit_factors=f)
    rep = dec.identifiability
    assert rep.rank == 4 and rep.identifiable.all() and not rep.groups
    assert 3.5 < rep.condition_number < 4.0
    cos = X[:, 0] @ X[:, 3] / np.linalg.norm(X[:, 0]) / np.linalg.norm(X[:, 3])
    assert -0.88 < cos < -0.86
    assert rel_err(dec.spectra[:3], truth[:3]) < 1e-12
    assert np.max(np.abs(dec.spectra[3])) < 1e-12 * np.max(np.abs(truth))
    # std inflation of a2 by adding theta01: 1 / sqrt(1 - cos^2) ~ 2
    std3 = np.sqrt(np.linalg.inv(X[:, :3].T @ X[:, :3])[0, 0])
    std4 = np.sqrt(np.linalg.inv(X.T @ X)[0, 0])
    assert 1.8 < std4 / std3 < 2.2

    # with the elbow and the wrist held, theta01 is exactly redundant with a2 and b2
    theta = a4_posture_plan()[[p - 1 for p in THESIS_POSTURES]]
    theta[:, 1], theta[:, 3] = theta[0, 1], theta[0, 3]
    _, held = a4_problem(sel, theta)
    dec_h = decompose(measured_site_jacobian(held), np.zeros((36, 1)), names=sel, unit_factors=f)
    assert dec_h.identifiability.rank == 3
    assert dec_h.identifiability.redundant_groups == [["a2", "b2", "theta01"]]
    labels = [c.label for c in dec_h.combinations]
    assert labels == ["a2 - 0.3071 theta01", "b2 - 0.2069 theta01"]  # in/deg
    # with the elbow held but the wrist turning, the 2.5 in ball offset separates them
    theta = a4_posture_plan()[[p - 1 for p in THESIS_POSTURES]]
    theta[:, 1] = theta[0, 1]
    _, wrist = a4_problem(sel, theta)
    rep_w = decompose(measured_site_jacobian(wrist), np.zeros((36, 1)), names=sel).identifiability
    assert rep_w.rank == 4 and 20 < rep_w.condition_number < 30


# -- several postures, several truths -------------------------------------------------------


def test_matrix_weighted_truth(a4_abc):
    _, prob = a4_abc
    X = measured_site_jacobian(prob)
    Xs = [X[3 * p : 3 * p + 3] for p in range(12)]
    base = np.array([sdof(FREQ, 26.0), sdof(FREQ, 48.0), sdof(FREQ, 71.0)])
    same = matrix_weighted_truth(Xs, [base] * 12)
    assert rel_err(same.spectra, base) < 1e-12
    assert np.all(same.spread <= 1e-14 * np.abs(base))
    assert same.n_postures == 12

    # each posture its own truth: the structure and the force path change
    rng = np.random.default_rng(7)

    def posture_truths(n_par):
        statics = (1e-7, 1e-7, 1e-7, 2.5e-7)[:n_par]
        return [
            np.array(
                [
                    sdof(FREQ, fn * rng.uniform(0.95, 1.05), static=rng.uniform(0.5, 2) * st)
                    for fn, st in zip((26.0, 48.0, 71.0, 37.0), statics, strict=False)
                ]
            )
            for _ in range(12)
        ]

    def stacked_estimate(Xs, truths, ws=None):
        Ys = [Xp @ t for Xp, t in zip(Xs, truths, strict=True)]
        Xst, Yst, W = stack_postures(Xs, Ys, ws)
        return decompose(Xst, Yst, weights=W), W

    truths = posture_truths(3)
    mw = matrix_weighted_truth(Xs, truths)
    dec, _ = stacked_estimate(Xs, truths)
    assert rel_err(dec.spectra, mw.spectra) < 1e-10
    assert np.all(mw.spread > 0) and rel_err(mw.spectra, truths[0]) > 1e-2
    # a2, b2, c2 translate along the axes of the upper-arm frame: every posture's block
    # is the rotation R1(theta1), X_p^T X_p = I, and the matrix-weighted average is the
    # plain mean of the postures' truths
    for Xp in Xs:
        np.testing.assert_allclose(Xp.T @ Xp, np.eye(3), atol=1e-14)
    assert rel_err(mw.spectra, mw.mean) < 1e-12

    # with theta01 the postures weigh differently (its column depends on the elbow)
    _, prob4 = a4_problem(("a2", "b2", "c2", "theta01"))
    X4 = measured_site_jacobian(prob4)
    Xs4 = [X4[3 * p : 3 * p + 3] for p in range(12)]
    truths4 = posture_truths(4)
    mw4 = matrix_weighted_truth(Xs4, truths4)
    dec4, _ = stacked_estimate(Xs4, truths4)
    assert rel_err(dec4.spectra, mw4.spectra) < 1e-10
    assert rel_err(mw4.spectra, mw4.mean) > 1e-2

    # per-line weights per posture (coherence), mixed with per-row and no weights
    ws = [rng.uniform(0.3, 1.0, (3, N_FREQ)) for _ in range(10)] + [np.ones(3), None]
    mw_w = matrix_weighted_truth(Xs4, truths4, ws)
    dec_w, W = stacked_estimate(Xs4, truths4, ws)
    assert W.shape == (36, N_FREQ)
    assert rel_err(dec_w.spectra, mw_w.spectra) < 1e-10
    assert rel_err(mw_w.spectra, mw4.spectra) > 1e-3


def test_matrix_weighted_truth_redundant_selection_matches_decompose():
    rng, X4, _ = random_case(seed=8, m=4)
    X = np.column_stack([X4, 3.0 * X4[:, 1]])
    Xs = [X[6 * p : 6 * p + 6] for p in range(6)]
    truths = [complex_normal(rng, (5, N_FREQ)) for _ in range(6)]
    mw = matrix_weighted_truth(Xs, truths)
    Xst, Yst, _ = stack_postures(Xs, [Xp @ t for Xp, t in zip(Xs, truths, strict=True)])
    assert rel_err(decompose(Xst, Yst).spectra, mw.spectra) < 1e-10


# -- inputs --------------------------------------------------------------------------------


def test_receptance_from_inertance_and_nan_at_zero_weight():
    f = np.array([0.0, 10.0, 20.0])
    H = np.array([[1.0 + 1j, 2.0, -3.0j]])
    R = convert_frf(H, f, from_form="inertance", to_form="receptance")
    np.testing.assert_allclose(R[0, 1:], H[0, 1:] / -((2 * np.pi * f[1:]) ** 2))
    assert np.isnan(R[0, 0])
    # the DC line of a receptance is NaN: accepted only with zero weight there
    _, X, delta = random_case(seed=9, m=2)
    A = (X @ delta[:, :3]) * -((2 * np.pi * f) ** 2)  # inertance of the coordinates
    Y = convert_frf(A, f, from_form="inertance", to_form="receptance")
    with pytest.raises(CalibInputError, match="0 Hz"):
        decompose(X, Y)
    W = np.ones(Y.shape)
    W[:, 0] = 0.0
    dec = decompose(X, Y, weights=W)
    assert rel_err(dec.spectra[:, 1:], delta[:, 1:3]) < 1e-12
    assert np.isnan(dec.std[:, 0]).all() and dec.rank[0] == 0 and np.isnan(dec.explained[0])
    assert np.isnan(dec.residual[:, 0]).all()


def test_clear_errors():
    _, X, delta = random_case(seed=10)
    Y = X @ delta
    with pytest.raises(CalibInputError, match=r"spectra: expected shape \(36, n_freq\)"):
        decompose(X, Y[:-1])
    with pytest.raises(CalibInputError, match="jacobian: expected a real matrix"):
        decompose(X + 0j, Y)
    with pytest.raises(CalibInputError, match="weights: expected shape"):
        decompose(X, Y, weights=np.ones(5))
    with pytest.raises(CalibInputError, match=">= 0"):
        decompose(X, Y, weights=-np.ones(N_ROWS))
    with pytest.raises(CalibInputError, match="names: expected one per Jacobian column"):
        decompose(X, Y, names=("a", "b"))
    with pytest.raises(CalibInputError, match="unit_factors"):
        decompose(X, Y, unit_factors=np.zeros(N_PAR))
    with pytest.raises(CalibInputError, match="not in the decomposition"):
        decompose(X, Y).spectrum("a2")
    with pytest.raises(CalibInputError, match=r"jacobians\[1\]: 4 parameter columns"):
        stack_postures([X, X[:, :4]], [Y, Y])
    with pytest.raises(CalibInputError, match=r"truths\[0\]: expected shape"):
        matrix_weighted_truth([X], [delta[:3]])


# -- standard errors from the measured noise ------------------------------------------------


def block_noise_case(seed, *, n_post=12, m=4, n_freq=300, nu=6, spread=30.0):
    """Postures with their own truths, correlated block noise and its estimate from nu draws.

    Returns the per-posture Jacobians, the stacked spectra, the estimated and the true
    block covariances, per-line weights and the matrix-weighted truth.
    """
    rng = np.random.default_rng(seed)
    Xs = [rng.standard_normal((3, m)) * SCALES[:m] for _ in range(n_post)]
    mean = complex_normal(rng, (m, n_freq))
    truths = [mean + spread * complex_normal(rng, (m, n_freq)) for _ in range(n_post)]
    # per posture and line a random Hermitian covariance with correlations ~0.8
    L = complex_normal(rng, (n_post, 3, 3, n_freq)) + 2.0 * np.eye(3)[None, :, :, None]
    L = L * rng.uniform(0.5, 2.0, (n_post, 1, 1, n_freq))
    cov = np.einsum("pikf,pjkf->pijf", L, np.conj(L))
    cov = cov + np.ones((1, 3, 3, 1)) * np.einsum("piif->pf", cov).real[:, None, None] / 3

    def draw(shape):
        e = complex_normal(rng, (n_post, 3, *shape, n_freq))
        ch = np.moveaxis(np.linalg.cholesky(np.moveaxis(cov, 3, 1)), 1, 3)  # (p, 3, 3, f)
        return np.einsum("pikf,pk...f->pi...f", ch, e)

    noise = draw(())
    Y = np.concatenate(
        [Xp @ t + noise[p] for p, (Xp, t) in enumerate(zip(Xs, truths, strict=True))]
    )
    scatter = draw((nu,))
    est = np.einsum("pikf,pjkf->pijf", scatter, np.conj(scatter)) / nu
    w = rng.uniform(0.3, 1.0, (3 * n_post, n_freq))
    mw = matrix_weighted_truth(Xs, truths, [w[3 * p : 3 * p + 3] for p in range(n_post)])
    return np.concatenate(Xs), Y, est, cov, w, mw, truths


def z_rms(dec, truth):
    return np.sqrt(np.mean(np.abs(dec.z_scores(truth)) ** 2, axis=1))


def test_measured_noise_gives_honest_standard_errors_about_the_matrix_weighted_truth():
    """Item 4 of issue 11: the residual scatter holds the posture variation, the noise does not.

    Every posture has its own truth (30x the noise in spread), the noise of each
    posture's three rows is correlated (the shared force channel, a rotation) and
    its covariance is estimated from nu = 6 complex draws, per line. With that
    estimate the standard errors make |z| about the matrix-weighted truth F(2, 2 nu_eff)
    per line, its rms within the range a correct estimator stays in; the residual's
    standard errors overstate the error many times (what calbench run saw: 0.14-0.31).
    """
    from calib.vibration.noise import z_rms_range

    X, Y, est, cov, w, mw, _ = block_noise_case(11)
    dec = decompose(X, Y, weights=w, noise=est, noise_dof=6)
    assert (dec.std_dof > 6).all() and (dec.std_dof <= 12 * 6 + 1e-9).all()
    z = z_rms(dec, mw.spectra)
    for j in range(4):
        lo, hi = z_rms_range(dec.std_dof[j])
        assert lo < z[j] < hi, (j, z[j], lo, hi)
    # the residual holds the posture variation: ~spread^2 times the noise
    assert np.median(dec.noise_ratio) > 100
    z_res = np.sqrt(np.mean(np.abs((dec.spectra - mw.spectra) / dec.std_residual) ** 2, axis=1))
    assert np.all(z_res < 0.2)
    # known covariance: infinite degrees of freedom, |z|^2 ~ chi2(2) / 2
    known = decompose(X, Y, weights=w, noise=cov)
    assert np.isinf(known.std_dof).all()
    for j, zj in enumerate(z_rms(known, mw.spectra)):
        lo, hi = z_rms_range(known.std_dof[j])
        assert lo < zj < hi, (j, zj)
    # one truth for all postures: the residual is noise, and its expectation is right
    rng = np.random.default_rng(12)
    Xs = [X[3 * p : 3 * p + 3] for p in range(12)]
    t = complex_normal(rng, (4, Y.shape[1]))
    ch = np.moveaxis(np.linalg.cholesky(np.moveaxis(cov, 3, 1)), 1, 3)
    e = np.einsum("pikf,pkf->pif", ch, complex_normal(rng, (12, 3, Y.shape[1])))
    same = decompose(X, np.concatenate([Xp @ t + e[p] for p, Xp in enumerate(Xs)]), noise=cov)
    # mean of (chi2 with 2 (36 - 4) dof) / (2 (36 - 4)) over 300 lines: 1 +- 0.01
    assert abs(np.mean(same.noise_ratio) - 1) < 0.04
    # variances of independent rows are the diagonal blocks of size 1
    diag = np.concatenate([np.einsum("iif->if", c).real for c in cov])
    a = decompose(X, Y, weights=w, noise=diag)
    b = decompose(X, Y, weights=w, noise=diag.astype(complex)[:, None, None, :])
    np.testing.assert_allclose(a.std, b.std, rtol=1e-12)
    # ... which here ignore the correlations and are wrong
    bad = z_rms(a, mw.spectra)
    assert any(
        not (z_rms_range(a.std_dof[j])[0] < bad[j] < z_rms_range(a.std_dof[j])[1]) for j in range(4)
    )
    with pytest.raises(CalibInputError, match="noise: expected shape"):
        decompose(X, Y, noise=np.ones((5, 3, 3, Y.shape[1])))


def test_measured_noise_on_one_svd_path_and_combinations():
    """Weights per row (one SVD for all lines) and a redundant pair: the same sandwich."""
    from calib.vibration.noise import z_rms_range

    X, Y, est, cov, w, _, truths = block_noise_case(13, m=3)
    Xr = np.column_stack([X, 2.0 * X[:, 0]])  # p4 = 2 p1: only p1 + 2 p4 is identifiable
    per_row = decompose(X, Y, noise=cov)
    per_line = decompose(X, Y, weights=np.ones_like(w), noise=cov)
    np.testing.assert_allclose(per_row.std, per_line.std, rtol=1e-10)
    np.testing.assert_allclose(per_row.noise_ratio, per_line.noise_ratio, rtol=1e-10)
    dec = decompose(Xr, Y, noise=est, noise_dof=6)
    (c,) = dec.combinations
    np.testing.assert_allclose(c.spectrum, per_row.spectra[0], rtol=1e-9)
    np.testing.assert_allclose(c.std, decompose(X, Y, noise=est, noise_dof=6).std[0], rtol=1e-9)
    mwp = matrix_weighted_truth([X[3 * p : 3 * p + 3] for p in range(12)], truths)  # unweighted
    z = np.abs(c.spectrum - mwp.spectra[0]) / c.std
    assert np.all(c.std_dof > 6)
    lo, hi = z_rms_range(c.std_dof)
    assert lo < np.sqrt(np.mean(z**2)) < hi


def test_z_rms_range_covers_what_it_claims():
    """Monte Carlo: rms of |z| over lines of F(2, 2 nu) draws falls outside each end with alpha."""
    from calib.vibration.noise import z_rms_range

    rng = np.random.default_rng(14)
    nu = np.r_[rng.uniform(3.0, 30.0, 150), np.full(50, np.inf)]
    trials = 20000
    chi_num = rng.chisquare(2, (trials, nu.size)) / 2
    chi_den = np.where(
        np.isinf(nu),
        1.0,
        rng.chisquare(2 * np.where(np.isinf(nu), 1, nu), (trials, nu.size))
        / (2 * np.where(np.isinf(nu), 1, nu)),
    )
    rms = np.sqrt(np.mean(chi_num / chi_den, axis=1))
    for alpha in (0.05, 0.01, 0.003):
        lo, hi = z_rms_range(nu, alpha)
        # binomial scatter of the share over 20000 trials: sqrt(alpha / 20000) ~ 0.0016
        assert abs(np.mean(rms > hi) - alpha) < 0.35 * alpha + 0.002, alpha
        assert abs(np.mean(rms < lo) - alpha) < 0.35 * alpha + 0.002, alpha
    # known noise: the mean of L draws of chi2(2) / 2 is chi2(2 L) / (2 L), exactly
    from scipy import stats

    lo, hi = z_rms_range(np.full(180, np.inf), 1e-3)
    assert lo**2 == pytest.approx(stats.chi2.ppf(1e-3, 360) / 360, rel=1e-10)
    assert hi**2 == pytest.approx(stats.chi2.ppf(1 - 1e-3, 360) / 360, rel=1e-10)
    assert np.isnan(z_rms_range(np.array([2.0, 10.0]))).all()


def test_frf_noise_covariance_between_outputs():
    """Diagonal = the robust method's variances; the cross terms match a Monte Carlo.

    Two outputs of one system share the force channel, whose noise makes their FRF
    errors correlated; each output has its own sensor noise too. Over 300 repeated
    tests the scatter of the estimated FRFs (covariance between the outputs, line by
    line) must equal the mean of the estimated covariances, within the Monte Carlo
    error (1 / sqrt(300) ~ 6 % of each line's, less over 10 lines).
    """
    from calib.frf.covariance import frf_noise_covariance
    from calib.frf.robust import estimate_frf_realizations

    rng = np.random.default_rng(15)
    N, M, P, lines = 64, 3, 3, np.arange(1, 11)
    h = np.array([1.0 + 0.5j, -0.3 + 2.0j])[:, None] / (1 + 0.1j * lines)[None]
    Hs, covs, totals = [], [], []
    for _ in range(300):
        X = np.zeros((M, N // 2 + 1), complex)
        X[:, lines] = np.exp(2j * np.pi * rng.uniform(size=(M, lines.size)))
        f_true = np.fft.irfft(X, n=N)
        Yt = np.zeros((M, 2, N // 2 + 1), complex)
        Yt[:, :, lines] = h[None] * X[:, None, lines]
        y_true = np.fft.irfft(Yt, n=N)
        f = np.tile(f_true, P) + 0.02 * rng.standard_normal((M, N * P))
        y = np.tile(y_true, P) + 0.02 * rng.standard_normal((M, 2, N * P))
        frf, nd = estimate_frf_realizations(f, y, 1.0, period=N, lines=lines)
        c = frf_noise_covariance(f, y, period=N, skip_periods=0, lines=lines)
        np.testing.assert_allclose(np.einsum("ool->ol", c.cov).real, nd.var_noise[:, lines])
        np.testing.assert_allclose(np.einsum("ool->ol", c.cov_total).real, nd.var_total[:, lines])
        assert c.dof == M * (P - 1) and c.dof_total == M - 1
        Hs.append(frf.H[:, lines])
        covs.append(c.cov)
        totals.append(c.cov_total)
    Hs = np.array(Hs)
    dH = Hs - Hs.mean(axis=0)
    mc = np.einsum("rol,rql->oql", dH, np.conj(dH)) / (len(Hs) - 1)
    for est in (np.mean(covs, axis=0), np.mean(totals, axis=0)):
        scale = np.sqrt(np.einsum("ool->ol", mc).real)
        norm = scale[:, None] * scale[None, :]
        assert np.max(np.abs(est - mc) / norm) < 0.25
        assert np.mean(np.abs(est - mc) / norm) < 0.08
    # the force noise correlates the outputs: the cross term is far from zero
    assert np.median(np.abs(mc[0, 1]) / np.sqrt(mc[0, 0].real * mc[1, 1].real)) > 0.3
