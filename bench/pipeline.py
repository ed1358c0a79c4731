"""The end-to-end run: static campaign, vibration campaign, decomposition, history, report.

``run_all(out_dir, seed=...)`` is ``calbench run``: on the embedded A4 default

1. the static campaign (:mod:`bench.static.campaign`) into ``out/static``;
2. the vibration data collection at the 12 vibration postures and the modal
   test, on the same robot (its true geometry with the compliant dynamic
   model), into ``out/vibration`` (FRF files; reused when ``resume``);
3. the vibrational decomposition (:mod:`calib.vibration.decompose`) of the stacked
   end-effector receptances into the spectra of ``a2 b2 c2`` (thesis Figure
   3.11) and with ``theta01`` added (Figure 3.13), with the Jacobian of the
   final static identification, against the true parameter vibrations
   (matrix-weighted over the postures, docs/design.md);
4. the session recorded in the history store;
5. ``out/report.html`` (self-contained, figures embedded), ``out/summary.json``
   and CSV tables.
"""

from __future__ import annotations

import csv
import io
import json
import time
from collections.abc import Callable
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from bench.dynamics import A4_VIBRATION_COMPLIANCE, TABLE_3_1_HZ, ServoSettings
from bench.report.figures import _plt, save_figure
from bench.report.html import Report
from bench.robot.a4 import a4_posture_plan
from bench.static.campaign import StaticCampaignConfig, make_lab, run_static_campaign
from bench.vibration.calibration import parameter_truth, posture_jacobian, world_receptance
from bench.vibration.campaign import save_frf
from bench.vibration.experiments import COLLECTION_POSTURES, modal_test
from bench.vibration.rig import EE_ACCELEROMETER, build_rig
from bench.vibration.shaker_test import Excitation, linear_model, run_test
from calib.io.files import atomic_write_text, write_json
from calib.static.results import code_version
from calib.vibration.decompose import decompose
from calib.vibration.postures import matrix_weighted_truth, stack_postures

__all__ = ["run_all"]

SELECTION = ("a2", "b2", "c2")
K_SOFT = 7.0e4  # N/m
REDUNDANT = ("a2", "b2", "c2", "theta01")


def _load_frf(path: Path) -> dict | None:
    if not path.exists():
        return None
    z = np.load(path)
    return {k: z[k] for k in ("freq_hz", "H", "coherence", "lines", "exact", "outputs")}


def _posture_data(
    truth,
    static_model,
    k,
    exc,
    rng,
    folder: Path,
    resume: bool,
    seed: int,
    compliance=A4_VIBRATION_COMPLIANCE,
    tag: str = "posture",
    servo=None,
):
    """Receptance, coherence, Jacobian and truth at vibration posture ``k``."""
    theta = a4_posture_plan()[k - 1]
    rig = build_rig(
        truth, theta, accelerometers=EE_ACCELEROMETER, compliance=compliance, servo=servo
    )
    lin = linear_model(rig)
    path = folder / f"{tag}-{k:02d}.npz"
    saved = _load_frf(path) if resume else None
    if saved is None:
        test = run_test(rig, exc, rng, lin=lin)
        save_frf(test, path, seed=seed)
        saved = _load_frf(path)
    lines = saved["lines"]
    f = saved["freq_hz"][lines]
    outputs = tuple(str(s) for s in saved["outputs"])
    rec = world_receptance(saved["H"][:, lines], outputs, f, rig)
    coh = saved["coherence"][:, lines]
    names_all = tuple(dict.fromkeys(SELECTION + REDUNDANT))
    truth_spec = parameter_truth(rig, lin, f, names_all)
    J = posture_jacobian(static_model, theta, names_all)
    return {
        "freq": f,
        "rec": rec,
        "coh": coh,
        "J": J,
        "truth": truth_spec,
        "names": names_all,
        "H": saved["H"][:, lines],
        "exact": saved["exact"],
    }


def _decompose(data: list[dict], names: tuple[str, ...]):
    allnames = data[0]["names"]
    cols = [allnames.index(n) for n in names]
    Js = [d["J"][:, cols] for d in data]
    Ys = [d["rec"] for d in data]
    Ws = [np.clip(d["coh"], 0, 1) for d in data]
    X, Y, W = stack_postures(Js, Ys, Ws)
    dec = decompose(X, Y, weights=W, names=names)
    truth = matrix_weighted_truth(Js, [d["truth"][cols] for d in data], Ws)
    return dec, truth


