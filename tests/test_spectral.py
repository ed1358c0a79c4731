"""FRF estimation (calib.frf) against the exact FRF of a simulated 3-DOF structure.

The reference is a chain of three masses (1, 0.5, 0.8 kg) on springs to
ground, with modal damping of 2, 1.5 and 1 % (modes near 4.8, 16 and 35 Hz),
driven by a force on mass 1 and observed by the accelerations of all three
masses. The continuous model is discretized with a zero-order hold, so the
response of the simulation (scipy.signal.dlsim) to a periodic input is
exactly the discrete FRF ``C (zI - A)^-1 B + D`` at ``z = exp(j w / fs)``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy import linalg, signal

from bench.vibration.excitation import (
    band_limited_random,
    multisine,
    periodic_random,
    transient_periods,
)
from calib.frf import (
    FRFEstimate,
    antialias_lowpass,
    convert_frf,
    decimate,
    estimate_frf,
    estimate_frf_realizations,
)

FS = 256.0  # [Hz]
PERIOD = 512  # samples: 0.5 Hz lines, 2 s periods
F_MIN, F_MAX = 2.0, 60.0  # excited band [Hz]
MASSES = np.array([1.0, 0.5, 0.8])  # [kg]
SPRINGS = (2.5e3, 6e3, 1.2e4)  # ground-m1, m1-m2, m2-m3 [N/m]
ZETAS = np.array([0.02, 0.015, 0.01])


class Structure:
    """Three masses in a chain, force on mass 1, accelerations of all masses."""

    def __init__(self, fs: float = FS):
        k1, k2, k3 = SPRINGS
        M = np.diag(MASSES)
        K = np.array([[k1 + k2, -k2, 0.0], [-k2, k2 + k3, -k3], [0.0, -k3, k3]])
        w2, Phi = linalg.eigh(K, M)  # mass-normalized mode shapes
        self.omega_n = np.sqrt(w2)  # [rad/s]
        self.fn_hz = self.omega_n / (2 * np.pi)
        self.sigma = ZETAS * self.omega_n  # modal decay rates [1/s]
        C_damp = M @ Phi @ np.diag(2 * ZETAS * self.omega_n) @ Phi.T @ M
        Minv = np.linalg.inv(M)
        b = np.array([1.0, 0.0, 0.0])
        A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ K, -Minv @ C_damp]])
        B = np.concatenate([np.zeros(3), Minv @ b])[:, None]
        C = np.hstack([-Minv @ K, -Minv @ C_damp])  # accelerations
        D = (Minv @ b)[:, None]
        self.A = A
        self.fs = fs
        self.Ad, self.Bd, self.Cd, self.Dd, _ = signal.cont2discrete(
            (A, B, C, D), 1.0 / fs, method="zoh"
        )
        # antiresonances of the driving point: mass 1 held fixed
        self.antires_hz = np.sqrt(linalg.eigh(K[1:, 1:], M[1:, 1:], eigvals_only=True)) / (
            2 * np.pi
        )
        # zeros of every output [Hz]: the driving point's antiresonances, about
        # sqrt(k3 / m3) = 19.5 Hz for mass 2, none in the band for mass 3
        self.zeros_hz = []
        E = np.diag([1.0] * 6 + [0.0])  # zeros: finite generalized eigenvalues of the
        for i in range(3):  # Rosenbrock pencil [[A, B], [C_i, D_i]] - z E
            z = linalg.eigvals(np.block([[A, B], [C[i : i + 1], D[i : i + 1]]]), E)
            z = z[np.isfinite(z)]
            self.zeros_hz.append(np.unique(np.round(np.abs(z[z.imag > 1]) / (2 * np.pi), 6)))

    def frf(self, freq_hz) -> np.ndarray:
        """Exact discrete inertance [(m/s^2)/N], shape (3, n_freq)."""
        z = np.exp(2j * np.pi * np.asarray(freq_hz, dtype=float) / self.fs)
        eye = np.eye(self.Ad.shape[0])
        cols = [self.Cd @ np.linalg.solve(zi * eye - self.Ad, self.Bd) + self.Dd for zi in z]
        return np.hstack(cols)

    def simulate(self, force: np.ndarray) -> np.ndarray:
        """Accelerations [m/s^2], shape (3, n_samples), from rest."""
        _, y, _ = signal.dlsim((self.Ad, self.Bd, self.Cd, self.Dd, 1.0 / self.fs), force)
        return y.T


@pytest.fixture(scope="module")
def structure() -> Structure:
    return Structure()


@pytest.fixture(scope="module")
def periodic_run(structure):
    """A random-phase multisine, 20 periods after the transient, noise-free response."""
    ms = multisine(np.random.default_rng(7), fs=FS, period=PERIOD, f_min=F_MIN, f_max=F_MAX)
    skip = transient_periods(structure.sigma.min(), ms.period_s, tol=1e-10)
    force = ms.tile(skip + 20)
    return ms, skip, force, structure.simulate(force)


def _rel_mag_error(H_est, H_true):
    return (np.abs(H_est) - np.abs(H_true)) / np.abs(H_true)


def _nearest(freq_hz, targets):
    return np.array([np.argmin(np.abs(freq_hz - f)) for f in targets])


# ---------------------------------------------------------------- periodic, noise-free


def test_reference_structure(structure):
    np.testing.assert_allclose(structure.fn_hz, [4.836, 15.950, 35.062], atol=1e-3)
    np.testing.assert_allclose(structure.antires_hz, [9.830, 34.572], atol=1e-3)
    np.testing.assert_allclose(structure.zeros_hz[0], structure.antires_hz, rtol=1e-3)
    np.testing.assert_allclose(
        structure.zeros_hz[1], [np.sqrt(1.2e4 / 0.8) / (2 * np.pi)], rtol=1e-3
    )
    assert np.all(structure.zeros_hz[2] > 100)  # from the full modal damping matrix
    # the modal decay rates are the real parts of the continuous poles
    np.testing.assert_allclose(
        np.unique(np.round(-np.linalg.eigvals(structure.A).real, 10)), structure.sigma, rtol=1e-8
    )


def test_h1_noise_free_periodic_equals_discrete_frf(structure, periodic_run):
    ms, skip, force, y = periodic_run
    assert skip == 19  # exp(-0.6077 1/s * 19 * 2 s) = 9.6e-11 < 1e-10
    est = estimate_frf(force, y, FS, period=PERIOD, skip_periods=skip)
    np.testing.assert_array_equal(est.lines, ms.lines)
    np.testing.assert_allclose(est.freq_hz, np.arange(PERIOD // 2 + 1) * FS / PERIOD)
    L = est.lines
    H_true = structure.frf(est.freq_hz[L])
    rel = np.abs(est.H[:, L] - H_true) / np.abs(H_true)
    assert rel.max() < 1e-8  # measured 9e-12
    assert (est.n_averages, est.estimator, est.H.shape) == (20, "H1", (3, PERIOD // 2 + 1))
    off = np.setdiff1d(np.arange(est.freq_hz.size), L)
    assert np.all(np.isnan(est.H[:, off])) and np.all(np.isnan(est.coherence[:, off]))
    # a 1-D response is one output
    one = estimate_frf(force, y[1], FS, period=PERIOD, skip_periods=skip)
    np.testing.assert_array_equal(one.H[0], est.H[1])


def test_transient_decays_as_the_slowest_mode(structure, periodic_run):
    """Single-period H1 error after k periods follows exp(-sigma_min k T) (docs/facts.md)."""
    ms, skip, force, y = periodic_run
    decay = np.exp(-structure.sigma.min() * ms.period_s * np.arange(0, skip, 3))
    errors = []
    for k in range(0, skip, 3):
        seg = slice(k * PERIOD, (k + 1) * PERIOD)
        est = estimate_frf(force[seg], y[:, seg], FS, period=PERIOD, lines=ms.lines)
        H_true = structure.frf(est.freq_hz[ms.lines])
        errors.append(np.max(np.abs(est.H[:, ms.lines] - H_true) / np.abs(H_true)))
    errors = np.array(errors)
    assert errors[0] > 1.0
    assert np.all(np.diff(errors) < 0)
    assert np.all(errors[1:] < 10 * decay[1:]) and np.all(errors[1:] > 0.1 * decay[1:])


def test_h2_hv_equal_h1_and_coherence_is_one_noise_free(periodic_run):
    ms, skip, force, y = periodic_run
    est = {
        e: estimate_frf(force, y, FS, period=PERIOD, skip_periods=skip, estimator=e)
        for e in ("H1", "H2", "Hv")
    }
    L = ms.lines
    for e in ("H2", "Hv"):
        np.testing.assert_allclose(est[e].H[:, L], est["H1"].H[:, L], rtol=1e-9)
    np.testing.assert_allclose(est["H1"].coherence[:, L], 1.0, atol=1e-9)
    np.testing.assert_allclose(est["H1"].random_error()[:, L], 0.0, atol=1e-4)


def test_trailing_partial_period_is_ignored(periodic_run):
    _ms, skip, force, y = periodic_run
    n = (skip + 5) * PERIOD
    a = estimate_frf(force[:n], y[:, :n], FS, period=PERIOD, skip_periods=skip)
    b = estimate_frf(force[: n + 300], y[:, : n + 300], FS, period=PERIOD, skip_periods=skip)
    np.testing.assert_array_equal(a.H, b.H)
    assert a.n_averages == b.n_averages == 5


def test_periodic_spectra_scaling_matches_scipy_welch_boxcar(periodic_run):
    """One-sided densities: scipy's scaling with one rectangular block per period."""
    _ms, skip, force, y = periodic_run
    seg = slice(skip * PERIOD, None)
    est = estimate_frf(force[seg], y[:, seg], FS, period=PERIOD)
    kw = dict(fs=FS, window="boxcar", nperseg=PERIOD, noverlap=0, detrend=False)
    _, Gff = signal.welch(force[seg], **kw)
    _, Gyy = signal.welch(y[:, seg], axis=-1, **kw)
    _, Gfy = signal.csd(force[seg][None], y[:, seg], axis=-1, **kw)
    np.testing.assert_allclose(est.Gff, Gff, rtol=1e-10, atol=1e-12 * Gff.max())
    np.testing.assert_allclose(est.Gyy, Gyy, rtol=1e-10, atol=1e-12 * Gyy.max())
    np.testing.assert_allclose(est.Gfy, Gfy, rtol=1e-10, atol=1e-12 * np.abs(Gfy).max())
    # Parseval: the density integrates to the mean square (the multisine's rms is 1)
    assert np.sum(est.Gff) * FS / PERIOD == pytest.approx(1.0, rel=1e-12)


