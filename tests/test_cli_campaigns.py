"""The virtual-lab commands through the console entry point (bench.cli.main).

The default run exercises ``example``, ``modal``, ``vibration`` and ``wear``
here, and ``run`` in test_pipeline.py (resuming its quick run), with reduced
settings (shorter excitation, fewer postures or months, patched into the
function each command calls); the ``slow`` tests run ``modal``,
``vibration`` and ``wear`` with the command's own defaults (``run``: the slow
test of test_pipeline.py). What is checked is what the README says each
command prints and writes.
"""

from __future__ import annotations

import functools
import json
import re
import sqlite3
from pathlib import Path

import pytest

import bench.vibration.campaign
import bench.vibration.experiments
import bench.vibration.wear
from bench.cli.main import main
from bench.vibration.experiments import MODAL_FORMAT, ModalRecord
from bench.vibration.shaker_test import Excitation
from bench.vibration.wear import WearScenario

#: short tests; the transient is skipped to 1e-6 (not the default 1e-3): with the one A4's
#: weakly damped 9 Hz mode the 1e-3 leftover biased a posture's |H| (error over its random
#: bound 2.07 at seed 2, 1.45 with 1e-6)
QUICK = Excitation(period_s=2.0, n_periods=2, n_realizations=2, skip_tol=1e-6)
FLOAT = r"[-+]?\d+(?:\.\d+)?"


