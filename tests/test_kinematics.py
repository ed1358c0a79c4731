"""Forward kinematics ``T = S1 J1 ... Sn Jn S(n+1)`` against hand-worked postures."""

from __future__ import annotations

import numpy as np
import pytest
from models import DEG, IN, a4, a4_perturbed, planar_2r, rprprr_random, six_r_perturbed
from numpy.testing import assert_allclose, assert_array_equal

from calib.kinematics.chain import chain_frames, pose_vector, site_positions, slot_poses
from calib.kinematics.model import RobotModel, Site


def rz(deg: float) -> np.ndarray:
    """Rz written out, angle in degrees (independent of calib.kinematics.transforms)."""
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


RX90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


# -- planar 2R -----------------------------------------------------------------------

L1, L2 = 0.7, 0.4

# (theta1, theta2) [rad] -> tip (x, y, z) [m] = (L1 c1 + L2 c12, L1 s1 + L2 s12, 0)
PLANAR_CASES = [
    ((0.0, 0.0), (1.1, 0.0, 0.0)),
    ((np.pi / 2, 0.0), (0.0, 1.1, 0.0)),
    ((np.pi / 2, -np.pi / 2), (0.4, 0.7, 0.0)),
    ((np.pi, np.pi / 2), (-0.7, -0.4, 0.0)),
    ((-np.pi / 2, np.pi), (0.0, -0.3, 0.0)),
]


@pytest.mark.parametrize(("theta", "tip"), PLANAR_CASES)
def test_planar_2r_tip(theta, tip):
    model = planar_2r(L1, L2)
    V = np.array([theta])  # theta0 = 0, k = 1: readings are the joint angles
    T = slot_poses(model, V)
    assert T.shape == (1, 4, 4)
    assert_allclose(T[0, :3, 3], tip, rtol=0, atol=1e-15)
    assert_allclose(T[0, :3, :3], rz(np.degrees(sum(theta))), rtol=0, atol=1e-15)
    assert_allclose(site_positions(model, V, "tip")[0], tip, rtol=0, atol=1e-15)


@pytest.mark.parametrize(("theta", "tip"), PLANAR_CASES)
def test_planar_2r_elbow_is_link2_origin(theta, tip):
    """Slot 2 (after S2 J2) sits at the elbow, (L1 c1, L1 s1, 0), turned by t1 + t2."""
    model = planar_2r(L1, L2)
    V = np.array([theta])
    elbow = [L1 * np.cos(theta[0]), L1 * np.sin(theta[0]), 0.0]
    assert_allclose(site_positions(model, V, "elbow")[0], elbow, rtol=0, atol=1e-15)
    T2 = slot_poses(model, V, 2)[0]
    assert_allclose(T2[:3, :3], rz(np.degrees(sum(theta))), rtol=0, atol=1e-15)
    # slot 1 is at the base, turned by t1 only
    T1 = slot_poses(model, V, 1)[0]
    assert_allclose(T1[:3, 3], 0.0, atol=0)
    assert_allclose(T1[:3, :3], rz(np.degrees(theta[0])), rtol=0, atol=1e-15)


# -- prismatic -----------------------------------------------------------------------


def test_single_prismatic_is_trans_z():
    """theta = theta0 + k V = 0.05 + 0.002 * 10 = 0.07 m along z."""
    model = RobotModel("P", "P", np.zeros((2, 6)), [0.05], [0.002])
    T = slot_poses(model, np.array([[10.0]]))[0]
    expected = np.eye(4)
    expected[2, 3] = 0.07
    assert_allclose(T, expected, rtol=0, atol=1e-15)