# ---------------------------------------------------------------- periodic, with noise


def test_h1_errors_consistent_with_bendat_piersol(structure, periodic_run):
    _ms, skip, force, y = periodic_run
    rng = np.random.default_rng(11)
    noisy = y + 0.02 * y.std(axis=1, keepdims=True) * rng.standard_normal(y.shape)
    est = estimate_frf(force, noisy, FS, period=PERIOD, skip_periods=skip)
    L = est.lines
    err = _rel_mag_error(est.H[:, L], structure.frf(est.freq_hz[L]))
    eps = est.random_error()[:, L]
    assert eps.min() < 0.01 and eps.max() > 0.1  # a real range of coherence
    assert np.mean(np.abs(err) < 2 * eps) >= 0.9  # measured 0.95
    assert 0.5 < np.sqrt(np.mean((err / eps) ** 2)) < 1.5  # measured 1.03


def test_h1_unbiased_h2_biased_at_antiresonance_hv_between(structure, periodic_run):
    """Response noise only: over 30 noise draws H1 averages to H, H2 is high by Gnn / Gyy."""
    ms, skip, force, y = periodic_run
    rng = np.random.default_rng(3)
    sd = 0.05 * y.std(axis=1, keepdims=True)
    clean = estimate_frf(force, y, FS, period=PERIOD, skip_periods=skip)
    f = clean.freq_hz
    near = np.flatnonzero(np.abs(f - structure.antires_hz[0]) < 0.6)  # 9.5, 10 Hz
    H_true = structure.frf(f[near])[0]
    G_nn = 2 * sd[0, 0] ** 2 / FS  # one-sided density of white noise
    bias_expected = G_nn / clean.Gyy[0, near]  # E|H2| / |H| - 1 = 1 / gamma^2 - 1
    h1, h2 = [], []
    for _ in range(30):
        noisy = y + sd * rng.standard_normal(y.shape)
        est = {
            e: estimate_frf(force, noisy, FS, period=PERIOD, skip_periods=skip, estimator=e)
            for e in ("H1", "H2", "Hv")
        }
        a1, a2, av = (np.abs(est[e].H[:, ms.lines]) for e in ("H1", "H2", "Hv"))
        assert np.all(a1 <= av * (1 + 1e-12)) and np.all(av <= a2 * (1 + 1e-12))
        np.testing.assert_allclose(np.angle(est["Hv"].H), np.angle(est["H1"].H), atol=1e-12)
        h1.append(est["H1"].H[0, near] / H_true - 1)
        h2.append(np.abs(est["H2"].H[0, near]) / np.abs(H_true) - 1)
    h1, h2 = np.array(h1), np.array(h2)
    assert np.all(bias_expected > 0.3)
    se1 = h1.std(axis=0) / np.sqrt(len(h1))
    assert np.all(np.abs(h1.mean(axis=0)) < 4 * se1)
    se2 = h2.std(axis=0) / np.sqrt(len(h2))
    assert np.all(h2.mean(axis=0) > 10 * se2)
    np.testing.assert_allclose(h2.mean(axis=0), bias_expected, rtol=0.3)


