"""Excitation signals (bench.vibration.excitation): spectra, crest factors, seeds, settings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from bench.vibration.excitation import (
    Multisine,
    band_limited_random,
    choose_periodic_settings,
    multisine,
    periodic_random,
    transient_periods,
)

FS = 1024.0
PERIOD = 1024  # 1 Hz lines


def _spectrum(x: np.ndarray) -> np.ndarray:
    return np.abs(np.fft.rfft(x))


@pytest.mark.parametrize("phases", ["random", "schroeder"])
def test_multisine_flat_on_excited_lines_zero_elsewhere(phases):
    ms = multisine(
        np.random.default_rng(0),
        fs=FS,
        period=PERIOD,
        f_min=10,
        f_max=109.5,
        phases=phases,
        rms=2.5,
    )
    np.testing.assert_array_equal(ms.lines, np.arange(10, 110))
    np.testing.assert_allclose(ms.freq_hz, ms.lines * FS / PERIOD)
    X = _spectrum(ms.signal)
    np.testing.assert_allclose(X[ms.lines], X[ms.lines].mean(), rtol=1e-12)
    off = np.setdiff1d(np.arange(X.size), ms.lines)
    assert X[off].max() < 1e-12 * X[ms.lines].max()
    assert np.sqrt(np.mean(ms.signal**2)) == pytest.approx(2.5, rel=1e-14)
    assert ms.rms == pytest.approx(2.5, rel=1e-14)
    # flat amplitude A on F lines: rms = A sqrt(F / 2), and |X_k| = A period / 2
    A = 2.5 / math.sqrt(ms.lines.size / 2)
    np.testing.assert_allclose(X[ms.lines], A * PERIOD / 2, rtol=1e-12)


def test_band_edges_dc_and_nyquist():
    ms = multisine(np.random.default_rng(1), fs=100.0, period=100, f_min=0.0, f_max=50.0)
    np.testing.assert_array_equal(ms.lines, np.arange(1, 50))  # no DC, no Nyquist
    ms = multisine(np.random.default_rng(1), fs=100.0, period=200, f_min=1.0, f_max=2.0)
    np.testing.assert_array_equal(ms.lines, [2, 3, 4])  # both edges on the grid


def test_schroeder_phases_and_crest_factors():
    kw = dict(fs=FS, period=PERIOD, f_min=1, f_max=100)  # 100 lines
    sch = multisine(None, phases="schroeder", **kw)
    F = sch.lines.size
    k = np.arange(1, F + 1)
    phase = np.angle(np.fft.rfft(sch.signal)[sch.lines])
    expected = -k * (k - 1) * np.pi / F
    np.testing.assert_allclose(np.angle(np.exp(1j * (phase - expected))), 0.0, atol=1e-9)
    crest_random = [multisine(np.random.default_rng(seed), **kw).crest_factor for seed in range(10)]
    assert sch.crest_factor < 2.2  # measured 1.66
    assert np.mean(crest_random) > 2.5  # measured 3.1
    assert sch.crest_factor < min(crest_random)


def test_schroeder_general_formula_for_shaped_spectrum():
    amp = lambda f: 1.0 / f  # noqa: E731
    ms = multisine(
        None, fs=FS, period=PERIOD, f_min=5, f_max=200, phases="schroeder", amplitude_spectrum=amp
    )
    X = _spectrum(ms.signal)[ms.lines]
    np.testing.assert_allclose(X / X[0], ms.freq_hz[0] / ms.freq_hz, rtol=1e-10)
    p = (1 / ms.freq_hz) ** 2 / np.sum((1 / ms.freq_hz) ** 2)
    phi = np.array([-2 * np.pi * sum((k - l) * p[l] for l in range(k)) for k in range(p.size)])
    phase = np.angle(np.fft.rfft(ms.signal)[ms.lines])
    np.testing.assert_allclose(np.angle(np.exp(1j * (phase - phi))), 0.0, atol=1e-9)
    arr = multisine(
        None,
        fs=FS,
        period=PERIOD,
        f_min=5,
        f_max=200,
        phases="schroeder",
        amplitude_spectrum=amp(ms.freq_hz),
    )
    np.testing.assert_array_equal(arr.signal, ms.signal)


def test_seeds_reproduce_bit_for_bit():
    kw = dict(fs=FS, period=PERIOD, f_min=5, f_max=300)
    a = multisine(np.random.default_rng(42), **kw).signal
    b = multisine(np.random.default_rng(42), **kw).signal
    c = multisine(np.random.default_rng(43), **kw).signal
    assert a.tobytes() == b.tobytes()
    assert not np.allclose(a, c)
    kw = dict(fs=FS, n_samples=4096, f_min=5, f_max=300)
    assert (
        band_limited_random(np.random.default_rng(3), **kw).tobytes()
        == band_limited_random(np.random.default_rng(3), **kw).tobytes()
    )
    assert not np.allclose(
        band_limited_random(np.random.default_rng(3), **kw),
        band_limited_random(np.random.default_rng(4), **kw),
    )


def test_tile_and_period():
    ms = multisine(np.random.default_rng(0), fs=200.0, period=400, f_min=1, f_max=20)
    x = ms.tile(3)
    assert x.shape == (1200,)
    np.testing.assert_array_equal(x[400:800], ms.signal)
    assert ms.period_s == 2.0


def test_periodic_random_realizations():
    x = periodic_random(
        np.random.default_rng(5),
        fs=FS,
        period=256,
        f_min=10,
        f_max=100,
        n_periods=3,
        n_realizations=4,
        rms=0.5,
    )
    assert x.shape == (4, 768)
    np.testing.assert_array_equal(x[:, :256], x[:, 256:512])  # periodic
    np.testing.assert_allclose(np.sqrt(np.mean(x**2, axis=1)), 0.5, rtol=1e-12)
    X = np.fft.rfft(x[:, :256], axis=1)
    np.testing.assert_allclose(np.abs(X), np.abs(X[[0] * 4]), rtol=1e-9, atol=1e-12)  # same lines
    phases = np.angle(X[:, 10])
    assert np.unique(np.round(phases, 6)).size == 4  # independent phases


def test_band_limited_random_power_in_band():
    fs, f_min, f_max = 1000.0, 20.0, 200.0
    x = band_limited_random(
        np.random.default_rng(9), fs=fs, n_samples=2**16, f_min=f_min, f_max=f_max, rms=3.0
    )
    assert np.sqrt(np.mean(x**2)) == pytest.approx(3.0, rel=1e-12)
    f, G = signal.welch(x, fs=fs, window="hann", nperseg=1024, detrend=False)
    inside = (f >= f_min) & (f <= f_max)
    assert np.sum(G[~inside]) / np.sum(G) < 0.01
    X = np.abs(np.fft.rfft(x))  # over the whole record: exactly band-limited
    fr = np.fft.rfftfreq(x.size, 1 / fs)
    assert X[(fr < f_min) | (fr > f_max)].max() < 1e-10 * X.max()
    assert np.std(x) / 3.0 == pytest.approx(1.0, rel=1e-3)  # zero mean


def test_transient_periods_formula():
    # docs/facts.md: slowest decay 0.82 1/s, T = 2 s
    assert transient_periods(0.82, 2.0) == 9  # exp(-0.82 * 9 * 2) = 3.9e-7 < 1e-6
    for sigma, T, tol in [(0.82, 2.0, 1e-6), (0.6, 2.0, 1e-10), (3.0, 0.5, 1e-3), (0.1, 1, 0.5)]:
        n = transient_periods(sigma, T, tol)
        assert n == math.floor(-math.log(tol) / (sigma * T)) + 1
        assert math.exp(-sigma * n * T) < tol <= math.exp(-sigma * (n - 1) * T)


def test_choose_periodic_settings():
    sigma = 0.6  # [1/s]: 3 dB bandwidth sigma / pi = 0.19 Hz
    s = choose_periodic_settings(2.0, 60.0, 256.0, sigma_min=sigma)
    assert (sigma / math.pi) / s.resolution_hz >= 3
    assert (sigma / math.pi) / (256.0 / (s.period - 1)) < 3  # the shortest such period
    assert s.skip_periods == transient_periods(sigma, s.period / 256.0, 1e-6)
    period, skip = s
    assert (period, skip) == (s.period, s.skip_periods)
    s = choose_periodic_settings(2.0, 60.0, 256.0, sigma_min=sigma, resolution_hz=0.5, tol=1e-8)
    assert (s.period, s.period_s, s.resolution_hz) == (512, 2.0, 0.5)
    assert s.skip_periods == transient_periods(sigma, 2.0, 1e-8) == 16
    assert s.n_lines == 117  # 2 .. 60 Hz in 0.5 Hz steps
    assert (
        choose_periodic_settings(2.0, 60.0, 256.0, sigma_min=sigma, resolution_hz=0.3).period == 853
    )


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: multisine(1, fs=FS, period=PERIOD, f_min=1, f_max=10), "rng"),
        (lambda: multisine(None, fs=FS, period=PERIOD, f_min=1, f_max=10), "rng"),
        (lambda: multisine(np.random.default_rng(), fs=0, period=64, f_min=1, f_max=2), "fs"),
        (lambda: multisine(None, fs=FS, period=2.5, f_min=1, f_max=10), "period"),
        (lambda: multisine(None, fs=FS, period=PERIOD, f_min=1, f_max=600), "f_max"),
        (lambda: multisine(None, fs=FS, period=PERIOD, f_min=20, f_max=10), "f_max"),
        (lambda: multisine(None, fs=FS, period=PERIOD, f_min=-1, f_max=10), "f_min"),
        (lambda: multisine(None, fs=FS, period=64, f_min=1, f_max=10), "f_min, f_max"),
        (lambda: multisine(None, fs=FS, period=PERIOD, f_min=1, f_max=9, phases="x"), "phases"),
        (lambda: multisine(None, fs=FS, period=PERIOD, f_min=1, f_max=9, rms=-1), "rms"),
        (
            lambda: multisine(
                None,
                fs=FS,
                period=PERIOD,
                f_min=1,
                f_max=9,
                phases="schroeder",
                amplitude_spectrum=np.ones(3),
            ),
            "amplitude_spectrum",
        ),
        (
            lambda: multisine(
                None,
                fs=FS,
                period=PERIOD,
                f_min=1,
                f_max=3,
                phases="schroeder",
                amplitude_spectrum=[1.0, 0.0, 1.0],
            ),
            "amplitude_spectrum",
        ),
        (
            lambda: periodic_random(
                np.random.default_rng(),
                fs=FS,
                period=64,
                f_min=20,
                f_max=100,
                n_periods=0,
                n_realizations=2,
            ),
            "n_periods",
        ),
        (
            lambda: periodic_random(
                np.random.default_rng(),
                fs=FS,
                period=64,
                f_min=20,
                f_max=100,
                n_periods=2,
                n_realizations=0,
            ),
            "n_realizations",
        ),
        (lambda: band_limited_random(None, fs=FS, n_samples=64, f_min=1, f_max=10), "rng"),
        (
            lambda: band_limited_random(
                np.random.default_rng(), fs=FS, n_samples=2, f_min=1, f_max=10
            ),
            "n_samples",
        ),
        (lambda: transient_periods(0.0, 1.0), "sigma_min"),
        (lambda: transient_periods(1.0, -1.0), "period_s"),
        (lambda: transient_periods(1.0, 1.0, tol=1.0), "tol"),
        (lambda: choose_periodic_settings(1, 10, 100, sigma_min=1, resolution_hz=80), "resolution"),
        (lambda: choose_periodic_settings(1, 10, 100, sigma_min=-1), "sigma_min"),
        (lambda: Multisine(np.ones(3), np.array([1]), np.array([1.0]), 4.0, 4), "signal"),
    ],
)
def test_bad_arguments(call, match):
    with pytest.raises(ValueError, match=match):
        call()
