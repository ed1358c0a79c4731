"""The virtual static lab: instruments and physics, each checked with its statistic.

Conventions: every random draw comes from a seeded ``np.random.Generator``;
statistical tolerances are two-sided 99.9 % intervals of the statistic under
the instrument's own declared noise (chi-square for sample variances, normal
for sample means, binomial for frequencies), so a correct instrument fails a
check with probability 1e-3 and a wrong one by a fixed, seeded margin.
Deterministic physics is checked to rounding (1e-12 m) or to a bound derived
from the neglected order.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest
from scipy import stats

from bench.robot.a4 import a4_nominal, a4_posture_plan, a4_random_postures
from bench.robot.compliance import (
    A4_STATIC_COMPLIANCE,
    CompliantJoint,
    add_compliance,
    compliant_dofs,
)
from bench.robot.mjcf import (
    build_spec,
    compile_model,
    joint_qpos_addresses,
    site_positions_mujoco,
)
from bench.robot.statics import static_equilibrium
from bench.static.experiments import (
    cma_repeatability,
    collect_run,
    robot_repeatability,
    thesis_runs,
    warmup_drift,
)
from bench.static.lab import CMA, LBF, WARM, Load, Servo, a4_lab
from bench.static.synthetic import perturb
from calib.kinematics.chain import site_positions

IN = 0.0254
DEG = np.pi / 180
SEED = 20261212
SITES = ("ball1", "ball2", "ball3")
#: two-sided 99.9 % points
Z999 = float(stats.norm.isf(0.0005))


def chi2_interval(dof: int) -> tuple[float, float]:
    """99.9 % interval of ``s^2 / sigma^2`` for a sample variance with ``dof`` degrees."""
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], dof)
    return float(lo / dof), float(hi / dof)


@pytest.fixture(scope="module")
def nominal():
    return a4_nominal()


@pytest.fixture(scope="module")
def truth(nominal):
    return perturb(nominal, np.random.default_rng(SEED))


@pytest.fixture(scope="module")
def lab(truth, nominal):
    """The default lab: thesis instruments, servo, warm-up, compliance, gravity."""
    return a4_lab(truth, nominal)


def calib_sites(model, V) -> np.ndarray:
    """Site positions from calib's kinematics, rows posture-major as the lab writes them."""
    return np.stack([site_positions(model, V, s) for s in SITES], axis=1).reshape(-1, 3)


# -- CMA ---------------------------------------------------------------------------------------


def test_cma_readings_of_a_fixed_point_have_the_declared_std_and_zero_mean():
    cma = CMA()
    assert cma.noise == pytest.approx(0.001 * IN, rel=1e-15)  # thesis: +/- 0.001 in
    n = 4000
    p = np.tile([0.41, -0.23, 0.29], (n, 1))
    dev = cma.read(p, np.random.default_rng(1)) - p
    lo, hi = chi2_interval(n - 1)
    ratio = dev.var(axis=0, ddof=1) / cma.noise**2
    assert np.all((lo < ratio) & (ratio < hi)), ratio
    # the mean error of n readings is N(0, sigma^2 / n)
    assert np.all(np.abs(dev.mean(axis=0)) < Z999 * cma.noise / np.sqrt(n))


def test_cma_repeatability_run_pools_to_the_declared_noise(lab):
    rep = cma_repeatability(lab, np.random.default_rng(2), n_postures=5, repeats=20)
    # 5 postures x 3 axes sample variances with 19 dof each: pooled 285 dof
    dof = 5 * 3 * (rep.repeats - 1)
    lo, hi = chi2_interval(dof)
    assert lo < rep.pooled_std**2 / lab.cma.noise**2 < hi


def test_cma_zero_shift_moves_every_reading_by_minus_the_shift():
    shift = np.array([0.050, -0.030, 0.020]) * IN
    p = np.random.default_rng(3).uniform(-0.8, 0.8, (50, 3))  # points in the workspace [m]
    a = CMA().read(p, np.random.default_rng(4))
    b = CMA(zero_shift=shift).read(p, np.random.default_rng(4))
    # same noise draws: the difference is the shift to rounding of ~1 m values
    np.testing.assert_allclose(b - a, np.broadcast_to(-shift, p.shape), rtol=0, atol=1e-15)