def test_coherence_drops_where_noise_dominates(structure, periodic_run):
    _ms, skip, force, y = periodic_run
    rng = np.random.default_rng(5)
    sd = 0.05 * y.std(axis=1, keepdims=True)
    clean = estimate_frf(force, y, FS, period=PERIOD, skip_periods=skip)
    est = estimate_frf(
        force, y + sd * rng.standard_normal(y.shape), FS, period=PERIOD, skip_periods=skip
    )
    L = est.lines
    snr = clean.Gyy[:, L] / (2 * sd**2 / FS)
    gamma2 = snr / (1 + snr)  # expected coherence
    coh = est.coherence[:, L]
    resonances = _nearest(est.freq_hz[L], structure.fn_hz)
    assert coh[0, resonances].min() > 0.99
    assert (snr < 1).sum() > 10
    assert coh[snr < 1].mean() < 0.6
    assert np.mean(np.abs(coh - gamma2)) < 0.05


# ---------------------------------------------------------------- random excitation (Welch)


def test_welch_recovers_frf_and_shows_peak_bias_with_short_segments(structure):
    rng = np.random.default_rng(0)
    n = 2**15 + 2**13
    force = band_limited_random(rng, fs=FS, n_samples=n, f_min=1.0, f_max=F_MAX)
    y = structure.simulate(force)
    long = estimate_frf(force, y, FS)
    assert long.freq_hz[1] == FS / 2**13  # default: largest 2**m with >= 8 segments
    assert long.n_averages == 9 and long.lines is None
    f = long.freq_hz
    H_true = structure.frf(f)
    for i in range(3):  # away from the resonances and from this output's zeros
        special = np.concatenate([structure.fn_hz, structure.zeros_hz[i]])
        away = (f > 2) & (f < 55) & np.all(np.abs(f[:, None] - special) > 2, axis=1)
        rel = np.abs(long.H[i, away] - H_true[i, away]) / np.abs(H_true[i, away])
        assert rel.max() < 0.05  # measured 1.4 %, median 0.05 %

    f_dense = np.linspace(4, 6, 20001)
    peak_true = np.abs(structure.frf(f_dense)[0]).max()
    short = estimate_frf(force, y, FS, nperseg=256)  # 1 Hz bins, 5 x the 0.19 Hz bandwidth
    peak = {}
    for name, est in (("long", long), ("short", short)):
        band = np.abs(est.freq_hz - structure.fn_hz[0]) < 1
        peak[name] = np.abs(est.H[0, band]).max() / peak_true
    assert 0.85 < peak["long"] < 1.1  # bias -2 %, random error ~5 % with 9 averages
    assert peak["short"] < 0.5  # measured 0.19: the documented underestimation
    # leakage also lowers the coherence at the resonance, without any noise
    assert short.coherence[0, np.argmin(np.abs(short.freq_hz - structure.fn_hz[0]))] < 0.5


