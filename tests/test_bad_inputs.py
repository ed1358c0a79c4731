"""The bad-input table (issue 15): every case exit 2, one line, nothing changed, nothing left.

Each case builds its inputs in ``in/`` and names its outputs in ``work/``; the
command runs in-process (``bench.cli.main.main``) and must

- return 2 with exactly one line ``calbench: error: ...`` on stderr that names
  the file and line, or the option, and says what was expected (no traceback);
- leave every input byte-identical with its modification time unchanged;
- leave no output at all: ``work/`` holds what it held before (no result, model,
  figures, temporary file or empty folder).

A few cases run as true subprocesses too (``python -m bench``).
"""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from bench.cli.main import main
from bench.examples import A4_EXAMPLE_DIR, ROBOTS_DIR

EXAMPLE = A4_EXAMPLE_DIR


@dataclass
class Setup:
    inp: Path
    work: Path

    @property
    def model(self) -> str:
        return str(self.inp / "model.toml")

    @property
    def data(self) -> str:
        return str(self.inp / "data.csv")

    @property
    def holdout(self) -> str:
        return str(self.inp / "holdout.csv")

    def out(self, name: str = "R.json") -> str:
        return str(self.work / name)

    def variant(self, name: str, source: str, edit: Callable[[list[str]], None]) -> str:
        lines = (EXAMPLE / source).read_text(encoding="utf-8").splitlines()
        edit(lines)
        p = self.inp / name
        p.write_text("\n".join(lines) + "\n", encoding="utf-8")
        return str(p)


def line_of(lines: list[str], start: str) -> int:
    return next(i for i, s in enumerate(lines) if s.startswith(start))


def set_cell(lines: list[str], row: int, column: str, value: str) -> None:
    col = lines[0].split(",").index(column)
    cells = lines[row].split(",")
    cells[col] = value
    lines[row] = ",".join(cells)


def calibrate(s: Setup, *extra: str, model=None, data=None) -> list[str]:
    return ["calibrate", model or s.model, data or s.data, "--out", s.out(), "--quiet", *extra]


def full_outputs(s: Setup, *extra: str, **kw) -> list[str]:
    """calibrate with every output: result, model and figures (none may be left)."""
    return calibrate(s, "--write-model", s.out("M.toml"), "--plots", s.out("figs"), *extra, **kw)


# -- the table: name -> (argv builder, fragments the one line must contain) ---------------


def _big_x(s: Setup):
    d = s.variant("bigx.csv", "data.csv", lambda ls: set_cell(ls, 5, "x", "1e300"))
    return full_outputs(s, data=d), [f"{d}:6:", "'x'", "implausible length", "in"]


def _big_a(s: Setup):
    def edit(ls):
        ls[line_of(ls, "a = ")] = "a = 1e300"

    m = s.variant("bigA.toml", "model.toml", edit)
    no = line_of(Path(m).read_text().splitlines(), "a = ") + 1
    return full_outputs(s, model=m), [f"{m}:{no}:", "[[shape]] table 1, a", "implausible"]


def _small_k(s: Setup):
    def edit(ls):
        ls[line_of(ls, "k = ")] = "k = 1e-300"

    m = s.variant("smallk.toml", "model.toml", edit)
    no = line_of(Path(m).read_text().splitlines(), "k = ") + 1
    return full_outputs(s, model=m), [f"{m}:{no}:", "[[transducer]] table 1, k", "slope"]


def _big_theta0(s: Setup):
    def edit(ls):
        ls[line_of(ls, "theta0 = ")] = "theta0 = 1e300"

    m = s.variant("t0.toml", "model.toml", edit)
    return full_outputs(s, model=m), [f"{m}:", "theta0", "implausible angle"]


def _csv_weight(s: Setup):
    def edit(ls):
        ls[0] += ",weight"
        for i in range(1, len(ls)):
            ls[i] += ",1"
        set_cell(ls, 4, "weight", "1e300")

    d = s.variant("w.csv", "data.csv", edit)
    return full_outputs(s, data=d), [f"{d}:5:", "'weight'", "1e-06 .. 1e+06"]