# -- encoders ----------------------------------------------------------------------------------


def test_command_returns_whole_counts_of_the_controllers_model(lab, nominal):
    theta = a4_random_postures(np.random.default_rng(5), 40)
    V = lab.command(theta)
    assert V.shape == (40, 4)
    np.testing.assert_array_equal(V, np.round(V))
    # rounding, nothing else: within half a count of the controller's exact readings
    assert np.max(np.abs(V - nominal.readings_for(theta))) <= 0.5


def test_one_count_is_2pi_over_50000_rad_and_2e_5_in_for_the_quill(lab, nominal):
    count = np.array([2 * np.pi / 50000, 2 * np.pi / 50000, 2e-5 * IN, 2 * np.pi / 50000])
    np.testing.assert_allclose(nominal.k, count, rtol=1e-15)
    theta = a4_random_postures(np.random.default_rng(6), 20)
    V0 = lab.command(theta)
    for j in range(4):
        step = np.zeros(4)
        step[j] = 7 * count[j]
        np.testing.assert_array_equal(
            lab.command(theta + step) - V0, np.tile(7 * np.eye(4)[j], (20, 1))
        )
    # one link revolution is 50,000 counts; one inch of quill travel too
    turn = np.array([2 * np.pi, 0, 1.0 * IN, 2 * np.pi])
    np.testing.assert_array_equal(lab.command(theta + turn) - V0, [[50000, 0, 50000, 50000]] * 20)


def test_readings_map_to_joint_variables_through_the_truths_theta0_and_k(lab, truth, nominal):
    rigid = replace(lab, servo=None, warmup=None, compliance=(), gravity=False)
    theta_cmd = a4_posture_plan()[::3]
    meas = rigid.measure(theta_cmd, np.random.default_rng(7), noise=False)
    V = meas.readings[:: len(SITES)]
    # eq. 2.4 written out with the true transducers, then MuJoCo at those joint variables
    theta_true = truth.theta0 + truth.k * V
    p = site_positions_mujoco(compile_model(truth), theta_true, SITES).reshape(-1, 3)
    np.testing.assert_allclose(meas.position, p, rtol=0, atol=1e-12)
    # and not through the controller's nominal transducers: those miss by a lot
    theta_nom = nominal.theta0 + nominal.k * V
    p_nom = site_positions_mujoco(compile_model(truth), theta_nom, SITES).reshape(-1, 3)
    assert np.max(np.abs(meas.position - p_nom)) > 0.05 * IN


# -- servo -------------------------------------------------------------------------------------


def test_one_way_approach_offsets_are_half_the_backlash_plus_jitter():
    servo = Servo()
    n = 20000
    off = servo.offsets(np.random.default_rng(8), n)
    assert off.shape == (n, 4)
    # mean: N(b/2, jitter^2 / n) per joint
    assert np.all(np.abs(off.mean(axis=0) - servo.backlash / 2) < Z999 * servo.jitter / np.sqrt(n))
    lo, hi = chi2_interval(n - 1)
    ratio = off.var(axis=0, ddof=1) / servo.jitter**2
    assert np.all((lo < ratio) & (ratio < hi)), ratio
    np.testing.assert_array_equal(
        servo.offsets(np.random.default_rng(8), 3, jitter=False),
        np.tile(servo.backlash / 2, (3, 1)),
    )


def test_random_approach_offsets_are_plus_or_minus_half_the_backlash_with_equal_odds():
    servo = Servo(approach="random")
    n = 20000
    off = servo.offsets(np.random.default_rng(9), n)
    # same seed without jitter: the same sides (jitter is drawn first either way)
    side = servo.offsets(np.random.default_rng(9), n, jitter=False)
    half = servo.backlash / 2
    assert np.all(np.isclose(np.abs(side), half, rtol=0, atol=1e-18))
    up = side > 0
    # each side with probability 1/2: binomial 99.9 % interval of the frequency
    assert np.all(np.abs(up.mean(axis=0) - 0.5) < Z999 * 0.5 / np.sqrt(n))
    for j in range(4):
        for mask, mean in ((up[:, j], half[j]), (~up[:, j], -half[j])):
            m = mask.sum()
            assert abs(off[mask, j].mean() - mean) < Z999 * servo.jitter[j] / np.sqrt(m)
    # the jitter on top is that of the one-way approach
    lo, hi = chi2_interval(n - 1)
    ratio = (off - side).var(axis=0, ddof=1) / servo.jitter**2
    assert np.all((lo < ratio) & (ratio < hi)), ratio


