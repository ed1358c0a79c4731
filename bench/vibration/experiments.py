"""Virtual vibration experiments of thesis section 3.3.4.2 on the compliant MuJoCo A4.

- preliminary tests: servos on vs off (brakes), three amplifier gain settings,
  six shaker orientations, each reported as the maximum and the typical
  (median) separation in dB between the FRF curves, as in Figures 3.7-3.9
  (local y response at accelerometer location 16);
- the modal test at the posture of Figure 3.6 with 20 accelerometer
  locations: modes extracted from the measured FRFs (LSCF/LSFD,
  :func:`calib.modal.extract.extract_modes`) against the model's eigen-analysis and
  Table 3.1;
- the vibration data collection run: end-effector triaxial inertance FRFs at
  the 12 postures 5-8, 17-20 and 29-32 of the static plan.

Separations are computed on the lines where both curves have coherence of at
least 0.9, from 3 Hz up (the thesis: "data below 3 Hz ... is meaningless").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from bench.dynamics import TABLE_3_1_HZ, ServoSettings, linearize, modal_posture, modes
from bench.robot.a4 import a4_posture_plan
from bench.vibration.rig import EE_ACCELEROMETER, MODAL_LOCATIONS, build_rig, structure_model
from bench.vibration.shaker_test import Excitation, ShakerRecording, linear_model, run_test
from calib.kinematics.model import RobotModel
from calib.modal import extract_modes, mac

__all__ = [
    "COLLECTION_POSTURES",
    "ModalTest",
    "Separation",
    "collection_run",
    "modal_test",
    "preliminary_tests",
    "separation_db",
]

#: static plan postures of the vibration data collection (thesis 3.3.4.2), 1-based
COLLECTION_POSTURES = (5, 6, 7, 8, 17, 18, 19, 20, 29, 30, 31, 32)
PRELIM_LOCATION = "loc16"


@dataclass(frozen=True)
class Separation:
    """How far apart a set of FRF curves are.

    Attributes
    ----------
    max_db, typical_db : float
        Largest and median ``|20 log10 |H_a / H_b||`` over usable lines and pairs [dB].
    where_hz : float
        Frequency of the largest separation [Hz].
    n_lines : int
    """

    max_db: float
    typical_db: float
    where_hz: float
    n_lines: int


def separation_db(
    tests: list[ShakerRecording], row: int, *, f_min: float = 3.0, coherence: float = 0.9
) -> Separation:
    """Separation between the FRFs of several tests at one output row (all pairs)."""
    lines = tests[0].lines
    f = tests[0].frf.freq_hz[lines]
    seps, freqs = [], []
    for i in range(len(tests)):
        for j in range(i + 1, len(tests)):
            a, b = tests[i].frf, tests[j].frf
            ok = (
                (a.coherence[row, lines] >= coherence)
                & (b.coherence[row, lines] >= coherence)
                & (f >= f_min)
            )
            d = np.abs(20 * np.log10(np.abs(a.H[row, lines][ok]) / np.abs(b.H[row, lines][ok])))
            seps.append(d)
            freqs.append(f[ok])
    d, fr = np.concatenate(seps), np.concatenate(freqs)
    k = int(np.argmax(d))
    return Separation(float(d[k]), float(np.median(d)), float(fr[k]), len(d))


def _row(test: ShakerRecording, name: str) -> int:
    return test.accel_names.index(name)


def preliminary_tests(
    model: RobotModel,
    rng: np.random.Generator,
    *,
    exc: Excitation | None = None,
    theta: np.ndarray | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Servos on/off, three power levels, six orientations (thesis Figures 3.7-3.9).

    Returns a dict with, per group, the tests (``ShakerRecording``) and the
    :class:`Separation` of their local-y response at location 16.
    """
    say = progress or (lambda m: None)
    exc = exc or Excitation()
    theta = modal_posture() if theta is None else theta
    acc = {PRELIM_LOCATION: MODAL_LOCATIONS[PRELIM_LOCATION]}
    row_name = f"{PRELIM_LOCATION}.y"
    out = {}
    say("servos on / off (gain -17.0 dB)")
    tests = [
        run_test(
            build_rig(model, theta, servo=ServoSettings(mode=mode), accelerometers=acc),
            replace(exc, gain_db=-17.0),
            rng,
        )
        for mode in ("on", "brakes")
    ]
    out["servos"] = {
        "labels": ["servos on", "servos off"],
        "tests": tests,
        "separation": separation_db(tests, _row(tests[0], row_name)),
    }
    say("input power levels -4.8, -9.3, -17.0 dB")
    rig = build_rig(model, theta, accelerometers=acc)
    lin = linear_model(rig)
    gains = (-4.8, -9.3, -17.0)
    tests = [run_test(rig, replace(exc, gain_db=g), rng, lin=lin) for g in gains]
    out["power"] = {
        "labels": [f"{g} dB" for g in gains],
        "tests": tests,
        "separation": separation_db(tests, _row(tests[0], row_name)),
    }
    say("input orientations A-F (gain -9.3 dB)")
    tests = [
        run_test(
            build_rig(model, theta, orientation=o, accelerometers=acc),
            replace(exc, gain_db=-9.3),
            rng,
        )
        for o in "ABCDEF"
    ]
    out["orientation"] = {
        "labels": list("ABCDEF"),
        "tests": tests,
        "separation": separation_db(tests, _row(tests[0], row_name)),
    }
    return out


