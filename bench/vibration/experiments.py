"""Virtual vibration experiments of thesis section 3.3.4.2 on the compliant MuJoCo A4.

- preliminary tests: servos on vs off (brakes), three amplifier gain settings,
  six shaker orientations, each reported as the maximum and the typical
  (median) separation in dB between the FRF curves, as in Figures 3.7-3.9
  (local y response at accelerometer location 16);
- the modal test at the posture of Figure 3.6 with 20 accelerometer
  locations (:mod:`bench.vibration.modal_test`, re-exported here);
- the vibration data collection run: end-effector triaxial inertance FRFs at
  the 12 postures 5-8, 17-20 and 29-32 of the static plan.

Separations are computed on the lines where both curves have coherence of at
least 0.9, from 3 Hz up (the thesis: "data below 3 Hz ... is meaningless").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from bench.dynamics import ServoSettings, modal_posture
from bench.robot.a4 import a4_posture_plan
from bench.vibration.modal_test import (
    MODAL_FORMAT,
    ModalRecord,
    ModalTest,
    ModeMatch,
    modal_test,
)
from bench.vibration.rig import EE_ACCELEROMETER, MODAL_LOCATIONS, build_rig
from bench.vibration.shaker_test import Excitation, ShakerRecording, linear_model, run_test
from calib.kinematics.model import RobotModel

__all__ = [
    "COLLECTION_POSTURES",
    "MODAL_FORMAT",
    "ModalRecord",
    "ModalTest",
    "ModeMatch",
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
    """Separation between the FRFs of several tests at one output row (all pairs).

    Parameters
    ----------
    tests : list of ShakerRecording
        On the same lines.
    row : int
        Output row compared.
    f_min : float
        Lowest frequency used [Hz].
    coherence : float
        Lines where both curves have at least this coherence.

    Returns
    -------
    Separation
    """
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

    Parameters
    ----------
    model : RobotModel
        The robot (true geometry).
    rng : numpy.random.Generator
    exc : Excitation, optional
    theta : array, optional
        Posture (default that of Figure 3.6).
    progress : callable, optional

    Returns
    -------
    dict
        Per group (``servos``, ``power``, ``orientation``): ``labels``,
        ``tests`` (``ShakerRecording``) and the :class:`Separation` of their local-y
        response at location 16.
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


def collection_run(
    model: RobotModel,
    rng: np.random.Generator,
    *,
    exc: Excitation | None = None,
    orientation: str = "A",
    progress: Callable[[str], None] | None = None,
) -> dict[int, ShakerRecording]:
    """End-effector triaxial inertance FRFs at the 12 vibration postures.

    Parameters
    ----------
    model : RobotModel
    rng : numpy.random.Generator
    exc : Excitation, optional
    orientation : str
    progress : callable, optional

    Returns
    -------
    dict of int to ShakerRecording
        By static plan posture number (:data:`COLLECTION_POSTURES`).
    """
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