def test_one_way_backlash_is_a_theta0_offset_of_half_the_lost_motion(lab, truth):
    rigid = replace(lab, warmup=None, compliance=(), gravity=False)  # default servo
    V = rigid.command(a4_posture_plan()[::4])
    meas = rigid.measure_counts(V, np.random.default_rng(10), noise=False)
    shifted = replace(truth, theta0=truth.theta0 + rigid.servo.backlash / 2)
    np.testing.assert_allclose(meas.position, calib_sites(shifted, V), rtol=0, atol=1e-12)


def test_robot_repeatability_is_about_the_thesis_figures(lab):
    # "+/-" is read as the per-axis standard deviation of repeated readings, CMA included
    # (summary_markdown in bench.static.campaign quotes pooled_std against +/- 0.002 and
    # +/- 0.008 in); the bands are about a factor 1.5 either side of the thesis' figures
    one = robot_repeatability(lab, np.random.default_rng(11), approach="one-way")
    rnd = robot_repeatability(lab, np.random.default_rng(12), approach="random")
    assert 0.0015 < one.pooled_std / IN < 0.003
    assert 0.006 < rnd.pooled_std / IN < 0.012
    assert rnd.pooled_std > 2 * one.pooled_std


# -- warm-up -----------------------------------------------------------------------------------


