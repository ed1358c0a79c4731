"""Reproducible files: the same seed and inputs give the same bytes, whatever PYTHONHASHSEED.

Run metadata (timings) lives in ``timing.json`` alone; every other file a command
writes is compared byte for byte between two processes started with different
hash seeds. The shipped example is what ``make_data.py`` writes, every file
(``truth.json`` included: it records the release version, not a commit).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from bench.examples import A4_EXAMPLE_DIR, DEFAULT_SEED
from bench.static.summary import summary_markdown
from calib.version import code_version

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = A4_EXAMPLE_DIR
METADATA = {"timing.json"}


def run_cli(argv: list[str], cwd: Path, hashseed: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONHASHSEED": hashseed, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "bench", *argv],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return proc


def tree(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def assert_same_tree(a: Path, b: Path) -> None:
    ta, tb = tree(a), tree(b)
    assert sorted(ta) == sorted(tb)
    differ = [n for n in ta if ta[n] != tb[n] and Path(n).name not in METADATA]
    assert differ == [], differ


def test_make_data_regenerates_the_shipped_example_byte_for_byte(tmp_path):
    """``make_data.py``, run as the README says, rewrites the folder with the same bytes."""
    folder = tmp_path / "a4"
    folder.mkdir()
    for p in EXAMPLE.iterdir():
        if p.is_file():
            (folder / p.name).write_bytes(p.read_bytes())
    before = tree(folder)
    env = {**os.environ, "PYTHONHASHSEED": "123", "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, str(folder / "make_data.py")], check=True, env=env, timeout=300)
    after = tree(folder)
    assert sorted(after) == sorted(before)
    assert [n for n in before if before[n] != after[n]] == []
    truth = json.loads(after["truth.json"])
    assert truth["code_version"] == code_version() != "unknown"
    assert truth["seed"] == DEFAULT_SEED


def test_code_version_is_the_release_of_pyproject():
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert code_version() == project["version"]


#: One process per hash seed runs all three commands (the imports dominate a process).
COMMANDS = [
    ["example", "--out", "ex", "--seed", "5"],
    [
        "calibrate",
        "ex/model.toml",
        "ex/data.csv",
        "--out",
        "result.json",
        "--holdout",
        "ex/holdout.csv",
        "--write-model",
        "cal.toml",
        "--plots",
        "figs",
        "--quiet",
    ],
    ["static", "--out", "st", "--scenario", "geometry", "--cases", "5", "--quiet"],
]


def run_commands(work: Path, hashseed: str, commands: list[list[str]]) -> None:
    code = (
        "import sys; from bench.cli.main import main; "
        f"sys.exit(max(main(argv) for argv in {commands!r}))"
    )
    env = {**os.environ, "PYTHONHASHSEED": hashseed, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-c", code], cwd=work, env=env, capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stderr


def test_example_calibrate_static_byte_identical_across_hash_seeds(tmp_path):
    """Two processes, hash seeds 0 and 31337: every file the same but timing.json."""
    outs = []
    for hashseed in ("0", "31337"):
        work = tmp_path / f"h{hashseed}"
        work.mkdir()
        run_commands(work, hashseed, COMMANDS)
        outs.append(work)
    assert_same_tree(*outs)
    files = tree(outs[0])
    assert {"figs/residuals.png", "cal.toml", "result.json", "st/timing.json"} <= set(files)
    assert files["st/timing.json"] != tree(outs[1])["st/timing.json"]  # it does vary
    summary = json.loads(files["st/summary.json"])
    assert "timing" not in summary
    md = files["st/summary.md"].decode()
    assert "Timing" not in md and " s total" not in md


@pytest.mark.slow
def test_static_campaign_byte_identical_across_hash_seeds(tmp_path):
    """All files of the default ``calbench static`` but timing.json are the same bytes."""
    outs = []
    for hashseed in ("0", "987654"):
        out = tmp_path / f"static-{hashseed}"
        run_cli(["static", "--out", str(out), "--quiet"], tmp_path, hashseed)
        outs.append(out)
    assert_same_tree(*outs)
    timing = json.loads((outs[0] / "timing.json").read_text())
    assert timing["format"] == "calbench-timing/1" and timing["total_s"] > 0


# -- summaries never call a failure a success --------------------------------------------


def _summary(converged: tuple[bool, ...], improvement: float) -> dict:
    run = {
        "description": "d",
        "sigma_r_in": 0.002,
        "rank": 30,
        "max_abs_z_vs_expected": 1.0,
        "holdout_rms_before_in": 0.3,
        "holdout_rms_after_in": 0.001,
        "noise_floor_in": 0.001,
        "chi2": 300.0,
        "dof": 300,
        "p_value": 0.5,
        "cases": {},
    }
    names = ("I", "II", "III", "IV")
    return {
        "config": {"seed": 1, "scenario": "full", "plan": "thesis"},
        "preliminary": {
            "cma": {"std_per_axis_in": 0.001},
            "robot_one_way": {"std_per_axis_in": 0.002},
            "robot_random": {"std_per_axis_in": 0.009},
            "warmup": None,
        },
        "runs": {
            n: run | {"converged": c, "flagged": not c}
            for n, c in zip(names, converged, strict=True)
        },
        "changes": {
            "I->II": {"what": "CMA zero shift", "significant": [], "parameters": {}},
        },
        "correction": {
            "rms_before_in": 0.27,
            "rms_after_in": 0.27 / improvement,
            "improvement": improvement,
            "quantization_in": 0.0008,
            "cma_noise_3d_in": 0.0017,
            "servo_jitter": None,
        },
    }


def test_summary_of_unconverged_runs_and_a_worse_correction_says_so():
    md = summary_markdown(_summary((False, True, False, False), 0.8))
    assert "| I |" in md and "yes (not converged) |" in md
    rows = [s for s in md.splitlines() if s.startswith("| I") or s.startswith("| II")]
    assert rows[0].endswith("| yes (not converged) |")
    assert rows[1].endswith("| no |")
    assert "Runs I, III, IV did not converge" in md
    assert "(run I did not converge)" in md  # the I->II change
    assert "x better" not in md
    assert "(1.2x worse)" in md


@pytest.mark.parametrize(
    ("ratio", "text"),
    [(66.4, "66x better"), (1.3, "1.3x better"), (1.0, "no better"), (0.5, "2.0x worse")],
)
def test_correction_wording(ratio, text):
    md = summary_markdown(_summary((True,) * 4, ratio))
    assert f"({text})" in md
    assert "did not converge" not in md and "not converged" not in md


def test_static_exits_1_when_a_run_did_not_converge(tmp_path, monkeypatch, capsys):
    """A campaign whose identifications failed is no success: exit 1 and a line on stderr."""
    import bench.static.campaign as campaign
    from bench.cli.main import main

    record = _summary((True, False, True, False), 0.8)

    class Fake:
        def summary(self):
            return record

        def markdown(self):
            return summary_markdown(record)

    monkeypatch.setattr(campaign, "run_static_campaign", lambda config, out, progress: Fake())
    rc = main(["static", "--out", str(tmp_path / "st"), "--quiet"])
    captured = capsys.readouterr()
    assert rc == 1
    assert captured.err.strip() == "calbench: runs II, IV did not converge"
    assert "| II |" in captured.out and "yes (not converged)" in captured.out
    record["runs"]["II"]["converged"] = record["runs"]["IV"]["converged"] = True
    assert main(["static", "--out", str(tmp_path / "st"), "--quiet"]) == 0


@pytest.mark.slow
def test_main_job_files_byte_identical_across_hash_seeds(tmp_path):
    """``calbench run`` (a quick configuration): every file but timing.json and the store.

    The history store is a database that records when each session was taken;
    everything else, the report and its embedded figures included, repeats.
    """
    code = (
        "import sys; from bench.pipeline import run_all; "
        "from bench.vibration.shaker_test import Excitation; "
        "run_all(sys.argv[1], seed=3, postures=(5, 17), "
        "exc=Excitation(period_s=2.0, n_periods=2, n_realizations=2))"
    )
    outs = []
    for hashseed in ("0", "4242"):
        out = tmp_path / f"run-{hashseed}"
        env = {**os.environ, "PYTHONHASHSEED": hashseed, "OPENBLAS_NUM_THREADS": "1"}
        proc = subprocess.run(
            [sys.executable, "-c", code, str(out)],
            env=env,
            capture_output=True,
            text=True,
            timeout=900,
        )
        assert proc.returncode == 0, proc.stderr
        (out / "history.sqlite").unlink(missing_ok=True)
        outs.append(out)
    assert_same_tree(*outs)
    assert {"report.html", "summary.json", "summary.md", "timing.json"} <= set(tree(outs[0]))
