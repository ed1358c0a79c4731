"""Calibration studies (bench/study/, ``calbench study``).

Default tests use tiny studies (a few tasks, the kinematic lab where the
physics does not matter, an in-process Dask cluster); the campaigns that
need hundreds of tasks (the 20 % covariance calibration, the embedded
process cluster killed and resumed, the wear study) are marked slow.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import sqlite3
import subprocess
import sys
import time
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from bench.cli.main import main
from bench.study.covariance import covariance_calibration
from bench.study.design import make_tasks, stream_seed
from bench.study.progress import StudyProgress
from bench.study.runner import run_study
from bench.study.spec import parse_spec, read_spec
from calib.errors import CalibInputError

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "bench" / "examples" / "studies"


def spec_of(text: str, path: Path) -> Path:
    path.write_text('format = "calbench-study/1"\n' + text)
    return path


TINY = """name = "tiny"
seed = 3
replicates = 2
[fixed]
lab = "kinematic"
holdout = 5
[factors]
plan = ["thesis", "uniform"]
"""


def run_cli(*args) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(args))
    return rc, out.getvalue(), err.getvalue()


# -- the study file ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("seed = 1\n[factors]\nplan = ['thesis', 'best']\n", "factors.plan[1]: expected one of"),
        ("seed = 1\n[factors]\nn_postures = []\n", "factors.n_postures: expected a non-empty list"),
        ("seed = 1\n[factors]\nplan = ['uniform', 'uniform']\n", "factors.plan: levels repeat"),
        ("seed = 1\n[fixed]\nnoise = 3\n", "fixed.noise: unknown static setting"),
        ("seed = -1\n", "seed: expected a whole number >= 0"),
        ("seed = 1\nreplicates = 0\n", "replicates: expected a whole number >= 1"),
        ("seed = 1\n[fixed]\nnoise_um = -2.0\n", "fixed.noise_um: expected a value > 0"),
        ("seed = 1\n[factors]\nnoise_um = {low = 1.0, high = 2.0}\n", "needs design = 'random'"),
        ("seed = 1\n[fixed]\nrobot = 'puma'\n", "robot 'puma': expected 'a4' or a robot declared"),
        ("seed = 1\nkind = 'wear'\n[fixed]\nonset = 6\n", "expected baseline <= onset < months"),
        ("seed = 1\n[fixed]\nplan = 'thesis'\n[factors]\nplan = ['uniform']\n", "both in [fixed]"),
        ("seed = 1\n[robots.arm]\nmodel = 'x.toml'\nlimits = [[1, 0]]\n", "robots.arm.limits"),
        ("seed = 1\nseed = 2\n", "line 3"),
    ],
)
def test_bad_study_file_one_line_exit_2_nothing_written(tmp_path, text, message):
    path = spec_of(text, tmp_path / "bad.toml")
    with pytest.raises(CalibInputError, match=message.replace("[", r"\[").replace("(", r"\(")):
        read_spec(path)
    out = tmp_path / "out"
    rc, _stdout, err = run_cli("study", str(path), "--out", str(out), "--scheduler", "serial")
    assert rc == 2
    assert err.count("\n") == 1 and str(path) in err and "Traceback" not in err
    assert not out.exists()


def test_bad_options_exit_2(tmp_path):
    path = spec_of(TINY, tmp_path / "s.toml")
    rc, _, err = run_cli("study", str(path), "--out", str(tmp_path / "o"), "--workers", "0")
    assert rc == 2 and "--workers" in err
    rc, _, err = run_cli(
        "study", str(path), "--out", str(tmp_path / "no" / "o"), "--scheduler", "serial"
    )
    assert rc == 2 and "parent folder does not exist" in err
    # a setting the robot cannot run is refused before any task runs
    spec_of(TINY.replace("holdout = 5", "holdout = 5\nn_postures = 40"), path)
    rc, _, err = run_cli("study", str(path), "--out", str(tmp_path / "o2"), "--scheduler", "serial")
    assert rc == 2 and "reference plan of 'a4' has 36 postures" in err
    assert not (tmp_path / "o2").exists()


def test_shipped_studies_parse():
    specs = sorted(STUDIES.glob("*.toml"))
    assert specs
    for p in specs:
        spec = read_spec(p)
        tasks = make_tasks(spec)
        assert len(tasks) >= 1


# -- seeds and tasks --------------------------------------------------------------------


def test_seeds_come_from_coordinates_not_order(tmp_path):
    spec = read_spec(spec_of(TINY, tmp_path / "s.toml"))
    tasks = make_tasks(spec)
    # the same task in a study whose factors are listed in another order
    other = read_spec(
        spec_of(
            TINY.replace('plan = ["thesis", "uniform"]', 'plan = ["uniform", "thesis"]'),
            tmp_path / "t.toml",
        )
    )
    by_coords = {tuple(sorted(t.coords.items())): t.seed for t in make_tasks(other)}
    for t in tasks:
        assert by_coords[tuple(sorted(t.coords.items()))] == t.seed
    assert len({t.seed for t in tasks}) == len(tasks)
    # the truth stream depends on robot and replicate only: shared by the plans of a replicate
    a, b = tasks[0], tasks[2]
    assert a.replicate == b.replicate and dict(a.factors) != dict(b.factors)
    keys = ("robot", "holdout")
    assert a.rng("truth", keys).random() == b.rng("truth", keys).random()
    assert a.rng("noise").random() != b.rng("noise").random()
    assert stream_seed(1, "x", {"a": 1, "b": 2}) == stream_seed(1, "x", {"b": 2, "a": 1})
    assert stream_seed(1, "x", {"a": 1}) != stream_seed(2, "x", {"a": 1})


def test_random_design_reproducible(tmp_path):
    text = TINY.replace("[factors]", 'design = "random"\nsamples = 5\n[factors]') + (
        "noise_um = { low = 5.0, high = 50.0, log = true }\n"
    )
    text = text.replace('design = "random"\nsamples = 5\n', "")
    text = 'design = "random"\nsamples = 5\n' + text
    a = make_tasks(read_spec(spec_of(text, tmp_path / "r.toml")))
    b = make_tasks(read_spec(spec_of(text, tmp_path / "r2.toml")))
    assert [t.coords for t in a] == [t.coords for t in b]
    noise = [dict(t.factors)["noise_um"] for t in a]
    assert all(5.0 <= v <= 50.0 for v in noise) and len(a) == 10


# -- serial, one worker, two workers: byte-identical tables ------------------------------


@pytest.fixture(scope="module")
def serial_tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("study")
    spec = read_spec(spec_of(TINY, d / "tiny.toml"))
    res = run_study(spec, d / "serial", scheduler="serial", stream=None)
    return spec, d, res


def test_serial_one_and_two_workers_byte_identical(serial_tiny):
    from distributed import Client, LocalCluster

    spec, d, res = serial_tiny
    assert res.failed == 0 and res.computed == 4
    for n in (1, 2):
        with LocalCluster(
            n_workers=n, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cl:
            if n == 1:  # a client of the caller's
                with Client(cl) as client:
                    run_study(spec, d / f"w{n}", client=client, stream=None, figures=False)
            else:  # a running scheduler by its address
                run_study(spec, d / f"w{n}", scheduler=cl.scheduler_address, stream=None)
        for name in ("results.csv", "estimates.csv", "summary.csv"):
            assert (d / f"w{n}" / name).read_bytes() == (d / "serial" / name).read_bytes(), name


def test_result_table_contents(serial_tiny):
    _spec, d, res = serial_tiny
    head = (d / "serial" / "results.csv").read_text().splitlines()[0].split(",")
    for col in (
        "task_id",
        "replicate",
        "seed",
        "plan",
        "holdout_rms_before",
        "holdout_rms_after",
        "holdout_max_after",
        "rank",
        "iterations",
        "converged",
        "error",
    ):
        assert col in head
    for o in res.outcomes.values():
        m = o.metrics
        assert m is not None and m.converged and m.rank == m.n_estimated == len(o.estimates)
        assert m.holdout_rms_after < 0.01 * m.holdout_rms_before
        # the kinematic lab is exact up to the CMA noise: the held-out error is the noise
        # floor's size (not a tight test; the covariance tests below are)
        assert 0.2 < m.holdout_rms_after / m.noise_floor < 5
    con = sqlite3.connect(d / "serial" / "study.sqlite")
    assert con.execute("SELECT count(*) FROM estimates").fetchone()[0] == sum(
        len(o.estimates) for o in res.outcomes.values()
    )
    con.close()
    assert {p.name for p in res.files} >= {
        "results.csv",
        "summary.md",
        "covariance-calibration.png",
    }


def test_resume_refuses_another_spec_and_an_existing_store(serial_tiny, tmp_path):
    spec, d, _ = serial_tiny
    with pytest.raises(CalibInputError, match="already stored here"):
        run_study(spec, d / "serial", scheduler="serial", stream=None)
    other = replace(spec, seed=spec.seed + 1)
    with pytest.raises(CalibInputError, match="the stored study differs"):
        run_study(other, d / "serial", scheduler="serial", stream=None, resume=True)
    again = run_study(
        spec, d / "serial", scheduler="serial", stream=None, resume=True, figures=False
    )
    assert again.computed == 0 and again.skipped == 4


# -- killed and resumed ----------------------------------------------------------------


def _kill_and_resume(tmp_path, scheduler_args, n_tasks_text, kill_after):
    spec = spec_of(n_tasks_text, tmp_path / "k.toml")
    out = tmp_path / "k"
    cmd = [sys.executable, "-m", "bench", "study", str(spec), "--out", str(out), *scheduler_args]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, env=env, start_new_session=True
    )
    db = out / "study.sqlite"
    done = 0
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < 300:
            if db.exists():
                with contextlib.suppress(sqlite3.Error):
                    con = sqlite3.connect(db, timeout=1)
                    done = con.execute("SELECT count(*) FROM tasks").fetchone()[0]
                    con.close()
            if done >= kill_after or proc.poll() is not None:
                break
            time.sleep(0.05)
    finally:
        # the whole process group this test started (the CLI and its Dask workers)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL, "the study ended before it was killed"
    con = sqlite3.connect(db)
    before = dict(con.execute("SELECT task_id, seed FROM tasks"))
    con.close()
    assert 0 < len(before)
    r = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    assert f"resuming: {len(before)} of" in r.stderr
    con = sqlite3.connect(db)
    rows = con.execute("SELECT task_id, run FROM tasks").fetchall()
    con.close()
    runs = dict(rows)
    # the tasks of the killed run are kept from it, the others come from the resume
    assert {t for t, r_ in runs.items() if r_ == 1} == set(before)
    total = len(make_tasks(read_spec(spec)))
    assert len(runs) == total and sum(1 for r_ in runs.values() if r_ == 2) == total - len(before)
    return out, spec


def test_killed_study_resumes_without_redoing_tasks(tmp_path):
    text = TINY.replace("replicates = 2", "replicates = 6")
    out, spec = _kill_and_resume(tmp_path, ["--scheduler", "serial"], text, kill_after=3)
    fresh = run_study(
        read_spec(spec), tmp_path / "fresh", scheduler="serial", stream=None, figures=False
    )
    assert fresh.failed == 0
    assert (out / "results.csv").read_bytes() == (tmp_path / "fresh" / "results.csv").read_bytes()


@pytest.mark.slow
def test_killed_local_cluster_study_resumes(tmp_path):
    text = TINY.replace("replicates = 2", "replicates = 15")
    out, _spec = _kill_and_resume(tmp_path, ["--workers", "2"], text, kill_after=6)
    assert (out / "covariance-calibration.png").exists()


# -- failures, progress ----------------------------------------------------------------


@pytest.mark.slow
def test_unreachable_scheduler_exit_2(tmp_path):
    path = spec_of(TINY, tmp_path / "s.toml")
    out = tmp_path / "o"
    rc, _, err = run_cli("study", str(path), "--out", str(out), "--scheduler", "tcp://127.0.0.1:9")
    assert rc == 2 and "--scheduler tcp://127.0.0.1:9: cannot connect" in err
    assert err.count("\n") == 1


def test_failed_task_is_recorded_and_reported(tmp_path):
    # one posture of three sites (9 residuals) cannot determine 19 parameters
    fixed = "holdout = 5\nn_postures = 1\nparams = '1-3,7-9,13-15,19-21,25-27,43-46'"
    text = TINY.replace("holdout = 5", fixed).replace("replicates = 2", "replicates = 1")
    path = spec_of(text, tmp_path / "f.toml")
    rc, stdout, err = run_cli(
        "study", str(path), "--out", str(tmp_path / "f"), "--scheduler", "serial"
    )
    assert rc == 1
    assert "2 failed" in stdout and "too few postures" in err
    rows = (tmp_path / "f" / "results.csv").read_text().splitlines()
    assert len(rows) == 3 and all("too few postures" in r for r in rows[1:])


def test_progress_line():
    s = io.StringIO()
    p = StudyProgress(10, 4, stream=s, interval=0.0)
    p.t0 -= 2.0  # two seconds ago
    p.update(2)
    line = s.getvalue().strip()
    assert line.startswith("study: 6/10 tasks (60 %), ")
    rate = float(line.split(", ")[1].split()[0])
    eta = float(line.split("ETA ")[1].split()[0])
    assert rate == pytest.approx(1.0, rel=0.05) and eta == pytest.approx(4 / rate, abs=0.6)


# -- the covariance: predicted standard errors against the spread over replicates ----------


def _cov_spec(tmp_path, replicates, lab):
    text = f"""name = "cov"
