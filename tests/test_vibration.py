"""The virtual vibration lab: shaker, acquisition, FRFs against the exact linearized model."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bench.dynamics import modal_posture
from bench.robot.a4 import a4_nominal
from bench.vibration.campaign import save_frf
from bench.vibration.daq import ACCELEROMETER, LOAD_CELL, acquire
from bench.vibration.experiments import separation_db
from bench.vibration.rig import build_rig
from bench.vibration.shaker_test import Excitation, amplifier_response, linear_model, run_test
from calib.frf.uff58 import read_uff58

SHORT = Excitation(period_s=2.0, n_periods=2, n_realizations=2)


@pytest.fixture(scope="module")
def rig():
    return build_rig(a4_nominal(), modal_posture(), orientation="A")


@pytest.fixture(scope="module")
def lin(rig):
    return linear_model(rig)


def test_rig_is_at_rest_and_the_load_cell_reads_a_push_as_positive(rig):
    import mujoco

    d = mujoco.MjData(rig.model)
    d.qpos[:], d.ctrl[:] = rig.qpos, rig.ctrl
    mujoco.mj_forward(rig.model, d)
    assert np.max(np.abs(d.qacc)) < 1e-6
    d.ctrl[rig.shaker_index] = 1.0  # one volt of amplifier output pushes the robot
    for _ in range(40):
        mujoco.mj_step(rig.model, d)
    static = rig.force_sign * d.sensordata[rig.force_row]
    d.ctrl[rig.shaker_index] = 0.0
    mujoco.mj_forward(rig.model, d)
    assert rig.force_sign * d.sensordata[rig.force_row] < static


def test_amplifier_has_its_half_power_point_at_3_hz():
    exc = Excitation(gain_db=0.0)
    assert abs(amplifier_response(np.array([3.0]), exc)[0]) == pytest.approx(2**-0.5)
    assert abs(amplifier_response(np.array([300.0]), exc)[0]) == pytest.approx(1.0, abs=1e-4)
    g = Excitation(gain_db=-17.0)
    assert abs(amplifier_response(np.array([1e4]), g)[0]) == pytest.approx(10 ** (-17 / 20), 1e-6)


def test_acquisition_chain_sensitivity_quantization_and_hum():
    rng = np.random.default_rng(0)
    fs, n = 2000.0, 8000
    t = np.arange(n) / fs
    x = 3.0 + 2.0 * np.sin(2 * np.pi * 10 * t)  # N, with a static part
    exact = acquire(x, fs, LOAD_CELL, rng, decimation=4, noise=False)
    mid = slice(50, -50)
    ref = (2.0 * np.sin(2 * np.pi * 10 * t[::4]))[mid]
    assert np.allclose(exact[mid] - exact[mid].mean(), ref - ref.mean(), atol=1e-3)  # AC-coupled
    meas = acquire(x, fs, LOAD_CELL, rng, decimation=4)
    spec = np.abs(np.fft.rfft(meas)) / len(meas) * 2
    f = np.fft.rfftfreq(len(meas), 4 / fs)
    hum = spec[np.argmin(np.abs(f - 60.0))]
    assert hum == pytest.approx(LOAD_CELL.hum_v / LOAD_CELL.sensitivity, rel=0.1)
    # quantization: 16 bits over +/- 10 V at a gain filling half the range with 4 rms
    for bits in (16, 12):
        acc = acquire(np.sin(2 * np.pi * 10 * t), fs, ACCELEROMETER, rng, decimation=4, bits=bits)
        _assert_quantized(acc * ACCELEROMETER.sensitivity, bits=bits)
    _assert_quantized(meas * LOAD_CELL.sensitivity, bits=16)
    # the exact reference is not quantized
    with pytest.raises(AssertionError, match="multiples"):
        _assert_quantized(exact * LOAD_CELL.sensitivity, bits=16)


def _assert_quantized(volts, *, bits, full_scale_v=10.0, fill=0.5):
    """Readings [V at the transducer] are whole multiples of the ADC's LSB over the gain.

    The gain fills ``fill`` of the +/- ``full_scale_v`` range with 4 rms, so one LSB
    ``2 full_scale_v / 2**bits`` at the ADC is ``lsb 4 rms / (fill full_scale_v)``
    at the transducer. The rms of the reading differs from that of the signal the
    gain was set from by the quantization noise (~1e-6 relative for 2000 samples),
    so the step is refined on the codes and must agree with it to 1e-4; then every
    reading is a whole number of steps to rounding.
    """
    lsb = 2 * full_scale_v / 2**bits
    step0 = lsb * 4 * np.sqrt(np.mean(volts**2)) / (fill * full_scale_v)
    codes = np.round(volts / step0)
    step = np.sum(volts * codes) / np.sum(codes**2)
    assert step == pytest.approx(step0, rel=1e-4)
    k = volts / step
    assert np.max(np.abs(k - codes)) < 1e-6, "readings are not whole multiples of the LSB"
    levels = np.unique(codes)
    assert np.min(np.diff(levels)) == 1  # neighbouring codes occur: the step is one LSB
    assert np.max(np.abs(levels)) <= 2**bits / 2  # within the ADC's range


def test_noise_free_frf_equals_the_exact_linearized_frf(rig, lin):
    # small amplitude: the geometric and velocity nonlinearities scale with it; at 1e-5 V
    # the error sits at the rounding floor of the state (~1e-7 of the vibration)
    exc = replace(SHORT, rms_v=1e-5, skip_tol=1e-9)
    td = run_test(rig, exc, np.random.default_rng(1), noise=False, lin=lin)
    f = td.frf.freq_hz[td.lines]
    err = np.abs(td.frf.H[:, td.lines] - td.exact) / np.abs(td.exact)
    above = f >= 5.0  # above the amplifier's cutoff and the shaker's suspension
    assert np.median(err[:, above]) < 1e-6
    assert np.percentile(err[:, above], 99) < 1e-5
    assert np.all(np.abs(td.frf.coherence[:, td.lines][:, above] - 1) < 1e-6)


def test_noisy_frf_errors_match_the_coherence_bound(rig, lin):
    exc = Excitation(period_s=4.0, n_periods=3, n_realizations=4)
    td = run_test(rig, exc, np.random.default_rng(2), lin=lin)
    f = td.frf.freq_hz[td.lines]
    coh = td.frf.coherence[:, td.lines]
    bound = td.frf.random_error()[:, td.lines]
    H, ex = td.frf.H[:, td.lines], td.exact
    mag = np.abs(np.abs(H) - np.abs(ex)) / np.abs(ex)
    ok = (coh > 0.9) & (f >= 5.0) & (np.abs(f - 60.0) > 0.3)  # 60 Hz: the hum line
    assert ok.mean() > 0.8
    r = mag[ok] / bound[ok]
    # Bendat & Piersol: |dH|/|H| is one standard deviation of the magnitude error
    assert 0.7 < np.sqrt(np.mean(r**2)) < 1.4
    assert np.mean(r < 2.0) > 0.9


def test_noise_and_nonlinear_distortion_are_told_apart(rig, lin):
    quiet = run_test(rig, replace(SHORT, n_realizations=4), np.random.default_rng(3), lin=lin)
    loud = run_test(
        rig, replace(SHORT, n_realizations=4, rms_v=2.0), np.random.default_rng(3), lin=lin
    )
    k = loud.lines[loud.frf.freq_hz[loud.lines] >= 5]
    ratio_q = np.nanmedian(quiet.noise.var_distortion[:, k] / quiet.noise.var_noise[:, k])
    ratio_l = np.nanmedian(loud.noise.var_distortion[:, k] / loud.noise.var_noise[:, k])
    assert ratio_q < 0.5  # linear regime: realizations differ by noise alone
    assert ratio_l > 1.0  # stinger geometry and velocity terms distort at 20x the level


def test_servos_matter_little_and_orientation_a_lot():
    nom = a4_nominal()
    acc = {"loc16": ("link3", (0.015, 0.0, -0.05))}
    from bench.dynamics import ServoSettings

    rng = np.random.default_rng(4)
    on = run_test(build_rig(nom, modal_posture(), accelerometers=acc), SHORT, rng)
    off = run_test(
        build_rig(nom, modal_posture(), accelerometers=acc, servo=ServoSettings(mode="brakes")),
        SHORT,
        rng,
    )
    c = run_test(build_rig(nom, modal_posture(), accelerometers=acc, orientation="C"), SHORT, rng)
    s_servo = separation_db([on, off], 1)
    s_orient = separation_db([on, c], 1)
    assert s_servo.typical_db < 1.0 and s_servo.max_db < 8.0
    assert s_orient.max_db > 10.0 and s_orient.typical_db > 3 * s_servo.typical_db


def test_frf_files_round_trip(rig, lin, tmp_path):
    td = run_test(rig, SHORT, np.random.default_rng(5), lin=lin)
    path = save_frf(td, tmp_path / "t.npz", seed=5)
    z = np.load(path)
    assert np.array_equal(z["H"], td.frf.H, equal_nan=True)
    assert list(z["outputs"]) == list(td.accel_names)
    assert z["force"].shape == td.force.shape and int(z["seed"]) == 5
    u = read_uff58(path.with_suffix(".uff"))
    assert np.allclose(u.H, td.frf.H[:, td.lines], rtol=1e-11)
    assert np.allclose(u.freq_hz, td.frf.freq_hz[td.lines], rtol=1e-12)
    assert not list(tmp_path.glob(".*"))


@pytest.mark.slow
def test_modal_test_recovers_the_model_modes(tmp_path):
    from bench.vibration.campaign import run_modal

    rec = run_modal(tmp_path / "modal.json", seed=1).to_json()
    assert {
        "frequencies_hz",
        "damping_ratio",
        "truth_frequencies_hz",
        "thesis_frequencies_hz",
    } <= set(rec)
    # against the structure beyond the load cell (the shaker drops out of the inertance):
    # over seeds 1-4, ten of the twelve modes matched, all within 0.6 %; the modes near
    # 12 and 51 Hz are not identified with the shaker in orientation D
    err = [abs(m["error_percent"]) for m in rec["matches"]]
    assert len(err) >= 10
    assert max(err) < 1.0
    assert sum(m["mac"] > 0.95 for m in rec["matches"]) >= 8


def test_gear_friction_shows_as_nonlinear_distortion_not_noise():
    exc = replace(SHORT, n_periods=3, n_realizations=4)
    linear = build_rig(a4_nominal(), modal_posture())
    rough = build_rig(a4_nominal(), modal_posture(), gear_friction=0.05)
    ratios = []
    for rig in (linear, rough):
        td = run_test(rig, exc, np.random.default_rng(3))
        k = td.lines[td.frf.freq_hz[td.lines] >= 5]
        ratios.append(np.nanmedian(td.noise.var_distortion[:, k] / td.noise.var_noise[:, k]))
    assert ratios[0] < 0.5 < 2.0 < ratios[1]


def test_parameter_truth_is_the_per_frequency_solve_batched(rig, lin):
    """The batched frequency_states solve gives the per-line np.linalg.solve numbers."""
    import mujoco

    from bench.dynamics import exact_frf
    from bench.robot.compliance import parameter_of_joint
    from bench.vibration.calibration import parameter_map, parameter_truth

    m = rig.model
    f = np.linspace(2.0, 100.0, 197)
    joints = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or "" for j in range(m.njnt)]
    names = tuple(dict.fromkeys(p for p in map(parameter_of_joint, joints) if p))
    names = (*names, "theta01", "theta02", "theta03", "theta04", "a5")
    got = parameter_truth(rig, lin, f, names)
    # the former implementation: one np.linalg.solve per line
    n = lin.A.shape[0]
    Hf = rig.force_sign * exact_frf(lin, f, rig.shaker_index, [rig.force_row], method="direct")[0]
    zs = np.exp(2j * np.pi * f * lin.dt)
    X = np.array([np.linalg.solve(z * np.eye(n) - lin.A, lin.B[:, rig.shaker_index]) for z in zs])
    # the joints' motion in calib's parameters at the equilibrium (test_vibration_loaded.py)
    want = (X[:, : m.nv] @ parameter_map(m, rig.qpos, names)).T / Hf
    assert np.all(want[:-1] != 0) and np.all(want[-1] == 0)  # a5: no joint changes it
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=0)


def test_measured_noise_standard_errors_of_a_session_are_honest():
    """Four postures, compliance in a2 b2 c2 on brakes: the FRFs' noise gives the std.

    The estimate's error about its expectation (the same decomposition of the exact
    FRFs of the linearized rigs) is judged in units of the standard errors from the
    FRFs' noise covariance (site frame to world, inertance to receptance, the 3 x 3
    correlation of each posture's rows): rms |z| within the range of a correct
    estimator. The residual's standard errors, which also hold the posture-to-posture
    variation of the truth, overstate the error several times.
    """
    from bench.pipeline import _BRAKES, _selected_only_compliance
    from bench.report.complete import exact_records
    from bench.vibration.session import vibration_session
    from bench.vibration.session_decomposition import decompose_session
    from calib.vibration.noise import z_rms_range

    model = a4_nominal()
    names = ("a2", "b2", "c2")
    exc = replace(SHORT, n_realizations=4)
    recs = vibration_session(
        model,
        model,
        (5, 7, 17, 19),
        exc,
        np.random.default_rng(21),
        names=names,
        compliance=_selected_only_compliance(),
        servo=_BRAKES,
    )
    s = decompose_session(recs, names)
    e = decompose_session(exact_records(recs), names)
    dec = s.decomposition
    ok = np.isfinite(dec.std).all(axis=0)  # every line: the noise is honest at low coherence too
    assert ok.sum() > 150 and np.median(dec.noise_ratio) > 4
    for i in range(3):
        err = np.abs(dec.spectra[i] - e.decomposition.spectra[i])[ok]
        lo, hi = z_rms_range(dec.std_dof[i][ok])
        z = np.sqrt(np.mean((err / dec.std[i][ok]) ** 2))
        assert lo < z < hi, (names[i], z, lo, hi)
        z_res = np.sqrt(np.mean((err / dec.std_residual[i][ok]) ** 2))
        assert z_res < 0.7 * lo, (names[i], z_res)