def test_welch_matches_scipy_and_counts_segments():
    rng = np.random.default_rng(1)
    x = rng.standard_normal(5000)
    y = np.vstack([np.convolve(x, [1.0, 0.5], "same"), 2 * x])
    est = estimate_frf(x, y, 100.0, nperseg=512, overlap=0.25, window="hamming", detrend="constant")
    kw = dict(fs=100.0, window="hamming", nperseg=512, noverlap=128, detrend="constant")
    _, Gfy = signal.csd(x[None], y, axis=-1, **kw)
    _, Gff = signal.welch(x, **kw)
    np.testing.assert_allclose(est.Gfy, Gfy, rtol=1e-12)
    np.testing.assert_allclose(est.H, Gfy / Gff, rtol=1e-12)
    assert est.n_averages == (5000 - 128) // (512 - 128)
    np.testing.assert_allclose(est.H[1], 2.0, rtol=1e-12)
    np.testing.assert_allclose(est.coherence[1], 1.0, rtol=1e-12)


# ---------------------------------------------------------------- realizations


@pytest.fixture(scope="module")
def realizations(structure):
    rng = np.random.default_rng(21)
    skip = transient_periods(structure.sigma.min(), PERIOD / FS, tol=1e-6)
    n_periods = 6
    force = periodic_random(
        rng,
        fs=FS,
        period=PERIOD,
        f_min=F_MIN,
        f_max=F_MAX,
        n_periods=skip + n_periods,
        n_realizations=6,
    )
    y = np.stack([structure.simulate(u) for u in force])  # (6, 3, n)
    sd = 0.01 * y.std(axis=-1, keepdims=True)
    return rng, skip, force, y, sd


