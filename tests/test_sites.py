"""Measurement sites with unknown coordinates as parameters (numbers 55 on)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bench.robot.a4 import a4_nominal, a4_random_postures
from bench.static.synthetic import PerturbationSizes, measure_sites, perturb, readings_for_postures
from calib.io import read_model, write_model
from calib.static.identify import identify
from calib.static.residuals import Problem
from calib.static.results import position_errors, result_record

SIGMA = 0.025e-3  # m, per axis
MISPLACED = 0.3e-3  # m


def scara(n_sites: int = 3, estimate: bool = True):
    m = a4_nominal("mm", "deg")
    sites = tuple(replace(s, estimate=estimate) for s in m.sites[:n_sites])
    return replace(m, sites=sites)


def campaign(seed: int, noise: float, n: int = 40, *, n_sites: int = 3):
    rng = np.random.default_rng(seed)
    nominal = scara(n_sites)
    truth = perturb(nominal, rng, PerturbationSizes(site=MISPLACED))
    V = readings_for_postures(truth, a4_random_postures(rng, n))
    data = measure_sites(truth, V, rng, noise=noise)
    Vh = readings_for_postures(truth, a4_random_postures(rng, 200))
    held = measure_sites(truth, Vh, rng, noise=0.0)
    return nominal, truth, data, held


def distances(model):
    xyz = [s.xyz for s in model.sites]
    return np.array([np.linalg.norm(xyz[i] - xyz[j]) for i, j in ((0, 1), (1, 2), (0, 2))])


def test_site_parameters_are_numbered_from_55_in_file_order():
    m = scara()
    sites = [p for p in m.parameters if p.kind == "site"]
    assert [p.name for p in sites[:4]] == ["ball1.x", "ball1.y", "ball1.z", "ball2.x"]
    assert [p.number for p in sites] == list(range(55, 64))
    assert m.parameter("ball3.z").number == 63
    assert m.parameter(57).name == "ball1.z"


def test_exact_partials_of_site_coordinates():
    _nominal, truth, data, _ = campaign(1, 0.0, n=6)
    cols = tuple(p.index for p in truth.parameters if p.kind == "site")
    prob = Problem(truth, data, cols)
    X = prob.jacobian(prob.initial())
    Xn = prob.numeric_jacobian(prob.initial())
    assert np.max(np.abs(X - Xn)) < 1e-8 * np.max(np.abs(X))
    # a site's coordinates move only that site's rows, by the link's rotation
    assert np.count_nonzero(np.abs(X[:, 0]) > 0) == len(data) // 3 * 3


def test_verdict_for_one_site_on_the_end_effector():
    nominal, _, data, _ = campaign(2, 0.0, n_sites=1)
    res = identify(nominal, data, max_iter=1)
    assert any(
        "ball1 (slot 5): its position is not identifiable apart from the shape of slot 5" in line
        for line in res.selection_note.splitlines()
    )
    # the three coordinates and a5, b5, c5 share a three-dimensional null space
    names = ["ball1.x", "ball1.y", "ball1.z", "a5", "b5", "c5"]
    assert null_dimension(res.base_selection, names) == 3


def test_verdict_for_three_sites_and_their_share_in_the_base_set():
    nominal, _, data, _ = campaign(3, 0.0)
    res = identify(nominal, data, max_iter=1)
    assert (
        "ball1, ball2, ball3 (slot 5): the triangle they form (the distances between them) "
        "is identifiable; its pose relative to the frame of slot 5 is not (6 directions"
        in res.selection_note
    )
    names = [f"ball{i}.{a}" for i in (1, 2, 3) for a in "xyz"]
    # 9 coordinates with slot 5's shape: 6 rigid directions absorbed, not all 9
    slot5 = ["a5", "b5", "c5", "alpha5", "beta5", "gamma5"]
    assert null_dimension(res.base_selection, names + slot5) == 6
    chosen = [res.model.parameters[i].name for i in res.estimated]
    # the base set keeps what is identifiable of them: at least their triangle (3)
    assert sum(n.startswith("ball") for n in chosen) >= 3


def test_noise_free_recovery_of_sites_with_geometry_offsets_and_slopes():
    nominal, truth, data, held = campaign(4, 0.0)
    res = identify(nominal, data)
    assert res.converged
    # the identifiable combinations are recovered exactly: predictions of every site ...
    assert np.max(position_errors(res.model, held)) < 1e-9
    # ... and the triangle of the balls
    assert np.allclose(distances(res.model), distances(truth), atol=1e-10)


def test_noisy_site_estimates_within_three_standard_errors():
    nominal, truth, data, _ = campaign(5, SIGMA)
    base = identify(nominal, data, max_iter=1).estimated
    sites = [p.index for p in nominal.parameters if p.kind == "site"]
    # all nine coordinates estimated (a redundant set): the triangle is identifiable
    res = identify(nominal, data, params=sorted(set(base) | set(sites)))
    assert res.converged
    col = [res.estimated.index(i) for i in sites]
    cov = res.covariance[np.ix_(col, col)]
    xyz = res.model.vector()[sites].reshape(3, 3)
    d_true = distances(truth)
    for k, (i, j) in enumerate(((0, 1), (1, 2), (0, 2))):
        u = (xyz[i] - xyz[j]) / np.linalg.norm(xyz[i] - xyz[j])
        g = np.zeros(9)
        g[3 * i : 3 * i + 3], g[3 * j : 3 * j + 3] = u, -u
        std = np.sqrt(g @ cov @ g)
        err = np.linalg.norm(xyz[i] - xyz[j]) - d_true[k]
        assert abs(err) < 3 * std, (k, err, std)
        assert std < 0.01e-3
    # the misplacement changed the distances by tenths of a millimetre; the fit finds them
    assert np.max(np.abs(distances(nominal) - d_true)) > 0.1e-3


def null_dimension(report, names):
    """Unobservable directions that involve only the named parameters.

    ``dim(null space) - rank(null space rows of all other parameters)``.
    """
    others = [i for i, n in enumerate(report.names) if n not in set(names)]
    N = report.null_space
    s = np.linalg.svd(N[others], compute_uv=False)
    return N.shape[1] - int(np.sum(s > 1e-6))


def test_a4_like_scara_reaches_the_noise_floor_only_with_sites_estimated():
    nominal, _truth, data, held = campaign(6, SIGMA)
    res = identify(nominal, data)
    p, m = res.identifiability.rank, res.statistics.n_res
    floor = np.sqrt(3) * SIGMA * np.sqrt(p / m)
    rms = np.sqrt(np.mean(position_errors(res.model, held) ** 2))
    assert rms < 1.3 * floor
    fixed = identify(
        replace(nominal, sites=tuple(replace(s, estimate=False) for s in nominal.sites)), data
    )
    rms_fixed = np.sqrt(np.mean(position_errors(fixed.model, held) ** 2))
    assert rms_fixed > 0.3 * MISPLACED  # of the order of the misplacement
    assert rms_fixed > 10 * rms


def test_result_record_and_written_model_carry_the_site_estimates(tmp_path):
    nominal, _truth, data, _ = campaign(7, SIGMA)
    res = identify(nominal, data)
    rec = result_record(res)
    entries = {e["name"]: e for e in rec["parameters"]}
    assert entries["ball1.x"]["number"] == 55
    assert set(entries["ball2.y"]) == set(entries["a1"])
    est = [n for n, e in entries.items() if n.startswith("ball") and e["estimated"]]
    assert len(est) >= 3 and all(entries[n]["std"] is not None for n in est)
    assert rec["site_verdicts"] == list(res.site_notes)
    path = tmp_path / "calibrated.toml"
    write_model(res.model, path)
    back = read_model(path)
    assert all(s.estimate for s in back.sites)
    for a, b in zip(back.sites, res.model.sites, strict=True):
        assert np.allclose(a.xyz, b.xyz, rtol=0, atol=1e-15)
    assert entries["ball1.x"]["estimate"] == pytest.approx(back.site("ball1").xyz[0] * 1e3)
