"""SI inside the core: the one site Jacobian, the whitening, base selection, unit invariance.

- :func:`calib.kinematics.jacobian.site_jacobian` against central differences
  of :func:`site_positions` (R and P joints, shape, theta0, k, polynomial and
  site parameters), in metres per SI unit;
- the noise whitening against a covariance built independently (finite
  differences of the site positions with respect to the joint variables);
- ``calbench identifiability`` and ``calbench calibrate`` choosing the same
  base set with the ``--sigma-*`` options, and ``identify`` taking it;
- the same data in inches and in millimetres: the same SI estimates and the
  same RESULT.json after unit conversion.
"""

from __future__ import annotations

import contextlib
import io
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bench.cli.main import main
from calib.errors import CalibInputError
from calib.io import read_measurements, read_model, write_measurements, write_model
from calib.kinematics.chain import site_positions
from calib.kinematics.jacobian import site_jacobian
from calib.static.base import BaseSelection, select_base
from calib.static.identify import identify
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel, whitening_matrix
from calib.static.residuals import Problem
from calib.units import DEG, INCH, LENGTH_UNITS, MM
from tests.models import rprprr_random

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "bench" / "examples" / "a4"
MODEL, DATA = EXAMPLE / "model.toml", EXAMPLE / "data.csv"
HOLDOUT = EXAMPLE / "holdout.csv"


# -- site_jacobian against central differences ------------------------------------------


@pytest.fixture(scope="module")
def mixed():
    rng = np.random.default_rng(4)
    model = rprprr_random(rng)
    # one estimated site (its coordinates become parameters 55..57)
    s = model.sites[-1]
    model = replace(model, sites=(*model.sites[:-1], replace(s, estimate=True)))
    # readings: revolute in counts of ~1e-3 rad, prismatic of ~1e-4 m (rprprr_random's k)
    V = rng.uniform(-3000.0, 3000.0, (7, model.n_joints))
    return model, V


def _central(model, V, site, index, h):
    v = model.vector()
    up, dn = v.copy(), v.copy()
    up[index] += h
    dn[index] -= h
    return (
        site_positions(model.with_vector(up), V, site)
        - site_positions(model.with_vector(dn), V, site)
    ) / (2 * h)


def test_site_jacobian_matches_central_differences_for_every_parameter_kind(mixed):
    model, V = mixed
    kinds = {p.kind for p in model.parameters}
    assert kinds == {"shape", "theta0", "k", "poly", "site"}
    assert set(model.joints) == {"R", "P"}
    for site in (s.name for s in model.sites):
        J = site_jacobian(model, V, site)
        assert J.shape == (len(V), 3, len(model.parameters))
        for p in model.parameters:
            # a step that moves the joint by ~1e-6 rad or m, whatever the parameter
            vmax = np.max(np.abs(V[:, p.slot - 1])) if p.kind in ("k", "poly") else 1.0
            power = p.component if p.kind == "poly" else 1
            h = 1e-6 / vmax**power
            ref = _central(model, V, site, p.index, h)
            scale = max(np.max(np.abs(ref)), 1e-3)
            np.testing.assert_allclose(
                J[:, :, p.index], ref, rtol=0, atol=1e-7 * scale, err_msg=f"{site} {p.name}"
            )


def test_site_jacobian_selects_columns_by_index_or_name_and_one_site_per_posture(mixed):
    model, V = mixed
    names = [p.name for p in model.parameters if p.kind in ("theta0", "site")]
    idx = [model.parameter(n).index for n in names]
    full = site_jacobian(model, V, model.sites[0].name)
    np.testing.assert_array_equal(
        site_jacobian(model, V, model.sites[0].name, params=names), full[:, :, idx]
    )
    np.testing.assert_array_equal(
        site_jacobian(model, V, model.sites[0].name, params=idx), full[:, :, idx]
    )
    per = [model.sites[i % len(model.sites)].name for i in range(len(V))]
    J = site_jacobian(model, V, per)
    for q, s in enumerate(per):
        np.testing.assert_array_equal(J[q], site_jacobian(model, V[q : q + 1], s)[0])
    with pytest.raises(ValueError, match="one per posture"):
        site_jacobian(model, V, per[:-1])


def test_problem_jacobian_rows_are_the_site_jacobian_in_metres(mixed):
    model, V = mixed
    site = model.sites[1].name
    n = len(V)
    data = MeasurementSet(
        tuple(str(i) for i in range(n)), (site,) * n, V, site_positions(model, V, site)
    )
    prob = Problem(model, data, tuple(range(len(model.parameters))))
    X = prob.jacobian(prob.initial())
    np.testing.assert_allclose(X, site_jacobian(model, V, site).reshape(-1, X.shape[1]), rtol=1e-13)
    # residuals in metres: a 1 mm shift of every measured x is a 1e-3 residual
    shifted = replace(data, position=data.position + np.array([1e-3, 0.0, 0.0]))
    r = Problem(model, shifted, prob.estimate).residuals(prob.initial())
    np.testing.assert_allclose(r.reshape(-1, 3), np.tile([1e-3, 0, 0], (n, 1)), atol=1e-15)


