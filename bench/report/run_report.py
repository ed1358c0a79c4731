"""What ``calbench run`` writes besides ``summary.json``: figures, CSV tables, the HTML report.

- ``spectra-*.png``: parameter spectra against their matrix-weighted truth
  (thesis Figures 3.11 and 3.13);
- ``frf-posture-<k>.png``: the end-effector inertance and coherence at the
  first vibration posture;
- ``static-estimates.csv`` (run I's estimates and standard errors in the
  model file's units) and ``parameter-spectra.csv`` (``|spectrum|`` and
  ``|truth|`` per line, SI per newton);
- ``report.html``: self-contained (:class:`bench.report.html.Report`).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from bench.report.figures import new_figure, save_figure
from bench.report.html import Report
from calib.io import atomic_write_text
from calib.kinematics.model import RobotModel

__all__ = ["frf_figure", "spectra_figure", "write_report", "write_tables"]

_STATIC_FIGURES = (
    ("residuals.png", "Residual histograms, run I case 5 (Figures 2.10-2.11)"),
    ("estimates-a1.png", "Final estimates of a1 across runs and cases (Fig. 2.8)"),
    ("estimates-b2.png", "Final estimates of b2 (Fig. 2.9)"),
    ("warmup.png", "Warm-up drift (preliminary run)"),
)


def spectra_figure(session, path: str | Path, title: str, model: RobotModel) -> Path:
    """``|spectrum|`` of each decomposed parameter against its weighted truth.

    Parameters
    ----------
    session : bench.vibration.session.SessionDecomposition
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
    session : bench.vibration.session.SessionDecomposition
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


def _agreement_rows(agree: Mapping[str, Mapping[str, Any]]) -> list[list]:
    return [
        [n, v["median_abs_db"], v["p95_abs_db"], v["median_abs_phase_deg"], v["lines"]]
        for n, v in agree.items()
    ]


_MODAL_FIGURES = (
    ("modal-stabilization.png", "Stabilization diagram of the modal test, selected poles circled"),
    ("modal-mac.png", "MAC of the identified mode shapes against the model's"),
)


def write_report(
    out: str | Path,
    s: Mapping[str, Any],
    static,
    figures: Mapping[str, Path],
    first,
    selection: Sequence[str],
) -> Path:
    """``report.html``: static runs, FRFs, modal test, parameter spectra.

    Parameters
    ----------
    out : str or Path
        The run folder (the static campaign's figures are in ``out/static``).
    s : dict
        The ``calbench-run/1`` summary.
    static : bench.static.records.StaticCampaign
        Gives ``table_2_2()`` and ``markdown()``.
    figures : dict of str to Path
        ``fig311``, ``fig313``, ``fig_x``: the spectra figures.
    first : bench.vibration.session.PostureRecord
        The posture whose FRFs are shown.
    selection : sequence of str
        The decomposed parameters.

    Returns
    -------
    Path
        ``out/report.html``.
    """
    out = Path(out)
    rep = Report(
        "calbench: static and vibrational calibration of the virtual GE A4",
        f"Seed {s['seed']}, code version {s['code_version']}. Truth, thesis and "
        "estimate side by side; every identification is checked against the truth "
        "that generated its data.",
    )
    st = out / "static"
    sec = rep.section("Static calibration: runs I-IV")
    sec.table(
        ["run", "held-out RMS before [in]", "after [in]", "noise floor [in]", "chi2 p", "flagged"],
        [
            [
                k,
                v["holdout_rms_before_in"],
                v["holdout_rms_after_in"],
                v["noise_floor_in"],
                v["p_value"],
                "yes" if v["flagged"] else "no",
            ]
            for k, v in s["static"].items()
        ],
    )
    sec.text(
        "Changes between runs (significant parameters): "
        + "; ".join(f"{k}: {', '.join(v) or 'none'}" for k, v in s["static_changes"].items())
    )
    sec.pre(static.table_2_2())
    for png, cap in _STATIC_FIGURES:
        if (st / png).exists():
            sec.figure(st / png, cap)
    sec.pre(static.markdown())
    sec = rep.section("Vibration: FRFs with coherence")
    png = frf_figure(first, out / f"frf-posture-{first.posture}.png")
    sec.figure(png, f"End-effector inertance FRFs and coherence, posture {first.posture}")
    sec = rep.section("Modal test against the model and Table 3.1")
    m = s["modal"]

    def _match(tr: float, key: str):
        return next((x[key] for x in m["matches"] if abs(x["truth_hz"] - tr) < 1e-9), "-")

    sec.table(
        ["Table 3.1 [Hz]", "model [Hz]", "identified [Hz]", "model damping", "identified", "MAC"],
        [
            [
                th,
                tr,
                _match(tr, "identified_hz"),
                zt,
                _match(tr, "identified_damping"),
                _match(tr, "mac"),
            ]
            for th, tr, zt in zip(
                m["thesis_frequencies_hz"],
                m["truth_frequencies_hz"],
                m["truth_damping_ratio"],
                strict=False,
            )
        ],
        left=0,
    )
    for png, cap in _MODAL_FIGURES:  # written by the modal stage (write_modal_outputs)
        if (out / png).exists():
            sec.figure(out / png, cap)
    sec = rep.section("Vibrational calibration: parameter spectra against their truth")
    dd = s["decomposition"]
    sec.text(
        f"Median share of the end-effector vibration explained by {', '.join(selection)}: "
        f"{100 * dd['explained_median']:.1f} %."
    )
    hdr = [
        "parameter",
        "median |error| [dB]",
        "95th pct [dB]",
        "median |phase| [deg]",
        "lines",
        "rms |z|",
    ]
    sx = dd["selected_only"]
    sec.text(
        "Compliance only in the selected parameters: the recovery is exact up to noise "
        f"(|z| of the estimates against the truth in the last column; explained "
        f"{100 * sx['explained_median']:.1f} %):"
    )
    sec.table(hdr, _agreement_rows(sx["agreement_where_coherence_above_0.9"]))
    sec.figure(figures["fig_x"], "Compliance only in a2, b2, c2: estimates against truth")
    sec.text(
        "The compliant model of the A4 (compliance everywhere): bias of a2, b2, c2 "
        "against their true vibration, since the rest of the end effector's vibration "
        "is attributed to them:"
    )
    sec.table(hdr, _agreement_rows(dd["bias_where_compliance_is_elsewhere_too"]))
    sec.figure(
        figures["fig311"], "a2, b2, c2 spectra against the matrix-weighted truth (Figure 3.11)"
    )
    rc = dd["redundant_case"]
    sec.text(
        f"With theta01 added: rank {rc['rank']}, condition number "
        f"{rc['condition_number']:.3g}; |a2| changes by a median factor "
        f"{rc['a2_magnitude_ratio_median']:.3g} (the thesis saw three orders of magnitude)."
    )
    sec.figure(figures["fig313"], "Spectra with theta01 added (Figure 3.13)")
    return rep.write(out / "report.html")
