"""Shaker tests started at the periodic steady state (Excitation(start="steady"))."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm

from bench.dynamics import LinearModel, modal_posture
from bench.robot.a4 import a4_nominal
from bench.vibration.rig import build_rig
from bench.vibration.shaker_test import Excitation, linear_model, run_test
from bench.vibration.steady_start import periodicity_error, steady_state_deviation

SHORT = Excitation(period_s=2.0, n_periods=2, n_realizations=2)


def _two_masses(dt: float = 5e-4) -> LinearModel:
    """Two masses on springs with damping, zero-order-hold discretized (exact ``A``, ``B``)."""
    M = np.diag([1.0, 0.5])
    K = np.array([[3e4, -1e4], [-1e4, 1e4]])
    Cd = 2e-3 * K + 0.5 * M
    Ac = np.block(
        [[np.zeros((2, 2)), np.eye(2)], [-np.linalg.solve(M, K), -np.linalg.solve(M, Cd)]]
    )
    Bc = np.r_[0.0, 0.0, np.linalg.solve(M, [0.0, 1.0])][:, None]
    E = expm(np.block([[Ac, Bc], [np.zeros((1, 5))]]) * dt)
    return LinearModel(
        E[:4, :4],
        E[:4, 4:],
        np.eye(4),
        np.zeros((4, 1)),
        dt,
        np.zeros(2),
        np.zeros(1),
        (),
        (),
        None,
    )


def _simulate(lin: LinearModel, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``x_{k+1} = A x_k + B u_k`` over ``u``; the state after every step."""
    out, x = np.empty((u.size, x0.size)), x0
    for k, uk in enumerate(u):
        x = lin.A @ x + lin.B[:, 0] * uk
        out[k] = x
    return out


@pytest.mark.parametrize("P", [400, 401])
def test_the_steady_state_returns_after_one_period_and_is_the_closed_form(P):
    lin = _two_masses()
    rng = np.random.default_rng(3)
    # a band-limited periodic drive (a few low lines) and a broadband one (every line)
    u = np.fft.irfft(np.r_[0, rng.normal(size=8) + 1j * rng.normal(size=8)], n=P)
    drives = np.vstack([u, rng.normal(size=P)])
    x0 = steady_state_deviation(lin, drives, 0)
    for x, d in zip(x0, drives, strict=True):
        xs = _simulate(lin, x, d)
        scale = np.max(np.abs(xs), axis=0)
        assert np.max(np.abs(xs[-1] - x) / scale) < 1e-9  # periodic: back where it started
        # independent: (I - A^P)^-1 times the response of one period from rest
        r = _simulate(lin, np.zeros(4), d)[-1]
        ref = np.linalg.solve(np.eye(4) - np.linalg.matrix_power(lin.A, P), r)
        assert np.max(np.abs(x - ref) / scale) < 1e-9


@pytest.fixture(scope="module")
def rig():
    return build_rig(a4_nominal(), modal_posture(), orientation="A")


@pytest.fixture(scope="module")
def lin(rig):
    return linear_model(rig)


def test_a_steady_start_is_periodic_from_the_first_period_and_gives_the_exact_frf(rig, lin):
    # the noise-free FRF from one skipped period equals the linearized rig's, as the
    # rest start's does after its transient periods (tests/test_vibration.py)
    exc = replace(SHORT, rms_v=1e-5, start="steady")
    td = run_test(rig, exc, np.random.default_rng(1), noise=False, lin=lin)
    assert td.skip_periods == 1
    f = td.frf.freq_hz[td.lines]
    err = np.abs(td.frf.H[:, td.lines] - td.exact) / np.abs(td.exact)
    above = f >= 5.0
    assert np.median(err[:, above]) < 1e-6
    assert np.percentile(err[:, above], 99) < 1e-5


def test_periodicity_error_tells_a_transient_from_a_steady_start(rig, lin):
    import mujoco
    from mujoco import rollout

    from bench.vibration.shaker_test import _state
    from bench.vibration.steady_start import periodic_states

    P = SHORT.period * SHORT.decimation
    t = np.arange(P) / SHORT.fs_sim
    drive = 0.05 * np.sin(2 * np.pi * 12.5 * t) + 0.05 * np.sin(2 * np.pi * 31.0 * t)
    ctrl = np.tile(rig.ctrl, (2, 3 * P, 1))
    ctrl[:, :, rig.shaker_index] = np.tile(drive, 3)
    s0 = np.vstack(
        [
            _state(rig),
            periodic_states(rig.model, rig.qpos, rig.ctrl, lin, drive[None], rig.shaker_index),
        ]
    )
    _, sens = rollout.rollout(rig.model, [mujoco.MjData(rig.model)], s0, ctrl)
    rest, steady = periodicity_error(sens[:1], P, 1, 2), periodicity_error(sens[1:], P, 1, 2)
    assert rest > 1e-2  # from rest the second period still rings
    assert steady < 1e-4  # from the steady state it is already the third


def test_the_start_is_recorded_only_when_it_is_not_at_rest():
    assert "start" not in Excitation().record()
    assert Excitation(start="steady").record()["start"] == "steady"
    with pytest.raises(ValueError, match=r"Excitation\.start"):
        Excitation(start="periodic")


def test_periodicity_error_is_relative_to_the_vibration_not_the_static_part():
    P = 200
    k = np.arange(3 * P)
    ring = 0.01 * np.exp(-k / P)
    y = 100.0 + np.sin(2 * np.pi * k / P) + ring  # a static part, a sine, a decaying transient
    sens = np.stack([y, -y], axis=-1)[None]  # (1 realization, steps, 2 rows)
    last = y[2 * P :]
    expected = np.max(np.abs(ring[:P] - ring[2 * P :])) / np.max(np.abs(last - last.mean()))
    assert periodicity_error(sens, P, 0, 2) == pytest.approx(expected, rel=1e-12)


def test_a_rig_that_is_not_linear_enough_refuses_the_steady_start():
    # dry friction in the drive trains: the linearization's steady state is not the motion's
    rough = build_rig(a4_nominal(), modal_posture(), gear_friction=0.05)
    exc = replace(SHORT, n_periods=3, start="steady")
    with pytest.raises(RuntimeError, match=r"start='rest'"):
        run_test(rough, exc, np.random.default_rng(3))
