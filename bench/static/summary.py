"""The static campaign's summary record read as figures and as Markdown.

``summary.json`` (``calbench-static-summary/1``, lengths in inches) is what
:meth:`bench.static.records.StaticCampaignResult.summary` returns and what a
resumed job reads back; :func:`summary_markdown` renders it (``summary.md``,
what ``calbench static`` prints), :func:`run_figures` and
:func:`significant_changes` read it into typed figures.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from bench.labels import HELDOUT_EXACT
from bench.static.compliance_text import compliance_lines
from bench.static.residual_shape import THESIS_SIGMA_R_IN

__all__ = ["RunFigures", "run_figures", "significant_changes", "summary_markdown"]


@dataclass(frozen=True)
class RunFigures:
    """The figures of one run that ``summary.json`` records (file length unit: in).

    Attributes
    ----------
    description : str
    sigma_r_in : float
        Position residual sigma [in].
    holdout_rms_before_in, holdout_rms_after_in : float
        :data:`bench.labels.HELDOUT_EXACT` with the nominal and the identified model [in].
    noise_floor_in : float
        Expected held-out RMS of a complete model [in].
    chi2, dof, p_value : float, int, float
        Noise check against the declared noise.
    flagged : bool
        ``p_value < 1e-3`` or the identification did not converge.
    converged : bool
        The identification converged (True in summaries written before it was recorded).
    compliance_holdout_rms_after_in : float or None
        The same held-out error with the lab's compliance terms identified too
        (docs/compliance.md) [in]; None when the run has no compliance fit.
    """

    description: str
    sigma_r_in: float
    holdout_rms_before_in: float
    holdout_rms_after_in: float
    noise_floor_in: float
    chi2: float
    dof: int
    p_value: float
    flagged: bool
    converged: bool = True
    compliance_holdout_rms_after_in: float | None = None

    @classmethod
    def from_json(cls, r: Mapping[str, Any]) -> RunFigures:
        """From a run entry of ``summary.json["runs"]``."""
        fields = {k: r[k] for k in cls.__dataclass_fields__ if k in r}
        if r.get("compliance"):
            fields["compliance_holdout_rms_after_in"] = r["compliance"]["holdout_rms_after_in"]
        return cls(**fields)


def run_figures(summary: Mapping[str, Any]) -> dict[str, RunFigures]:
    """The :class:`RunFigures` of every run of a ``summary.json`` record, by run name."""
    return {name: RunFigures.from_json(r) for name, r in summary["runs"].items()}


def significant_changes(summary: Mapping[str, Any]) -> dict[str, tuple[str, ...]]:
    """The significant parameters of every comparison (``"I->II"``, ...) of a summary record."""
    return {k: tuple(v["significant"]) for k, v in summary["changes"].items()}


def summary_markdown(s: Mapping[str, Any]) -> str:
    """The summary record as a Markdown report (``summary.md``, what ``calbench static`` prints).

    Parameters
    ----------
    s : dict
        A ``calbench-static-summary/1`` record (:meth:`StaticCampaignResult.summary`).

    Returns
    -------
    str
    """
    c = s["config"]
    lines = [
        f"# Virtual static campaign (seed {c['seed']}, scenario {c['scenario']}, plan {c['plan']})",
        "",
        "## Preliminary runs",
        "",
        f"- CMA repeatability: {s['preliminary']['cma']['std_per_axis_in']:.4f} in per axis "
        "(thesis +/- 0.001 in)",
        f"- robot repeatability, one-way approach: "
        f"{s['preliminary']['robot_one_way']['std_per_axis_in']:.4f} in (thesis +/- 0.002 in)",
        f"- robot repeatability, random approach: "
        f"{s['preliminary']['robot_random']['std_per_axis_in']:.4f} in (thesis +/- 0.008 in)",
    ]
    w = s["preliminary"]["warmup"]
    if w:
        lines.append(
            f"- warm-up: {w['max_error_in']:.4f} in from cold to warm (thesis +/- 0.010 "
            f"in), time constant {w['time_constant_s'] / 60:.0f} min fitted "
            f"({w['true_time_constant_s'] / 60:.0f} min true)"
        )
    lines += [
        "",
        "## Runs (automatic base set, declared noise)",
        "",
        f"| run | sigma_r [in] | max abs z vs expected | {HELDOUT_EXACT}, before -> after [in] "
        "| noise floor [in] | chi2 / dof | p | flagged |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    unconverged = [name for name, r in s["runs"].items() if not r.get("converged", True)]
    if unconverged:
        lines[-2:-2] = [
            f"**Runs {', '.join(unconverged)} did not converge: their figures and the changes "
            "and correction that use them are not results.**",
            "",
        ]
    for name, r in s["runs"].items():
        lines.append(
            f"| {name} | {r['sigma_r_in']:.5f} | {r['max_abs_z_vs_expected']:.2f} | "
            f"{r['holdout_rms_before_in']:.4f} -> {r['holdout_rms_after_in']:.5f} | "
            f"{r['noise_floor_in']:.5f} | {r['chi2']:.1f} / {r['dof']} | {r['p_value']:.3g} | "
            f"{_flag(r)} |"
        )
    lines += compliance_lines(s["runs"])
    lines += ["", "## Changes between runs", ""]
    lines += _change_lines(s["changes"], unconverged)
    comp = s.get("changes_compliance", {})
    if comp:
        bad_fits = [
            name
            for name, r in s["runs"].items()
            if not r.get("compliance", {}).get("converged", True)
        ]
        lines += ["", "## Changes between runs, compliance fits", ""]
        lines += _change_lines(comp, bad_fits)
    lines += _residual_lines(s.get("residuals", {}))
    cr = s["correction"]
    lines += [
        "",
        "## Correction (calibrated inverse kinematics, run I model)",
        "",
        f"- RMS error on 30 requested targets: {cr['rms_before_in']:.4f} in with the "
        f"nominal controller, {cr['rms_after_in']:.5f} in calibrated "
        f"({_improvement(cr['improvement'])})",
        f"- what remains: encoder quantization {cr['quantization_in']:.5f} in RMS, CMA "
        f"noise {cr['cma_noise_3d_in']:.5f} in RMS (3-D)"
        + ("" if cr["servo_jitter"] is None else ", servo holding jitter, backlash and compliance"),
        "",
    ]
    return "\n".join(lines)


def _change_lines(changes: Mapping[str, Any], unconverged: list[str]) -> list[str]:
    """One line per comparison: its significant changes, measured and expected."""
    lines = []
    for key, ch in changes.items():
        sig = ch["significant"]
        detail = ", ".join(
            f"{n} {ch['parameters'][n]['delta']:+.4g} (z {ch['parameters'][n]['z']:.1f}, "
            f"expected {ch['parameters'][n]['expected_delta']:+.4g})"
            for n in sig
        )
        lines.append(f"- {key} ({ch['what']}): {detail or 'no significant change'}")
        skipped = ch.get("not_compared", [])
        if skipped:
            lines[-1] += f" (common parameters only; not compared: {' '.join(skipped)})"
        bad = [n for n in key.split("->") if n in unconverged]
        if bad:
            lines[-1] += f" (run {', '.join(bad)} did not converge)"
    return lines


def _residual_lines(res: Mapping[str, Any]) -> list[str]:
    """The section on run I's final position residuals (empty without them)."""
    if not res:
        return []
    lines = [
        "",
        "## Final position residuals of run I (Figures 2.10-2.11, docs/residuals.md)",
        "",
        "| fit | sigma_r [in] | within 2 sigma | Gaussian groups | modes | rms r1 / r2 / r3 [in] "
        "| r3 / r1,r2 |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in res.items():
        g = r["group_rms"]
        lines.append(
            f"| {name} | {r['sigma_r']:.5f} | {100 * r['within_2_sigma']:.1f} % | "
            f"{100 * r['gaussian_within_2_sigma']:.1f} % | {r['modes']} | "
            f"{g[0]:.4f} / {g[1]:.4f} / {g[2]:.4f} | {r['z_over_xy']:.1f} |"
        )
    lines += [
        "",
        f"(thesis, run I case 5: sigma_r {THESIS_SIGMA_R_IN} in, unimodal, >= 95 % within 2 sigma)",
    ]
    return lines


def _flag(r: Mapping[str, Any]) -> str:
    """The table's ``flagged`` cell: a run that did not converge is never "no"."""
    if not r.get("converged", True):
        return "yes (not converged)"
    return "yes" if r["flagged"] else "no"


def _improvement(ratio: float) -> str:
    """``66x better``, ``1.3x better``, ``no better`` or ``2.1x worse`` (RMS before / after).

    A correction that did not reduce the error is never called better.
    """
    if ratio >= 10:
        return f"{ratio:.0f}x better"
    if ratio >= 1.05:
        return f"{ratio:.1f}x better"
    if ratio > 1 / 1.05:
        return "no better"
    return f"{1 / ratio:.1f}x worse"
