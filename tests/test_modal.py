"""Modal extraction (calib.modal) on the exact FRFs of a 4-DOF chain with two close modes.

The reference is a chain ground - k1 - m1 - k2 - m2 - k3 - m3 - k4 - m4 -
k5 - ground with a damper parallel to each spring (not proportional to
M or K, so the modes are slightly complex), modes near 14, 52, 56 and 88 Hz
with 0.6 to 3.9 % damping; the 52 and 56 Hz modes overlap (half-power
bandwidths of 1.6 and 1.7 Hz). A force on mass 1 drives it; the outputs are
the accelerations of the four masses, computed from the state space
``x' = A x + B f``, ``a = C_a x + D_a f`` on a 0.125 Hz grid from 2 to
120 Hz. The exact poles and receptance residues come from the eigenvectors
of ``A``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from calib.frf.forms import convert_frf
from calib.modal import (
    ModalModel,
    StabilizationDiagram,
    extract_modes,
    frequency_damping,
    lscf_poles,
    lsfd_residues,
    mac,
    select_poles,
    stabilization,
)
from calib.modal.lscf import LSCFEstimator
from calib.modal.model import poles_from
from calib.modal.refine import refine_poles

MASSES = np.array([2.0, 1.0, 1.5, 1.0])  # [kg]
SPRINGS = np.array([2.036e5, 2.09e4, 1.534e5, 8.77e4, 9.03e3])  # [N/m]
DAMPERS = np.array([20.0, 2.5, 25.0, 5.0, 1.5])  # [N s/m]
FREQ = np.arange(2.0, 120.0 + 1e-9, 0.125)  # [Hz]


def _chain(v: np.ndarray) -> np.ndarray:
    """Stiffness (or damping) matrix of the chain, elements v[0] .. v[4]."""
    K = np.diag(v[:-1] + v[1:])
    K -= np.diag(v[1:-1], 1) + np.diag(v[1:-1], -1)
    return K


def _state_space(damping: np.ndarray):
    Minv = np.diag(1.0 / MASSES)
    K = _chain(SPRINGS)
    A = np.block([[np.zeros((4, 4)), np.eye(4)], [-Minv @ K, -Minv @ damping]])
    B = np.concatenate([np.zeros(4), Minv[:, 0]])[:, None]
    return A, B


def _inertance(A, B, freq_hz) -> np.ndarray:
    Ca, Da = A[4:], B[4:]
    jw = 2j * np.pi * freq_hz
    X = np.linalg.solve(jw[:, None, None] * np.eye(8) - A, np.broadcast_to(B, (jw.size, 8, 1)))
    return (Ca @ X + Da)[:, :, 0].T  # (4, n_freq)


def _exact_modes(A, B):
    """Poles [rad/s] (Im > 0) and receptance residues (4, 4) from the eigenvectors."""
    lam, V = np.linalg.eig(A)
    W = np.linalg.inv(V)
    up = np.flatnonzero(lam.imag > 0)
    up = up[np.argsort(np.abs(lam[up]))]
    residues = V[:4, up] * (W[up] @ B)[:, 0]
    return lam[up], residues


A_SYS, B_SYS = _state_space(_chain(DAMPERS))
H_ACC = _inertance(A_SYS, B_SYS, FREQ)
POLES, RESIDUES = _exact_modes(A_SYS, B_SYS)
F_EXACT, ZETA_EXACT = frequency_damping(POLES)


def _noisy(H: np.ndarray, level: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal(H.shape) + 1j * rng.standard_normal(H.shape)
    return H * (1 + level * noise / np.sqrt(2))


@pytest.fixture(scope="module")
def exact_fit():
    return extract_modes(FREQ, H_ACC, f_min=2.0, f_max=120.0)


@pytest.fixture(scope="module")
def noisy_fit():
    return extract_modes(FREQ, _noisy(H_ACC, 0.01, seed=7), f_min=2.0, f_max=120.0)


def test_reference_system():
    np.testing.assert_allclose(F_EXACT, [14.0, 52.0, 56.0, 88.0], rtol=2e-3)
    assert np.all((ZETA_EXACT > 0.005) & (ZETA_EXACT < 0.04))
    # the inertance tends to 1/m1 = 0.5 at the driving point far above the modes
    far = _inertance(A_SYS, B_SYS, np.array([1e5]))
    assert abs(far[0, 0] - 0.5) < 1e-4


def test_noise_free_modes(exact_fit):
    model = exact_fit.model
    assert model.n_modes == 4, exact_fit.message
    np.testing.assert_allclose(model.frequencies_hz, F_EXACT, rtol=1e-4)  # 0.01 %
    np.testing.assert_allclose(model.damping_ratio, ZETA_EXACT, rtol=1e-2)  # 1 %
    # measured: 3e-8 and 2e-6 relative
    np.testing.assert_allclose(model.frequencies_hz, F_EXACT, rtol=1e-6)
    np.testing.assert_allclose(model.damping_ratio, ZETA_EXACT, rtol=1e-4)
    np.testing.assert_allclose(
        model.mode_shapes, RESIDUES, rtol=1e-4, atol=1e-6 * abs(RESIDUES).max()
    )
    assert np.all(np.diag(mac(model.mode_shapes, RESIDUES)) > 1 - 1e-9)


def test_synthesis_reproduces_the_frfs(exact_fit):
    H = exact_fit.model.synthesize(FREQ)
    assert np.linalg.norm(H - H_ACC) / np.linalg.norm(H_ACC) < 1e-6
    # and in receptance form, from the same model
    H_rec = exact_fit.model.synthesize(FREQ, frf_form="receptance")
    H_rec_exact = convert_frf(H_ACC, FREQ, from_form="inertance", to_form="receptance")
    assert np.linalg.norm(H_rec - H_rec_exact) / np.linalg.norm(H_rec_exact) < 1e-6


def test_noisy_modes(noisy_fit):
    model = noisy_fit.model
    assert model.n_modes == 4, noisy_fit.message
    np.testing.assert_allclose(model.frequencies_hz, F_EXACT, rtol=5e-3)  # 0.5 %
    assert np.all(np.diag(mac(model.mode_shapes, RESIDUES)) > 0.99)
    # measured on this seed: 1.5e-4 in frequency, 1.2 % in damping, MAC > 0.9999
    np.testing.assert_allclose(model.frequencies_hz, F_EXACT, rtol=5e-4)
    np.testing.assert_allclose(model.damping_ratio, ZETA_EXACT, rtol=5e-2)


def test_receptance_input_gives_the_same_poles(exact_fit):
    H_rec = convert_frf(H_ACC, FREQ, from_form="inertance", to_form="receptance")
    fit = extract_modes(FREQ, H_rec, f_min=2.0, f_max=120.0, frf_form="receptance")
    assert fit.model.frf_form == "receptance"
    np.testing.assert_allclose(fit.model.frequencies_hz, exact_fit.model.frequencies_hz, rtol=1e-7)
    np.testing.assert_allclose(fit.model.damping_ratio, exact_fit.model.damping_ratio, rtol=1e-4)
    H = fit.model.synthesize(FREQ, frf_form="inertance")
    assert np.linalg.norm(H - H_ACC) / np.linalg.norm(H_ACC) < 1e-6
    # lscf_poles converts to one internal form: the same physical poles whatever the input
    # form, up to rounding (which sets the extra poles of an over-specified noise-free model
    # and moves the physical ones by about 1e-7)
    p_acc = _nearest(lscf_poles(FREQ, H_ACC, order=24), POLES)
    p_rec = _nearest(lscf_poles(FREQ, H_rec, order=24, frf_form="receptance"), POLES)
    np.testing.assert_allclose(p_rec, p_acc, rtol=1e-6)


def _nearest(poles: np.ndarray, targets: np.ndarray) -> np.ndarray:
    return poles[np.argmin(abs(poles[:, None] - targets[None]), axis=0)]


def test_lscf_poles_of_one_order():
    poles = lscf_poles(FREQ, H_ACC, order=16)
    assert np.all(poles.imag > 0) and poles.size <= 8
    np.testing.assert_allclose(_nearest(poles, POLES), POLES, rtol=1e-5)  # measured 2e-6


def test_stabilization_diagram_and_selection():
    diagram = stabilization(FREQ, _noisy(H_ACC, 0.01, seed=3), range(2, 41, 2))
    assert isinstance(diagram, StabilizationDiagram)
    assert diagram.poles.shape == diagram.order.shape == diagram.run.shape
    assert np.all(diagram.stable <= diagram.stable_freq)
    for f_n in F_EXACT:  # every mode is tracked stable from order 10 up to 40
        near = np.abs(diagram.frequencies_hz - f_n) < 0.01 * f_n
        assert np.max(diagram.run[near & (diagram.order == 40)]) >= 15
    poles = select_poles(diagram)
    np.testing.assert_allclose(frequency_damping(poles)[0], F_EXACT, rtol=1e-3)
    assert select_poles(diagram, f_min=40.0, f_max=70.0).size == 2
    assert select_poles(diagram, min_stable=25).size == 0  # longer than the diagram


def test_lsfd_with_exact_poles_and_residuals():
    model = lsfd_residues(FREQ, H_ACC, POLES, frf_form="inertance")
    np.testing.assert_allclose(model.mode_shapes, RESIDUES, rtol=1e-8)
    assert np.all(np.abs(model.lower_residual) < 1e-8)
    # fit only the 52 and 56 Hz modes in 40-70 Hz: the residuals stand in for the others
    band = (FREQ >= 40) & (FREQ <= 70)
    f, H = FREQ[band], H_ACC[:, band]
    with_res = lsfd_residues(f, H, POLES[1:3])
    without = lsfd_residues(f, H, POLES[1:3], lower_residual=False, upper_residual=False)
    err = [np.linalg.norm(m.synthesize(f) - H) / np.linalg.norm(H) for m in (with_res, without)]
    assert err[0] < 0.1 * err[1]
    assert np.all(without.lower_residual == 0) and np.all(without.upper_residual == 0)
    # the lower residual is the inverse mass of the 14 Hz mode seen as rigid: positive at the
    # driving point, the upper residual the compliance of the 88 Hz mode
    assert with_res.lower_residual[0] > 0 and with_res.upper_residual[0] > 0


def test_mass_normalized_shapes_with_proportional_damping():
    K = _chain(SPRINGS)
    A, B = _state_space(2e-5 * K)
    H = _inertance(A, B, FREQ)
    fit = extract_modes(FREQ, H, f_min=2.0, f_max=120.0)
    phi = fit.model.mass_normalized_shapes(0)
    _, vec = np.linalg.eigh(np.diag(MASSES**-0.5) @ K @ np.diag(MASSES**-0.5))
    phi_exact = np.diag(MASSES**-0.5) @ vec  # mass-normalized: phi^T M phi = I
    assert np.max(np.abs(phi.imag)) < 1e-6
    sign = np.sign(phi.real[0] * phi_exact[0])
    np.testing.assert_allclose(phi.real * sign, phi_exact, atol=1e-6)


def test_mac():
    phi = RESIDUES
    m = mac(phi, phi)
    np.testing.assert_allclose(np.diag(m), 1.0, rtol=1e-12)
    np.testing.assert_allclose(m, m.T, rtol=1e-12)
    assert np.all((m >= 0) & (m <= 1 + 1e-12))
    # insensitive to complex scaling of the columns
    np.testing.assert_allclose(mac(phi * np.array([2j, -3, 0.5 + 1j, 1e-6]), phi), m, rtol=1e-10)
    assert mac(phi[:, 0], phi[:, 1]).shape == (1, 1)
    with pytest.raises(ValueError, match="phi_a, phi_b"):
        mac(phi, phi[:3])
    with pytest.raises(ValueError, match="non-zero"):
        mac(np.zeros(4), phi)


def test_lscf_poles_of_real_roots_are_finite_not_nan():
    # a first-order low-pass: at order 2 both denominator roots are real, which made
    # np.roots return a real array and np.log give NaN (with a RuntimeWarning)
    f = np.linspace(1.0, 100.0, 200)
    H = (1.0 / (1.0 + 1j * f / 10.0))[None]
    est = LSCFEstimator(f, H, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s = est.poles(2)
        assert lscf_poles(f, H, order=2, frf_form="mobility").size == 0  # no conjugate pair
    assert s.dtype == complex and s.size == 2 and np.all(np.isfinite(s))
    z = np.exp(s * est.Ts)  # back to the z-domain roots: real
    np.testing.assert_allclose(z.imag, 0.0, atol=1e-12 * np.max(np.abs(z)))
    neg = z.real < 0
    assert neg.any()  # a negative real root maps to Im(s) = pi / Ts, not NaN
    np.testing.assert_allclose(s[neg].imag, np.pi / est.Ts, rtol=1e-12)


def test_convert_frf_round_trip():
    H_mob = convert_frf(H_ACC, FREQ, from_form="inertance", to_form="mobility")
    w = 2 * np.pi * FREQ
    np.testing.assert_allclose(H_mob, H_ACC / (1j * w), rtol=1e-14)
    back = convert_frf(H_mob, FREQ, from_form="mobility", to_form="inertance")
    np.testing.assert_allclose(back, H_ACC, rtol=1e-14)


def test_modal_model_validation():
    ok = dict(
        frequencies_hz=[10.0],
        damping_ratio=[0.01],
        mode_shapes=[[1.0 + 1j], [2.0]],
        lower_residual=[0.0, 0.0],
        upper_residual=[0.0, 0.0],
    )
    model = ModalModel(**ok)
    np.testing.assert_allclose(frequency_damping(model.poles), ([10.0], [0.01]), rtol=1e-14)
    with pytest.raises(ValueError, match="damping_ratio"):
        ModalModel(**{**ok, "damping_ratio": [-0.01]})
    with pytest.raises(ValueError, match="mode_shapes"):
        ModalModel(**{**ok, "mode_shapes": [1.0, 2.0]})
    with pytest.raises(ValueError, match="lower_residual"):
        ModalModel(**{**ok, "lower_residual": [0.0]})
    with pytest.raises(ValueError, match="frf_form"):
        ModalModel(**{**ok, "frf_form": "compliance"})


def test_bad_inputs():
    with pytest.raises(ValueError, match="H: expected shape"):
        lscf_poles(FREQ, H_ACC[:, :-1], order=10)
    with pytest.raises(ValueError, match="freq_hz"):
        lscf_poles(np.r_[0.0, FREQ[1:]], H_ACC, order=10)
    with pytest.raises(ValueError, match="order"):
        lscf_poles(FREQ, H_ACC, order=0)
    with pytest.raises(ValueError, match="frf_form"):
        lscf_poles(FREQ, H_ACC, order=10, frf_form="compliance")
    bad = H_ACC.copy()
    bad[1, 5] = np.nan
    with pytest.raises(ValueError, match="H: expected finite"):
        stabilization(FREQ, bad, range(2, 11, 2))
    with pytest.raises(ValueError, match="orders"):
        stabilization(FREQ, H_ACC, [10, 8])
    with pytest.raises(ValueError, match="poles"):
        lsfd_residues(FREQ, H_ACC, POLES.conj())
    with pytest.raises(ValueError, match="f_min, f_max"):
        extract_modes(FREQ, H_ACC, f_min=200.0, f_max=300.0)
    with pytest.raises(ValueError, match="f_max"):
        extract_modes(FREQ, H_ACC, f_min=50.0, f_max=20.0)
    # NaN outside the band is fine (lines that were not excited, a DC line)
    fit = extract_modes(np.r_[0.0, FREQ], np.c_[np.full(4, np.nan), bad], f_min=40.0, f_max=70.0)
    assert fit.model.n_modes == 2
    np.testing.assert_allclose(fit.model.frequencies_hz, F_EXACT[1:3], rtol=1e-6)


# -- poly-reference LSCF, pole refinement, conditioning -------------------------------------


def _two_references() -> np.ndarray:
    """Inertances (4 outputs, 2 references: forces on masses 1 and 4, n_freq), 1e-6 noise.

    Exactly noise-free, an over-specified poly-reference model has no unique
    denominator, so the participation vectors wander from order to order and
    no pole passes the participation check; a 1e-6 noise floor defines them.
    """
    B2 = np.concatenate([np.zeros(4), np.diag(1.0 / MASSES)[:, 3]])[:, None]
    return _noisy(np.stack([H_ACC, _inertance(A_SYS, B2, FREQ)], axis=1), 1e-6, seed=5)


def test_poly_reference_modes_and_shapes():
    H2 = _two_references()
    fit = extract_modes(FREQ, H2, f_min=2.0, f_max=120.0)
    assert fit.n_refs == 2 and fit.model.n_modes == 4 and len(fit.orders) == 4
    # errors of the order of the 1e-6 noise (measured 1.3e-7 in frequency)
    np.testing.assert_allclose(fit.model.frequencies_hz, F_EXACT, rtol=1e-6)
    np.testing.assert_allclose(fit.model.damping_ratio, ZETA_EXACT, rtol=1e-4)
    # each reference's residues are its own exact ones: A_or = psi_or psi_qr
    lam, V = np.linalg.eig(A_SYS)
    up = np.flatnonzero(lam.imag > 0)
    up = up[np.argsort(np.abs(lam[up]))]
    np.testing.assert_allclose(fit.models[0].mode_shapes, RESIDUES, rtol=1e-4)
    assert np.min(np.diag(mac(fit.mode_shapes, V[:4, up]))) > 1 - 1e-8
    # the participation vectors of the selected poles: psi at the two driving points
    L = fit.diagram.participation
    assert L.shape == (2, fit.diagram.poles.size)
    np.testing.assert_allclose(np.linalg.norm(L, axis=0), 1.0, rtol=1e-12)


def test_poly_reference_finds_a_mode_one_reference_does_not_see():
    # the third mode, seen only through the second reference: its exact term removed from
    # the first reference's FRFs
    zero = np.zeros(4)
    term = ModalModel(F_EXACT[2:3], ZETA_EXACT[2:3], RESIDUES[:, 2:3], zero, zero)
    H1 = _noisy(H_ACC - term.synthesize(FREQ), 1e-6, seed=6)
    both = np.stack([H1, _two_references()[:, 1]], axis=1)
    one = extract_modes(FREQ, H1, f_min=2.0, f_max=120.0)
    two = extract_modes(FREQ, both, f_min=2.0, f_max=120.0)
    assert not np.any(np.abs(one.model.frequencies_hz / F_EXACT[2] - 1) < 1e-3)
    np.testing.assert_allclose(two.model.frequencies_hz, F_EXACT, rtol=1e-6)
    assert one.model.n_modes == 3
    # the mode is attributed to the reference that excites it
    k = int(np.argmin(np.abs(two.model.frequencies_hz - F_EXACT[2])))
    assert two.reference_significance[0, k] < 1e-6 < 0.01 < two.reference_significance[1, k]


def test_refinement_reaches_the_least_squares_poles():
    # started 0.5 % off in frequency and 20 % in damping, on exact FRFs whose modes all lie
    # in the band: back to the exact poles
    f0 = F_EXACT * np.array([1.005, 0.995, 1.004, 0.996])
    z0 = ZETA_EXACT * np.array([1.2, 0.8, 1.2, 0.8])
    p = refine_poles(FREQ, H_ACC, poles_from(f0, z0))
    f_r, z_r = frequency_damping(p)
    np.testing.assert_allclose(f_r, F_EXACT, rtol=1e-7)
    np.testing.assert_allclose(z_r, ZETA_EXACT, rtol=1e-5)


def test_refinement_lowers_the_damping_error_under_noise():
    errs = {False: [], True: []}
    for seed in range(5):
        H = _noisy(H_ACC, 0.05, seed=100 + seed)
        for refine in (False, True):
            fit = extract_modes(FREQ, H, f_min=2.0, f_max=120.0, refine=refine)
            assert fit.model.n_modes == 4
            errs[refine].append(np.abs(fit.model.damping_ratio / ZETA_EXACT - 1))
    assert np.median(errs[True]) < 0.7 * np.median(errs[False])


_POLES_SCRIPT = """
import sys, numpy as np
sys.path.insert(0, {tests!r})
from test_modal import FREQ, H_ACC
from calib.modal import lscf_poles
band = (FREQ >= 40) & (FREQ <= 70)
np.save({out!r}, lscf_poles(FREQ[band], H_ACC[:, band], order=60))
"""


def test_lscf_does_not_depend_on_the_blas_thread_count(tmp_path):
    import os
    import pathlib
    import subprocess
    import sys

    tests = str(pathlib.Path(__file__).parent)
    out = {}
    for n in ("1", "2"):
        path = tmp_path / f"p{n}.npy"
        env = {**os.environ, "OPENBLAS_NUM_THREADS": n, "OMP_NUM_THREADS": n}
        code = _POLES_SCRIPT.format(tests=tests, out=str(path))
        subprocess.run([sys.executable, "-c", code], check=True, env=env)
        out[n] = np.load(path)
    assert out["1"].shape == out["2"].shape
    near = [out["1"][np.argmin(np.abs(out["1"] - p))] for p in POLES[1:3]]
    np.testing.assert_allclose(near, POLES[1:3], rtol=1e-8)  # measured 1e-10 at order 60
    near2 = [out["2"][np.argmin(np.abs(out["2"] - p))] for p in POLES[1:3]]
    np.testing.assert_allclose(near, near2, rtol=1e-9)


def test_modal_figures(tmp_path):
    from bench.report.modal_figures import plot_mac, plot_stabilization

    fit = extract_modes(FREQ, _two_references(), f_min=2.0, f_max=120.0)
    png = plot_stabilization(fit, tmp_path / "stab.png", freq_hz=FREQ, H=_two_references())
    assert png.read_bytes()[:4] == b"\x89PNG"
    M = mac(fit.mode_shapes, RESIDUES)
    assert plot_mac(M, fit.model.frequencies_hz, F_EXACT, tmp_path / "mac.png").exists()


def test_stability_flags_follow_their_definition():
    # recomputed from the poles order by order: nearest pole of the previous order within
    # tol_f in frequency, tol_zeta in damping, and participation MAC >= 1 - tol_mac
    d = stabilization(FREQ, _noisy(_two_references(), 0.01, seed=8), range(2, 31, 2))
    fr, z, L = d.frequencies_hz, d.damping_ratio, d.participation
    n_checked = 0
    for prev, n in zip(d.orders[:-1], d.orders[1:], strict=True):
        a, b = np.flatnonzero(d.order == prev), np.flatnonzero(d.order == n)
        for i in b:
            j = a[np.argmin(np.abs(fr[a] - fr[i]))]
            sf = abs(fr[i] - fr[j]) <= d.tol_f * fr[j]
            mac_l = abs(np.vdot(L[:, j], L[:, i])) ** 2
            st = sf and abs(z[i] - z[j]) <= d.tol_zeta * abs(z[j]) and mac_l >= 1 - d.tol_mac
            assert d.stable_freq[i] == sf and d.stable[i] == st
            n_checked += int(sf) + int(sf and not st)
    assert n_checked > 0 and np.any(d.stable_freq & ~d.stable)  # all three criteria exercised
