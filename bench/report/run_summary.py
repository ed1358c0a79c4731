"""The ``calbench-run/1`` summary's entries, computed from the stages' typed results.

What :func:`bench.pipeline.run_all` writes to ``summary.json`` beside the
campaigns' own records: the static figures per run and Table 2.1 case, the a1
and b2 estimates with each run's truth, the modal checks and the rms |z|
ranges of an honest estimator, so that every number the report quotes
(:mod:`bench.report.run_text`) is a value of the record.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from bench.static.records import StaticCampaign
from bench.vibration.experiments import ModalRecord
from bench.vibration.session_decomposition import SessionDecomposition, agreement

__all__ = [
    "ESTIMATE_FIGURES",
    "THESIS",
    "Z_ALPHA",
    "decomposition_json",
    "modal_checks",
    "static_estimates",
    "static_json",
    "z_rms_range",
]

#: the static summary figures of each run that the run summary repeats
_STATIC_KEYS = (
    "holdout_rms_before_in",
    "holdout_rms_after_in",
    "noise_floor_in",
    "chi2",
    "dof",
    "p_value",
    "converged",
    "flagged",
)
#: the parameters whose estimates across runs and cases are plotted (thesis Figures 2.8-2.9)
ESTIMATE_FIGURES = ("a1", "b2")
#: the thesis' figures the report quotes beside the lab's (section 2.3.5, preliminary runs)
THESIS = {
    "cma_repeatability_in": 0.001,
    "robot_one_way_in": 0.002,
    "robot_random_in": 0.008,
    "warmup_in": 0.010,
}
#: one-sided level of the honest-estimator range of an rms |z| (docs/report.md)
Z_ALPHA = 1e-3


def static_json(static: StaticCampaign) -> dict[str, Any]:
    """The static entries: per-run figures, changes, Table 2.1 cases, preliminary, correction."""
    s = static.summary()
    runs = s["runs"]
    static_runs = {}
    for name, r in runs.items():
        static_runs[name] = {k: r.get(k, True) for k in _STATIC_KEYS}
        static_runs[name]["holdout_after_over_floor"] = (
            r["holdout_rms_after_in"] / r["noise_floor_in"]
        )
    return {
        "static": static_runs,
        "static_changes": {k: v["significant"] for k, v in s["changes"].items()},
        "static_cases": {name: r["cases"] for name, r in runs.items()},
        "static_preliminary": {k: v for k, v in s["preliminary"].items() if k != "convention"},
        "static_correction": {
            k: v for k, v in s["correction"].items() if k not in ("servo_jitter",)
        },
    }


def static_estimates(static: StaticCampaign, out: Path) -> dict[str, Any]:
    """Per plotted parameter: each run's truth and each case's estimate and std (file units).

    The truth is the run's effective one (``static/run-*/truth.json``). The
    estimates come from the identifications of a fresh campaign; a resumed one
    (which identifies nothing) reads them back from the previous ``summary.json``.
    ``std`` is None where the parameter was estimated but is not identifiable.
    """
    runs = getattr(static, "runs", None)
    if runs is None:
        try:
            return dict(json.loads((out / "summary.json").read_text())["static_estimates"])
        except (OSError, ValueError, KeyError):
            return {}
    record: dict[str, Any] = {}
    for name in ESTIMATE_FIGURES:
        per_run = {}
        for run, r in runs.items():
            truth = json.loads((out / "static" / f"run-{run}" / "truth.json").read_text())
            cases = {}
            for sel, res in r.cases.items():
                if name not in res.estimated_names:
                    continue
                p = res.model.parameter(name)
                f = res.model.unit_factors()[p.index]
                std = float(res.std[res.estimated_names.index(name)] / f)
                cases[sel] = {
                    "estimate": float(res.model.vector()[p.index] / f),
                    "std": std if np.isfinite(std) else None,
                    "converged": bool(res.converged),
                }
            per_run[run] = {"truth": float(truth["parameters"][name]), "cases": cases}
        record[name] = {"unit": truth["units"]["length"], "runs": per_run}
    return record


def modal_checks(modal: ModalRecord) -> dict[str, Any]:
    """The figures the report's modal sentence quotes, computed from the matches."""
    m = modal.matches
    return {
        "identified": len(m),
        "model_modes_in_band": len(m) + len(modal.unmatched_truth_hz),
        "max_abs_frequency_error_percent": max((abs(x.error_percent) for x in m), default=0.0),
        "max_abs_damping_error_percent": max(
            (abs(x.damping_error_percent) for x in m), default=0.0
        ),
        "min_mac": min((x.mac for x in m), default=0.0),
    }


