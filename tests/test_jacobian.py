"""Analytic Jacobian (spatial twists) against numerical derivatives, every parameter type.

The reference is an independent central difference of ``Problem.residuals``
with two levels of Richardson extrapolation (error O(h^6)), written here; the
library's own ``numeric_jacobian`` is compared as well, more loosely.
"""

from __future__ import annotations

import numpy as np
import pytest
from models import a4_perturbed, rprprr_random, six_r_perturbed
from numpy.testing import assert_array_equal

from calib.kinematics.chain import chain_frames
from calib.kinematics.model import RobotModel
from calib.kinematics.transforms import euler_zyx_from_matrix
from calib.static.measurements import MeasurementSet
from calib.static.residuals import Problem

MAX_PHI2 = np.radians(80.0)  # keep attitudes away from the ZYX singularity
RTOL = 1e-7  # analytic vs Richardson, relative to the column scale


# -- builders ------------------------------------------------------------------------


def random_readings(model: RobotModel, rng: np.random.Generator, lo, hi, n: int) -> np.ndarray:
    """``n`` postures, uniform in [lo, hi] per joint, none near an Euler singularity.

    A posture is rejected when the frame of any site-carrying slot has
    ``|phi2| > 80 deg``.
    """
    links = sorted({s.link for s in model.sites})
    out = []
    while len(out) < n:
        V = rng.uniform(lo, hi)
        T = chain_frames(model, V[None]).T_world_slot[links, 0]
        if np.all(np.abs(euler_zyx_from_matrix(T[:, :3, :3])[:, 1]) < MAX_PHI2):
            out.append(V)
    return np.array(out)


def measurements(model: RobotModel, V: np.ndarray, rng: np.random.Generator) -> MeasurementSet:
    """Every site at every posture; arbitrary measured values.

    Each site's points cycle through position + attitude, position only and
    attitude only (over postures), so the row masks of both kinds are exercised.
    """
    posture, site, readings, pos, att = [], [], [], [], []
    for q, v in enumerate(V):
        for i, s in enumerate(model.sites):
            posture.append(f"P{q}")
            site.append(s.name)
            readings.append(v)
            p = rng.uniform(-1, 1, 3)
            a = rng.uniform(-np.pi, np.pi, 3) * [1, 0.5, 1]
            mode = (q + i) % 3  # 0: both, 1: position only, 2: attitude only
            pos.append(p if mode != 2 else np.full(3, np.nan))
            att.append(a if mode != 1 else np.full(3, np.nan))
    return MeasurementSet(
        tuple(posture), tuple(site), np.array(readings), np.array(pos), np.array(att)
    )


def case_a4(seed: int = 100):
    rng = np.random.default_rng(seed)
    model = a4_perturbed(rng)
    # readings: degrees for R joints, inches for the quill (joint 3)
    V = random_readings(model, rng, [-150, -150, -3, -180], [150, 150, 3, 180], 6)
    return model, V, rng


def case_six_r(seed: int = 200):
    rng = np.random.default_rng(seed)
    model = six_r_perturbed(rng)
    V = random_readings(model, rng, -np.full(6, 3.0), np.full(6, 3.0), 6)
    return model, V, rng


def case_rprprr(seed: int = 300):
    rng = np.random.default_rng(seed)
    model = rprprr_random(rng)
    # R joints in counts of ~1e-3 rad, P joints in counts of ~1e-4 m
    lo = np.array([-3000, 0, -3000, 0, -3000, -3000])
    hi = np.array([3000, 2000, 3000, 2000, 3000, 3000])
    V = random_readings(model, rng, lo, hi, 6)
    return model, V, rng


CASES = {"a4": case_a4, "six_r": case_six_r, "rprprr": case_rprprr}
FORMS = ("euler", "matrix")


def make_problem(case: str, form: str) -> Problem:
    model, V, rng = CASES[case]()
    data = measurements(model, V, rng)
    return Problem(model, data, estimate=tuple(range(len(model.parameters))), attitude_form=form)


# -- independent reference -------------------------------------------------------------


def steps(problem: Problem, base: float = 2e-3) -> np.ndarray:
    """Per-parameter step: ``base`` in SI, divided by max |V|^p for k and polynomial terms,
    so every step moves its joint by about ``base``."""
    V = problem.data.readings
    h = np.full(len(problem.estimate), base)
    for col, idx in enumerate(problem.estimate):
        p = problem.model.parameters[idx]
        if p.kind in ("k", "poly"):
            power = 1 if p.kind == "k" else p.component
            h[col] = base / np.max(np.abs(V[:, p.slot - 1])) ** power
    return h