def _swapped_header(s: Setup):
    def edit(ls):
        ls[0] = ls[0].replace("V1,V2", "V2,V1")

    d = s.variant("swap.csv", "data.csv", edit)
    return full_outputs(s, data=d), [f"{d}:1:", "joint order V1, V2, V3, V4", "found V2, V1"]


def _huge_reading(s: Setup):
    def edit(ls):
        for i in (1, 2, 3):  # the three balls of the first posture
            set_cell(ls, i, "V2", "1e17")

    d = s.variant("v.csv", "data.csv", edit)
    return full_outputs(s, data=d), [f"{d}:2:", "'V2'", "implausible reading"]


def _joint_turns(s: Setup):
    def edit(ls):
        for i in (1, 2, 3):
            set_cell(ls, i, "V1", "1e12")  # 0.0072 deg/count: 2e7 turns

    d = s.variant("q.csv", "data.csv", edit)
    return full_outputs(s, data=d), [f"{d}:2:", "'V1'", "100 turns"]


def _option(option: str, value: str, what: str):
    def build(s: Setup):
        return full_outputs(s, option, value), [f"argument {option}", what, repr(value)]

    return build


def _identifiability(*extra: str, what: str):
    def build(s: Setup):
        return ["identifiability", s.model, s.data, *extra], [what]

    return build


def _same_as_input(option: str, which: str):
    def build(s: Setup):
        target = {"model": s.model, "data": s.data, "holdout": s.holdout}[which]
        argv = ["calibrate", s.model, s.data, "--holdout", s.holdout, "--quiet"]
        argv += ["--out", target if option == "--out" else s.out()]
        if option != "--out":
            argv += [option, target]
        return argv, [option, "refusing to overwrite an input", Path(target).name]

    return build


def _hard_link(s: Setup):
    link = s.inp / "hard.csv"
    os.link(s.data, link)
    return [*calibrate(s)[:4], str(link), "--quiet"], ["--out", "hard.csv", "the input DATA"]


def _symlink(s: Setup):
    link = s.inp / "sym.toml"
    link.symlink_to(s.inp / "model.toml")
    argv = full_outputs(s)
    argv[argv.index("--write-model") + 1] = str(link)
    return argv, ["--write-model", "sym.toml", "the input MODEL"]


def _out_is_write_model(s: Setup):
    argv = calibrate(s, "--write-model", s.out())
    return argv, ["--write-model", "the same file as --out"]


def _out_in_missing_folder(s: Setup):
    out = str(s.work / "missing" / "R.json")
    argv = ["calibrate", s.model, s.data, "--out", out, "--write-model", s.out("M.toml")]
    return [*argv, "--plots", s.out("figs")], ["--out", "missing", "does not exist"]


def _write_model_in_missing_folder(s: Setup):
    argv = full_outputs(s)
    argv[argv.index("--write-model") + 1] = str(s.work / "nope" / "M.toml")
    return argv, ["--write-model", "nope", "does not exist"]


def _out_is_folder(s: Setup):
    argv = full_outputs(s)
    argv[argv.index("--out") + 1] = str(s.inp)
    return argv, ["--out", "is a folder; expected a file name"]


def _plots_is_file(s: Setup):
    argv = full_outputs(s)
    argv[argv.index("--plots") + 1] = s.holdout
    return argv, ["--plots", "is a file; expected a folder"]


def _empty(option: str):
    def build(s: Setup):
        argv = full_outputs(s)
        if option in argv:
            argv[argv.index(option) + 1] = ""
        else:
            argv += [option, ""]
        return argv, [f"argument {option}", "got ''"]

    return build


def _static(*extra: str, what: list[str]):
    def build(s: Setup):
        return ["static", "--out", s.out("st"), "--quiet", *extra], what

    return build


def _lab(command: str, *extra: str, what: list[str]):
    def build(s: Setup):
        out = {"example": "ex", "modal": "modal.json", "wear": "wear.sqlite", "run": "run"}
        out["vibration"] = "vib"
        return [command, "--out", s.out(out[command]), *extra], what

    return build


