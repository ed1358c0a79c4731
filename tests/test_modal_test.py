"""The modal test of the virtual A4 (bench.vibration.modal_test) against the model's eigenvalues.

Truth: the eigenvalues of the structure beyond the load cell linearized at
the modal posture (:func:`bench.vibration.modal_test.model_modes`); the
identification (:func:`identify_modes`) never sees it. Done-when of issue
12: all twelve modes within 1 % in frequency and 5 % in damping ratio.

The default test identifies from the exact FRFs of the two linearized rigs
(shaker D and C) with 2 % complex noise on 0.25 Hz lines (the simulated
test's median relative FRF error is 3 % at 0.125 Hz with four realizations);
the slow test runs ``calbench modal``'s own job for seeds 1-4.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from bench.dynamics import modal_posture
from bench.vibration.campaign import _truth, run_modal
from bench.vibration.modal_test import (
    MODAL_FORMAT,
    MODAL_ORIENTATIONS,
    ModalRecord,
    identify_modes,
    model_modes,
    rig_geometry,
)
from bench.vibration.rig import MODAL_LOCATIONS, build_rig
from bench.vibration.shaker_test import exact_inertance, linear_model
from calib.modal import mac

F_TOL, ZETA_TOL = 0.01, 0.05  # issue 12: 1 % in frequency, 5 % in damping ratio


def _errors(f_id, z_id, f_true, z_true):
    """Per true mode: relative frequency and damping errors of the nearest identified mode."""
    j = np.argmin(np.abs(f_id[None, :] - f_true[:, None]), axis=1)
    return f_id[j] / f_true - 1, z_id[j] / z_true - 1


@pytest.fixture(scope="module")
def exact_case():
    truth, _ = _truth(1)
    f = np.arange(5.0, 100.0 + 1e-9, 0.25)
    H, geoms = [], []
    for o in MODAL_ORIENTATIONS:
        rig = build_rig(truth, modal_posture(), orientation=o, accelerometers=MODAL_LOCATIONS)
        H.append(exact_inertance(rig, linear_model(rig), f))
        geoms.append(rig_geometry(rig))
    fm, zm, shapes = model_modes(truth)
    band = (fm >= 5) & (fm <= 100)
    return f, np.stack(H, axis=1), fm[band], zm[band], shapes[:, band], geoms


def test_all_twelve_modes_from_noisy_exact_frfs(exact_case):
    f, H, fm, zm, shapes, _ = exact_case
    assert fm.size == 12
    rng = np.random.default_rng(12)
    noise = rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)
    fit = identify_modes(f, H * (1 + 0.02 * noise / np.sqrt(2)), max_order=60)
    ef, ez = _errors(fit.model.frequencies_hz, fit.model.damping_ratio, fm, zm)
    assert fit.model.n_modes == 12
    assert np.max(np.abs(ef)) < F_TOL and np.max(np.abs(ez)) < ZETA_TOL
    # the shapes combined over both references against the model's, in the sensor frames
    M = mac(fit.mode_shapes, shapes)
    assert np.min(np.diag(M)) > 0.95
    assert fit.n_refs == 2 and fit.reference_significance.shape == (2, 12)


def test_geometry_of_the_references(exact_case):
    *_, geoms = exact_case
    for o, g in zip(MODAL_ORIENTATIONS, geoms, strict=True):
        assert g.node_ids[-1] == 1000 and g.names[-1] == f"driving point {o}"
        u = g.frames[-1][:, 0]  # push direction
        if o == "C":  # vertical, pushing down
            np.testing.assert_allclose(u, [0, 0, -1], atol=1e-12)
        else:  # D: oblique, horizontal
            assert abs(u[2]) < 1e-12
    np.testing.assert_allclose(geoms[0].coordinates[:20], geoms[1].coordinates[:20], atol=1e-3)


SEEDS = (1, 2, 3, 4)


@pytest.fixture(scope="module")
def command_runs(tmp_path_factory):
    """``calbench modal``'s job (run_modal, its defaults) for seeds 1-4."""
    out = {}
    for seed in SEEDS:
        path = tmp_path_factory.mktemp(f"modal-{seed}") / "modal.json"
        out[seed] = (path, run_modal(path, seed=seed))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_modal_command_job_identifies_all_twelve_modes(command_runs, seed):
    path, rec = command_runs[seed]
    saved = json.loads(path.read_text())
    assert saved["format"] == MODAL_FORMAT and ModalRecord.from_json(saved) == rec
    for key in ("frequencies_hz", "damping_ratio", "truth_frequencies_hz", "truth_damping_ratio"):
        assert len(saved[key]) >= 12
    fm, zm = np.array(rec.truth_frequencies_hz), np.array(rec.truth_damping_ratio)
    ef, ez = _errors(np.array(rec.frequencies_hz), np.array(rec.damping_ratio), fm, zm)
    assert fm.size == 12 and len(rec.frequencies_hz) == 12
    assert np.max(np.abs(ef)) < F_TOL, ef
    assert np.max(np.abs(ez)) < ZETA_TOL, ez
    assert len(rec.matches) == 12 and not rec.unmatched_truth_hz
    assert min(rec.mac) > 0.8
    assert all(r for r in rec.references) and len(rec.orders) == 12
    assert {r for refs in rec.references for r in refs} == set(MODAL_ORIENTATIONS)
    for name in ("frf-D.uff", "frf-C.npz", "stabilization.png", "mac.png"):
        assert (path.parent / f"modal-{name}").exists()


