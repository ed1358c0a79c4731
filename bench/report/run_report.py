"""What ``calbench run`` writes besides ``summary.json``: figures, CSV tables, the HTML report.

- ``spectra-*.png``: parameter spectra against their matrix-weighted truth
  (thesis Figures 3.11 and 3.13);
- ``frf-posture-<k>.png``: the end-effector inertance and coherence at the
  first vibration posture;
- ``static-estimates.csv`` (run I's estimates and standard errors in the
  model file's units) and ``parameter-spectra.csv`` (``|spectrum|`` and
  ``|truth|`` per line, SI per newton);
- ``estimates-a1.png``, ``estimates-b2.png``: the static estimates across runs
  and cases with each run's truth (Figures 2.8-2.9);
- ``report.html`` (self-contained, :class:`bench.report.html.Report`) and
  ``summary.md``: the same text (:mod:`bench.report.run_text`).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from bench.report.figures import new_figure, plot_estimate_record, save_figure
from bench.report.run_text import run_document
from calib.io import atomic_write_text
from calib.kinematics.model import RobotModel

__all__ = ["frf_figure", "spectra_figure", "write_report", "write_tables"]


def spectra_figure(session, path: str | Path, title: str, model: RobotModel) -> Path:
    """``|spectrum|`` of each decomposed parameter against its weighted truth.

    Parameters
    ----------
    session : bench.vibration.session_decomposition.SessionDecomposition
        With a truth.
    path : str or Path
        PNG file to write.
    title : str
    model : RobotModel
        Gives each parameter's unit (:func:`bench.vibration.session.spectrum_unit`).

    Returns
    -------
    Path
        ``path``.
    """
    from bench.vibration.session import spectrum_unit

    dec, truth, freq, names = session.decomposition, session.truth, session.freq_hz, session.names
    fig = new_figure((7, 2.1 * len(names)))
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)
    for ax, n in zip(axes[:, 0], names, strict=True):
        i = dec.index(n)
        ax.semilogy(freq, np.abs(dec.spectra[i]), lw=0.9, label="estimate")
        ax.semilogy(freq, np.abs(truth.spectra[i]) + 1e-30, "k:", lw=1, label="truth (weighted)")
        ax.set_ylabel(f"|{n}| [{spectrum_unit(model, n)}]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_title(title)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("frequency [Hz]")
    return save_figure(fig, path)


def frf_figure(record, path: str | Path) -> Path:
    """Measured and exact end-effector inertance and the coherence at one posture.

    Parameters
    ----------
    record : bench.vibration.session.PostureRecord
    path : str or Path
        PNG file to write.

    Returns
    -------
    Path
        ``path``.
    """
    freq = record.freq_hz
    fig = new_figure((7, 5))
    axes = fig.subplots(2, 1, sharex=True)
    for r, axis in zip(record.rows(), "xyz", strict=True):
        axes[0].semilogy(freq, np.abs(record.inertance[r]), lw=0.8, label=f"measured {axis}")
        axes[0].semilogy(freq, np.abs(record.exact[r]), "k:", lw=0.6)
        axes[1].plot(freq, record.coherence[r], lw=0.7)
    axes[0].set_ylabel("|inertance| [(m/s^2)/N]")
    axes[0].legend(fontsize=7)
    axes[1].set_ylabel("coherence")
    axes[1].set_xlabel("frequency [Hz]")
    axes[0].set_title(f"End-effector inertance at posture {record.posture} (dotted: exact model)")
    return save_figure(fig, path)


def _write_csv(path: Path, header: list[str], rows: list[list]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def write_tables(out: str | Path, model: RobotModel, record: Mapping[str, Any], session) -> None:
    """``static-estimates.csv`` and ``parameter-spectra.csv`` into ``out``.

    Parameters
    ----------
    out : str or Path
    model : RobotModel
        Run I's identified model.
    record : dict
        Its ``calbench-result/1`` record: the estimated parameters with their
        estimates and standard errors in file units (empty std: none).
    session : bench.vibration.session_decomposition.SessionDecomposition
        With a truth: ``|spectrum|`` and ``|truth|`` per line [SI / N].
    """
    out = Path(out)
    rows = [
        [p["name"], p["number"], p["unit"], p["estimate"], "" if p["std"] is None else p["std"]]
        for p in record["parameters"]
        if p["estimated"]
    ]
    _write_csv(out / "static-estimates.csv", ["name", "number", "unit", "estimate", "std"], rows)
    dec, tru = session.decomposition, session.truth
    rows = [
        [float(fr)]
        + [
            v
            for n in dec.names
            for v in (abs(dec.spectrum(n)[k]), abs(tru.spectra[dec.index(n)][k]))
        ]
        for k, fr in enumerate(session.freq_hz)
    ]
    header = ["freq_hz"] + [c for n in dec.names for c in (f"|{n}|", f"|{n}| truth")]
    _write_csv(out / "parameter-spectra.csv", header, rows)


def write_report(out: str | Path, s: Mapping[str, Any], figures: Mapping[str, Path], first) -> Path:
    """``report.html`` and ``summary.md``: the same text, every number from ``s``.

    Parameters
    ----------
    out : str or Path
        The run folder (the static campaign's figures are in ``out/static``).
    s : dict
        The ``calbench-run/1`` summary (:func:`bench.report.run_text.run_document`).
    figures : dict of str to Path
        ``fig311``, ``fig_x``, ``fig313_<set>``: the spectra figures.
    first : bench.vibration.session.PostureRecord
        The posture whose FRFs are shown.

    Returns
    -------
    Path
        ``out/report.html``.
    """
    out = Path(out)
    for name, rec in s.get("static_estimates", {}).items():
        plot_estimate_record(rec, name, out / f"estimates-{name}.png")
    png = frf_figure(first, out / f"frf-posture-{first.posture}.png")
    doc = run_document(out, s, figures, png, first.posture)
    atomic_write_text(out / "summary.md", doc.markdown())
    return doc.report.write(out / "report.html")
