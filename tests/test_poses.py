"""Poses from three measured balls (thesis 2.3.1) and fits on pose data (Table 2.2 form)."""

from __future__ import annotations

import numpy as np
import pytest

from bench.robot.a4 import a4_nominal, a4_posture_plan
from bench.static.synthetic import measure_sites, perturb, readings_for_postures
from calib.kinematics.chain import slot_poses
from calib.kinematics.transforms import euler_zyx_from_matrix, matrix_from_euler_zyx
from calib.static.identify import identify
from calib.static.poses import fit_pose, points_to_poses

IN = 0.0254


def test_fit_pose_recovers_a_rigid_transform_exactly():
    rng = np.random.default_rng(0)
    R = matrix_from_euler_zyx(rng.uniform(-1, 1, 3))
    t = rng.normal(size=3)
    local = rng.normal(size=(4, 3))
    R2, t2 = fit_pose(local, local @ R.T + t)
    assert np.allclose(R2, R, atol=1e-13) and np.allclose(t2, t, atol=1e-13)
    assert np.linalg.det(R2) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="collinear"):
        fit_pose(np.outer(np.arange(3), [1.0, 2.0, 3.0]), np.zeros((3, 3)))


def test_points_to_poses_gives_the_end_effector_frame():
    rng = np.random.default_rng(1)
    truth = perturb(a4_nominal(), rng)
    V = readings_for_postures(truth, a4_posture_plan())
    data = measure_sites(truth, V, rng, noise=0.0)
    model2, poses = points_to_poses(truth, data)
    T = slot_poses(truth, V)
    assert len(poses) == 36 and set(poses.site) == {"frame5"}
    assert np.allclose(poses.position, T[:, :3, 3], atol=1e-12)
    assert np.allclose(poses.attitude, euler_zyx_from_matrix(T[:, :3, :3]), atol=1e-12)
    assert model2.site("frame5").link == 5
    with pytest.raises(ValueError, match="posture 1 has 2 measured sites"):
        points_to_poses(truth, data.subset(np.arange(2)))


def test_case_5_on_pose_data_converges_like_table_2_2():
    rng = np.random.default_rng(2)
    nominal = a4_nominal()
    truth = perturb(nominal, rng)
    V = readings_for_postures(truth, a4_posture_plan())
    data = measure_sites(truth, V, rng, noise=0.001 * IN)
    model2, poses = points_to_poses(nominal, data)
    res = identify(model2, poses, params="case:5")
    assert res.converged and len(res.iterations) - 1 <= 6
    st = res.statistics
    # six quantities per posture: sigma = (SSQ / 6n)^(1/2), eqs. 2.12-2.14
    assert st.n_res == 6 * 36
    assert st.sigma == pytest.approx(np.sqrt(st.ssq / 216))
    assert st.sigma_r == pytest.approx(np.sqrt(st.ssq_r / 108))
    assert st.sigma_phi == pytest.approx(np.sqrt(st.ssq_phi / 108))
    # SSQ drops by orders of magnitude after the first iteration, then is steady
    ssq = [lg.ssq for lg in res.iterations]
    assert ssq[1] < 0.1 * ssq[0] and ssq[-1] == pytest.approx(ssq[-2], rel=1e-6)
