"""The virtual lab for any URDF arm (bench.lab, ``calbench lab``) and the shipped example arms.

Independent references: the published DH tables (for the shipped URDFs),
MuJoCo's URDF compiler (the truth simulator) against the lab's numpy URDF
kinematics, and an independent scipy least-squares fit of the URDF's joint
origins and offsets (for the identification).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from bench.examples import ROBOTS_DIR
from bench.lab.instruments import CMA, Mocap, Tracker
from bench.lab.perturb import Spreads, TrueRobot, perturb_robot
from bench.lab.reference import predict_markers
from bench.lab.truth import Marker, TruthSimulator
from bench.lab.urdf_chain import chain_fk, read_chain

PI = np.pi
MARKERS = (
    Marker("m1", np.array([0.06, 0.0, 0.02])),
    Marker("m2", np.array([0.0, 0.05, 0.03])),
    Marker("m3", np.array([-0.04, -0.03, 0.07])),
)


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def _tr(x, y, z):
    T = np.eye(4)
    T[:3, 3] = x, y, z
    return T


def ur5e_dh(q):
    """Universal Robots' standard DH table of the UR5e: prod Rz(q) Tz(d) Tx(a) Rx(alpha)."""
    a = [0, -0.425, -0.3922, 0, 0, 0]
    d = [0.1625, 0, 0, 0.1333, 0.0997, 0.0996]
    alpha = [PI / 2, 0, 0, PI / 2, -PI / 2, 0]
    T = np.eye(4)
    for i in range(6):
        T = T @ _rz(q[i]) @ _tr(0, 0, d[i]) @ _tr(a[i], 0, 0) @ _rx(alpha[i])
    return T


def panda_dh(q):
    """Franka's modified DH table: prod Rx(alpha_(i-1)) Tx(a_(i-1)) Rz(q_i) Tz(d_i), flange."""
    a = [0, 0, 0, 0.0825, -0.0825, 0, 0.088]
    d = [0.333, 0, 0.316, 0, 0.384, 0, 0]
    alpha = [0, -PI / 2, PI / 2, PI / 2, -PI / 2, PI / 2, PI / 2]
    T = np.eye(4)
    for i in range(7):
        T = T @ _rx(alpha[i]) @ _tr(a[i], 0, 0) @ _rz(q[i]) @ _tr(0, 0, d[i])
    return T @ _tr(0, 0, 0.107)


@pytest.mark.parametrize(
    ("file", "tip", "dh"),
    [("ur5e.urdf", "flange", ur5e_dh), ("panda.urdf", "panda_link8", panda_dh)],
)
def test_shipped_urdfs_are_the_published_dh_tables(file, tip, dh):
    chain = read_chain(ROBOTS_DIR / file, tip)
    rng = np.random.default_rng(0)
    q = rng.uniform(-PI, PI, (20, len(chain.movable)))
    T = chain_fk(chain, q)
    for i in range(len(q)):
        np.testing.assert_allclose(T[i], dh(q[i]), atol=1e-12)
    # and MuJoCo's URDF compiler reads the shipped file the same way
    sim = TruthSimulator(TrueRobot.nominal(chain), MARKERS)
    np.testing.assert_allclose(sim.positions(q), predict_markers(sim.robot, MARKERS, q), atol=1e-12)


def test_panda_zero_pose_is_the_documented_one():
    # Franka documents the flange at (0.088, 0, 0.926) m, pointing down, at q = 0
    T = chain_fk(read_chain(ROBOTS_DIR / "panda.urdf", "panda_link8"), np.zeros((1, 7)))[0]
    np.testing.assert_allclose(T[:3, 3], [0.088, 0.0, 0.926], atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)


@pytest.mark.parametrize(("file", "tip"), [("ur5e.urdf", "flange"), ("panda.urdf", "panda_link8")])
def test_truth_simulator_is_mujoco_and_agrees_with_numpy_urdf_kinematics(file, tip):
    chain = read_chain(ROBOTS_DIR / file, tip)
    rng = np.random.default_rng(1)
    robot = perturb_robot(chain, rng, Spreads(gain=1e-4))
    assert np.all(robot.offsets != 0) and np.all(robot.gains != 1)
    sim = TruthSimulator(robot, MARKERS)
    V = rng.uniform(-2, 2, (10, len(chain.movable)))
    np.testing.assert_allclose(sim.positions(V), predict_markers(robot, MARKERS, V), atol=1e-12)
    # the perturbation moves the markers by millimetres (base placement 2 mm, 0.2 deg)
    moved = np.linalg.norm(
        sim.positions(V) - predict_markers(TrueRobot.nominal(chain), MARKERS, V), axis=2
    )
    assert 5e-4 < np.sqrt(np.mean(moved**2)) < 3e-2


