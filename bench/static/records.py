"""Typed results of the virtual static campaign and the files that record them.

:func:`bench.static.campaign.run_static_campaign` returns a
:class:`StaticCampaignResult`: the lab (truth and nominal controller), the
preliminary runs, each calibration run with its identifications, the
comparisons between runs and the correction experiment, as objects.
:meth:`StaticCampaignResult.summary` is the ``calbench-static-summary/1``
record of ``summary.json`` (lengths in inches, the model file's unit) and
:meth:`StaticCampaignResult.markdown` the ``summary.md`` text; both are
derived from the objects, never the other way round.

:class:`SavedStaticCampaign` is what a later job (``calbench run --resume``)
reads back from a campaign folder: the summary record, run I's
``result.json`` record and model and the truth, with the same members
(:class:`StaticCampaign`) as the in-memory result.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

from bench.static.correction import CorrectionResult
from bench.static.experiments import CalibrationRun, Repeatability, WarmupDrift
from bench.static.lab import StaticLab
from bench.static.residual_shape import ResidualShape
from bench.static.validate import RunChange, Validation
from calib.io import atomic_write_text, write_json
from calib.kinematics.model import RobotModel
from calib.static.identify import CalibrationResult
from calib.static.noise import NoiseModel
from calib.static.report import convergence_table
from calib.version import code_version

from .saved_campaign import SavedStaticCampaign, load_static_campaign
from .summary import RunFigures, run_figures, significant_changes, summary_markdown

__all__ = [
    "Comparison",
    "Preliminary",
    "SavedStaticCampaign",
    "StaticCampaign",
    "StaticCampaignResult",
    "StaticRun",
    "load_static_campaign",
]

SUMMARY_FORMAT = "calbench-static-summary/1"


@dataclass(frozen=True, eq=False)
class Preliminary:
    """The three preliminary runs of thesis section 2.3.5.

    Attributes
    ----------
    cma : Repeatability
        Repeated CMA readings of fixed targets [m].
    robot_one_way, robot_random : Repeatability
        Repeated postures approached from one side and at random [m].
    warmup : WarmupDrift or None
        Drift from a cold start (None when the scenario has no warm-up).
    true_time_constant_s : float or None
        The lab's warm-up time constant [s].
    """

    cma: Repeatability
    robot_one_way: Repeatability
    robot_random: Repeatability
    warmup: WarmupDrift | None
    true_time_constant_s: float | None

    def to_json(self, length_factor: float) -> dict[str, Any]:
        """The ``preliminary.json`` record (lengths divided by ``length_factor``).

        Parameters
        ----------
        length_factor : float
            Metres per file length unit (the nominal model's ``length_factor``).

        Returns
        -------
        dict
        """
        L = length_factor
        cma, one, rnd, drift = self.cma, self.robot_one_way, self.robot_random, self.warmup
        return {
            "cma": {
                "std_per_axis_in": cma.pooled_std / L,
                "max_deviation_in": float(cma.max_deviation.max() / L),
            },
            "robot_one_way": {
                "std_per_axis_in": one.pooled_std / L,
                "max_deviation_in": float(one.max_deviation.max() / L),
                "iso_rp_in": float(one.iso_rp.max() / L),
            },
            "robot_random": {
                "std_per_axis_in": rnd.pooled_std / L,
                "max_deviation_in": float(rnd.max_deviation.max() / L),
                "iso_rp_in": float(rnd.iso_rp.max() / L),
            },
            "warmup": None
            if drift is None
            else {
                "max_error_in": drift.max_error / L,
                "time_constant_s": drift.time_constant_s,
                "true_time_constant_s": self.true_time_constant_s,
            },
            "convention": "'+/-' figures are per-axis standard deviations of repeated readings "
            "(CMA included for the robot); max_deviation is the largest distance "
            "of a repeat from the mean; iso_rp is ISO 9283 RP",
        }


@dataclass(frozen=True, eq=False)
class StaticRun:
    """One calibration run (I-IV) and its identifications.

    Attributes
    ----------
    run : CalibrationRun
        The data (noisy and exact) and the effective truth.
    result : CalibrationResult
        Automatic base set with the declared noise.
    expected : CalibrationResult
        The same parameters identified from the exact data: what the
        identification should find from these physics.
    cases : dict of str to CalibrationResult
        ``"auto"`` (``result``) and ``"case N"`` for the Table 2.1 cases run.
    validation : Validation
        ``result`` against ``expected`` and the held-out postures.
    record : dict
        The ``calbench-result/1`` record of ``result`` written to ``result.json``
        (with the held-out check).
    compliance : ComplianceFit, optional
        A loaded run identified with compliance terms (docs/compliance.md).
    """

    run: CalibrationRun
    result: CalibrationResult
    expected: CalibrationResult
    cases: Mapping[str, CalibrationResult]
    validation: Validation
    record: Mapping[str, Any]
    compliance: Any = None


@dataclass(frozen=True, eq=False)
class Comparison:
    """The change between two runs, measured and expected.

    Attributes
    ----------
    before, after : str
        Run names.
    what : str
        What differs between the runs.
    change : RunChange
        Of the automatic-base-set estimates (or of the compliance fits').
    expected : RunChange
        Of the estimates from exact data (what the physics changed).
    """

    before: str
    after: str
    what: str
    change: RunChange
    expected: RunChange

    @property
    def key(self) -> str:
        """``"I->II"`` and so on."""
        return f"{self.before}->{self.after}"

    def to_json(self) -> dict[str, Any]:
        """The entry of ``summary.json["changes"]`` (deltas in file units).

        ``not_compared`` lists the parameters only one of the two fits estimates.
        """
        c, ce = self.change, self.expected
        return {
            "what": self.what,
            "significant": list(c.significant),
            "threshold_z": c.threshold,
            "not_compared": list(c.not_compared),
            "parameters": {
                n: {
                    "delta": float(d),
                    "std": float(s),
                    "z": float(z),
                    "expected_delta": float(ed),
                    "z_vs_expected": float((d - ed) / s),
                }
                for n, d, s, z, ed in zip(c.names, c.delta, c.std, c.z, ce.delta, strict=True)
            },
        }


class StaticCampaign(Protocol):
    """What the end-to-end job needs of a static campaign, fresh or read back."""

    @property
    def final_model(self) -> RobotModel:
        """Run I's identified model (automatic base set, declared noise)."""
        ...

    @property
    def final_record(self) -> Mapping[str, Any]:
        """Run I's ``result.json`` record."""
        ...

    def summary(self) -> dict[str, Any]:
        """The ``summary.json`` record."""
        ...

    def markdown(self) -> str:
        """The ``summary.md`` text."""
        ...

    def table_2_2(self) -> str:
        """The ``table-2.2.txt`` text."""
        ...

    def run_figures(self) -> dict[str, RunFigures]:
        """Per run, the figures of ``summary.json``."""
        ...

    def significant_changes(self) -> dict[str, tuple[str, ...]]:
        """Per comparison, the significant parameters."""
        ...

    @property
    def truth(self) -> RobotModel:
        """The true robot (cold)."""
        ...


@dataclass(frozen=True, eq=False)
class StaticCampaignResult:
    """Everything the static campaign produced.

    Attributes
    ----------
    config : StaticCampaignConfig
    lab : StaticLab
        ``lab.truth`` the true robot, ``lab.controller`` the nominal model.
    noise : NoiseModel
        The declared noise every identification used.
    preliminary : Preliminary
    runs : dict of str to StaticRun
        Runs ``"I"`` .. ``"IV"`` in order.
    thesis_case : CalibrationResult
        Run I, Table 2.1 case 5 without declared noise (Table 2.2, Figures 2.10-2.11).
    comparisons : tuple of Comparison
        I->II, II->III, II->IV, III->IV.
    correction : CorrectionResult
        The run I model driving the robot to requested targets.
    timing : dict of str to float
        ``mujoco_s``, ``identification_s``, ``total_s`` [s].
    residuals : dict of str to ResidualShape
        Run I's final position residuals without declared noise, per fit
        (``"case 5"``, ``"case 5 + axis tilts"``, ``"automatic base set"``):
        the figures of Figures 2.10-2.11 (docs/residuals.md).
    compliance_comparisons : tuple of Comparison
        The same pairs on the runs' compliance fits (:attr:`StaticRun.compliance`),
        which fit to the noise: on the parameters both fits estimate where the
        load makes more terms identifiable (``change.not_compared``); empty for
        a rigid lab.
    """

    config: Any
    lab: StaticLab
    noise: NoiseModel
    preliminary: Preliminary
    runs: Mapping[str, StaticRun]
    thesis_case: CalibrationResult
    comparisons: tuple[Comparison, ...]
    correction: CorrectionResult
    timing: Mapping[str, float] = field(default_factory=dict)
    residuals: Mapping[str, ResidualShape] = field(default_factory=dict)
    compliance_comparisons: tuple[Comparison, ...] = ()

    @property
    def truth(self) -> RobotModel:
        """The true robot (cold)."""
        return self.lab.truth

    @property
    def nominal(self) -> RobotModel:
        """The nominal model the identifications start from."""
        return self.lab.controller

    @property
    def final(self) -> CalibrationResult:
        """Run I's identification: the model the correction and the vibration use."""
        return self.runs["I"].result

    @property
    def final_model(self) -> RobotModel:
        """``final.model``."""
        return self.final.model

    @property
    def final_record(self) -> Mapping[str, Any]:
        """Run I's ``result.json`` record."""
        return self.runs["I"].record

    @property
    def changes(self) -> dict[str, Comparison]:
        """The comparisons by key (``"I->II"``, ...)."""
        return {c.key: c for c in self.comparisons}

    def summary(self) -> dict[str, Any]:
        """The ``calbench-static-summary/1`` record of ``summary.json``.

        Returns
        -------
        dict
            ``config``, ``preliminary``, ``runs`` (per run: sigma_r [in], rank,
            validation figures [in], chi-square check, per-case figures),
            ``changes``, ``changes_compliance`` (the same on the compliance
            fits; empty for a rigid lab), ``correction`` [in], ``residuals`` (run I's final
            position residuals per fit, :class:`ResidualShape` [in]). The timings
            are not in it (they differ from run to run): the campaign writes them
            to ``timing.json``.
        """
        L = self.nominal.length_factor
        corr, lab = self.correction, self.lab
        return {
            "format": SUMMARY_FORMAT,
            "code_version": code_version(),
            "config": asdict(self.config),
            "preliminary": self.preliminary.to_json(L),
            "runs": {name: _run_json(r, L) for name, r in self.runs.items()},
            "changes": {c.key: c.to_json() for c in self.comparisons},
            "changes_compliance": {c.key: c.to_json() for c in self.compliance_comparisons},
            "correction": {
                "rms_before_in": corr.rms_before / L,
                "rms_after_in": corr.rms_after / L,
                "improvement": corr.improvement,
                "quantization_in": corr.quantization / L,
                "cma_noise_3d_in": corr.cma_noise / L,
                "servo_jitter": None if lab.servo is None else list(map(float, lab.servo.jitter)),
            },
            "residuals": {name: r.to_json() for name, r in self.residuals.items()},
        }

    def markdown(self) -> str:
        """``summary.md``: :func:`summary_markdown` of :meth:`summary`."""
        return summary_markdown(self.summary())

    def table_2_2(self) -> str:
        """``table-2.2.txt``: the convergence of run I, case 5 (thesis Table 2.2 layout)."""
        return (
            "Run I, case 5 (thesis Table 2.2 layout; SSQ in in^2)\n\n"
            + convergence_table(self.thesis_case)
            + "\n"
        )

    def run_figures(self) -> dict[str, RunFigures]:
        """Per run, the figures of :meth:`summary` (:func:`run_figures`)."""
        return run_figures(self.summary())

    def significant_changes(self) -> dict[str, tuple[str, ...]]:
        """Per comparison, the significant parameters (:func:`significant_changes`)."""
        return significant_changes(self.summary())

    def write_summary(self, out_dir: str | Path) -> dict[str, Any]:
        """Write ``summary.json`` and ``summary.md`` into ``out_dir``; return the record."""
        out = Path(out_dir)
        s = self.summary()
        write_json(s, out / "summary.json")
        atomic_write_text(out / "summary.md", summary_markdown(s))
        return s


def _run_json(r: StaticRun, L: float) -> dict[str, Any]:
    res, v = r.result, r.validation
    return {
        "description": r.run.spec.description,
        "sigma_r_in": res.statistics.sigma_r / L,
        "rank": res.identifiability.rank,
        "max_abs_z_vs_expected": v.max_abs_z,
        "holdout_rms_before_in": v.holdout_rms_before / L,
        "holdout_rms_after_in": v.holdout_rms_after / L,
        "noise_floor_in": v.noise_floor / L,
        "chi2": res.noise_check.chi2,
        "dof": res.noise_check.dof,
        "p_value": res.noise_check.p_value,
        "converged": res.converged,
        # a run that did not converge is flagged whatever its chi-square says
        "flagged": bool(res.noise_check.p_value < 1e-3 or not res.converged),
        "cases": {
            sel: {
                "sigma_r_in": c.statistics.sigma_r / L,
                "rank": c.identifiability.rank,
                "converged": c.converged,
                "p_value": c.noise_check.p_value,
            }
            for sel, c in r.cases.items()
        },
    } | ({} if r.compliance is None else {"compliance": r.compliance.to_json(L)})
