"""The end-to-end run: static campaign, vibration campaign, decomposition, history, report.

``run_all(out_dir, seed=...)`` is ``calbench run``: on the embedded A4 default

1. the static campaign (:mod:`bench.static.campaign`) into ``out/static``;
   its typed result (:class:`bench.static.records.StaticCampaignResult`) gives
   the true robot and run I's final identification to what follows;
2. the vibration data collection at the 12 vibration postures and the modal
   test, on the same robot (its true geometry with the compliant dynamic
   model), into ``out/vibration`` (FRF files) and ``out/modal.json``
   (:class:`bench.vibration.experiments.ModalRecord`), the true robot and
   run I's model in ``out/vibration/models.json`` (SI, exact);
3. the vibrational decomposition (:mod:`bench.vibration.session`) of the stacked
   end-effector receptances into the spectra of ``a2 b2 c2`` (thesis Figure
   3.11) and with ``theta01`` added (Figure 3.13), with the Jacobian of the
   final static identification, against the true parameter vibrations
   (matrix-weighted over the postures, docs/design.md);
4. the session recorded in the history store;
5. ``out/report.html`` (self-contained, figures embedded) and ``out/summary.md``
   (the same text, :mod:`bench.report.run_text`), ``out/summary.json`` (every
   number the two quote) and CSV tables (:mod:`bench.report.run_report`).

With ``resume`` the saved files stand in for the simulations: the static
campaign is read back from ``out/static`` (:func:`bench.static.records.load_static_campaign`),
the FRF files and ``modal.json`` from where they were written.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from bench.dynamics import A4_VIBRATION_COMPLIANCE, ServoSettings
from bench.report.complete import complete_json
from bench.report.figure_3_13 import figure_3_13, figure_3_13_case
from bench.report.run_report import spectra_figure, write_report, write_tables
from bench.report.run_summary import (
    THESIS,
    decomposition_json,
    modal_checks,
    static_estimates,
    static_json,
)
from bench.report.run_text import HOLDOUT_RATIO_LIMIT
from bench.robot.a4 import a4_posture_plan
from bench.robot.masses import with_true_compliance
from bench.stages import StageClock, StageTime
from bench.static.campaign import StaticCampaignConfig, run_static_campaign
from bench.static.records import StaticCampaign, load_static_campaign
from bench.vibration.campaign import write_modal_outputs
from bench.vibration.experiments import COLLECTION_POSTURES, ModalRecord, modal_test
from bench.vibration.session import PostureRecord, frf_path, vibration_session
from bench.vibration.session_decomposition import (
    SessionDecomposition,
    decompose_session,
    parameter_spectra,
)
from bench.vibration.shaker_test import Excitation
from bench.vibration.static_prior import campaign_posterior, with_static_uncertainty
from calib.io import write_json
from calib.kinematics.model import RobotModel
from calib.version import code_version

__all__ = [
    "COMPLETE",
    "REDUNDANT",
    "SELECTION",
    "HistoryEntry",
    "RunResult",
    "run_all",
]

SELECTION = ("a2", "b2", "c2")
K_SOFT = 7.0e4  # N/m
REDUNDANT = ("a2", "b2", "c2", "theta01")
#: every parameter the compliant A4 vibrates: one per compliant joint, and the chain
#: joints' give under their servos (theta0<i>); docs/decomposition.md
COMPLETE = tuple(
    dict.fromkeys(
        [c.parameter for c in A4_VIBRATION_COMPLIANCE] + [f"theta0{i}" for i in range(1, 5)]
    )
)


@dataclass(frozen=True)
class HistoryEntry:
    """Where the session went in the history store.

    Attributes
    ----------
    store : str
        Path of the store.
    session_id : int
    sessions : int
        Sessions of the robot in the store, this one included.
    flags : tuple of str
        :meth:`calib.history.ChangeFlag.describe` of every change flagged
        against the first session (none with a single session).
    """

    store: str
    session_id: int
    sessions: int
    flags: tuple[str, ...]

    def to_json(self) -> dict[str, Any]:
        """The ``history`` entry of ``summary.json``."""
        return {
            "store": self.store,
            "session_id": self.session_id,
            "sessions": self.sessions,
            "flags": list(self.flags),
        }


@dataclass(frozen=True, eq=False)
class RunResult:
    """What ``calbench run`` produced.

    Attributes
    ----------
    seed : int
    static : StaticCampaign
        The static campaign (fresh, or read back on resume).
    postures : tuple of PostureRecord
        The vibration tests with compliance everywhere.
    selected_only_postures : tuple of PostureRecord
        The tests with compliance only in :data:`SELECTION`.
    decomposition, redundant, selected_only : SessionDecomposition
        ``SELECTION`` and ``REDUNDANT`` from ``postures``, ``SELECTION`` from
        ``selected_only_postures``.
    modal : ModalRecord
    history : HistoryEntry or None
    wall_time_s : float
    record : dict
        The ``calbench-run/1`` record written to ``summary.json``.
    stages : tuple of StageTime
        CPU and wall time of each stage (also in ``timing.json``).
    """

    seed: int
    static: StaticCampaign
    postures: tuple[PostureRecord, ...]
    selected_only_postures: tuple[PostureRecord, ...]
    decomposition: SessionDecomposition
    redundant: SessionDecomposition
    selected_only: SessionDecomposition
    modal: ModalRecord
    history: HistoryEntry | None
    wall_time_s: float
    record: Mapping[str, Any] = field(repr=False, default_factory=dict)
    stages: tuple[StageTime, ...] = ()

    @property
    def explained_median(self) -> float:
        """Median share of the end effector's vibration ``SELECTION`` explains."""
        return float(np.nanmedian(self.decomposition.decomposition.explained))

    @property
    def selected_only_explained_median(self) -> float:
        """The same with compliance only in ``SELECTION``."""
        return float(np.nanmedian(self.selected_only.decomposition.explained))

    def to_json(self) -> dict[str, Any]:
        """The ``calbench-run/1`` record (``summary.json``)."""
        return dict(self.record)


