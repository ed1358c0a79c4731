"""The ``calbench`` command line.

Exit status: 0 success; 1 the identification did not converge (the result is
still written, with ``converged: false``); 2 bad input (a one-line message
naming the file and line or the parameter; no output file is written).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from bench.cli import import_robot
from bench.cli import lab as lab_cli
from bench.cli import options as opt
from bench.cli import study as study_cli
from bench.cli.calibrate import cmd_calibrate, cmd_identifiability
from bench.cli.campaigns import (
    cmd_example,
    cmd_modal,
    cmd_run,
    cmd_static,
    cmd_vibration,
    cmd_wear,
)
from bench.cli.common import EXIT_INPUT
from bench.cli.export_robot import add_export_options
from bench.cli.history import add_history_parser, cmd_history
from calib.errors import CalibInputError

__all__ = ["main"]


def _add_fit_options(p: argparse.ArgumentParser) -> None:
    sel = p.add_mutually_exclusive_group()
    sel.add_argument(
        "--params",
        type=opt.params_spec,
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
        type=opt.attitude_weight,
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
        "--keep-outliers",
        action="store_true",
        help="keep gross outliers in the fit (default: they are left out and the fit repeated)",
    )
    p.add_argument(
        "--site-weight",
        type=opt.weight_item,
        action="append",
        default=[],
        metavar="SITE=W",
        help="weight factor for every point of a site (repeatable)",
    )
    p.add_argument(
        "--posture-weight",
        type=opt.weight_item,
        action="append",
        default=[],
        metavar="POSTURE=W",
        help="weight factor for every point of a posture (repeatable)",
    )
    p.add_argument(
        "--rank-rtol",
        type=opt.rank_rtol,
        default=1e-8,
        metavar="R",
        help="relative singular-value threshold for rank and redundancy",
    )
    p.add_argument(
        "--sigma-position",
        type=opt.sigma,
        metavar="S",
        help="declared measurement noise per coordinate [length unit]: residuals are "
        "whitened and the result gets a chi-square check against it",
    )
    p.add_argument(
        "--sigma-attitude",
        type=opt.sigma,
        metavar="S",
        help="declared noise of a measured Euler angle [angle unit] (with --sigma-position)",
    )
    p.add_argument(
        "--sigma-joints",
        type=opt.sigma_list,
        metavar="S1,S2,...",
        help="declared servo holding noise per joint [angle or length unit] (with "
        "--sigma-position): it moves all sites of a posture together",
    )


def _build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``calbench`` parser; for the fits' sub-commands (``calibrate``,
    ``identifiability``), those alone: the rest is not built (~20 ms)."""
    parser = opt.OneLineParser(
        prog="calbench",
        description="Static kinematic calibration of robot manipulators (Bosnik's method) "
        "with a virtual test bench.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    _add_calibrate_parsers(sub)
    if command in sub.choices:
        return parser
    _add_other_parsers(sub)
    return parser


def _add_calibrate_parsers(sub) -> None:
    c = sub.add_parser("calibrate", help="identify parameters from measured postures")
    c.add_argument("model", help="robot model file (TOML, calbench-model/1)")
    c.add_argument(
        "data",
        help="measurements (CSV: posture,site,V1..Vn,x,y,z[,phi1..3][,weight], or one row "
        "per posture: q_<joint>...,<site>.x,<site>.y,<site>.z...)",
    )
    c.add_argument(
        "--out",
        required=True,
        type=opt.file_name,
        metavar="RESULT.json",
        help="result file to write",
    )
    _add_fit_options(c)
    c.add_argument(
        "--holdout",
        type=opt.file_name,
        metavar="HOLDOUT.csv",
        help="held-out measurements: RMS position error before and after",
    )
    c.add_argument(
        "--loss",
        choices=("linear", "huber", "cauchy"),
        default="linear",
        help="robust loss against gross measurement errors (default linear)",
    )
    c.add_argument("--max-iter", type=opt.max_iter, default=20, metavar="N", help="iteration cap")
    c.add_argument(
        "--write-model",
        type=opt.file_name,
        metavar="MODEL.toml",
        help="also write the calibrated model in the model format",
    )
    c.add_argument(
        "--plots",
        type=opt.file_name,
        metavar="DIR",
        help="write convergence and residual-histogram figures (PNG) into DIR",
    )
    add_export_options(c)
    c.add_argument("--xtx", action="store_true", help="print X^T X at the solution (Appendix C)")
    c.add_argument("--quiet", action="store_true", help="no per-iteration progress on stderr")

    i = sub.add_parser("identifiability", help="the identifiability report alone")
    i.add_argument("model")
    i.add_argument("data")
    _add_fit_options(i)
    i.add_argument("--xtx", action="store_true", help="print X^T X (Appendix C)")


def _add_other_parsers(sub) -> None:
    for name, helptext in (
        (
            "static",
            "the virtual static campaign: preliminary runs, runs I-IV, validation, correction",
        ),
    ):
        r = sub.add_parser(name, help=helptext)
        r.add_argument(
            "--out",
            type=opt.file_name,
            metavar="DIR",
            help="output folder (default reports/static-SEED)",
        )
        r.add_argument("--seed", type=opt.seed, default=None, help="seed of the virtual lab")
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
            type=opt.cases,
            default="1-9",
            metavar="LIST",
            help="Table 2.1 cases to identify besides the automatic base set",
        )
        r.add_argument(
            "--cma-noise-in",
            type=opt.cma_noise_in,
            default=0.001,
            metavar="IN",
            help="CMA repeatability per axis [in] (default 0.001)",
        )
        r.add_argument("--quiet", action="store_true")

    rr = sub.add_parser(
        "run",
        help="the main job: static and vibration campaigns, decomposition, history, HTML report",
    )
    rr.add_argument(
        "--out", type=opt.file_name, metavar="DIR", help="output folder (default reports/run-SEED)"
    )
    rr.add_argument("--seed", type=opt.seed, default=None)
    rr.add_argument(
        "--resume",
        action="store_true",
        help="reuse the data already in DIR instead of simulating again",
    )
    rr.add_argument(
        "--history",
        type=opt.file_name,
        metavar="STORE.sqlite",
        help="history store to record the session in (default DIR/history.sqlite; "
        "name one store for several runs to follow the robot over time)",
    )
    rr.add_argument("--quiet", action="store_true")
    mo = sub.add_parser("modal", help="the modal test at the posture of thesis Figure 3.6")
    mo.add_argument("--out", required=True, type=opt.file_name, metavar="modal.json")
    mo.add_argument("--seed", type=opt.seed, default=None)
    mo.add_argument("--quiet", action="store_true")
    vb = sub.add_parser("vibration", help="preliminary vibration tests and the 12-posture run")
    vb.add_argument(
        "--out",
        type=opt.file_name,
        metavar="DIR",
        help="output folder (default reports/vibration-SEED)",
    )
    vb.add_argument("--seed", type=opt.seed, default=None)
    vb.add_argument(
        "--no-preliminary",
        action="store_true",
        help="skip servos on/off, power level and orientation tests",
    )
    vb.add_argument("--quiet", action="store_true")

    w = sub.add_parser("wear", help="the predictive-maintenance wear scenario (monthly sessions)")
    w.add_argument(
        "--out",
        required=True,
        type=opt.file_name,
        metavar="STORE.sqlite",
        help="history store to fill",
    )
    w.add_argument("--seed", type=opt.seed, default=7)
    w.add_argument("--quiet", action="store_true")

    e = sub.add_parser("example", help="write the seeded A4 example data set")
    e.add_argument("--out", required=True, type=opt.file_name, metavar="DIR")
    e.add_argument("--seed", type=opt.seed, default=None)
    add_history_parser(sub)
    lab_cli.add_parser(sub)
    import_robot.add_parser(sub)
    study_cli.add_parser(sub)


COMMANDS = {
    "calibrate": cmd_calibrate,
    "identifiability": cmd_identifiability,
    "static": cmd_static,
    "run": cmd_run,
    "modal": cmd_modal,
    "vibration": cmd_vibration,
    "wear": cmd_wear,
    "example": cmd_example,
    "history": cmd_history,
    "lab": lab_cli.run,
    "import": import_robot.run,
    "study": study_cli.run,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``calbench`` console script."""
    given = sys.argv[1:] if argv is None else list(argv)
    try:
        args = _build_parser(given[0] if given else None).parse_args(given)
    except SystemExit as e:  # --help (0) or a bad option (2, one line already printed)
        return e.code if isinstance(e.code, int) else EXIT_INPUT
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