def _folder_is_file(command: str):
    def build(s: Setup):
        return [command, "--out", s.data], ["--out", "is a file; expected a folder"]

    return build


SEED = ["argument --seed", "expected an integer >= 0", "'-1'"]

CASES: dict[str, Callable[[Setup], tuple[list[str], list[str]]]] = {
    # item 1: never overwrite an input, nothing left behind
    "--out is the data": _same_as_input("--out", "data"),
    "--out is the model": _same_as_input("--out", "model"),
    "--out is the holdout": _same_as_input("--out", "holdout"),
    "--write-model is the model": _same_as_input("--write-model", "model"),
    "--write-model is the data": _same_as_input("--write-model", "data"),
    "--write-urdf is the data": _same_as_input("--write-urdf", "data"),
    "--write-mjcf is the model": _same_as_input("--write-mjcf", "model"),
    "import --out is the robot file": lambda s: (
        ["import", s.model, "--out", s.model],
        ["--out", "refusing to overwrite an input", "the input ROBOT"],
    ),
    "--out is a hard link to the data": _hard_link,
    "--write-model is a symlink to the model": _symlink,
    "--write-model is --out": _out_is_write_model,
    "--out in a missing folder": _out_in_missing_folder,
    "--write-model in a missing folder": _write_model_in_missing_folder,
    "--out is a folder": _out_is_folder,
    "--plots is a file": _plots_is_file,
    "--out ''": _empty("--out"),
    "--write-model ''": _empty("--write-model"),
    "--plots ''": _empty("--plots"),
    "--holdout ''": _empty("--holdout"),
    "static --out a file": _folder_is_file("static"),
    "example --out a file": _folder_is_file("example"),
    "static --out ''": _static("--out", "", what=["argument --out", "got ''"]),
    # item 2: finite but absurd values, bad options: no traceback
    "data x = 1e300": _big_x,
    "model a = 1e300": _big_a,
    "model theta0 = 1e300": _big_theta0,
    "reading 1e17": _huge_reading,
    "joint beyond 100 turns": _joint_turns,
    "--rank-rtol -1": _option("--rank-rtol", "-1", "> 0 and < 1"),
    "--rank-rtol 0": _option("--rank-rtol", "0", "> 0 and < 1"),
    "static --seed -1": _static("--seed", "-1", what=SEED),
    "example --seed -1": _lab("example", "--seed", "-1", what=SEED),
    "lab --seed -1": lambda s: (
        [
            *("lab", str(ROBOTS_DIR / "ur5e.urdf"), "--tip", "flange", "--site", "m=0,0,0.1"),
            *("--out", s.out("lab"), "--seed", "-1"),
        ],
        SEED,
    ),
    "modal --seed -1": _lab("modal", "--seed", "-1", what=SEED),
    "wear --seed -1": _lab("wear", "--seed", "-1", what=SEED),
    "run --seed -1": _lab("run", "--seed", "-1", what=SEED),
    "vibration --seed -1": _lab("vibration", "--seed", "-1", what=SEED),
    "vibration --out a file": _folder_is_file("vibration"),
    "run --out a file": _folder_is_file("run"),
    "modal --out a folder": lambda s: (
        ["modal", "--out", str(s.inp)],
        ["--out", "is a folder; expected a file name"],
    ),
    **{
        f"static --cma-noise-in {v}": _static(
            "--cma-noise-in", v, what=["argument --cma-noise-in", "1e-06 .. 1 in", repr(v)]
        )
        for v in ("0", "-0.001", "nan", "inf", "1e300", "1e6")
    },
    # item 3, input level: implausible weights and slopes, a swapped header
    "CSV weight 1e300": _csv_weight,
    "--site-weight 1e300": _option("--site-weight", "ball1=1e300", "1e-06 .. 1e+06"),
    "--posture-weight inf": _option("--posture-weight", "1=inf", "1e-06 .. 1e+06"),
    "--site-weight no =": _option("--site-weight", "ball1", "NAME=WEIGHT"),
    "--attitude-weight 1e300": _option("--attitude-weight", "1e300", "1e-12 .. 1e+12"),
    "--attitude-weight inf": _option("--attitude-weight", "inf", "finite"),
    "--attitude-weight -1": _option("--attitude-weight", "-1", "0 or a weight"),
    "model k = 1e-300": _small_k,
    "swapped V2,V1 header": _swapped_header,
    # item 4: options validated where they are parsed
    "--rank-rtol nan": _option("--rank-rtol", "nan", "> 0 and < 1"),
    "--rank-rtol 2": _option("--rank-rtol", "2", "> 0 and < 1"),
    "--rank-rtol 1": _option("--rank-rtol", "1", "> 0 and < 1"),
    "--max-iter 0": _option("--max-iter", "0", "integer >= 1"),
    "--max-iter -3": _option("--max-iter", "-3", "integer >= 1"),
    "--max-iter 2.5": _option("--max-iter", "2.5", "integer >= 1"),
    "--sigma-position inf": _option("--sigma-position", "inf", "finite"),
    "--sigma-position nan": _option("--sigma-position", "nan", "finite"),
    "--sigma-position 0": _option("--sigma-position", "0", ">= 1e-12"),
    "--sigma-position -1": _option("--sigma-position", "-1", ">= 1e-12"),
    "--sigma-position 1e-300": _option("--sigma-position", "1e-300", ">= 1e-12"),
    "--sigma-attitude 0": _option("--sigma-attitude", "0", ">= 1e-12"),
    "--sigma-position 1e300": lambda s: (
        full_outputs(s, "--sigma-position", "1e300"),
        ["--sigma-position", "implausible noise 1e+300 in", "at most 3937.01 in"],
    ),
    "--sigma-attitude 1e300": lambda s: (
        full_outputs(s, "--sigma-position", "0.001", "--sigma-attitude", "1e300"),
        ["--sigma-attitude", "implausible noise", "at most 720 deg"],
    ),
    "--sigma-joints 1e300": lambda s: (
        full_outputs(s, "--sigma-position", "0.001", "--sigma-joints", "0,1e300,0,0"),
        ["--sigma-joints", "(joint 2)", "at most 720 deg"],
    ),
    "--sigma-joints inf": _option("--sigma-joints", "1e-4,inf,0,0", "finite"),
    "--sigma-joints text": _option("--sigma-joints", "a,b", "numbers separated by commas"),
    "--params ''": _option("--params", "", "expected parameter numbers"),
    "--params 1-10**12": _option("--params", "1-1000000000000", "beyond any parameter number"),
    "--params 9-1": _option("--params", "9-1", "runs backwards"),
    "identifiability --params ''": _identifiability("--params", "", what="argument --params"),
    "identifiability --params 1-10**12": _identifiability(
        "--params", "1-1000000000000", what="beyond any parameter number"
    ),
    "identifiability --rank-rtol 0": _identifiability("--rank-rtol", "0", what="> 0 and < 1"),
    "identifiability --params 200-900": _identifiability(
        "--params", "200-900", what="names no parameter"
    ),
    "static --cases 9-1": _static("--cases", "9-1", what=["argument --cases", "backwards"]),
    "static --cases ''": _static("--cases", "", what=["argument --cases", "got ''"]),
    "static --cases 0-3": _static("--cases", "0-3", what=["argument --cases", "cases 1-9"]),
    "static --cases 10": _static("--cases", "10", what=["argument --cases", "cases 1-9"]),
}


