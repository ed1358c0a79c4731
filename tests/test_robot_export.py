"""Robot files out: URDF and MJCF of any RobotModel, checked with MuJoCo's own compilers.

Round trip: import -> export without calibration reproduces the original
file's forward kinematics (MuJoCo's URDF compiler on both files) to 1e-12 m at
random joint positions; a calibrated model (every shape parameter and zero
offset changed) exports to files whose kinematics are calib's at ``q = k V``.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from dataclasses import replace

import mujoco
import numpy as np
import pytest
from robot_files import FIXTURES, mujoco_from_urdf, mujoco_points, random_joint_positions

from bench.robot.a4 import a4_nominal, a4_random_postures
from bench.robot.export import mjcf_text, quat_from_matrix, write_robot_mjcf
from bench.robot.mjcf_write import write_mjcf
from calib.io.robot_tree import SiteRequest
from calib.io.urdf import read_urdf, urdf_text, write_urdf
from calib.kinematics.chain import site_positions
from calib.kinematics.joint_chain import chain_names, nearest_unit_gain, unwritable_terms
from calib.kinematics.model import RobotModel
from calib.kinematics.transforms import matrix_from_euler_zyx

TOL = 1e-12  # m
N_Q = 25
CASES = [
    ("arm5.urdf", None, None),
    ("ur5_robot.urdf", None, "tool0"),
    ("panda.urdf", None, "panda_hand_tcp"),
    ("panda.urdf", None, "panda_link7"),  # tip = the last joint's own link
]


def _import(file: str, base, tip) -> RobotModel:
    sites = [SiteRequest("mk1", (0.03, -0.02, 0.05)), SiteRequest("mk2", (-0.04, 0.01, 0.02))]
    return read_urdf(FIXTURES / file, base=base, tip=tip, sites=sites)


def _perturbed(model: RobotModel, seed: int) -> RobotModel:
    """Every shape parameter (1 mm, 0.01 rad) and zero offset (0.01 rad or m) moved."""
    rng = np.random.default_rng(seed)
    shape = model.shape.copy()
    shape[:, :3] += rng.normal(0.0, 1e-3, shape[:, :3].shape)
    shape[:, 3:] += rng.normal(0.0, 1e-2, shape[:, 3:].shape)
    return replace(model, shape=shape, theta0=rng.normal(0.0, 1e-2, model.n_joints))


@pytest.mark.parametrize("file, base, tip", CASES, ids=[f"{c[0]}:{c[2]}" for c in CASES])
def test_round_trip_reproduces_the_original_urdf_kinematics(file, base, tip):
    model = _import(file, base, tip)
    q = random_joint_positions(model, np.random.default_rng(7), N_Q)
    original = mujoco_from_urdf((FIXTURES / file).read_text())
    tip_link = model.chain.tip
    ref = mujoco_points(
        original, model.chain.joints, q, [(tip_link, np.array(s.xyz)) for s in _sites()]
    )
    exported = mujoco_from_urdf(urdf_text(model))
    got = mujoco_points(
        exported, model.chain.joints, q, [(s.name, np.zeros(3)) for s in model.sites]
    )
    assert np.abs(got - ref).max() < TOL
    # the tip link's own frame, too (attitude as well as position)
    axes = [(tip_link, np.eye(3)[i] * 0.1) for i in range(3)]
    assert (
        np.abs(
            mujoco_points(exported, model.chain.joints, q, axes)
            - mujoco_points(original, model.chain.joints, q, axes)
        ).max()
        < TOL
    )
    # and the exported MJCF
    mj = mujoco.MjModel.from_xml_string(mjcf_text(model))
    got = mujoco_points(
        mj, model.chain.joints, q, [(s.name, np.zeros(3)) for s in model.sites], kind="site"
    )
    assert np.abs(got - ref).max() < TOL


def _sites():
    return [SiteRequest("mk1", (0.03, -0.02, 0.05)), SiteRequest("mk2", (-0.04, 0.01, 0.02))]


@pytest.mark.parametrize("file, base, tip", CASES, ids=[f"{c[0]}:{c[2]}" for c in CASES])
def test_calibrated_model_exports_with_zero_offsets_in_the_origins(tmp_path, file, base, tip):
    model = _perturbed(_import(file, base, tip), seed=11)
    q = random_joint_positions(model, np.random.default_rng(8), N_Q)
    calib_xyz = np.stack([site_positions(model, q, s.name) for s in model.sites], axis=1)
    write_urdf(model, tmp_path / "cal.urdf")
    mj = mujoco_from_urdf((tmp_path / "cal.urdf").read_text())
    got = mujoco_points(mj, model.chain.joints, q, [(s.name, np.zeros(3)) for s in model.sites])
    assert np.abs(got - calib_xyz).max() < TOL
    write_robot_mjcf(model, tmp_path / "cal.xml")
    mj = mujoco.MjModel.from_xml_path(str(tmp_path / "cal.xml"))
    got = mujoco_points(
        mj, model.chain.joints, q, [(s.name, np.zeros(3)) for s in model.sites], kind="site"
    )
    assert np.abs(got - calib_xyz).max() < TOL
    # calbench's own reader of the exported URDF: the same chain again, names kept
    back = read_urdf(
        tmp_path / "cal.urdf",
        tip=model.chain.tip,
        sites=[SiteRequest(f"{s.name}_again", (0.0, 0.0, 0.0), s.name) for s in model.sites],
    )
    assert back.chain.joints == model.chain.joints
    assert back.chain.links == model.chain.links
    again = np.stack([site_positions(back, q, s.name) for s in back.sites], axis=1)
    assert np.abs(again - calib_xyz).max() < TOL
    assert unwritable_terms(model) == []


def test_model_without_names_exports_default_names_at_q_equal_k_v(tmp_path):
    model = a4_nominal()  # RRPR, k != 1 (counts), theta0 != 0
    names = chain_names(model)
    assert names.joints == ("joint1", "joint2", "joint3", "joint4") and names.tip == "ee"
    terms = unwritable_terms(model)
    assert len(terms) == 4 and terms[0].startswith("k1 = ") and "'joint1'" in terms[0]
    V = model.readings_for(a4_random_postures(np.random.default_rng(3), N_Q))
    q = V * model.k  # what a file joint holds: theta - theta0
    ref = np.stack([site_positions(model, V, s.name) for s in model.sites], axis=1)
    mj = mujoco_from_urdf(urdf_text(model))
    got = mujoco_points(mj, names.joints, q, [(s.name, np.zeros(3)) for s in model.sites])
    assert np.abs(got - ref).max() < TOL
    mj = mujoco.MjModel.from_xml_string(mjcf_text(model))
    got = mujoco_points(
        mj, names.joints, q, [(s.name, np.zeros(3)) for s in model.sites], kind="site"
    )
    assert np.abs(got - ref).max() < TOL


def test_quaternion_from_matrix_matches_mujoco():
    rng = np.random.default_rng(5)
    for _ in range(50):
        phi = rng.uniform(-np.pi, np.pi, 3)
        phi[1] = rng.choice([phi[1] / 2, np.pi / 2 - 1e-12, -np.pi / 2])
        R = matrix_from_euler_zyx(phi)
        quat = quat_from_matrix(R)
        mat = np.zeros(9)
        mujoco.mju_quat2Mat(mat, quat)
        assert np.abs(mat.reshape(3, 3) - R).max() < 1e-15
        assert quat[0] >= 0.0


def test_site_names_must_not_collide_with_links(tmp_path):
    model = _import("arm5.urdf", None, None)
    bad = replace(model, sites=(replace(model.sites[0], name="l3"),))
    with pytest.raises(ValueError, match="'l3' is already used"):
        urdf_text(bad)
    with pytest.raises(ValueError, match="'l3': the name is already a body"):
        mjcf_text(bad)
    assert not list(tmp_path.iterdir())


def test_written_mjcf_has_no_attribute_older_mujoco_rejects(tmp_path):
    """mujoco 3.3.0-3.3.2 reject ``<light type=...>`` (``MjSpec.to_xml`` of >= 3.3.3 writes it)."""
    write_mjcf(a4_nominal(), tmp_path / "a4.xml")
    write_robot_mjcf(_import("panda.urdf", None, "panda_hand_tcp"), tmp_path / "panda.xml")
    for name in ("a4.xml", "panda.xml"):
        text = (tmp_path / name).read_text()
        assert "<light" in text and " type=" not in text.split("<light", 1)[1].split(">", 1)[0]
        mujoco.MjModel.from_xml_path(str(tmp_path / name))


OLD_MUJOCO = os.environ.get("CALBENCH_OLD_MUJOCO_PYTHON")


@pytest.mark.skipif(
    not OLD_MUJOCO, reason="set CALBENCH_OLD_MUJOCO_PYTHON to a python with mujoco==3.3.0"
)
def test_written_mjcf_loads_in_the_oldest_mujoco_pyproject_allows(tmp_path):
    write_mjcf(a4_nominal(), tmp_path / "a4.xml")
    write_robot_mjcf(_import("panda.urdf", None, "panda_hand_tcp"), tmp_path / "panda.xml")
    code = (
        "import sys, mujoco; assert mujoco.__version__ == '3.3.0', mujoco.__version__\n"
        "for f in sys.argv[1:]: mujoco.MjModel.from_xml_path(f)\n"
    )
    files = [str(tmp_path / "a4.xml"), str(tmp_path / "panda.xml")]
    out = subprocess.run([OLD_MUJOCO, "-c", code, *files], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert sys.executable != OLD_MUJOCO


# -- calbench calibrate --write-urdf / --write-mjcf -----------------------------------------


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "bench", *args], capture_output=True, text=True)


def _write_data(path, model: RobotModel, V: np.ndarray) -> None:
    lines = ["posture,site," + ",".join(f"V{j + 1}" for j in range(model.n_joints)) + ",x,y,z"]
    for i, row in enumerate(V):
        for s in model.sites:
            p = site_positions(model, row[None], s.name)[0]
            lines.append(f"P{i},{s.name}," + ",".join(repr(float(v)) for v in [*row, *p]))
    path.write_text("\n".join(lines) + "\n")


def _calibration_case(tmp_path, with_gain: bool):
    sites = [
        SiteRequest("mk1", (0.05, 0.0, 0.02)),
        SiteRequest("mk2", (0.0, 0.06, 0.01)),
        SiteRequest("mk3", (-0.03, -0.02, 0.08)),
    ]
    nominal = read_urdf(FIXTURES / "arm5.urdf", sites=sites)
    truth = _perturbed(nominal, seed=21)
    if with_gain:
        truth = replace(truth, k=np.array([1.0, 1.0, 1.0, 1.002, 1.0]))
    rng = np.random.default_rng(22)
    V = random_joint_positions(nominal, rng, 30)
    from calib.io.model_toml import write_model

    write_model(nominal, tmp_path / "model.toml")
    _write_data(tmp_path / "data.csv", truth, V)
    return nominal, truth


def test_calibrate_writes_urdf_and_mjcf_that_give_the_calibrated_pose(tmp_path):
    nominal, truth = _calibration_case(tmp_path, with_gain=False)
    out = {k: tmp_path / f"cal.{k}" for k in ("json", "urdf", "xml", "toml")}
    r = _cli(
        "calibrate",
        str(tmp_path / "model.toml"),
        str(tmp_path / "data.csv"),
        "--quiet",
        "--out",
        str(out["json"]),
        "--write-urdf",
        str(out["urdf"]),
        "--write-mjcf",
        str(out["xml"]),
        "--write-model",
        str(out["toml"]),
        "--params",
        "1-36,43-47",  # geometry and zero offsets, gains stay 1: the files can be exact
    )
    assert r.returncode == 0, r.stderr
    record = json.loads(out["json"].read_text())
    assert record["export"] == {
        "urdf": str(out["urdf"]),
        "mjcf": str(out["xml"]),
        "exact": True,
        "not_representable": [],
    }
    assert "warning" not in r.stderr
    from calib.io.model_toml import read_model

    calibrated = read_model(out["toml"])
    V = random_joint_positions(nominal, np.random.default_rng(23), N_Q)  # held-out postures
    want = np.stack([site_positions(calibrated, V, s.name) for s in nominal.sites], axis=1)
    mj = mujoco_from_urdf(out["urdf"].read_text())
    got = mujoco_points(mj, nominal.chain.joints, V, [(s.name, np.zeros(3)) for s in nominal.sites])
    assert np.abs(got - want).max() < TOL
    mj = mujoco.MjModel.from_xml_path(str(out["xml"]))
    got = mujoco_points(
        mj, nominal.chain.joints, V, [(s.name, np.zeros(3)) for s in nominal.sites], kind="site"
    )
    assert np.abs(got - want).max() < TOL
    # noise-free data: the exported robot is the truth at postures it was not calibrated on
    true = np.stack([site_positions(truth, V, s.name) for s in nominal.sites], axis=1)
    assert np.abs(got - true).max() < 1e-9
    nominal_err = np.abs(
        np.stack([site_positions(nominal, V, s.name) for s in nominal.sites], 1) - true
    ).max()
    assert nominal_err > 1e-3


def test_calibrate_with_a_gain_writes_the_nearest_urdf_and_says_so(tmp_path):
    _calibration_case(tmp_path, with_gain=True)
    out = tmp_path / "r.json"
    urdf = tmp_path / "cal.urdf"
    r = _cli(
        "calibrate",
        str(tmp_path / "model.toml"),
        str(tmp_path / "data.csv"),
        "--quiet",
        "--out",
        str(out),
        "--write-urdf",
        str(urdf),
        "--params",
        ",".join(
            [f"{p}{i}" for i in range(1, 7) for p in ("a", "b", "c", "alpha", "beta", "gamma")]
            + ["theta02", "theta03", "theta05", "k4"]
        ),
    )
    assert r.returncode in (0, 1), r.stderr
    record = json.loads(out.read_text())
    assert record["export"]["exact"] is False
    (note,) = record["export"]["not_representable"]
    assert note.startswith("joint 'j4': k4 = ") and "no limits" in note
    assert "warning: URDF and MJCF have no transducer gain" in r.stderr and "'j4'" in r.stderr
    assert "NOT EXACT" in urdf.read_text()
    k4 = next(p for p in record["parameters"] if p["name"] == "k4")["estimate"]
    assert abs(k4 - 1.002) < 1e-6


def test_calibrate_export_name_clash_writes_nothing(tmp_path):
    _calibration_case(tmp_path, with_gain=False)
    text = (tmp_path / "model.toml").read_text().replace("[sites.mk1]", "[sites.l2]")
    (tmp_path / "model.toml").write_text(text)
    text = (tmp_path / "data.csv").read_text().replace(",mk1,", ",l2,")
    (tmp_path / "data.csv").write_text(text)
    before = sorted(p.name for p in tmp_path.iterdir())
    r = _cli(
        "calibrate",
        str(tmp_path / "model.toml"),
        str(tmp_path / "data.csv"),
        "--quiet",
        "--out",
        str(tmp_path / "r.json"),
        "--write-urdf",
        str(tmp_path / "c.urdf"),
        "--write-model",
        str(tmp_path / "c.toml"),
    )
    assert r.returncode == 2 and "'l2' is already used" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_nearest_unit_gain_minimizes_the_largest_error_over_the_range():
    model = _import("arm5.urdf", None, None)  # j1 limited to +/-3 rad, j4 continuous
    k = np.array([1.001, 1.0, 0.998, 1.003, 1.0])
    lo, hi = model.chain.lower, model.chain.upper
    calibrated = replace(model, k=k, theta0=np.array([0.01, -0.02, 0.003, 0.04, 0.0]))
    nearest, notes = nearest_unit_gain(calibrated)
    assert np.all(nearest.k == 1.0) and len(notes) == 3
    for j in (0, 2):  # limited joints: offset moved to the middle, error bounded
        V = np.zeros((201, 5))
        V[:, j] = np.linspace(lo[j], hi[j], 201)
        err = np.abs(nearest.joint_values(V)[:, j] - calibrated.joint_values(V)[:, j])
        bound = abs(k[j] - 1) * (hi[j] - lo[j]) / 2
        assert err.max() == pytest.approx(bound, rel=1e-9)
        assert err[100] < 1e-15  # exact at mid-range
        assert f"{bound:.3g}" in notes[[0, 1][j // 2]]
    assert "no limits" in notes[2] and nearest.theta0[3] == calibrated.theta0[3]
    assert nearest_unit_gain(model) == (model, [])


def test_readme_shows_the_real_mimic_message():
    from pathlib import Path

    from calib.errors import CalibInputError

    with pytest.raises(CalibInputError) as info:
        read_urdf(FIXTURES / "panda.urdf", tip="panda_rightfinger")
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    message = str(info.value).replace(str(FIXTURES) + "/", "")
    assert f"`calbench: error: {message}`" in readme


def test_sites_on_intermediate_links_export_to_the_same_points():
    """Sites on links whose joint axes are y, x, -z and oblique (slot frames turned by A_i)."""
    sites = [
        SiteRequest("on_l2", (0.1, -0.2, 0.05), "l2"),
        SiteRequest("on_l3", (0.02, 0.03, -0.04), "l3"),
        SiteRequest("on_l4", (-0.05, 0.01, 0.02), "l4"),
        SiteRequest("on_l5", (0.03, 0.02, 0.01), "l5"),
    ]
    model = _perturbed(read_urdf(FIXTURES / "arm5.urdf", sites=sites), seed=31)
    q = random_joint_positions(model, np.random.default_rng(32), N_Q)
    want = np.stack([site_positions(model, q, s.name) for s in model.sites], axis=1)
    frames = [(s.name, np.zeros(3)) for s in model.sites]
    mj = mujoco_from_urdf(urdf_text(model))
    assert np.abs(mujoco_points(mj, model.chain.joints, q, frames) - want).max() < TOL
    mj = mujoco.MjModel.from_xml_string(mjcf_text(model))
    got = mujoco_points(mj, model.chain.joints, q, frames, kind="site")
    assert np.abs(got - want).max() < TOL


def test_exported_limits_are_the_readings_limits(tmp_path):
    """Calibration moves the zero, not the controller's limits on the readings."""
    model = _perturbed(_import("ur5_robot.urdf", None, "tool0"), seed=41)
    write_urdf(model, tmp_path / "c.urdf")
    back = read_urdf(tmp_path / "c.urdf", tip="tool0")
    assert np.array_equal(back.chain.lower, model.chain.lower)
    assert np.array_equal(back.chain.upper, model.chain.upper)
    mj = mujoco.MjModel.from_xml_string(mjcf_text(model))
    for j, name in enumerate(model.chain.joints):
        assert tuple(mj.joint(name).range) == (model.chain.lower[j], model.chain.upper[j])