def test_realizations_noise_only_has_no_distortion(structure, realizations):
    rng, skip, force, y, sd = realizations
    noisy = y + sd * rng.standard_normal(y.shape)
    frf, nd = estimate_frf_realizations(force, noisy, FS, period=PERIOD, skip_periods=skip)
    L = nd.lines
    assert (nd.n_realizations, nd.n_periods, frf.n_averages) == (6, 6, 36)
    assert frf.estimator == "robust"
    # the noise variance of H is what white noise predicts: sd^2 P_s / (|F|^2 P M)
    F = np.fft.rfft(force[:, :PERIOD], axis=-1)[:, L]
    predicted = sd[0] ** 2 * PERIOD / np.mean(np.abs(F) ** 2, axis=0) / 36
    assert np.median(nd.var_noise[:, L] / predicted) == pytest.approx(1.0, abs=0.1)
    assert np.mean(nd.var_total[:, L] / nd.var_noise[:, L]) == pytest.approx(1.0, abs=0.2)
    assert np.mean(nd.var_distortion[:, L] / nd.var_noise[:, L]) < 0.5  # measured 0.21
    H_true = structure.frf(frf.freq_hz[L])
    # the noise variance describes the actual error: |dH|^2 / var is about exponential(1);
    # its estimate has 2 M (P - 1) = 60 degrees of freedom, so E = 60 / 58
    z = np.abs(frf.H[:, L] - H_true) ** 2 / nd.var_noise[:, L]
    assert np.mean(z) == pytest.approx(1.03, abs=0.2)


def test_realizations_static_nonlinearity_shows_distortion(realizations):
    rng, skip, force, y, sd = realizations
    cubic = y + 0.05 * y**3 / y.std(axis=-1, keepdims=True) ** 2
    noisy = cubic + sd * rng.standard_normal(y.shape)
    frf, nd = estimate_frf_realizations(force, noisy, FS, period=PERIOD, skip_periods=skip)
    L = nd.lines
    assert np.mean(nd.var_distortion[:, L] > nd.var_noise[:, L]) > 0.8
    linear, _ = estimate_frf_realizations(
        force, y + sd * rng.standard_normal(y.shape), FS, period=PERIOD, skip_periods=skip
    )
    # the distortions vary between realizations: the pooled coherence drops
    assert np.median(frf.coherence[:, L]) < np.median(linear.coherence[:, L]) - 0.01