@pytest.mark.parametrize(
    ("instrument", "sigma_at"),
    [
        (Tracker(), lambda p: 1e-5 + 5e-6 * np.linalg.norm(p - [2.0, 0.0, 0.5], axis=1)),
        (Mocap(), lambda p: np.full(len(p), 1e-4)),
        (CMA(), lambda p: np.full(len(p), 0.001 * 0.0254)),
    ],
)
def test_instrument_noise_models(instrument, sigma_at):
    rng = np.random.default_rng(2)
    p = rng.uniform(-1, 1, (4000, 3))
    np.testing.assert_allclose(instrument.sigma(p), sigma_at(p), rtol=1e-12)
    z = (instrument.read(p, rng) - p) / sigma_at(p)[:, None]
    # unit variance per axis: chi-square bounds at a 1e-4 false-alarm rate each
    dof = len(p)
    for axis in range(3):
        chi2 = float(np.sum(z[:, axis] ** 2))
        assert stats.chi2.isf(1 - 5e-5, dof) < chi2 < stats.chi2.isf(5e-5, dof)
    np.testing.assert_allclose(instrument.weights(p), (instrument.sigma0 / sigma_at(p)) ** 2)


# -- done when: a seven-joint URDF that is not in the repository ---------------------------

#: A seven-axis arm in the ROS style (not from a DH table): pitch joints about y and -y, a
#: fixed mounting plate with a turn, a fixed flange and a tool link. Proportions after the
#: KUKA LBR iiwa 14 R820 (0.36, 0.42, 0.40, 0.126 m), but parameterised differently.
SEVEN_AXIS_URDF = """<?xml version="1.0"?>
<robot name="seven-axis-test-arm">
  <link name="world_plate"/>
  <link name="base"/>
  <link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/>
  <link name="l5"/><link name="l6"/><link name="l7"/>
  <link name="flange"/><link name="tool0"/>
  <joint name="mount" type="fixed"><parent link="world_plate"/><child link="base"/>
    <origin xyz="0.05 -0.02 0.01" rpy="0 0 0.4"/></joint>
  <joint name="a1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1575"/><axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="1" velocity="1"/></joint>
  <joint name="a2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.2025"/><axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" effort="1" velocity="1"/></joint>
  <joint name="a3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0 0.2045" rpy="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="1" velocity="1"/></joint>
  <joint name="a4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.01 0 0.2155"/><axis xyz="0 -1 0"/>
    <limit lower="-2.09" upper="2.09" effort="1" velocity="1"/></joint>
  <joint name="a5" type="revolute"><parent link="l4"/><child link="l5"/>
    <origin xyz="-0.01 0 0.1845"/><axis xyz="0 0 1"/>
    <limit lower="-2.96" upper="2.96" effort="1" velocity="1"/></joint>
  <joint name="a6" type="revolute"><parent link="l5"/><child link="l6"/>
    <origin xyz="0 0 0.2155"/><axis xyz="0 1 0"/>
    <limit lower="-2.09" upper="2.09" effort="1" velocity="1"/></joint>
  <joint name="a7" type="continuous"><parent link="l6"/><child link="l7"/>
    <origin xyz="0 0 0.081" rpy="0.02 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="flange_fix" type="fixed"><parent link="l7"/><child link="flange"/>
    <origin xyz="0 0 0.045"/></joint>
  <joint name="tool_fix" type="fixed"><parent link="flange"/><child link="tool0"/>
    <origin xyz="0 0 0.03" rpy="0 0 0.7854"/></joint>
</robot>
"""


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum(e**2, axis=-1))))


