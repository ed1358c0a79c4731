"""Identifiability analysis: rank, redundant groups, combinations and base set.

Hand-built Jacobians with seeded random columns make every expected verdict
known exactly; the real A4 checks the redundancies the thesis reports
(sections 2.3.5.3, 2.4, Appendix C).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bench.robot.a4 import a4_nominal, a4_posture_plan
from bench.static.synthetic import measure_sites, readings_for_postures
from calib.static.identifiability import analyze, format_combination
from calib.static.residuals import Problem

IN = 0.0254
DEG = np.pi / 180.0


def random_columns(n_rows: int, m: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal((n_rows, m))


def null_space_file_units(rep, factors: np.ndarray) -> np.ndarray:
    """The report's null space as parameter changes in file units, (m, m - rank).

    Scaled coordinates ``s_j = |X_j| p_j`` (SI), and ``p_j = f_j p_file_j``.
    """
    return rep.null_space / (rep.column_norms * factors)[:, None]


def assert_combinations_annihilate(rep, factors: np.ndarray, atol: float = 1e-9) -> None:
    """Every identifiable combination (file units) is blind to every null direction."""
    N = null_space_file_units(rep, factors)
    for g in rep.groups:
        idx = [rep.names.index(n) for n in g.names]
        for c in g.combinations:
            scale = np.max(np.abs(N[idx])) * np.max(np.abs(c))
            assert np.max(np.abs(c @ N[idx])) <= atol * scale


# -- format_combination ----------------------------------------------------------------


def test_format_combination_signs_unit_coefficients_and_zeros():
    assert format_combination(np.array([1.0, 1.0]), ("c2", "c3")) == "c2 + c3"
    assert format_combination(np.array([1.0, -1.0]), ("a", "b")) == "a - b"
    assert format_combination(np.array([-1.0, 2.0]), ("a", "b")) == "-a + 2 b"
    assert format_combination(np.array([1.0, 0.0, -0.27489]), ("a2", "b2", "theta01")) == (
        "a2 - 0.2749 theta01"
    )
    assert format_combination(np.array([0.0, 0.0]), ("a", "b")) == "0"
    assert format_combination(np.array([1.0, 1.23456]), ("a", "b"), digits=2) == "a + 1.2 b"


# -- hand-built Jacobians ----------------------------------------------------------------


def test_duplicate_columns_form_one_group_with_their_sum():
    X = random_columns(20, 5)
    X[:, 2] = X[:, 1]
    names = ("c1", "c2", "c3", "c4", "c5")
    rep = analyze(X, names)
    assert rep.rank == 4
    assert rep.identifiable.tolist() == [True, False, False, True, True]
    assert len(rep.groups) == 1
    g = rep.groups[0]
    assert g.names == ("c2", "c3")
    assert g.null_dimension == 1
    assert not g.no_effect
    np.testing.assert_allclose(g.combinations, [[1.0, 1.0]], atol=1e-12)
    assert g.describe() == "c2, c3: only c2 + c3 is identifiable"
    assert rep.redundant_groups == [["c2", "c3"]]
    assert "c2, c3: only c2 + c3 is identifiable" in rep.text()
    assert "numerical rank 4 of 5" in rep.text()


def test_negated_column_gives_a_difference():
    X = random_columns(20, 4, seed=1)
    X[:, 3] = -X[:, 0]
    rep = analyze(X, ("a", "b", "c", "d"))
    assert rep.rank == 3
    assert [g.names for g in rep.groups] == [("a", "d")]
    np.testing.assert_allclose(rep.groups[0].combinations, [[1.0, -1.0]], atol=1e-12)
    assert rep.groups[0].describe() == "a, d: only a - d is identifiable"


def test_doubled_column_coefficients_are_in_file_units():
    # X_b = 2 X_a: the data see p_a + 2 p_b in SI. With a in inches and b in
    # degrees (p = f p_file) that is f_a a + 2 f_b b, i.e. a + (2 f_b / f_a) b.
    # The SI null vector (2, -1) is (2 / f_a, -1 / f_b) in file units, and
    # 1 * 2 / f_a - (2 f_b / f_a) / f_b = 0.
    X = random_columns(20, 4, seed=2)
    X[:, 1] = 2.0 * X[:, 0]
    f = np.array([IN, DEG, 1.0, 1.0])
    rep = analyze(X, ("a", "b", "c", "d"), unit_factors=f)
    (g,) = rep.groups
    assert g.names == ("a", "b")
    expected = 2.0 * DEG / IN  # 1.374276...
    np.testing.assert_allclose(g.combinations, [[1.0, expected]], rtol=1e-10)
    assert g.describe() == "a, b: only a + 1.374 b is identifiable"
    null_file = np.array([2.0 / IN, -1.0 / DEG])
    assert abs(g.combinations[0] @ null_file) < 1e-9 * np.abs(null_file).max()
    assert_combinations_annihilate(rep, f)
    # without unit factors the same combination reads in SI
    rep_si = analyze(X, ("a", "b", "c", "d"))
    np.testing.assert_allclose(rep_si.groups[0].combinations, [[1.0, 2.0]], rtol=1e-10)
    assert rep_si.groups[0].describe() == "a, b: only a + 2 b is identifiable"


def test_zero_column_has_no_effect():
    X = random_columns(20, 4, seed=3)
    X[:, 1] = 0.0
    rep = analyze(X, ("a", "x", "c", "d"))
    assert rep.rank == 3
    assert rep.identifiable.tolist() == [True, False, True, True]
    (g,) = rep.groups
    assert g.names == ("x",)
    assert g.no_effect
    assert g.null_dimension == 1
    assert g.combinations.shape == (0, 1)
    assert g.describe() == "x: has no effect on the measured quantities"
    assert 1 not in rep.base


def test_independent_groups_are_not_merged():
    X = random_columns(30, 7, seed=4)
    X[:, 1] = X[:, 0]
    X[:, 4] = 3.0 * X[:, 3]
    X[:, 6] = 0.0
    names = ("a", "b", "c", "d", "e", "f", "g")
    rep = analyze(X, names)
    assert rep.rank == 4
    assert [g.names for g in rep.groups] == [("a", "b"), ("d", "e"), ("g",)]
    assert [g.null_dimension for g in rep.groups] == [1, 1, 1]
    np.testing.assert_allclose(rep.groups[0].combinations, [[1.0, 1.0]], atol=1e-10)
    np.testing.assert_allclose(rep.groups[1].combinations, [[1.0, 3.0]], rtol=1e-10)
    assert rep.groups[1].describe() == "d, e: only d + 3 e is identifiable"
    assert rep.groups[2].no_effect
    assert rep.identifiable.tolist() == [False, False, True, False, False, True, False]


def test_three_columns_one_null_vector_give_two_combinations():
    X = random_columns(20, 4, seed=5)
    X[:, 2] = X[:, 0] + X[:, 1]
    names = ("x1", "x2", "x3", "x4")
    rep = analyze(X, names)
    assert rep.rank == 3
    (g,) = rep.groups
    assert g.names == ("x1", "x2", "x3")
    assert g.null_dimension == 1
    assert g.combinations.shape == (2, 3)
    assert g.describe().startswith("x1, x2, x3: only 2 combinations are identifiable: ")
    # the null vector: dx1 = dx2 = 1, dx3 = -1 (X1 + X2 - X3 = 0)
    null = np.array([1.0, 1.0, -1.0])
    np.testing.assert_allclose(g.combinations @ null, 0.0, atol=1e-10)
    # two independent combinations, and in reduced row-echelon form
    assert np.linalg.matrix_rank(g.combinations) == 2
    np.testing.assert_allclose(g.combinations, [[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]], atol=1e-10)
    assert g.describe() == "x1, x2, x3: only 2 combinations are identifiable: x1 + x3; x2 + x3"
    assert_combinations_annihilate(rep, np.ones(4))


def test_verdict_is_invariant_under_a_change_of_units():
    X = random_columns(40, 8, seed=6)
    X[:, 2] = X[:, 1]
    X[:, 5] = X[:, 3] - 0.5 * X[:, 4]
    names = tuple(f"p{j}" for j in range(8))
    f = np.array([IN, IN, DEG, 1.0, DEG, IN, 1e-3, 1.0])
    rep = analyze(X, names, unit_factors=f)
    # new units: q = p / g, so dY/dq = X g, and the file value p_file = p / f
    # is q * g / f: the unit factors become f / g
    g = 10.0 ** np.random.default_rng(7).uniform(-3, 3, 8)
    rep2 = analyze(X * g, names, unit_factors=f / g)
    assert rep2.rank == rep.rank == 6
    assert rep2.identifiable.tolist() == rep.identifiable.tolist()
    assert rep2.redundant_groups == rep.redundant_groups == [["p1", "p2"], ["p3", "p4", "p5"]]
    assert rep2.base == rep.base
    for g1, g2 in zip(rep.groups, rep2.groups, strict=True):
        assert g1.null_dimension == g2.null_dimension
        np.testing.assert_allclose(g2.combinations, g1.combinations, rtol=1e-8, atol=1e-10)
        assert g2.describe() == g1.describe()
    np.testing.assert_allclose(rep2.singular_values, rep.singular_values, rtol=1e-10, atol=1e-12)
    assert rep2.condition_number == pytest.approx(rep.condition_number, rel=1e-10)
    assert_combinations_annihilate(rep, f)
    assert_combinations_annihilate(rep2, f / g)


def test_verdict_is_invariant_under_widely_different_column_scales():
    """A parameter's column can be 1e15 times another's (a ``V ** 3`` transducer term
    in encoder counts against a tilt in rad); scaling must not turn it into "no effect"."""
    X = random_columns(20, 4, seed=8)
    X[:, 3] = X[:, 2]
    rep = analyze(X, ("a", "b", "c", "d"))
    g = np.array([1.0, 1e15, 1.0, 1.0])
    rep2 = analyze(X * g, ("a", "b", "c", "d"))
    assert rep2.rank == rep.rank == 3
    assert rep2.identifiable.tolist() == rep.identifiable.tolist() == [True, True, False, False]
    assert [gr.describe() for gr in rep2.groups] == ["c, d: only c + d is identifiable"]


def test_base_set_is_full_rank_and_ties_follow_preference():
    X = random_columns(20, 5, seed=9)
    X[:, 2] = X[:, 1]
    names = ("c1", "c2", "c3", "c4", "c5")
    for pref, kept, dropped in (
        (np.array([0, 1, 2, 3, 4]), 1, 2),
        (np.array([0, 2, 1, 3, 4]), 2, 1),
        (np.array([4, 0, 3, 1, 2]), 1, 2),
        (np.array([0, 4, 3, 2, 1]), 2, 1),
    ):
        rep = analyze(X, names, preference=pref)
        assert len(rep.base) == rep.rank == 4
        assert kept in rep.base and dropped not in rep.base
        assert rep.base == tuple(sorted(rep.base))
        assert np.linalg.matrix_rank(X[:, list(rep.base)]) == 4
        assert rep.base_names() == tuple(names[i] for i in rep.base)
    # default preference is column order: the first of the pair is kept
    assert analyze(X, names).base == (0, 1, 3, 4)


def test_base_set_of_a_group_of_three():
    X = random_columns(20, 4, seed=10)
    X[:, 2] = X[:, 0] + X[:, 1]
    rep = analyze(X, ("x1", "x2", "x3", "x4"), preference=np.array([3, 1, 0, 2]))
    assert len(rep.base) == 3
    assert np.linalg.matrix_rank(X[:, list(rep.base)]) == 3
    # all scaled columns have unit norm: the first pivot is a tie, won by x3
    assert 2 in rep.base


def test_condition_number_and_min_singular_value_match_numpy():
    X = random_columns(25, 6, seed=11) * np.array([1e-3, 1.0, 50.0, 2.0, 1e4, 0.1])
    X[:, 5] = X[:, 0] * 7.0
    rep = analyze(X, tuple("abcdef"))
    Xs = X / np.linalg.norm(X, axis=0)
    s = np.linalg.svd(Xs, compute_uv=False)
    assert rep.rank == 5
    np.testing.assert_allclose(rep.singular_values, s, rtol=1e-10, atol=1e-12)
    assert rep.min_singular_value == pytest.approx(s[4], rel=1e-10)
    assert rep.condition_number == pytest.approx(s[0] / s[4], rel=1e-10)
    np.testing.assert_allclose(rep.column_norms, np.linalg.norm(X, axis=0), rtol=1e-14)
    assert rep.n_rows == 25 and rep.n_params == 6
    # full rank: the condition number is that of the whole scaled matrix
    full = analyze(X[:, :5], tuple("abcde"))
    s5 = np.linalg.svd(X[:, :5] / np.linalg.norm(X[:, :5], axis=0), compute_uv=False)
    assert full.rank == 5 and full.groups == ()
    assert full.condition_number == pytest.approx(s5[0] / s5[-1], rel=1e-10)
    assert full.identifiable.all()


def test_wide_matrix():
    X = random_columns(3, 6, seed=12)
    rep = analyze(X, tuple("abcdef"))
    assert rep.rank == 3
    assert rep.n_rows == 3 and rep.n_params == 6
    assert rep.null_space.shape == (6, 3)
    assert not rep.identifiable.any()
    (g,) = rep.groups
    assert g.names == tuple("abcdef")
    assert g.null_dimension == 3
    assert g.combinations.shape == (3, 6)
    assert g.describe().startswith("a, b, c, d, e, f: only 3 combinations are identifiable: ")
    # each combination is a row of X (in scaled terms): in the row space of X
    np.testing.assert_allclose(X @ null_space_file_units(rep, np.ones(6)), 0.0, atol=1e-12)
    assert_combinations_annihilate(rep, np.ones(6))
    assert len(rep.base) == 3
    assert np.linalg.matrix_rank(X[:, list(rep.base)]) == 3
    s = np.linalg.svd(X / np.linalg.norm(X, axis=0), compute_uv=False)
    np.testing.assert_allclose(rep.singular_values[:3], s, rtol=1e-10)
    np.testing.assert_allclose(rep.singular_values[3:], 0.0)
    assert rep.condition_number == pytest.approx(s[0] / s[2], rel=1e-10)


def test_names_must_match_columns():
    with pytest.raises(ValueError, match="one per Jacobian column"):
        analyze(random_columns(5, 3), ("a", "b"))


# -- the real A4 -------------------------------------------------------------------------


def a4_report(length_unit: str = "in", angle_unit: str = "deg", poly_degree: int = 0):
    model = a4_nominal(length_unit, angle_unit)
    if poly_degree:
        model = replace(model, poly=np.zeros((4, poly_degree)))
    V = readings_for_postures(model, a4_posture_plan())
    data = measure_sites(model, V, np.random.default_rng(0), noise=0.0)
    prob = Problem(model, data, tuple(range(len(model.parameters))))
    X = prob.jacobian(prob.initial(), "exact")
    f = model.unit_factors()
    return model, X, analyze(X, model.parameter_names, unit_factors=f)


@pytest.fixture(scope="module")
def a4():
    return a4_report()


def group_of(rep, name):
    (g,) = [g for g in rep.groups if name in g.names]
    return g


def test_a4_redundancies(a4):
    model, X, rep = a4
    assert rep.n_params == 38
    assert rep.n_rows == 36 * 3 * 3
    assert rep.rank == 24
    g_c = group_of(rep, "c2")
    assert g_c.names == ("c1", "c2", "c3", "c4", "c5", "theta03")
    assert [format_combination(c, g_c.names) for c in g_c.combinations] == [
        "c1 + c2 + c3 + c4 + c5 + theta03"
    ]
    assert g_c.describe() == (
        "c1, c2, c3, c4, c5, theta03: only c1 + c2 + c3 + c4 + c5 + theta03 is identifiable"
    )
    assert group_of(rep, "alpha1") is group_of(rep, "theta01")
    g_b = group_of(rep, "b3")
    assert g_b.names == ("b3", "b4")
    assert g_b.describe() == "b3, b4: only b3 + b4 is identifiable"
    # everything outside the groups is identifiable, nothing "has no effect"
    grouped = {n for g in rep.groups for n in g.names}
    assert [n for n, ok in zip(rep.names, rep.identifiable, strict=True) if not ok] == [
        n for n in rep.names if n in grouped
    ]
    assert not any(g.no_effect for g in rep.groups)
    assert sum(len(g.names) - len(g.combinations) for g in rep.groups) == 38 - 24
    assert_combinations_annihilate(rep, model.unit_factors(), atol=1e-7)
    # the base set carries the rank
    assert len(rep.base) == 24
    Xs = X / rep.column_norms
    assert np.linalg.matrix_rank(Xs[:, list(rep.base)], tol=1e-8) == 24


def test_a4_verdict_does_not_depend_on_units(a4):
    model, _, rep = a4
    model_mm, _, rep_mm = a4_report("mm", "rad")
    assert rep_mm.rank == rep.rank
    assert rep_mm.redundant_groups == rep.redundant_groups
    assert rep_mm.identifiable.tolist() == rep.identifiable.tolist()
    assert rep_mm.base == rep.base
    np.testing.assert_allclose(rep_mm.singular_values, rep.singular_values, rtol=1e-9, atol=1e-12)
    # combinations convert: c_file * (SI per file unit) is the same SI combination
    f_in, f_mm = model.unit_factors(), model_mm.unit_factors()
    for g1, g2 in zip(rep.groups, rep_mm.groups, strict=True):
        idx = [rep.names.index(n) for n in g1.names]
        for c1, c2 in zip(g1.combinations, g2.combinations, strict=True):
            si1, si2 = c1 / f_in[idx], c2 / f_mm[idx]
            lead = np.flatnonzero(si1)[0]
            np.testing.assert_allclose(si2 / si2[lead], si1 / si1[lead], rtol=1e-7, atol=1e-9)


def test_a4_with_cubic_transducer_terms_keeps_the_geometry():
    """Columns of ``V ** 3`` terms (encoder counts, ~1e14) dwarf those of the angles by a
    factor of ~1e17; the unit-independent verdict must still see every geometric
    parameter. The redundancies of the geometry are those without the polynomial terms."""
    _, _, rep0 = a4_report()
    _, _, rep = a4_report(poly_degree=2)
    assert not any(g.no_effect for g in rep.groups)
    assert rep.identifiable[:38].tolist() == rep0.identifiable.tolist()
    assert group_of(rep, "b3").describe() == "b3, b4: only b3 + b4 is identifiable"
