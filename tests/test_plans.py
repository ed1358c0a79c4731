"""Posture plans: reference plans, observability indices, optimal plans, held-out comparison."""

from __future__ import annotations

import numpy as np
import pytest

from bench.robot.a4 import A4_JOINT_LIMITS, a4_nominal
from bench.static.plans import a4_limits, compare_plans, thesis_plan, uniform_plan
from bench.static.synthetic import perturb
from calib.static.observability import INDEX_KINDS, observability_index
from calib.static.plan_design import automatic_base_set, optimal_plan, plan_index, plan_jacobian

# the tests' own unit constants (independent of calib.units, as in tests/models.py)
IN = 0.0254
DEG = np.pi / 180.0


@pytest.fixture(scope="module")
def a4():
    nominal = a4_nominal()
    return nominal, automatic_base_set(nominal, thesis_plan())


@pytest.fixture(scope="module")
def candidates():
    return uniform_plan(np.random.default_rng(10), 200, a4_limits())


# -- reference plans ---------------------------------------------------------------------


def test_a4_limits_are_the_table_limits_in_si():
    lim = a4_limits()
    assert lim.shape == (4, 2)
    np.testing.assert_allclose(lim[[0, 1, 3]], A4_JOINT_LIMITS[[0, 1, 3]] * DEG)
    np.testing.assert_allclose(lim[2], A4_JOINT_LIMITS[2] * IN)


def test_thesis_plan_has_36_postures_inside_the_joint_limits():
    theta = thesis_plan()
    lim = a4_limits()
    assert theta.shape == (36, 4)
    assert np.all(theta >= lim[:, 0]) and np.all(theta <= lim[:, 1])
    # every joint moves through a wide part of its travel
    span = (theta.max(axis=0) - theta.min(axis=0)) / (lim[:, 1] - lim[:, 0])
    assert np.all(span > 0.5)


def test_uniform_plan_is_seeded_and_inside_limits():
    lim = a4_limits()
    a = uniform_plan(np.random.default_rng(3), 50, lim)
    b = uniform_plan(np.random.default_rng(3), 50, lim)
    c = uniform_plan(np.random.default_rng(4), 50, lim)
    assert a.shape == (50, 4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert np.all(a >= lim[:, 0]) and np.all(a <= lim[:, 1])


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((0, np.array([[0.0, 1.0]])), "n: expected"),
        ((5, np.array([[1.0, 0.0]])), "joint 1 has lower limit"),
        ((5, np.zeros((2, 3))), r"shape \(n_joints, 2\)"),
    ],
)
def test_uniform_plan_rejects_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        uniform_plan(np.random.default_rng(0), *args)


def test_uniform_plan_wants_a_generator():
    with pytest.raises(ValueError, match="Generator"):
        uniform_plan(0, 5, np.array([[0.0, 1.0]]))


# -- observability indices --------------------------------------------------------------


def test_indices_against_hand_computed_values():
    # columns (2, 0) and (5, 5): scaled to (1, 0) and (1, 1)/sqrt(2); the scaled Gram
    # matrix [[1, c], [c, 1]] with c = 1/sqrt(2) has eigenvalues 1 +/- c
    X = np.array([[2.0, 5.0], [0.0, 5.0]])
    c = 1 / np.sqrt(2)
    s1, s2 = np.sqrt(1 + c), np.sqrt(1 - c)
    assert observability_index(X, "min_sv") == pytest.approx(s2, rel=1e-12)
    assert observability_index(X, "min_sv") == pytest.approx(0.5411961001, rel=1e-9)
    # (s1 s2)^(1/2) / sqrt(2 rows) = (1/2)^(1/4) / 2^(1/2) = 2^(-3/4)
    assert observability_index(X, "det") == pytest.approx(2**-0.75, rel=1e-12)
    assert observability_index(X, "det") == pytest.approx(np.sqrt(s1 * s2) / np.sqrt(2))
    # s2 / s1 = sqrt((sqrt2 - 1) / (sqrt2 + 1)) = sqrt2 - 1
    assert observability_index(X, "condition") == pytest.approx(np.sqrt(2) - 1, rel=1e-12)


def test_indices_do_not_depend_on_parameter_units():
    X = np.random.default_rng(0).standard_normal((12, 4))
    Xu = X * np.array([1.0, 1e3, 1e-4, 25.4])
    for kind in INDEX_KINDS:
        assert observability_index(Xu, kind) == pytest.approx(observability_index(X, kind))


def test_indices_of_rank_deficient_jacobians_are_zero():
    wide = np.array([[1.0, 2.0, 3.0]])  # fewer rows than parameters
    zero_col = np.array([[1.0, 0.0], [2.0, 0.0]])
    for kind in INDEX_KINDS:
        assert observability_index(wide, kind) == 0.0
        assert observability_index(zero_col, kind) == 0.0
        assert observability_index(np.array([[1.0, 2.0], [1.0, 2.0]]), kind) < 1e-7