def test_prismatic_moves_along_rotated_joint_axis():
    """S1 = Trans(0.1, 0.2, 0.3) Rx(90 deg): the joint z axis is world -y.

    Tip = (0.1, 0.2, 0.3) + 0.07 * (0, -1, 0), then S2 = Trans(0, 0, 0.5) adds
    0.5 along the same axis: (0.1, 0.2 - 0.57, 0.3).
    """
    shape = np.array([[0.1, 0.2, 0.3, 0.0, 0.0, np.pi / 2], [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]])
    model = RobotModel("P", "P", shape, [0.05], [0.002])
    frames = chain_frames(model, np.array([[10.0]]))
    assert_allclose(frames.theta, [[0.07]], rtol=0, atol=1e-16)
    # joint frame: after S1, before the slide
    assert_allclose(frames.T_world_joint[0, 0, :3, 3], [0.1, 0.2, 0.3], rtol=0, atol=1e-16)
    assert_allclose(frames.T_world_joint[0, 0, :3, 2], [0.0, -1.0, 0.0], rtol=0, atol=1e-15)
    assert_allclose(frames.T_world_slot[1, 0, :3, 3], [0.1, 0.13, 0.3], rtol=0, atol=1e-15)
    assert_allclose(frames.T_world_slot[2, 0, :3, 3], [0.1, -0.37, 0.3], rtol=0, atol=1e-15)
    assert_allclose(frames.T_world_slot[2, 0, :3, :3], RX90, rtol=0, atol=1e-15)
    assert_array_equal(frames.T_world_slot[0, 0], np.eye(4))


# -- GE A4 ---------------------------------------------------------------------------
#
# Chain (inches, degrees): S1 = Trans(15.08, -8.5, 10.54); J1 = Rz(t1);
# S2 = Trans(0, 15.75, 0); J2 = Rz(t2); S3 = Trans(0, 11.81, 0); J3 = Trans_z(t3);
# S4 = Trans(0, 0, 1.5); J4 = Rz(t4); S5 = Trans(0.875, -0.125, 3) Rz(171) Rx(90).
# theta0 = (90, -117, 0.25, 200), k = 1: readings V = theta - theta0.
#
# Posture A, theta = (90, 0, 0.25 in, 0), V = (0, 117, 0, -200):
#   slot 1: origin (15.08, -8.5, 10.54), R = Rz(90) (link x -> world y, link y -> world -x)
#   slot 2: + Rz(90) (0, 15.75, 0) = (-15.75, 0, 0)  -> (-0.67, -8.5, 10.54), R = Rz(90)
#   joint 3 frame: + Rz(90) (0, 11.81, 0) = (-11.81, 0, 0) -> (-12.48, -8.5, 10.54)
#   slot 3: + 0.25 along z                             -> (-12.48, -8.5, 10.79), R = Rz(90)
#   slot 4: + (0, 0, 1.5), J4 = Rz(0)                  -> (-12.48, -8.5, 12.29), R = Rz(90)
#   slot 5: + Rz(90) (0.875, -0.125, 3) = (0.125, 0.875, 3) -> (-12.355, -7.625, 15.29)
#           R = Rz(90) Rz(171) Rx(90) = Rz(261) Rx(90): ZYX angles (-99, 0, 90) deg.
#
# Posture B, theta = (0, 90, 1 in, 45), V = (-90, 207, 0.75, -155):
#   slot 1: (15.08, -8.5, 10.54), R = I
#   slot 2: + (0, 15.75, 0)                            -> (15.08, 7.25, 10.54), R = Rz(90)
#   slot 3: + Rz(90) (0, 11.81, 0) + (0, 0, 1)          -> (3.27, 7.25, 11.54), R = Rz(90)
#   slot 4: + (0, 0, 1.5), R = Rz(90) Rz(45) = Rz(135)  -> (3.27, 7.25, 13.04)
#   slot 5: + Rz(135) (0.875, -0.125, 3) = r (-0.875 + 0.125, 0.875 + 0.125, .) with
#           r = sqrt(2)/2, i.e. (-0.75 r, r, 3) -> (3.27 - 0.75 r, 7.25 + r, 16.04)
#           R = Rz(306) Rx(90): ZYX angles (-54, 0, 90) deg.

