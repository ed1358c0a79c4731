"""The whole-process calibration at its floor, with the same numbers (issue 13 items 1-2).

Each shortcut of the fit is compared, byte for byte, with the path it
replaces: the Cephes normal quantile with scipy's, the blocked Jacobian
kernel with one block, the plain-CSV splitter with the general one, the
batched whitening with the posture-by-posture loop, the fit started from
the base selection's evaluation with one that evaluates again, and a problem
that keeps its last evaluation with one that does not.
"""

from __future__ import annotations

import numpy as np
import pytest

import calib.io.measurements_csv as mcsv
import calib.kinematics.jacobian as jac
import calib.static.noise as noise_mod
import calib.static.residuals as res_mod
from bench.examples import A4_EXAMPLE_DIR
from calib.io import read_measurements, read_model
from calib.static.base import fit_problem, select_base
from calib.static.identify import identify
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel, whitening_matrix
from calib.static.normal import ndtri
from calib.units import INCH


@pytest.fixture(scope="module")
def example():
    model = read_model(A4_EXAMPLE_DIR / "model.toml")
    return model, read_measurements(A4_EXAMPLE_DIR / "data.csv", model)


def _same_result(a, b) -> None:
    for k in ("covariance", "std", "residuals", "studentized", "robust_weights"):
        assert getattr(a, k).tobytes() == getattr(b, k).tobytes(), k
    assert a.model.vector().tobytes() == b.model.vector().tobytes()
    assert [lg.ssq for lg in a.iterations] == [lg.ssq for lg in b.iterations]
    assert a.outliers == b.outliers and a.excluded == b.excluded
    sa, sb = (np.array(list(vars(r.statistics).values()), dtype=float) for r in (a, b))
    assert sa.tobytes() == sb.tobytes()  # NaN statistics (no attitude rows) alike


def test_ndtri_is_scipys_bit_for_bit():
    """The outlier bound needs no scipy.special: the same Cephes quantile."""
    from scipy.special import ndtri as scipy_ndtri

    rng = np.random.default_rng(0)
    n = np.arange(1, 40001)
    y = np.concatenate(
        [
            rng.random(20000),
            10.0 ** -rng.uniform(0.0, 300.0, 20000),  # far tail (x >= 8 branch too)
            0.05 / (2.0 * n),  # the Bonferroni arguments of outlier_threshold
            1.0 - rng.random(2000) * 1e-3,
            [0.0, 1.0, 0.5, np.exp(-2.0), 1.0 - np.exp(-2.0)],
        ]
    )
    ours = np.array([ndtri(v) for v in y])
    assert ours.tobytes() == scipy_ndtri(y).tobytes()
    assert np.isnan(ndtri(-0.1)) and np.isnan(ndtri(1.5))


def _reference_point_jacobian(monkeypatch, *args):
    monkeypatch.setattr(jac, "POINT_BLOCK", 10**9)  # one block: whole arrays
    out = jac.point_jacobian(*args)
    monkeypatch.undo()
    return out


@pytest.mark.parametrize("block", [1, 7, 1024])
def test_blocked_jacobian_kernel_equals_whole_arrays(monkeypatch, example, block):
    """The kernel blocked over points gives the whole-array numbers, sites estimated too."""
    from calib.kinematics.chain import chain_frames

    model, data = example
    prob = fit_problem(model, data, tuple(range(len(model.parameters))))
    _labels, index, readings = data.postures()
    frames = chain_frames(model, readings)
    twists = jac.parameter_twists(model, frames)
    est = np.arange(len(model.parameters))[::-1]  # every column, in another order
    args = (model, frames, twists, est, index, list(data.site))
    ref = _reference_point_jacobian(monkeypatch, *args)
    monkeypatch.setattr(jac, "POINT_BLOCK", block)
    got = jac.point_jacobian(*args)
    assert got[0].tobytes() == ref[0].tobytes() and got[1].tobytes() == ref[1].tobytes()
    assert prob.n_residuals == got[1].size // len(est)


