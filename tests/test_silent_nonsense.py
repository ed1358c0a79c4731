"""No silent nonsense: data that cannot support the answer say so, or are refused.

- too few, too similar or zero-weight postures: the result says how many
  parameter directions the data determine against the model's structure
  (the rank of the same candidates at generic postures), which parameters
  are fixed at their initial values and why; no parameter or no degree of
  freedom left is an input error;
- residuals many times the declared noise, or (without a declaration) a
  large share of the measured positions' spread, are reported;
- thresholds and sigmas that make every rank 0, and overflow, are input
  errors found where they arise;
- the lab's static equilibrium reaches its tolerance or raises; simulated
  states are checked for NaN and inf.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from bench.cli.main import main
from bench.examples import A4_EXAMPLE_DIR
from calib.errors import CalibInputError
from calib.io import read_measurements, read_model
from calib.static.base import select_base
from calib.static.identify import identify
from calib.static.measurements import MeasurementSet
from calib.static.noise import NoiseModel
from calib.static.results import result_record

IN = 0.0254
CMA = 0.001 * IN
MODEL, DATA = A4_EXAMPLE_DIR / "model.toml", A4_EXAMPLE_DIR / "data.csv"


@pytest.fixture(scope="module")
def example():
    model = read_model(MODEL)
    return model, read_measurements(DATA, model)


def identical_postures(data: MeasurementSet, n: int = 12) -> MeasurementSet:
    """``n`` copies of the first posture's points under new labels."""
    first = np.flatnonzero(np.array(data.posture) == data.posture[0])
    idx = np.tile(first, n)
    return MeasurementSet(
        tuple(str(q + 1) for q in range(n) for _ in first),
        tuple(data.site[i] for i in idx),
        data.readings[idx],
        data.position[idx],
    )


# -- what the data determine ----------------------------------------------------------


def test_full_data_determine_what_the_structure_allows(example):
    model, data = example
    res = identify(model, data)
    d = res.determined
    # the reference: the rank of the 36 Appendix-B postures is the structural rank
    assert d.structural_rank == d.rank == res.identifiability.rank
    assert not d.deficient and d.warning() is None
    assert d.n_model == 38 and d.estimated == d.rank
    assert sum(len(g.names) for g in d.fixed) == 38 - d.rank
    assert all(g.structural for g in d.fixed)
    assert not any("determine only" in a for a in res.alerts)


@pytest.mark.parametrize("what", ["one posture", "two postures", "twelve identical"])
def test_too_few_or_identical_postures_are_reported(example, what):
    model, data = example
    if what == "twelve identical":
        few = identical_postures(data)
    else:
        few = data.subset(np.arange(3 if what == "one posture" else 6))
    full_rank = identify(model, data).determined.rank
    res = identify(model, few)
    d = res.determined
    assert d.structural_rank == full_rank
    # one pose of a rigid three-ball body: at most 6 directions, whatever the postures repeat
    assert d.rank <= (6 if what != "two postures" else 12) < full_rank
    assert d.deficient
    assert any(f"determine only {d.rank} of the {full_rank}" in a for a in res.alerts)
    assert any(not g.structural for g in d.fixed)
    rec = result_record(res)["determined"]
    assert rec["deficient"] is True and rec["rank"] == d.rank
    assert sum(len(g["names"]) for g in rec["fixed"]) == 38 - d.estimated


def test_identifiability_and_calibrate_warn_on_stderr(tmp_path, capsys, example):
    rows = DATA.read_text().splitlines()
    first = rows[1:4]
    same = [rows[0]] + [f"{q}{r[r.index(',') :]}" for q in range(1, 13) for r in first]
    path = tmp_path / "same.csv"
    path.write_text("\n".join(same) + "\n")
    assert main(["identifiability", str(MODEL), str(path)]) == 0
    assert "calbench: warning: the data determine only 6 of the" in capsys.readouterr().err
    out = tmp_path / "R.json"
    assert main(["calibrate", str(MODEL), str(path), "--out", str(out), "--quiet"]) == 0
    assert "calbench: warning: the data determine only 6 of the" in capsys.readouterr().err
    assert json.loads(out.read_text())["determined"]["deficient"] is True