R2 = np.sqrt(2.0) / 2.0
A4_CASES = {
    "A": {
        "V": [0.0, 117.0, 0.0, -200.0],
        "theta_file": [90.0, 0.0, 0.25, 0.0],
        "origins_in": [
            (15.08, -8.5, 10.54),
            (-0.67, -8.5, 10.54),
            (-12.48, -8.5, 10.79),
            (-12.48, -8.5, 12.29),
            (-12.355, -7.625, 15.29),
        ],
        "rz_deg": [90.0, 90.0, 90.0, 90.0],
        "tool_rz_deg": 261.0,
        "tool_zyx_deg": (-99.0, 0.0, 90.0),
        "joint3_origin_in": (-12.48, -8.5, 10.54),
    },
    "B": {
        "V": [-90.0, 207.0, 0.75, -155.0],
        "theta_file": [0.0, 90.0, 1.0, 45.0],
        "origins_in": [
            (15.08, -8.5, 10.54),
            (15.08, 7.25, 10.54),
            (3.27, 7.25, 11.54),
            (3.27, 7.25, 13.04),
            (3.27 - 0.75 * R2, 7.25 + R2, 16.04),
        ],
        "rz_deg": [0.0, 90.0, 90.0, 135.0],
        "tool_rz_deg": 306.0,
        "tool_zyx_deg": (-54.0, 0.0, 90.0),
        "joint3_origin_in": (3.27, 7.25, 10.54),
    },
}


@pytest.mark.parametrize("case", sorted(A4_CASES))
def test_a4_hand_worked_postures(case):
    c = A4_CASES[case]
    model = a4()
    V = np.array([c["V"]])
    frames = chain_frames(model, V)
    theta_si = np.array(c["theta_file"]) * [DEG, DEG, IN, DEG]
    assert_allclose(frames.theta[0], theta_si, rtol=0, atol=1e-15)
    for slot in range(1, 6):
        T = slot_poses(model, V, slot)[0]
        assert_allclose(T[:3, 3], np.array(c["origins_in"][slot - 1]) * IN, rtol=0, atol=1e-12)
        R = rz(c["rz_deg"][slot - 1]) if slot < 5 else rz(c["tool_rz_deg"]) @ RX90
        assert_allclose(T[:3, :3], R, rtol=0, atol=1e-12)
        assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])
    assert_allclose(
        frames.T_world_joint[2, 0, :3, 3], np.array(c["joint3_origin_in"]) * IN, rtol=0, atol=1e-12
    )
    # all joint axes are vertical
    assert_allclose(frames.T_world_joint[:, 0, :3, 2], np.tile([0, 0, 1.0], (4, 1)), atol=1e-15)
    # end-effector pose vector {r1 r2 r3 phi1 phi2 phi3} (eq. 2.10)
    pose = pose_vector(slot_poses(model, V))[0]
    assert_allclose(pose[:3], np.array(c["origins_in"][4]) * IN, rtol=0, atol=1e-12)
    assert_allclose(pose[3:], np.radians(c["tool_zyx_deg"]), rtol=0, atol=1e-12)


@pytest.mark.parametrize("case", sorted(A4_CASES))
def test_a4_site_positions(case):
    """A site at (1, 2, 3) in on the tool and one at (0.5, -1, 0) in on link 2."""
    c = A4_CASES[case]
    sites = (
        Site("tool", 5, np.array([1.0, 2.0, 3.0]) * IN),
        Site("fore", 2, np.array([0.5, -1.0, 0.0]) * IN),
    )
    model = a4(sites=sites)
    V = np.array([c["V"]])
    # tool frame R = Rz(phi) Rx(90): x -> (cos, sin, 0), y -> (0, 0, 1), z -> (sin, -cos, 0)
    t = np.radians(c["tool_rz_deg"])
    offset = np.array([1.0 * np.cos(t) + 3.0 * np.sin(t), 1.0 * np.sin(t) - 3.0 * np.cos(t), 2.0])
    tool = np.array(c["origins_in"][4]) + offset
    assert_allclose(site_positions(model, V, "tool")[0], tool * IN, rtol=0, atol=1e-12)
    # link 2 frame R = Rz(rz_deg[1])
    fore = np.array(c["origins_in"][1]) + rz(c["rz_deg"][1]) @ [0.5, -1.0, 0.0]
    assert_allclose(site_positions(model, V, "fore")[0], fore * IN, rtol=0, atol=1e-12)