def test_blocked_kernel_with_site_parameters(monkeypatch):
    """Site-coordinate columns (SCARA campaign with estimated sites) as on whole arrays."""
    from calib.kinematics.chain import chain_frames
    from tests.test_sites import SIGMA, campaign

    nominal, _truth, data, _held = campaign(6, SIGMA)
    _labels, index, readings = data.postures()
    frames = chain_frames(nominal, readings)
    twists = jac.parameter_twists(nominal, frames)
    est = np.array([p.index for p in nominal.parameters])
    assert any(p.kind == "site" for p in nominal.parameters)
    args = (nominal, frames, twists, est, index, list(data.site))
    ref = _reference_point_jacobian(monkeypatch, *args)
    monkeypatch.setattr(jac, "POINT_BLOCK", 5)
    assert jac.point_jacobian(*args)[1].tobytes() == ref[1].tobytes()


def test_blocked_kernel_with_sites_on_several_links(monkeypatch, example):
    """Points on different links (the column masks differ within a block) as on whole arrays."""
    from dataclasses import replace

    from calib.kinematics.chain import chain_frames
    from calib.kinematics.model import Site

    model, data = example
    extra = (Site("elbow", 2, np.array([0.1, 0.02, -0.03])), Site("wrist", 4, np.zeros(3)))
    model = replace(model, sites=(*model.sites, *extra))
    _labels, index, readings = data.postures()
    names = [("elbow", "wrist", s)[i % 3] for i, s in enumerate(data.site)]
    frames = chain_frames(model, readings)
    twists = jac.parameter_twists(model, frames)
    est = np.arange(len(model.parameters))
    args = (model, frames, twists, est, index, names)
    ref = _reference_point_jacobian(monkeypatch, *args)
    assert not np.all(ref[1] != 0, axis=(0, 1)).all()  # some columns vanish on some links
    monkeypatch.setattr(jac, "POINT_BLOCK", 4)
    assert jac.point_jacobian(*args)[1].tobytes() == ref[1].tobytes()


def _general_rows(monkeypatch):
    # no plain-file shortcut at all: neither the per-line split nor the column readers
    monkeypatch.setattr(mcsv, "_simple_lines", lambda text: None)


H = "posture,site,V1,V2,V3,V4,x,y,z\n"
SPLITS = {
    "plain": H + "1,ball1,10,20,30,40,1.5,-2,3e1\n1,ball2,10,20,30,40,1,2,3\n",
    "no final newline": H + "1,ball1,10,20,30,40,1.5,-2,3e1",
    "blank line": H + "1,ball1,10,20,30,40,1,2,3\n\n2,ball1,1,2,3,4,1,2,3\n",
    "comment": "#comment\n" + H + "1,ball1,10,20,30,40,1,2,3\n",
    "spaces": H + "1, ball1 ,10,20,30,40,1,2,3\n",
    "tab and CR": H.replace("\n", "\r\n") + "1,ball1,10,20,30,40,1,2,3\t\r\n",
    "quotes": H + '"1",ball1,10,20,30,40,1,2,3\n',
    "form feed": H + "1,ball1\x0c,10,20,30,40,1,2,3\n",
    "non-ASCII label": H + "p\u00e4,ball1,10,20,30,40,1,2,3\n",
    "underscore number": H + "1,ball1,1_0,20,30,40,1,2,3\n",
    "letters": H + "1,ball1,10,20,30,40,1,2,inf\n",
    "long number": H + "1,ball1,10,20,30,40,1.000000000000000001,2,3\n",
}


@pytest.mark.parametrize("case", sorted(SPLITS))
def test_plain_csv_split_reads_and_refuses_as_the_general_one(monkeypatch, tmp_path, example, case):
    """The C-speed splitter gives what the line-by-line split gives (or hands the file on)."""
    from calib.errors import CalibInputError

    model, _ = example
    path = tmp_path / "d.csv"
    path.write_bytes(SPLITS[case].encode())
    text = path.read_text(encoding="utf-8-sig")
    simple = mcsv._simple_rows(text)
    if simple is not None:
        assert simple == _split_slowly(monkeypatch, text)

    def read():
        try:
            d = read_measurements(path, model)
        except CalibInputError as e:
            return str(e)
        return (d.posture, d.site, d.readings.tobytes(), d.position.tobytes(), tuple(d.lines))

    fast = read()
    _general_rows(monkeypatch)
    assert read() == fast


def _split_slowly(monkeypatch, text):
    with monkeypatch.context() as m:
        _general_rows(m)
        return mcsv._csv_rows(text, "x")


