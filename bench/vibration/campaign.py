"""Files, figures and the command-line jobs of the vibration lab.

FRF files (``*.npz``, numpy-friendly, documented in the README): ``freq_hz``
(n_freq,), ``H`` (n_outputs, n_freq) complex inertance [m/s^2/N], ``coherence``
(n_outputs, n_freq), ``lines`` (excited DFT lines), ``exact`` (n_outputs,
n_lines) complex, the exact inertance of the linearized model on those lines,
``var_noise`` and ``var_distortion`` (n_outputs, n_freq), ``outputs`` (names
``<site>.<x|y|z>``, accelerometer axes in the site's frame), ``fs``,
``period``, ``skip_periods``, ``n_averages``, ``estimator`` (``H1``, ``H2``,
``Hv`` or ``robust``), ``seed``, ``code_version``; the time series in
``force`` (n_realizations, n_samples) [N] and ``accel`` (n_realizations,
n_outputs, n_samples) [m/s^2] unless left out. Each FRF file has a UFF twin
(``*.uff``) for modal-analysis tools (:func:`save_frf`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from bench.report.figures import new_figure, save_figure
from bench.robot.a4 import a4_nominal
from bench.static.synthetic import perturb
from bench.vibration.experiments import (
    COLLECTION_POSTURES,
    Separation,
    collection_run,
    preliminary_tests,
)
from bench.vibration.modal_test import ModalRecord, ModalTest, modal_test
from bench.vibration.shaker_test import Excitation, ShakerRecording
from calib.errors import CalibInputError
from calib.frf.uff58 import UFFGeometry, write_uff58
from calib.io import atomic_output, write_json
from calib.static.results import parameter_values
from calib.version import code_version

if TYPE_CHECKING:
    from bench.vibration.session import PostureRecord

__all__ = [
    "PreliminaryGroup",
    "VibrationCampaign",
    "plot_frfs",
    "run_modal",
    "run_vibration",
    "save_frf",
    "write_modal_outputs",
]

DEFAULT_SEED = 20261213
_DIRS = {"x": 1, "y": 2, "z": 3}


def save_frf(
    test: ShakerRecording,
    path: str | Path,
    *,
    seed: int,
    series: bool = True,
    geometry: UFFGeometry | None = None,
) -> Path:
    """Write a test's FRFs (and time series) as ``.npz`` plus a UFF 58 twin, atomically.

    The twin holds the FRFs on the excited lines, their coherence as
    datasets of its own, the estimator in each header and, with
    ``geometry``, the nodes and their frames (2420, 2411) and the true
    reference: node :data:`bench.vibration.shaker_test.REFERENCE_NODE` in
    direction +X of its frame, the shaker's push. The geometry defaults to
    the one the test recorded (``test.geometry``); without any the
    reference is written as node 1000, +Z (direction unknown).

    Parameters
    ----------
    test : ShakerRecording
    path : str or Path
        The ``.npz`` file (module docstring); the twin is ``path`` with ``.uff``.
    seed : int
        Recorded in the file.
    series : bool
        Include the time series ``force`` and ``accel``.
    geometry : UFFGeometry, optional
        Nodes 1 .. n of the accelerometer sites (in the order of the
        outputs' sites) and the reference node
        (:func:`bench.vibration.shaker_test.rig_geometry`); default
        ``test.geometry``.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    geometry = test.geometry if geometry is None else geometry
    fields = dict(
        freq_hz=test.frf.freq_hz,
        H=test.frf.H,
        coherence=test.frf.coherence,
        lines=test.lines,
        exact=test.exact,
        var_noise=test.noise.var_noise,
        var_distortion=test.noise.var_distortion,
        outputs=np.array(test.accel_names),
        fs=test.fs,
        period=test.period,
        skip_periods=test.skip_periods,
        n_averages=test.frf.n_averages,
        estimator=test.frf.estimator,
        seed=seed,
        code_version=code_version(),
    )
    if series:
        fields.update(force=test.force, accel=test.accel)
    with atomic_output(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **fields)
    lines = test.lines
    nodes = []
    names = list(dict.fromkeys(n.split(".")[0] for n in test.accel_names))
    for n in test.accel_names:
        site, axis = n.split(".")
        nodes.append((names.index(site) + 1, _DIRS[axis]))
    write_uff58(
        path.with_suffix(".uff"),
        test.frf.freq_hz[lines],
        test.frf.H[:, lines],
        node_ids=[a for a, _ in nodes],
        directions=[b for _, b in nodes],
        ref_node=1000,
        ref_direction=3 if geometry is None else 1,
        description=f"calbench inertance {path.stem}",
        coherence=np.clip(test.frf.coherence[:, lines], 0.0, 1.0),
        geometry=geometry,
        estimator=test.frf.estimator,
        created=simulated_file_time(),
    )
    return path


def simulated_file_time() -> datetime:
    """The time stamp simulated files carry: ``SOURCE_DATE_EPOCH`` (default the epoch).

    The wall-clock time of a simulation carries no information about its data,
    and a stamp of "now" would make two runs of one seed differ; the
    reproducible-builds convention lets a user set it.

    Returns
    -------
    datetime
        UTC.
    """
    raw = os.environ.get("SOURCE_DATE_EPOCH", "0")
    try:
        return datetime.fromtimestamp(int(raw), UTC)
    except (ValueError, OverflowError, OSError):
        raise CalibInputError(
            f"SOURCE_DATE_EPOCH: expected an integer number of seconds, got {raw!r}"
        ) from None


def plot_frfs(
    tests: list[ShakerRecording], labels: list[str], row: int, path: str | Path, title: str
) -> Path:
    """Magnitude [dB re 1 m/s^2/N], phase and coherence of one output across tests.

    Parameters
    ----------
    tests : list of ShakerRecording
    labels : list of str
        One legend entry per test.
    row : int
        Output row plotted.
    path : str or Path
        PNG file to write.
    title : str

    Returns
    -------
    Path
        ``path``.
    """
    fig = new_figure((7, 7.5))
    axes = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [3, 2, 1.2]})
    for t, lab in zip(tests, labels, strict=True):
        f = t.frf.freq_hz[t.lines]
        H = t.frf.H[row, t.lines]
        axes[0].plot(f, 20 * np.log10(np.abs(H)), lw=0.9, label=lab)
        axes[1].plot(f, np.degrees(np.angle(H)), lw=0.7)
        axes[2].plot(f, t.frf.coherence[row, t.lines], lw=0.7)
    t0 = tests[0]
    f0 = t0.frf.freq_hz[t0.lines]
    axes[0].plot(f0, 20 * np.log10(np.abs(t0.exact[row])), "k:", lw=0.8, label="exact (model)")
    axes[0].set_ylabel("inertance [dB re 1 (m/s^2)/N]")
    axes[1].set_ylabel("phase [deg]")
    axes[2].set_ylabel("coherence")
    axes[2].set_ylim(0, 1.05)
    axes[2].set_xlabel("frequency [Hz]")
    axes[0].set_title(title)
    axes[0].legend(fontsize=7, ncol=3)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    return save_figure(fig, path)