def test_effective_truth_grows_the_arm_lengths_and_drifts_the_zeros(lab, truth):
    w = lab.warmup
    t_meas, t_zero = 1800.0, 600.0
    f = lambda t: 1 - np.exp(-t / w.time_constant_s)  # noqa: E731
    assert w.fraction(t_meas) == pytest.approx(f(t_meas), rel=1e-14)
    assert w.fraction(-5.0) == 0.0
    eff = lab.effective_truth(t_meas=t_meas, t_zero=t_zero)
    want = truth.shape.copy()
    want[1:4, :3] *= 1 + w.growth * f(t_meas)  # slots 2..n
    np.testing.assert_allclose(eff.shape, want, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(eff.shape[[0, 4]], truth.shape[[0, 4]])  # base and CRD
    np.testing.assert_array_equal(eff.shape[:, 3:], truth.shape[:, 3:])  # no angle changes
    drift = w.zero_drift * (f(t_meas) - f(t_zero))
    np.testing.assert_allclose(eff.theta0 - truth.theta0, drift, rtol=1e-9, atol=1e-18)
    np.testing.assert_array_equal(eff.k, truth.k)
    assert replace(lab, warmup=None).effective_truth(t_meas=0.0, t_zero=WARM) is truth


def test_zeroing_at_measurement_time_cancels_the_zero_drift(lab, truth):
    for t in (0.0, 900.0, 3600.0, WARM):
        np.testing.assert_array_equal(lab.effective_truth(t_meas=t, t_zero=t).theta0, truth.theta0)
    # zeroed cold and measured warm: the full drift
    cold = lab.effective_truth(t_meas=WARM, t_zero=0.0)
    np.testing.assert_allclose(
        cold.theta0 - truth.theta0, lab.warmup.zero_drift * lab.warmup.fraction(WARM), rtol=1e-9
    )


def test_warmup_drift_without_instrument_noise_is_the_thesis_figure_and_time_constant(lab):
    # no servo and a perfect CMA: what remains is the growth itself (compliance and gravity
    # stay on; their change with the growth is second order): |p(t) - p(0)| = D f(t) exactly
    quiet = replace(lab, servo=None, cma=CMA(noise=0.0))
    w = warmup_drift(quiet, np.random.default_rng(13))
    assert 0.006 < w.max_error / IN < 0.014  # thesis: +/- 0.010 in
    assert w.time_constant_s == pytest.approx(lab.warmup.time_constant_s, rel=1e-3)


def _drift_over_seeds(nominal, *, warm: bool, seeds=range(10)):
    out = []
    for seed in seeds:
        rng = np.random.default_rng(1000 + seed)
        lab = a4_lab(perturb(nominal, rng), nominal)
        if not warm:
            lab = replace(lab, warmup=None)
        w = warmup_drift(lab, rng)
        out.append((w.max_error / IN, w.time_constant_s))
    return np.array(out)


@pytest.fixture(scope="module")
def drift_runs(nominal):
    return _drift_over_seeds(nominal, warm=True)


def test_warmup_drift_of_the_default_lab_is_about_the_thesis_figure_on_median(drift_runs, lab):
    # medians over 10 independent labs: half of the runs on either side
    med_err, med_tau = np.median(drift_runs, axis=0)
    assert 0.006 < med_err < 0.014
    assert 0.5 < med_tau / lab.warmup.time_constant_s < 2.0


def test_warmup_drift_of_the_default_lab_is_within_the_bands_for_every_lab(drift_runs, lab):
    err, tau = drift_runs.T
    assert np.all((0.006 < err) & (err < 0.014)), err
    ratio = tau / lab.warmup.time_constant_s
    assert np.all((0.5 < ratio) & (ratio < 2.0)), tau


def test_warmup_drift_without_warmup_reports_less_than_the_drift_band(nominal):
    err = _drift_over_seeds(nominal, warm=False)[:, 0]
    # the lower end of the band the warm robot must reach
    assert np.all(err < 0.006), err


# -- MuJoCo against calib ------------------------------------------------------------------------


@pytest.mark.parametrize("compliance", [A4_STATIC_COMPLIANCE, ()], ids=["compliant", "rigid"])
def test_mujoco_lab_equals_calib_kinematics_of_the_effective_truth(lab, compliance):
    weightless = replace(lab, servo=None, compliance=compliance, gravity=False)
    V = weightless.command(a4_random_postures(np.random.default_rng(14), 25))
    t_meas, t_zero = 3000.0, 0.0  # part warm, zeroed cold: growth and drift both present
    meas = weightless.measure_counts(
        V, np.random.default_rng(15), t_meas=t_meas, t_zero=t_zero, noise=False
    )
    eff = weightless.effective_truth(t_meas=t_meas, t_zero=t_zero)
    np.testing.assert_allclose(meas.position, calib_sites(eff, V), rtol=0, atol=1e-12)


def test_compliant_joints_sit_at_zero_without_gravity_or_load(lab, truth):
    weightless = replace(lab, gravity=False)
    m = weightless.mujoco_model(truth)
    d = mujoco.MjData(m)
    dofs = compliant_dofs(m, weightless.compliance)
    q = m.qpos0.copy()
    q[joint_qpos_addresses(m, 4)] = a4_posture_plan()[5]
    eq = static_equilibrium(m, d, q, dofs)
    assert eq.iterations == 0
    np.testing.assert_array_equal(eq.deflection, np.zeros(len(dofs)))


# -- static equilibrium --------------------------------------------------------------------------


def _model_and_qpos(lab, rigid, theta):
    m = lab.mujoco_model(rigid)
    q = m.qpos0.copy()
    q[joint_qpos_addresses(m, rigid.n_joints)] = theta
    return m, q


def test_gravity_equilibrium_balances_and_does_not_depend_on_the_start(lab, truth):
    rng = np.random.default_rng(16)
    for theta in a4_posture_plan()[::7]:
        m, q = _model_and_qpos(lab, truth, theta)
        d = mujoco.MjData(m)
        dofs = compliant_dofs(m, lab.compliance)
        eq = static_equilibrium(m, d, q, dofs)
        assert eq.residual < 1e-8
        assert eq.iterations < 30
        # the balance, recomputed independently at the solution
        d.qpos[:] = eq.qpos
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        assert np.max(np.abs(d.qfrc_passive[dofs] - d.qfrc_bias[dofs])) < 1e-8
        start = q.copy()
        start[dofs] = 1e-3 * rng.standard_normal(len(dofs))
        eq2 = static_equilibrium(m, d, start, dofs)
        # residual tolerance 1e-10 N m over stiffness >= 1.5e4 N m/rad: 1e-14 rad
        np.testing.assert_allclose(eq2.deflection, eq.deflection, rtol=0, atol=1e-13)
        assert np.max(np.abs(eq.deflection)) > 1e-6  # gravity does deflect the robot


def test_gravity_deflection_is_generalized_gravity_over_stiffness_to_first_order(lab, truth):
    k = np.array([c.stiffness for c in lab.compliance])
    for theta in a4_posture_plan()[::5]:
        m, q = _model_and_qpos(lab, truth, theta)
        d = mujoco.MjData(m)
        dofs = compliant_dofs(m, lab.compliance)
        d.qpos[:] = q
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        linear = -d.qfrc_bias[dofs] / k  # gravity force at zero deflection over stiffness
        eq = static_equilibrium(m, d, q, dofs)
        # the neglected term is (dG/dq) delta / k_i: gravity's own stiffness is at most
        # M g R (total mass, reach R < 1 m) per rad of deflection and M g per m of slide
        # (R = 1 m converts both); measured: ~5e-4 of the deflection, bound ~1e-2
        M = float(m.body_mass.sum())
        bound = M * 9.81 * 1.0 * np.sum(np.abs(linear)) / k
        assert np.all(np.abs(eq.deflection - linear) <= bound)
        assert np.max(np.abs(linear)) > 1e-6


@pytest.fixture(scope="module")
def load_displacements(lab):
    """Loaded minus unloaded site positions [m] (36 postures x 3 balls) for 5 and 10 lb."""
    quiet = replace(lab, servo=None)
    V = quiet.command(a4_posture_plan())
    rng = np.random.default_rng(17)  # unused: noise-free and no servo
    p0 = quiet.measure_counts(V, rng, noise=False).position
    out = {}
    for lb in (5.0, 10.0):
        load = Load(force=np.array([lb * LBF, 0.0, 0.0]))
        out[lb] = quiet.measure_counts(V, rng, noise=False, load=load).position - p0
    return out


def test_five_pound_load_along_x_moves_the_end_effector_mostly_along_x(load_displacements):
    d = load_displacements[5.0]
    assert np.all(d[:, 0] > 0)  # positive dot product with +x at every posture and ball
    mean_abs = np.mean(np.abs(d), axis=0)
    assert mean_abs[0] > mean_abs[1] and mean_abs[0] > mean_abs[2]
    # the one A4 (docs/a4-model.md): 0.034-0.070 in at the worst ball over the plan, a tip
    # stiffness of 13-26 N/mm; the mean over every ball lies inside that band
    assert 0.03 < np.mean(np.linalg.norm(d, axis=1)) / IN < 0.07


def test_load_deflection_is_linear_in_the_force(load_displacements):
    d5, d10 = load_displacements[5.0], load_displacements[10.0]
    assert np.max(np.abs(d10 - 2 * d5)) < 0.01 * np.max(np.abs(2 * d5))


def test_pedestal_slides_deflect_by_force_over_stiffness(lab, truth):
    force = np.array([5 * LBF, 0.0, 0.0])
    names = ("c1_slide_x", "c1_slide_y")
    k = {c.name: c.stiffness for c in lab.compliance}
    assert k["c1_slide_x"] > 0 and k["c1_slide_y"] > 0
    for theta in a4_posture_plan()[::9]:
        m, q = _model_and_qpos(lab, truth, theta)
        d = mujoco.MjData(m)
        dofs = compliant_dofs(m, lab.compliance)
        ee = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "ee")
        free = static_equilibrium(m, d, q, dofs)
        loaded = static_equilibrium(m, d, q, dofs, force=force, point_body=(np.zeros(3), ee))
        d.qpos[:] = loaded.qpos
        mujoco.mj_kinematics(m, d)
        for name in names:
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            i = int(np.flatnonzero(dofs == m.jnt_dofadr[jid])[0])
            # a slide's generalized force is the force along its (fixed) axis, whatever the
            # posture; gravity's share is the same with and without the load
            want = force @ d.xaxis[jid] / k[name]
            got = loaded.deflection[i] - free.deflection[i]
            assert got == pytest.approx(want, rel=1e-9, abs=1e-15)
        # the base stands within ~0.2 deg of the CMA axes: F / k along x to 1e-4
        ix = int(np.flatnonzero(dofs == m.jnt_dofadr[m.joint("c1_slide_x").id])[0])
        dx = loaded.deflection[ix] - free.deflection[ix]
        assert dx == pytest.approx(5 * LBF / k["c1_slide_x"], rel=1e-4)