def test_plain_column_check_is_the_plain_number_pattern():
    """Characters of plain numbers plus ``float`` accept exactly the plain-number pattern."""
    rng = np.random.default_rng(3)
    alphabet = [*"0123456789+-.eE", "_", " ", "i", "n", "f", "a", "x"]
    texts = ["".join(rng.choice(alphabet, size=rng.integers(1, 8))) for _ in range(5000)]
    texts += ["1", "-0", "+.5", "5.", "1e5", "1E-5", ".e1", "e1", "1e", "--1", "1.2.3", "nan"]
    for t in texts:
        # plain and finite (1e718 overflows: the loop names it)
        expected = mcsv._PLAIN.fullmatch(t) is not None and np.isfinite(float(t))
        got = mcsv._plain_column([t], 1.0)
        if expected:
            assert got is not None and got[0] == float(t), t
        else:
            assert got is None, t


def _whitening_by_the_loop(monkeypatch, problem, x, noise):
    def refuse(*a):
        raise np.linalg.LinAlgError

    with monkeypatch.context() as m:
        m.setattr(noise_mod, "_blocks", refuse)  # the posture-by-posture loop
        return whitening_matrix(problem, x, noise)


@pytest.mark.parametrize("joints", [None, (1e-4, 2e-4, 1e-5, 3e-4)])
def test_batched_whitening_equals_the_posture_loop(monkeypatch, example, joints):
    """Postures of one size whitened together give the loop's matrix, entry for entry."""
    model, data = example
    # postures with three, two and one measured ball: blocks of 9, 6 and 3 rows
    keep = np.ones(len(data), bool)
    keep[[1, 2, 4, 30, 31, 60]] = False
    prob = fit_problem(model, data.subset(keep), tuple(range(len(model.parameters))))
    noise = NoiseModel(position=2.5e-5, joints=None if joints is None else np.array(joints))
    x = prob.initial() * (1.0 + 1e-3)
    a = whitening_matrix(prob, x, noise)
    b = _whitening_by_the_loop(monkeypatch, prob, x, noise)
    assert a.data.tobytes() == b.data.tobytes()
    assert np.array_equal(a.indices, b.indices) and np.array_equal(a.indptr, b.indptr)


def test_whitening_names_the_posture_it_cannot_factor(example):
    """A block that is not positive definite is still named (the loop finds it)."""
    model, data = example
    prob = fit_problem(model, data, tuple(range(len(model.parameters))))
    noise = NoiseModel(position=1e-300, joints=np.array([1e-3, 1e-3, 1e-3, 1e-3]))
    with pytest.raises(ValueError, match=r"posture .* is not positive definite"):
        whitening_matrix(prob, prob.initial(), noise)


def _without_the_selections_start(sel):
    from dataclasses import replace

    return replace(sel, residuals=None)


def test_fit_starts_from_the_selections_evaluation(monkeypatch, example):
    """identify(params=select_base(...)) evaluates the Jacobian once fewer, same result."""
    model, data = example
    sel = select_base(model, data)
    calls = []
    real = res_mod.Problem.residuals_and_jacobian

    def counted(self, x):
        if self.n_residuals == sel.problem.n_residuals:
            calls.append(1)
        return real(self, x)

    monkeypatch.setattr(res_mod.Problem, "residuals_and_jacobian", counted)
    reused = identify(model, data, params=sel)
    n_reused = len(calls)
    calls.clear()
    again = identify(model, data, params=_without_the_selections_start(sel))
    assert n_reused == len(calls) - 1
    _same_result(reused, again)


def test_problem_keeps_its_last_evaluation_without_changing_results(monkeypatch, example):
    """A fit that evaluates again at the same estimates gets the same numbers it got before."""
    model, data = example
    rng = np.random.default_rng(1)
    pos = data.position.copy()
    idx = rng.choice(len(data), 2, replace=False)
    pos[idx] += 0.5 * INCH / np.sqrt(3.0)
    dirty = MeasurementSet(data.posture, data.site, data.readings, pos, source=data.source)
    noise = NoiseModel(position=0.001 * INCH, joints=np.array([2e-5, 2e-5, 1e-7, 2e-5]))
    kept = identify(model, dirty, noise=noise, loss="huber")
    monkeypatch.setattr(res_mod.Problem, "_remember", lambda self, *a: None)
    fresh = identify(model, dirty, noise=noise, loss="huber")
    _same_result(kept, fresh)
    assert len(kept.iterations) > 6  # relinearized and reweighted runs: the paths were taken
    assert "_last" not in kept.problem.__dict__  # the result does not keep the frames


