"""The modal test at the posture of thesis Figure 3.6: 20 triaxial locations, several references.

The shaker is moved between tests (the thesis did the same): one test per
orientation (default D and C), each giving 60 inertance FRFs against the
load cell's force on the same DFT lines. The tests are combined in one
poly-reference identification (:func:`calib.modal.extract_modes`: LSCF
with an automatic stabilization-diagram selection, then LSFD residues per
reference), which no truth enters. The truth the result is compared with
afterwards is the eigen-analysis of the structure beyond the load cell
(:func:`bench.vibration.rig.structure_model`), its shapes rotated into each
accelerometer's frame.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bench.dynamics import TABLE_3_1_HZ, modal_posture
from bench.vibration.modal_modes import MAX_ORDER, identify_modes, model_modes
from bench.vibration.rig import MODAL_LOCATIONS, build_rig
from bench.vibration.shaker_test import (
    REFERENCE_NODE,
    Excitation,
    ShakerRecording,
    linear_model,
    rig_geometry,
    run_test,
)
from calib.frf.uff58 import UFFGeometry
from calib.io import write_json
from calib.kinematics.model import RobotModel
from calib.modal import ModalExtraction, mac
from calib.version import code_version

__all__ = [
    "EXCITED_SIGNIFICANCE",
    "MODAL_FORMAT",
    "MODAL_ORIENTATIONS",
    "REFERENCE_NODE",
    "ModalRecord",
    "ModalTest",
    "ModeMatch",
    "identify_modes",
    "modal_test",
    "model_modes",
    "rig_geometry",
]

MODAL_FORMAT = "calbench-modal/2"
#: shaker orientations of the modal test's references (thesis A-F): D alone misses the
#: 11.9 and 51.7 Hz modes; D and C together excite all twelve
MODAL_ORIENTATIONS = ("D", "C")
#: a reference "excites" a mode when the mode's significance in it (the largest share of an
#: output's FRF norm its term carries, ModalExtraction.reference_significance) is at least
#: this fraction of its significance in the reference that shows it best
EXCITED_SIGNIFICANCE = 0.25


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
    identified_damping, truth_damping : float
        Damping ratios [-].
    damping_error_percent : float
        ``100 (identified / truth - 1)`` [%].
    """

    identified_hz: float
    truth_hz: float
    error_percent: float
    mac: float
    identified_damping: float
    truth_damping: float
    damping_error_percent: float


@dataclass(frozen=True, eq=False)
class ModalTest:
    """Modes from the measured FRFs and from the model.

    Attributes
    ----------
    tests : tuple of ShakerRecording
        One test per reference (60 channels each, same lines).
    orientations : tuple of str
        Shaker orientation of each test.
    extraction : ModalExtraction
        The identification (stabilization diagram, clusters, residues).
    frequencies_hz, damping_ratio : arrays
        Identified modes in the band, ascending.
    mode_shapes : complex array, shape (60, n_identified)
        Identified shapes combined over the references.
    model_frequencies_hz, model_damping_ratio : arrays
        The model's modes in the band (structure beyond the load cell).
    model_shapes : array, shape (60, n_model)
        Their shapes in the accelerometer frames.
    mac_matrix : array, shape (n_identified, n_model)
        MAC of identified against model shapes.
    pairs : array of int, shape (n_matched, 2)
        (identified, model) index pairs matched by frequency and MAC.
    mac_diagonal : array
        MAC of each matched pair.
    references : tuple of tuple of str
        Per identified mode, the orientations that excite it
        (:data:`EXCITED_SIGNIFICANCE`).
    geometries : tuple of UFFGeometry
        Per test, the 20 accelerometer nodes (1 .. 20, frames of their
        sites) and the reference node :data:`REFERENCE_NODE` (x axis along
        the shaker's push) for the UFF files.
    thesis_frequencies_hz : tuple of float
        Table 3.1.
    """

    tests: tuple[ShakerRecording, ...]
    orientations: tuple[str, ...]
    extraction: ModalExtraction
    frequencies_hz: np.ndarray
    damping_ratio: np.ndarray
    mode_shapes: np.ndarray
    model_frequencies_hz: np.ndarray
    model_damping_ratio: np.ndarray
    model_shapes: np.ndarray
    mac_matrix: np.ndarray
    pairs: np.ndarray
    mac_diagonal: np.ndarray
    references: tuple[tuple[str, ...], ...]
    geometries: tuple[UFFGeometry, ...] = ()
    thesis_frequencies_hz: tuple[float, ...] = TABLE_3_1_HZ

    @property
    def test(self) -> ShakerRecording:
        """The first reference's test."""
        return self.tests[0]


