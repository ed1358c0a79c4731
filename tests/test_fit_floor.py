"""The static fit at its floor: one factorization per iteration, one of the solution,
one BLAS thread, the same numbers as the slow paths it replaces (issue 13 items 1-2).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import calib.io.measurements_csv as mcsv
import calib.static.identifiability as ident_mod
import calib.static.linalg as linalg
import calib.static.marquardt as marq
from bench.examples import A4_EXAMPLE_DIR
from calib.io import read_measurements, read_model
from calib.static.base import select_base
from calib.static.identify import identify
from calib.static.marquardt import Status, marquardt

ROOT = Path(__file__).resolve().parents[1]


def _counting(monkeypatch, module, name):
    calls = []
    real = getattr(module, name)

    def wrapper(*a, **k):
        calls.append(a[0].shape)
        return real(*a, **k)

    monkeypatch.setattr(module, name, wrapper)
    return calls


def test_lambda_trials_reuse_the_factorization(monkeypatch):
    """Each iteration factors its Jacobian once, however many lambda trials it takes."""
    t = np.linspace(0.0, 4.0, 40)
    y = 3.0 * np.exp(-1.3 * t) + 0.5

    def res(x):
        return y - (x[0] * np.exp(-x[1] * t) + x[2])

    def fun(x):
        e = np.exp(-x[1] * t)
        return res(x), np.stack([e, -x[0] * t * e, np.ones_like(t)], axis=1)

    trials = []

    def counted_res(x):
        trials.append(1)
        return res(x)

    svds = _counting(monkeypatch, marq, "scaled_svd")
    # a start far off, where the first damping is rejected several times
    sol = marquardt(fun, np.array([10.0, 0.1, 0.0]), residual=counted_res, max_iter=50)
    assert sol.converged
    loops = len(sol.iterations) - 1
    if sol.status in (Status.CONVERGED_NO_DESCENT, Status.STALLED):
        loops += 1  # the last loop found no decrease
    assert len(svds) == loops
    assert len(trials) > loops + 2, "no rejected trial: the test would not see a refactoring"


@pytest.fixture(scope="module")
def example():
    model = read_model(A4_EXAMPLE_DIR / "model.toml")
    data = read_measurements(A4_EXAMPLE_DIR / "data.csv", model)
    return model, data


def test_solution_jacobian_factored_once(monkeypatch, example):
    """Determination, screen, identifiability, covariance and leverages share one QR."""
    model, data = example
    sel = select_base(model, data)
    qr = _counting(monkeypatch, linalg, "triangular_factor")
    qr_ident = _counting(monkeypatch, ident_mod, "scaled_triangular_factor")  # analyze's own
    res = identify(model, data, params=sel)
    n = res.problem.n_residuals
    loops = len(res.iterations) - 1
    if res.status in (Status.CONVERGED_NO_DESCENT, Status.STALLED):
        loops += 1
    full = [s for s in qr + qr_ident if s[0] == n]
    assert len(full) == loops + 1  # one per Marquardt iteration, one of the solution


def test_reused_factorization_gives_the_same_numbers(example):
    """The result with the shared factorization equals the one recomputing each analysis."""
    from calib.static.identifiability import analyze
    from calib.static.statistics import covariance, studentized_residuals

    model, data = example
    res = identify(model, data)
    X, rtol = res.X, 1e-8
    svd = linalg.scaled_svd(X, rtol)
    names = res.estimated_names
    a, b = analyze(X, names, rtol=rtol), analyze(X, names, rtol=rtol, factor=svd)
    assert a.rank == b.rank and a.base == b.base
    assert np.array_equal(a.singular_values, b.singular_values)
    assert np.array_equal(covariance(X, 1.0, rtol)[0], covariance(X, 1.0, rtol, svd)[0])
    y = res.residuals
    assert np.array_equal(
        studentized_residuals(y, X, 1.0, rtol), studentized_residuals(y, X, 1.0, rtol, svd)
    )
    # a factorization of another matrix is not taken for this one
    other = linalg.scaled_svd(X[::2], rtol)
    c = analyze(X, names, rtol=rtol, factor=other)
    assert np.array_equal(a.singular_values, c.singular_values)


def test_fit_runs_on_one_blas_thread(example):
    """BLAS is limited to one thread during the fit and restored afterwards."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    model, data = example
    seen = []

    def blas_threads():
        return [
            i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"
        ]

    with threadpoolctl.threadpool_limits(2, user_api="blas"):  # the caller's setting
        before = blas_threads()
        identify(model, data, callback=lambda log: seen.append(blas_threads()))
        after = blas_threads()
    assert before and all(t == 2 for t in before)
    assert seen and all(t == [1] * len(t) for t in seen)
    assert after == before


def test_quantiles_match_scipy_stats():
    """The scipy.special forms are scipy.stats' own, bit for bit."""
    from scipy import special, stats

    from calib.static.statistics import outlier_threshold

    for n in (1, 7, 324, 9000, 90000):
        for alpha in (0.05, 0.01, 0.5):
            assert outlier_threshold(n, alpha) == float(stats.norm.isf(alpha / (2.0 * n)))
    for x in (0.5, 3.0, 7.57):
        assert special.ndtr(-x) == stats.norm.sf(x)
    for df, x in ((1, 0.3), (300, 310.0), (90000, 89000.0)):
        assert float(special.chdtrc(df, x)) == float(stats.chi2.sf(x, df))


