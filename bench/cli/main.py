"""The ``calbench`` command line.

Exit status: 0 success; 1 the identification did not converge (the result is
still written, with ``converged: false``); 2 bad input (a one-line message
naming the file and line or the parameter; no output file is written).
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from calib.errors import CalibInputError

__all__ = ["main"]

EXIT_OK, EXIT_NOT_CONVERGED, EXIT_INPUT = 0, 1, 2


def _progress(quiet: bool, header: str = ""):
    """Per-iteration progress on stderr; ``header`` is printed with the first line.

    Printing it only then keeps input errors found before the first iteration
    a single line on stderr.
    """
    if quiet:
        return None
    t0 = time.perf_counter()

    def show(log):
        if log.iteration == 0 and header:
            print(header, file=sys.stderr)
        print(
            f"  iteration {log.iteration:2d}: SSQ = {log.ssq:.6g}  "
            f"({log.evaluations} evaluations, {time.perf_counter() - t0:.2f} s)",
            file=sys.stderr,
            flush=True,
        )

    return show


def _check_writable(*paths) -> None:
    """Refuse output paths whose folder does not exist, before any work or output."""
    for dest in paths:
        if dest and not Path(dest).resolve().parent.is_dir():
            raise CalibInputError(f"cannot write {dest}: its directory does not exist")


def _add_fit_options(p: argparse.ArgumentParser) -> None:
    sel = p.add_mutually_exclusive_group()
    sel.add_argument(
        "--params",
        metavar="SPEC",
        help="parameters to estimate: numbers, ranges and names, e.g. "
        "'1-3,7-9,43-46' or 'a1,b1,theta01' (default: an automatic base set)",
    )
    sel.add_argument("--case", type=int, metavar="N", help="a case of thesis Table 2.1 (1-9)")
    p.add_argument(
        "--jacobian",
        choices=("exact", "numeric"),
        default="exact",
        help="analytic or central-difference partial derivatives (default exact)",
    )
    p.add_argument(
        "--use",
        choices=("both", "position", "attitude"),
        default="both",
        help="which measured quantities enter the fit (default both)",
    )
    p.add_argument(
        "--attitude-form",
        choices=("euler", "matrix"),
        default="euler",
        help="attitude residuals as ZYX Euler angles or rotation-matrix elements",
    )
    p.add_argument(
        "--attitude-weight",
        type=float,
        default=1.0,
        metavar="W",
        help="weight of attitude rows [rad^-2] relative to position rows "
        "[length_unit^-2] (default 1)",
    )
    p.add_argument(
        "--as-pose",
        action="store_true",
        help="convert the three or more sites of the end effector into its pose per posture "
        "first (six quantities per posture, as in thesis Table 2.2)",
    )
    p.add_argument(
        "--site-weight",
        action="append",
        default=[],
        metavar="SITE=W",
        help="weight factor for every point of a site (repeatable)",
    )
    p.add_argument(
        "--posture-weight",
        action="append",
        default=[],
        metavar="POSTURE=W",
        help="weight factor for every point of a posture (repeatable)",
    )
    p.add_argument(
        "--rank-rtol",
        type=float,
        default=1e-8,
        metavar="R",
        help="relative singular-value threshold for rank and redundancy",
    )


def _build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="calbench",
        description="Static kinematic calibration of robot manipulators (Bosnik's method) "
        "with a virtual test bench.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    c = sub.add_parser("calibrate", help="identify parameters from measured postures")
    c.add_argument("model", help="robot model file (TOML, calbench-model/1)")
    c.add_argument("data", help="measurements (CSV: posture,site,V1..Vn,x,y,z[,phi1..3][,weight])")
    c.add_argument("--out", required=True, metavar="RESULT.json", help="result file to write")
    _add_fit_options(c)
    c.add_argument(
        "--holdout",
        metavar="HOLDOUT.csv",
        help="held-out measurements: RMS position error before and after",
    )
    c.add_argument(
        "--loss",
        choices=("linear", "huber", "cauchy"),
        default="linear",
        help="robust loss against gross measurement errors (default linear)",
    )
    c.add_argument("--max-iter", type=int, default=20, metavar="N", help="iteration cap")
    c.add_argument(
        "--sigma-position",
        type=float,
        metavar="S",
        help="declared measurement noise per coordinate [length unit]: residuals are "
        "whitened and the result gets a chi-square check against it",
    )
    c.add_argument(
        "--sigma-attitude",
        type=float,
        default=0.0,
        metavar="S",
        help="declared noise of a measured Euler angle [angle unit] (with --sigma-position)",
    )
    c.add_argument(
        "--sigma-joints",
        metavar="S1,S2,...",
        help="declared servo holding noise per joint [angle or length unit] (with "
        "--sigma-position): it moves all sites of a posture together",
    )
    c.add_argument(
        "--write-model",
        metavar="MODEL.toml",
        help="also write the calibrated model in the model format",
    )
    c.add_argument(
        "--plots",
        metavar="DIR",
        help="write convergence and residual-histogram figures (PNG) into DIR",
    )
    c.add_argument("--xtx", action="store_true", help="print X^T X at the solution (Appendix C)")
    c.add_argument("--quiet", action="store_true", help="no per-iteration progress on stderr")

    i = sub.add_parser("identifiability", help="the identifiability report alone")
    i.add_argument("model")
    i.add_argument("data")
    _add_fit_options(i)
    i.add_argument("--xtx", action="store_true", help="print X^T X (Appendix C)")

    for name, helptext in (
        (
            "static",
            "the virtual static campaign: preliminary runs, runs I-IV, validation, correction",
        ),
    ):
        r = sub.add_parser(name, help=helptext)
        r.add_argument("--out", metavar="DIR", help="output folder (default reports/static-SEED)")
        r.add_argument("--seed", type=int, default=None, help="seed of the virtual lab")
        r.add_argument(
            "--scenario",
            choices=("full", "geometry"),
            default="full",
            help="full lab (servos, backlash, warm-up, compliance, gravity) or "
            "geometry, offsets and slopes only",
        )
        r.add_argument(
            "--plan",
            choices=("thesis", "uniform", "optimal"),
            default="thesis",
            help="calibration postures (default: the 36 of thesis Appendix B)",
        )
        r.add_argument(
            "--cases",
            default="1-9",
            metavar="LIST",
            help="Table 2.1 cases to identify besides the automatic base set",
        )
        r.add_argument(
            "--cma-noise-in",
            type=float,
            default=0.001,
            metavar="IN",
            help="CMA repeatability per axis [in] (default 0.001)",
        )
        r.add_argument("--quiet", action="store_true")

    rr = sub.add_parser(
        "run",
        help="the main job: static and vibration campaigns, decomposition, history, HTML report",
    )
    rr.add_argument("--out", metavar="DIR", help="output folder (default reports/run-SEED)")
    rr.add_argument("--seed", type=int, default=None)
    rr.add_argument(
        "--resume",
        action="store_true",
        help="reuse the data already in DIR instead of simulating again",
    )
    rr.add_argument(
        "--history",
        metavar="STORE.sqlite",
        help="history store to record the session in (default reports/history.sqlite)",
    )
    rr.add_argument("--quiet", action="store_true")
    mo = sub.add_parser("modal", help="the modal test at the posture of thesis Figure 3.6")
    mo.add_argument("--out", required=True, metavar="modal.json")
    mo.add_argument("--seed", type=int, default=None)
    mo.add_argument("--quiet", action="store_true")
    vb = sub.add_parser("vibration", help="preliminary vibration tests and the 12-posture run")
    vb.add_argument("--out", metavar="DIR", help="output folder (default reports/vibration-SEED)")
    vb.add_argument("--seed", type=int, default=None)
    vb.add_argument(
        "--no-preliminary",
        action="store_true",
        help="skip servos on/off, power level and orientation tests",
    )
    vb.add_argument("--quiet", action="store_true")

    w = sub.add_parser("wear", help="the predictive-maintenance wear scenario (monthly sessions)")
    w.add_argument("--out", required=True, metavar="STORE.sqlite", help="history store to fill")
    w.add_argument("--seed", type=int, default=7)
    w.add_argument("--quiet", action="store_true")

    e = sub.add_parser("example", help="write the seeded A4 example data set")
    e.add_argument("--out", required=True, metavar="DIR")
    e.add_argument("--seed", type=int, default=None)
    return parser


def _selection(args, model):
    if args.case is not None:
        return f"case:{args.case}"
    return args.params


def _load(args):
    from calib.io.files import read_measurements, read_model

    model = read_model(args.model)
    data = read_measurements(args.data, model)
    if args.as_pose:
        model, data = _as_pose(model, data)
    return model, data


def _as_pose(model, data):
    from calib.static.poses import points_to_poses

    try:
        return points_to_poses(model, data)
    except ValueError as e:
        raise CalibInputError(str(e)) from None


def _weights(items: list[str], option: str) -> dict[str, float]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not key.strip():
            raise CalibInputError(f"{option} {item!r}: expected NAME=WEIGHT")
    return out


def _fit_kwargs(args) -> dict:
    return dict(
        site_weights=_weights(args.site_weight, "--site-weight"),
        posture_weights=_weights(args.posture_weight, "--posture-weight"),
        jacobian=args.jacobian,
        use_position=args.use in ("both", "position"),
        use_attitude=args.use in ("both", "attitude"),
        attitude_form=args.attitude_form,
        attitude_weight=args.attitude_weight,
        rank_rtol=args.rank_rtol,
    )


def _noise(args, model):
    """The declared noise of ``--sigma-*`` in SI, or None."""
    from calib.static.noise import NoiseModel

    if args.sigma_position is None:
        if args.sigma_joints or args.sigma_attitude:
            raise CalibInputError("--sigma-joints/--sigma-attitude need --sigma-position")
        return None
    joints = None
    if args.sigma_joints:
        try:
            vals = [float(v) for v in args.sigma_joints.split(",")]
        except ValueError:
            raise CalibInputError(
                f"--sigma-joints {args.sigma_joints!r}: expected numbers separated by commas"
            ) from None
        if len(vals) != model.n_joints:
            raise CalibInputError(
                f"--sigma-joints: {model.n_joints} values expected (one per joint), got {len(vals)}"
            )
        f = [model.angle_factor if j == "R" else model.length_factor for j in model.joints]
        joints = [v * fj for v, fj in zip(vals, f, strict=True)]
    try:
        return NoiseModel(
            position=args.sigma_position * model.length_factor,
            attitude=args.sigma_attitude * model.angle_factor,
            joints=joints,
        )
    except ValueError as e:
        raise CalibInputError(f"--sigma-*: {e}") from None


def cmd_calibrate(args) -> int:
    from calib.io.files import read_measurements, read_model, write_json, write_model
    from calib.static.identify import identify
    from calib.static.report import convergence_table, estimates_table, statistics_text, xtx_table
    from calib.static.results import holdout_check, result_record

    _check_writable(args.out, args.write_model)
    model, data = _load(args)
    holdout = read_measurements(args.holdout, model) if args.holdout else None
    if holdout is not None and args.as_pose:
        holdout = _as_pose(read_model(args.model), holdout)[1]
    if holdout is not None and not holdout.has_position.any():
        raise CalibInputError("held-out data contain no positions", path=args.holdout)
    header = f"calibrating {model.name}: {len(data)} calibration points from {args.data}"
    result = identify(
        model,
        data,
        params=_selection(args, model),
        loss=args.loss,
        max_iter=args.max_iter,
        noise=_noise(args, model),
        callback=_progress(args.quiet, header),
        **_fit_kwargs(args),
    )
    check = holdout_check(model, result.model, holdout) if holdout is not None else None
    if result.selection_note:
        print(result.selection_note)
        print()
    print(convergence_table(result))
    print()
    print(statistics_text(result))
    print()
    print(estimates_table(result))
    print()
    print(result.identifiability.text())
    if result.noise_check is not None:
        nc = result.noise_check
        print(
            f"\nresiduals against the declared noise: chi2 = {nc.chi2:.1f} on {nc.dof} "
            f"degrees of freedom, p = {nc.p_value:.3g}"
            + ("  (larger than the noise explains)" if nc.p_value < 1e-3 else "")
        )
    if args.xtx:
        print("\nX^T X at the solution (lengths in the model unit, angles in rad):")
        print(xtx_table(result))
    if check is not None:
        L = model.length_factor
        print(
            f"\nheld-out ({check.n_points} points from {args.holdout}): RMS position error "
            f"{check.rms_before / L:.6g} -> {check.rms_after / L:.6g} {model.length_unit}"
        )
    record = result_record(
        result,
        holdout=check,
        inputs={
            "model": str(args.model),
            "data": str(args.data),
            **({"holdout": str(args.holdout)} if args.holdout else {}),
        },
    )
    if args.plots:
        from bench.report.figures import plot_convergence, plot_residual_histograms

        Path(args.plots).mkdir(parents=True, exist_ok=True)
        plot_convergence(result, Path(args.plots) / "convergence.png")
        plot_residual_histograms(result, Path(args.plots) / "residuals.png")
    if args.write_model:
        write_model(result.model, args.write_model)
    write_json(record, args.out)
    print(f"\nwrote {args.out}")
    return EXIT_OK if result.converged else EXIT_NOT_CONVERGED


def cmd_identifiability(args) -> int:
    from calib.static.identifiability import analyze
    from calib.static.report import format_xtx
    from calib.static.residuals import Problem
    from calib.static.selection import parse_selection, preference_order

    model, data = _load(args)
    spec = _selection(args, model)
    idx = parse_selection(model, spec) if spec else tuple(range(len(model.parameters)))
    kw = _fit_kwargs(args)
    try:
        data = data.reweighted(kw["site_weights"], kw["posture_weights"])
        prob = Problem(
            model,
            data,
            idx,
            kw["use_position"],
            kw["use_attitude"],
            kw["attitude_form"],
            kw["attitude_weight"],
        )
    except ValueError as e:
        raise CalibInputError(str(e)) from None
    X = prob.jacobian(prob.initial(), kw["jacobian"]) * np.sqrt(prob.row_weights)[:, None]
    names = tuple(model.parameters[i].name for i in idx)
    rep = analyze(
        X,
        names,
        unit_factors=model.unit_factors()[list(idx)],
        preference=np.array(preference_order(model))[list(idx)],
        rtol=args.rank_rtol,
    )
    print(
        f"{model.name}: {prob.n_postures} postures, {len(data)} calibration points "
        f"(at the model's initial values)"
    )
    print(rep.text())
    print("  a base set: " + " ".join(rep.base_names()))
    if args.xtx:
        print("\nX^T X (lengths in the model unit, angles in rad):")
        print(format_xtx(X, model, idx))
    return EXIT_OK


def cmd_example(args) -> int:
    from bench.examples import DEFAULT_SEED, make_a4_example

    seed = DEFAULT_SEED if args.seed is None else args.seed
    make_a4_example(args.out, seed)
    print(f"wrote the A4 example (seed {seed}) into {args.out}")
    return EXIT_OK


def cmd_static(args) -> int:
    """The virtual static campaign (bench.static.campaign) with progress on stderr."""
    from bench.static.campaign import StaticCampaignConfig, run_static_campaign, summary_markdown

    try:
        cases = tuple(n for item in args.cases.split(",") if item.strip() for n in _range(item))
        config = StaticCampaignConfig(
            **({} if args.seed is None else {"seed": args.seed}),
            scenario=args.scenario,
            plan=args.plan,
            cases=cases,
            cma_noise=args.cma_noise_in * 0.0254,
        )
    except ValueError as e:
        raise CalibInputError(f"--cases/--seed: {e}") from None
    out = Path(args.out or f"reports/static-{config.seed}")
    out.mkdir(parents=True, exist_ok=True)
    summary = run_static_campaign(config, out, progress=_say(args.quiet))
    print(summary_markdown(summary))
    print(f"wrote {out}/ (run-I .. run-IV, summary.json, summary.md, figures)")
    return EXIT_OK


def _say(quiet: bool):
    t0 = time.perf_counter()

    def say(msg):
        if not quiet:
            print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)

    return say


def cmd_modal(args) -> int:
    from bench.vibration.campaign import DEFAULT_SEED, run_modal

    _check_writable(args.out)
    rec = run_modal(
        args.out, seed=DEFAULT_SEED if args.seed is None else args.seed, progress=_say(args.quiet)
    )
    print("identified modes vs the model's eigenvalues (and thesis Table 3.1):")
    for m in rec["matches"]:
        print(
            f"  {m['identified_hz']:7.2f} Hz  model {m['truth_hz']:7.2f} Hz  "
            f"({m['error_percent']:+.2f} %)  MAC {m['mac']:.3f}"
        )
    print("  not identified: " + ", ".join(f"{f:.2f}" for f in rec["unmatched_truth_hz"]))
    print("  thesis: " + ", ".join(f"{f:g}" for f in rec["thesis_frequencies_hz"]))
    print(f"wrote {args.out}")
    return EXIT_OK


def cmd_vibration(args) -> int:
    from bench.vibration.campaign import DEFAULT_SEED, run_vibration

    seed = DEFAULT_SEED if args.seed is None else args.seed
    out = Path(args.out or f"reports/vibration-{seed}")
    out.mkdir(parents=True, exist_ok=True)
    s = run_vibration(
        out, seed=seed, preliminary=not args.no_preliminary, progress=_say(args.quiet)
    )
    for name, p in s["preliminary"].items():
        print(
            f"{name:12s} max {p['max_db']:5.1f} dB at {p['where_hz']:.1f} Hz, typical "
            f"{p['typical_db']:.2f} dB (thesis: {p['thesis']})"
        )
    for k, p in s["postures"].items():
        print(
            f"posture {k:>2}: coherence > 0.9 on {100 * p['coherence_above_0.9']:.0f} % of "
            f"lines, |H| error / Bendat-Piersol bound rms {p['magnitude_error_over_bound_rms']:.2f}"
        )
    print(f"wrote {out}/ ({s['wall_time_s']:.0f} s)")
    return EXIT_OK


def cmd_run(args) -> int:
    """The end-to-end main job (bench.pipeline.run_all)."""
    from bench.pipeline import run_all

    seed = 20261212 if args.seed is None else args.seed
    out = Path(args.out or f"reports/run-{seed}")
    history = Path(args.history or (out.parent / "history.sqlite"))
    out.mkdir(parents=True, exist_ok=True)
    _check_writable(history)
    s = run_all(out, seed=seed, resume=args.resume, history=history, progress=_say(args.quiet))
    print(
        f"static: held-out RMS {s['static']['I']['holdout_rms_before_in']:.4f} -> "
        f"{s['static']['I']['holdout_rms_after_in']:.5f} in (run I); changes: "
        + "; ".join(f"{k} {', '.join(v) or 'none'}" for k, v in s["static_changes"].items())
    )
    m = s["modal"]
    print(
        "modes identified: "
        + ", ".join(f"{x['identified_hz']:.1f}" for x in m["matches"])
        + " Hz (thesis: "
        + ", ".join(f"{f:g}" for f in m["thesis_frequencies_hz"])
        + ")"
    )
    d = s["decomposition"]
    print(
        f"decomposition a2 b2 c2: explains {100 * d['explained_median']:.0f} % of the "
        f"end effector's vibration (compliance everywhere), "
        f"{100 * d['selected_only']['explained_median']:.0f} % when the compliance is "
        "exactly there"
    )
    h = s.get("history")
    if h:
        print(
            f"history: session {h['session_id']} of {h['sessions']} in {h['store']}; "
            f"flags: {'; '.join(h['flags']) or 'none'}"
        )
    print(f"wrote {out}/report.html and summary.json ({s['wall_time_s']:.0f} s)")
    return EXIT_OK


def cmd_wear(args) -> int:
    from bench.vibration.wear import run_wear_scenario

    _check_writable(args.out)
    r = run_wear_scenario(args.out, seed=args.seed, progress=_say(args.quiet))
    print(
        f"{r['sessions']} monthly sessions; the radial bearing degrades from month "
        f"{r['onset'] + 1} on"
    )
    for taken, name, f, z in r["flags"]:
        print(f"  flagged {taken:%Y-%m}: {name} at {f:.2f} Hz (z = {z:.1f})")
    if not r["flags"]:
        print("  no change flagged")
    return EXIT_OK


def _range(item: str) -> range:
    a, _, b = item.strip().partition("-")
    return range(int(a), int(b or a) + 1)


COMMANDS = {
    "calibrate": cmd_calibrate,
    "identifiability": cmd_identifiability,
    "static": cmd_static,
    "run": cmd_run,
    "modal": cmd_modal,
    "vibration": cmd_vibration,
    "wear": cmd_wear,
    "example": cmd_example,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``calbench`` console script."""
    args = _build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except CalibInputError as e:
        print(f"calbench: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except OSError as e:
        name = e.filename or ""
        print(f"calbench: error: {name}: {e.strerror or e}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
