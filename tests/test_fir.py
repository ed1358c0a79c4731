"""The fast simulation path computes the very same numbers as the straightforward one.

Issue 13's rule for the speed-ups of the shaker and modal tests: the same seed
gives the same files. Each test compares the fast path with an independent
straightforward computation bit for bit (``tobytes``), not to a tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest

import bench.vibration.daq as daq
import bench.vibration.fir as fir
from bench.dynamics import exact_frf, frequency_states
from bench.dynamics.linear import LinearModel
from bench.vibration.daq import ACCELEROMETER, LOAD_CELL, acquire
from calib.errors import CalibInputError
from calib.frf.filters import decimate as scipy_decimate

needs_numba = pytest.mark.skipif(not fir.compiled(), reason="numba not installed")


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@needs_numba
@pytest.mark.parametrize(
    "shape", [(7,), (250,), (1001,), (3, 1003), (2, 5, 4099), (2, 20, 1500), (1, 40, 999)]
)
@pytest.mark.parametrize("factor", [2, 3, 4])
def test_compiled_decimate_is_scipys_bit_for_bit(shape, factor):
    rng = np.random.default_rng(len(shape) * 100 + shape[-1] + factor)
    x = 1e3 * rng.standard_normal(shape)
    assert _same(fir.decimate(x, factor), scipy_decimate(x, factor))


@needs_numba
@pytest.mark.parametrize("channels", [3, 24])
def test_compiled_decimate_reads_a_time_major_view_in_place(channels):
    """The layout of rollout's sensordata (realization, step, sensor), transposed."""
    rng = np.random.default_rng(channels)
    sens = rng.standard_normal((2, 3001, channels + 5))
    view = np.transpose(sens[:, :, 2 : 2 + channels], (0, 2, 1))
    assert fir._time_major(view).base is not None  # no copy
    assert _same(fir.decimate(view, 4), scipy_decimate(np.ascontiguousarray(view), 4))


def test_decimate_refuses_non_finite_samples():
    x = np.ones((2, 3, 400))
    x[1, 2, 17] = np.nan
    with pytest.raises(CalibInputError, match="x: expected finite samples, found 1 NaN"):
        fir.decimate(x, 4)


def _acquire_straightforward(x, fs_sim, tr, rng, decimation, bits=16, fs_v=10.0, fill=0.5):
    """The acquisition chain as first written: whole arrays, scipy's decimation."""
    v = tr.sensitivity * x
    v = v + tr.noise_v * rng.standard_normal(v.shape)
    if tr.hum_v:
        t = np.arange(v.shape[-1]) / fs_sim
        v = v + tr.hum_v * np.sin(2 * np.pi * 60.0 * t + rng.uniform(0, 2 * np.pi))
    v = scipy_decimate(v, decimation, axis=-1)
    v = v - v.mean(axis=-1, keepdims=True)
    rms = np.sqrt(np.mean(v**2, axis=-1, keepdims=True))
    gain = fill * fs_v / np.maximum(4 * rms, 1e-30)
    lsb = 2 * fs_v / 2**bits
    v = np.round(np.clip(v * gain, -fs_v, fs_v) / lsb) * lsb / gain
    return v / tr.sensitivity


@pytest.mark.parametrize("channels", [3, 30])
def test_acquire_draws_and_rounds_as_the_straightforward_chain(channels):
    """Noise drawn block by block, summed time-major, decimated compiled: same bits, and
    the generator left in the same state (the next test's draws do not move)."""
    rng = np.random.default_rng(5)
    sens = rng.standard_normal((3, 2400, channels + 1)) * 3.0
    accel = np.transpose(sens[:, :, 1:], (0, 2, 1))
    force = 40.0 * sens[:, :, 0]
    r1, r2 = np.random.default_rng(9), np.random.default_rng(9)
    fa = acquire(force, 2000.0, LOAD_CELL, r1, decimation=4)
    aa = acquire(accel, 2000.0, ACCELEROMETER, r1, decimation=4)
    fb = _acquire_straightforward(force, 2000.0, LOAD_CELL, r2, 4)
    ab = _acquire_straightforward(accel, 2000.0, ACCELEROMETER, r2, 4)
    assert _same(fa, fb) and _same(aa, ab)
    assert r1.random() == r2.random()


def test_acquire_without_numba_is_the_same(monkeypatch):
    rng = np.random.default_rng(2)
    x = rng.standard_normal((2, 20, 1600))
    fast = acquire(x, 2000.0, ACCELEROMETER, np.random.default_rng(4), decimation=4)
    monkeypatch.setattr(fir, "_kernel", lambda: None)
    assert not daq.compiled()
    slow = acquire(x, 2000.0, ACCELEROMETER, np.random.default_rng(4), decimation=4)
    assert _same(fast, slow)


def test_frequency_states_solve_each_frequency_as_a_separate_solve():
    rng = np.random.default_rng(3)
    n, nu, ny = 12, 2, 4
    A = 0.9 * np.linalg.qr(rng.standard_normal((n, n)))[0]
    lin = LinearModel(
        A=A,
        B=rng.standard_normal((n, nu)),
        C=rng.standard_normal((ny, n)),
        D=rng.standard_normal((ny, nu)),
        dt=5e-4,
        qpos=np.zeros(n // 2),
        ctrl=np.zeros(nu),
        output_names=tuple(f"s{i}" for i in range(ny)),
        input_names=("u0", "u1"),
        mj_model=None,
    )
    f = np.linspace(0.5, 300.0, 600)  # more than one block of the batched solve
    X = frequency_states(lin, f, 1)
    for k, fk in enumerate(f):
        z = np.exp(2j * np.pi * fk * lin.dt)
        assert _same(X[k], np.linalg.solve(z * np.eye(n) - lin.A, lin.B[:, 1]))
    H = exact_frf(lin, f, 1, [0, 2], method="direct")
    for k in (0, 255, 256, 599):
        assert _same(H[:, k], lin.C[[0, 2]] @ X[k] + lin.D[[0, 2]][:, 1])
    Hc = exact_frf(lin, f, 1, [0, 2], method="control")  # independent: python-control
    assert np.max(np.abs(H - Hc)) <= 1e-10 * np.max(np.abs(Hc))


@needs_numba
def test_shaker_test_compiled_or_not_gives_the_same_recording(monkeypatch):
    """End to end: 60 accelerometer channels (the modal rig), a short excitation."""
    from bench.dynamics import modal_posture
    from bench.robot.a4 import a4_nominal
    from bench.vibration.rig import MODAL_LOCATIONS, build_rig
    from bench.vibration.shaker_test import Excitation, linear_model, run_test

    rig = build_rig(a4_nominal(), modal_posture(), orientation="C", accelerometers=MODAL_LOCATIONS)
    lin = linear_model(rig)
    exc = Excitation(period_s=1.0, n_periods=2, n_realizations=2, f_min=5.0, skip_tol=0.5)
    fast = run_test(rig, exc, np.random.default_rng(8), lin=lin)
    monkeypatch.setattr(fir, "_kernel", lambda: None)
    slow = run_test(rig, exc, np.random.default_rng(8), lin=lin)
    for name in ("force", "accel", "exact"):
        assert _same(getattr(fast, name), getattr(slow, name)), name
    for name in ("H", "coherence", "Gfy"):
        assert _same(getattr(fast.frf, name), getattr(slow.frf, name)), name
    assert _same(fast.noise.var_distortion, slow.noise.var_distortion)
