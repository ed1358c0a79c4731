"""``calbench study SPEC.toml --out DIR [--scheduler local|serial|ADDRESS] [--workers N]``.

With ``--resume`` a killed study continues without redoing finished tasks.

Exit status: 0 every task ran; 1 some tasks failed (recorded in the table
with their error); 2 bad input (one line naming the file and key or option).
"""

from __future__ import annotations

import argparse
import sys

from bench.cli import options as opt
from bench.cli.common import EXIT_NOT_CONVERGED, EXIT_OK
from calib.errors import CalibInputError

__all__ = ["add_parser", "run"]


def add_parser(sub) -> None:
    """Register the ``study`` sub-command on the sub-parsers ``sub``."""
    p = sub.add_parser(
        "study",
        help="a calibration study: many virtual experiments over factors, on Dask",
        description="Run a study (a grid or random sample over factors, with replicates) of "
        "virtual calibration or wear experiments; results in DIR/results.csv, figures in DIR.",
    )
    p.add_argument("spec", metavar="SPEC.toml", help="study file (calbench-study/1)")
    p.add_argument(
        "--out", required=True, type=opt.file_name, metavar="DIR", help="output folder (created)"
    )
    p.add_argument(
        "--scheduler",
        default="local",
        metavar="local|serial|ADDRESS",
        help="'local': an embedded Dask LocalCluster (default); 'serial': this process, "
        "no Dask; or a running scheduler's address such as tcp://host:8786",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="workers of the local cluster (default: CPUs)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the study in DIR; finished tasks are not redone",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run(args: argparse.Namespace) -> int:
    """Run the ``study`` command; returns the exit status."""
    from bench.study.runner import run_study
    from bench.study.spec import read_spec

    if args.workers is not None and args.workers < 1:
        raise CalibInputError(f"--workers: expected a whole number >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler != "local":
        raise CalibInputError("--workers: only with --scheduler local")
    spec = read_spec(args.spec)
    res = run_study(
        spec,
        args.out,
        scheduler=args.scheduler,
        workers=args.workers,
        resume=args.resume,
        stream=None if args.quiet else sys.stderr,
    )
    print(
        f"study {spec.name}: {len(res.tasks)} tasks ({res.computed} run now, {res.skipped} "
        f"resumed, {res.failed} failed) in {res.wall_s:.1f} s; table {args.out}/results.csv"
    )
    for f in res.files:
        if f.suffix == ".png":
            print(f"figure {f}")
    return EXIT_NOT_CONVERGED if res.failed else EXIT_OK