_README = re.compile(
    r"over seeds 1-4 all twelve modes, frequencies within (\S+) % and damping ratios within "
    r"(\S+) % of the eigenvalues \(medians (\S+) % and (\S+) %\), MAC at least (\S+)"
)


@pytest.mark.slow
def test_readme_states_the_modal_figures(command_runs):
    text = " ".join((Path(__file__).parents[1] / "README.md").read_text().split())
    m = _README.search(text)
    assert m, "README: the modal-test sentence is missing"
    ef, ez, macs = [], [], []
    for _, rec in command_runs.values():
        e1, e2 = _errors(
            np.array(rec.frequencies_hz),
            np.array(rec.damping_ratio),
            np.array(rec.truth_frequencies_hz),
            np.array(rec.truth_damping_ratio),
        )
        ef += list(np.abs(e1))
        ez += list(np.abs(e2))
        macs += [mm.mac for mm in rec.matches]
    assert m.group(1) == f"{100 * max(ef):.2f}"
    assert m.group(2) == f"{100 * max(ez):.1f}"
    assert m.group(3) == f"{100 * np.median(ef):.3f}"
    assert m.group(4) == f"{100 * np.median(ez):.2f}"
    assert m.group(5) == f"{np.floor(100 * min(macs)) / 100:.2f}"


def _bench_module():
    import importlib.util

    path = Path(__file__).parents[1] / "benchmarks" / "bench_modal.py"
    spec = importlib.util.spec_from_file_location("bench_modal", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_readme_benchmark_rows_against_sdypy(command_runs):
    pytest.importorskip("sdypy.EMA", reason="sdypy-EMA not installed (pip install sdypy-EMA)")
    bench = _bench_module()
    rows = {"calbench": [], "sdypy-EMA": []}
    for path, rec in command_runs.values():
        H, f = [], None
        for o in rec.orientations:
            d = np.load(path.parent / f"modal-frf-{o}.npz")
            f = d["freq_hz"][d["lines"]]
            H.append(d["H"][:, d["lines"]])
        fm, zm = np.array(rec.truth_frequencies_hz), np.array(rec.truth_damping_ratio)
        rows["calbench"].append(bench._score(rec.frequencies_hz, rec.damping_ratio, fm, zm))
        fs, zs = bench._sdypy(f, np.stack(H, axis=1), fm, rec.max_order)
        rows["sdypy-EMA"].append(bench._score(fs, zs, fm, zm))
    text = (Path(__file__).parents[1] / "README.md").read_text()
    for name, got in rows.items():
        found = sum(r[0] for r in got)
        ef = np.concatenate([r[1] for r in got])
        ez = np.concatenate([r[2] for r in got])
        row = (
            f"| {name} | {found}/48 | {100 * np.median(ef):.3f} % | "
            f"{100 * np.median(ez):.2f} % | {100 * np.max(ez):.1f} % |"
        )
        assert row in text, row
    # the done-when: at least as many modes as sdypy-EMA, lower median damping error
    c, s = rows["calbench"], rows["sdypy-EMA"]
    assert sum(r[0] for r in c) >= sum(r[0] for r in s)
    assert np.median(np.concatenate([r[2] for r in c])) < np.median(
        np.concatenate([r[2] for r in s])
    )
