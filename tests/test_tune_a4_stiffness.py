"""The offline Table 3.1 stiffness tuner (tools/tune_a4_stiffness.py) and its committed output."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bench.dynamics import A4_VIBRATION_COMPLIANCE, TABLE_3_1_HZ

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "tools" / "tune_a4_stiffness.py"
TABLE = np.array(TABLE_3_1_HZ)


sys.path.insert(0, str(SCRIPT.parent))  # the script imports its sibling modules
import tune_a4_stiffness as tuner  # noqa: E402


def test_compliance_matches_design():
    assert [c.name for c in A4_VIBRATION_COMPLIANCE] == [j.name for j in tuner.A4_VIBRATION_DESIGN]
    assert {c.parameter for c in A4_VIBRATION_COMPLIANCE} >= {"a2", "b2", "c2", "beta3", "gamma3"}
    for cj in A4_VIBRATION_COMPLIANCE:
        assert cj.stiffness > 0 and cj.damping > 0


def test_committed_constants_meet_the_tuners_objective():
    """Without the optimizer: targets met, a stationary point of the cost, dampers derived."""
    checks = tuner.check_committed()
    assert checks and all(checks.values()), checks
    # the same numbers by hand, from the eigenproblem the tuner solves
    problem = tuner.tuning_problem()
    f, strain, sag, _ = problem.analyse(problem.x_of(A4_VIBRATION_COMPLIANCE))
    assert np.all(np.abs(f[:12] / TABLE - 1) < 0.05)
    assert f[12] > 98.0
    assert strain[problem.lat, 10] > 0.58 and strain[problem.lon, 11] > 0.58
    assert 0.9e-3 < sag < 1.05e-3  # the sag constraint is active at the optimum


def test_check_fails_for_constants_off_the_optimum(monkeypatch):
    """A 2 % change of one tuned stiffness is no stationary point; a changed damper is caught."""
    committed = list(A4_VIBRATION_COMPLIANCE)
    off = list(committed)
    c = off[4]  # c1_hinge_z, the waist windup (tuned)
    off[4] = type(c)(c.slot, c.kind, c.axis, 1.02 * c.stiffness, c.damping)
    monkeypatch.setattr(tuner, "A4_VIBRATION_COMPLIANCE", tuple(off))
    checks = tuner.check_committed()
    assert not checks["a stationary point of the cost"]
    assert not checks["dampers from the modal strain energy"]
    damp = list(committed)
    damp[0] = type(c)(damp[0].slot, damp[0].kind, damp[0].axis, damp[0].stiffness, 90.0)
    monkeypatch.setattr(tuner, "A4_VIBRATION_COMPLIANCE", tuple(damp))
    checks = tuner.check_committed()
    assert checks["a stationary point of the cost"]
    assert not checks["dampers from the modal strain energy"]


def test_printed_block_is_the_committed_source():
    source = (ROOT / "bench" / "robot" / "compliance.py").read_text(encoding="utf-8")
    block = tuner.format_constants(A4_VIBRATION_COMPLIANCE)
    assert block in source
    assert tuner.replace_constants(source, A4_VIBRATION_COMPLIANCE) == source
    changed = list(A4_VIBRATION_COMPLIANCE)
    c = changed[-1]
    changed[-1] = type(c)(c.slot, c.kind, c.axis, 170.0, c.damping)
    new = tuner.replace_constants(source, changed)
    assert new != source and 'CompliantJoint(4, "hinge", "z", 170.0, 0.02512),' in new
    assert new.count("CompliantJoint(") == source.count("CompliantJoint(")


def test_tuning_reproduces_the_committed_constants():
    result = tuner.tune_to_table_3_1()
    print(f"\n{result.message}; {result.nfev} evaluations in {result.seconds:.2f} s")
    assert result.success
    assert result.seconds < 20.0
    for got, committed in zip(result.compliance, A4_VIBRATION_COMPLIANCE, strict=True):
        assert got.name == committed.name
        assert got.stiffness == pytest.approx(committed.stiffness, rel=1e-3)
        assert got.damping == pytest.approx(committed.damping, rel=1e-2)
    assert np.all(np.abs(result.freq_hz[:12] / TABLE - 1) < 0.05)
    assert np.all(result.dominance > 0.58)
    assert result.sag < 1.05e-3
    # what the script prints is what spec.py holds, digit for digit
    assert tuner.format_constants(result.compliance) == tuner.format_constants(
        A4_VIBRATION_COMPLIANCE
    )


def test_script_check_runs_from_the_command_line():
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--check"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "FAIL" not in out.stdout and out.stdout.count("ok ") == 7


def test_write_restores_the_committed_constants(tmp_path, monkeypatch, capsys):
    """``--write`` on a spec.py whose constants were edited brings back the tuner's output."""
    source = (ROOT / "bench" / "robot" / "compliance.py").read_text(encoding="utf-8")
    edited = list(A4_VIBRATION_COMPLIANCE)
    c = edited[2]
    edited[2] = type(c)(c.slot, c.kind, c.axis, 99999.0, 1.0)
    target = tmp_path / "compliance.py"
    target.write_text(tuner.replace_constants(source, edited), encoding="utf-8")
    monkeypatch.setattr(tuner, "SPEC_PATH", target)
    assert tuner.main(["--write"]) == 0
    assert target.read_text(encoding="utf-8") == source
    assert f"# wrote {target}" in capsys.readouterr().out