def test_observability_index_rejects_unknown_kind():
    with pytest.raises(ValueError, match="min_sv, det, condition"):
        observability_index(np.eye(2), "trace")


# -- optimal plans ----------------------------------------------------------------------


def test_optimal_plan_beats_the_best_of_20_random_plans(a4, candidates):
    nominal, base = a4
    plan = optimal_plan(nominal, candidates, 36, base, rng=np.random.default_rng(1))
    rng = np.random.default_rng(2)
    random_best = max(
        plan_index(nominal, candidates[rng.choice(len(candidates), 36, replace=False)], base)
        for _ in range(20)
    )
    assert plan.index > random_best
    assert plan.index > plan_index(nominal, thesis_plan(), base)
    # the record describes the plan it returns
    assert len(set(plan.indices)) == 36
    np.testing.assert_array_equal(plan.theta, candidates[list(plan.indices)])
    assert plan.index == pytest.approx(plan_index(nominal, plan.theta, base), rel=1e-12)
    assert plan.history[-1] == pytest.approx(plan.index, rel=1e-8)
    assert plan.params == tuple(base) and plan.kind == "det"


@pytest.mark.parametrize("kind", ["det", "min_sv"])
def test_exchange_passes_never_decrease_the_index(a4, candidates, kind):
    nominal, base = a4
    greedy = optimal_plan(nominal, candidates, 30, base, index=kind, exchange_passes=0)
    plan = optimal_plan(nominal, candidates, 30, base, index=kind, exchange_passes=3)
    assert greedy.passes == 0 and greedy.swaps == 0 and len(greedy.history) == 1
    assert plan.greedy_index == pytest.approx(greedy.index, rel=1e-8)
    assert np.all(np.diff(plan.history) > 0)
    assert len(plan.history) == plan.swaps + 1
    assert plan.index >= greedy.index


def test_plan_jacobian_rows_and_optimal_plan_input_checks(a4, candidates):
    nominal, base = a4
    X = plan_jacobian(nominal, thesis_plan(), base)
    assert X.shape == (36 * 3 * 3, len(base))
    with pytest.raises(ValueError, match="fewer than the 24 parameters"):
        optimal_plan(nominal, candidates, 2, base)
    with pytest.raises(ValueError, match=r"n: expected a whole number of postures in 1\.\.200"):
        optimal_plan(nominal, candidates, 201, base)
    with pytest.raises(ValueError, match="'nope' is not a site"):
        optimal_plan(nominal, candidates, 10, base, sites=("nope",))
    with pytest.raises(ValueError, match="index 99 out of range"):
        optimal_plan(nominal, candidates, 10, [99])
    with pytest.raises(ValueError, match=r"shape \(N, 4\)"):
        optimal_plan(nominal, candidates[:, :3], 10, base)


# -- held-out comparison ----------------------------------------------------------------


def test_compare_plans_on_the_a4(a4, candidates):
    nominal, base = a4
    truth = perturb(nominal, np.random.default_rng(5))
    lim = a4_limits()
    plans = {
        "thesis": thesis_plan(),
        "uniform": uniform_plan(np.random.default_rng(6), 36, lim),
        "optimal": optimal_plan(nominal, candidates, 36, base).theta,
    }
    scores = compare_plans(
        truth,
        nominal,
        plans,
        np.random.default_rng(7),
        noise=0.001 * IN,
        holdout_theta=uniform_plan(np.random.default_rng(8), 40, lim),
        repeats=2,
    )
    assert list(scores) == ["thesis", "uniform", "optimal"]
    for s in scores.values():
        assert s.converged and s.n_postures == 36 and len(s.holdout_rms_each) == 2
        assert np.isfinite([s.holdout_rms, s.fit_sigma, s.index]).all()
        # calibrated: far better than nominal, near the 0.001 in noise
        assert s.holdout_rms < 0.01 * s.holdout_rms_nominal
        assert 0.5 * 0.001 * IN < s.fit_sigma < 2 * 0.001 * IN
    assert scores["optimal"].index > scores["uniform"].index
    assert scores["optimal"].holdout_rms <= 1.5 * scores["uniform"].holdout_rms


def test_compare_plans_rejects_bad_input(a4):
    nominal, _ = a4
    hold = thesis_plan()[:5]
    plans = {"t": thesis_plan()}
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="noise"):
        compare_plans(nominal, nominal, plans, rng, noise=-1, holdout_theta=hold)
    with pytest.raises(ValueError, match="repeats"):
        compare_plans(nominal, nominal, plans, rng, noise=0.0, holdout_theta=hold, repeats=0)
    with pytest.raises(ValueError, match="plans: give at least one plan"):
        compare_plans(nominal, nominal, {}, rng, noise=0.0, holdout_theta=hold)
    with pytest.raises(ValueError, match=r"plan 'bad': expected joint variables of shape"):
        compare_plans(nominal, nominal, {"bad": hold[:, :2]}, rng, noise=0.0, holdout_theta=hold)