def test_all_weights_zero_is_an_input_error(example):
    model, data = example
    zero = MeasurementSet(
        data.posture, data.site, data.readings, data.position, weight=np.zeros(len(data))
    )
    with pytest.raises(CalibInputError, match="determine no parameter"):
        select_base(model, zero)
    with pytest.raises(CalibInputError, match="determine no parameter"):
        identify(model, zero, params="1-3,43-46")


def test_no_degrees_of_freedom_left_is_an_input_error(example):
    model, data = example
    ball1 = data.subset(np.flatnonzero(np.array(data.site) == "ball1")[:3])  # 9 residuals
    w = np.array([1.0, 0.0, 0.0])  # two postures count for nothing: 3 of nonzero weight
    few = MeasurementSet(ball1.posture, ball1.site, ball1.readings, ball1.position, weight=w)
    # a1 b1 c1 move the one point along x, y, z: rank 3 on 3 residuals, nothing left
    with pytest.raises(CalibInputError, match="no degrees of freedom left: 3 residuals"):
        identify(model, few, params="1-3,43-46")
    # the statistics do not count zero-weight rows as degrees of freedom
    w = np.ones(len(data))
    w[:6] = 0.0
    part = MeasurementSet(data.posture, data.site, data.readings, data.position, weight=w)
    res = identify(model, part, params="1-3,43-46")
    assert res.statistics.dof == 3 * (len(data) - 6) - res.identifiability.rank


@pytest.mark.parametrize("rtol", [float("nan"), 2.0, 0.0, -1.0, 1.0])
def test_rank_threshold_outside_0_1_is_an_input_error(example, rtol):
    model, data = example
    with pytest.raises(CalibInputError, match=r"rank_rtol: expected a number in \(0, 1\)"):
        identify(model, data, rank_rtol=rtol)
    with pytest.raises(CalibInputError, match=r"rank_rtol: expected a number in \(0, 1\)"):
        identify(model, data, params="1-3,43-46", rank_rtol=rtol)
    with pytest.raises(CalibInputError, match=r"rank_rtol: expected a number in \(0, 1\)"):
        select_base(model, data, rank_rtol=rtol)


@pytest.mark.parametrize("sigma", [float("inf"), float("nan"), 0.0, -1e-6])
def test_noise_sigmas_must_be_finite_and_positive(sigma):
    with pytest.raises(ValueError, match="position standard deviation must be finite and > 0"):
        NoiseModel(position=sigma)
    with pytest.raises(ValueError, match="attitude standard deviation must be finite"):
        NoiseModel(position=1e-5, attitude=float("inf"))


def test_infinite_attitude_weight_is_an_input_error(example):
    model, data = example
    with pytest.raises(CalibInputError, match="attitude_weight: expected a finite number"):
        identify(model, data, attitude_weight=float("inf"))


@pytest.mark.parametrize("where", ["weight", "site_weights"])
def test_overflow_is_found_where_it_arises(example, where):
    model, data = example
    kw = {}
    if where == "weight":
        w = np.ones(len(data))
        w[7] = 1e300
        data = MeasurementSet(data.posture, data.site, data.readings, data.position, weight=w)
    else:
        kw = {"site_weights": {"ball1": 1e300}}
    with np.errstate(all="raise"):  # no overflow warning before the error
        with pytest.raises(CalibInputError, match="overflow"):
            identify(model, data, **kw)


# -- residuals against the noise --------------------------------------------------------


def test_residuals_many_times_the_declared_noise_are_reported():
    from tests.test_identify import a4_data

    nominal, _, data = a4_data(4, CMA)
    right = identify(nominal, data, noise=NoiseModel(position=CMA))
    # declared correctly: chi2/dof ~ 1 (s within 3 sd of 1 for 300 dof), no alert
    assert abs(right.statistics.s - 1) < 3 / np.sqrt(2 * right.statistics.dof)
    assert not any("times the declared noise" in a for a in right.alerts)
    wrong = identify(nominal, data, noise=NoiseModel(position=CMA / 10))
    assert any("times the declared noise" in a for a in wrong.alerts)