def test_kept_evaluation_is_not_changed_by_its_callers(example):
    """Callers scale what they get in place: the kept evaluation is theirs no longer."""
    model, data = example
    prob = fit_problem(model, data, tuple(range(len(model.parameters))))
    x = prob.initial() * (1.0 + 1e-4)
    fresh = fit_problem(model, data, prob.estimate)
    Y_ref, X_ref = fresh.residuals_and_jacobian(x)
    for _ in range(2):
        Y = prob.residuals(x)
        assert Y.tobytes() == Y_ref.tobytes()
        Y *= 3.0
    for _ in range(3):
        Y, X = prob.residuals_and_jacobian(x)
        assert Y.tobytes() == Y_ref.tobytes() and X.tobytes() == X_ref.tobytes()
        Y *= 3.0
        X *= 3.0
    assert prob.residuals(x).tobytes() == Y_ref.tobytes()
    # a problem with other estimated columns shares the layout, not the evaluation
    other = prob.with_estimate(prob.estimate[::-1])
    alone = fit_problem(model, data, other.estimate)
    assert other.jacobian(x).tobytes() == alone.jacobian(x).tobytes()


def test_in_place_weighting_gives_the_copy(example):
    """Weighting a Jacobian it is given in place leaves the numbers of a copy."""
    from calib.static.noise import fit_weighting

    model, data = example
    w = np.linspace(0.5, 2.0, len(data))
    d = MeasurementSet(data.posture, data.site, data.readings, data.position, weight=w)
    prob = fit_problem(model, d, tuple(range(len(model.parameters))))
    weighting = fit_weighting(prob, prob.initial(), None).with_robust(
        np.linspace(0.9, 1.0, prob.n_residuals)
    )
    X = prob.jacobian(prob.initial())
    copy = weighting(X)
    assert weighting(X.copy(), own=True).tobytes() == copy.tobytes()


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 2e100, -2e100, None])
def test_overflow_check_without_temporaries(bad):
    """min/max against the bound refuse exactly what isfinite and max |A| refused."""
    from calib.errors import CalibInputError
    from calib.static.fitting import check_finite

    X = np.linspace(-1e99, 1e99, 60).reshape(20, 3)
    if bad is not None:
        X[7, 1] = bad
    refused = not (np.all(np.isfinite(X)) and np.max(np.abs(X)) < 1e100)
    try:
        check_finite("f.csv", np.zeros(20), X)
    except CalibInputError:
        assert refused
    else:
        assert not refused


@pytest.mark.parametrize("shape", [(1, 3), (2048, 5), (2049, 5), (10000, 24), (4097, 1)])
def test_blocked_column_norms_are_numpys(shape):
    """Column norms block by block, the running sums carried: numpy's own, bit for bit."""
    from calib.static.linalg import euclidean_column_norms

    rng = np.random.default_rng(7)
    X = rng.standard_normal(shape) * 10.0 ** rng.uniform(-8, 8, shape)
    X[::5] = 0.0
    assert euclidean_column_norms(X).tobytes() == np.linalg.norm(X, axis=0).tobytes()
    F = np.asfortranarray(X)
    assert euclidean_column_norms(F).tobytes() == np.linalg.norm(F, axis=0).tobytes()


