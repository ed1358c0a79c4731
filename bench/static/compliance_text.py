"""The words of ``summary.md`` about a run identified with compliance terms.

Every number comes from the run's ``summary.json`` entry
(:meth:`bench.static.compliance_fit.ComplianceFit.to_json`); the words that
judge (flagged) are computed from those numbers.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["compliance_lines"]


def _term(name: str, t: Mapping[str, float]) -> str:
    return (
        f"- {name}: stiffness {t['stiffness']:.3g} N m/rad (lab truth {t['stiffness_truth']:.3g}); "
        f"C = {t['estimate']:.3g} +/- {t['std']:.2g} rad/(N m), "
        f"{abs(t['z']):.1f} standard errors from the truth"
    )


def compliance_lines(runs: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Lines of ``summary.md`` for the runs that carry a ``compliance`` entry.

    Parameters
    ----------
    runs : dict
        ``summary.json["runs"]``.

    Returns
    -------
    list of str
        Empty when no run was identified with compliance terms.
    """
    out: list[str] = []
    for name, r in runs.items():
        c = r.get("compliance")
        if c is None:
            continue
        ratio = c["holdout_rms_after_in"] / c["noise_floor_in"]
        rigid = r["holdout_rms_after_in"] / r["noise_floor_in"]
        nested, held = c["nested"], c["holdout_check"]
        flag = "flagged" if nested["flagged"] else "not flagged"
        held_flag = "flagged" if held["flagged"] else "not flagged"
        out += [
            "",
            f"Run {name} with the compliance terms {', '.join(c['parameters'])} identified "
            f"(docs/compliance.md): held-out error against the exact positions "
            f"{c['holdout_rms_after_in']:.5f} in (its covariance predicts "
            f"{c['predicted_holdout_in']:.5f} in; p {held['p_value']:.2g} over "
            f"{held['dof']:.1f} degrees of freedom, {held_flag} at 0.001), "
            f"{ratio:.2f}x the noise floor ({rigid:.2f}x without them); the same fit to the "
            f"exact data leaves {c['model_error_in']:.5f} in "
            f"({c['model_error_in'] / c['noise_floor_in']:.2f}x the floor: the model error); "
            f"chi2 {c['chi2']:.1f} / {c['dof']}, "
            f"p {c['p_value']:.3g}. The fit without them against this one: "
            f"delta chi2 {nested['delta_chi2']:.1f} / {nested['dof']}, p {nested['p_value']:.3g} "
            f"({flag} at 0.001).",
            "",
        ]
        out += [_term(n, t) for n, t in c["terms"].items()]
        combined = sorted(c.get("combinations", {}))
        if combined:
            out.append(
                f"- {', '.join(combined)}: in redundancy groups (estimates are combinations, "
                "checked against the expected estimate)"
            )
    return out