def test_realizations_unexcited_lines_are_nan_without_warnings(realizations):
    rng, skip, force, y, sd = realizations
    noisy = y + sd * rng.standard_normal(y.shape)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        frf, nd = estimate_frf_realizations(force, noisy, FS, period=PERIOD, skip_periods=skip)
        err = frf.random_error()
    off = np.setdiff1d(np.arange(frf.freq_hz.size), nd.lines)
    assert off.size > 100 and 0 in off  # DC and the out-of-band lines
    for arr in (frf.H, frf.coherence, err, nd.var_noise, nd.var_total, nd.var_distortion):
        assert np.all(np.isnan(arr[:, off]))
        assert np.all(np.isfinite(arr[:, nd.lines]))
    assert nd.lines[0] == 4 and nd.lines[-1] == 120  # 2 Hz .. 60 Hz in 0.5 Hz steps


# ---------------------------------------------------------------- record and errors


def test_random_error_formula():
    n = 5
    coh = np.array([[0.9, 0.5, 1.0, 0.0, np.nan]])
    est = FRFEstimate(
        freq_hz=np.arange(n, dtype=float),
        H=np.ones((1, n)),
        coherence=coh,
        n_averages=10,
        estimator="H1",
        Gff=np.ones(n),
        Gyy=np.ones((1, n)),
        Gfy=np.ones((1, n)),
    )
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        eps = est.random_error()
    assert eps[0, 0] == pytest.approx(0.0745, abs=1e-4)  # docs/facts.md: 7.5 %
    assert eps[0, 1] == pytest.approx(np.sqrt(0.5 / (2 * 0.5 * 10)))
    assert eps[0, 2] == 0.0 and eps[0, 3] == np.inf and np.isnan(eps[0, 4])


def test_hv_matches_the_eigenvector_solution():
    """Hv is the principal eigenvector of the 2 x 2 spectral matrix [[Gff, Gfy], [Gyf, Gyy]]."""
    rng = np.random.default_rng(2)
    f = rng.standard_normal(4096)
    y = np.convolve(f, [0.3, -0.2, 0.1], "same") + 0.3 * rng.standard_normal(4096)
    f_noisy = f + 0.3 * rng.standard_normal(4096)
    est = estimate_frf(f_noisy, y, 10.0, nperseg=256, estimator="Hv")
    for k in (3, 50, 100):
        # E[z z^H] for z = [F, Y]: Gfy = E[conj(F) Y] is the lower off-diagonal entry
        S = np.array([[est.Gff[k], np.conj(est.Gfy[0, k])], [est.Gfy[0, k], est.Gyy[0, k]]])
        _, V = np.linalg.eigh(S)
        v = V[:, -1]  # [F, Y] direction of largest power
        assert est.H[0, k] == pytest.approx(v[1] / v[0], rel=1e-10)


def test_conversions_round_trip_and_dc_is_nan():
    freq = np.array([0.0, 0.5, 10.0, 100.0])
    H = np.array([[1 + 2j, 3 - 1j, -2j, 0.5], [2, 1j, 1, -1]])
    w = 2 * np.pi * freq
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mob = convert_frf(H, freq, from_form="inertance", to_form="mobility")
        rec = convert_frf(H, freq, from_form="inertance", to_form="receptance")
        back_m = convert_frf(mob, freq, from_form="mobility", to_form="inertance")
        back_r = convert_frf(rec, freq, from_form="receptance", to_form="inertance")
    assert np.all(np.isnan(mob[:, 0])) and np.all(np.isnan(rec[:, 0]))
    np.testing.assert_allclose(mob[:, 1:], H[:, 1:] / (1j * w[1:]), rtol=1e-15)
    np.testing.assert_allclose(rec[:, 1:], -H[:, 1:] / w[1:] ** 2, rtol=1e-15)
    np.testing.assert_allclose(back_m[:, 1:], H[:, 1:], rtol=1e-14)
    np.testing.assert_allclose(back_r[:, 1:], H[:, 1:], rtol=1e-14)
    inertance_of_h = convert_frf(H, freq, from_form="mobility", to_form="inertance")
    np.testing.assert_allclose(inertance_of_h[:, 0], 0.0)