def z_rms_range(lines: int, rows: int, params: int, alpha: float = Z_ALPHA) -> tuple[float, float]:
    """Range of the rms of ``|z|`` over ``lines`` lines that an honest estimator stays in.

    Per line ``|z|^2 = |e|^2 / std^2`` with circular complex normal errors and
    the std from the line's residual scale with ``dof = rows - params``:
    ``|z|^2`` is F(2, 2 dof); its mean over the lines is close to normal
    (mean ``d / (d - 2)``, ``d = 2 dof``). Returns the one-sided ``alpha``
    quantiles below and above.

    Parameters
    ----------
    lines : int
        Lines the rms is over.
    rows : int
        Stacked rows per line (3 per posture).
    params : int
        Parameters decomposed.
    alpha : float

    Returns
    -------
    (float, float)
        Lower and upper limits of the rms of ``|z|``.
    """
    from scipy import stats

    d2 = 2 * (rows - params)
    if lines < 1 or d2 <= 4:
        return float("nan"), float("nan")
    mean = d2 / (d2 - 2)
    var = 2 * d2**2 * d2 / (2 * (d2 - 2) ** 2 * (d2 - 4))
    half = stats.norm.ppf(1 - alpha) * np.sqrt(var / lines)
    return float(np.sqrt(max(mean - half, 0.0))), float(np.sqrt(mean + half))


def _with_z_range(agree: dict[str, dict], rows: int, params: int) -> dict[str, dict]:
    """Each parameter's ``z_rms_honest_range`` (None without a coherent line)."""
    for v in agree.values():
        if "z_rms_honest_range" in v:  # from the std's own degrees of freedom (agreement)
            continue
        lo, hi = z_rms_range(v["z_lines"], rows, params)
        v["z_rms_honest_range"] = [lo, hi] if np.isfinite(lo) and np.isfinite(hi) else None
    return agree


def decomposition_json(
    sel: SessionDecomposition,
    red: SessionDecomposition,
    only: SessionDecomposition,
    *,
    selection: tuple[str, ...],
    redundant: tuple[str, ...],
    rows: int,
) -> dict[str, Any]:
    """The ``decomposition`` entry: shares explained, agreement with the truth, theta01 case.

    Parameters
    ----------
    sel, red, only : SessionDecomposition
        ``selection`` and ``redundant`` decomposed with compliance everywhere,
        ``selection`` with compliance only there.
    selection, redundant : tuple of str
    rows : int
        Stacked rows per line (3 per posture).

    Returns
    -------
    dict
    """
    dec, dec_r = sel.decomposition, red.decomposition
    k = len(selection)
    return {
        "parameters": list(selection),
        "rows_per_line": rows,
        "z_alpha": Z_ALPHA,
        "explained_median": float(np.nanmedian(dec.explained)),
        "bias_where_compliance_is_elsewhere_too": _with_z_range(agreement(sel, selection), rows, k),
        "selected_only": {
            "agreement_where_coherence_above_0.9": _with_z_range(
                agreement(only, selection), rows, k
            ),
            "explained_median": float(np.nanmedian(only.decomposition.explained)),
        },
        "redundant_case": {
            "parameters": list(redundant),
            "rank": dec_r.identifiability.rank,
            "condition_number": dec_r.identifiability.condition_number,
            "a2_magnitude_ratio_median": float(
                np.median(np.abs(dec_r.spectrum("a2")) / np.abs(dec.spectrum("a2")))
            ),
        },
    }