def test_a4_posture_a_fore_site_numbers():
    """Posture A, link 2 = Rz(90) at (-0.67, -8.5, 10.54): (0.5, -1, 0) -> (1, 0.5, 0)."""
    model = a4(sites=(Site("fore", 2, np.array([0.5, -1.0, 0.0]) * IN),))
    p = site_positions(model, np.array([A4_CASES["A"]["V"]]), "fore")[0]
    assert_allclose(p, np.array([0.33, -8.0, 10.54]) * IN, rtol=0, atol=1e-12)


# -- transducer model ----------------------------------------------------------------


def test_joint_values_polynomial():
    """theta = theta0 + k V + k_2 V^2 + k_3 V^3, worked by hand at V = (2, -3).

    joint 1: 0.1 + 0.5 * 2 + 0.01 * 4 + 0.001 * 8       =  1.148
    joint 2: -0.2 + 2 * (-3) - 0.02 * 9 + 0.003 * (-27) = -6.461
    """
    poly = np.array([[0.01, 0.001], [-0.02, 0.003]])
    shape = np.zeros((3, 6))
    model = RobotModel("RP", "RP", shape, [0.1, -0.2], [0.5, 2.0], poly=poly)
    V = np.array([[2.0, -3.0], [0.0, 0.0], [1.0, 1.0]])
    expected = np.array([[1.148, -6.461], [0.1, -0.2], [0.611, 1.783]])
    assert_allclose(model.joint_values(V), expected, rtol=0, atol=1e-14)
    frames = chain_frames(model, V)
    assert_allclose(frames.theta, expected, rtol=0, atol=1e-14)
    # joint 1 turns about z, joint 2 then slides along z by theta2
    assert_allclose(frames.T_world_slot[1, 0, :3, :3], rz(np.degrees(1.148)), atol=1e-15)
    assert_allclose(frames.T_world_slot[2, 0, :3, 3], [0.0, 0.0, -6.461], atol=1e-14)
    assert model.poly_degree == 3
    assert model.parameter("k1_2").number == 101
    assert model.parameter("k2_3").number == 108


def test_joint_values_linear_and_readings_inverse():
    model = a4()
    rng = np.random.default_rng(20)
    theta = rng.uniform(-1, 1, (7, 4))
    assert_allclose(model.joint_values(model.readings_for(theta)), theta, rtol=0, atol=1e-14)
    V = rng.uniform(-100, 100, (7, 4))
    assert_allclose(model.joint_values(V), model.theta0 + model.k * V, rtol=0, atol=0)


# -- sites on intermediate links and vectorization -----------------------------------


def _models_with_readings():
    rng = np.random.default_rng(21)
    out = [
        (a4_perturbed(rng), rng.uniform(-150, 150, (9, 4)) * [1, 1, 0.02, 1]),
        (six_r_perturbed(rng), rng.uniform(-3, 3, (9, 6))),
        (rprprr_random(rng), rng.uniform(-3000, 3000, (9, 6))),
    ]
    return out