def _slow(monkeypatch):
    # the loop: neither the column readers of a plain file nor the rows' fast set
    monkeypatch.setattr(mcsv, "_columnar_set", lambda *a: None)
    monkeypatch.setattr(mcsv, "_fast_set", lambda *a: None)


def _same(a, b):
    assert a.posture == b.posture and a.site == b.site and a.source == b.source
    for k in ("readings", "position", "attitude", "weight", "lines"):
        x, y = getattr(a, k), getattr(b, k)
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), k


CASES = {
    "attitude and weight": (
        "# comment\nposture,site,V1,V2,V3,V4,x,y,z,phi1,phi2,phi3,weight\n"
        "1,ball1, 10,20,30,40,15.5,-8.25,1e1,0.5,-1.25,.5,1\n\n"
        "1,ball2,10,20,30,40,15.,8.2,10.0E-1,1,2,3,0.5\n"
        "p2,ball1,11,21,31,41,-0,+8.2,10.000000000000001,1,2,3,0\n"
    ),
    "empty attitude columns": (
        "posture,site,V1,V2,V3,V4,x,y,z,phi1,phi2,phi3\n"
        "1,ball1,10,20,30,40,15.5,-8.25,10,,,\n1,ball3,10,20,30,40,1,2,3,,,\n"
    ),
    "long numbers and quotes (the loop)": (
        "posture,site,V1,V2,V3,V4,x,y,z\n"
        '1,"ball1",10,20,30,40,15.123456789012345678,-8.25,10\n'
        "2,ball1,10,20,30,41,1.1,2.2,3.3\n"
    ),
    "a posture without position (the loop)": (
        "posture,site,V1,V2,V3,V4,x,y,z,phi1,phi2,phi3\n"
        "1,ball1,10,20,30,40,,,,1,2,3\n1,ball2,10,20,30,40,1,2,3,,,\n"
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_fast_reader_reads_what_the_loop_reads(monkeypatch, tmp_path, example, case):
    model, _ = example
    path = tmp_path / "d.csv"
    path.write_text(CASES[case])
    fast = read_measurements(path, model)
    _slow(monkeypatch)
    _same(fast, read_measurements(path, model))


def test_fast_reader_on_the_example(monkeypatch, example):
    model, _ = example
    fast = [read_measurements(A4_EXAMPLE_DIR / f, model) for f in ("data.csv", "holdout.csv")]
    _slow(monkeypatch)
    for a, f in zip(fast, ("data.csv", "holdout.csv"), strict=True):
        _same(a, read_measurements(A4_EXAMPLE_DIR / f, model))


def test_calibrate_imports_only_what_it_uses(tmp_path):
    """`calbench calibrate` on the example loads no plotting, physics or statistics module."""
    heavy = ("mujoco", "matplotlib", "scipy.stats", "scipy.optimize", "scipy.sparse", "control")
    heavy = (*heavy, "dask")
    ex = A4_EXAMPLE_DIR
    argv = ["calbench", "calibrate", str(ex / "model.toml"), str(ex / "data.csv")]
    argv += ["--out", str(tmp_path / "r.json"), "--holdout", str(ex / "holdout.csv"), "--quiet"]
    code = (
        f"import sys\nsys.argv = {argv!r}\nfrom bench.cli.main import main\nrc = main()\n"
        f"print([m for m in {heavy!r} if m in sys.modules])\nsys.exit(rc)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    )
    assert out.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "r.json").exists()


H = "posture,site,V1,V2,V3,V4,x,y,z,weight\n"
BAD = {
    "negative weight": H + "1,ball1,1,2,3,4,1,2,3,-1\n",
    "repeated point": H + "1,ball1,1,2,3,4,1,2,3,1\n1,ball1,1,2,3,4,1,2,3,1\n",
    "readings differ": H + "1,ball1,1,2,3,4,1,2,3,1\n1,ball2,1,2,3,5,1,2,3,1\n",
    "unknown site": H + "1,ball9,1,2,3,4,1,2,3,1\n",
    "empty posture": H + ",ball1,1,2,3,4,1,2,3,1\n",
    "nan": H + "1,ball1,1,2,3,4,nan,2,3,1\n",
    "overflow": H + "1,ball1,1,2,3,4,1e999,2,3,1\n",
    "partial position": H + "1,ball1,1,2,3,4,,2,3,1\n",
    "implausible": H + "1,ball1,1,2,3,4,1e9,2,3,1\n",
    "short row": H + "1,ball1,1,2,3,4,1,2,3\n",
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_fast_reader_refuses_what_the_loop_refuses(monkeypatch, tmp_path, example, case):
    from calib.errors import CalibInputError

    model, _ = example
    path = tmp_path / "bad.csv"
    path.write_text(BAD[case])
    with pytest.raises(CalibInputError) as fast:
        read_measurements(path, model)
    _slow(monkeypatch)
    with pytest.raises(CalibInputError) as slow:
        read_measurements(path, model)
    assert str(fast.value) == str(slow.value)