def _spectra_figure(freq, dec, truth, names, path, title):
    plt = _plt()
    fig, axes = plt.subplots(
        len(names), 1, figsize=(7, 2.1 * len(names)), sharex=True, squeeze=False
    )
    for ax, n in zip(axes[:, 0], names, strict=True):
        i = dec.index(n)
        unit = "rad/N" if n.startswith("theta") else "m/N"
        ax.semilogy(freq, np.abs(dec.spectra[i]), lw=0.9, label="estimate")
        ax.semilogy(freq, np.abs(truth.spectra[i]) + 1e-30, "k:", lw=1, label="truth (weighted)")
        ax.set_ylabel(f"|{n}| [{unit}]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_title(title)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("frequency [Hz]")
    return save_figure(fig, path)


def _agreement(dec, truth, coh: np.ndarray, names) -> dict:
    """Error of each spectrum against its truth on the coherent, well-determined lines.

    Lines: median coherence over the stacked rows above 0.9 and the truth above
    three standard errors (elsewhere an estimate is noise around a tiny truth and
    its dB error says nothing). ``z_rms`` is over all coherent lines.
    """
    out = {}
    ok = coh > 0.9
    for n in names:
        i = dec.index(n)
        est, tru, std = dec.spectra[i], truth.spectra[i], dec.std[i]
        sig = ok & (np.abs(tru) > 3 * std)
        db = 20 * np.log10(np.abs(est[sig]) / np.abs(tru[sig]))
        ph = np.degrees(np.angle(est[sig] / tru[sig]))
        z = np.abs((est[ok] - tru[ok]) / std[ok])
        out[n] = {
            "median_abs_db": float(np.median(np.abs(db))) if db.size else None,
            "p95_abs_db": float(np.percentile(np.abs(db), 95)) if db.size else None,
            "median_abs_phase_deg": float(np.median(np.abs(ph))) if ph.size else None,
            "lines": int(sig.sum()),
            "z_rms": float(np.sqrt(np.mean(z**2))) if z.size else None,
        }
    return out


def _write_csv(path: Path, header: list[str], rows: list[list]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def run_all(
    out_dir: str | Path,
    *,
    seed: int = 20261212,
    resume: bool = False,
    history: str | Path | None = None,
    exc: Excitation | None = None,
    postures: tuple[int, ...] = COLLECTION_POSTURES,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """The main job (module docstring). Returns the summary.

    ``postures`` (static plan numbers, default the thesis' twelve) and ``exc``
    can be reduced for a quick run.
    """
    say = progress or (lambda m: None)
    out = Path(out_dir)
    (out / "vibration").mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    exc = exc or Excitation(period_s=4.0, n_periods=3, n_realizations=4)
    config = StaticCampaignConfig(seed=seed, cases=(5,))
    say("static campaign")
    static_summary = _cached_json(out / "static" / "summary.json") if resume else None
    if static_summary is None:
        static_summary = run_static_campaign(config, out / "static", progress=say)
    lab = make_lab(config, np.random.default_rng(seed))
    truth = lab.truth
    from calib.io.files import read_measurements, read_model
    from calib.static.identify import identify

    nominal = read_model(out / "static" / "run-I" / "model.toml")
    data_I = read_measurements(out / "static" / "run-I" / "data.csv", nominal)
    from bench.static.campaign import declared_noise

    static_result = identify(nominal, data_I, noise=declared_noise(lab))
    rng = np.random.default_rng(seed + 1)
    data = []
    for k in postures:
        say(f"vibration posture {k}")
        data.append(
            _posture_data(truth, static_result.model, k, exc, rng, out / "vibration", resume, seed)
        )
    # the same with compliance only where the selected parameters are: exact recovery.
    # The joints are then held by brakes at 600 Hz (just below the integrator's
    # stability limit), and the selected joints are made soft (at most 7e4 N/m, damping
    # ratio kept), so that the brakes' own give is about 0.1 % of the motion
    only = tuple(
        replace(
            c,
            stiffness=min(c.stiffness, K_SOFT),
            damping=c.damping * np.sqrt(min(c.stiffness, K_SOFT) / c.stiffness),
        )
        for c in A4_VIBRATION_COMPLIANCE
        if c.parameter in SELECTION
    )
    stiff = ServoSettings(mode="brakes", brake_hz=600.0, brake_damping_ratio=0.2)
    short = replace(exc, period_s=2.0, n_periods=2, n_realizations=3)
    exact_data = []
    for k in postures:
        say(f"vibration posture {k}, compliance only in {', '.join(SELECTION)}")
        exact_data.append(
            _posture_data(
                truth,
                static_result.model,
                k,
                short,
                rng,
                out / "vibration",
                resume,
                seed,
                compliance=only,
                tag="selected-only",
                servo=stiff,
            )
        )
    say("decomposition")
    freq = data[0]["freq"]
    coh_min = np.median(np.concatenate([d["coh"] for d in data]), axis=0)
    dec, tru = _decompose(data, SELECTION)
    dec_r, tru_r = _decompose(data, REDUNDANT)
    fig311 = _spectra_figure(
        freq,
        dec,
        tru,
        SELECTION,
        out / "spectra-a2-b2-c2.png",
        "Parameter vibration spectra (cf. thesis Figure 3.11)",
    )
    fig313 = _spectra_figure(
        freq,
        dec_r,
        tru_r,
        REDUNDANT,
        out / "spectra-with-theta01.png",
        "With theta01 added (cf. thesis Figure 3.13)",
    )
    agree = _agreement(dec, tru, coh_min, SELECTION)
    dec_x, tru_x = _decompose(exact_data, SELECTION)
    coh_x = np.median(np.concatenate([d["coh"] for d in exact_data]), axis=0)
    agree_x = _agreement(dec_x, tru_x, coh_x, SELECTION)
    fig_x = _spectra_figure(
        exact_data[0]["freq"],
        dec_x,
        tru_x,
        SELECTION,
        out / "spectra-selected-only.png",
        "Compliance only in a2, b2, c2: estimate against truth",
    )
    ratio_a2 = float(np.median(np.abs(dec_r.spectrum("a2")) / np.abs(dec.spectrum("a2"))))
    say("modal test")
    modal_path = out / "modal.json"
    modal = _cached_json(modal_path) if resume else None
    if modal is None:
        mt = modal_test(truth, np.random.default_rng(seed + 2), exc=exc)
        modal = {
            "frequencies_hz": mt.frequencies_hz.tolist(),
            "truth_frequencies_hz": mt.model_frequencies_hz.tolist(),
            "thesis_frequencies_hz": list(TABLE_3_1_HZ),
            "matches": [
                {
                    "identified_hz": float(mt.frequencies_hz[i]),
                    "truth_hz": float(mt.model_frequencies_hz[j]),
                    "mac": float(m),
                }
                for (i, j), m in zip(mt.pairs, mt.mac_diagonal, strict=True)
            ],
        }
        write_json(modal, modal_path)
    summary = {
        "format": "calbench-run/1",
        "code_version": code_version(),
        "seed": seed,
        "static": {
            name: {
                k: r[k]
                for k in (
                    "holdout_rms_before_in",
                    "holdout_rms_after_in",
                    "noise_floor_in",
                    "p_value",
                    "flagged",
                )
            }
            for name, r in static_summary["runs"].items()
        },
        "static_changes": {k: v["significant"] for k, v in static_summary["changes"].items()},
        "decomposition": {
            "parameters": list(SELECTION),
            "explained_median": float(np.nanmedian(dec.explained)),
            "bias_where_compliance_is_elsewhere_too": agree,
            "selected_only": {
                "agreement_where_coherence_above_0.9": agree_x,
                "explained_median": float(np.nanmedian(dec_x.explained)),
            },
            "redundant_case": {
                "parameters": list(REDUNDANT),
                "rank": dec_r.identifiability.rank,
                "condition_number": dec_r.identifiability.condition_number,
                "a2_magnitude_ratio_median": ratio_a2,
            },
        },
        "modal": modal,
        "wall_time_s": time.perf_counter() - t0,
    }
    if history is not None:
        summary["history"] = _record_history(history, static_result, dec, freq, seed)
    _write_tables(out, static_result, dec, tru, freq)
    write_json(summary, out / "summary.json")
    _report(out, summary, static_summary, fig311, fig313, data, freq, fig_x)
    return summary


def _cached_json(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


def _record_history(path, static_result, dec, freq, seed) -> dict:
    """Record this session (static estimates with covariance, parameter spectra)."""
    from calib.history import ParameterSpectrum, open_store
    from calib.static.results import result_record

    spectra = []
    for n in dec.names:
        v, sd = dec.spectrum(n), dec.std[dec.index(n)]
        # lines without a standard error cannot be tested: give them a huge one
        big = 1e3 * float(np.nanmax(np.abs(v))) if np.any(np.isfinite(v)) else 1.0
        sd = np.where(np.isfinite(sd) & (sd > 0), sd, big)
        unit = "rad/N" if n.startswith("theta") else "m/N"
        spectra.append(ParameterSpectrum(n, np.asarray(freq), np.nan_to_num(v), sd, unit))
    taken = datetime.now(UTC).replace(microsecond=0)
    with open_store(path) as store:
        sid = store.record_session(
            static_result.model,
            taken_at=taken,
            result_record=result_record(static_result),
            spectra=spectra,
            settings={"seed": seed},
            label=f"calbench run, seed {seed}",
            code_version=code_version(),
        )
        n = len(store.sessions(static_result.model))
        flags = [f.describe() for f in store.flag_changes(static_result.model)] if n > 1 else []
    return {"store": str(path), "session_id": sid, "sessions": n, "flags": flags}


def _write_tables(out: Path, res, dec, tru, freq) -> None:
    f = res.model.unit_factors()
    rows = []
    for col, idx in enumerate(res.estimated):
        p = res.model.parameters[idx]
        rows.append(
            [
                p.name,
                p.number,
                res.model.unit_labels()[idx],
                res.model.vector()[idx] / f[idx],
                res.std[col] / f[idx],
            ]
        )
    _write_csv(out / "static-estimates.csv", ["name", "number", "unit", "estimate", "std"], rows)
    rows = [
        [float(fr)]
        + [
            v
            for n in dec.names
            for v in (abs(dec.spectrum(n)[k]), abs(tru.spectra[dec.index(n)][k]))
        ]
        for k, fr in enumerate(freq)
    ]
    header = ["freq_hz"] + [c for n in dec.names for c in (f"|{n}|", f"|{n}| truth")]
    _write_csv(out / "parameter-spectra.csv", header, rows)


def _report(out: Path, s: dict, static_summary: dict, fig311, fig313, data, freq, fig_x) -> None:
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
    sec.pre((st / "table-2.2.txt").read_text())
    for png, cap in (
        ("residuals.png", "Residual histograms, run I case 5 (Figures 2.10-2.11)"),
        ("estimates-a1.png", "Final estimates of a1 across runs and cases (Fig. 2.8)"),
        ("estimates-b2.png", "Final estimates of b2 (Fig. 2.9)"),
        ("warmup.png", "Warm-up drift (preliminary run)"),
    ):
        if (st / png).exists():
            sec.figure(st / png, cap)
    sec.pre((st / "summary.md").read_text())
    sec = rep.section("Vibration: FRFs with coherence")
    d0 = data[0]
    png = out / "frf-posture-5.png"
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for r, lab in enumerate("xyz"):
        axes[0].semilogy(freq, np.abs(d0["H"][r]), lw=0.8, label=f"measured {lab}")
        axes[0].semilogy(freq, np.abs(d0["exact"][r]), "k:", lw=0.6)
        axes[1].plot(freq, d0["coh"][r], lw=0.7)
    axes[0].set_ylabel("|inertance| [(m/s^2)/N]")
    axes[0].legend(fontsize=7)
    axes[1].set_ylabel("coherence")
    axes[1].set_xlabel("frequency [Hz]")
    axes[0].set_title("End-effector inertance at posture 5 (dotted: exact model)")
    save_figure(fig, png)
    sec.figure(png, "End-effector inertance FRFs and coherence, posture 5")
    sec = rep.section("Modal test against the model and Table 3.1")
    m = s["modal"]
    sec.table(
        ["Table 3.1 [Hz]", "model [Hz]", "identified [Hz]", "MAC"],
        [
            [
                th,
                tr,
                next(
                    (x["identified_hz"] for x in m["matches"] if abs(x["truth_hz"] - tr) < 1e-9),
                    "-",
                ),
                next((x["mac"] for x in m["matches"] if abs(x["truth_hz"] - tr) < 1e-9), "-"),
            ]
            for th, tr in zip(m["thesis_frequencies_hz"], m["truth_frequencies_hz"], strict=False)
        ],
        left=0,
    )
    sec = rep.section("Vibrational calibration: parameter spectra against their truth")
    dd = s["decomposition"]
    sec.text(
        f"Median share of the end-effector vibration explained by {', '.join(SELECTION)}: "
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
    sec.table(
        hdr,
        [
            [n, v["median_abs_db"], v["p95_abs_db"], v["median_abs_phase_deg"], v["lines"]]
            for n, v in sx["agreement_where_coherence_above_0.9"].items()
        ],
    )
    sec.figure(fig_x, "Compliance only in a2, b2, c2: estimates against truth")
    sec.text(
        "The compliant model of the A4 (compliance everywhere): bias of a2, b2, c2 "
        "against their true vibration, since the rest of the end effector's vibration "
        "is attributed to them:"
    )
    bias = dd["bias_where_compliance_is_elsewhere_too"]
    sec.table(
        hdr,
        [
            [n, v["median_abs_db"], v["p95_abs_db"], v["median_abs_phase_deg"], v["lines"]]
            for n, v in bias.items()
        ],
    )
    sec.figure(fig311, "a2, b2, c2 spectra against the matrix-weighted truth (Figure 3.11)")
    rc = dd["redundant_case"]
    sec.text(
        f"With theta01 added: rank {rc['rank']}, condition number "
        f"{rc['condition_number']:.3g}; |a2| changes by a median factor "
        f"{rc['a2_magnitude_ratio_median']:.3g} (the thesis saw three orders of magnitude)."
    )
    sec.figure(fig313, "Spectra with theta01 added (Figure 3.13)")
    rep.write(out / "report.html")
