"""The compliant A4 for vibration tests: Table 3.1, servos and brakes, linearization, FRFs."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest
from numpy.testing import assert_allclose

from bench.dynamics import (
    A4_VIBRATION_COMPLIANCE,
    QUILL_LATERAL,
    QUILL_LONGITUDINAL,
    TABLE_3_1_HZ,
    ServoSettings,
    dynamic_model,
    dynamic_spec,
    exact_frf,
    hold_equilibrium,
    linearize,
    mck,
    modal_posture,
    modes,
)
from bench.robot.a4 import a4_nominal, a4_random_postures
from bench.robot.mjcf import qpos_from_theta, site_positions_mujoco
from bench.static.lab import a4_lab
from calib.kinematics.chain import site_positions

TABLE = np.array(TABLE_3_1_HZ)
SITES = ("ball1", "ball2", "ball3")


@pytest.fixture(scope="module")
def robot():
    """Servos on at the modal posture, a position sensor and force inputs on ball1."""
    return dynamic_model(sensor_sites=("ball1",), force_sites=("ball1",))


@pytest.fixture(scope="module")
def continuous(robot):
    m, _, _ = robot
    return modes(m, sites=SITES)


@pytest.fixture(scope="module")
def discrete(robot):
    m, _, _ = robot
    return modes(linearize(m), sites=SITES)


def test_table_3_1_at_modal_posture_servos_on(continuous):
    md = continuous
    f = md.freq_hz[:12]
    print("\n" + md.table(14))
    print("model [Hz]:", np.round(f, 2), "\nTable 3.1: ", TABLE)
    assert np.all(np.abs(f / TABLE - 1) < 0.10)
    assert md.freq_hz[12] > 100.0  # the next mode is a servo (motor) mode
    # thesis 3.3.4.3: 71 Hz lateral, 88 (90) Hz longitudinal bending of the vertical link
    assert md.fraction(QUILL_LATERAL, 10) > 0.5
    assert md.fraction(QUILL_LONGITUDINAL, 11) > 0.5
    assert md.dominant(10) == QUILL_LATERAL and md.dominant(11) == QUILL_LONGITUDINAL
    assert np.all((md.damping_ratio[:12] > 0.005) & (md.damping_ratio[:12] < 0.05))


def test_quill_modes_move_the_crd_across_and_along_the_lower_arm(robot, continuous):
    m, qpos, ctrl = robot
    d = mujoco.MjData(m)
    d.qpos[:], d.ctrl[:] = qpos, ctrl
    mujoco.mj_forward(m, d)
    R_world_link2 = d.xmat[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "link2")].reshape(3, 3)
    lateral = np.abs(R_world_link2.T @ continuous.site_shapes[0, :, 10])
    longitudinal = np.abs(R_world_link2.T @ continuous.site_shapes[0, :, 11])
    assert lateral[0] > 2 * lateral[1]  # link2 x: across the lower arm
    assert longitudinal[1] > 2 * longitudinal[0]  # link2 y: along it


def test_servos_off_brakes_shift_frequencies_little(continuous):
    m_b, _, _ = dynamic_model(servo=ServoSettings(mode="brakes"))
    brakes = modes(m_b)
    shift = brakes.freq_hz[:12] / continuous.freq_hz[:12] - 1
    print("\nbrakes vs servos on [%]:", np.round(100 * shift, 2))
    print(
        "damping on / brakes [%]:",
        np.round(100 * continuous.damping_ratio[:12], 2),
        np.round(100 * brakes.damping_ratio[:12], 2),
    )
    assert np.all(np.abs(shift) < 0.15)
    assert np.all(shift > -1e-3)  # the locked motor only stiffens the robot
    # the motor modes (150 Hz with servos) go to the brake frequency, 300 Hz
    servo_modes = [i for i in range(len(brakes.freq_hz)) if brakes.dominant(i).startswith("servo")]
    assert servo_modes and min(brakes.freq_hz[servo_modes]) > 250.0
    assert np.all(np.abs(np.linalg.eigvals(linearize(m_b).A)) < 1.0)  # stable at 0.5 ms


def test_transitionfd_and_mck_agree(discrete, continuous):
    rel = discrete.freq_hz[:12] / continuous.freq_hz[:12] - 1
    assert np.all(np.abs(rel) < 0.005)
    for i in range(12):
        assert discrete.dominant(i) == continuous.dominant(i)


def _implicitfast_sdof(f_hz, zeta, h):
    """Continuous equivalent of one mode stepped by implicitfast (explicit k, implicit c)."""
    w = 2 * np.pi * f_hz
    e = 2 * zeta * w * h / (1 + 2 * zeta * w * h)
    k = (w * h) ** 2 / (1 + 2 * zeta * w * h)
    z = np.roots([1.0, -(2 - k - e), 1 - e])[0]
    s = np.log(z) / h
    return abs(s) / (2 * np.pi), -s.real / abs(s)


def test_implicitfast_half_millisecond_vs_continuous(robot, discrete, continuous):
    m, _, _ = robot
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.timestep == 0.0005
    df = discrete.freq_hz[:12] / continuous.freq_hz[:12] - 1
    dz = discrete.damping_ratio[:12] / continuous.damping_ratio[:12] - 1
    print("\nfrequency [%]:", np.round(100 * df, 3), "\ndamping [%]:  ", np.round(100 * dz, 2))
    # measured on the one A4 (docs/a4-model.md): frequencies within 0.21 % (0.09 % up to
    # 31 Hz), damping within 2.2 % (1 % but for modes 9 and 12, the stiffest-coupled);
    # not the 0.1 % / 1 % of the lower-frequency chain in docs/facts.md
    assert np.all(np.abs(df) < 0.0021)
    assert np.all(np.abs(df[:6]) < 0.0009)
    assert np.all(np.abs(dz) < 0.022)
    assert np.sum(np.abs(dz) > 0.0105) <= 2
    # the shift is that of explicit stiffness and implicit damping on each mode
    pred = np.array(
        [
            _implicitfast_sdof(f, z, m.opt.timestep)[0] / f - 1
            for f, z in zip(continuous.freq_hz[:12], continuous.damping_ratio[:12], strict=True)
        ]
    )
    assert_allclose(df, pred, atol=5e-4)


def test_discrete_integrator_inflates_damping(continuous):
    """docs/facts.md: ``discrete`` multiplies modal damping by several times at 0.5 ms."""
    m_d = dynamic_spec(a4_nominal()).compile()
    m_d.opt.integrator = mujoco.mjtIntegrator.mjINT_DISCRETE
    ratio = modes(linearize(m_d)).damping_ratio[:12] / continuous.damping_ratio[:12]
    print("\ndiscrete / continuous damping:", np.round(ratio, 2))
    assert np.median(ratio) > 2.0


def test_exact_frf_control_and_direct_agree(robot):
    m, _, _ = robot
    lin = linearize(m)
    rows = lin.output_indices(["ball1_pos.x", "ball1_pos.y", "ball1_pos.z"])
    u = lin.input_index("ball1_fx")
    f = np.concatenate([np.linspace(1.0, 200.0, 400), [88.0, 9.0, 71.0]])  # unsorted on purpose
    H_c = exact_frf(lin, f, u, rows, method="control")
    H_d = exact_frf(lin, f, u, rows, method="direct")
    assert H_c.shape == (3, len(f))
    assert np.max(np.abs(H_c - H_d) / np.abs(H_d).max(axis=1, keepdims=True)) < 1e-10
    # DC gain of the discrete model = static compliance J K^-1 J^T of the continuous one
    _, _, K = mck(m, lin.qpos, lin.ctrl)
    d = mujoco.MjData(m)
    d.qpos[:] = lin.qpos
    mujoco.mj_forward(m, d)
    jac = np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jac, None, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ball1"))
    static = jac @ np.linalg.solve(K, jac.T[:, 0])
    H0 = exact_frf(lin, [0.0], u, rows, method="direct")[:, 0]
    assert_allclose(H0.real, static, rtol=1e-4, atol=1e-4 * np.abs(static).max())


def test_mck_is_the_force_jacobian(robot):
    """K and C from springs, servo gains and d(qfrc_bias) = minus the Jacobians of all forces."""
    m, qpos, ctrl = robot
    M, C, K = mck(m, qpos, ctrl)
    d = mujoco.MjData(m)
    d.ctrl[:] = ctrl

    def force(q, v):
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        return d.qfrc_passive + d.qfrc_actuator - d.qfrc_bias

    h = 1e-6
    K_fd = np.zeros_like(K)
    C_fd = np.zeros_like(C)
    v0 = np.zeros(m.nv)
    for k in range(m.nv):
        e = np.zeros(m.nv)
        e[k] = h
        K_fd[:, k] = -(force(qpos + e, v0) - force(qpos - e, v0)) / (2 * h)
        C_fd[:, k] = -(force(qpos, e) - force(qpos, -e)) / (2 * h)
    assert_allclose(K, K_fd, rtol=1e-6, atol=1e-6 * np.abs(K).max())
    assert_allclose(C, C_fd, rtol=1e-6, atol=1e-6 * np.abs(C).max())
    assert np.allclose(M, M.T)


def test_equilibrium_is_at_rest_with_servos_on_target(robot):
    m, qpos, ctrl = robot
    theta = modal_posture()
    adr = [
        m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"joint{i}")]
        for i in range(1, 5)
    ]
    assert_allclose(qpos[adr], theta, rtol=0, atol=0)
    assert_allclose(ctrl[:4], theta, rtol=0, atol=0)
    d = mujoco.MjData(m)
    assert m.nkey == 1
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "equilibrium"))
    mujoco.mj_forward(m, d)
    assert np.max(np.abs(d.qacc)) < 1e-6
    # the quill's servo carries the weight of quill, wrist and CRD (3.35 kg)
    servo3 = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "servo3")
    assert_allclose(m.actuator_biasprm[servo3, 0], 3.35 * 9.81, rtol=1e-3)
    for _ in range(200):  # 0.1 s
        mujoco.mj_step(m, d)
    assert np.max(np.abs(d.qpos - qpos)) < 1e-9
    # gravity sag of the CRD balls: the static lab's (one A4; its servos hold exactly too),
    # solved there by bench.robot.statics, here by the servos' equilibrium
    sag = site_positions_mujoco(m, theta, SITES)[0] - np.array(
        [d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s)] for s in SITES]
    )
    nominal = a4_nominal()
    lab = a4_lab(nominal, nominal, servo=None, warmup=None)
    V = lab.command(theta[None])
    rng = np.random.default_rng(0)
    static_sag = (
        lab.site_positions(nominal, V, rng, noise=False)[0]
        - replace(lab, compliance=()).site_positions(nominal, V, rng, noise=False)[0]
    )
    assert 1e-3 < np.max(np.linalg.norm(sag, axis=1))  # Table 3.1 needs a soft robot
    assert_allclose(-sag, static_sag, rtol=1e-6, atol=1e-9)


def test_undeflected_model_has_calib_kinematics():
    model = a4_nominal()
    rng = np.random.default_rng(7)
    theta = np.vstack([modal_posture(), a4_random_postures(rng, 20)])
    m = dynamic_spec(model).compile()
    V = model.readings_for(theta)
    mj = site_positions_mujoco(m, theta, SITES)  # compliant joints at 0
    for k, s in enumerate(SITES):
        assert_allclose(mj[:, k], site_positions(model, V, s), rtol=0, atol=1e-12)
    # gravity off: the equilibrium has no deflection at all
    m.opt.gravity[:] = 0.0
    eq = hold_equilibrium(m, modal_posture())
    assert np.all(eq.deflection == 0.0)
    assert_allclose(eq.qpos, qpos_from_theta(m, modal_posture()), rtol=0, atol=0)


@pytest.mark.parametrize("theta_index", [0, 1])
def test_compliant_joint_is_its_parameter(theta_index):
    """A deflection of each compliant joint = the change of its named parameter (first order)."""
    model = a4_nominal()
    theta = modal_posture() if theta_index == 0 else np.array([0.3, 1.1, 0.05, 5.9])
    m = dynamic_spec(model, theta=theta).compile()
    d = mujoco.MjData(m)
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in SITES]
    q0 = qpos_from_theta(m, theta)
    V = model.readings_for(theta[None])
    p0 = np.array([site_positions(model, V, s)[0] for s in SITES])
    delta = 1e-6
    for cj in A4_VIBRATION_COMPLIANCE:
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, cj.name)
        d.qpos[:] = q0
        d.qpos[m.jnt_qposadr[jid]] = delta
        mujoco.mj_kinematics(m, d)
        dp_mj = d.site_xpos[ids] - p0
        vec = model.vector()
        vec[model.parameter(cj.parameter).index] += delta
        moved = model.with_vector(vec)
        dp_calib = np.array([site_positions(moved, V, s)[0] for s in SITES]) - p0
        scale = np.linalg.norm(dp_calib)
        assert scale > 1e-9, cj.name
        assert np.linalg.norm(dp_mj - dp_calib) / scale < 1e-5, cj.name


def test_linearize_outputs_and_refuses_rk4(robot):
    m, qpos, ctrl = robot
    lin = linearize(m, qpos, ctrl, sensors=["ball1_pos"])
    assert lin.A.shape == (2 * m.nv, 2 * m.nv)
    assert lin.B.shape == (2 * m.nv, m.nu)
    assert lin.C.shape == (3, 2 * m.nv) and lin.D.shape == (3, m.nu)
    assert lin.input_names[:4] == ("servo1", "servo2", "servo3", "servo4")
    assert np.all(np.abs(np.linalg.eigvals(lin.A)) < 1.0)  # stable at 0.5 ms
    with pytest.raises(ValueError, match="no sensor"):
        linearize(m, qpos, ctrl, sensors=["nope"])
    m_rk4 = dynamic_spec(a4_nominal()).compile()
    m_rk4.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    with pytest.raises(ValueError, match="RK4"):
        linearize(m_rk4)


def test_servo_settings():
    s = ServoSettings()
    kp, kv = s.gains(0.5)
    w = 2 * np.pi * 150.0
    assert_allclose([kp, kv], [0.5 * w**2, 2 * 0.7 * 0.5 * w])
    kb, _ = ServoSettings(mode="brakes").gains(0.5)
    assert kb == pytest.approx(4 * kp)
    with pytest.raises(ValueError):
        ServoSettings(mode="off")
    with pytest.raises(ValueError):
        s.gains(0.0)