def richardson_jacobian(problem: Problem, x: np.ndarray) -> np.ndarray:
    """d predicted / d x by central differences at h, h/2, h/4 and Richardson extrapolation."""
    att = ~problem.rows.is_position
    h0 = steps(problem)

    def central(scale: float) -> np.ndarray:
        D = np.empty((problem.n_residuals, len(x)))
        for j in range(len(x)):
            h = h0[j] * scale
            xp, xm = x.copy(), x.copy()
            xp[j] += h
            xm[j] -= h
            d = problem.residuals(xm) - problem.residuals(xp)  # residual = measured - predicted
            if problem.attitude_form == "euler":
                d[att] = np.mod(d[att] + np.pi, 2 * np.pi) - np.pi
            D[:, j] = d / (2 * h)
        return D

    D1, D2, D4 = central(1.0), central(0.5), central(0.25)
    R1 = (4 * D2 - D1) / 3
    R2 = (4 * D4 - D2) / 3
    return (16 * R2 - R1) / 15


def column_errors(actual: np.ndarray, expected: np.ndarray, problem: Problem) -> np.ndarray:
    """Max |actual - expected| per column, relative to that column's scale, computed
    separately for the position and the attitude rows (shape (2, n_cols))."""
    out = []
    for rows in (problem.rows.is_position, ~problem.rows.is_position):
        err = np.abs(actual[rows] - expected[rows]).max(axis=0)
        scale = np.abs(expected[rows]).max(axis=0)
        out.append(np.where(err == 0, 0.0, err / np.where(scale > 0, scale, np.inf)))
    return np.array(out)


def assert_jacobian_close(actual, expected, problem, rtol, what, cols=None):
    """Column-scaled comparison; ``cols`` are the columns' positions in ``estimate``."""
    rel = column_errors(actual, expected, problem)
    bad = np.argwhere(rel > rtol)
    cols = range(len(problem.estimate)) if cols is None else cols
    names = [problem.model.parameter_names[problem.estimate[j]] for j in cols]
    detail = ", ".join(
        f"{names[j]} ({'pos' if b == 0 else 'att'} rows): {rel[b, j]:.2e}" for b, j in bad[:12]
    )
    assert not len(bad), f"{what}: {len(bad)} column blocks off by more than {rtol}: {detail}"


# -- analytic against numerical --------------------------------------------------------


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("case", sorted(CASES))
def test_analytic_matches_richardson(case, form):
    problem = make_problem(case, form)
    x = problem.initial()
    Y, X = problem.residuals_and_jacobian(x)
    assert X.shape == (problem.n_residuals, len(problem.model.parameters))
    assert_array_equal(Y, problem.residuals(x))
    kinds = {p.kind for p in problem.model.parameters}
    assert kinds == {"shape", "theta0", "k", "poly", "site"}
    # every parameter moves something: no column is trivially zero
    assert np.all(np.abs(X).max(axis=0) > 0)
    assert_jacobian_close(X, richardson_jacobian(problem, x), problem, RTOL, "analytic")


def _without_poly(problem: Problem, x: np.ndarray) -> np.ndarray:
    """``x`` with every polynomial transducer term set to 0 (a fit's usual start)."""
    poly = [problem.model.parameters[i].kind == "poly" for i in problem.estimate]
    return np.where(poly, 0.0, x)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("case", sorted(CASES))
def test_analytic_matches_library_numeric_jacobian(case, form):
    """All columns but the polynomial terms (see the next test).

    A central difference with a well-scaled step h ~ eps^(1/3) is good to
    ~1e-9 here; 1e-6 leaves a wide margin.
    """
    problem = make_problem(case, form)
    x = problem.initial()
    X = problem.residuals_and_jacobian(x)[1]
    cols = [j for j, i in enumerate(problem.estimate) if problem.model.parameters[i].kind != "poly"]
    X_num = problem.numeric_jacobian(x)
    assert_jacobian_close(X[:, cols], X_num[:, cols], problem, 1e-6, "numeric_jacobian", cols=cols)
    assert_array_equal(problem.jacobian(x, "exact"), X)
    assert_array_equal(problem.jacobian(x, "numeric"), X_num)