# -- whitening: the servo term ----------------------------------------------------------


def test_whitening_matrix_whitens_the_covariance_with_the_servo_term():
    """``W Sigma W^T = I`` with ``Sigma`` built without calib's derivatives.

    ``Sigma_q = sigma_p^2 I + J_q diag(sigma_theta^2) J_q^T``, with ``J_q`` the
    derivatives of every site position of posture ``q`` with respect to the
    joint variables, by central differences of :func:`site_positions`.
    """
    model = read_model(MODEL)
    data = read_measurements(DATA, model)
    sig_p = 0.001 * INCH
    sig_j = np.array([0.01 * DEG, 0.02 * DEG, 0.0005 * INCH, 0.03 * DEG])
    prob = Problem(model, data, (0,))
    W = whitening_matrix(prob, prob.initial(), NoiseModel(sig_p, 0.0, sig_j)).toarray()
    _labels, posture, V = data.postures()
    theta = model.joint_values(V)
    n = len(prob.rows.point)
    Sigma = np.eye(n) * sig_p**2
    for q in range(len(V)):
        pts = np.flatnonzero(posture == q)
        rows = np.concatenate([np.flatnonzero(prob.rows.point == i) for i in pts])
        J = np.zeros((len(rows), model.n_joints))
        for j in range(model.n_joints):
            h = 1e-6
            tp, tm = theta[q].copy(), theta[q].copy()
            tp[j] += h
            tm[j] -= h
            Vp, Vm = model.readings_for(tp[None]), model.readings_for(tm[None])
            dp = [
                (site_positions(model, Vp, data.site[i]) - site_positions(model, Vm, data.site[i]))[
                    0
                ]
                / (2 * h)
                for i in pts
            ]
            J[:, j] = np.concatenate(dp)
        Sigma[np.ix_(rows, rows)] += (J * sig_j**2) @ J.T
    np.testing.assert_allclose(W @ Sigma @ W.T, np.eye(n), atol=1e-6)
    # the servo term matters here: the diagonal whitening alone is far from white
    D = np.eye(n) / sig_p
    assert np.max(np.abs(D @ Sigma @ D.T - np.eye(n))) > 1.0


# -- base selection ----------------------------------------------------------------------


SIGMA = ["--sigma-position", "0.001", "--sigma-joints", "0.5,0.5,0.002,0.5"]


def _run(argv):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(io.StringIO()):
        rc = main(argv)
    return rc, buf.getvalue()


def test_identifiability_and_calibrate_choose_the_same_base_set_with_declared_noise(tmp_path):
    rc, text = _run(["identifiability", str(MODEL), str(DATA), *SIGMA])
    assert rc == 0
    chosen = next(ln for ln in text.splitlines() if "a base set:" in ln).split(":", 1)[1].split()
    out = tmp_path / "R.json"
    rc, _ = _run(["calibrate", str(MODEL), str(DATA), "--out", str(out), "--quiet", *SIGMA])
    assert rc == 0
    r = json.loads(out.read_text())
    estimated = [p["name"] for p in r["parameters"] if p["estimated"]]
    assert estimated == chosen
    # the servo noise changes the weighting, so the choice is the noise-aware one
    model = read_model(MODEL)
    data = read_measurements(DATA, model)
    noise = NoiseModel(0.001 * INCH, 0.0, np.array([0.5 * DEG, 0.5 * DEG, 0.002 * INCH, 0.5 * DEG]))
    sel = select_base(model, data, noise=noise)
    assert list(sel.names) == chosen
    assert r["base_selection"]["rank"] == sel.rank


def test_identify_accepts_a_base_selection(tmp_path):
    model = read_model(MODEL)
    data = read_measurements(DATA, model)
    sel = select_base(model, data)
    assert isinstance(sel, BaseSelection)
    assert sel.rank == len(sel.indices) and set(sel.fixed).isdisjoint(sel.names)
    assert len(sel.indices) + len(sel.fixed) == len(model.parameters)
    res = identify(model, data, params=sel)
    auto = identify(model, data)
    assert res.estimated == auto.estimated == sel.indices
    np.testing.assert_array_equal(res.model.vector(), auto.model.vector())
    assert res.selection_note == auto.selection_note == sel.note


def test_identify_refuses_a_base_selection_made_with_other_options():
    model = read_model(MODEL)
    data = read_measurements(DATA, model)
    noise = NoiseModel(0.001 * INCH, 0.0, np.array([0.5 * DEG, 0.5 * DEG, 0.002 * INCH, 0.5 * DEG]))
    sel = select_base(model, data, noise=noise)
    assert identify(model, data, params=sel, noise=noise).estimated == sel.indices
    with pytest.raises(CalibInputError, match="noise declaration"):
        identify(model, data, params=sel)
    plain = select_base(model, data)
    with pytest.raises(CalibInputError, match="weights"):
        identify(model, data, params=plain, site_weights={"ball1": 4.0})
    other = read_measurements(HOLDOUT, model)
    with pytest.raises(CalibInputError, match="calibration points"):
        identify(model, other, params=plain)