seed = 17
replicates = {replicates}
[fixed]
lab = "{lab}"
holdout = 5
[factors]
plan = ["thesis", "uniform"]
"""
    return read_spec(spec_of(text, tmp_path / "cov.toml"))


def test_covariance_calibration_small(tmp_path):
    """Two plans x 10 replicates: observed/predicted within each parameter's chi-square band.

    On the kinematic lab, where the rigid model is the truth's: on the MuJoCo lab the one
    A4 sags 0.1-0.25 in under gravity (docs/a4-model.md), the rigid fits' covariance is
    scaled by that model error and overstates the spread 5-10x (observed/predicted
    0.10-0.18); studies with the compliance terms are not built yet.
    """
    spec = _cov_spec(tmp_path, 10, "kinematic")
    res = run_study(spec, tmp_path / "c", scheduler="serial", stream=None, figures=False)
    cc = covariance_calibration(res.tasks, res.outcomes)
    keep = cc.dof >= 10  # parameters the base set chose in (nearly) every task
    ratio, dof = cc.ratio[keep], cc.dof[keep]
    assert len(ratio) >= 20
    alpha = 1e-3 / len(ratio)
    lo = np.sqrt(stats.chi2.ppf(alpha / 2, dof) / dof)
    hi = np.sqrt(stats.chi2.ppf(1 - alpha / 2, dof) / dof)
    assert np.all((ratio > lo) & (ratio < hi)), dict(zip(cc.parameters, cc.ratio, strict=True))
    # all parameters at once, correlations included: sum of d^T C^-1 d over the tasks
    ms = [o.metrics for o in res.outcomes.values()]
    z2, k = sum(m.z2 for m in ms), sum(m.z2_dof for m in ms)
    assert stats.chi2.ppf(5e-4, k) < z2 < stats.chi2.ppf(1 - 5e-4, k), (z2, k)


@pytest.mark.slow
@pytest.mark.parametrize(
    "lab", ["kinematic"]
)  # not "mujoco": see test_covariance_calibration_small
def test_covariance_calibration_within_20_percent(tmp_path, lab):
    """200 replicates per plan: predicted standard errors within 20 % of the observed spread."""
    spec = _cov_spec(tmp_path, 200, lab)
    res = run_study(spec, tmp_path / "c", scheduler="serial", stream=None)
    cc = covariance_calibration(res.tasks, res.outcomes)
    assert cc.assessed.sum() >= 24
    assert cc.worst() < 0.2, dict(zip(cc.parameters, 1 / cc.ratio, strict=True))
    # and the noise floor predicts the mean square held-out error of the kinematic lab
    # (at least one degree of freedom per task: 3 sqrt(2 / n) bounds the ratio's error)
    if lab == "kinematic":
        ms = [o.metrics for o in res.outcomes.values()]
        r = np.mean([m.holdout_rms_after**2 for m in ms]) / np.mean([m.noise_floor**2 for m in ms])
        assert abs(r - 1) < 3 * np.sqrt(2 / len(ms))


# -- wear ------------------------------------------------------------------------------


def test_wear_metrics_from_flags(tmp_path, monkeypatch):
    """Detection month, delay and false alarms read from the flags' months (0-based)."""
    from bench.study import wear_task
    from bench.vibration import wear
    from calib.history import ChangeFlag

    def flag(month, name):
        return ChangeFlag(
            month + 1,
            datetime(2027, 1 + month, 1, tzinfo=UTC),
            name,
            "spectrum",
            5.0,
            3.0,
            7.0,
            1e-4,
            1e-5,
            "m/N",
        )

    def fake(path, *, seed, sc):
        flags = (flag(2, "c2"), flag(4, "b2"), flag(5, "a2"))
        return wear.WearResult(flags, sc.onset, sc.baseline_months, sc.months)

    monkeypatch.setattr(wear, "run_wear_scenario", fake)
    spec = parse_spec(
        {
            "format": "calbench-study/1",
            "seed": 1,
            "kind": "wear",
            "fixed": {"months": 6, "onset": 3, "baseline": 1},
        }
    )
    m = wear_task.run_wear_task(make_tasks(spec)[0])
    assert (m.detected, m.detection_month, m.detection_delay) == (True, 4, 1)
    assert (m.healthy_tested, m.false_alarms, m.thrust_flags) == (2, 1, 1)


