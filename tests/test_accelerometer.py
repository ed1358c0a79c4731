"""The lab's accelerometer, the specific force of the motion (bench.vibration.accelerometer).

- the stencil: weights, and its exact discrete response against the response
  measured on sampled sinusoids and against ``-w^2``;
- the compiled pass against the numpy form and against MuJoCo's own rotation
  of the quaternion (``mju_quat2Mat``);
- the exact linearized FRF of the new accelerometer against ``-w^2`` times the
  site's displacement FRF from ``mj_jacSite`` plus the gravity tilt of calib's
  ``gravity_tilt``, where MuJoCo's ``accelerometer`` sensor is off by the
  implicit integrator's ``(M - h D)`` gain;
- a noise-free shaker test against that exact FRF.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bench.dynamics import frequency_states, modal_posture
from bench.robot.a4 import a4_nominal, a4_posture_plan
from bench.vibration.accelerometer import (
    STENCIL_ORDER,
    AccelerometerRows,
    quat_matrix,
    second_difference_stencil,
    specific_force,
    specific_force_reference,
    stencil_response,
)
from bench.vibration.rig import EE_ACCELEROMETER, build_rig
from bench.vibration.shaker_test import (
    Excitation,
    exact_inertance,
    linear_model,
    run_test,
)
from calib.vibration.loaded import gravity_tilt
from tests.rig_jacobians import equilibrium_site_jacobian

H = 5e-4  # the lab's timestep [s]


def test_stencil_weights_and_their_exact_response():
    np.testing.assert_array_equal(second_difference_stencil(2), [1.0, -2.0, 1.0])
    c8 = second_difference_stencil(8)
    ref = np.array([-1 / 560, 8 / 315, -1 / 5, 8 / 5, -205 / 72, 8 / 5, -1 / 5, 8 / 315, -1 / 560])
    np.testing.assert_allclose(c8, ref, rtol=1e-15, atol=0)
    assert STENCIL_ORDER == 8 and c8.sum() == pytest.approx(0.0, abs=1e-14)
    f = np.array([2.0, 10.0, 50.0, 100.0])
    w = 2 * np.pi * f
    # measured: the stencil applied to cos(w t) sampled at h, at one sample
    t = np.arange(-4, 5) * H
    for order in (2, 6, 8):
        c = second_difference_stencil(order)
        p = order // 2
        measured = np.array([c @ np.cos(wk * t[4 - p : 5 + p]) / H**2 for wk in w])
        np.testing.assert_allclose(stencil_response(f, H, order), measured, rtol=1e-9)
    rel = stencil_response(f, H) / -(w**2) - 1
    # the leading error term (w h)^8 / 3150, 3e-8 at 100 Hz; the 2nd order's (w h)^2 / 12
    np.testing.assert_allclose(rel, -((w * H) ** 8) / 3150, rtol=0.03, atol=1e-15)
    assert abs(rel[-1]) < 5e-8
    rel2 = stencil_response(f, H, 2) / -(w**2) - 1
    np.testing.assert_allclose(rel2, -((w * H) ** 2) / 12, rtol=0.01)
    assert abs(rel2[-1]) > 8e-3


def _synthetic(n=300, seed=0):
    """Sensor data of 3 sites on 2 bodies: smooth positions, slowly turning unit quaternions."""
    rng = np.random.default_rng(seed)
    t = np.arange(n + 8) * H
    w = 2 * np.pi * np.array([7.0, 31.0, 83.0])
    pos = 0.4 + sum(
        1e-4 * rng.standard_normal((2, 1, 9)) * np.cos(wk * t)[None, :, None] for wk in w
    )
    quats = []
    for _ in range(2):
        q = rng.standard_normal(4)[None, None] + 0.05 * np.sin(w[0] * t)[
            None, :, None
        ] * rng.standard_normal((2, 1, 4))
        quats.append(q / np.linalg.norm(q, axis=-1, keepdims=True))
    sens = np.concatenate([rng.standard_normal((2, n + 8, 1)), pos, quats[0], quats[1]], axis=2)
    acc = AccelerometerRows(
        pos_rows=np.arange(1, 10).reshape(3, 3),
        quat_rows=np.array([[10, 11, 12, 13], [14, 15, 16, 17], [10, 11, 12, 13]]),
        gravity=np.array([0.0, 0.0, -9.81]),
        dt=H,
    )
    return sens, acc


def test_compiled_pass_equals_numpy_and_mujocos_rotation():
    sens, acc = _synthetic()
    s = specific_force(sens, acc)
    ref = specific_force_reference(sens, acc)
    assert s.shape == (2, sens.shape[1] - 8, 9) and s.flags.c_contiguous
    np.testing.assert_allclose(s, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
    # independent: MuJoCo's matrix of each quaternion, the stencil as a convolution
    c = second_difference_stencil() / H**2
    for g in range(2):
        for k in (0, 117, sens.shape[1] - 9):
            for i, (pr, qr) in enumerate(zip(acc.pos_rows, acc.quat_rows, strict=True)):
                R = np.zeros(9)
                mujoco.mju_quat2Mat(R, sens[g, k + 4, qr])
                a = c @ sens[g][k : k + 9][:, pr]
                want = R.reshape(3, 3).T @ (a - acc.gravity)
                np.testing.assert_allclose(s[g, k, 3 * i : 3 * i + 3], want, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(
            quat_matrix(sens[g, 5, 10:14]).ravel(), _mj_mat(sens[g, 5, 10:14])
        )


def _mj_mat(q):
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q)
    return R


@pytest.fixture(scope="module")
def rig5():
    """Posture 5 with MuJoCo's accelerometer beside the lab's, and its linearization."""
    rig = build_rig(
        a4_nominal(),
        a4_posture_plan()[4],
        accelerometers=EE_ACCELEROMETER,
        mujoco_accelerometer=True,
    )
    return rig, linear_model(rig)


def test_exact_frf_is_the_motions_acceleration_and_mujocos_sensor_is_not(rig5):
    """New exact FRF = R0^T (-w^2 Jp q(w) - T q(w)); MuJoCo's is off it by (M - h D).

    ``q(w)`` the rig's linearized joint response, ``Jp``, ``Jr`` its ``mj_jacSite``
    at the equilibrium, ``T = gravity_tilt(Jr, g)`` (calib), all independent of the
    ``framepos``/``framequat`` rows the lab's accelerometer is computed from.
    """
    rig, lin = rig5
    m = rig.model
    jp, jr, d, sid = equilibrium_site_jacobian(rig)
    R0 = d.site_xmat[sid].reshape(3, 3)
    f = np.array([2.0, 4.0, 6.0, 12.0, 20.0, 30.0, 50.0, 80.0, 100.0])
    w2 = (2 * np.pi * f) ** 2
    X = frequency_states(lin, f, rig.shaker_index)
    q = X[:, : m.nv].T
    motion = R0.T @ (-w2 * (jp @ q) - gravity_tilt(jr, m.opt.gravity) @ q)
    Hf = X @ lin.C[rig.force_row] + lin.D[rig.force_row, rig.shaker_index]
    new = exact_inertance(rig, lin, f) * (rig.force_sign * Hf)  # per unit input again
    rows = rig.mujoco_accel_rows
    old = lin.C[rows] @ X.T + lin.D[rows, rig.shaker_index][:, None]
    scale = np.abs(motion)
    err_new = np.abs(new - motion) / scale
    err_old = np.abs(old - motion) / scale
    # measured: median 6e-11, largest 3e-8 (the stencil's (w h)^8 / 3150 at 100 Hz)
    assert np.median(err_new) < 1e-9 and err_new.max() < 1e-7, err_new
    # MuJoCo's sensor: a frequency-independent gain, 0.82, 0.28, 0.42 % per axis here
    gain = np.abs(old / motion) - 1
    assert np.all(np.abs(np.median(gain, axis=1)) > 1e-3), gain
    assert np.median(err_old) > 1e3 * np.median(err_new)
    # the tilt matters at the low lines: without it the new exact FRF would be off there
    no_tilt = R0.T @ (-w2 * (jp @ q))
    assert np.min((np.abs(new - no_tilt) / scale)[:, 0]) > 1e3 * err_new.max()  # 2 Hz


def test_noise_free_accelerometer_equals_its_exact_frf():
    """(a) The simulated lab accelerometer, noise-free, against its exact FRF: 1e-6."""
    rig = build_rig(a4_nominal(), modal_posture(), orientation="C")
    exc = Excitation(period_s=1.0, n_periods=2, n_realizations=2, rms_v=1e-5, start="steady")
    td = run_test(rig, exc, np.random.default_rng(5), noise=False)
    f = td.frf.freq_hz[td.lines]
    err = np.abs(td.frf.H[:, td.lines] - td.exact) / np.abs(td.exact)
    above = f >= 5.0
    # measured: median 4e-7, 99th percentile 3e-6 (the positions' rounding at 1e-10 m)
    assert np.median(err[:, above]) < 1e-6, np.median(err[:, above])
    assert np.percentile(err[:, above], 99) < 1e-5
