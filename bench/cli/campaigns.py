"""The virtual-lab commands: example, static, modal, vibration, run and wear."""

from __future__ import annotations

from pathlib import Path

from bench.cli.common import EXIT_OK, check_writable, say
from calib.errors import CalibInputError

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
    make_a4_example(args.out, seed)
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
        Exit status (0).
    """
    from bench.static.campaign import StaticCampaignConfig, run_static_campaign
    from calib.units import INCH

    try:
        cases = tuple(n for item in args.cases.split(",") if item.strip() for n in _range(item))
        config = StaticCampaignConfig(
            **({} if args.seed is None else {"seed": args.seed}),
            scenario=args.scenario,
            plan=args.plan,
            cases=cases,
            cma_noise=args.cma_noise_in * INCH,
        )
    except ValueError as e:
        raise CalibInputError(f"--cases/--seed: {e}") from None
    out = Path(args.out or f"reports/static-{config.seed}")
    out.mkdir(parents=True, exist_ok=True)
    result = run_static_campaign(config, out, progress=say(args.quiet))
    print(result.markdown())
    print(f"wrote {out}/ (run-I .. run-IV, summary.json, summary.md, figures)")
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

    check_writable(args.out)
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
    out.mkdir(parents=True, exist_ok=True)
    v = run_vibration(out, seed=seed, preliminary=not args.no_preliminary, progress=say(args.quiet))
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

    seed = 20261212 if args.seed is None else args.seed
    out = Path(args.out or f"reports/run-{seed}")
    history = Path(args.history or (out.parent / "history.sqlite"))
    out.mkdir(parents=True, exist_ok=True)
    check_writable(history)
    r = run_all(out, seed=seed, resume=args.resume, history=history, progress=say(args.quiet))
    run_i = r.static.run_figures()["I"]
    print(
        f"static: held-out RMS {run_i.holdout_rms_before_in:.4f} -> "
        f"{run_i.holdout_rms_after_in:.5f} in (run I); changes: "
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

    check_writable(args.out)
    r = run_wear_scenario(args.out, seed=args.seed, progress=say(args.quiet))
    print(f"{r.sessions} monthly sessions; the radial bearing degrades from month {r.onset + 1} on")
    for f in r.flags:
        print(f"  flagged {f.taken_at:%Y-%m}: {f.parameter} at {f.freq_hz:.2f} Hz (z = {f.z:.1f})")
    if not r.flags:
        print("  no change flagged")
    return EXIT_OK


def _range(item: str) -> range:
    a, _, b = item.strip().partition("-")
    return range(int(a), int(b or a) + 1)