@pytest.mark.parametrize("file, tip", [("arm6.xml", "hand"), ("menagerie_panda_nohand.xml", None)])
def test_mjcf_round_trip_reproduces_mujocos_own_kinematics(file, tip):
    """MJCF in (anchors, refs, two joints on a body, degrees) -> URDF and MJCF out."""
    from bench.robot.mjcf_import import read_mjcf

    sites = [SiteRequest("mk1", (0.03, -0.02, 0.05)), SiteRequest("mk2", (-0.04, 0.01, 0.02))]
    model = read_mjcf(FIXTURES / file, tip=tip, sites=sites)
    text = (FIXTURES / file).read_text()
    text = re.sub(r"<geom mesh=[^>]*/>", "", text)  # the reference without its absent meshes
    text = re.sub(r"<asset>.*?</asset>", "", text, flags=re.S)
    text = text.replace("<compiler ", '<compiler boundmass="0.001" boundinertia="1e-6" ')
    original = mujoco.MjModel.from_xml_string(text)
    q = random_joint_positions(model, np.random.default_rng(12), N_Q)
    ref = mujoco_points(
        original, model.chain.joints, q, [(model.chain.tip, np.array(s.xyz)) for s in sites]
    )
    frames = [(s.name, np.zeros(3)) for s in model.sites]
    got = mujoco_points(mujoco_from_urdf(urdf_text(model)), model.chain.joints, q, frames)
    assert np.abs(got - ref).max() < TOL
    got = mujoco_points(
        mujoco.MjModel.from_xml_string(mjcf_text(model)), model.chain.joints, q, frames, kind="site"
    )
    assert np.abs(got - ref).max() < TOL


def test_dh_table_exports_to_the_textbook_kinematics():
    from calib.io.dh import read_dh

    model = read_dh(FIXTURES / "dh_stanford.toml", sites=[SiteRequest("p", (0.01, 0.02, 0.03))])
    q = random_joint_positions(model, np.random.default_rng(13), N_Q)
    want = site_positions(model, q, "p")  # equal to the textbook product (test_robot_import)
    got = mujoco_points(
        mujoco_from_urdf(urdf_text(model)), model.chain.joints, q, [("p", np.zeros(3))]
    )
    assert np.abs(got[:, 0] - want).max() < TOL
