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

import json
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from bench.dynamics import TABLE_3_1_HZ, ServoSettings, linearize, modal_posture, modes
from bench.robot.a4 import a4_posture_plan
from bench.vibration.rig import EE_ACCELEROMETER, MODAL_LOCATIONS, build_rig, structure_model
from bench.vibration.shaker_test import Excitation, ShakerRecording, linear_model, run_test
from calib.io import write_json
from calib.kinematics.model import RobotModel
from calib.modal import extract_modes, mac
from calib.version import code_version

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
MODAL_FORMAT = "calbench-modal/1"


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


@dataclass(frozen=True)
class ModeMatch:
    """An identified mode matched to one of the model's.

    Attributes
    ----------
    identified_hz, truth_hz : float
        Frequency identified from the FRFs and the model's [Hz].
    error_percent : float
        ``100 (identified / truth - 1)`` [%].
    mac : float
        Modal assurance criterion of the two shapes, in [0, 1].
    """

    identified_hz: float
    truth_hz: float
    error_percent: float
    mac: float


@dataclass(frozen=True)
class ModalRecord:
    """The modal test as recorded in ``modal.json`` (``calbench-modal/1``).

    ``calbench modal`` and ``calbench run`` both write it through
    :meth:`to_json`; :meth:`from_json` reads it back (``--resume``).

    Attributes
    ----------
    seed : int
        Seed of the job that ran the test.
    frequencies_hz, damping_ratio : tuple of float
        Identified modes in the band, ascending [Hz], [-].
    truth_frequencies_hz, truth_damping_ratio : tuple of float
        The linearized model's modes in the band [Hz], [-].
    thesis_frequencies_hz : tuple of float
        Table 3.1 [Hz].
    matches : tuple of ModeMatch
        Identified modes matched to model modes (frequency within 5 %, best MAC).
    unmatched_truth_hz : tuple of float
        Model modes no identified mode matched [Hz].
    excitation : dict
        The :class:`bench.vibration.shaker_test.Excitation` settings.
    code_version : str
    """

    seed: int
    frequencies_hz: tuple[float, ...]
    damping_ratio: tuple[float, ...]
    truth_frequencies_hz: tuple[float, ...]
    truth_damping_ratio: tuple[float, ...]
    thesis_frequencies_hz: tuple[float, ...]
    matches: tuple[ModeMatch, ...]
    unmatched_truth_hz: tuple[float, ...]
    excitation: Mapping[str, Any]
    code_version: str

    @classmethod
    def from_test(cls, mt: ModalTest, *, seed: int, excitation: Excitation) -> ModalRecord:
        """The record of a :class:`ModalTest`.

        Parameters
        ----------
        mt : ModalTest
        seed : int
        excitation : Excitation
            The settings the test ran with.

        Returns
        -------
        ModalRecord
        """
        fi, fm = mt.frequencies_hz, mt.model_frequencies_hz
        matched = {int(j) for _, j in mt.pairs}
        return cls(
            seed=int(seed),
            frequencies_hz=tuple(map(float, fi)),
            damping_ratio=tuple(map(float, mt.damping_ratio)),
            truth_frequencies_hz=tuple(map(float, fm)),
            truth_damping_ratio=tuple(map(float, mt.model_damping_ratio)),
            thesis_frequencies_hz=tuple(map(float, mt.thesis_frequencies_hz)),
            matches=tuple(
                ModeMatch(float(fi[i]), float(fm[j]), float(100 * (fi[i] / fm[j] - 1)), float(m))
                for (i, j), m in zip(mt.pairs, mt.mac_diagonal, strict=True)
            ),
            unmatched_truth_hz=tuple(float(f) for j, f in enumerate(fm) if j not in matched),
            excitation=asdict(excitation),
            code_version=code_version(),
        )

    def to_json(self) -> dict[str, Any]:
        """The ``calbench-modal/1`` record.

        Returns
        -------
        dict
            ``format``, ``code_version``, ``seed``, ``frequencies_hz``,
            ``damping_ratio``, ``truth_frequencies_hz``, ``truth_damping_ratio``,
            ``thesis_frequencies_hz``, ``matches`` (``identified_hz``,
            ``truth_hz``, ``error_percent``, ``mac``), ``unmatched_truth_hz``,
            ``excitation``.
        """
        return {
            "format": MODAL_FORMAT,
            "code_version": self.code_version,
            "seed": self.seed,
            "frequencies_hz": list(self.frequencies_hz),
            "damping_ratio": list(self.damping_ratio),
            "truth_frequencies_hz": list(self.truth_frequencies_hz),
            "truth_damping_ratio": list(self.truth_damping_ratio),
            "thesis_frequencies_hz": list(self.thesis_frequencies_hz),
            "matches": [asdict(m) for m in self.matches],
            "unmatched_truth_hz": list(self.unmatched_truth_hz),
            "excitation": dict(self.excitation),
        }

    def write(self, path: str | Path) -> Path:
        """Write :meth:`to_json` to ``path`` atomically; return ``path``."""
        write_json(self.to_json(), path)
        return Path(path)

    @classmethod
    def from_json(cls, record: Mapping[str, Any]) -> ModalRecord:
        """Read a ``calbench-modal/1`` record back (what :meth:`to_json` wrote).

        Parameters
        ----------
        record : dict

        Returns
        -------
        ModalRecord

        Raises
        ------
        ValueError
            If the record is not ``calbench-modal/1``.
        """
        if record.get("format") != MODAL_FORMAT:
            raise ValueError(f"modal record: expected format {MODAL_FORMAT!r}")
        t = lambda k: tuple(map(float, record[k]))  # noqa: E731
        return cls(
            seed=int(record["seed"]),
            frequencies_hz=t("frequencies_hz"),
            damping_ratio=t("damping_ratio"),
            truth_frequencies_hz=t("truth_frequencies_hz"),
            truth_damping_ratio=t("truth_damping_ratio"),
            thesis_frequencies_hz=t("thesis_frequencies_hz"),
            matches=tuple(ModeMatch(**m) for m in record["matches"]),
            unmatched_truth_hz=t("unmatched_truth_hz"),
            excitation=dict(record["excitation"]),
            code_version=str(record["code_version"]),
        )

    @classmethod
    def read(cls, path: str | Path) -> ModalRecord | None:
        """:meth:`from_json` of a file; None if it does not exist or is of another schema."""
        path = Path(path)
        if not path.exists():
            return None
        try:
            return cls.from_json(json.loads(path.read_text()))
        except (ValueError, KeyError, TypeError):
            return None


def modal_test(
    model: RobotModel,
    rng: np.random.Generator,
    *,
    exc: Excitation | None = None,
    orientation: str = "D",
    f_min: float = 5.0,
    f_max: float = 100.0,
) -> ModalTest:
    """The modal test at the posture of Figure 3.6 with 20 triaxial accelerometers.

    Parameters
    ----------
    model : RobotModel
        The robot (true geometry).
    rng : numpy.random.Generator
    exc : Excitation, optional
    orientation : str
        Shaker orientation (thesis A-F).
    f_min, f_max : float
        Band of the mode extraction [Hz].

    Returns
    -------
    ModalTest
        Identified modes against the model's, matched by frequency and MAC;
        :meth:`ModalRecord.from_test` makes its ``modal.json`` record.
    """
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