# -- compliance joints ---------------------------------------------------------------------------


def test_add_compliance_keeps_every_frame_at_zero_deflection(truth):
    plain = compile_model(truth)
    spec = build_spec(truth)
    add_compliance(spec, A4_STATIC_COMPLIANCE)
    comp = spec.compile()
    assert comp.nq == plain.nq + len(A4_STATIC_COMPLIANCE)
    dofs = compliant_dofs(comp, A4_STATIC_COMPLIANCE)
    np.testing.assert_array_equal(comp.qpos0[dofs], 0.0)
    dp, dc = mujoco.MjData(plain), mujoco.MjData(comp)
    bodies = ("link1", "link2", "link3", "link4", "ee")
    for theta in a4_random_postures(np.random.default_rng(18), 10):
        dp.qpos[joint_qpos_addresses(plain, 4)] = theta
        dc.qpos[:] = comp.qpos0
        dc.qpos[joint_qpos_addresses(comp, 4)] = theta
        mujoco.mj_kinematics(plain, dp)
        mujoco.mj_kinematics(comp, dc)
        for b in bodies:
            np.testing.assert_allclose(dc.body(b).xpos, dp.body(b).xpos, rtol=0, atol=1e-15)
            np.testing.assert_allclose(dc.body(b).xmat, dp.body(b).xmat, rtol=0, atol=1e-15)
        for s in SITES:
            np.testing.assert_allclose(dc.site(s).xpos, dp.site(s).xpos, rtol=0, atol=1e-15)
    # the chain joints keep their ranges and armature
    for j in ("joint1", "joint2", "joint3", "joint4"):
        np.testing.assert_array_equal(comp.joint(j).range, plain.joint(j).range)
        np.testing.assert_array_equal(comp.joint(j).armature, plain.joint(j).armature)


