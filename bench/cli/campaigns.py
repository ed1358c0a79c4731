"""The virtual-lab commands: example, static, modal, vibration, run and wear."""

from __future__ import annotations

import sys
from pathlib import Path

from bench.cli.common import EXIT_NOT_CONVERGED, EXIT_OK, say
from bench.cli.outputs import check_folder, check_outputs, created_folder

__all__ = ["cmd_example", "cmd_modal", "cmd_run", "cmd_static", "cmd_vibration", "cmd_wear"]


def cmd_example(args) -> int:
    """``calbench example``: the seeded A4 example data set (bench.examples).

    Parameters
    ----------
    args : argparse.Namespace
        The sub-command's options (:func:`bench.cli.main._build_parser`).

    Returns
    -------
    int
        Exit status (0).
    """
    from bench.examples import DEFAULT_SEED, make_a4_example

    seed = DEFAULT_SEED if args.seed is None else args.seed
    check_folder("--out", args.out)
    with created_folder(args.out) as out:  # no empty folder left if it fails
        make_a4_example(out, seed)
    print(f"wrote the A4 example (seed {seed}) into {args.out}")
    return EXIT_OK


def cmd_static(args) -> int:
    """``calbench static``: the virtual static campaign (bench.static.campaign).

    Prints the campaign's ``summary.md``; progress on stderr.

    Parameters
    ----------
    args : argparse.Namespace
        The sub-command's options (:func:`bench.cli.main._build_parser`).

    Returns
    -------
    int
        Exit status: 0, or 1 when a run's identification did not converge.
    """
    check_folder("--out", args.out or "reports")  # before the heavy imports
    from bench.static.campaign import StaticCampaignConfig, run_static_campaign
    from calib.units import INCH

    # --seed, --cases and --cma-noise-in are validated by the parser (bench.cli.options)
    config = StaticCampaignConfig(
        **({} if args.seed is None else {"seed": args.seed}),
        scenario=args.scenario,
        plan=args.plan,
        cases=args.cases,
        cma_noise=args.cma_noise_in * INCH,
    )
    out = Path(args.out or f"reports/static-{config.seed}")
    check_folder("--out", out)
    with created_folder(out):
        result = run_static_campaign(config, out, progress=say(args.quiet))
    print(result.markdown())
    print(f"wrote {out}/ (run-I .. run-IV, summary.json, summary.md, figures)")
    failed = [name for name, r in result.summary()["runs"].items() if not r["converged"]]
    if failed:  # exit 1 as for calibrate: the files are written, but they are no result
        print(f"calbench: runs {', '.join(failed)} did not converge", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    return EXIT_OK


def cmd_modal(args) -> int:
    """``calbench modal``: the modal test; prints the matches of its ``ModalRecord``.

    Parameters
    ----------
    args : argparse.Namespace
        The sub-command's options (:func:`bench.cli.main._build_parser`).

    Returns
    -------
    int
        Exit status (0).
    """
    from bench.vibration.campaign import DEFAULT_SEED, run_modal

    check_outputs({}, {"--out": args.out})
    rec = run_modal(
        args.out, seed=DEFAULT_SEED if args.seed is None else args.seed, progress=say(args.quiet)
    )
    print("identified modes vs the model's eigenvalues (and thesis Table 3.1):")
    for m in rec.matches:
        print(
            f"  {m.identified_hz:7.2f} Hz  model {m.truth_hz:7.2f} Hz  "
            f"({m.error_percent:+.2f} %)  damping {100 * m.identified_damping:.2f} % "
            f"model {100 * m.truth_damping:.2f} % ({m.damping_error_percent:+.1f} %)  "
            f"MAC {m.mac:.3f}"
        )
    print("  not identified: " + (", ".join(f"{f:.2f}" for f in rec.unmatched_truth_hz) or "none"))
    print(f"  references: shaker orientations {', '.join(rec.orientations)}")
    print("  thesis: " + ", ".join(f"{f:g}" for f in rec.thesis_frequencies_hz))
    print(f"wrote {args.out}")
    return EXIT_OK


def cmd_vibration(args) -> int:
    """``calbench vibration``: preliminary tests and the 12 postures (run_vibration).

    Parameters
    ----------
    args : argparse.Namespace
        The sub-command's options (:func:`bench.cli.main._build_parser`).

    Returns
    -------
    int
        Exit status (0).
    """
    from bench.vibration.campaign import DEFAULT_SEED, run_vibration

    seed = DEFAULT_SEED if args.seed is None else args.seed
    out = Path(args.out or f"reports/vibration-{seed}")
    check_folder("--out", out)
    with created_folder(out):
        v = run_vibration(
            out, seed=seed, preliminary=not args.no_preliminary, progress=say(args.quiet)
        )
    for name, g in v.preliminary.items():
        sep = g.separation
        print(
            f"{name:12s} max {sep.max_db:5.1f} dB at {sep.where_hz:.1f} Hz, typical "
            f"{sep.typical_db:.2f} dB (thesis: {g.thesis})"
        )
    for k, p in v.postures.items():
        print(
            f"posture {k:>2}: coherence > 0.9 on {100 * p.coherence_share:.0f} % of "
            f"lines, |H| error / Bendat-Piersol bound rms {p.magnitude_error_over_bound_rms:.2f}"
        )
    print(f"wrote {out}/ ({v.wall_time_s:.0f} s)")
    return EXIT_OK


def cmd_run(args) -> int:
    """``calbench run``: the end-to-end main job (bench.pipeline.run_all).

    Parameters
    ----------
    args : argparse.Namespace
        The sub-command's options (:func:`bench.cli.main._build_parser`).

    Returns
    -------
    int
        Exit status (0).
    """
    from bench.pipeline import run_all
    from bench.report.figure_3_13 import figure_3_13_line

    seed = 20261212 if args.seed is None else args.seed
    out = Path(args.out or f"reports/run-{seed}")
    # the store goes inside --out unless --history names one: a run writes only where it
    # is told (one store shared by several runs follows the robot over time)
    history = Path(args.history) if args.history else out / "history.sqlite"
    check_folder("--out", out)
    if args.history is not None:
        check_outputs({}, {"--history": history})
    with created_folder(out):
        r = run_all(out, seed=seed, resume=args.resume, history=history, progress=say(args.quiet))
    from bench.labels import HELDOUT_EXACT

    run_i = r.static.run_figures()["I"]
    print(
        f"static: {HELDOUT_EXACT} {run_i.holdout_rms_before_in:.4f} -> "
        f"{run_i.holdout_rms_after_in:.5f} in (run I)"
        + (
            ""
            if run_i.compliance_holdout_rms_after_in is None
            else f", {run_i.compliance_holdout_rms_after_in:.5f} in with the compliance terms"
        )
        + "; changes: "
        + "; ".join(
            f"{k} {', '.join(v) or 'none'}" for k, v in r.static.significant_changes().items()
        )
    )
    print(
        "modes identified: "
        + ", ".join(f"{m.identified_hz:.1f}" for m in r.modal.matches)
        + " Hz (thesis: "
        + ", ".join(f"{f:g}" for f in r.modal.thesis_frequencies_hz)
        + ")"
    )
    print(
        f"decomposition a2 b2 c2: explains {100 * r.explained_median:.0f} % of the "
        f"end effector's vibration (compliance everywhere), "
        f"{100 * r.selected_only_explained_median:.0f} % when the compliance is "
        "exactly there"
    )
    print(figure_3_13_line(r.record["decomposition"].get("figure_3_13", {})))
    h = r.history
    if h:
        print(
            f"history: session {h.session_id} of {h.sessions} in {h.store}; "
            f"flags: {'; '.join(h.flags) or 'none'}"
        )
    print(f"wrote {out}/report.html and summary.json ({r.wall_time_s:.0f} s)")
    return EXIT_OK


def cmd_wear(args) -> int:
    """``calbench wear``: the predictive-maintenance scenario into a history store.

    Parameters
    ----------
    args : argparse.Namespace
        The sub-command's options (:func:`bench.cli.main._build_parser`).

    Returns
    -------
    int
        Exit status (0).
    """
    from bench.vibration.wear import run_wear_scenario

    check_outputs({}, {"--out": args.out})
    r = run_wear_scenario(args.out, seed=args.seed, progress=say(args.quiet))
    print(f"{r.sessions} monthly sessions; the radial bearing degrades from month {r.onset + 1} on")
    for f in r.flags:
        print(f"  flagged {f.taken_at:%Y-%m}: {f.parameter} at {f.freq_hz:.2f} Hz (z = {f.z:.1f})")
    if not r.flags:
        print("  no change flagged")
    return EXIT_OK
