"""The words of ``report.html`` and ``summary.md``: every claim computed from the numbers it quotes.

:func:`run_document` reads only the ``calbench-run/1`` summary record (and
the figure files): each number it prints is a
:class:`bench.report.document.Number` tied to its path in ``summary.json``,
and each verdict ("within the standard errors", "did not converge", "above
the noise floor") is decided here from those same numbers, so the sentence
changes when the numbers do. Missing values are dashes with their reason.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from bench.report.complete import complete_text
from bench.report.document import Cell, Document, Missing, Number, Part
from bench.report.figure_3_13 import figure_3_13_text

__all__ = ["HOLDOUT_RATIO_LIMIT", "STATIC_FIGURES", "run_document", "z_verdict"]

#: a calibrated held-out error above this multiple of the noise floor is called out
HOLDOUT_RATIO_LIMIT = 1.5

#: the static campaign's figures in ``out/static`` (the estimate figures with truth are
#: redrawn into ``out`` by :func:`bench.report.run_report.write_report`)
STATIC_FIGURES = (
    ("residuals.png", "Residual histograms, run I case 5 (Figures 2.10-2.11)"),
    ("warmup.png", "Warm-up drift (preliminary run)"),
)

_AGREE = "agreement_where_coherence_above_0.9"
_NO_DB_LINES = "no line both coherent and with a truth well above its standard error"


def _join(parts: Sequence[Sequence[Part]], sep: str = ", ") -> list[Part]:
    out: list[Part] = []
    for k, p in enumerate(parts):
        if k:
            out.append(sep)
        out += list(p)
    return out


def z_verdict(z_rms: float, honest: Sequence[float]) -> str:
    """``"within"``, ``"above"`` or ``"below"`` the honest-estimator range of an rms ``|z|``."""
    lo, hi = honest
    if z_rms > hi:
        return "above"
    if z_rms < lo:
        return "below"
    return "within"


def _static(doc: Document, s: Mapping[str, Any], out: Path) -> None:
    doc.section("Static calibration: runs I-IV")
    doc.text(
        "Held-out error: RMS position error over the held-out postures against their "
        "exact (noise-free) positions, with the nominal model and with the calibrated one; "
        "noise floor: the held-out error a complete model reaches with the declared noise; "
        "chi-square p: the fit's residuals against the declared noise."
    )
    rows: list[list[Cell]] = []
    for k, v in s["static"].items():
        key = f"static/{k}"
        rows.append(
            [
                k,
                doc.num(f"{key}/holdout_rms_before_in", ".4f"),
                doc.num(f"{key}/holdout_rms_after_in", ".5f"),
                doc.num(f"{key}/noise_floor_in", ".5f"),
                doc.num(f"{key}/holdout_after_over_floor", ".2f"),
                doc.num(f"{key}/p_value", ".3g"),
                "yes" if v["converged"] else "no",
                "yes" if v["flagged"] else "no",
            ]
        )
    doc.table(
        [
            "run",
            "held-out error vs exact, nominal [in]",
            "calibrated [in]",
            "noise floor [in]",
            "calibrated / floor",
            "chi2 p",
            "converged",
            "flagged",
        ],
        rows,
    )
    limit = s["report_limits"]["holdout_over_floor"]
    high = [k for k, v in s["static"].items() if v["holdout_after_over_floor"] > limit]
    if high:
        unflagged = [k for k in high if not s["static"][k]["flagged"]]
        parts: list[Part] = [
            "Calibrated held-out error above ",
            doc.num("report_limits/holdout_over_floor", "g"),
            " times the noise floor: ",
        ]
        parts += _join(
            [
                [f"run {k} (", doc.num(f"static/{k}/holdout_after_over_floor", ".2f"), "x)"]
                for k in high
            ]
        )
        if unflagged:
            plural = "s" if len(unflagged) > 1 else ""
            parts.append(
                f"; the chi-square check does not flag run{plural} {', '.join(unflagged)}."
            )
        else:
            parts.append("; the chi-square check flags them.")
        doc.text(*parts)
    else:
        doc.text(
            "Every run's calibrated held-out error is within ",
            doc.num("report_limits/holdout_over_floor", "g"),
            " times its noise floor.",
        )
    doc.text(
        "Changes between runs (significant parameters): "
        + "; ".join(f"{k}: {', '.join(v) or 'none'}" for k, v in s["static_changes"].items())
        + "."
    )
    _cases(doc, s)
    _preliminary(doc, s)
    png = out / "static" / "table-2.2.txt"
    if png.exists():
        doc.pre(png.read_text(), source="static/table-2.2.txt")
    for name in s.get("static_estimates", {}):
        fig = out / f"estimates-{name}.png"
        if fig.exists():
            doc.figure(
                fig,
                f"Final estimates of {name} across runs and cases with each run's truth "
                f"(black bars; Figure {'2.8' if name == 'a1' else '2.9'})",
            )
    for png_name, cap in STATIC_FIGURES:
        if (out / "static" / png_name).exists():
            doc.figure(out / "static" / png_name, cap)


def _cases(doc: Document, s: Mapping[str, Any]) -> None:
    cases = s["static_cases"]
    runs = list(cases)
    sels = list(dict.fromkeys(sel for r in cases.values() for sel in r))
    rows: list[list[Cell]] = []
    for sel in sels:
        row: list[Cell] = [sel]
        for run in runs:
            c = cases[run].get(sel)
            if c is None:
                row.append(Missing("not run"))
            elif not c["converged"]:
                row.append("did not converge")
            else:
                row.append(doc.num(f"static_cases/{run}/{sel}/sigma_r_in", ".5f"))
        rows.append(row)
    doc.text(
        "Table 2.1 cases (and the automatic base set): position residual sigma [in] of each "
        "run's identification, or that it did not converge."
    )
    doc.table(["selection"] + [f"run {r}" for r in runs], rows)
    never = [
        sel for sel in sels if all(not cases[r].get(sel, {}).get("converged", True) for r in runs)
    ]
    some = [
        sel
        for sel in sels
        if sel not in never and any(not cases[r].get(sel, {}).get("converged", True) for r in runs)
    ]
    if never or some:
        txt = []
        if never:
            txt.append(f"{', '.join(never)} did not converge in any run")
        if some:
            txt.append(f"{', '.join(some)} did not converge in some runs")
        its = "its" if len(never) + len(some) == 1 else "their"
        doc.text("Of the selections, " + "; ".join(txt) + f": {its} figures are not results.")
    else:
        doc.text("Every selection converged in every run.")


def _preliminary(doc: Document, s: Mapping[str, Any]) -> None:
    p, c = s["static_preliminary"], s["static_correction"]
    parts: list[Part] = [
        "Preliminary runs: CMA repeatability ",
        doc.num("static_preliminary/cma/std_per_axis_in", ".4f"),
        " in per axis (thesis ",
        doc.num("thesis/cma_repeatability_in", ".3f"),
        " in); robot repeatability ",
        doc.num("static_preliminary/robot_one_way/std_per_axis_in", ".4f"),
        " in with a one-way approach (thesis ",
        doc.num("thesis/robot_one_way_in", ".3f"),
        " in), ",
        doc.num("static_preliminary/robot_random/std_per_axis_in", ".4f"),
        " in with a random one (thesis ",
        doc.num("thesis/robot_random_in", ".3f"),
        " in)",
    ]
    if p.get("warmup"):
        parts += [
            "; warm-up ",
            doc.num("static_preliminary/warmup/max_error_in", ".4f"),
            " in from cold to warm (thesis ",
            doc.num("thesis/warmup_in", ".3f"),
            " in), time constant ",
            doc.num("static_preliminary/warmup/time_constant_s", ".0f", 1 / 60),
            " min fitted, ",
            doc.num("static_preliminary/warmup/true_time_constant_s", ".0f", 1 / 60),
            " min true",
        ]
    doc.text(*parts, ".")
    better = c["rms_after_in"] < c["rms_before_in"]
    doc.text(
        "Correction (calibrated inverse kinematics, run I model): RMS error on the requested "
        "targets ",
        doc.num("static_correction/rms_before_in", ".4f"),
        " in with the nominal controller, ",
        doc.num("static_correction/rms_after_in", ".5f"),
        " in calibrated (",
        *(
            [doc.num("static_correction/improvement", ".3g"), " times smaller"]
            if better
            else ["not smaller"]
        ),
        "); encoder quantization alone ",
        doc.num("static_correction/quantization_in", ".5f"),
        " in RMS, CMA noise ",
        doc.num("static_correction/cma_noise_3d_in", ".5f"),
        " in RMS (three-dimensional).",
    )


def _modal(doc: Document, s: Mapping[str, Any], out: Path) -> None:
    doc.section("Modal test against the model and Table 3.1")
    m = s["modal"]
    by_truth = {round(x["truth_hz"], 9): k for k, x in enumerate(m["matches"])}
    rows: list[list[Cell]] = []
    for i in range(len(m["thesis_frequencies_hz"])):
        row: list[Cell] = [doc.num(f"modal/thesis_frequencies_hz/{i}", "g")]
        if i >= len(m["truth_frequencies_hz"]):
            rows.append(row + [Missing("no model mode")] * 6)
            continue
        row += [
            doc.num(f"modal/truth_frequencies_hz/{i}", ".2f"),
            doc.num(f"modal/truth_damping_ratio/{i}", ".2f", 100),
        ]
        k = by_truth.get(round(m["truth_frequencies_hz"][i], 9))
        if k is None:
            row += [Missing("not identified")] * 4
        else:
            row += [
                doc.num(f"modal/matches/{k}/identified_hz", ".2f"),
                doc.num(f"modal/matches/{k}/identified_damping", ".2f", 100),
                doc.num(f"modal/matches/{k}/damping_error_percent", "+.1f"),
                doc.num(f"modal/matches/{k}/mac", ".3f"),
            ]
        rows.append(row)
    doc.table(
        [
            "Table 3.1 [Hz]",
            "model [Hz]",
            "model damping [%]",
            "identified [Hz]",
            "identified damping [%]",
            "damping error [%]",
            "MAC",
        ],
        rows,
        left=0,
    )
    mc = s["modal_checks"]
    doc.text(
        "Identified ",
        doc.num("modal_checks/identified", "d"),
        " of the model's ",
        doc.num("modal_checks/model_modes_in_band", "d"),
        " modes in the band; largest frequency error ",
        doc.num("modal_checks/max_abs_frequency_error_percent", ".2f"),
        " %, largest damping error ",
        doc.num("modal_checks/max_abs_damping_error_percent", ".1f"),
        " %, smallest MAC ",
        doc.num("modal_checks/min_mac", ".3f"),
        "." if mc["identified"] == mc["model_modes_in_band"] else " (the others: not identified).",
    )
    for png, cap in (
        ("modal-stabilization.png", "Stabilization diagram of the modal test, selected poles"),
        ("modal-mac.png", "MAC of the identified mode shapes against the model's"),
    ):
        if (out / png).exists():
            doc.figure(out / png, cap)


def _agreement_table(doc: Document, key: str, agree: Mapping[str, Mapping[str, Any]]) -> None:
    rows: list[list[Cell]] = []
    for n, v in agree.items():
        k = f"{key}/{n}"

        def cell(field: str, fmt: str, k: str = k, v: Mapping[str, Any] = v) -> Cell:
            return Missing(_NO_DB_LINES) if v[field] is None else doc.num(f"{k}/{field}", fmt)

        rows.append(
            [
                n,
                cell("median_abs_db", ".2f"),
                cell("p95_abs_db", ".2f"),
                cell("median_abs_phase_deg", ".1f"),
                doc.num(f"{k}/lines", "d"),
                Missing("no coherent line") if v["z_rms"] is None else doc.num(f"{k}/z_rms", ".2f"),
                doc.num(f"{k}/z_lines", "d"),
            ]
        )
    doc.table(
        [
            "parameter",
            "median |error| [dB]",
            "95th pct [dB]",
            "median |phase error| [deg]",
            "lines (dB, phase)",
            "rms |z|",
            "lines (z)",
        ],
        rows,
    )


def _z_sentence(doc: Document, key: str, agree: Mapping[str, Mapping[str, Any]]) -> list[Part]:
    """The verdict on the rms |z| of each parameter, from the numbers."""
    groups: dict[str, list[str]] = {"within": [], "above": [], "below": []}
    for n, v in agree.items():
        if v["z_rms"] is not None and v["z_rms_honest_range"] is not None:
            groups[z_verdict(v["z_rms"], v["z_rms_honest_range"])].append(n)

    def quote(names: list[str]) -> list[Part]:
        return _join(
            [
                [
                    f"{n} ",
                    doc.num(f"{key}/{n}/z_rms", ".2f"),
                    " (range ",
                    doc.num(f"{key}/{n}/z_rms_honest_range/0", ".2f"),
                    "-",
                    doc.num(f"{key}/{n}/z_rms_honest_range/1", ".2f"),
                    ")",
                ]
                for n in names
            ]
        )

    parts: list[Part] = []
    if groups["within"]:
        parts += ["the errors are consistent with their standard errors for "]
        parts += [*quote(groups["within"]), "; "]
    if groups["above"]:
        parts += ["the errors exceed their standard errors for "]
        parts += [*quote(groups["above"]), "; "]
    if groups["below"]:
        parts += ["the standard errors overstate the errors for "]
        parts += [*quote(groups["below"]), "; "]
    if parts:
        parts[-1] = "."
    return parts


def _decomposition(doc: Document, s: Mapping[str, Any], figures: Mapping[str, Path]) -> None:
    doc.section("Vibrational calibration: parameter spectra against their truth")
    dd = s["decomposition"]
    sel = ", ".join(dd["parameters"])
    doc.text(
        "rms |z|: the rms over the coherent lines of |estimate - truth| / standard error; "
        "its range is where an honest estimator's rms |z| stays but with probability ",
        doc.num("decomposition/z_alpha", ".3g"),
        " on either side. The standard errors come from the FRFs' own noise (the scatter "
        "over the realizations of each test, its correlation between the accelerometer's "
        "axes included), not from the residual, which also holds the posture-to-posture "
        "variation of the truth; |z| squared is then F-distributed with the "
        "Welch-Satterthwaite degrees of freedom of each line's standard error "
        "(docs/decomposition.md; ",
        doc.num("decomposition/rows_per_line", "d"),
        f" stacked rows per line, parameters {sel}).",
    )
    key = f"decomposition/selected_only/{_AGREE}"
    sx = dd["selected_only"]
    verdict = _z_sentence(doc, key, sx[_AGREE])
    doc.text(
        f"Compliance only in {sel} (joints held by brakes): the decomposition explains ",
        doc.num("decomposition/selected_only/explained_median", ".1f", 100),
        " % of the end effector's vibration (median over the lines); against the truth, ",
        *verdict,
    )
    _agreement_table(doc, key, sx[_AGREE])
    doc.figure(figures["fig_x"], f"Compliance only in {sel}: estimates against truth")
    key = "decomposition/bias_where_compliance_is_elsewhere_too"
    doc.text(
        f"The compliant model of the A4 (compliance everywhere): {sel} explain ",
        doc.num("decomposition/explained_median", ".1f", 100),
        " % of the end effector's vibration; the rest is attributed to them, so against "
        "their true vibration ",
        *_z_sentence(doc, key, dd["bias_where_compliance_is_elsewhere_too"]),
    )
    _agreement_table(doc, key, dd["bias_where_compliance_is_elsewhere_too"])
    doc.figure(figures["fig311"], f"{sel} spectra against the matrix-weighted truth (Figure 3.11)")
    figure_3_13_text(doc, s, figures)  # both posture sets (bench/report/figure_3_13.py)
    complete_text(doc, s)  # every compliance selected (bench/report/complete.py)


def run_document(
    out: Path, s: Mapping[str, Any], figures: Mapping[str, Path], frf_png: Path, posture: int
) -> Document:
    """The report of a ``calbench run`` as a :class:`Document` (HTML and Markdown).

    Parameters
    ----------
    out : Path
        The run folder.
    s : dict
        The ``calbench-run/1`` summary record (what ``summary.json`` holds).
    figures : dict of str to Path
        ``fig311``, ``fig_x``: the spectra figures; ``fig313_<set>``: Figure 3.13 per
        posture set (:mod:`bench.report.figure_3_13`).
    frf_png : Path
        The FRF figure of the first vibration posture.
    posture : int
        Its posture number.

    Returns
    -------
    Document
    """
    doc = Document(
        s,
        out,
        "calbench: static and vibrational calibration of the virtual GE A4",
        (
            "Seed ",
            Number("seed", s["seed"], "d"),
            ", code version ",
            Number("code_version", s["code_version"], "s"),
            ". Truth, thesis and estimate side by side; every identification is checked "
            "against the truth that generated its data.",
        ),
    )
    _static(doc, s, out)
    doc.section("Vibration: FRFs with coherence")
    doc.figure(frf_png, f"End-effector inertance FRFs and coherence, posture {posture}")
    _modal(doc, s, out)
    _decomposition(doc, s, figures)
    h = s.get("history")
    if h:
        doc.section("History store")
        doc.text(
            "Session ",
            doc.num("history/session_id", "d"),
            " of ",
            doc.num("history/sessions", "d"),
            " of this robot in ",
            doc.num("history/store", "s"),
            "; changes flagged against the first session: ",
            *(
                _join([[doc.num(f"history/flags/{k}", "s")] for k in range(len(h["flags"]))], "; ")
                or ["none"]
            ),
            ".",
        )
    return doc
