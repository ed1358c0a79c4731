"""MuJoCo models built from parameter sets reproduce calib's forward kinematics."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest
from models import rprprr_random, six_r_perturbed
from numpy.testing import assert_allclose

from bench.robot.a4 import A4_JOINT_LIMITS, a4_nominal, a4_random_postures
from bench.robot.mjcf import (
    A4_MJCF,
    body_poses_mujoco,
    build_spec,
    chain_spec,
    compile_model,
    load_spec,
    qpos_from_theta,
    quat_from_euler_zyx,
    site_positions_mujoco,
)
from bench.robot.mjcf_write import write_mjcf
from calib.kinematics.chain import chain_frames, site_positions
from calib.kinematics.model import RobotModel, Site
from calib.kinematics.transforms import matrix_from_euler_zyx

N_POSTURES = 50
TOL = 1e-12  # m, and unitless for rotation matrices
MM = 1e-3
DEG = np.pi / 180.0


def a4_perturbed_all(rng: np.random.Generator) -> RobotModel:
    """The nominal A4 with every parameter perturbed: N(0, 5 mm), N(0, 2 deg), theta0, k."""
    nominal = a4_nominal()
    shape = nominal.shape.copy()
    shape[:, :3] += rng.normal(0.0, 5 * MM, (5, 3))
    shape[:, 3:] += rng.normal(0.0, 2 * DEG, (5, 3))
    unit = np.array([DEG, DEG, MM, DEG])  # theta0 per joint: 1 deg or 1 mm
    theta0 = nominal.theta0 + rng.normal(0.0, 1.0, 4) * unit
    k = nominal.k * (1.0 + rng.normal(0.0, 1e-3, 4))
    sites = tuple(replace(s, xyz=s.xyz + rng.normal(0.0, 1 * MM, 3)) for s in nominal.sites)
    return replace(nominal, shape=shape, theta0=theta0, k=k, sites=sites)


def a4_readings(model: RobotModel, rng: np.random.Generator) -> np.ndarray:
    """Readings whose joint variables are uniform within the A4 limits, shape (N, 4)."""
    return model.readings_for(a4_random_postures(rng, N_POSTURES))


def rprprr_readings(rng: np.random.Generator) -> np.ndarray:
    """Readings of :func:`rprprr_random`: +/-3000 counts (R, ~3 rad), +/-1000 (P, ~0.1 m)."""
    span = np.array([3000, 1000, 3000, 1000, 3000, 3000])
    return rng.uniform(-1, 1, (N_POSTURES, 6)) * span


def assert_matches_calib(model: RobotModel, mj_model: mujoco.MjModel, V: np.ndarray) -> float:
    """Sites, every slot frame and the end-effector quaternion against calib; max error."""
    theta = model.joint_values(V)
    names = [s.name for s in model.sites]
    p_mj = site_positions_mujoco(mj_model, theta, names)
    assert p_mj.shape == (len(V), len(names), 3)
    p_calib = np.stack([site_positions(model, V, name) for name in names], axis=1)
    assert_allclose(p_mj, p_calib, rtol=0, atol=TOL)
    err = float(np.abs(p_mj - p_calib).max())

    frames = chain_frames(model, V)
    n = model.n_joints
    for slot in range(1, n + 2):
        body = "ee" if slot == n + 1 else f"link{slot}"
        T_mj = body_poses_mujoco(mj_model, theta, body)
        assert_allclose(T_mj, frames.T_world_slot[slot], rtol=0, atol=TOL)
        err = max(err, float(np.abs(T_mj - frames.T_world_slot[slot]).max()))

    # the end effector's xquat (w first) is calib's slot n + 1 rotation, up to sign
    data = mujoco.MjData(mj_model)
    ee = mj_model.body("ee").id
    for q, T in zip(qpos_from_theta(mj_model, theta), frames.T_world_slot[n + 1], strict=True):
        data.qpos[:] = q
        mujoco.mj_kinematics(mj_model, data)
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, T[:3, :3].ravel())
        xquat = data.xquat[ee] * np.sign(data.xquat[ee] @ quat)
        assert_allclose(xquat, quat, rtol=0, atol=TOL)
        assert_allclose(data.xmat[ee].reshape(3, 3), T[:3, :3], rtol=0, atol=TOL)
    return err


# -- rotations ----------------------------------------------------------------------


def test_quat_from_euler_zyx_is_rz_ry_rx():
    rng = np.random.default_rng(7)
    phi = rng.uniform(-4, 4, (200, 3))
    quat = quat_from_euler_zyx(phi)
    assert_allclose(np.linalg.norm(quat, axis=-1), 1.0, rtol=0, atol=1e-15)
    for q, R in zip(quat, matrix_from_euler_zyx(phi), strict=True):
        mat = np.empty(9)
        mujoco.mju_quat2Mat(mat, q)
        assert_allclose(mat.reshape(3, 3), R, rtol=0, atol=1e-15)
    # w first: a pure Rz(pi/2) is (cos 45, 0, 0, sin 45)
    assert_allclose(quat_from_euler_zyx([np.pi / 2, 0, 0]), [np.sqrt(0.5), 0, 0, np.sqrt(0.5)])


# -- forward kinematics against calib --------------------------------------------------


def test_a4_xml_as_written_is_the_nominal_a4():
    """The file itself (no builder) holds Table 2.2's values (to the digits written)."""
    model = a4_nominal()
    mj_model = mujoco.MjModel.from_xml_path(str(A4_MJCF))
    V = a4_readings(model, np.random.default_rng(1))
    names = [s.name for s in model.sites]
    p_calib = np.stack([site_positions(model, V, name) for name in names], axis=1)
    p_mj = site_positions_mujoco(mj_model, model.joint_values(V), names)
    assert_allclose(p_mj, p_calib, rtol=0, atol=1e-12)


