"""The vibrational session (bench.vibration.session): world-frame input, units, masks."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bench.dynamics import exact_frf
from bench.robot.a4 import a4_nominal, a4_posture_plan
from bench.vibration.rig import EE_ACCELEROMETER, build_rig
from bench.vibration.session import measure_posture, spectrum_unit
from bench.vibration.session_decomposition import SessionDecomposition, parameter_spectra
from bench.vibration.shaker_test import Excitation, linear_model
from calib.vibration.decompose import decompose

#: tiny amplitude, no noise: the measured FRF is the linearized model's (see test_vibration)
EXACT = Excitation(period_s=2.0, n_periods=2, n_realizations=2, rms_v=1e-5, skip_tol=1e-9)


def _world_receptance_from_the_model(rig, lin, freq_hz: np.ndarray) -> np.ndarray:
    """End-effector displacement in the WORLD frame per unit load-cell force, (3, n_freq).

    Independent of the accelerometer and of any frame rotation: the state response
    of the discrete-time linearized model to the shaker input, mapped to the site's
    world position by MuJoCo's site Jacobian (world frame), over the load-cell force.
    """
    m = rig.model
    n = lin.A.shape[0]
    force = (
        rig.force_sign
        * exact_frf(lin, freq_hz, rig.shaker_index, [rig.force_row], method="direct")[0]
    )
    zs = np.exp(2j * np.pi * freq_hz * lin.dt)
    X = np.array([np.linalg.solve(z * np.eye(n) - lin.A, lin.B[:, rig.shaker_index]) for z in zs])
    d = mujoco.MjData(m)
    d.qpos[:] = rig.qpos
    mujoco.mj_forward(m, d)
    jacp = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, None, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee"))
    return jacp @ X[:, : m.nv].T / force


def test_decomposition_input_is_the_world_frame_receptance():
    # posture 17: the end-effector frame is far from the world's (its y axis is world z,
    # its x axis 17 deg off world x), so a site-frame receptance fed to the decomposition
    # would be off by tens of percent. Against the model's world-frame receptance the
    # remaining error is the accelerometer's view of gravity tilting with the site
    # (g * dphi beside w^2 * dx: < 1 % of |receptance| at the median line above 5 Hz)
    k, model = 17, a4_nominal()
    theta = a4_posture_plan()[k - 1]
    rig = build_rig(model, theta, accelerometers=EE_ACCELEROMETER)
    d = mujoco.MjData(rig.model)
    d.qpos[:] = rig.qpos
    mujoco.mj_kinematics(rig.model, d)
    R = d.site_xmat[mujoco.mj_name2id(rig.model, mujoco.mjtObj.mjOBJ_SITE, "ee")].reshape(3, 3)
    assert np.abs(R - np.eye(3)).max() > 0.9  # the check below means something
    rec = measure_posture(
        model, model, k, EXACT, np.random.default_rng(0), names=("a2",), noise=False
    )
    f = rec.freq_hz
    world = _world_receptance_from_the_model(rig, linear_model(rig), f)
    err = np.abs(rec.receptance - world) / np.abs(world).max(axis=0)
    above = f >= 5.0
    assert np.median(err[:, above]) < 0.01
    assert np.percentile(err[:, above], 99) < 0.05


def _session(names, spectra, std) -> SessionDecomposition:
    freq = np.arange(1.0, 1.0 + spectra.shape[1])
    X = np.eye(len(names))
    dec = decompose(X, spectra, names=names)
    dec = type(dec)(**{**dec.__dict__, "std": std})
    return SessionDecomposition(freq, dec, None, np.ones(len(freq)))


def test_spectrum_units_come_from_the_parameter_quantities():
    model = a4_nominal()
    assert spectrum_unit(model, "a2") == "m/N"
    assert spectrum_unit(model, "theta01") == "rad/N"
    assert spectrum_unit(model, "alpha2") == "rad/N"  # an angle, whatever its letter
    assert spectrum_unit(model, "k1") == "rad/reading/N"
    assert spectrum_unit(model, "theta03") == "m/N"  # the quill is prismatic


def test_lines_without_a_standard_error_are_not_recorded():
    names = ("a2", "theta01")
    rng = np.random.default_rng(0)
    spectra = rng.standard_normal((2, 6)) + 1j * rng.standard_normal((2, 6))
    std = np.full((2, 6), 0.1)
    std[1, [2, 4]] = np.nan  # theta01 not identifiable on two lines
    std[0, 5] = 0.0
    out = parameter_spectra(_session(names, spectra, std), a4_nominal())
    by = {p.name: p for p in out}
    assert by["a2"].unit == "m/N" and by["theta01"].unit == "rad/N"
    assert by["a2"].freq_hz.tolist() == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert by["theta01"].freq_hz.tolist() == [1.0, 2.0, 4.0, 6.0]
    assert np.all(by["theta01"].std == pytest.approx(0.1))
    assert np.allclose(by["theta01"].value, spectra[1, [0, 1, 3, 5]])