def test_dask_config_leaves_distributed_defaults_for_the_next_study():
    """Found in the slow suite: a second study in one process failed in LocalCluster."""
    code = (
        "import dask\n"
        "from bench.study.runner import dask_config\n"
        "with dask_config():\n"
        "    assert dask.config.get('distributed.worker.profile.enabled') is False\n"
        "print(dask.config.get('distributed.comm.require-encryption'))\n"
        "print(dask.config.get('distributed.worker.profile.enabled'))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr
    # distributed's defaults survive the context, and its settings are undone
    assert out.stdout.split() == ["None", "True"]


@pytest.mark.slow
def test_wear_study_runs(tmp_path):
    # the healthy robot loses nothing: with the default damping loss (0.2 a month) the one A4's
    # bearing damping wear alone is flagged (a2 at 3.5 Hz in month 3 at this seed), rightly
    text = """name = "wear"
kind = "wear"
seed = 2
replicates = 1
[fixed]
months = 5
onset = 3
baseline = 2
damping_loss = 0.0
[factors]
stiffness_loss = [0.0, 0.3]
"""
    spec = read_spec(spec_of(text, tmp_path / "w.toml"))
    res = run_study(spec, tmp_path / "w", scheduler="serial", stream=None)
    assert res.failed == 0
    healthy, worn = (res.outcomes[t.task_id].metrics for t in res.tasks)
    assert not healthy.detected and healthy.false_alarms == 0
    assert worn.detected and worn.detection_delay >= 0
    assert (tmp_path / "w" / "wear.png").exists()


# -- the README's numbers come from the shipped study's committed results -----------------

SHIPPED = ROOT / "docs" / "study" / "plans"


def _readme_study_lines() -> list[str]:
    """The README sentences of the shipped study, computed from its committed results."""
    import csv
    import json

    rows = list(csv.DictReader((SHIPPED / "results.csv").open()))

    def med(key, **f):
        v = [float(r[key]) for r in rows if all(r[k] == str(x) for k, x in f.items())]
        return float(np.median(v)) * 1e6

    def cell(n):
        parts = []
        for p in ("thesis", "uniform", "optimal"):
            a = med("holdout_rms_after", plan=p, n_postures=n, noise_um=25.4)
            f = med("noise_floor", plan=p, n_postures=n, noise_um=25.4)
            parts.append(f"{p} {a:.1f} um (floor {f:.1f})")
        return ", ".join(parts)

    cov = list(csv.DictReader((SHIPPED / "covariance.csv").open()))
    assessed = [c for c in cov if c["assessed"] == "true"]
    worst = max(abs(float(c["predicted_over_observed"]) - 1) for c in assessed)
    dofs = [int(c["dof"]) for c in assessed]
    cells = [(n, s) for n in (12, 18, 24, 36) for s in (12.7, 25.4, 50.8)]
    best = sum(
        min(
            ("thesis", "uniform", "optimal"),
            key=lambda p: med("holdout_rms_after", plan=p, n_postures=n, noise_um=s),
        )
        == "optimal"
        for n, s in cells
    )
    wall = json.loads((SHIPPED / "study.json").read_text())["runs"][0]["wall_s"]
    return [
        f"counts x 3 noise levels x 10 replicates = {len(rows)} tasks) took {wall:.0f} s on the",
        f"- the nominal model misses the held-out points by {med('holdout_rms_before'):.0f} um "
        "RMS (median);",
        f"- with the thesis' CMA (25.4 um per axis), at 12 postures: {cell(12)};",
        f"- at 36 postures: {cell(36)};",
        f"- covariance: the predicted standard errors of the {len(assessed)} parameters "
        f"estimated in (nearly) every task are within {100 * worst:.0f} % of the observed "
        f"spread over replicates (pooled over the 36 cells, {min(dofs)} to {max(dofs)} "
        "degrees of freedom each).",
        f"held-out error in {best} of the {len(cells)} (postures, noise) cells.",
    ]


def test_readme_study_numbers_match_the_shipped_results():
    text = (ROOT / "README.md").read_text()
    flat = " ".join(text.split())
    for line in _readme_study_lines():
        assert " ".join(line.split()) in flat, line


@pytest.mark.slow
def test_shipped_study_reproduces_its_committed_results(tmp_path):
    """The shipped study rerun on the embedded cluster: byte-identical to docs/study/plans."""
    spec = read_spec(STUDIES / "plans.toml")
    run_study(spec, tmp_path / "p", workers=2, stream=None)
    for name in ("results.csv", "covariance.csv"):
        assert (tmp_path / "p" / name).read_bytes() == (SHIPPED / name).read_bytes(), name


# -- any robot: a model file and its joint travel ------------------------------------------


def test_robot_from_model_file(tmp_path):
    """A robot given as a model TOML (here the A4 written out, in mm and rad) runs like the A4."""
    from bench.robot.a4 import A4_JOINT_LIMITS, a4_nominal
    from calib.io import write_model
    from calib.units import DEG, INCH

    write_model(a4_nominal(length_unit="mm", angle_unit="rad"), tmp_path / "arm.toml")
    lim = A4_JOINT_LIMITS * np.array([DEG, DEG, INCH / 1e-3, DEG])[:, None]
    limits = "[" + ", ".join(f"[{float(lo)!r}, {float(hi)!r}]" for lo, hi in lim) + "]"
    text = f"""name = "arm"
seed = 4
replicates = 2
[robots.arm]
model = "arm.toml"
limits = {limits}
[fixed]
robot = "arm"
lab = "kinematic"
plan = "uniform"
holdout = 5
[factors]
markers = [1, 3]
"""
    spec = read_spec(spec_of(text, tmp_path / "arm-study.toml"))
    res = run_study(spec, tmp_path / "o", scheduler="serial", stream=None, figures=False)
    assert res.failed == 0
    for t in res.tasks:
        m = res.outcomes[t.task_id].metrics
        assert m.converged and m.holdout_rms_after < 0.01 * m.holdout_rms_before
    # the thesis plan needs a reference plan, which this robot does not have
    bad = spec_of(text.replace('plan = "uniform"', 'plan = "thesis"'), tmp_path / "bad.toml")
    with pytest.raises(CalibInputError, match="has no reference plan"):
        run_study(read_spec(bad), tmp_path / "b", scheduler="serial", stream=None)
    assert not (tmp_path / "b").exists()