def test_nominal_a4_matches_calib():
    model = a4_nominal()
    assert_matches_calib(model, compile_model(model), a4_readings(model, np.random.default_rng(2)))


def test_perturbed_a4_matches_calib():
    rng = np.random.default_rng(3)
    truth = a4_perturbed_all(rng)
    assert np.all(truth.shape != a4_nominal().shape)
    mj_model = compile_model(truth)
    assert_matches_calib(truth, mj_model, a4_readings(truth, rng))


def test_rprprr_chain_from_scratch_matches_calib():
    rng = np.random.default_rng(4)
    model = rprprr_random(rng)
    spec = build_spec(model)  # not RRPR: a bare chain
    mj_model = spec.compile()
    assert mj_model.nq == 6
    assert [mj_model.joint(f"joint{i}").type[0] for i in range(1, 7)] == [
        mujoco.mjtJoint.mjJNT_HINGE if j == "R" else mujoco.mjtJoint.mjJNT_SLIDE
        for j in model.joints
    ]
    assert_matches_calib(model, mj_model, rprprr_readings(rng))


def test_chain_spec_of_a4_and_six_r_match_calib():
    rng = np.random.default_rng(5)
    a4 = a4_perturbed_all(rng)
    assert_matches_calib(a4, chain_spec(a4).compile(), a4_readings(a4, rng))
    six_r = six_r_perturbed(rng)
    V = rng.uniform(-np.pi, np.pi, (N_POSTURES, 6))
    assert_matches_calib(six_r, chain_spec(six_r).compile(), V)


def test_build_spec_adds_missing_sites_on_their_slot_bodies():
    base = a4_nominal()
    extra = (
        Site("forearm", 2, np.array([0.01, 0.2, -0.05])),
        Site("quill_tip", 3, np.array([0.0, 0.0, -0.2])),
    )
    model = replace(base, sites=base.sites + extra)
    spec = build_spec(model)
    assert spec.site("forearm").parent.name == "link2"
    assert spec.site("quill_tip").parent.name == "link3"
    V = a4_readings(model, np.random.default_rng(6))
    assert_matches_calib(model, spec.compile(), V)


def test_builder_overrides_xml_orientations_given_as_euler():
    """The XML gives euler; after build_spec the quaternion from the model wins."""
    spec = load_spec()
    assert spec.body("ee").alt.type == mujoco.mjtOrientation.mjORIENTATION_EULER
    truth = a4_perturbed_all(np.random.default_rng(8))
    mj_model = build_spec(truth, spec=spec).compile()
    assert_allclose(mj_model.body("ee").quat, quat_from_euler_zyx(truth.shape[4, 3:]), atol=1e-15)


def test_crd_balls_follow_their_sites():
    truth = a4_perturbed_all(np.random.default_rng(11))
    mj_model = compile_model(truth)
    for s in truth.sites:
        assert_allclose(mj_model.geom(s.name).pos, s.xyz, rtol=0, atol=0)
        assert_allclose(mj_model.site(s.name).pos, s.xyz, rtol=0, atol=0)


def test_base_body_follows_slot_one():
    truth = a4_perturbed_all(np.random.default_rng(9))
    mj_model = compile_model(truth)
    assert_allclose(mj_model.body("base").pos, truth.shape[0, :3], rtol=0, atol=0)
    assert_allclose(mj_model.body("base").quat, quat_from_euler_zyx(truth.shape[0, 3:]), atol=1e-15)


# -- files ----------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["a4", "rprprr"])
def test_written_mjcf_reproduces_site_positions(tmp_path, which):
    rng = np.random.default_rng(10)
    if which == "a4":
        model = a4_perturbed_all(rng)
        V = a4_readings(model, rng)
    else:
        model = rprprr_random(rng)
        V = rprprr_readings(rng)
    built = compile_model(model)
    path = write_mjcf(model, tmp_path / "robot.xml")
    assert path == tmp_path / "robot.xml"
    assert [p.name for p in tmp_path.iterdir()] == ["robot.xml"]  # no temporary left
    loaded = mujoco.MjModel.from_xml_path(str(path))
    assert_matches_calib(model, loaded, V)
    # dynamics survive the round trip too (6 significant digits in the file)
    assert_allclose(loaded.body_mass, built.body_mass, rtol=1e-6)
    assert_allclose(loaded.body_inertia, built.body_inertia, rtol=1e-5, atol=1e-12)
    assert_allclose(loaded.jnt_range, built.jnt_range, rtol=0, atol=0)
    assert loaded.opt.timestep == 0.0005
    assert_allclose(loaded.opt.gravity, [0, 0, -9.81])