def test_seven_joint_urdf_import_calibrate_export_matches_an_independent_fit(tmp_path):
    from bench.cli.main import main
    from bench.lab.reference import fit_reference
    from bench.lab.run import sample_postures
    from bench.lab.truth import link_positions

    urdf = tmp_path / "arm7.urdf"
    urdf.write_text(SEVEN_AXIS_URDF)
    chain = read_chain(urdf, "tool0")
    names = tuple(j.name for j in chain.movable)
    assert len(names) == 7
    rng = np.random.default_rng(20261217)
    # every joint origin and offset perturbed, base placement off by millimetres
    robot = perturb_robot(chain, rng, Spreads())
    assert np.linalg.norm(robot.base_xyz) > 1e-3
    sim = TruthSimulator(robot, MARKERS)
    V, V_h = sample_postures(chain, rng, 60), sample_postures(chain, rng, 30)
    P, P_h = sim.positions(V), sim.positions(V_h)
    measured = P + 1e-5 * rng.standard_normal(P.shape)  # 0.01 mm per axis

    # the user's path: import, a one-row-per-posture table, calibrate, export
    sites = [f"--site={m.name}={','.join(repr(float(x)) for x in m.xyz)}" for m in MARKERS]
    model = tmp_path / "model.toml"
    assert main(["import", str(urdf), "--out", str(model), "--tip", "tool0", *sites]) == 0
    header = [f"q_{n}" for n in names] + [f"{m.name}.{c}" for m in MARKERS for c in "xyz"]
    rows = [",".join(header)]
    rows += [",".join(repr(float(x)) for x in [*V[i], *measured[i].ravel()]) for i in range(60)]
    (tmp_path / "data.csv").write_text("\n".join(rows) + "\n")
    out_urdf = tmp_path / "calibrated.urdf"
    argv = ["calibrate", str(model), str(tmp_path / "data.csv"), "--out", str(tmp_path / "r.json")]
    argv += ["--sigma-position", "1e-5", "--write-urdf", str(out_urdf), "--quiet"]
    assert main(argv) == 0

    # independent URDF kinematics (MuJoCo's compiler) on the exported file, held-out postures
    got = link_positions(str(out_urdf), names, tuple(m.name for m in MARKERS), V_h)
    err_export = _rms(got - P_h)
    ref = fit_reference(TrueRobot.nominal(chain), MARKERS, V, measured)
    err_ref = _rms(predict_markers(ref.robot, MARKERS, V_h) - P_h)
    err_nominal = _rms(predict_markers(TrueRobot.nominal(chain), MARKERS, V_h) - P_h)
    assert err_nominal > 2e-3  # several millimetres
    assert 2e-6 < err_ref < 1e-5  # about 0.005 mm
    print(
        f"held-out RMS: nominal {err_nominal:.4g} m, reference fit {err_ref:.4g} m, "
        f"exported URDF {err_export:.4g} m ({err_export / err_ref:.3f}x)"
    )
    assert err_export <= 1.25 * err_ref, (err_export, err_ref)


# -- calbench lab on the shipped examples ---------------------------------------------------

README = Path(__file__).resolve().parents[1] / "README.md"


def _readme_block(after: str) -> str:
    """The first fenced block after the line containing ``after``, with a final newline."""
    text = README.read_text()
    rest = text[text.index(after) :]
    start = rest.index("```")
    start = rest.index("\n", start) + 1
    return rest[start : rest.index("```", start)]


SITES = ["--site", "m1=0.06,0,0.02", "--site", "m2=0,0.05,0.03", "--site", "m3=-0.04,-0.03,0.07"]
EXAMPLES = [("ur5e.urdf", "flange"), ("panda.urdf", "panda_link8")]