def snapshot(folder: Path) -> dict[str, tuple[bytes, int]]:
    return {
        str(p.relative_to(folder)): (p.read_bytes(), p.stat().st_mtime_ns)
        for p in sorted(folder.rglob("*"))
        if p.is_file() and not p.is_symlink()
    }


@pytest.fixture
def setup(tmp_path) -> Setup:
    inp, work = tmp_path / "in", tmp_path / "work"
    inp.mkdir()
    work.mkdir()
    for name in ("model.toml", "data.csv", "holdout.csv"):
        (inp / name).write_bytes((EXAMPLE / name).read_bytes())
        old = time.time() - 3600  # an hour ago: a rewrite would change it
        os.utime(inp / name, (old, old))
    return Setup(inp, work)


def assert_one_line_error(rc: int, err: str, what: list[str]) -> None:
    assert rc == 2, err
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("calbench: error: "), err
    for fragment in what:
        assert fragment in lines[0], (fragment, lines[0])
    assert ".tmp" not in lines[0]


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input(setup, case, monkeypatch):
    monkeypatch.chdir(setup.work)
    argv, what = CASES[case](setup)
    inputs = snapshot(setup.inp)
    t0 = time.perf_counter()
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    assert time.perf_counter() - t0 < 30  # answered at once (no 10**12-element range)
    assert_one_line_error(rc, err.getvalue(), what)
    assert snapshot(setup.inp) == inputs  # no input changed: bytes and mtime
    assert sorted(p.name for p in setup.work.iterdir()) == []  # no output, no empty folder