def _truth(seed: int):
    rng = np.random.default_rng(seed)
    nominal = a4_nominal()
    return perturb(nominal, rng), rng


def run_modal(
    out: str | Path,
    *,
    seed: int = DEFAULT_SEED,
    exc: Excitation | None = None,
    progress: Callable[[str], None] | None = None,
) -> ModalRecord:
    """The modal test (``calbench modal``).

    Parameters
    ----------
    out : str or Path
        ``modal.json`` to write (:meth:`ModalRecord.to_json`); beside it the
        FRFs of each reference as ``<stem>-frf-<orientation>.npz`` (and
        ``.uff``), without time series, the stabilization diagram
        ``<stem>-stabilization.png`` and the MAC matrix ``<stem>-mac.png``.
    seed : int
        Seed of the true robot and of the test's noise.
    exc : Excitation, optional
    progress : callable, optional

    Returns
    -------
    ModalRecord
        What was written.
    """
    out = Path(out)
    truth, rng = _truth(seed)
    exc = exc or Excitation()
    if progress:
        progress("modal test: 20 triaxial accelerometers, posture of Figure 3.6")
    mt = modal_test(truth, rng, exc=exc, progress=progress)
    record = ModalRecord.from_test(mt, seed=seed, excitation=exc)
    write_modal_outputs(mt, out.with_name(out.stem), seed=seed)
    record.write(out)
    return record


def write_modal_outputs(mt: ModalTest, stem: Path, *, seed: int) -> list[Path]:
    """FRF files of each reference and the two modal figures of a modal test.

    Parameters
    ----------
    mt : ModalTest
    stem : Path
        Prefix: ``<stem>-frf-<orientation>.npz`` (and ``.uff``),
        ``<stem>-stabilization.png``, ``<stem>-mac.png``.
    seed : int
        Recorded in the FRF files.

    Returns
    -------
    list of Path
        The files written.
    """
    from bench.report.modal_figures import plot_mac, plot_stabilization

    paths = []
    for o, t, g in zip(mt.orientations, mt.tests, mt.geometries, strict=True):
        p = Path(f"{stem}-frf-{o}.npz")
        paths += [save_frf(t, p, seed=seed, series=False, geometry=g), p.with_suffix(".uff")]
    lines = mt.test.lines
    H = np.stack([t.frf.H[:, lines] for t in mt.tests], axis=1)
    paths.append(
        plot_stabilization(
            mt.extraction,
            Path(f"{stem}-stabilization.png"),
            freq_hz=mt.test.frf.freq_hz[lines],
            H=H,
            title=f"Stabilization diagram, references {', '.join(mt.orientations)}",
        )
    )
    paths.append(
        plot_mac(mt.mac_matrix, mt.frequencies_hz, mt.model_frequencies_hz, Path(f"{stem}-mac.png"))
    )
    return paths