def _fit_sines(x, t, freqs):
    A = np.column_stack([g(2 * np.pi * f * t) for f in freqs for g in (np.sin, np.cos)])
    c, *_ = np.linalg.lstsq(A, x, rcond=None)
    return c.reshape(-1, 2)  # (sin, cos) per frequency


def test_decimate_keeps_passband_and_suppresses_alias():
    fs, q = 1000.0, 4
    t = np.arange(4000) / fs
    x = np.sin(2 * np.pi * 10 * t) + np.sin(2 * np.pi * 200 * t)
    y = decimate(x, q)
    assert y.size == 1000
    t_new = np.arange(y.size) * q / fs
    keep = slice(26, -26)  # edge effects: (numtaps - 1) / (2 q) = 25 samples
    c = _fit_sines(y[keep], t_new[keep], [10.0, 50.0])  # 200 Hz aliases to 50 Hz at 250 Hz
    assert abs(np.hypot(*c[0]) - 1) < 1e-3
    assert abs(c[0, 1]) < 1e-6  # zero phase: no cosine part
    assert 20 * np.log10(np.hypot(*c[1])) < -60  # measured -108 dB
    # along another axis
    stack = np.stack([x, 2 * x], axis=1)
    np.testing.assert_allclose(decimate(stack, q, axis=0)[:, 1], 2 * y, rtol=1e-12)


def test_antialias_lowpass_zero_phase():
    fs = 1000.0
    t = np.arange(4000) / fs
    x = np.sin(2 * np.pi * 10 * t) + np.sin(2 * np.pi * 200 * t)
    y = antialias_lowpass(x, fs, 100.0)
    assert y.shape == x.shape
    keep = slice(250, -250)
    c = _fit_sines(y[keep], t[keep], [10.0, 200.0])
    assert abs(c[0, 0] - 1) < 1e-3 and abs(c[0, 1]) < 1e-6
    assert 20 * np.log10(np.hypot(*c[1])) < -60


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(fs=0.0), "fs"),
        (dict(fs=np.nan), "fs"),
        (dict(period=1), "period"),
        (dict(period=64.0), "period"),
        (dict(skip_periods=-1), "skip_periods"),
        (dict(skip_periods=100), "skip_periods"),
        (dict(estimator="H3"), "estimator"),
        (dict(window="hann"), "window"),
        (dict(detrend="linear"), "detrend"),
        (dict(nperseg=64), "nperseg"),
        (dict(lines=[1, 1]), "lines"),
    ],
)
def test_periodic_bad_arguments(kwargs, match):
    f = np.sin(np.arange(256.0))
    args = dict(fs=100.0, period=64) | kwargs
    with pytest.raises(ValueError, match=match):
        estimate_frf(f, 2 * f, **args)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(nperseg=1000), "nperseg"),
        (dict(overlap=1.0), "overlap"),
        (dict(detrend="quadratic"), "detrend"),
        (dict(window="no-such-window"), "window"),
        (dict(skip_periods=2), "skip_periods"),
        (dict(lines=[3]), "lines"),
    ],
)
def test_welch_bad_arguments(kwargs, match):
    f = np.sin(np.arange(512.0))
    with pytest.raises(ValueError, match=match):
        estimate_frf(f, 2 * f, 100.0, **kwargs)