def test_calibrate_imports_no_scipy(tmp_path):
    """`calbench calibrate` on the example (held-out file too) loads no module of scipy."""
    import subprocess
    import sys
    from pathlib import Path

    ex = A4_EXAMPLE_DIR
    argv = ["calbench", "calibrate", str(ex / "model.toml"), str(ex / "data.csv")]
    argv += ["--out", str(tmp_path / "r.json"), "--holdout", str(ex / "holdout.csv"), "--quiet"]
    code = (
        f"import sys\nsys.argv = {argv!r}\nfrom bench.cli.main import main\nrc = main()\n"
        "print([m for m in sys.modules if m == 'scipy' or m.startswith('scipy.')])\n"
        "sys.exit(rc)\n"
    )
    root = Path(__file__).resolve().parents[1]
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=root, check=True
    )
    assert out.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize(
    ("command", "preset", "variable", "threads"),
    [
        ("calibrate", None, "1", 1),
        ("identifiability", None, "1", 1),
        ("calibrate", "2", "2", 2),  # the user's setting is kept
        ("run", None, "None", None),  # other commands: the environment's threads
    ],
)
def test_one_thread_commands_start_openblas_on_one_thread(command, preset, variable, threads):
    """`calbench calibrate` loads OpenBLAS with one thread: no idle threads spinning."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    pytest.importorskip("threadpoolctl")
    code = (
        f"import sys\nsys.argv = ['calbench', {command!r}, 'x']\nimport os, bench.cli\n"
        "import threadpoolctl\n"
        "n = [i['num_threads'] for i in threadpoolctl.threadpool_info() "
        "if i['internal_api'] == 'openblas']\n"
        "print(os.environ.get('OPENBLAS_NUM_THREADS'), *n)\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.endswith("NUM_THREADS")}
    if preset is not None:
        env["OPENBLAS_NUM_THREADS"] = preset
    root = Path(__file__).resolve().parents[1]
    env["PYTHONPATH"] = str(root)

    def started(program: str) -> list[str]:
        return subprocess.run(
            [sys.executable, "-c", program],
            capture_output=True,
            text=True,
            cwd=root,
            env=env,
            check=True,
        ).stdout.split()

    got = started(code)
    assert got[0] == variable and len(got) > 1
    if threads is None:  # as a plain numpy program starts it
        plain = started(code.replace("import os, bench.cli", "import os, numpy"))
        assert got[1:] == plain[1:]
    else:
        assert got[1:] == [str(threads)] * (len(got) - 1)


@pytest.mark.parametrize(
    "argv",
    [
        ["calibrate", "m.toml", "d.csv", "--out", "r.json"],
        ["calibrate", "m.toml", "d.csv", "--out", "r.json", "--loss", "huber", "--xtx"],
        ["calibrate", "--help"],
        ["calibrate", "m.toml", "d.csv"],  # --out missing
        ["calibrate", "m.toml", "d.csv", "--out", "r.json", "--loss", "bogus"],
        ["calibrate", "m.toml", "d.csv", "--out", "r.json", "--sigma-position", "-1"],
        ["identifiability", "m.toml", "d.csv", "--xtx", "--params", "1-3"],
        ["identifiability", "m.toml", "d.csv"],
        ["identifiability", "--help"],
        ["identifiability"],
    ],
)
def test_calibrate_parser_alone_parses_as_the_whole_one(argv, capsys):
    """Built alone, the calibrate/identifiability parser gives the same options and messages."""
    import sys

    import bench.cli  # noqa: F401  (bench.cli.main the module, not the function)

    build = sys.modules["bench.cli.main"]._build_parser
    outcomes = []
    for command in (None, argv[0]):
        try:
            outcomes.append(("parsed", vars(build(command).parse_args(argv))))
        except SystemExit as e:
            outcomes.append(("exit", e.code, capsys.readouterr()))
    assert outcomes[0] == outcomes[1]
    assert len(build(None)._subparsers._group_actions[0].choices) > 2  # the whole one is whole


def test_readme_states_the_recorded_floor_figures():
    """The bench_calibrate_floor paragraph states docs/speed/calibrate_floor.json's figures."""
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    rec = json.loads((root / "docs" / "speed" / "calibrate_floor.json").read_text())
    cmd = rec["commands"]
    size = {s["postures"]: s for s in rec["sizes"]}
    big, mid, ex = size["10,000"], size["1,000"], size["36 (example)"]
    floor = cmd["5 SVDs 10,000, 1 thread"]["median_s"]
    before = cmd["calibrate 10,000, baseline"]["median_s"]
    l0, l1 = rec["load_average"]
    texts = [
        f"median of {rec['repeat']}",
        f"load average {l0:.1f} at the start and {l1:.1f} at the end",
        f"At 10,000 postures ({big['rows']:,} x {big['columns']} Jacobian) calibrate takes "
        f"{cmd['calibrate 10,000']['median_s']:.2f} s, {big['floor_1_thread']:.2f}x the five "
        f"SVDs on one thread ({floor:.3f} s; {big['floor_1_thread_cpu']:.2f}x in CPU time) and "
        f"{big['floor_default_threads']:.2f}x the five SVDs with the environment's BLAS threads",
        f"at 1,000 postures {mid['floor_1_thread']:.2f}x (CPU {mid['floor_1_thread_cpu']:.2f}x) "
        f"and {mid['floor_default_threads']:.2f}x",
        f"on the shipped example (36 postures) {cmd['calibrate 36 (example)']['median_s']:.3f} s, "
        f"{ex['import_numpy_scipy']:.2f}x `import numpy, scipy.linalg`",
        f"{before / floor:.2f}x the floor at 10,000 postures; this tree takes "
        f"{big['baseline']:.2f}x its time at 10,000 postures, {mid['baseline']:.2f}x at 1,000 "
        f"and {ex['baseline']:.2f}x on the example",
        f"Peak memory {cmd['calibrate 36 (example)']['peak_mb']:.1f} MB, "
        f"{cmd['calibrate 1,000']['peak_mb']:.1f} MB and {cmd['calibrate 10,000']['peak_mb']:.1f} "
        f"MB at 36, 1,000 and 10,000 postures (the largest of the {rec['repeat']} rounds): "
        f"{rec['peak_bytes_per_added_row'] / 1000:.1f} kB per Jacobian row "
        f"({8 * big['columns']} bytes)",
    ]
    flat = " ".join((root / "README.md").read_text(encoding="utf-8").split())
    for text in texts:
        assert text in flat, text
    assert big["floor_1_thread"] > 1.0  # the goal is not met: the README must not say it is
    assert "The goal of 1.0x is not reached" in flat