@dataclass(frozen=True, eq=False)
class PreliminaryGroup:
    """One group of preliminary tests (thesis Figures 3.7-3.9).

    Attributes
    ----------
    labels : tuple of str
        One per test.
    separation : Separation
        Of their local-y response at location 16.
    thesis : str
        What the thesis saw.
    """

    labels: tuple[str, ...]
    separation: Separation
    thesis: str

    def to_json(self) -> dict[str, Any]:
        """The group's entry of the vibration summary."""
        sep = self.separation
        return {
            "labels": list(self.labels),
            "max_db": sep.max_db,
            "typical_db": sep.typical_db,
            "where_hz": sep.where_hz,
            "thesis": self.thesis,
        }


@dataclass(frozen=True, eq=False)
class VibrationCampaign:
    """What ``calbench vibration`` produced.

    Attributes
    ----------
    seed : int
    excitation : Excitation
    preliminary : dict of str to PreliminaryGroup
        ``servos``, ``power``, ``orientation`` (empty without the preliminary tests).
    postures : dict of int to PostureRecord
        By static plan posture number.
    wall_time_s : float
    """

    seed: int
    excitation: Excitation
    preliminary: Mapping[str, PreliminaryGroup]
    postures: Mapping[int, PostureRecord]
    wall_time_s: float

    def to_json(self) -> dict[str, Any]:
        """The ``calbench-vibration/1`` record (``summary.json``; the wall time goes to
        ``timing.json``, so that the summary repeats byte for byte)."""
        return {
            "format": "calbench-vibration/1",
            "code_version": code_version(),
            "seed": self.seed,
            "excitation": self.excitation.record(),
            "preliminary": {k: g.to_json() for k, g in self.preliminary.items()},
            "postures": {str(k): r.to_json() for k, r in self.postures.items()},
        }


_THESIS = {
    "servos": "max about 4 dB (12-13 Hz), typical < 2 dB",
    "power": "max about 5 dB (15-22 Hz), typical < 3 dB",
    "orientation": "10 to 40 dB",
}


def run_vibration(
    out: str | Path,
    *,
    seed: int = DEFAULT_SEED,
    exc: Excitation | None = None,
    preliminary: bool = True,
    progress: Callable[[str], None] | None = None,
) -> VibrationCampaign:
    """Preliminary tests and the 12-posture data collection run (``calbench vibration``).

    Parameters
    ----------
    out : str or Path
        Folder: ``truth.json``, ``preliminary-<group>.png``, ``posture-<k>.npz``
        (and ``.uff``), ``posture-05-x.png``, ``summary.json``.
    seed : int
    exc : Excitation, optional
    preliminary : bool
        Run the preliminary tests (servos, power, orientation) first.
    progress : callable, optional

    Returns
    -------
    VibrationCampaign
        ``to_json()`` is the ``calbench-vibration/1`` summary written.
    """
    from bench.vibration.session import PostureRecord

    say = progress or (lambda m: None)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    truth, rng = _truth(seed)
    exc = exc or Excitation()
    write_json(
        {
            "format": "calbench-truth/1",
            "seed": seed,
            "code_version": code_version(),
            "parameters": parameter_values(truth),
            "units": {"length": truth.length_unit, "angle": truth.angle_unit},
        },
        out / "truth.json",
    )
    groups = {}
    if preliminary:
        for name, group in preliminary_tests(truth, rng, exc=exc, progress=say).items():
            row = group["tests"][0].accel_names.index("loc16.y")
            plot_frfs(
                group["tests"],
                group["labels"],
                row,
                out / f"preliminary-{name}.png",
                f"Preliminary test: {name} (location 16, local y)",
            )
            groups[name] = PreliminaryGroup(
                tuple(group["labels"]), group["separation"], _THESIS[name]
            )
    say("data collection: 12 postures")
    tests = collection_run(truth, rng, exc=exc, progress=say)
    records = {}
    for k, t in tests.items():
        save_frf(t, out / f"posture-{k:02d}.npz", seed=seed)
        records[k] = PostureRecord.from_test(k, t)
    first = tests[COLLECTION_POSTURES[0]]
    plot_frfs(
        [first],
        [f"posture {COLLECTION_POSTURES[0]}"],
        0,
        out / "posture-05-x.png",
        "End-effector inertance, x (simulated test vs exact)",
    )
    result = VibrationCampaign(seed, exc, groups, records, time.perf_counter() - t0)
    write_json(result.to_json(), out / "summary.json")
    write_json({"format": "calbench-timing/1", "total_s": result.wall_time_s}, out / "timing.json")
    return result
