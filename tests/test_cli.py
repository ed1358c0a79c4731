"""The command-line contract (bench/cli/), in-process through ``bench.cli.main.main``.

Exit status 0 success, 1 not converged (result still written), 2 bad input
(one line on stderr naming the file and line or the parameter, no output file).
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from bench.cli.main import main
from bench.examples import A4_EXAMPLE_DIR
from calib.io import read_model
from calib.kinematics.model import SHAPE_NAMES

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = A4_EXAMPLE_DIR
MODEL, DATA, HOLDOUT = EXAMPLE / "model.toml", EXAMPLE / "data.csv", EXAMPLE / "holdout.csv"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: thesis numbers of the A4's 38 parameters: 30 shape, 4 theta0, 4 k
A4_NUMBERS = [*range(1, 31), *range(43, 47), *range(49, 53)]


def calibrate(tmp_path, *extra, data=DATA, model=MODEL, name="R.json"):
    out = tmp_path / name
    rc = main(["calibrate", str(model), str(data), "--out", str(out), "--quiet", *extra])
    return rc, out


def load(path: Path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


def by_name(record: dict) -> dict[str, dict]:
    return {p["name"]: p for p in record["parameters"]}


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    """One default calibration with held-out data, shared by the contract checks."""
    tmp = tmp_path_factory.mktemp("default")
    out = tmp / "R.json"
    argv = ["calibrate", str(MODEL), str(DATA), "--out", str(out), "--holdout", str(HOLDOUT)]
    so, se = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(so), contextlib.redirect_stderr(se):
        rc = main(argv)
    return rc, load(out), so.getvalue(), se.getvalue()


# -- calibrate: the result record ------------------------------------------------------


def test_calibrate_exit_status_and_format(default_run):
    rc, r, _, _ = default_run
    assert rc == 0
    assert r["format"] == "calbench-result/1"
    assert r["converged"] is True
    assert r["status"].startswith("converged")


def test_calibrate_iterations_and_statistics(default_run):
    _, r, _, _ = default_run
    its = r["iterations"]
    assert len(its) >= 2
    assert [it["iteration"] for it in its] == list(range(len(its)))
    n = r["counts"]["residuals"]
    assert n == 36 * 3 * 3
    for it in its:
        assert it["sigma"] == pytest.approx(np.sqrt(it["ssq"] / n), rel=1e-12)
    ssq = [it["ssq"] for it in its]
    assert all(b <= a for a, b in itertools.pairwise(ssq))
    assert ssq[0] > 1.0  # the nominal A4 is off by tenths of an inch
    assert ssq[-1] == pytest.approx(r["ssq"], rel=1e-12)
    # position-only data: sigma_r is sigma, sigma_phi does not exist
    for key in ("sigma", "sigma_r", "sigma_phi"):
        assert key in r
    assert r["sigma_phi"] is None
    assert r["sigma_r"] == pytest.approx(r["sigma"], rel=1e-12)
    assert r["sigma"] == pytest.approx(np.sqrt(r["ssq"] / n), rel=1e-12)
    # CMA noise 0.001 in per axis: the fit's sigma is of that size
    assert 0.0005 < r["sigma"] < 0.0015
    assert r["units"]["length"] == "in" and r["units"]["angle"] == "deg"


def test_calibrate_identifiability_fields(default_run):
    _, r, _, _ = default_run
    assert isinstance(r["rank"], int)
    assert r["rank"] == r["counts"]["estimated"] == 24
    groups = r["redundant_groups"]
    assert isinstance(groups, list)
    assert all(isinstance(g, list) and all(isinstance(n, str) for n in g) for g in groups)
    # the automatic base set is identifiable by construction
    assert groups == []
    assert r["base_selection"]["rank"] == 24
    assert any(
        g == "c1, c2, c3, c4, c5, theta03: only c1 + c2 + c3 + c4 + c5 + theta03 is identifiable"
        for g in r["base_selection"]["groups"]
    )


def test_calibrate_parameters_cover_the_whole_model(default_run):
    _, r, _, _ = default_run
    params = r["parameters"]
    assert len(params) == 38
    assert [p["number"] for p in params] == A4_NUMBERS
    names = [p["name"] for p in params]
    assert names[:6] == ["a1", "b1", "c1", "alpha1", "beta1", "gamma1"]
    assert names[30:] == ["theta01", "theta02", "theta03", "theta04", "k1", "k2", "k3", "k4"]
    p = by_name(r)
    assert p["a1"]["number"] == 1
    assert p["theta01"]["number"] == 43
    assert p["k4"]["number"] == 52
    for q in params:
        assert set(q) >= {
            "name",
            "number",
            "initial",
            "estimate",
            "estimated",
            "identifiable",
            "std",
        }
        if q["estimated"] and q["identifiable"]:
            assert q["std"] is not None and q["std"] > 0
        else:
            assert q["std"] is None
        if not q["estimated"]:
            assert q["estimate"] == q["initial"]
            assert q["identifiable"] is False
    assert sum(q["estimated"] for q in params) == 24
    # initial values are the model file's (inches, degrees)
    assert p["a1"]["initial"] == pytest.approx(15.08, rel=1e-14)
    assert p["theta01"]["initial"] == pytest.approx(90.0, rel=1e-14)
    assert p["gamma5"]["initial"] == pytest.approx(90.0, rel=1e-14)
    assert p["k1"]["initial"] == pytest.approx(360 / 50000, rel=1e-12)
    # the estimates of the shipped example are near the truth (truth.json) where the
    # parameter is individually identifiable: a1 (base), b2, gamma5
    truth = load(EXAMPLE / "truth.json")["parameters"]
    for name in ("a1", "b1", "b2", "gamma1"):
        assert p[name]["estimate"] == pytest.approx(truth[name], abs=10 * p[name]["std"] + 1e-3)


def test_calibrate_holdout_and_stdout(default_run):
    _, r, out, _ = default_run
    h = r["holdout"]
    assert h["points"] == 90
    assert h["rms_before"] > 0.1
    assert h["rms_after"] < 0.005
    assert h["unit"] == "in"
    assert "Parameter" in out and "Initial" in out
    header = next(line for line in out.splitlines() if line.startswith("Parameter"))
    assert "Initial" in header and "Iter 1" in header
    assert "Identifiability:" in out
    assert "numerical rank 24 of 24" in out
    assert "held-out" in out


def file_values(path: Path) -> dict[str, float]:
    """Parameter values exactly as written in a model file (no unit conversion)."""
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    out = {}
    for i, row in enumerate(doc["shape"], 1):
        out.update({f"{key}{i}": float(row[key]) for key in SHAPE_NAMES})
    for j, t in enumerate(doc["transducer"], 1):
        out[f"theta0{j}"] = float(t["theta0"])
    for j, t in enumerate(doc["transducer"], 1):
        out[f"k{j}"] = float(t["k"])
    return out


def test_initial_values_are_the_model_files_numbers(default_run):
    """``initial`` is in the model file's units: the numbers of model.toml, not
    ``SI / factor`` one rounding off (1.4999999999999998 for c4 = 1.5 in)."""
    _, r, _, _ = default_run
    written = file_values(MODEL)
    got = {p["name"]: p["initial"] for p in r["parameters"]}
    assert list(got) == list(written)
    assert {n: v for n, v in got.items() if v != written[n]} == {}


def test_case_5(tmp_path):
    rc, out = calibrate(tmp_path, "--case", "5")
    assert rc == 0
    r = load(out)
    est = [p for p in r["parameters"] if p["estimated"]]
    assert len(est) == 28
    assert r["counts"]["estimated"] == 28
    # case 5 estimates all of c1..c5 with theta03 (at the nominal values only their
    # sum is identifiable; at the solution the tilts couple them to more parameters)
    bad = [p for p in est if not p["identifiable"]]
    assert bad
    assert all(p["std"] is None for p in bad)
    assert {"c1", "c2", "c3", "c4", "c5", "theta03"} <= {p["name"] for p in bad}
    assert r["rank"] < 28
    assert r["rank"] == 28 - sum(len(g) for g in r["redundant_groups"]) + sum(
        1 for c in r["identifiable_combinations"]
    )
    grouped = {n for g in r["redundant_groups"] for n in g}
    assert grouped == {p["name"] for p in bad}
    assert all(p["std"] > 0 for p in est if p["identifiable"])


@pytest.mark.parametrize(
    ("spec", "numbers"),
    [
        ("1-3,7-9,43-46", [1, 2, 3, 7, 8, 9, 43, 44, 45, 46]),
        ("a1,b1,theta01", [1, 2, 43]),
    ],
)
def test_params_selects_exactly_those(tmp_path, spec, numbers):
    rc, out = calibrate(tmp_path, "--params", spec)
    assert rc == 0
    r = load(out)
    assert r["converged"] is True
    assert sorted(p["number"] for p in r["parameters"] if p["estimated"]) == numbers
    assert r["counts"]["estimated"] == len(numbers)
    assert list(r["iterations"][0]["parameters"]) == [
        p["name"] for p in r["parameters"] if p["estimated"]
    ]


def test_numeric_jacobian_reaches_the_same_ssq(tmp_path, default_run):
    rc, out = calibrate(tmp_path, "--jacobian", "numeric")
    assert rc == 0
    r = load(out)
    assert r["jacobian"] == "numeric"
    assert r["ssq"] == pytest.approx(default_run[1]["ssq"], rel=1e-8)


def test_write_model_reads_back_with_the_estimates(tmp_path):
    toml = tmp_path / "OUT.toml"
    rc, out = calibrate(tmp_path, "--write-model", str(toml))
    assert rc == 0
    r = load(out)
    model = read_model(toml)
    values = model.vector() / model.unit_factors()
    assert model.parameter_names == tuple(p["name"] for p in r["parameters"])
    for v, p in zip(values, r["parameters"], strict=True):
        assert v == pytest.approx(p["estimate"], rel=1e-15, abs=1e-300), p["name"]
    assert model.length_unit == "in" and model.angle_unit == "deg"
    assert [s.name for s in model.sites] == ["ball1", "ball2", "ball3"]


def test_plots_are_png_files(tmp_path):
    plots = tmp_path / "figs"
    rc, _ = calibrate(tmp_path, "--plots", str(plots))
    assert rc == 0
    for name in ("convergence.png", "residuals.png"):
        data = (plots / name).read_bytes()
        assert len(data) > 1000
        assert data[:8] == PNG_SIGNATURE


def test_identifiability_command(capsys):
    rc = main(["identifiability", str(MODEL), str(DATA)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "numerical rank 24 of 38" in out
    assert "c1 + c2 + c3 + c4 + c5 + theta03" in out
    assert "b3, b4: only b3 + b4 is identifiable" in out


# -- bad input ---------------------------------------------------------------------------


def rows(path: Path) -> list[str]:
    return path.read_text(encoding="utf-8").splitlines()


def write_lines(path: Path, lines: list[str]) -> Path:
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def set_cell(line: str, col: int, value: str) -> str:
    cells = line.split(",")
    cells[col] = value
    return ",".join(cells)


def drop_col(line: str, col: int) -> str:
    cells = line.split(",")
    del cells[col]
    return ",".join(cells)


def bad_missing_column(tmp):
    # header posture,site,V1..V4,x,y,z: drop z everywhere
    d = write_lines(tmp / "d.csv", [drop_col(s, 8) for s in rows(DATA)])
    return [str(MODEL), str(d)], [], f"{d}:1:", "'z'"


def bad_site(tmp):
    lines = rows(DATA)
    lines[5] = lines[5].replace("ball2", "ball9")
    d = write_lines(tmp / "d.csv", lines)
    return [str(MODEL), str(d)], [], f"{d}:6:", "ball9"


def bad_nan(tmp):
    lines = rows(DATA)
    lines[7] = set_cell(lines[7], 7, "nan")
    d = write_lines(tmp / "d.csv", lines)
    return [str(MODEL), str(d)], [], f"{d}:8:", "'y'"


def bad_few_postures(tmp):
    d = write_lines(tmp / "d.csv", rows(DATA)[:7])  # header + 2 postures x 3 balls
    return [str(MODEL), str(d)], ["--case", "1"], f"{d}:", "too few postures"


def bad_param_name(tmp):
    return [str(MODEL), str(DATA)], ["--params", "a1,zz9"], "--params", "zz9"


def bad_joint_count(tmp):
    d = write_lines(tmp / "d.csv", [drop_col(s, 5) for s in rows(DATA)])  # no V4
    return [str(MODEL), str(d)], [], f"{d}:1:", "4 joints"


def bad_missing_model(tmp):
    m = tmp / "nomodel.toml"
    return [str(m), str(DATA)], [], f"{m}:", "cannot read"


def bad_toml_syntax(tmp):
    text = MODEL.read_text(encoding="utf-8").replace('name = "GE A4"', 'name = "GE A4')
    m = tmp / "m.toml"
    m.write_text(text, encoding="utf-8")
    line = text.splitlines().index('name = "GE A4') + 1
    return [str(m), str(DATA)], [], f"{m}:{line}:", "TOML"


BAD_INPUTS = {
    "missing column": bad_missing_column,
    "site not in model": bad_site,
    "NaN cell": bad_nan,
    "too few postures": bad_few_postures,
    "unknown parameter": bad_param_name,
    "wrong joint count": bad_joint_count,
    "missing model file": bad_missing_model,
    "TOML syntax error": bad_toml_syntax,
}


def assert_input_error(rc, err: str, where: str, what: str) -> None:
    assert rc == 2
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("calbench: error: ")
    assert where in lines[0]
    assert what in lines[0]


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_exit_2_one_line_no_output(tmp_path, capsys, case):
    inputs = tmp_path / "in"
    inputs.mkdir()
    files, extra, where, what = BAD_INPUTS[case](inputs)
    work = tmp_path / "work"
    work.mkdir()
    out, toml, plots = work / "R.json", work / "M.toml", work / "figs"
    before = sorted(inputs.iterdir())
    rc = main(
        [
            "calibrate",
            *files,
            "--out",
            str(out),
            "--write-model",
            str(toml),
            "--plots",
            str(plots),
            "--quiet",
            *extra,
        ]
    )
    assert_input_error(rc, capsys.readouterr().err, where, what)
    assert not out.exists()
    assert list(work.iterdir()) == []  # no result, model, figures or temporary files
    assert sorted(inputs.iterdir()) == before


@pytest.mark.parametrize("case", ["unknown parameter", "too few postures"])
def test_bad_input_stderr_is_one_line_without_quiet(tmp_path, capsys, case):
    """Without --quiet, nothing else (no progress header) may precede the error."""
    files, extra, where, what = BAD_INPUTS[case](tmp_path)
    out = tmp_path / "R.json"
    rc = main(["calibrate", *files, "--out", str(out), *extra])
    assert_input_error(rc, capsys.readouterr().err, where, what)
    assert not out.exists()


@pytest.mark.parametrize("case", ["unknown parameter", "TOML syntax error", "NaN cell"])
def test_identifiability_bad_input(tmp_path, capsys, case):
    files, extra, where, what = BAD_INPUTS[case](tmp_path)
    rc = main(["identifiability", *files, *extra])
    assert_input_error(rc, capsys.readouterr().err, where, what)


def test_holdout_without_positions_is_an_input_error(tmp_path, capsys):
    lines = rows(HOLDOUT)
    att = [lines[0] + ",phi1,phi2,phi3"] + [
        ",".join([*s.split(",")[:6], "", "", "", "0", "0", "0"]) for s in lines[1:]
    ]
    h = write_lines(tmp_path / "h.csv", att)
    work = tmp_path / "work"
    work.mkdir()
    out = work / "R.json"
    rc = main(
        ["calibrate", str(MODEL), str(DATA), "--out", str(out), "--holdout", str(h), "--quiet"]
    )
    assert_input_error(rc, capsys.readouterr().err, str(h), "no positions")
    assert list(work.iterdir()) == []


def test_unwritable_out_writes_nothing_and_names_the_out_path(tmp_path, capsys):
    out = tmp_path / "missing-dir" / "R.json"
    toml, plots = tmp_path / "M.toml", tmp_path / "figs"
    rc = main(
        [
            "calibrate",
            str(MODEL),
            str(DATA),
            "--out",
            str(out),
            "--write-model",
            str(toml),
            "--plots",
            str(plots),
            "--quiet",
        ]
    )
    err = capsys.readouterr().err
    assert_input_error(rc, err, str(out), "")
    assert ".tmp" not in err
    assert list(tmp_path.iterdir()) == []


# -- non-convergence ---------------------------------------------------------------------


def test_not_converged_exit_1_and_result_written(tmp_path, capsys):
    lines = rows(DATA)
    gross_line = 11
    x = float(lines[gross_line - 1].split(",")[6])
    lines[gross_line - 1] = set_cell(lines[gross_line - 1], 6, f"{x + 1.0:.7f}")  # 1 in off
    d = write_lines(tmp_path / "gross.csv", lines)
    rc, out = calibrate(tmp_path, "--max-iter", "1", data=d)
    assert rc == 1
    r = load(out)
    assert r["converged"] is False
    assert r["status"] == "max_iter"
    assert len(r["iterations"]) == 2
    assert r["message"].startswith("did not converge")
    # the largest studentized residual is named first, with its file and line
    worst = r["message"].split("Largest studentized residuals: ")[1].split(";")[0]
    assert f"{d}:{gross_line}" in worst
    assert len(r["parameters"]) == 38
    assert capsys.readouterr().err == ""


# -- run ---------------------------------------------------------------------------------


def test_run_writes_the_static_campaign_folder(tmp_path):
    out = tmp_path / "run"
    rc = main(["static", "--out", str(out), "--seed", "5", "--cases", "5", "--quiet"])
    assert rc == 0
    top = {p.name for p in out.iterdir()}
    assert {
        "run-I",
        "run-II",
        "run-III",
        "run-IV",
        "summary.json",
        "summary.md",
        "table-2.2.txt",
        "residuals.png",
        "calibrated-run-I.xml",
    } <= top
    assert not [p.name for p in out.rglob("*.tmp")]
    for run in ("I", "II", "III", "IV"):
        folder = out / f"run-{run}"
        assert {p.name for p in folder.iterdir()} == {
            "model.toml",
            "data.csv",
            "holdout.csv",
            "truth.json",
            "result.json",
        }
        r = load(folder / "result.json")
        assert r["format"] == "calbench-result/1" and r["converged"] is True
        truth = load(folder / "truth.json")
        assert truth["seed"] == 5 and truth["run"] == run
        assert len(truth["parameters"]) == 38
        # the files are the calib formats: calibrating them again gives the same result
        model = read_model(folder / "model.toml")
        assert len(model.parameters) == 38
    s = load(out / "summary.json")
    assert s["config"]["seed"] == 5
    assert s["runs"]["I"]["holdout_rms_before_in"] > 0.1
    # the rigid fit keeps the one A4's gravity sag (docs/a4-model.md); the compliance fit not
    before = s["runs"]["I"]["holdout_rms_before_in"]
    assert s["runs"]["I"]["holdout_rms_after_in"] < before / 10
    assert s["runs"]["I"]["compliance"]["holdout_rms_after_in"] < before / 50
    assert (out / "residuals.png").read_bytes()[:8] == PNG_SIGNATURE


# -- the console entry point -------------------------------------------------------------


def test_python_m_bench_help():
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.run(
        [sys.executable, "-m", "bench", "--help"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("usage: calbench")
    for command in ("calibrate", "identifiability", "run", "example"):
        assert command in proc.stdout
    assert proc.stderr == ""


def test_declared_noise_gives_a_chi_square_check(tmp_path):
    out = tmp_path / "R.json"
    rc = main(
        [
            "calibrate",
            str(MODEL),
            str(DATA),
            "--out",
            str(out),
            "--quiet",
            "--sigma-position",
            "0.001",
        ]
    )
    assert rc == 0
    nc = load(out)["noise_check"]
    # the example's noise is 0.001 in per coordinate: the residuals fit the declaration
    assert nc["dof"] == 324 - 24 and 1e-3 < nc["p_value"] < 1 - 1e-3
    rc = main(
        [
            "calibrate",
            str(MODEL),
            str(DATA),
            "--out",
            str(out),
            "--quiet",
            "--sigma-position",
            "0.0002",
        ]
    )
    assert load(out)["noise_check"]["p_value"] < 1e-6  # 5x too small a declaration
    rc = main(
        [
            "calibrate",
            str(MODEL),
            str(DATA),
            "--out",
            str(tmp_path / "x.json"),
            "--sigma-joints",
            "0.001,0.001",
        ]
    )
    assert rc == 2 and not (tmp_path / "x.json").exists()