@pytest.mark.parametrize(("file", "tip"), EXAMPLES)
def test_calbench_lab_on_the_shipped_examples_reaches_the_noise_floor(tmp_path, capsys, file, tip):
    import json

    from bench.cli.main import main
    from calib.io import read_measurements, read_model
    from calib.kinematics.chain import site_positions
    from calib.static.identify import identify
    from calib.static.noise import NoiseModel

    out = tmp_path / "lab"
    argv = ["lab", str(ROBOTS_DIR / file), "--tip", tip, *SITES, "--out", str(out), "--quiet"]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    line = printed.splitlines()[0]
    assert line.startswith("lab: ") and line.endswith("validated")
    assert printed in _readme_block("print (default seed 20261217;")  # the README shows this output
    for name in ("model.toml", "data.csv", "holdout.csv", "truth.json", "truth.urdf"):
        assert (out / name).is_file()
    assert (out / "result.json").is_file() and (out / "heldout-error.png").stat().st_size > 1000
    summary = json.loads((out / "summary.json").read_text())["validation"]
    truth = json.loads((out / "truth.json").read_text())
    # the held-out error is at the noise floor the covariance predicts, and far below nominal
    assert summary["passed"] and summary["converged"]
    assert summary["holdout_rms_after_m"] <= summary["holdout_tolerance_m"]
    assert summary["holdout_rms_before_m"] > 100 * summary["holdout_rms_after_m"]
    assert 1e-6 < summary["holdout_rms_expected_m"] < 3e-5  # tracker: tens of micrometres at most
    # the exported URDF, evaluated by MuJoCo's URDF compiler, predicts as well (the nearest
    # file drops the estimated gains; the 1.25x of the fit's own held-out error)
    export = json.loads((out / "summary.json").read_text())["export"]
    assert (out / export["file"]).is_file()
    assert export["holdout_rms_m"] <= 1.25 * summary["holdout_rms_after_m"]
    # the truth in calib's parameters (import of truth.urdf) predicts what MuJoCo measured,
    # to within the instrument's noise (sigma_i = 0.01 mm / sqrt(weight_i) per axis)
    model = read_model(out / "model.toml")
    true_model = model.with_vector(
        np.array([truth["parameters"][n] for n in model.parameter_names])
    )
    assert set(truth["urdf"]["joint_offsets"]) == set(model.chain.joints)
    held = read_measurements(out / "holdout.csv", model)
    pred = np.array(
        [
            site_positions(true_model, held.readings[i : i + 1], s)[0]
            for i, s in enumerate(held.site)
        ]
    )
    z = (pred - held.position) * np.sqrt(held.weight)[:, None] / 1e-5
    assert np.abs(z).max() < 5.0
    assert np.abs(z).max() > 0.5  # noise is there
    # result.json is the calibrate contract: the same identification from the written files
    data = read_measurements(out / "data.csv", model)
    res = identify(model, data, noise=NoiseModel(position=1e-5))
    record = json.loads((out / "result.json").read_text())
    est = {p["name"]: p["estimate"] for p in record["parameters"]}
    np.testing.assert_allclose(
        [est[n] for n in model.parameter_names], res.model.vector(), atol=1e-12
    )


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--tip", "nowhere", *SITES], "nowhere"),
        (["--tip", "flange", "--site", "m1=0.1,0"], "--site 'm1=0.1,0': expected NAME=x,y,z"),
        (["--tip", "flange", "--site", "m1=0,0,0@shoulder_link"], "sit on the tool"),
        (["--tip", "flange", *SITES, "--postures", "0"], "--postures: expected at least 1"),
        (["--tip", "flange", *SITES[:2], "--postures", "3"], "--postures 3: too few postures"),
        (["--tip", "flange", "--site", "flange=0,0,0.1"], "--site flange: the name is already"),
    ],
)
def test_calbench_lab_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys, args, fragment):
    from bench.cli.main import main

    out = tmp_path / "lab"
    assert main(["lab", str(ROBOTS_DIR / "ur5e.urdf"), *args, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and "\n" not in err and "Traceback" not in err
    assert not out.exists()


def test_calbench_lab_rejects_a_file_that_is_not_urdf(tmp_path, capsys):
    from bench.cli.main import main

    bad = tmp_path / "robot.urdf"
    bad.write_text("<mujoco/>\n")
    assert main(["lab", str(bad), "--tip", "x", *SITES, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert str(bad) in err and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_measurement_table_worked_example_of_the_readme(tmp_path):
    """data-table.csv: the README's header, and the same estimates as data.csv with mocap."""
    from bench.lab.run import LabConfig, run_lab
    from calib.io import read_measurements
    from calib.static.identify import identify

    markers = MARKERS
    res = run_lab(
        ROBOTS_DIR / "panda.urdf", "panda_link8", markers, tmp_path, LabConfig(instrument="mocap")
    )
    header = (tmp_path / "data-table.csv").read_text().splitlines()[0]
    assert _readme_block("for the Panda with three markers its").strip() == header
    table = read_measurements(tmp_path / "data-table.csv", res.nominal)
    np.testing.assert_array_equal(table.position, res.data.position)
    np.testing.assert_array_equal(table.readings, res.data.readings)
    again = identify(res.nominal, table, noise=res.noise)
    np.testing.assert_array_equal(again.model.vector(), res.result.model.vector())


@pytest.mark.parametrize(("file", "tip"), EXAMPLES)
def test_registration_statement_of_the_readme(file, tip):
    """S1, S(n+1): four of six directions with three markers or one 6-D pose; one marker: one."""
    from bench.lab.run import import_robot, sample_postures
    from calib.kinematics.chain import site_positions, slot_poses
    from calib.kinematics.transforms import euler_zyx_from_matrix
    from calib.static.base import select_base
    from calib.static.measurements import MeasurementSet
    from calib.static.registration import registration_verdicts

    V = sample_postures(read_chain(ROBOTS_DIR / file, tip), np.random.default_rng(0), 60)

    def counts(markers, attitude):
        m = import_robot(ROBOTS_DIR / file, tip, markers)
        k = len(markers)
        att = None
        if attitude:
            att = np.repeat(euler_zyx_from_matrix(slot_poses(m, V)[:, :3, :3]), k, axis=0)
        pos = np.stack([site_positions(m, V, mk.name) for mk in markers], axis=1)
        data = MeasurementSet(
            tuple(str(q) for q in range(len(V)) for _ in markers),
            tuple(mk.name for mk in markers) * len(V),
            np.repeat(V, k, axis=0),
            pos.reshape(-1, 3),
            att,
        )
        lines = registration_verdicts(select_base(m, data).report, m)
        return [int(line.split("): ")[1].split(" of ")[0]) for line in lines]

    assert counts(MARKERS, False) == [4, 4]
    assert counts(MARKERS[:1], False) == [4, 1]
    assert counts(MARKERS[:1], True) == [4, 4]
    text = " ".join(README.read_text().split())
    for claim in (
        "four of each transform's six directions are determined by the data alone",
        "A single marker leaves the tool one direction of its own",
        "a 6-D pose of that one site (attitude columns) gives back the four of three markers",
        "`alpha1 + alpha2 + theta01`",
        "`c1 + c2`",
    ):
        assert claim in text


SCARA_URDF = """<robot name="scara-test">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="quill"/><link name="l4"/>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.35 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="quill"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="0" upper="0.2" effort="1" velocity="1"/></joint>
  <joint name="j4" type="continuous"><parent link="quill"/><child link="l4"/>
    <origin xyz="0 0 -0.05"/><axis xyz="0 0 1"/></joint>
  <joint name="flange" type="fixed"><parent link="l4"/><child link="tool"/>
    <origin xyz="0 0 -0.02"/></joint>
</robot>
"""


def test_lab_with_a_prismatic_joint_and_gains_is_reproducible(tmp_path):
    from bench.lab.run import LabConfig, run_lab

    urdf = tmp_path / "scara.urdf"
    urdf.write_text(SCARA_URDF)
    cfg = LabConfig(instrument="mocap", postures=40, holdout=20, seed=5, gains=True)
    a = run_lab(urdf, "tool", MARKERS, tmp_path / "a", cfg)
    run_lab(urdf, "tool", MARKERS, tmp_path / "b", cfg)
    assert a.nominal.joints == "RRPR"
    assert np.all(a.robot.gains != 1.0) and a.robot.offsets[2] != 0.0
    assert a.validation.passed, a.validation.failures
    assert a.validation.holdout_rms_before > 50 * a.validation.holdout_rms_after
    for name in (
        "model.toml",
        "data.csv",
        "holdout.csv",
        "data-table.csv",
        "truth.urdf",
        "truth.json",
        "result.json",
        "summary.json",
    ):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


@pytest.mark.slow
def test_heldout_tolerance_is_calibrated_over_seeds(tmp_path):
    """Over 20 seeds the held-out mean square error matches the covariance's prediction.

    ``(rms_after / rms_expected)^2`` has mean 1 when the covariance is right; each
    draw's relative spread is ``sqrt(2 / h)`` with ``h`` Satterthwaite's degrees of
    freedom, so the mean of 20 is 1 within 3.5 of its standard errors.
    """
    from bench.lab.run import LabConfig, run_lab

    ratios, passed = [], 0
    for seed in range(1, 21):
        r = run_lab(
            ROBOTS_DIR / "ur5e.urdf", "flange", MARKERS, tmp_path / str(seed), LabConfig(seed=seed)
        )
        v = r.validation
        ratios.append((v.holdout_rms_after / v.holdout_rms_expected) ** 2)
        passed += v.passed
    ratios = np.array(ratios)
    se = ratios.std(ddof=1) / np.sqrt(len(ratios))
    print(
        f"mean (rms_after / rms_expected)^2 = {ratios.mean():.3f} +- {se:.3f}, passed {passed}/20"
    )
    assert abs(ratios.mean() - 1.0) < 3.5 * se, (ratios.mean(), se)
    assert passed >= 19  # four checks at 1e-3 each: a failure in 20 runs is already unlikely