def test_example_command_writes_the_example_files(tmp_path, capsys):
    assert main(["example", "--out", str(tmp_path / "ex"), "--seed", "3"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote the A4 example (seed 3) into {tmp_path}/ex"
    names = {p.name for p in (tmp_path / "ex").iterdir()}
    assert {"model.toml", "data.csv", "holdout.csv", "truth.json"} <= names


def _check_modal_output(out: str, path) -> None:
    rec = json.loads(path.read_text())
    assert rec["format"] == MODAL_FORMAT
    lines = out.splitlines()
    assert lines[0] == "identified modes vs the model's eigenvalues (and thesis Table 3.1):"
    rows = [ln for ln in lines if re.fullmatch(rf"\s+{FLOAT} Hz  model\s+{FLOAT} Hz  .*", ln)]
    assert len(rows) == len(rec["matches"]) > 0
    for ln, m in zip(rows, rec["matches"], strict=True):
        assert f"{m['identified_hz']:7.2f} Hz  model {m['truth_hz']:7.2f} Hz" in ln
        assert f"MAC {m['mac']:.3f}" in ln
        assert f"damping {100 * m['identified_damping']:.2f} %" in ln
    assert "  thesis: 9, 12, 15, 18, 26, 31, 37, 48, 52, 56, 71, 88" in lines
    assert lines[-1] == f"wrote {path}"
    assert ModalRecord.from_json(rec).to_json() == rec  # one schema, read back unchanged


def test_modal_command_prints_the_matches_and_writes_modal_json(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(
        bench.vibration.campaign,
        "run_modal",
        functools.partial(bench.vibration.campaign.run_modal, exc=QUICK),
    )
    path = tmp_path / "modal.json"
    assert main(["modal", "--out", str(path), "--seed", "1", "--quiet"]) == 0
    _check_modal_output(capsys.readouterr().out, path)
    for o in ("D", "C"):  # one test per reference (shaker orientation)
        assert (tmp_path / f"modal-frf-{o}.npz").exists()
        assert (tmp_path / f"modal-frf-{o}.uff").exists()
    assert (tmp_path / "modal-stabilization.png").exists() and (tmp_path / "modal-mac.png").exists()


def _check_vibration_output(out: str, folder, postures) -> None:
    s = json.loads((folder / "summary.json").read_text())
    assert s["format"] == "calbench-vibration/1"
    assert list(s["postures"]) == [str(k) for k in postures]
    for k in postures:
        assert (folder / f"posture-{k:02d}.npz").exists()
        assert (folder / f"posture-{k:02d}.uff").exists()
        p = s["postures"][str(k)]
        line = (
            f"posture {k:>2}: coherence > 0.9 on {100 * p['coherence_above_0.9']:.0f} % of "
            f"lines, |H| error / Bendat-Piersol bound rms {p['magnitude_error_over_bound_rms']:.2f}"
        )
        assert line in out.splitlines()
        assert 0.5 < p["magnitude_error_over_bound_rms"] < 2.0
    assert re.search(rf"wrote {folder}/ \(\d+ s\)", out)
    # run metadata apart, so that every other file repeats byte for byte for a seed
    assert "wall_time_s" not in s
    assert json.loads((folder / "timing.json").read_text())["total_s"] > 0


def test_vibration_command_on_two_postures(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(bench.vibration.experiments, "COLLECTION_POSTURES", (5, 17))
    monkeypatch.setattr(bench.vibration.campaign, "COLLECTION_POSTURES", (5, 17))
    monkeypatch.setattr(
        bench.vibration.campaign,
        "run_vibration",
        functools.partial(bench.vibration.campaign.run_vibration, exc=QUICK),
    )
    out = tmp_path / "vib"
    assert main(["vibration", "--out", str(out), "--seed", "2", "--no-preliminary", "--quiet"]) == 0
    _check_vibration_output(capsys.readouterr().out, out, (5, 17))


def test_wear_command_prints_sessions_and_flags(tmp_path, capsys, monkeypatch):
    sc = WearScenario(months=2, onset=1, postures=(5, 17))
    monkeypatch.setattr(
        bench.vibration.wear,
        "run_wear_scenario",
        functools.partial(bench.vibration.wear.run_wear_scenario, sc=sc),
    )
    store = tmp_path / "wear.sqlite"
    assert main(["wear", "--out", str(store), "--seed", "7", "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "2 monthly sessions; the radial bearing degrades from month 2 on"
    assert all(
        re.fullmatch(rf"  flagged 2027-\d\d: (a2|b2|c2) at {FLOAT} Hz \(z = {FLOAT}\)", ln)
        for ln in lines[1:]
    ) or lines[1:] == ["  no change flagged"]
    with sqlite3.connect(store) as db:
        assert db.execute("SELECT COUNT(*) FROM sessions").fetchone()[0] == 2


# -- the commands' own defaults ------------------------------------------------------------


@pytest.mark.slow
def test_modal_command_with_its_defaults(tmp_path, capsys):
    path = tmp_path / "modal.json"
    assert main(["modal", "--out", str(path), "--quiet"]) == 0
    _check_modal_output(capsys.readouterr().out, path)


@pytest.mark.slow
def test_vibration_command_with_its_defaults(tmp_path, capsys):
    out = tmp_path / "vib"
    assert main(["vibration", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    for name in ("servos", "power", "orientation"):
        assert re.search(rf"^{name}\s+max\s+{FLOAT} dB at {FLOAT} Hz, typical", text, re.M)
    # the README quotes these three lines as what the default run reports
    readme = (Path(__file__).parents[1] / "README.md").read_text()
    for ln in text.splitlines():
        if re.match(r"^(servos|power|orientation)\s+max", ln):
            assert f"\n{ln}\n" in readme, f"README.md does not quote {ln!r}"
    _check_vibration_output(text, out, bench.vibration.experiments.COLLECTION_POSTURES)


@pytest.mark.slow
def test_wear_command_with_its_defaults(tmp_path, capsys):
    assert main(["wear", "--out", str(tmp_path / "w.sqlite"), "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "8 monthly sessions; the radial bearing degrades from month 5 on"
    flagged = [
        re.fullmatch(rf"  flagged 2027-(\d\d): (\w+) at ({FLOAT}) Hz .*", ln) for ln in lines[1:]
    ]
    assert flagged and all(flagged)
    assert min(int(m.group(1)) for m in flagged) >= 5  # the months of the baseline: 1-4
    # the radial bearing's own parameters first, and in every degraded month
    first = min(int(m.group(1)) for m in flagged)
    assert {m.group(2) for m in flagged if int(m.group(1)) == first} <= {"a2", "b2"}
    for month in range(5, 9):
        assert any(m.group(2) in ("a2", "b2") and int(m.group(1)) == month for m in flagged)
    # another parameter only where the bearing's softened mode has moved (the one A4's
    # first mode couples weakly into c2): beside an a2/b2 flag of the same month
    radial = [(m.group(1), float(m.group(3))) for m in flagged if m.group(2) in ("a2", "b2")]
    for m in flagged:
        if m.group(2) not in ("a2", "b2"):
            near = [f for mo, f in radial if mo == m.group(1) and abs(f - float(m.group(3))) <= 1]
            assert near, m.group(0)
