"""``calbench lab ROBOT --tip LINK --site NAME=x,y,z ... --out DIR``: the virtual lab for any arm.

Exit status: 0 the identification was validated against the truth; 1 it did
not converge or a validation check failed (the folder is still written); 2
bad input (one line on stderr, nothing written).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from bench.cli import options as opt
from bench.cli.common import EXIT_NOT_CONVERGED, EXIT_OK, say
from calib.errors import CalibInputError

__all__ = ["add_parser", "parse_marker", "run"]


def parse_marker(text: str, tip: str):
    """A ``--site NAME=x,y,z[@LINK]`` option as a lab marker on the tip link [m].

    Parameters
    ----------
    text : str
        The option's value.
    tip : str
        The tip link; ``@LINK`` may only name it (markers sit on the tool).

    Returns
    -------
    bench.lab.truth.Marker
    """
    from bench.lab.truth import Marker

    name, eq, rest = text.partition("=")
    coords, at, link = rest.partition("@")
    try:
        xyz = np.array([float(c) for c in coords.split(",")])
    except ValueError:
        xyz = np.zeros(0)
    if not eq or not name.strip() or xyz.shape != (3,) or not np.all(np.isfinite(xyz)):
        raise CalibInputError(f"--site {text!r}: expected NAME=x,y,z[@LINK] with x, y, z in metres")
    if at and link.strip() != tip:
        raise CalibInputError(
            f"--site {text!r}: the lab's markers sit on the tool at the tip link {tip!r}, "
            f"not on {link.strip()!r}"
        )
    return Marker(name.strip(), xyz)


def add_parser(sub) -> None:
    """Register ``calbench lab`` on the sub-command parsers.

    Parameters
    ----------
    sub : argparse._SubParsersAction
    """
    p = sub.add_parser(
        "lab",
        help="virtual static calibration of any URDF arm: perturbed truth in MuJoCo, "
        "tracker/mocap/CMA, identification validated against the truth",
    )
    p.add_argument("robot", help="the robot (URDF)")
    p.add_argument("--tip", required=True, metavar="LINK", help="link that carries the markers")
    p.add_argument(
        "--site",
        action="append",
        default=[],
        required=True,
        metavar="NAME=x,y,z",
        help="a marker on the tip link, coordinates in metres in its frame (repeatable)",
    )
    p.add_argument("--out", required=True, type=opt.file_name, metavar="DIR", help="output folder")
    p.add_argument(
        "--instrument",
        choices=("tracker", "mocap", "cma"),
        default="tracker",
        help="laser tracker (0.01 mm + 5 ppm per axis), motion capture (0.1 mm) or the A4 "
        "lab's CMA (0.001 in) (default tracker)",
    )
    p.add_argument("--postures", type=int, default=60, metavar="N", help="calibration postures")
    p.add_argument("--holdout", type=int, default=30, metavar="N", help="held-out postures")
    p.add_argument("--seed", type=opt.seed, default=None, help="seed of the virtual lab")
    p.add_argument("--gains", action="store_true", help="perturb the joint gains too (1e-4)")
    p.add_argument("--quiet", action="store_true")


def run(args: argparse.Namespace) -> int:
    """Run ``calbench lab``.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    int
        Exit status (module doc).
    """
    from bench.lab.run import LabConfig, run_lab

    markers = tuple(parse_marker(s, args.tip) for s in args.site)
    names = [m.name for m in markers]
    if len(set(names)) != len(names):
        raise CalibInputError(f"--site: marker names must be unique, got {', '.join(names)}")
    for name in ("postures", "holdout"):
        if getattr(args, name) < 1:
            raise CalibInputError(f"--{name}: expected at least 1, got {getattr(args, name)}")
    cfg = LabConfig(
        instrument=args.instrument,
        postures=args.postures,
        holdout=args.holdout,
        gains=args.gains,
        **({} if args.seed is None else {"seed": args.seed}),
    )
    res = run_lab(args.robot, args.tip, markers, args.out, cfg, say(args.quiet))
    print(res.summary_line())
    print(res.export.line())
    print(
        "\n".join(["registration (estimated by default):", *(f"  {v}" for v in res.registration)])
    )
    if not res.result.converged or not res.validation.passed:
        print(f"calbench lab: see {args.out}/summary.json", file=sys.stderr)
        return EXIT_NOT_CONVERGED
    return EXIT_OK