@pytest.mark.parametrize("which", [0, 1, 2])
def test_site_positions_are_slot_frame_times_xyz(which):
    model, V = _models_with_readings()[which]
    frames = chain_frames(model, V)
    links = {s.link for s in model.sites}
    assert 2 in links and model.n_joints + 1 in links
    for s in model.sites:
        T = frames.T_world_slot[s.link]
        expected = np.array([T[q] @ np.append(s.xyz, 1.0) for q in range(len(V))])[:, :3]
        assert_allclose(site_positions(model, V, s.name), expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize("which", [0, 1, 2])
def test_chain_frames_vectorized_equals_single_postures(which):
    model, V = _models_with_readings()[which]
    frames = chain_frames(model, V)
    n = model.n_joints
    assert frames.T_world_slot.shape == (n + 2, len(V), 4, 4)
    assert frames.T_world_joint.shape == (n, len(V), 4, 4)
    for q in range(len(V)):
        one = chain_frames(model, V[q])  # 1-D readings: one posture
        assert_allclose(one.T_world_slot[:, 0], frames.T_world_slot[:, q], rtol=0, atol=1e-15)
        assert_allclose(one.T_world_joint[:, 0], frames.T_world_joint[:, q], rtol=0, atol=1e-15)
        assert_allclose(one.theta[0], frames.theta[q], rtol=0, atol=0)


@pytest.mark.parametrize("which", [0, 1, 2])
def test_chain_frames_match_explicit_product(which):
    """Independent product S1 J1 ... Sn Jn S(n+1) with matrices written in the test."""
    model, V = _models_with_readings()[which]
    frames = chain_frames(model, V)

    def shape_matrix(row):
        a, b, c, al, be, ga = row
        Rz = np.array([[np.cos(al), -np.sin(al), 0], [np.sin(al), np.cos(al), 0], [0, 0, 1]])
        Ry = np.array([[np.cos(be), 0, np.sin(be)], [0, 1, 0], [-np.sin(be), 0, np.cos(be)]])
        Rx = np.array([[1, 0, 0], [0, np.cos(ga), -np.sin(ga)], [0, np.sin(ga), np.cos(ga)]])
        S = np.eye(4)
        S[:3, :3] = Rz @ Ry @ Rx
        S[:3, 3] = a, b, c
        return S

    theta = model.theta0 + model.k * V
    for p in range(model.poly.shape[1]):
        theta = theta + model.poly[:, p] * V ** (p + 2)
    for q in range(len(V)):
        T = np.eye(4)
        for i, kind in enumerate(model.joints):
            T = T @ shape_matrix(model.shape[i])
            J = np.eye(4)
            if kind == "R":
                J[:3, :3] = rz(np.degrees(theta[q, i]))
            else:
                J[2, 3] = theta[q, i]
            T = T @ J
            assert_allclose(frames.T_world_slot[i + 1, q], T, rtol=0, atol=1e-13)
        T = T @ shape_matrix(model.shape[-1])
        assert_allclose(frames.T_world_slot[-1, q], T, rtol=0, atol=1e-13)


@pytest.mark.parametrize("joints", ["RRPR", "PRRP"])
def test_joint_jacobian_against_central_differences(joints):
    # the IK and the posture conditioning use d(site, attitude)/d(theta): check both row
    # blocks against central differences of the forward kinematics, R and P joints
    from calib.kinematics.chain import chain_frames
    from calib.kinematics.jacobian import joint_jacobian
    from calib.kinematics.transforms import euler_rate_matrix, euler_zyx_from_matrix

    rng = np.random.default_rng(4)
    shape = rng.normal(scale=0.3, size=(5, 6))
    model = RobotModel(
        "j", joints, shape, np.zeros(4), np.ones(4), sites=(Site("tip", 5, [0.1, -0.2, 0.05]),)
    )
    theta = rng.normal(scale=0.5, size=(3, 4))
    p, R, J = joint_jacobian(model, theta, "tip")
    h = 1e-6
    for j in range(4):
        tp, tm = theta.copy(), theta.copy()
        tp[:, j] += h
        tm[:, j] -= h
        pp, Rp, _ = joint_jacobian(model, tp, "tip")
        pm, Rm, _ = joint_jacobian(model, tm, "tip")
        np.testing.assert_allclose(J[:, :3, j], (pp - pm) / (2 * h), atol=1e-8)
        # angular velocity from the Euler-angle rates: omega = E(phi) dphi
        dphi = (euler_zyx_from_matrix(Rp) - euler_zyx_from_matrix(Rm)) / (2 * h)
        omega = np.einsum("nij,nj->ni", euler_rate_matrix(euler_zyx_from_matrix(R)), dphi)
        np.testing.assert_allclose(J[:, 3:, j], omega, atol=1e-7)
    assert np.allclose(
        p,
        chain_frames(model, theta).T_world_slot[5, :, :3, 3]
        + np.einsum(
            "nij,j->ni", chain_frames(model, theta).T_world_slot[5, :, :3, :3], [0.1, -0.2, 0.05]
        ),
    )