# -- unit invariance -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def inch_and_mm(tmp_path_factory):
    d = tmp_path_factory.mktemp("units")
    model = read_model(MODEL)
    data = read_measurements(DATA, model)
    mm = replace(model, length_unit="mm")
    write_model(mm, d / "model_mm.toml")
    write_measurements(data, mm, d / "data_mm.csv")
    return d / "model_mm.toml", d / "data_mm.csv"


def test_same_data_in_inches_and_mm_give_the_same_estimates(inch_and_mm):
    m_in = read_model(MODEL)
    m_mm = read_model(inch_and_mm[0])
    assert m_mm.length_unit == "mm" and m_in.length_unit == "in"
    r_in = identify(m_in, read_measurements(DATA, m_in))
    r_mm = identify(m_mm, read_measurements(inch_and_mm[1], m_mm))
    assert r_in.estimated == r_mm.estimated
    assert len(r_in.iterations) == len(r_mm.iterations)
    np.testing.assert_allclose(r_mm.model.vector(), r_in.model.vector(), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(r_mm.std, r_in.std, rtol=1e-6)
    # SI statistics do not know the file unit
    assert r_mm.statistics.sigma_r == pytest.approx(r_in.statistics.sigma_r, rel=1e-9)


def test_result_json_in_inches_and_mm_agree_after_unit_conversion(inch_and_mm, tmp_path):
    out_in, out_mm = tmp_path / "in.json", tmp_path / "mm.json"
    assert _run(["calibrate", str(MODEL), str(DATA), "--out", str(out_in), "--quiet"])[0] == 0
    mm_args = [str(inch_and_mm[0]), str(inch_and_mm[1]), "--out", str(out_mm), "--quiet"]
    assert _run(["calibrate", *mm_args])[0] == 0
    a, b = json.loads(out_in.read_text()), json.loads(out_mm.read_text())
    f = LENGTH_UNITS["in"] / LENGTH_UNITS["mm"]  # mm per inch
    assert f == pytest.approx(INCH / MM)
    for key in ("sigma", "sigma_r", "s"):
        assert b[key] == pytest.approx(a[key] * f, rel=1e-8), key
    for key in ("ssq", "ssq_r"):
        assert b[key] == pytest.approx(a[key] * f**2, rel=1e-8), key
    for ia, ib in zip(a["iterations"], b["iterations"], strict=True):
        assert ib["ssq"] == pytest.approx(ia["ssq"] * f**2, rel=1e-7)
    assert a["rank"] == b["rank"] and a["redundant_groups"] == b["redundant_groups"]
    for pa, pb in zip(a["parameters"], b["parameters"], strict=True):
        assert pa["name"] == pb["name"] and pa["estimated"] == pb["estimated"]
        g = f if "in" in pa["unit"] and "mm" in pb["unit"] else 1.0
        assert pb["estimate"] == pytest.approx(pa["estimate"] * g, rel=1e-9, abs=1e-12)
        if pa["std"] is not None:
            assert pb["std"] == pytest.approx(pa["std"] * g, rel=1e-6)


# -- Marquardt: the absolute tolerances follow the unit of the residuals --------------------


def test_marquardt_runs_the_same_on_residuals_in_another_unit():
    """Residuals times ``c`` with ``residual_scale=c`` and ``ssq_floor * c^2``: same run.

    The SI fit's residuals are the thesis' file-unit ones times ``length_factor``;
    the stopping must not see the difference (the ``xtol`` test has an absolute
    part in the unit of the residuals).
    """
    from calib.static.marquardt import marquardt

    # parameters near zero: the absolute part of the xtol test decides when to stop
    t = np.linspace(0.0, 3.0, 40)
    y = 1e-5 * np.sin(7 * t)  # the solution is near x = 0

    def fun(x, c=1.0):
        Y = c * (y - (np.expm1(x[0] * t) + x[1] * t**2))
        X = c * np.column_stack([t * np.exp(x[0] * t), t**2])
        return Y, X

    c = INCH / MM  # e.g. inches -> millimetres
    kw = dict(max_iter=50, ftol=0.0, xtol=1e-2)
    a = marquardt(fun, np.array([0.01, 0.0]), ssq_floor=1e-30, **kw)
    assert a.status.name == "CONVERGED_XTOL"
    b = marquardt(
        lambda x: fun(x, c),
        np.array([0.01, 0.0]),
        ssq_floor=1e-30 * c**2,
        residual_scale=c,
        **kw,
    )
    assert a.status == b.status and len(a.iterations) == len(b.iterations)
    np.testing.assert_allclose(b.x, a.x, rtol=1e-12)
    np.testing.assert_allclose(
        [lg.ssq for lg in b.iterations], [lg.ssq * c**2 for lg in a.iterations], rtol=1e-10
    )