@dataclass(frozen=True, eq=False)
class ModalTest:
    """Modes from the measured FRFs and from the model.

    Attributes
    ----------
    test : ShakerRecording
        FRFs at the 20 locations (60 channels).
    frequencies_hz, damping_ratio : arrays
        Identified modes in the band, ascending.
    model_frequencies_hz, model_damping_ratio : arrays
        The linearized model's modes (same rig, shaker attached).
    pairs : array of int, shape (n_matched, 2)
        (identified, model) index pairs matched by frequency and MAC.
    mac_diagonal : array
        MAC of each matched pair.
    thesis_frequencies_hz : tuple of float
        Table 3.1.
    """

    test: ShakerRecording
    frequencies_hz: np.ndarray
    damping_ratio: np.ndarray
    model_frequencies_hz: np.ndarray
    model_damping_ratio: np.ndarray
    pairs: np.ndarray
    mac_diagonal: np.ndarray
    thesis_frequencies_hz: tuple[float, ...] = TABLE_3_1_HZ


def modal_test(
    model: RobotModel,
    rng: np.random.Generator,
    *,
    exc: Excitation | None = None,
    orientation: str = "D",
    f_min: float = 5.0,
    f_max: float = 100.0,
) -> ModalTest:
    """The modal test at the posture of Figure 3.6 with 20 triaxial accelerometers."""
    exc = exc or Excitation()
    rig = build_rig(model, modal_posture(), orientation=orientation, accelerometers=MODAL_LOCATIONS)
    lin = linear_model(rig)
    test = run_test(rig, exc, rng, lin=lin)
    f = test.frf.freq_hz
    H = np.where(np.isfinite(test.frf.H), test.frf.H, np.nan)
    fit = extract_modes(f, H, f_min=f_min, f_max=f_max, frf_form="inertance")
    ident = fit.model
    order = np.argsort(ident.frequencies_hz)
    fi, zi = ident.frequencies_hz[order], ident.damping_ratio[order]
    shapes_i = ident.mode_shapes[:, order]
    # the truth: the modes of the structure beyond the load cell (the shaker drops out of
    # an inertance measured against the load cell), shapes in each accelerometer's frame
    import mujoco

    sm, sq, sc = structure_model(model, modal_posture(), accelerometers=MODAL_LOCATIONS)
    md = modes(linearize(sm, sq, sc), sites=tuple(MODAL_LOCATIONS))
    d = mujoco.MjData(sm)
    d.qpos[:] = sq
    mujoco.mj_kinematics(sm, d)
    rows = []
    for k, name in enumerate(MODAL_LOCATIONS):
        sid = mujoco.mj_name2id(sm, mujoco.mjtObj.mjOBJ_SITE, name)
        R = d.site_xmat[sid].reshape(3, 3)
        rows.append(R.T @ md.site_shapes[k])
    shapes_m = np.concatenate(rows, axis=0)  # (60, n_modes)
    band = (md.freq_hz >= f_min) & (md.freq_hz <= f_max)
    fm, zm, shapes_m = md.freq_hz[band], md.damping_ratio[band], shapes_m[:, band]
    M = mac(shapes_i, shapes_m)
    pairs, diag = [], []
    for i, fr in enumerate(fi):
        score = M[i] * (np.abs(fm - fr) / fr < 0.05)
        j = int(np.argmax(score))
        if score[j] > 0:
            pairs.append((i, j))
            diag.append(M[i, j])
    return ModalTest(
        test, fi, zi, fm, zm, np.array(pairs, dtype=int).reshape(-1, 2), np.array(diag)
    )


def collection_run(
    model: RobotModel,
    rng: np.random.Generator,
    *,
    exc: Excitation | None = None,
    orientation: str = "A",
    progress: Callable[[str], None] | None = None,
) -> dict[int, ShakerRecording]:
    """End-effector triaxial inertance FRFs at the 12 vibration postures."""
    exc = exc or Excitation()
    plan = a4_posture_plan()
    out = {}
    for k in COLLECTION_POSTURES:
        if progress:
            progress(f"posture {k}")
        rig = build_rig(
            model, plan[k - 1], orientation=orientation, accelerometers=EE_ACCELEROMETER
        )
        out[k] = run_test(rig, exc, rng)
    return out