def _selected_only_compliance() -> tuple:
    """Compliance only where the selected parameters are, the selected joints made soft.

    The joints are then held by brakes (``_BRAKES``), and the selected joints
    are made soft (at most ``K_SOFT``, damping ratio kept), so that the brakes'
    own give is about 0.1 % of the motion: the decomposition should then
    recover the truth within its standard errors (the report says, from the
    rms |z| of each parameter, whether it does).
    """
    return tuple(
        replace(
            c,
            stiffness=min(c.stiffness, K_SOFT),
            damping=c.damping * np.sqrt(min(c.stiffness, K_SOFT) / c.stiffness),
        )
        for c in A4_VIBRATION_COMPLIANCE
        if c.parameter in SELECTION
    )


#: brakes at 600 Hz, just below the integrator's stability limit
_BRAKES = ServoSettings(mode="brakes", brake_hz=600.0, brake_damping_ratio=0.2)


def _si(model: RobotModel) -> dict[str, float]:
    return {p.name: float(x) for p, x in zip(model.parameters, model.vector(), strict=True)}


def _sag_model(final: RobotModel, values: Mapping[str, float] | None) -> RobotModel:
    """Run I's fit with compliance terms from its SI values by name, or ``final`` without one.

    The vibration Jacobian is taken where this model's compliance puts each
    posture under gravity (docs/decomposition.md); its mass table is the one
    the static fit used (:func:`bench.robot.masses.a4_mass_table`).
    """
    if not values:
        return final
    from bench.robot.masses import with_compliance

    model = with_compliance(final, [n[2:] for n in values if n.startswith("C_")])
    v = model.vector().copy()
    for p in model.parameters:
        v[p.index] = float(values[p.name])
    return model.with_vector(v)


def _static_stage(out: Path, seed: int, resume: bool, say) -> tuple[StaticCampaign, RobotModel]:
    """The static campaign, run or (``resume``) read back with the exact models.

    ``vibration/models.json`` keeps the true robot, run I's identified model
    and run I's fit with compliance terms (the vibration Jacobian's sag) in
    SI exactly (JSON floats round-trip), so that a resumed run rebuilds the
    very rigs (site attitudes) and Jacobians of the first; the campaign's own
    files hold them in file units. Returns the campaign and the sag model
    (:func:`_sag_model`).
    """
    path = out / "vibration" / "models.json"
    if resume and path.exists():
        si = json.loads(path.read_text())
        saved = load_static_campaign(out / "static", truth_si=si["truth"], final_si=si["run_I"])
        if saved is not None:
            return saved, _sag_model(saved.final_model, si.get("run_I_compliance"))
    static = run_static_campaign(StaticCampaignConfig(seed=seed), out / "static", say)
    fit = static.runs["I"].compliance
    record = {
        "format": "calbench-run-models/1",
        "code_version": code_version(),
        "seed": seed,
        "note": "parameters in SI (m, rad, per reading), by name",
        "truth": _si(static.truth),
        "run_I": _si(static.final_model),
        "run_I_compliance": None if fit is None else _si(fit.result.model),
    }
    write_json(record, path)
    return static, _sag_model(static.final_model, record["run_I_compliance"])