SUBPROCESS_CASES = (
    "--out is the data",
    "data x = 1e300",
    "--rank-rtol -1",
    "static --seed -1",
    "static --cma-noise-in nan",
    "--params 1-10**12",
)


@pytest.mark.parametrize("case", SUBPROCESS_CASES)
def test_bad_input_in_a_subprocess(setup, case):
    argv, what = CASES[case](setup)
    inputs = snapshot(setup.inp)
    proc = subprocess.run(
        [sys.executable, "-m", "bench", *argv],
        cwd=setup.work,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert_one_line_error(proc.returncode, proc.stderr, what)
    assert proc.stdout == ""
    assert snapshot(setup.inp) == inputs
    assert list(setup.work.iterdir()) == []


# -- failures after the checks leave nothing either ---------------------------------------


def test_a_failing_write_leaves_no_output_at_all(setup, monkeypatch):
    """The last file fails to write: result, model and figures are all absent after it."""
    import calib.io.atomic as atomic

    real = os.fdopen

    def fail_on_png(fd, *args, **kw):
        fh = real(fd, *args, **kw)
        if any(p.name.startswith(".residuals.png.") for p in (setup.work / "figs").iterdir()):
            fh.close()
            raise OSError(28, "No space left on device")
        return fh

    monkeypatch.setattr(atomic.os, "fdopen", fail_on_png)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(full_outputs(setup))
    assert_one_line_error(rc, err.getvalue(), ["cannot write", "residuals.png", "No space"])
    assert list(setup.work.iterdir()) == []


def test_a_failure_during_the_campaign_removes_the_folder_it_created(setup, monkeypatch):
    import bench.examples as examples
    from calib.errors import CalibInputError

    def boom(out, seed):
        (Path(out) / "model.toml").write_text("partial")
        raise CalibInputError("simulated failure")

    monkeypatch.setattr(examples, "make_a4_example", boom)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["example", "--out", str(setup.work / "new" / "ex")])
    assert_one_line_error(rc, err.getvalue(), ["simulated failure"])
    assert list(setup.work.iterdir()) == []


def test_good_outputs_are_still_written(setup):
    """The checks refuse only what they must: the same command with fresh outputs works."""
    argv = full_outputs(setup, "--holdout", setup.holdout)
    with contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    assert rc == 0
    names = sorted(str(p.relative_to(setup.work)) for p in setup.work.rglob("*"))
    assert names == ["M.toml", "R.json", "figs", "figs/convergence.png", "figs/residuals.png"]
    # an existing output is replaced (it is no input)
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(argv) == 0


def test_params_range_beyond_the_last_number_is_clipped(setup):
    """``1-99999`` means every parameter from 1 on: the same selection as ``1-54``."""
    outs = []
    for spec in ("1-99999", "1-54"):
        out = setup.work / f"{spec}.json"
        argv = ["calibrate", setup.model, setup.data, "--out", str(out), "--quiet"]
        with contextlib.redirect_stdout(io.StringIO()):
            main([*argv, "--params", spec, "--max-iter", "2"])
        outs.append(out.read_text().replace(spec, ""))
    assert outs[0] == outs[1]


# -- the README states the bounds the code applies ----------------------------------------


def _readme_section(title: str) -> str:
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    start = text.index(title)
    return text[start : text.index("\n## ", start)]


