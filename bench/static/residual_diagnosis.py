"""Why the lab's Figure 2.10 has side lobes: each candidate cause switched off in turn.

Run I of the default campaign's lab (same truth, same postures, the same
random draws for every variant) is measured with one effect of the lab
changed at a time and fitted with Table 2.1's case 5 without declared noise,
as the thesis' Figures 2.10-2.11 are; :class:`ResidualShape` measures the
pooled position residuals. The candidates are the instruments (backlash and
approach, servo holding, encoder quantization, CMA noise), the physics
(warm-up, compliance, gravity) and the geometry case 5 does not estimate
(:data:`bench.static.residual_shape.AXIS_TILTS`); a last, hypothetical
variant adds an isotropic error of the size of the thesis' ``sigma_r`` to
every coordinate. docs/residuals.md shows the table :func:`diagnosis_table`
renders; ``tools/residual_diagnosis.py`` regenerates it and its figure.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, fields, replace

import numpy as np

from bench.static.campaign import StaticCampaignConfig, make_lab
from bench.static.experiments import collect_run, thesis_runs
from bench.static.lab import StaticLab
from bench.static.plans import thesis_plan
from bench.static.residual_shape import (
    AXIS_TILTS,
    THESIS_SIGMA_R_IN,
    ResidualShape,
    residual_shape,
)
from calib.static.identify import CalibrationResult, identify
from calib.static.measurements import MeasurementSet
from calib.static.selection import thesis_case
from calib.units import INCH

__all__ = [
    "THESIS_SIGMA_R_IN",
    "VARIANTS",
    "DiagnosisRow",
    "diagnose",
    "diagnosis_table",
    "survey_line",
    "truth_survey",
]


@dataclass(frozen=True, eq=False)
class _Unquantized(StaticLab):
    """The lab whose controller commands the exact (fractional) encoder counts."""

    def command(self, theta: np.ndarray) -> np.ndarray:
        return self.controller.readings_for(np.atleast_2d(theta))


def _unquantized(lab: StaticLab) -> StaticLab:
    return _Unquantized(**{f.name: getattr(lab, f.name) for f in fields(lab)})


def _tilts_nominal(lab: StaticLab) -> StaticLab:
    v, vn = lab.truth.vector().copy(), lab.controller.vector()
    for name in AXIS_TILTS:
        i = lab.truth.parameter(name).index
        v[i] = vn[i]
    return replace(lab, truth=lab.truth.with_vector(v))


def _no_backlash(lab: StaticLab) -> StaticLab:
    assert lab.servo is not None
    return replace(lab, servo=replace(lab.servo, backlash=np.zeros_like(lab.servo.backlash)))


def _random_approach(lab: StaticLab) -> StaticLab:
    assert lab.servo is not None
    return replace(lab, servo=replace(lab.servo, approach="random"))


def _isotropic(data: MeasurementSet, rng: np.random.Generator) -> MeasurementSet:
    e = THESIS_SIGMA_R_IN * INCH * rng.standard_normal(data.position.shape)
    return replace(data, position=data.position + e)


#: (label, change of the lab, change of the measured data)
VARIANTS: tuple[
    tuple[
        str,
        Callable[[StaticLab], StaticLab] | None,
        Callable[[MeasurementSet, np.random.Generator], MeasurementSet] | None,
    ],
    ...,
] = (
    ("the lab as it is", None, None),
    ("no backlash", _no_backlash, None),
    ("no servo (no backlash, no holding jitter)", lambda lab: replace(lab, servo=None), None),
    ("random approach (+/- half the lost motion)", _random_approach, None),
    ("no encoder quantization", _unquantized, None),
    ("no CMA noise", lambda lab: replace(lab, cma=replace(lab.cma, noise=0.0)), None),
    (
        "no warm-up, compliance or gravity",
        lambda lab: replace(lab, warmup=None, compliance=(), gravity=False),
        None,
    ),
    (f"true {' '.join(AXIS_TILTS)} nominal", _tilts_nominal, None),
    (
        f"true {' '.join(AXIS_TILTS)} nominal; no warm-up, compliance or gravity",
        lambda lab: replace(_tilts_nominal(lab), warmup=None, compliance=(), gravity=False),
        None,
    ),
    (f"+ {THESIS_SIGMA_R_IN} in isotropic error per coordinate (what-if)", None, _isotropic),
)


@dataclass(frozen=True, eq=False)
class DiagnosisRow:
    """One variant of the lab and the shape of its case-5 residuals.

    Attributes
    ----------
    label : str
    shape : ResidualShape
        Of the case-5 fit [in].
    fit : CalibrationResult
        The case-5 fit of run I's data.
    """

    label: str
    shape: ResidualShape
    fit: CalibrationResult


def diagnose(
    seed: int = StaticCampaignConfig().seed, labels: tuple[str, ...] | None = None
) -> tuple[DiagnosisRow, ...]:
    """Run I with each variant of :data:`VARIANTS`, fitted with case 5.

    Parameters
    ----------
    seed : int
        Seed of the lab's truth (:func:`bench.static.campaign.make_lab`); the
        measurements of every variant draw from ``seed + 1``.
    labels : tuple of str, optional
        Only these variants (default: all).

    Returns
    -------
    tuple of DiagnosisRow
        In the order of :data:`VARIANTS`.
    """
    lab = make_lab(StaticCampaignConfig(seed=seed), np.random.default_rng(seed))
    c5 = thesis_case(lab.controller, 5)
    rows = []
    for label, change_lab, change_data in VARIANTS:
        if labels is not None and label not in labels:
            continue
        rng = np.random.default_rng(seed + 1)
        lab_v = lab if change_lab is None else change_lab(lab)
        run = collect_run(lab_v, thesis_runs()[0], rng, plan=thesis_plan(), n_holdout=1)
        data = run.data if change_data is None else change_data(run.data, rng)
        fit = identify(lab.controller, data, params=c5)
        rows.append(DiagnosisRow(label, residual_shape(fit), fit))
    return tuple(rows)


def diagnosis_table(rows: tuple[DiagnosisRow, ...]) -> str:
    """The Markdown table of docs/residuals.md (lengths in inches).

    Parameters
    ----------
    rows : tuple of DiagnosisRow

    Returns
    -------
    str
        Header, separator and one line per row, newline-terminated.
    """
    out = [
        "| run I, case 5 | sigma_r [in] | within 2 sigma | Gaussian groups | modes "
        "| rms r1 / r2 / r3 [in] |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        s = r.shape
        g = s.group_rms
        out.append(
            f"| {r.label} | {s.sigma_r:.5f} | {100 * s.within_2_sigma:.1f} % | "
            f"{100 * s.gaussian_within_2_sigma:.1f} % | {s.modes} | "
            f"{g[0]:.4f} / {g[1]:.4f} / {g[2]:.4f} |"
        )
    return "\n".join(out) + "\n"


def truth_survey(seeds: range) -> dict[str, tuple[ResidualShape, ...]]:
    """The lab as it is and without axis tilts, compliance and gravity, over several truths.

    Parameters
    ----------
    seeds : range
        Seeds of the lab's truth (:func:`diagnose`).

    Returns
    -------
    dict of str to tuple of ResidualShape
        Per variant label, one case-5 shape per seed.
    """
    labels = (VARIANTS[0][0], VARIANTS[8][0])
    shapes: dict[str, list[ResidualShape]] = {k: [] for k in labels}
    for seed in seeds:
        for row in diagnose(seed, labels):
            shapes[row.label].append(row.shape)
    return {k: tuple(v) for k, v in shapes.items()}


def survey_line(label: str, shapes: tuple[ResidualShape, ...]) -> str:
    """One Markdown bullet of docs/residuals.md: medians and ranges over the truths."""
    w = np.array([s.within_2_sigma for s in shapes]) * 100
    modes = [s.modes for s in shapes]
    lobed = sum(m > 1 for m in modes)
    zr = np.median([s.z_over_xy for s in shapes])
    g = np.median([s.gaussian_within_2_sigma for s in shapes]) * 100
    return (
        f"- {label}: {np.median(w):.1f} % within 2 sigma (median; {w.min():.1f}-{w.max():.1f} %; "
        f"Gaussian groups {g:.1f} %), more than one mode in {lobed} of {len(shapes)}, "
        f"r3 / r1,r2 {zr:.1f} (median)"
    )