@dataclass(frozen=True)
class ModalRecord:
    """The modal test as recorded in ``modal.json`` (``calbench-modal/2``).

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
    mac : tuple of float
        Per identified mode, its best MAC against the model's shapes.
    orders : tuple of tuple of int
        Per identified mode, the model orders whose stable poles formed it.
    references : tuple of tuple of str
        Per identified mode, the shaker orientations that excite it
        (:data:`EXCITED_SIGNIFICANCE`).
    reference_significance : tuple of tuple of float
        Per identified mode, its significance in each reference (in the
        order of ``orientations``).
    orientations : tuple of str
        The references of the test (one shaker orientation per test).
    max_order : int
        Highest LSCF model order of the stabilization diagram.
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
    mac: tuple[float, ...] = ()
    orders: tuple[tuple[int, ...], ...] = ()
    references: tuple[tuple[str, ...], ...] = ()
    reference_significance: tuple[tuple[float, ...], ...] = ()
    orientations: tuple[str, ...] = ()
    max_order: int = MAX_ORDER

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
        zi, zm = mt.damping_ratio, mt.model_damping_ratio
        matched = {int(j) for _, j in mt.pairs}
        best = mt.mac_matrix.max(axis=1) if mt.mac_matrix.size else np.zeros(fi.size)
        return cls(
            seed=int(seed),
            frequencies_hz=tuple(map(float, fi)),
            damping_ratio=tuple(map(float, zi)),
            truth_frequencies_hz=tuple(map(float, fm)),
            truth_damping_ratio=tuple(map(float, zm)),
            thesis_frequencies_hz=tuple(map(float, mt.thesis_frequencies_hz)),
            matches=tuple(
                ModeMatch(
                    float(fi[i]),
                    float(fm[j]),
                    float(100 * (fi[i] / fm[j] - 1)),
                    float(m),
                    float(zi[i]),
                    float(zm[j]),
                    float(100 * (zi[i] / zm[j] - 1)),
                )
                for (i, j), m in zip(mt.pairs, mt.mac_diagonal, strict=True)
            ),
            unmatched_truth_hz=tuple(float(f) for j, f in enumerate(fm) if j not in matched),
            excitation=excitation.record(),
            code_version=code_version(),
            mac=tuple(map(float, best)),
            orders=tuple(tuple(map(int, o)) for o in mt.extraction.orders),
            references=mt.references,
            reference_significance=tuple(
                tuple(map(float, col)) for col in mt.extraction.reference_significance.T
            ),
            orientations=mt.orientations,
            max_order=int(mt.extraction.diagram.orders[-1]),
        )

    def to_json(self) -> dict[str, Any]:
        """The ``calbench-modal/2`` record.

        Returns
        -------
        dict
            ``format``, ``code_version``, ``seed``, ``frequencies_hz``,
            ``damping_ratio``, ``truth_frequencies_hz``, ``truth_damping_ratio``,
            ``thesis_frequencies_hz``, ``matches`` (``identified_hz``,
            ``truth_hz``, ``error_percent``, ``mac``, ``identified_damping``,
            ``truth_damping``, ``damping_error_percent``),
            ``unmatched_truth_hz``, ``mac``, ``orders``, ``references``,
            ``reference_significance``,
            ``orientations``, ``max_order``, ``excitation``.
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
            "mac": list(self.mac),
            "orders": [list(o) for o in self.orders],
            "references": [list(r) for r in self.references],
            "reference_significance": [list(r) for r in self.reference_significance],
            "orientations": list(self.orientations),
            "max_order": self.max_order,
            "excitation": dict(self.excitation),
        }

    def write(self, path: str | Path) -> Path:
        """Write :meth:`to_json` to ``path`` atomically; return ``path``."""
        write_json(self.to_json(), path)
        return Path(path)

    @classmethod
    def from_json(cls, record: Mapping[str, Any]) -> ModalRecord:
        """Read a ``calbench-modal/2`` record back (what :meth:`to_json` wrote).

        Parameters
        ----------
        record : dict

        Returns
        -------
        ModalRecord

        Raises
        ------
        ValueError
            If the record is not ``calbench-modal/2``.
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
            mac=t("mac"),
            orders=tuple(tuple(map(int, o)) for o in record["orders"]),
            references=tuple(tuple(map(str, r)) for r in record["references"]),
            reference_significance=tuple(
                tuple(map(float, r)) for r in record["reference_significance"]
            ),
            orientations=tuple(map(str, record["orientations"])),
            max_order=int(record["max_order"]),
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
    orientations: tuple[str, ...] = MODAL_ORIENTATIONS,
    f_min: float = 5.0,
    f_max: float = 100.0,
    max_order: int = MAX_ORDER,
    progress: Callable[[str], None] | None = None,
) -> ModalTest:
    """The modal test at the posture of Figure 3.6 with 20 triaxial accelerometers.

    Parameters
    ----------
    model : RobotModel
        The robot (true geometry).
    rng : numpy.random.Generator
        Draws the tests' excitation and noise, one test after the other.
    exc : Excitation, optional
    orientations : tuple of str
        Shaker orientation (thesis A-F) of each reference test.
    f_min, f_max : float
        Band of the mode extraction [Hz].
    max_order : int
        Highest LSCF order of the stabilization diagram.
    progress : callable, optional

    Returns
    -------
    ModalTest
        Identified modes against the model's, matched by frequency and MAC;
        :meth:`ModalRecord.from_test` makes its ``modal.json`` record.
    """
    exc = exc or Excitation()
    tests, geometries = [], []
    for o in orientations:
        if progress:
            progress(f"modal test: shaker orientation {o}")
        rig = build_rig(model, modal_posture(), orientation=o, accelerometers=MODAL_LOCATIONS)
        tests.append(run_test(rig, exc, rng, lin=linear_model(rig)))
        geometries.append(rig_geometry(rig))
    lines = tests[0].lines
    if any(not np.array_equal(t.lines, lines) for t in tests):
        raise ValueError("modal test: the references' excited lines differ")
    f = tests[0].frf.freq_hz[lines]
    H = np.stack([t.frf.H[:, lines] for t in tests], axis=1)
    if progress:
        progress(f"identification: {len(tests)} references, orders 2 .. {max_order}")
    fit = identify_modes(f, H, f_min=f_min, f_max=f_max, max_order=max_order)
    fi, zi = fit.model.frequencies_hz, fit.model.damping_ratio
    sig = fit.reference_significance
    refs = tuple(
        tuple(
            o
            for o, s in zip(orientations, sig[:, r], strict=True)
            if s >= EXCITED_SIGNIFICANCE * sig[:, r].max()
        )
        for r in range(fi.size)
    )
    fm, zm, shapes_m = model_modes(model)
    band = (fm >= f_min) & (fm <= f_max)
    fm, zm, shapes_m = fm[band], zm[band], shapes_m[:, band]
    M = mac(fit.mode_shapes, shapes_m) if fi.size else np.zeros((0, fm.size))
    pairs, diag = [], []
    for i, fr in enumerate(fi):
        score = M[i] * (np.abs(fm - fr) / fr < 0.05)
        j = int(np.argmax(score))
        if score[j] > 0:
            pairs.append((i, j))
            diag.append(M[i, j])
    return ModalTest(
        tests=tuple(tests),
        orientations=tuple(orientations),
        extraction=fit,
        frequencies_hz=fi,
        damping_ratio=zi,
        mode_shapes=fit.mode_shapes,
        model_frequencies_hz=fm,
        model_damping_ratio=zm,
        model_shapes=shapes_m,
        mac_matrix=M,
        pairs=np.array(pairs, dtype=int).reshape(-1, 2),
        mac_diagonal=np.array(diag),
        references=refs,
        geometries=tuple(geometries),
    )