def test_readme_states_the_recorded_floor_of_this_design():
    """The README's account of what calibrate cannot avoid: calibrate_floor_parts.json's."""
    import importlib.util
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    rec = json.loads((root / "docs" / "speed" / "calibrate_floor_parts.json").read_text())
    spec = importlib.util.spec_from_file_location(
        "calibrate_floor_parts", root / "benchmarks" / "calibrate_floor_parts.py"
    )
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    # the recorded totals are the script's own summary of the recorded parts
    parts = {k: (v["each_s"], v["calls"]) for k, v in rec["parts"].items()}
    totals = bench.summary(parts, rec["start_s"], rec["processes_s"])
    assert totals == {k: rec[k] for k in totals}
    flat = " ".join((root / "README.md").read_text(encoding="utf-8").split())
    text = (
        f"cost {rec['fixed']:.2f}x the floor's process by themselves and "
        f"{rec['fixed_and_kernels']:.2f}x with the Jacobian kernels as numpy runs them, before "
        f"calibrate's {rec['python_level_s'] * 1e3:.0f} ms of Python-level work"
    )
    assert text in flat, text
    assert rec["fixed_and_kernels"] + rec["python_level_s"] / rec["floor_s"] > 1.0


@pytest.mark.parametrize(("preset", "skipped"), [(None, True), ("1", True), ("2", False)])
def test_calibrate_on_openblas_started_on_one_thread_skips_threadpoolctl(tmp_path, preset, skipped):
    """OpenBLAS loaded on one thread: the fits run on it without threadpoolctl; else limited."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    pytest.importorskip("threadpoolctl")
    from bench.examples import A4_EXAMPLE_DIR as ex

    argv = ["calbench", "calibrate", str(ex / "model.toml"), str(ex / "data.csv")]
    argv += ["--out", str(tmp_path / "r.json"), "--quiet"]
    code = (
        f"import sys\nsys.argv = {argv!r}\nimport bench.cli\nimport calib.io\n"
        "read = calib.io.read_measurements\nseen = []\n"
        "def reading(*a, **k):\n"
        "    seen.append('threadpoolctl' in sys.modules)\n"
        "    if seen[-1]:\n"
        "        import threadpoolctl\n"
        "        seen.append([i['num_threads'] for i in threadpoolctl.threadpool_info()])\n"
        "    return read(*a, **k)\n"
        "calib.io.read_measurements = reading\n"
        "import io, contextlib\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    rc = bench.cli.main()\n"
        "import json, threadpoolctl\n"
        "after = [i['num_threads'] for i in threadpoolctl.threadpool_info()]\n"
        "print(json.dumps([rc, seen, after]))\n"
    )
    env = {k: v for k, v in os.environ.items() if not k.endswith("NUM_THREADS")}
    if preset is not None:
        env["OPENBLAS_NUM_THREADS"] = preset
    root = Path(__file__).resolve().parents[1]
    env["PYTHONPATH"] = str(root)
    out = (
        subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            cwd=root,
            env=env,
            check=True,
        )
        .stdout.strip()
        .splitlines()[-1]
    )
    rc, seen, after = json.loads(out)
    assert rc == 0 and after
    if skipped:  # never imported during the command; BLAS on one thread all along
        assert seen == [False] and after == [1] * len(after)
    else:  # the user's two threads: limited to one while the command runs, restored after
        first, threads = seen
        assert first and threads == [1] * len(threads) and after == [2] * len(threads)


def test_nested_fit_threads_ask_threadpoolctl_once(monkeypatch):
    """Inside a fit_threads (or assume_limited) block a nested fit does not limit again."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    from calib.static import threads

    calls = []
    real = threadpoolctl.threadpool_limits

    def counting(*a, **k):
        calls.append(k.get("limits"))
        return real(*a, **k)

    monkeypatch.setattr(threadpoolctl, "threadpool_limits", counting)
    with threads.fit_threads():
        with threads.fit_threads():
            pass
    assert calls == [1]
    with threads.assume_limited():
        with threads.fit_threads():
            pass
    assert calls == [1]
    with threads.fit_threads():  # a new outer block limits again
        pass
    assert calls == [1, 1] and threads._DEPTH == 0