@pytest.mark.parametrize("at", ["model", "poly=0"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_library_numeric_jacobian_polynomial_columns(case, at):
    """numeric_jacobian's step for a polynomial term ignores the size of V ** p.

    Its step is ``eps^(1/3) |k_p|`` (or the fixed 6e-12 when ``k_p = 0``), so the
    joint moves by ``h |V|^p``: ~4e-13 m for the A4's quill (tiny k3_3, V ~ 3 in:
    round-off, relative error ~3e-3) and ~0.16 rad for the RPRPRR chain at
    ``k_p = 0`` with V ~ 3000 counts (truncation, relative error ~4e-3). FAILS
    with the current calib/residuals.py (all cases but six_r/model).
    """
    problem = make_problem(case, "matrix")
    x = problem.initial() if at == "model" else _without_poly(problem, problem.initial())
    X = problem.residuals_and_jacobian(x)[1]
    cols = [j for j, i in enumerate(problem.estimate) if problem.model.parameters[i].kind == "poly"]
    X_num = problem.numeric_jacobian(x)
    assert_jacobian_close(X[:, cols], X_num[:, cols], problem, 1e-6, "numeric_jacobian", cols=cols)


@pytest.mark.parametrize("form", FORMS)
def test_estimated_subset_in_any_order(form):
    """Columns of a permuted subset equal the matching columns of the full Jacobian."""
    problem = make_problem("six_r", form)
    rng = np.random.default_rng(400)
    est = tuple(int(i) for i in rng.permutation(len(problem.model.parameters))[:25])
    sub = Problem(problem.model, problem.data, estimate=est, attitude_form=form)
    X_full = problem.residuals_and_jacobian(problem.initial())[1]
    X_sub = sub.residuals_and_jacobian(sub.initial())[1]
    assert_array_equal(X_sub, X_full[:, list(est)])
    # and away from the model's values, against the independent reference
    x = sub.initial() + rng.normal(0, 1e-3, len(est)) * steps(sub) / 2e-3
    assert_jacobian_close(
        sub.residuals_and_jacobian(x)[1], richardson_jacobian(sub, x), sub, RTOL, "subset"
    )


# -- structure -------------------------------------------------------------------------


def affects(param, site) -> bool:
    """Whether a parameter can move a site or its link frame at all."""
    if param.kind == "site":
        return param.name.rsplit(".", 1)[0] == site.name
    # shape slot i and joint j move the frames of slots >= i (>= j)
    return param.slot <= site.link


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("case", sorted(CASES))
def test_parameters_after_a_sites_link_have_zero_derivative(case, form):
    problem = make_problem(case, form)
    x = problem.initial()
    X = problem.residuals_and_jacobian(x)[1]
    X_ref = richardson_jacobian(problem, x)
    model = problem.model
    n_checked = 0
    for s in model.sites:
        rows = np.array([problem.data.site[i] == s.name for i in problem.rows.point])
        for col, idx in enumerate(problem.estimate):
            p = model.parameters[idx]
            if not affects(p, s):
                assert np.all(X[rows, col] == 0.0), (s.name, p.name)
                assert np.all(X_ref[rows, col] == 0.0), (s.name, p.name)
                n_checked += 1
            elif p.kind != "site":
                pos = rows & problem.rows.is_position
                assert np.abs(X[pos, col]).max() > 0, (s.name, p.name)
    assert n_checked > 0


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("case", sorted(CASES))
def test_link2_rows_do_not_depend_on_later_joints(case, form):
    """Changing the readings of joints 3.. leaves the rows of link-2 sites unchanged."""
    problem = make_problem(case, form)
    data = problem.data
    rng = np.random.default_rng(500)
    V = data.readings.copy()
    labels, index, _ = data.postures()
    new = rng.uniform(0.5, 1.5, (len(labels), V.shape[1] - 2)) * V[:, 2:].max(axis=0)
    V[:, 2:] = new[index]
    other = Problem(
        problem.model,
        MeasurementSet(data.posture, data.site, V, data.position, data.attitude),
        estimate=problem.estimate,
        attitude_form=form,
    )
    x = problem.initial()
    X, X_other = problem.residuals_and_jacobian(x)[1], other.residuals_and_jacobian(x)[1]
    link = np.array([problem.model.site(data.site[i]).link for i in problem.rows.point])
    on2 = link == 2
    assert on2.any() and (~on2).any()
    assert_array_equal(X_other[on2], X[on2])
    # ... while the rows of sites further out do change
    assert np.abs(X_other[~on2] - X[~on2]).max() > 1e-3 * np.abs(X[~on2]).max()