def test_bad_data_named():
    f = np.sin(np.arange(256.0))
    bad = f.copy()
    bad[7] = np.nan
    with pytest.raises(ValueError, match="force: expected finite"):
        estimate_frf(bad, f, 100.0, period=64)
    with pytest.raises(ValueError, match="response: expected finite"):
        estimate_frf(f, np.vstack([f, np.where(f > 0.9, np.inf, f)]), 100.0, period=64)
    with pytest.raises(ValueError, match="response: expected shape"):
        estimate_frf(f, f[:-1], 100.0, period=64)
    with pytest.raises(ValueError, match="force: expected shape"):
        estimate_frf(np.vstack([f, f]), f, 100.0, period=64)
    with pytest.raises(ValueError, match=r"response: 60 samples are too few"):
        estimate_frf(f[:60], f[:60], 100.0)
    with pytest.raises(ValueError, match="force: the force is zero"):
        estimate_frf(np.zeros(256), f, 100.0, period=64)
    with pytest.raises(ValueError, match="force: expected real"):
        estimate_frf(f + 1j, f, 100.0, period=64)
    F2 = np.vstack([f, f])
    with pytest.raises(ValueError, match="force: expected at least 2 realizations"):
        estimate_frf_realizations(f[None], f[None], 100.0, period=64)
    with pytest.raises(ValueError, match="skip_periods: expected at least 2 periods"):
        estimate_frf_realizations(F2, F2, 100.0, period=64, skip_periods=3)
    with pytest.raises(ValueError, match="response: expected shape"):
        estimate_frf_realizations(F2, F2[:, None, :-1], 100.0, period=64)
    with pytest.raises(ValueError, match="H: expected the last axis"):
        convert_frf(np.ones(3), [0.0, 1.0], from_form="inertance", to_form="mobility")
    with pytest.raises(ValueError, match="freq_hz"):
        convert_frf(np.ones(2), [[0.0, 1.0]], from_form="inertance", to_form="receptance")
    with pytest.raises(ValueError, match="factor"):
        decimate(f, 0)
    with pytest.raises(ValueError, match="x: expected finite"):
        decimate(bad, 2)
    with pytest.raises(ValueError, match="cutoff_hz"):
        antialias_lowpass(f, 100.0, 45.0)


# ---------------------------------------------------------------- against scipy, vectorized


@pytest.mark.parametrize(
    ("window", "nperseg", "overlap", "detrend"),
    [
        (None, 256, 0.5, None),  # the default: Hann, computed in numpy
        ("hamming", 255, 0.25, "linear"),  # odd segment: no Nyquist line
        (("kaiser", 8.0), 300, 0.0, "constant"),
        ("boxcar", 128, 0.75, None),
    ],
)
def test_welch_spectra_equal_scipy_welch_and_csd_to_1e_12(window, nperseg, overlap, detrend):
    """One rfft of all segments and channels, cross-spectra by einsum: scipy's numbers."""
    rng = np.random.default_rng(7)
    f = rng.standard_normal(6000) + 0.3  # an offset for the detrending to remove
    y = np.vstack([np.convolve(f, [0.2, -1.0, 0.5], "same"), rng.standard_normal((4, 6000))])
    y += np.linspace(0.0, 2.0, 6000)  # a trend
    est = estimate_frf(f, y, 50.0, window=window, nperseg=nperseg, overlap=overlap, detrend=detrend)
    noverlap = min(round(overlap * nperseg), nperseg - 1)
    kw = dict(
        fs=50.0,
        window="hann" if window is None else window,
        nperseg=nperseg,
        noverlap=noverlap,
        detrend=False if detrend is None else detrend,
    )
    freq, Gff = signal.welch(f, **kw)
    _, Gyy = signal.welch(y, axis=-1, **kw)
    _, Gfy = signal.csd(f[None], y, axis=-1, **kw)
    np.testing.assert_array_equal(est.freq_hz, freq)
    for ours, ref in ((est.Gff, Gff), (est.Gyy, Gyy), (est.Gfy, Gfy)):
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    assert est.n_averages == (6000 - noverlap) // (nperseg - noverlap)


def test_periodic_spectra_equal_scipy_to_1e_12():
    """Periodic blocks (one rectangular block per period) against scipy, several outputs."""
    rng = np.random.default_rng(8)
    period, n_blocks = 400, 7
    f = rng.standard_normal(period * n_blocks)
    y = rng.standard_normal((5, period * n_blocks)) + f
    est = estimate_frf(f, y, 100.0, period=period, lines=np.arange(1, 150))
    kw = dict(fs=100.0, window="boxcar", nperseg=period, noverlap=0, detrend=False)
    _, Gff = signal.welch(f, **kw)
    _, Gyy = signal.welch(y, axis=-1, **kw)
    _, Gfy = signal.csd(f[None], y, axis=-1, **kw)
    for ours, ref in ((est.Gff, Gff), (est.Gyy, Gyy), (est.Gfy, Gfy)):
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_allclose(est.H[:, 1:150], (Gfy / Gff)[:, 1:150], rtol=1e-12)