def test_add_compliance_keeps_the_home_keyframe(truth):
    plain = compile_model(truth)
    spec = build_spec(truth)
    add_compliance(spec, A4_STATIC_COMPLIANCE)
    comp = spec.compile()
    dp, dc = mujoco.MjData(plain), mujoco.MjData(comp)
    mujoco.mj_resetDataKeyframe(plain, dp, 0)
    mujoco.mj_resetDataKeyframe(comp, dc, 0)
    dofs = compliant_dofs(comp, A4_STATIC_COMPLIANCE)
    np.testing.assert_array_equal(dc.qpos[dofs], 0.0)
    np.testing.assert_array_equal(dc.qpos[joint_qpos_addresses(comp, 4)], dp.qpos[:4])


def test_compliant_joint_names_and_parameters():
    cases = {
        (1, "slide", "x"): "a1",
        (1, "slide", "y"): "b1",
        (3, "slide", "z"): "c3",
        (2, "hinge", "z"): "alpha2",
        (2, "hinge", "y"): "beta2",
        (3, "hinge", "x"): "gamma3",
    }
    for (slot, kind, axis), param in cases.items():
        cj = CompliantJoint(slot, kind, axis, 1e5)
        assert cj.parameter == param
        assert cj.name == f"c{slot}_{kind}_{axis}"
    # the one A4 (docs/a4-model.md): pedestal, upper arm, quill and wrist, 16 joints
    assert [c.parameter for c in A4_STATIC_COMPLIANCE] == [
        "a1", "b1", "gamma1", "beta1", "alpha1", "a2", "b2", "c2", "gamma2", "alpha2",
        "a3", "b3", "c3", "gamma3", "beta3", "alpha4",
    ]  # fmt: skip
    for bad in (("ball", "x", 1.0), ("hinge", "w", 1.0), ("hinge", "x", 0.0)):
        with pytest.raises(ValueError):
            CompliantJoint(1, *bad)