def test_readme_bounds_are_the_codes():
    import math

    from bench.cli import options as opt
    from calib.io import plausibility as pl

    text = " ".join(_readme_section("## Command line").split())

    def g(x: float) -> str:  # 1e12, 1e-6 as the README writes them
        m, _, e = f"{x:g}".partition("e")
        return f"{m}e{int(e)}" if e else m

    rows = {
        "lengths": f"at most {pl.MAX_LENGTH:g} m in magnitude",
        "angles": f"at most {math.degrees(pl.MAX_ANGLE):g} deg (4 pi rad)",
        "transducer slope": f"{g(pl.SLOPE_RANGE[0])} to {g(pl.SLOPE_RANGE[1])} rad (or m)",
        "readings": f"at most 2^{round(math.log2(pl.MAX_READING))}",
        "joint value": f"at most {pl.MAX_JOINT_TURNS:g} turns (R) or {pl.MAX_LENGTH:g} m (P)",
        "point weight": f"0 or {g(pl.WEIGHT_RANGE[0])} to {g(pl.WEIGHT_RANGE[1])}",
        "`--attitude-weight`": f"0 or {g(opt.ATTITUDE_WEIGHT_RANGE[0])} to "
        f"{g(opt.ATTITUDE_WEIGHT_RANGE[1])}",
    }
    for row, bound in rows.items():
        line = next(s for s in text.split("| ") if s.startswith(row))
        assert bound in text.split(line, 1)[1].split("|")[1], (row, bound)
    assert f">= {g(opt.MIN_SIGMA)} (file units" in text
    assert f"below {opt.MAX_PARAMETER_NUMBER}" in text
    lo, hi = opt.CMA_NOISE_RANGE_IN
    assert f"`static --cma-noise-in` {g(lo)} to {g(hi)} in" in text


# -- the bounds themselves, at their edges -------------------------------------------------


def test_plausibility_bounds_at_their_edges():
    import math

    import numpy as np

    from calib.io import plausibility as pl
    from calib.io import read_model

    model = read_model(EXAMPLE / "model.toml")
    assert pl.model_problem(model) is None
    shape = model.shape.copy()
    for value, bad in ((100.0, False), (-100.0, False), (100.001, True)):
        shape[1, 2] = value
        m = type(model)(
            model.name, model.joints, shape, model.theta0, model.k, model.poly, model.sites,
            model.length_unit, model.angle_unit,
        )  # fmt: skip
        p = pl.model_problem(m)
        assert (p is not None) == bad, value
        if bad:
            assert (p.where, p.key) == (("shape", 2), "c")
    shape = model.shape.copy()
    shape[0, 4] = 4 * math.pi + 1e-9
    m = type(model)(
        model.name, model.joints, shape, model.theta0, model.k, model.poly, model.sites,
        model.length_unit, model.angle_unit,
    )  # fmt: skip
    assert pl.model_problem(m).key == "beta"
    for w, ok in ((0.0, True), (1e-6, True), (1e6, True), (1e-7, False), (2e6, False)):
        assert (pl.check_weight(w) is None) == ok, w
    N = 2
    V = np.zeros((N, 4))
    pos, att, wt = np.zeros((N, 3)), np.full((N, 3), np.nan), np.ones(N)
    assert pl.measurement_problem(V, pos, att, wt, model) is None
    V[1, 0] = 2.0**53 + 2
    p = pl.measurement_problem(V, pos, att, wt, model)
    assert (p.where, p.key) == ((1,), "V1")
    V[1, 0] = 0
    pos[0, 1] = 100.5
    p = pl.measurement_problem(V, pos, att, wt, model)
    assert (p.where, p.key) == ((0,), "y")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root writes anywhere")
def test_read_only_out_folder_is_named_before_any_work(setup):
    folder = setup.work / "ro"
    folder.mkdir()
    folder.chmod(0o500)
    try:
        argv = ["calibrate", setup.model, setup.data, "--out", str(folder / "R.json")]
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(argv)
        assert_one_line_error(rc, err.getvalue(), ["--out", "is not writable"])
        assert list(folder.iterdir()) == []
    finally:
        folder.chmod(0o700)
