"""The optional static tables of the model file: ``[[mass]]`` and ``[compliance]``.

``[[mass]]`` tables (``slot``, ``mass`` [kg], ``com`` [length unit, slot frame])
and a ``[compliance]`` table (one key per deflected shape or ``theta0``
parameter, ``C`` in the angle unit per N m or the length unit per N); see
docs/compliance.md. Read with the model reader's messages (file and line),
written in the model's units so that reading back is bit-identical.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from calib.kinematics.model import BodyMass, ComplianceTerm, Quantity, RobotModel
from calib.units import format_value

__all__ = ["read_compliance", "read_masses", "static_table_lines"]

_MASS_KEYS = ("slot", "mass", "com")


def _describe(value: Any) -> str:
    from .model_toml import _describe as describe  # the reader's wording

    return describe(value)


def read_masses(r: Any, value: Any, n: int, lf: float) -> tuple[BodyMass, ...]:
    """The optional ``[[mass]]`` tables: one body per slot.

    Parameters
    ----------
    r : calib.io.model_toml._ModelReader
        The reader (its ``fail``, ``keys`` and ``number`` give file and line).
    value : any
        The parsed ``mass`` entry.
    n : int
        Number of joints (slots 1..n+1).
    lf : float
        Metres per file length unit.

    Returns
    -------
    tuple of BodyMass
        Mass [kg], centre of mass [m].
    """
    if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
        raise r.fail(f"expected [[mass]] tables, got {_describe(value)}", (), "mass")
    out: list[BodyMass] = []
    seen: dict[int, int] = {}
    for i, t in enumerate(value):
        sec = ("mass", i + 1)
        r.keys(t, sec, _MASS_KEYS, _MASS_KEYS)
        slot = t["slot"]
        if not isinstance(slot, int) or isinstance(slot, bool) or not 1 <= slot <= n + 1:
            raise r.fail(f"expected a slot 1..{n + 1}, got {_describe(slot)}", sec, "slot")
        if slot in seen:
            raise r.fail(f"slot {slot} already has a mass (table {seen[slot]})", sec, "slot")
        seen[slot] = i + 1
        mass = r.number(t["mass"], 1.0, sec, "mass")
        if not 0 <= mass <= 1e6:
            raise r.fail(f"expected a mass in 0..1e6 kg, got {t['mass']}", sec, "mass")
        com = t["com"]
        if not isinstance(com, list) or len(com) != 3:
            raise r.fail(f"expected three numbers [x, y, z], got {_describe(com)}", sec, "com")
        xyz = [r.number(v, lf, sec, f"com[{j}]") for j, v in enumerate(com)]
        out.append(BodyMass(slot, mass, np.array(xyz)))
    return tuple(out)


def read_compliance(r: Any, t: Any, model: RobotModel) -> tuple[ComplianceTerm, ...]:
    """The optional ``[compliance]`` table: ``C`` per shape or theta0 parameter name.

    Parameters
    ----------
    r : calib.io.model_toml._ModelReader
        The reader.
    t : any
        The parsed ``compliance`` entry.
    model : RobotModel
        The model read so far (its parameters and units).

    Returns
    -------
    tuple of ComplianceTerm
        ``C`` [rad/(N m)] or [m/N].
    """
    sec = ("compliance",)
    if not isinstance(t, dict):
        raise r.fail(f"expected a [compliance] table, got {_describe(t)}", (), "compliance")
    out = []
    for key, value in t.items():
        try:
            p = model.parameter(key)
        except KeyError:
            p = None
        if p is None or p.kind not in ("shape", "theta0"):
            msg = f"expected the name of a shape or theta0 parameter, got {key!r}"
            raise r.fail(msg, sec, key, prefix=False)
        f = model.angle_factor if p.quantity is Quantity.ANGLE else model.length_factor
        c = r.number(value, f, sec, key)
        if abs(c) > 1.0:  # 1 rad/(N m) or 1 m/N: no structure is that soft
            raise r.fail(f"expected at most 1 rad/(N m) or 1 m/N in SI, got {value}", sec, key)
        out.append(ComplianceTerm(key, c))
    return tuple(out)


def static_table_lines(model: RobotModel) -> list[str]:
    """The ``[[mass]]`` and ``[compliance]`` lines of ``model`` (empty for a rigid model).

    Parameters
    ----------
    model : RobotModel
        SI values, written in the model's units.

    Returns
    -------
    list of str
    """
    lf, af = model.length_factor, model.angle_factor
    out: list[str] = []
    for b in model.masses:
        out += ["", "[[mass]]", f"slot = {b.slot}", f"mass = {format_value(b.mass)}"]
        out.append(f"com = [{', '.join(format_value(v, lf) for v in b.com)}]")
    if model.compliance:
        out += ["", "[compliance]             # angle unit per N m, length unit per N"]
        for term in model.compliance:
            p = model.parameter(term.parameter)
            f = af if p.quantity is Quantity.ANGLE else lf
            out.append(f"{_key(term.parameter)} = {format_value(term.value, f)}")
    return out


def _key(s: str) -> str:
    from .model_toml import _toml_key  # bare or quoted, as every key of the file

    return _toml_key(s)
