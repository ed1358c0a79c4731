"""What differs between two robot identities of the history store.

The store keeps one identity per robot (:class:`calib.history.records.RobotInfo`:
joints, units, parameter names and units); a record or a session whose robot
differs is refused with these phrases, so the message says what differs.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .records import RobotInfo

__all__ = ["robot_diffs"]


def _name_diff(given: Sequence[str], stored: Sequence[str]) -> str:
    missing = [n for n in stored if n not in given]
    extra = [n for n in given if n not in stored]
    parts = []
    if missing:
        parts.append("missing " + ", ".join(missing[:8]) + (" ..." if len(missing) > 8 else ""))
    if extra:
        parts.append("extra " + ", ".join(extra[:8]) + (" ..." if len(extra) > 8 else ""))
    return "; ".join(parts) or "same names in a different order"


def _unit_diff(names: Sequence[str], given: Sequence[str], stored: Sequence[str]) -> str:
    bad = [f"{n} {g!r} vs {s!r}" for n, g, s in zip(names, given, stored, strict=True) if g != s]
    return ", ".join(bad[:6]) + (" ..." if len(bad) > 6 else "")


def robot_diffs(given: RobotInfo, stored: RobotInfo, *, given_is: str, stored_is: str) -> list[str]:
    """What differs between two robot identities.

    Parameters
    ----------
    given, stored : RobotInfo
        The identities compared (the name is not).
    given_is, stored_is : str
        How the messages call them (e.g. ``"given"``, ``"stored"``).

    Returns
    -------
    list of str
        One phrase per difference (joints, units, parameter names or their
        units); empty when they agree.
    """
    out = []
    if given.joints != stored.joints:
        out.append(f"joints {given.joints!r} {given_is}, {stored.joints!r} {stored_is}")
    for what in ("length_unit", "angle_unit"):
        g, s = getattr(given, what), getattr(stored, what)
        if g != s:
            out.append(f"{what.replace('_', ' ')} {g!r} {given_is}, {s!r} {stored_is}")
    if given.parameter_names != stored.parameter_names:
        diff = _name_diff(given.parameter_names, stored.parameter_names)
        out.append(f"parameter names differ ({diff})")
    elif given.parameter_units != stored.parameter_units:
        diff = _unit_diff(given.parameter_names, given.parameter_units, stored.parameter_units)
        out.append(f"parameter units differ ({given_is} vs {stored_is}: {diff})")
    return out