def run_all(
    out_dir: str | Path,
    *,
    seed: int = 20261212,
    resume: bool = False,
    history: str | Path | None = None,
    exc: Excitation | None = None,
    postures: tuple[int, ...] = COLLECTION_POSTURES,
    progress: Callable[[str], None] | None = None,
) -> RunResult:
    """The main job (module docstring).

    Parameters
    ----------
    out_dir : str or Path
        Output folder (created if missing).
    seed : int
        Seed of the static campaign (and of the true robot); the vibration
        tests draw from ``seed + 1``, the modal test from ``seed + 2``.
    resume : bool
        Read the saved static campaign, FRF files and ``modal.json`` instead of
        simulating again.
    history : str or Path, optional
        History store to record the session in (none without it).
    exc : Excitation, optional
        Of the vibration tests; default 4 s periods, 3 periods, 4 realizations,
        each started at the rig's periodic steady state (``start="steady"``:
        one period discarded instead of the 2-14 a start from rest needs; the
        main job's CPU time, docs/speed.md). The modal test always starts from
        rest (its records, and the README's modal figures, are those of that
        test).
    postures : tuple of int
        Static plan postures of the vibration tests (default the thesis' twelve);
        fewer, with a shorter ``exc``, for a quick run.
    progress : callable, optional
        Called with one line of text as each stage starts and one with its
        CPU and wall time as it ends (:class:`bench.stages.StageClock`).

    Returns
    -------
    RunResult
        ``to_json()`` is the ``calbench-run/1`` record written to
        ``summary.json``: ``static`` (per run: held-out error against the exact
        positions before/after [in], noise floor [in] and their ratio,
        chi-square, converged, flagged), ``static_changes``, ``static_cases``
        (Table 2.1), ``static_preliminary``, ``static_correction``,
        ``static_estimates`` (a1, b2 with each run's truth), ``thesis``,
        ``report_limits``, ``decomposition`` (with each rms |z|'s honest range,
        :func:`bench.report.run_summary.z_rms_range`), ``modal`` (:meth:`ModalRecord.to_json`),
        ``modal_checks``, ``history`` (with a store); the wall and CPU time,
        per stage too, go to ``timing.json``.
    """
    say = progress or (lambda m: None)
    out = Path(out_dir)
    (out / "vibration").mkdir(parents=True, exist_ok=True)
    clock = StageClock(say)
    exc = exc or Excitation(period_s=4.0, n_periods=3, n_realizations=4, start="steady")
    say("static campaign")
    clock.begin("static campaign")
    static, sagging = _static_stage(out, seed, resume, say)
    truth, final = static.truth, static.final_model
    rng = np.random.default_rng(seed + 1)
    names = tuple(dict.fromkeys(SELECTION + REDUNDANT + COMPLETE))
    common = dict(names=names, folder=out / "vibration", resume=resume, seed=seed)
    clock.begin(f"vibration, {len(postures)} postures")
    data = vibration_session(
        truth,
        final,
        postures,
        exc,
        rng,
        compliance=A4_VIBRATION_COMPLIANCE,
        tag="posture",
        with_truth=True,
        progress=lambda m: say(f"vibration {m}"),
        **common,
    )
    short = replace(exc, period_s=2.0, n_periods=2, n_realizations=3)
    clock.begin(f"vibration, compliance only in {', '.join(SELECTION)}")
    exact_data = vibration_session(
        truth,
        final,
        postures,
        short,
        rng,
        compliance=_selected_only_compliance(),
        servo=_BRAKES,
        tag="selected-only",
        with_truth=True,
        progress=lambda m: say(f"vibration {m}, compliance only in {', '.join(SELECTION)}"),
        **common,
    )
    say("decomposition")
    clock.begin("decomposition")
    sel, red, only = (
        decompose_session(data, SELECTION),
        decompose_session(data, REDUNDANT),
        decompose_session(exact_data, SELECTION),
    )
    # every compliance selected: the Jacobian where run I's compliance fit puts each
    # posture under gravity, with the accelerometer's gravity tilt (docs/decomposition.md)
    complete_data = [r.with_static_model(sagging) for r in data]
    # and the static model's uncertainty in the standard errors (errors in variables)
    posterior = campaign_posterior(out / "static", sagging, truth, seed)
    cov = None
    if posterior is not None:
        complete_data = with_static_uncertainty(complete_data, sagging, posterior)
        cov = posterior.covariance
    complete = decompose_session(complete_data, COMPLETE, gravity_tilt=True, static_covariance=cov)
    per_posture = None
    if cov is not None:  # validation: the static term of each posture's own truth
        per_posture = decompose_session(
            complete_data,
            COMPLETE,
            gravity_tilt=True,
            static_covariance=cov,
            static_per_posture=True,
        )
    # the lab's check of the estimator: the same decomposition with the lab's own static
    # model (the true geometry and compliance, sagged by calib), which no user has
    lab_static = with_true_compliance(truth, A4_VIBRATION_COMPLIANCE)
    true_data = [r.with_static_model(lab_static) for r in data]
    true_static = decompose_session(true_data, COMPLETE, gravity_tilt=True)
    cases = _figure_3_13_cases(data)
    clock.begin("spectra figures")
    figures = {
        "fig311": spectra_figure(
            sel,
            out / "spectra-a2-b2-c2.png",
            "Parameter vibration spectra (cf. thesis Figure 3.11)",
            final,
        ),
        **{
            f"fig313_{key}": figure_3_13(case, out / f"figure-3.13-{key}.png", final)
            for key, case in cases.items()
        },
        "fig_x": spectra_figure(
            only,
            out / "spectra-selected-only.png",
            "Compliance only in a2, b2, c2: estimate against truth",
            final,
        ),
    }
    say("modal test")
    clock.begin("modal test")
    modal = _modal_stage(out / "modal.json", truth, seed, replace(exc, start="rest"), resume)
    entry = None
    if history is not None:
        clock.begin("history store")
        raw = [frf_path(out / "vibration", "posture", k) for k in postures]
        entry = _record_history(history, final, static.final_record, sel, seed, raw)
    clock.begin("tables, summary and report")
    write_tables(out, final, static.final_record, sel)
    summary = {
        "format": "calbench-run/1",
        "code_version": code_version(),
        "seed": seed,
        "thesis": THESIS,
        "report_limits": {"holdout_over_floor": HOLDOUT_RATIO_LIMIT},
        **static_json(static),
        "static_estimates": static_estimates(static, out),
        "decomposition": {
            **decomposition_json(
                sel, red, only, selection=SELECTION, redundant=REDUNDANT, rows=3 * len(postures)
            ),
            "figure_3_13": {key: case.to_json() for key, case in cases.items()},
            "complete": complete_json(complete, complete_data, cov, per_posture),
            "complete_true_static": complete_json(true_static, true_data),
        },
        "modal": modal.to_json(),
        "modal_checks": modal_checks(modal),
    }
    if entry is not None:
        summary["history"] = entry.to_json()
    write_json(summary, out / "summary.json")
    write_report(out, summary, figures, data[0])
    clock.end()
    # run metadata apart, so that every other file repeats byte for byte for a seed
    timing = clock.to_json()
    say(
        f"total: {timing['cpu_s']:.1f} s CPU (of which MuJoCo rollout "
        f"{timing['rollout_cpu_s']:.1f} s), {timing['total_s']:.1f} s wall"
    )
    write_json(timing, out / "timing.json")
    wall_time_s = timing["total_s"]
    return RunResult(
        seed,
        static,
        tuple(data),
        tuple(exact_data),
        sel,
        red,
        only,
        modal,
        entry,
        wall_time_s,
        summary,
        tuple(clock.stages),
    )


