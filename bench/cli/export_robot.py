"""``calbench calibrate --write-urdf OUT.urdf --write-mjcf OUT.xml``: the calibrated robot as files.

Both files keep the link and joint names of the imported robot and carry the
zero offsets in the joint origins (:mod:`calib.kinematics.joint_chain`).
Neither format has a transducer gain: for ``k != 1`` the nearest file is
written (:func:`calib.kinematics.joint_chain.nearest_unit_gain`), and the
difference is said on stderr and in RESULT.json (``export``). The texts are
built before anything is written, so a name clash leaves no file behind.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from typing import Any

from calib.errors import CalibInputError

__all__ = ["RobotExports", "add_export_options", "check_exports", "prepare_exports"]


def add_export_options(p: argparse.ArgumentParser) -> None:
    """Add ``--write-urdf`` and ``--write-mjcf`` to ``calbench calibrate``."""
    p.add_argument(
        "--write-urdf",
        metavar="OUT.urdf",
        help="also write the calibrated robot as URDF (names of the imported file)",
    )
    p.add_argument(
        "--write-mjcf",
        metavar="OUT.xml",
        help="also write the calibrated robot as MJCF (loads in MuJoCo >= 3.3.0)",
    )


@dataclass
class RobotExports:
    """The robot files to write, built and checked before any output.

    Attributes
    ----------
    texts : dict of str to str
        Output path -> file text.
    kinds : dict of str to str
        ``"urdf"``/``"mjcf"`` -> output path.
    notes : list of str
        What the files cannot hold (transducer gains, polynomial terms).
    """

    texts: dict[str, str] = field(default_factory=dict)
    kinds: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)

    def write(self) -> None:
        """Write every file atomically and say so on stderr."""
        from calib.io.atomic import atomic_write_text

        for path, text in self.texts.items():
            atomic_write_text(path, text)
            print(f"wrote {path}", file=sys.stderr)

    def record(self) -> dict[str, Any]:
        """The ``export`` entry of RESULT.json."""
        return {
            "urdf": self.kinds.get("urdf"),
            "mjcf": self.kinds.get("mjcf"),
            "exact": not self.notes,
            "not_representable": list(self.notes),
        }


def check_exports(model, args: argparse.Namespace) -> None:
    """Refuse, before the fit, names the URDF/MJCF files cannot hold (nothing is written).

    Parameters
    ----------
    model : RobotModel
        The model as read [SI].
    args : argparse.Namespace
        As for :func:`prepare_exports`.
    """
    _texts(model, args, "")


def _texts(model, args: argparse.Namespace, comment: str) -> RobotExports:
    out = RobotExports()
    try:
        if args.write_urdf:
            from calib.io.urdf import urdf_text

            out.texts[args.write_urdf] = urdf_text(model, comment=comment)
            out.kinds["urdf"] = str(args.write_urdf)
        if args.write_mjcf:
            from bench.robot.export import mjcf_text

            out.texts[args.write_mjcf] = mjcf_text(model, comment=comment)
            out.kinds["mjcf"] = str(args.write_mjcf)
    except ValueError as exc:
        raise CalibInputError(f"--write-urdf/--write-mjcf: {exc}", path=str(args.model)) from None
    return out


def prepare_exports(model, args: argparse.Namespace) -> RobotExports | None:
    """Build the URDF/MJCF texts of the calibrated ``model`` asked for in ``args``.

    Parameters
    ----------
    model : RobotModel
        The calibrated robot [SI].
    args : argparse.Namespace
        With ``write_urdf`` and ``write_mjcf`` (paths or None) and ``model``.

    Returns
    -------
    RobotExports or None
        None when neither file is asked for.
    """
    if not (args.write_urdf or args.write_mjcf):
        return None
    from calib.kinematics.joint_chain import nearest_unit_gain
    from calib.version import code_version

    writable, notes = nearest_unit_gain(model)
    comment = f"calibrated {model.name!r} from {args.model}, written by calbench {code_version()}"
    if notes:
        comment += "; NOT EXACT: " + " | ".join(notes)
    out = _texts(writable, args, comment)
    out.notes = notes
    for note in notes:
        print(
            "calbench: warning: URDF and MJCF have no transducer gain, "
            f"wrote the nearest file: {note}",
            file=sys.stderr,
        )
    return out