@pytest.mark.parametrize("form", ["euler", "matrix"])
def test_jacobian_after_a_trial_step_equals_a_fresh_one(form):
    """The Jacobian at a trial step's point reuses its positions and residuals: same bits.

    Sites on two links (one estimated), positions on some points, attitudes on
    others, both attitude forms.
    """
    from tests.models import a4_perturbed

    rng = np.random.default_rng(5)
    model = a4_perturbed(rng)
    names = [s.name for s in model.sites]
    Q = 40
    V = rng.uniform(-2000.0, 2000.0, (Q, model.n_joints))
    posture = tuple(str(q) for q in range(Q) for _ in names)
    site = tuple(names) * Q
    pos = rng.standard_normal((len(site), 3))
    att = rng.standard_normal((len(site), 3))
    pos[::5] = np.nan  # attitude only
    att[1::3] = np.nan  # position only
    att[::5] = rng.standard_normal((len(pos[::5]), 3))
    data = MeasurementSet(posture, site, np.repeat(V, len(names), axis=0), pos, attitude=att)
    cand = tuple(range(len(model.parameters)))
    x = fit_problem(model, data, cand).initial() * (1.0 + 1e-3)
    fresh = fit_problem(model, data, cand, attitude_form=form)
    Y_ref, X_ref = fresh.residuals_and_jacobian(x)
    prob = fit_problem(model, data, cand, attitude_form=form)
    Y_trial = prob.residuals(x)
    Y, X = prob.residuals_and_jacobian(x)
    assert Y_trial.tobytes() == Y_ref.tobytes()
    assert Y.tobytes() == Y_ref.tobytes() and X.tobytes() == X_ref.tobytes()
    assert prob.__dict__["_last"].p_world is not None  # the path was taken


def test_blas_started_on_one_thread_needs_no_threadpoolctl_in_the_process(monkeypatch):
    """Only a process where nothing could have changed the thread count skips the limit."""
    import sys

    import bench.cli.blas_start as bs

    monkeypatch.setattr(bs, "_STARTED_ON_ONE", True)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    monkeypatch.delitem(sys.modules, "threadpoolctl", raising=False)
    assert bs.started_on_one_thread()
    monkeypatch.setitem(sys.modules, "threadpoolctl", object())
    assert not bs.started_on_one_thread()
    monkeypatch.delitem(sys.modules, "threadpoolctl")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    assert not bs.started_on_one_thread()
    monkeypatch.setattr(bs, "_STARTED_ON_ONE", False)
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "1")
    assert not bs.started_on_one_thread()