def _figure_3_13_cases(data: list[PostureRecord]) -> dict:
    """Figure 3.13 with the project's postures and with those of one elbow sign among them."""
    one = [r for r in data if a4_posture_plan()[r.posture - 1][1] > 0]
    cases = {"project": figure_3_13_case("project", data, SELECTION, REDUNDANT)}
    if 0 < len(one) < len(data):
        cases["one_elbow_sign"] = figure_3_13_case("one elbow sign", one, SELECTION, REDUNDANT)
    return cases


def _modal_stage(path: Path, truth, seed: int, exc: Excitation, resume: bool) -> ModalRecord:
    saved = ModalRecord.read(path) if resume else None
    if saved is not None:
        return saved
    mt = modal_test(truth, np.random.default_rng(seed + 2), exc=exc)
    record = ModalRecord.from_test(mt, seed=seed, excitation=exc)
    write_modal_outputs(mt, path.with_name(path.stem), seed=seed)
    record.write(path)
    return record


def _record_history(
    path: str | Path,
    model: RobotModel,
    record: Mapping[str, Any],
    session: SessionDecomposition,
    seed: int,
    raw: list[Path],
) -> HistoryEntry:
    """Record this session (static estimates with covariance, parameter spectra).

    The FRF files of its postures are referenced by SHA-256, not stored.
    """
    from calib.history import RawFile, open_store

    taken = datetime.now(UTC).replace(microsecond=0)
    with open_store(path) as store:
        sid = store.record_session(
            model,
            taken_at=taken,
            result_record=record,
            spectra=parameter_spectra(session, model),
            settings={"seed": seed},
            label=f"calbench run, seed {seed}",
            code_version=code_version(),
            raw_files=[RawFile.of(p) for p in raw],
        )
        n = len(store.sessions(model))
        flags = tuple(f.describe() for f in store.flag_changes(model)) if n > 1 else ()
    return HistoryEntry(str(path), int(sid), n, flags)
