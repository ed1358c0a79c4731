"""The virtual-lab commands: example, static, modal, vibration, run and wear."""

from __future__ import annotations

from pathlib import Path

from bench.cli.common import EXIT_OK, check_writable, say
from calib.errors import CalibInputError

__all__ = ["cmd_example", "cmd_modal", "cmd_run", "cmd_static", "cmd_vibration", "cmd_wear"]


def cmd_example(args) -> int:
    from bench.examples import DEFAULT_SEED, make_a4_example

    seed = DEFAULT_SEED if args.seed is None else args.seed
    make_a4_example(args.out, seed)
    print(f"wrote the A4 example (seed {seed}) into {args.out}")
    return EXIT_OK


def cmd_static(args) -> int:
    """The virtual static campaign (bench.static.campaign) with progress on stderr."""
    from bench.static.campaign import StaticCampaignConfig, run_static_campaign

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
    result = run_static_campaign(config, out, progress=say(args.quiet))
    print(result.markdown())
    print(f"wrote {out}/ (run-I .. run-IV, summary.json, summary.md, figures)")
    return EXIT_OK


def cmd_modal(args) -> int:
    from bench.vibration.campaign import DEFAULT_SEED, run_modal

    check_writable(args.out)
    rec = run_modal(
        args.out, seed=DEFAULT_SEED if args.seed is None else args.seed, progress=say(args.quiet)
    )
    print("identified modes vs the model's eigenvalues (and thesis Table 3.1):")
    for m in rec.matches:
        print(
            f"  {m.identified_hz:7.2f} Hz  model {m.truth_hz:7.2f} Hz  "
            f"({m.error_percent:+.2f} %)  MAC {m.mac:.3f}"
        )
    print("  not identified: " + ", ".join(f"{f:.2f}" for f in rec.unmatched_truth_hz))
    print("  thesis: " + ", ".join(f"{f:g}" for f in rec.thesis_frequencies_hz))
    print(f"wrote {args.out}")
    return EXIT_OK


def cmd_vibration(args) -> int:
    from bench.vibration.campaign import DEFAULT_SEED, run_vibration

    seed = DEFAULT_SEED if args.seed is None else args.seed
    out = Path(args.out or f"reports/vibration-{seed}")
    out.mkdir(parents=True, exist_ok=True)
    s = run_vibration(out, seed=seed, preliminary=not args.no_preliminary, progress=say(args.quiet))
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
    check_writable(history)
    s = run_all(out, seed=seed, resume=args.resume, history=history, progress=say(args.quiet))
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

    check_writable(args.out)
    r = run_wear_scenario(args.out, seed=args.seed, progress=say(args.quiet))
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