def test_write_mjcf_replaces_an_existing_file(tmp_path):
    path = tmp_path / "robot.xml"
    path.write_text("old")
    write_mjcf(a4_nominal(), path)
    assert mujoco.MjModel.from_xml_path(str(path)).nq == 4


# -- errors --------------------------------------------------------------------------


def test_joint_type_mismatch_raises():
    base = a4_nominal()
    rrrr = replace(base, joints="RRRR")
    with pytest.raises(ValueError, match=r"joint3.*slide"):
        build_spec(rrrr, spec=load_spec())


def test_joint_count_mismatch_raises():
    base = a4_nominal()
    three = RobotModel("RRP", "RRP", base.shape[:4], base.theta0[:3], base.k[:3])
    with pytest.raises(ValueError, match="link4"):
        build_spec(three, spec=load_spec())
    five = RobotModel("RRPRR", "RRPRR", np.zeros((6, 6)), np.zeros(5), np.ones(5))
    with pytest.raises(ValueError, match="link5"):
        build_spec(five, spec=load_spec())


def test_site_on_wrong_body_raises_and_leaves_the_spec_untouched():
    base = a4_nominal()
    moved = replace(base, shape=base.shape + 0.01, sites=(Site("ball1", 4, np.zeros(3)),))
    spec = load_spec()
    with pytest.raises(ValueError, match="ball1"):
        build_spec(moved, spec=spec)
    assert_allclose(spec.body("link1").pos, base.shape[0, :3], rtol=0, atol=1e-15)


def test_missing_xml_gives_clear_error(tmp_path):
    missing = tmp_path / "nope" / "a4.xml"
    with pytest.raises(FileNotFoundError, match="MJCF file not found") as info:
        load_spec(missing)
    assert str(missing) in str(info.value)


def test_qpos_from_theta_needs_the_chain_joints():
    mj_model = compile_model(a4_nominal())
    with pytest.raises(ValueError, match="joint5"):
        qpos_from_theta(mj_model, np.zeros(5))
    q = qpos_from_theta(mj_model, np.arange(8.0).reshape(2, 4))
    assert q.shape == (2, 4)


# -- the A4 asset ---------------------------------------------------------------------


def test_a4_model_structure():
    mj_model = mujoco.MjModel.from_xml_path(str(A4_MJCF))
    assert (mj_model.nq, mj_model.nv) == (4, 4)
    assert mj_model.opt.timestep == 0.0005
    assert_allclose(mj_model.opt.gravity, [0, 0, -9.81])
    for name in ("ball1", "ball2", "ball3"):
        sid = mj_model.site(name).id
        assert mj_model.body(mj_model.site_bodyid[sid]).name == "ee"
        ball = mj_model.geom(name)
        assert ball.type[0] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert_allclose(ball.size[0], 0.25 * 0.0254)
        assert_allclose(ball.pos, mj_model.site(name).pos, rtol=0, atol=0)
    types = [mj_model.joint(f"joint{i}").type[0] for i in range(1, 5)]
    hinge, slide = mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE
    assert types == [hinge, hinge, slide, hinge]
    # ranges of theta from bench.robot.a4, converted to SI
    si = np.array([DEG, DEG, 0.0254, DEG])
    for i in range(4):
        jnt = mj_model.joint(f"joint{i + 1}")
        assert jnt.limited[0]
        assert_allclose(jnt.range, A4_JOINT_LIMITS[i] * si[i], rtol=1e-15)
    # the home key is inside every range
    key = mj_model.key("home").qpos
    assert np.all((key >= mj_model.jnt_range[:, 0]) & (key <= mj_model.jnt_range[:, 1]))


def test_a4_masses_and_inertias_are_physical():
    mj_model = mujoco.MjModel.from_xml_path(str(A4_MJCF))
    masses = {f"link{i}": m for i, m in enumerate((12.0, 8.0, 2.0, 1.0), start=1)}
    for name, mass in masses.items():
        assert_allclose(mj_model.body(name).mass, mass)
    moving = ["link1", "link2", "link3", "link4", "ee"]
    for name in moving:
        body = mj_model.body(name)
        assert body.mass[0] > 0
        inertia = body.inertia
        assert np.all(inertia > 0)
        # principal moments obey the triangle inequality (a real mass distribution)
        assert np.all(2 * inertia <= inertia.sum() + 1e-15)
    # the base is static: welded to the world
    assert mj_model.body("base").weldid[0] == 0
