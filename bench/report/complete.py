"""The complete decomposition: every parameter the compliant A4 vibrates, against its truth.

With every compliance of the model selected (:data:`bench.pipeline.COMPLETE`:
one parameter per compliant joint and the chain joints' give, ``theta0<i>``)
the end effector's vibration is, to first order, exactly the sum of the
parameters' (docs/decomposition.md). The end-effector point's three world
coordinates cannot separate all of them: the decomposition's identifiability
report names the redundant groups, and their identifiable combinations are
compared with the same combinations of the truth.

Two comparisons per identifiable parameter or combination, over all lines
(choosing lines by their measured coherence would choose small errors too),
each with the rms |z| range of a correct
estimator (:func:`calib.vibration.noise.z_rms_range`):

- against the **expectation** of the estimator, the same decomposition of the
  exact (noise-free) FRFs of the linearized rig: it tests the standard errors;
- against the **matrix-weighted truth**: it also counts the bias of the
  estimator. The Jacobian is taken where run I's static fit with compliance
  puts each posture under gravity, with the accelerometer's gravity tilt
  (:mod:`calib.vibration.loaded`); what remains (the static model's geometry,
  which the lab's truth defines in its own frames, and the simulated
  accelerometer's gain; docs/decomposition.md) is ``bias_relative_median``.

Identifiability is that of the static model's rigid Jacobian at the postures
(``structure`` of :func:`calib.vibration.decompose.decompose`); the sagged
Jacobian's own rank, higher, is ``rank_sagged``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from bench.vibration.session import PostureRecord
from bench.vibration.session_decomposition import SessionDecomposition, decompose_session
from calib.frf.forms import convert_frf
from calib.vibration.noise import z_rms_range
from calib.vibration.static_errors import one_robot_z_range

__all__ = ["complete_json", "complete_markdown", "complete_text", "exact_records", "lookup_entry"]


def exact_records(records: Sequence[PostureRecord]) -> list[PostureRecord]:
    """The records with the exact inertance of the linearized rig as the measured one.

    Parameters
    ----------
    records : sequence of PostureRecord
        With ``rotation``.

    Returns
    -------
    list of PostureRecord
        ``receptance`` from ``exact`` (world frame), the rest unchanged.
    """
    out = []
    for r in records:
        rec = convert_frf(r.exact[r.rows()], r.freq_hz, from_form="inertance", to_form="receptance")
        out.append(replace(r, receptance=r.rotation @ rec))
    return out


def _entry(
    est, expect, truth, std, dof, ok, parts=None, covariance=None, per_posture=None
) -> dict[str, Any]:
    """The figures of one parameter or combination.

    ``parts``: the noise's standard error, its degrees of freedom, and the static
    model's gain per line (errors in variables), when ``std`` is the total.
    """
    noise_std, noise_dof = (std, dof) if parts is None else parts[:2]
    z_e = np.abs(est - expect) / noise_std  # the same Jacobian: noise alone
    z_t = np.abs(est - truth) / noise_std
    good = ok & np.isfinite(z_e) & np.isfinite(z_t)
    lo, hi = z_rms_range(noise_dof[good])
    with np.errstate(divide="ignore", invalid="ignore"):
        bias = np.abs(expect - truth) / np.abs(truth)
    out = {
        "z_rms_vs_expectation": float(np.sqrt(np.mean(z_e[good] ** 2))) if good.any() else None,
        "z_rms_vs_truth": float(np.sqrt(np.mean(z_t[good] ** 2))) if good.any() else None,
        "z_rms_honest_range": [lo, hi] if np.isfinite(lo) and np.isfinite(hi) else None,
        "z_lines": int(good.sum()),
        "bias_relative_median": float(np.nanmedian(bias[good])) if good.any() else None,
    }
    if parts is not None and good.any():
        gain = parts[2]
        z_tot = np.abs(est - truth) / std
        lo_t, hi_t, share = one_robot_z_range(
            noise_std[good] ** 2, gain[good], covariance, noise_dof[good]
        )
        out |= {
            "z_rms_vs_truth_total": float(np.sqrt(np.mean(z_tot[good] ** 2))),
            "z_rms_one_robot_range": [lo_t, hi_t] if np.isfinite(lo_t) else None,
            "static_share": share if np.isfinite(share) else None,
            "static_share_median": float(np.median(1 - noise_std[good] ** 2 / std[good] ** 2)),
        }
    if per_posture is not None and good.any():
        z_pp = np.abs(est - truth) / per_posture
        lo_p, hi_p, share_p = one_robot_z_range(
            noise_std[good] ** 2, parts[3][good], covariance, noise_dof[good]
        )
        out |= {
            "z_rms_vs_truth_total_per_posture": float(np.sqrt(np.mean(z_pp[good] ** 2))),
            "z_rms_one_robot_range_per_posture": [lo_p, hi_p] if np.isfinite(lo_p) else None,
            "static_share_per_posture": share_p if np.isfinite(share_p) else None,
        }
    return out


def complete_json(
    session: SessionDecomposition,
    records: Sequence[PostureRecord],
    static_covariance: np.ndarray | None = None,
    per_posture: SessionDecomposition | None = None,
) -> dict[str, Any]:
    """The ``decomposition/complete`` entry of ``summary.json``.

    Parameters
    ----------
    session : SessionDecomposition
        The complete selection decomposed, with its matrix-weighted truth.
    records : sequence of PostureRecord
        The postures it was decomposed from (for the exact-data expectation).
    static_covariance : array, shape (k, k), optional
        The static model's posterior covariance the session was decomposed
        with (errors in variables): each entry then also has
        ``z_rms_vs_truth_total`` (with the total standard errors),
        ``z_rms_one_robot_range`` (what one robot's rms ``|z|`` stays in,
        :func:`calib.vibration.static_errors.one_robot_z_range`; the static
        draw is shared by every line), ``static_share`` (the static term's
        expected share of the mean ``|z|^2``; these two None where a line's
        noise has two degrees of freedom or fewer) and ``static_share_median``
        (of the variance, median over the lines); ``z_rms_vs_truth`` and
        ``z_rms_vs_expectation`` keep the noise's standard errors; the entry
        gains ``z_rms_vs_truth_total_range`` (lowest and highest
        ``z_rms_vs_truth_total``, which the report quotes: with the estimate's
        ``G`` the term over-covers on the A4, docs/decomposition.md).
    per_posture : SessionDecomposition, optional
        The same decomposition with the static term's ``G`` from each
        posture's own truth (``static_per_posture``; the lab's knowledge):
        ``z_rms_vs_truth_total_per_posture``, its one-robot range and share.

    Returns
    -------
    dict
        ``parameters``, ``rank``, ``condition_number``, ``rank_sagged`` (the
        numerical rank of the solved, sagged Jacobian, median over the lines),
        ``noise_ratio_median``
        (residual over noise: the posture-to-posture variation of the truth),
        ``identifiable`` (per parameter, :func:`_entry` figures), ``groups``
        (names of each redundant group) and ``combinations`` (a list, each with
        its ``label``, SI coefficients).
    """
    dec, truth = session.decomposition, session.truth
    expect = decompose_session(
        exact_records(records), session.names, gravity_tilt=session.gravity_tilt
    ).decomposition
    # every line, not only the coherent ones: the coherence is computed from the same
    # noisy data, and lines picked for a high coherence have picked small errors too
    ok = np.ones(session.freq_hz.shape, bool)
    eiv = dec.static_gain is not None
    if eiv and static_covariance is None:
        raise ValueError("complete_json: the session has a static term; give its covariance")
    noise_dof = expect.std_dof  # the exact data's: the same noise, no static term
    ident = {}
    for i, n in enumerate(dec.names):
        if dec.identifiable[i]:
            parts = (dec.std_noise[i], noise_dof[i], dec.static_gain[:, i]) if eiv else None
            pp = None
            if per_posture is not None and parts is not None:
                pd = per_posture.decomposition
                parts, pp = (*parts, pd.static_gain[:, i]), pd.std[i]
            ident[n] = _entry(
                dec.spectra[i],
                expect.spectra[i],
                truth.spectra[i],
                dec.std[i],
                dec.std_dof[i],
                ok,
                parts,
                static_covariance,
                pp,
            )
    combos = []
    pcs = per_posture.decomposition.combinations if per_posture is not None else None
    for q, (c, ce) in enumerate(zip(dec.combinations, expect.combinations, strict=True)):
        row = np.zeros(dec.n_params)
        row[[dec.index(n) for n in c.names]] = c.coefficients_si
        parts = (c.std_noise, ce.std_dof, c.static_gain) if eiv else None
        pp = None
        if pcs is not None and parts is not None:
            parts, pp = (*parts, pcs[q].static_gain), pcs[q].std
        entry = _entry(
            c.spectrum,
            ce.spectrum,
            row @ truth.spectra,
            c.std,
            c.std_dof,
            ok,
            parts,
            static_covariance,
            pp,
        )
        combos.append({"label": c.label, **entry})
    rep = dec.identifiability
    plain = [e["z_rms_vs_truth"] for e in [*ident.values(), *combos]]
    extra: dict[str, Any] = {}
    if plain and all(t is not None for t in plain):
        extra["z_rms_vs_truth_range"] = [float(min(plain)), float(max(plain))]
    totals = [e.get("z_rms_vs_truth_total") for e in [*ident.values(), *combos]]
    if eiv and totals and all(t is not None for t in totals):
        # the user's G over-covers on the A4 (docs/decomposition.md): the report quotes the range
        extra["z_rms_vs_truth_total_range"] = [float(min(totals)), float(max(totals))]
    return {
        "parameters": list(dec.names),
        "rank": int(rep.rank),
        "condition_number": float(rep.condition_number),
        "rank_sagged": int(np.median(dec.rank)),
        "noise_ratio_median": float(np.nanmedian(dec.noise_ratio)),
        "identifiable": ident,
        "groups": [list(g) for g in rep.redundant_groups],
        "combinations": combos,
        **extra,
    }


def _verdicts(
    doc: Any, rows: list[tuple[str, str]], field: str, range_field: str = "z_rms_honest_range"
) -> list[Any]:
    """The names whose rms |z| in ``field`` is within, above, below its range, in words."""
    from bench.report.run_text import z_verdict

    groups: dict[str, list[Any]] = {"within": [], "above": [], "below": []}
    for name, key in rows:
        v = lookup_entry(doc.record, key)
        if v.get(field) is not None and v.get(range_field) is not None:
            # a combination's label holds its coefficients: quoted from the summary
            label = doc.num(f"{key}/label", "s") if "label" in v else name
            groups[z_verdict(v[field], v[range_field])].append(label)
    words = {
        "within": "consistent with their standard errors",
        "above": "larger than their standard errors",
        "below": "smaller than their standard errors",
    }
    parts: list[Any] = []
    for g, names in groups.items():
        if names:
            parts.append(f"{'; ' if parts else ''}{words[g]} for ")
            for i, n in enumerate(names):
                parts += [", ", n] if i else [n]
    return parts or ["not testable (no range: standard errors of too few degrees of freedom)"]


def lookup_entry(record: Any, key: str) -> Any:
    """The value at a ``/``-separated path of the summary record."""
    v = record
    for part in key.split("/"):
        v = v[int(part)] if isinstance(v, list) else v[part]
    return v


def _entry_keys(c: Mapping[str, Any], base: str) -> list[tuple[str, str]]:
    """(label, summary key) of each identifiable parameter, then each combination, of ``c``."""
    keys = [(n, f"{base}/identifiable/{n}") for n in c["identifiable"]]
    combos = enumerate(c["combinations"])
    return keys + [(x["label"], f"{base}/combinations/{q}") for q, x in combos]


def complete_text(doc: Any, s: Any) -> None:
    """The report's paragraph and table on the complete decomposition, from the numbers.

    Parameters
    ----------
    doc : bench.report.document.Document
    s : dict
        The ``calbench-run/1`` record (``decomposition/complete``).
    """
    from bench.report.document import Missing

    c = s["decomposition"].get("complete")
    if c is None:
        return
    base = "decomposition/complete"
    rows = _entry_keys(c, base)
    groups = "; ".join(", ".join(g) for g in c["groups"]) or "none"
    doc.text(
        "The complete decomposition: every parameter the compliant model vibrates (",
        ", ".join(c["parameters"]),
        "): rank ",
        doc.num(f"{base}/rank", "d"),
        ", condition number ",
        doc.num(f"{base}/condition_number", ".3g"),
        " of the identifiable part. Not identifiable from the end effector's position: "
        f"{groups} (only the combinations in the table are; the Jacobian where the robot sags "
        "has rank ",
        doc.num(f"{base}/rank_sagged", "d"),
        ", but the directions the sag adds are set by the load model, not by the geometry). "
        "Standard errors from the FRFs' measured "
        "noise (docs/decomposition.md); the residual is ",
        doc.num(f"{base}/noise_ratio_median", ".3g"),
        " times what that noise explains (median over the lines): the truth varies from "
        "posture to posture. Against the estimator's expectation (the same decomposition of "
        "the exact FRFs) the errors are ",
        *_verdicts(doc, rows, "z_rms_vs_expectation"),
        "; against the matrix-weighted truth they are ",
        *_verdicts(doc, rows, "z_rms_vs_truth"),
        " (the Jacobian is taken where run I's compliance fit puts each posture, with the "
        "accelerometer's gravity tilt; the median relative bias that remains is in the table).",
    )

    lab = s["decomposition"].get("complete_true_static")
    if lab is not None and "z_rms_vs_truth_range" in lab:
        where = "decomposition/complete_true_static"
        lab_rows = _entry_keys(lab, where)
        doc.text(
            "The lab's check of the estimator: decomposed with the lab's own static model "
            "instead (the true geometry and compliance, sagged by calib: what no user has), the "
            "errors against the truth are ",
            *_verdicts(doc, lab_rows, "z_rms_vs_truth"),
            " (rms |z| ",
            doc.num(f"{where}/z_rms_vs_truth_range/0", ".2f"),
            " to ",
            doc.num(f"{where}/z_rms_vs_truth_range/1", ".2f"),
            ", against ",
            doc.num(f"{base}/z_rms_vs_truth_range/0", ".2f"),
            " to ",
            doc.num(f"{base}/z_rms_vs_truth_range/1", ".2f"),
            " with run I's fit). What run I's fit adds is the error of the user's static model "
            "carried through the Jacobian (errors in variables): the estimator's known bias.",
        )

    eiv = all("z_rms_vs_truth_total_per_posture" in lookup_entry(s, key) for _, key in rows)
    if eiv:
        doc.text(
            "The static model's uncertainty (errors in variables: the posterior of run I's "
            "compliance fit, the manufacturer's tolerances as its prior), carried with each "
            "posture's own true vibration (what the lab knows and a user cannot), accounts for "
            "what is left: with those standard errors the errors against the truth are ",
            *_verdicts(
                doc,
                rows,
                "z_rms_vs_truth_total_per_posture",
                "z_rms_one_robot_range_per_posture",
            ),
            " (one static draw is shared by every line, so one robot's range is wide). Carried "
            "with the estimate instead, as a user would have to, the term over-covers: rms |z| ",
            doc.num(f"{base}/z_rms_vs_truth_total_range/0", ".2f"),
            " to ",
            doc.num(f"{base}/z_rms_vs_truth_total_range/1", ".2f"),
            ' (docs/decomposition.md, "The static model\'s uncertainty").',
        )

    def cell(key: str, field: str, fmt: str) -> Any:
        v = lookup_entry(s, key)[field]
        return Missing("no line") if v is None else doc.num(f"{key}/{field}", fmt)

    table = []
    for q, (name, key) in enumerate(rows):
        label = name if q < len(c["identifiable"]) else doc.num(f"{key}/label", "s")
        rng = lookup_entry(s, key)["z_rms_honest_range"]
        few = Missing("a line's standard error has two degrees of freedom or fewer")
        table.append(
            [
                label,
                cell(key, "z_rms_vs_expectation", ".2f"),
                cell(key, "z_rms_vs_truth", ".2f"),
                few if rng is None else doc.num(f"{key}/z_rms_honest_range/0", ".2f"),
                few if rng is None else doc.num(f"{key}/z_rms_honest_range/1", ".2f"),
                cell(key, "bias_relative_median", ".3g"),
                doc.num(f"{key}/z_lines", "d"),
            ]
        )
        if eiv:
            one = lookup_entry(s, key)["z_rms_one_robot_range_per_posture"]
            pp = f"{key}/z_rms_one_robot_range_per_posture"
            table[-1] += [
                cell(key, "z_rms_vs_truth_total_per_posture", ".2f"),
                few if one is None else doc.num(f"{pp}/0", ".2f"),
                few if one is None else doc.num(f"{pp}/1", ".2f"),
            ]
    doc.table(
        [
            "parameter or combination",
            "rms |z| vs expectation",
            "rms |z| vs truth",
            "honest range from",
            "to",
            "median relative bias",
            "lines",
        ]
        + (
            [
                "vs truth, with the static term of each posture's truth",
                "one robot from",
                "to",
            ]
            if eiv
            else []
        ),
        table,
    )


def complete_markdown(complete: Mapping[str, Any]) -> str:
    """The docs' table of the complete decomposition, from ``summary.json``.

    ``docs/decomposition.md`` quotes it for the default run; the slow test of
    the main job renders it from that run's summary and compares.

    Parameters
    ----------
    complete : mapping
        ``summary["decomposition"]["complete"]`` (:func:`complete_json`).

    Returns
    -------
    str
        A Markdown table, one row per identifiable parameter, then each
        identifiable combination: rms ``|z|`` against the matrix-weighted truth
        and against the estimator's expectation, and the median relative bias;
        with the static model's uncertainty (errors in variables) also the rms
        ``|z|`` against the truth with the total standard errors, one robot's
        range and the static share, with the user's ``G`` and with ``G`` from
        each posture's truth.
    """
    rows = [(name, e) for name, e in complete["identifiable"].items()]
    rows += [(c["label"], c) for c in complete["combinations"]]
    eiv = all("z_rms_vs_truth_total" in e for _, e in rows)
    head = "| parameter or combination | rms \\|z\\| vs truth | vs expectation "
    head += "| median relative bias |"
    rule = "| --- | --- | --- | --- |"
    if eiv:
        head += (
            " with the static model's uncertainty | one robot's range | static share "
            "| the same, G from each posture's truth | range | share |"
        )
        rule += " --- | --- | --- | --- | --- | --- |"
    out = [head, rule]

    def rng(v: Any) -> str:
        return "-" if v is None else f"{v[0]:.2f}-{v[1]:.2f}"

    def pct(v: Any) -> str:
        return "-" if v is None else f"{100 * v:.0f} %"

    for label, e in rows:
        line = (
            f"| {label} | {e['z_rms_vs_truth']:.2f} | {e['z_rms_vs_expectation']:.2f} "
            f"| {100 * e['bias_relative_median']:.2f} % |"
        )
        if eiv:
            line += (
                f" {e['z_rms_vs_truth_total']:.2f} | {rng(e['z_rms_one_robot_range'])} "
                f"| {pct(e['static_share'])} |"
            )
            if "z_rms_vs_truth_total_per_posture" in e:
                line += (
                    f" {e['z_rms_vs_truth_total_per_posture']:.2f} "
                    f"| {rng(e['z_rms_one_robot_range_per_posture'])} "
                    f"| {pct(e['static_share_per_posture'])} |"
                )
            else:
                line += " - | - | - |"
        out.append(line)
    return "\n".join(out) + "\n"
