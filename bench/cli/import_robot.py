"""``calbench import ROBOT --out MODEL.toml``: a URDF, MJCF or DH table as a calbench model.

The format is chosen by content: an XML file with a ``<robot>`` root is URDF,
one with a ``<mujoco>`` root MJCF (compiled by MuJoCo, imported lazily); a
``.toml`` or ``.csv`` file is a DH table (:mod:`calib.io.dh`). Anything else is
a one-line error (exit 2).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from bench.cli.common import EXIT_OK, check_writable
from calib.errors import CalibInputError

__all__ = ["add_parser", "parse_site", "read_robot", "run"]

_UNITS = {"m": 1.0, "mm": 1e-3, "in": 0.0254}


def add_parser(sub) -> None:
    """Register ``calbench import`` on the sub-command parsers ``sub``."""
    p = sub.add_parser(
        "import",
        help="import a URDF, MJCF or DH table as a calbench model (TOML)",
        description="Import the chain from --base to --tip of a URDF (.urdf), an MJCF (.xml, "
        "compiled by MuJoCo) or a DH / modified-DH table (.toml, .csv) as a calbench model: "
        "revolute/continuous/hinge joints become R, prismatic/slide P, fixed joints fold into "
        "the shape transforms; k = 1, theta0 = 0 (readings = the file's joint positions).",
    )
    p.add_argument("robot", help="robot file: .urdf, .xml (URDF or MJCF), .toml or .csv (DH)")
    p.add_argument("--out", required=True, metavar="MODEL.toml", help="model file to write")
    p.add_argument("--base", metavar="LINK", help="link whose frame is the world (default: root)")
    p.add_argument(
        "--tip", metavar="LINK", help="end of the chain (default: the one leaf with most joints)"
    )
    p.add_argument(
        "--site",
        action="append",
        default=[],
        metavar="NAME=x,y,z[@LINK]",
        help="a measurement site in LINK's frame (default the tip), in --length-unit; repeatable",
    )
    p.add_argument(
        "--length-unit", choices=tuple(_UNITS), help="length unit of the model file (default m)"
    )
    p.add_argument(
        "--angle-unit", choices=("rad", "deg"), help="angle unit of the model file (default rad)"
    )
    p.add_argument(
        "--estimate-sites",
        action="store_true",
        help="mark the sites' coordinates as unknowns (estimate = true)",
    )
    p.set_defaults(func=run)


def parse_site(text: str, length_factor: float):
    """``NAME=x,y,z[@LINK]`` as a :class:`calib.io.robot_tree.SiteRequest` (SI).

    Parameters
    ----------
    text : str
        The option value.
    length_factor : float
        Metres per unit of ``x, y, z``.

    Returns
    -------
    SiteRequest
    """
    from calib.io.robot_tree import SiteRequest

    name, sep, rest = text.partition("=")
    coords, at, link = rest.partition("@")
    try:
        xyz = [float(v) * length_factor for v in coords.split(",")]
    except ValueError:
        xyz = []
    name = name.strip()
    if (
        not sep
        or not name
        or len(xyz) != 3
        or not all(math.isfinite(v) for v in xyz)
        or (at and not link.strip())
    ):
        raise CalibInputError(f"--site {text!r}: expected NAME=x,y,z or NAME=x,y,z@LINK")
    return SiteRequest(name, (xyz[0], xyz[1], xyz[2]), link.strip() or None)


def _kind(path: Path) -> str:
    """``"urdf"``, ``"mjcf"`` or ``"dh"`` by content, or a one-line error."""
    from calib.io.text import read_text
    from calib.io.urdf import parse_xml

    suffix = path.suffix.lower()
    if suffix in (".toml", ".csv"):
        return "dh"
    text = read_text(path)
    if text.lstrip().startswith("<"):
        root, _ = parse_xml(text, str(path))
        if root.tag == "robot":
            return "urdf"
        if root.tag == "mujoco":
            return "mjcf"
        raise CalibInputError(
            f"<{root.tag}>: expected a URDF <robot> or an MJCF <mujoco> root element",
            path=str(path),
            line=1,
        )
    raise CalibInputError(
        "neither URDF (<robot>), MJCF (<mujoco>) nor a DH table (.toml, .csv)", path=str(path)
    )


def read_robot(
    path: str | Path,
    *,
    base: str | None = None,
    tip: str | None = None,
    sites=(),
    length_unit: str | None = None,
    angle_unit: str | None = None,
):
    """Import any supported robot file (module doc) as a RobotModel.

    Parameters
    ----------
    path : str or Path
        URDF, MJCF or DH table.
    base, tip : str, optional
        Chain ends (links or bodies; ignored for DH tables).
    sites : sequence of SiteRequest
        Measurement sites.
    length_unit, angle_unit : str, optional
        Units of the model file; default m and rad (a DH table: its own).

    Returns
    -------
    RobotModel
    """
    path = Path(path)
    kind = _kind(path)
    if kind == "dh":
        from calib.io.dh import read_dh

        if base or tip:
            raise CalibInputError(
                "--base/--tip: a DH table names its frames itself", path=str(path)
            )
        return read_dh(path, sites=sites, length_unit=length_unit, angle_unit=angle_unit)
    kw = dict(
        base=base,
        tip=tip,
        sites=sites,
        length_unit=length_unit or "m",
        angle_unit=angle_unit or "rad",
    )
    if kind == "urdf":
        from calib.io.urdf import read_urdf

        return read_urdf(path, **kw)
    from bench.robot.mjcf_import import read_mjcf

    return read_mjcf(path, **kw)


def run(args: argparse.Namespace) -> int:
    """``calbench import``: read, report on stderr, write the model atomically."""
    from dataclasses import replace

    from calib.io.model_toml import write_model

    check_writable(args.out)
    factor = _UNITS[args.length_unit or "m"]
    sites = [parse_site(s, factor) for s in args.site]
    model = read_robot(
        args.robot,
        base=args.base,
        tip=args.tip,
        sites=sites,
        length_unit=args.length_unit,
        angle_unit=args.angle_unit,
    )
    if args.estimate_sites:
        model = replace(model, sites=tuple(replace(s, estimate=True) for s in model.sites))
    chain = model.chain
    assert chain is not None
    print(
        f"imported {model.name!r}: {model.n_joints} joints ({model.joints}) from "
        f"{chain.base!r} to {chain.tip!r}: {', '.join(chain.joints)}; "
        f"{len(model.sites)} site(s)",
        file=sys.stderr,
    )
    write_model(model, args.out)
    print(f"wrote {args.out}", file=sys.stderr)
    return EXIT_OK