def _compliant_vs_parameter(model, cj: CompliantJoint, q: float) -> float:
    """Largest mismatch of site motions (compliant joint at ``q`` vs parameter + ``q``),
    relative to the largest motion."""
    spec = build_spec(model)
    add_compliance(spec, (cj,))
    m = spec.compile()
    d = mujoco.MjData(m)
    adr = joint_qpos_addresses(m, model.n_joints)
    cq = m.jnt_qposadr[m.joint(cj.name).id]
    theta = a4_posture_plan()[::4]
    V = model.readings_for(theta)

    def mj(qc):
        out = []
        for th in theta:
            d.qpos[:] = m.qpos0
            d.qpos[adr] = th
            d.qpos[cq] = qc
            mujoco.mj_kinematics(m, d)
            out.append([d.site(s).xpos.copy() for s in SITES])
        return np.array(out).reshape(-1, 3)

    v = model.vector().copy()
    v[model.parameter(cj.parameter).index] += q
    motion_c = calib_sites(model.with_vector(v), V) - calib_sites(model, V)
    motion_mj = mj(q) - mj(0.0)
    return float(np.max(np.abs(motion_mj - motion_c)) / np.max(np.abs(motion_c)))


COMPLIANCE_CASES = [
    (CompliantJoint(2, "hinge", "y", 1.5e6), 1e-5),
    (CompliantJoint(1, "slide", "x", 2e5), 1e-5),
]


@pytest.mark.parametrize(("cj", "q"), COMPLIANCE_CASES, ids=["beta2", "a1"])
def test_compliance_is_a_change_of_the_named_parameter_on_the_nominal_robot(nominal, cj, q):
    # no rotation in slots 1-4 of the nominal A4: S_i C(q) is S_i with the parameter + q
    # exactly, so the match is to rounding of the ~1e-5 m motions (1e-16 / 1e-6 m)
    assert _compliant_vs_parameter(nominal, cj, q) < 1e-6


@pytest.mark.parametrize(("cj", "q"), COMPLIANCE_CASES, ids=["beta2", "a1"])
def test_compliance_is_a_change_of_the_named_parameter_on_the_true_robot(truth, cj, q):
    assert _compliant_vs_parameter(truth, cj, q) < 1e-6


# -- reproducibility -----------------------------------------------------------------------------


def test_collect_run_is_reproducible_bit_for_bit(lab):
    spec = thesis_runs()[3]  # run IV: servo, warm-up, compliance, gravity and the load
    a = collect_run(lab, spec, np.random.default_rng(19), n_holdout=6)
    b = collect_run(lab, spec, np.random.default_rng(19), n_holdout=6)
    c = collect_run(lab, spec, np.random.default_rng(20), n_holdout=6)
    for field in ("data", "holdout", "data_exact", "holdout_exact"):
        x, y = getattr(a, field), getattr(b, field)
        np.testing.assert_array_equal(x.position, y.position)
        np.testing.assert_array_equal(x.readings, y.readings)
        assert x.posture == y.posture and x.site == y.site
    assert not np.array_equal(a.data.position, c.data.position)
    assert not np.array_equal(a.holdout.readings, c.holdout.readings)


def test_collect_run_effective_truth_reproduces_the_exact_data_of_a_rigid_lab(lab):
    rigid = replace(lab, compliance=(), gravity=False)  # servo (one-way) and warm-up stay
    for spec in thesis_runs()[:3]:
        run = collect_run(rigid, spec, np.random.default_rng(21), n_holdout=5)
        for exact in (run.data_exact, run.holdout_exact):
            V = exact.readings[:: len(SITES)]
            np.testing.assert_allclose(
                exact.position, calib_sites(run.effective_truth, V), rtol=0, atol=1e-12
            )


def test_servo_rejects_an_unknown_approach():
    with pytest.raises(ValueError, match="approach"):
        Servo(approach="sideways")
