"""The one committed A4 (docs/a4-model.md): Table 3.1, run IV's deflection, both labs alike."""

from __future__ import annotations

import re
import sys
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from bench.dynamics import TABLE_3_1_HZ, dynamic_model, modal_posture, modes
from bench.robot.a4 import a4_posture_plan
from bench.robot.compliance import A4_COMPLIANCE
from bench.static.campaign import StaticCampaignConfig, make_lab
from bench.static.experiments import DEFAULT_LOAD, thesis_runs
from bench.vibration.rig import build_rig
from calib.units import INCH, LBF

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "a4-model.md"
TABLE = np.array(TABLE_3_1_HZ)


@pytest.fixture(scope="module")
def static_lab():
    """The lab `calbench static` simulates (its default configuration), exact readings."""
    lab = make_lab(StaticCampaignConfig(), np.random.default_rng(0))
    return replace(lab, servo=None, warmup=None)


def _deflection(lab, theta: np.ndarray) -> np.ndarray:
    """Displacement of the CRD balls by run IV's load, (N, 3 balls) [m], through the lab's code."""
    rng = np.random.default_rng(0)
    V = lab.command(theta)
    loaded = lab.site_positions(lab.truth, V, rng, load=DEFAULT_LOAD, noise=False)
    free = lab.site_positions(lab.truth, V, rng, noise=False)
    return np.linalg.norm(loaded - free, axis=2)


def _doc_number(label: str) -> float:
    m = re.search(rf"{re.escape(label)}[^0-9]*([0-9.]+) in", DOC.read_text(encoding="utf-8"))
    assert m, f"docs/a4-model.md has no line '{label} ... in'"
    return float(m[1])


def test_run_iv_is_the_load_of_the_deflection_test():
    (iv,) = [r for r in thesis_runs() if r.name == "IV"]
    assert iv.load is DEFAULT_LOAD
    assert np.linalg.norm(DEFAULT_LOAD.force) == pytest.approx(5 * LBF)
    assert DEFAULT_LOAD.force[2] == 0.0  # horizontal


def test_committed_modes_within_5_percent_of_table_3_1():
    """The vibration lab's structure (servos on, modal posture) with the committed constants."""
    m, _, _ = dynamic_model()
    md = modes(m)
    f = md.freq_hz[:12]
    print("\nmodel [Hz]:", np.round(f, 2))
    assert np.all(np.abs(f / TABLE - 1) < 0.05)
    assert md.freq_hz[12] > 100.0


def test_run_iv_deflection_of_the_committed_model(static_lab):
    """5 lbf at the CRD: the figures docs/a4-model.md states, solved by the static lab itself."""
    modal = _deflection(static_lab, modal_posture()[None])[0]
    plan = _deflection(static_lab, a4_posture_plan()).max(axis=1)
    print(
        f"\nrun IV deflection: modal posture {modal / INCH} in; plan {plan.min() / INCH:.4f}"
        f" .. {plan.max() / INCH:.4f} in, median {np.median(plan) / INCH:.4f} in"
    )
    # the numbers of the document, to its 4 decimals (0.00005 in)
    assert modal.max() / INCH == pytest.approx(_doc_number("modal posture, largest ball"), abs=1e-4)
    assert np.median(plan) / INCH == pytest.approx(_doc_number("plan, median"), abs=1e-4)
    assert plan.max() / INCH == pytest.approx(_doc_number("plan, largest"), abs=1e-4)
    # plausible for a harmonic-drive assembly SCARA of this size (docs/a4-model.md):
    # well above the CMA's 0.001 in, below the robot's 0.3 in accuracy / 10
    assert 0.005 * INCH < modal.min() and plan.max() < 0.1 * INCH


def test_tuner_statics_agree_with_the_lab_solver(static_lab):
    """The tuner's linear statics (not the lab's Newton solve) give the same deflection and sag."""
    sys.path.insert(0, str(ROOT / "tools"))
    from a4_stiffness_tuning import tuning_problem

    problem = tuning_problem(static_postures=a4_posture_plan()[:6])
    k = np.array([c.stiffness for c in A4_COMPLIANCE])
    sag, linear = problem.static_response(k)
    theta = np.vstack([modal_posture(), a4_posture_plan()[:6]])
    lab = _deflection(static_lab_nominal(static_lab), theta)
    # what is left is second order in the deflection (the load's and gravity's change with
    # it): measured 0.11 % for the load and 0.008 % for the sag; without the gravity
    # stiffness in the tuner's statics they would be 0.20 % and 0.06 %
    np.testing.assert_allclose(linear, lab, rtol=1.5e-3)
    rng = np.random.default_rng(0)
    lab_n = static_lab_nominal(static_lab)
    V = lab_n.command(theta)
    sagged = lab_n.site_positions(lab_n.truth, V, rng, noise=False)
    rigid = replace(lab_n, compliance=()).site_positions(lab_n.truth, V, rng, noise=False)
    np.testing.assert_allclose(sag, np.linalg.norm(sagged - rigid, axis=2).max(axis=1), rtol=3e-4)


def static_lab_nominal(lab):
    from bench.robot.a4 import a4_nominal

    return replace(lab, truth=a4_nominal(), controller=a4_nominal())


def _compliant_joints(m: mujoco.MjModel) -> dict[str, tuple]:
    out = {}
    for j in range(m.njnt):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
        if name and name.startswith("c"):
            dof = m.jnt_dofadr[j]
            out[name] = (
                int(m.jnt_type[j]),
                tuple(np.round(m.jnt_axis[j], 12)),
                float(m.jnt_stiffness[j]),
                float(m.dof_damping[dof]),
                mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, m.jnt_bodyid[j]),
            )
    return out


def test_static_and_vibration_labs_compile_the_same_robot(static_lab):
    """`calbench static` and `calbench vibration`: same compliant joints, masses, armatures."""
    truth = static_lab.truth
    static_m = static_lab.mujoco_model(truth)
    vib_m = build_rig(truth, modal_posture()).model
    s, v = _compliant_joints(static_m), _compliant_joints(vib_m)
    assert len(s) == len(A4_COMPLIANCE) and s == v
    assert [c.name for c in A4_COMPLIANCE] == list(s)
    for c in A4_COMPLIANCE:
        assert s[c.name][2] == c.stiffness and s[c.name][3] == c.damping
    for body in ("link1", "link2", "link3", "link4", "ee"):
        bs = mujoco.mj_name2id(static_m, mujoco.mjtObj.mjOBJ_BODY, body)
        bv = mujoco.mj_name2id(vib_m, mujoco.mjtObj.mjOBJ_BODY, body)
        assert static_m.body_mass[bs] == vib_m.body_mass[bv]
        np.testing.assert_array_equal(static_m.body_inertia[bs], vib_m.body_inertia[bv])
        np.testing.assert_array_equal(static_m.body_ipos[bs], vib_m.body_ipos[bv])
    for i in range(1, 5):
        js = mujoco.mj_name2id(static_m, mujoco.mjtObj.mjOBJ_JOINT, f"joint{i}")
        jv = mujoco.mj_name2id(vib_m, mujoco.mjtObj.mjOBJ_JOINT, f"joint{i}")
        assert (
            static_m.dof_armature[static_m.jnt_dofadr[js]]
            == vib_m.dof_armature[vib_m.jnt_dofadr[jv]]
        )