def test_swapped_reading_columns_are_reported(example):
    model, data = example
    swapped = MeasurementSet(data.posture, data.site, data.readings[:, [1, 0, 2, 3]], data.position)
    res = identify(model, swapped)
    assert any("spread of the measured positions" in a for a in res.alerts)
    assert not any("spread" in a for a in identify(model, data).alerts)


# -- physics that fails loudly ----------------------------------------------------------


def test_lab_equilibrium_under_an_absurd_load_raises():
    from bench.robot.a4 import a4_nominal, a4_posture_plan
    from bench.robot.statics import EquilibriumError
    from bench.static.lab import LBF, Load, a4_lab
    from bench.static.synthetic import perturb

    nominal = a4_nominal()
    truth = perturb(nominal, np.random.default_rng(1))
    lab = a4_lab(truth, nominal)
    V = nominal.readings_for(a4_posture_plan()[:2])
    rng = np.random.default_rng(0)
    # the thesis' 5 lb converges to the stated tolerance
    lab.site_positions(truth, V, rng, load=Load(np.array([5 * LBF, 0.0, 0.0])))
    with pytest.raises(EquilibriumError, match=r"1e\+05 N: largest generalized force .* 1e-10"):
        lab.site_positions(truth, V, rng, load=Load(np.array([1e5, 0.0, 0.0])))


def test_non_finite_states_raise():
    from bench.robot.statics import EquilibriumError, check_finite_state

    check_finite_state("x", np.zeros(3), np.ones(2), np.zeros((0, 4)))
    # NaN, inf, opposite infinities (whose sum is NaN), in a later array or a later row
    for bad in ([0.0, np.nan], [np.inf, 1.0], [np.inf, -np.inf], [[1.0, 2.0], [3.0, -np.inf]]):
        with pytest.raises(EquilibriumError, match="non-finite"):
            check_finite_state("shaker test rollout", np.ones(2), np.array(bad))


def test_an_absurd_transducer_slope_is_reported():
    """``k = 1e-300`` in a model built through the library (the model reader refuses
    it as implausible, tests/test_bad_inputs.py): the fit converges far from the data."""
    nominal = read_model(MODEL)
    k = nominal.k.copy()
    k[0] = 1e-300
    model = dataclasses.replace(nominal, k=k)
    res = identify(model, read_measurements(DATA, model))
    assert any("spread of the measured positions" in a for a in res.alerts)


def test_held_equilibrium_that_does_not_settle_raises():
    """The dynamic model's held equilibrium under a million-fold gravity does not settle."""
    from bench.dynamics.equilibrium import HOLD_TOLERANCE, hold_equilibrium
    from bench.dynamics.spec import dynamic_spec
    from bench.robot.a4 import a4_nominal
    from bench.robot.statics import EquilibriumError
    from bench.vibration.experiments import modal_posture

    m = dynamic_spec(a4_nominal(), theta=modal_posture()).compile()
    assert hold_equilibrium(m, modal_posture()).residual <= HOLD_TOLERANCE
    m.opt.gravity[:] = [0.0, 0.0, -9.81e6]
    with pytest.raises(EquilibriumError, match="held equilibrium"):
        hold_equilibrium(m, modal_posture())


def test_a_diverged_shaker_rollout_raises(monkeypatch):
    """The shaker test checks the rollout's states (here made NaN, as a diverged run gives)."""
    import bench.vibration.shaker_test as st
    from bench.dynamics import modal_posture
    from bench.robot.a4 import a4_nominal
    from bench.robot.statics import EquilibriumError
    from bench.vibration.rig import build_rig

    rig = build_rig(a4_nominal(), modal_posture(), orientation="A")
    lin = st.linear_model(rig)
    real = st.rollout.rollout

    def diverged(*args, **kwargs):
        state, sens = real(*args, **kwargs)
        state[:, -1, :] = np.nan
        return state, sens

    monkeypatch.setattr(st.rollout, "rollout", diverged)
    exc = st.Excitation(period_s=2.0, n_periods=1, n_realizations=1)
    with pytest.raises(EquilibriumError, match="shaker test rollout: the state became non-finite"):
        st.run_test(rig, exc, np.random.default_rng(0), lin=lin)
