"""Denavit-Hartenberg tables in: standard (``dh``) or modified (``modified``, Craig) convention.

A table (TOML ``calbench-dh/1`` or CSV, see the README's "Your own robot") holds
``a, alpha, d, theta`` per joint and the joint type; the joint variable ``q``
(the reading: rad or m) adds to ``theta`` (R) or ``d`` (P):

- ``dh``: ``T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, joint ``i`` turning
  (sliding) about z of frame ``i - 1``; the tip is frame ``n``;
- ``modified``: ``T_i = Rx(alpha_i) Tx(a_i) Rz(theta_i) Tz(d_i)``, the row of
  joint ``i`` holding ``a_(i-1), alpha_(i-1)`` as in Craig's tables; joint ``i``
  about z of frame ``i``, which is also the tip frame for ``i = n``.

Both become robot-file joints with z axes (:mod:`calib.kinematics.joint_chain`),
so the shape parameters are the DH ones rearranged, ``k = 1``, ``theta0 = 0``.
"""

from __future__ import annotations

import csv
import io
import math
import os
import re
import tomllib
from collections.abc import Sequence
from decimal import Decimal
from pathlib import Path
from typing import Any

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.joint_chain import FileJoint, model_from_file_joints
from calib.kinematics.model import RobotModel
from calib.kinematics.transforms import rot_x, rot_z, transform
from calib.units import ANGLE_UNITS, LENGTH_UNITS, to_si

from .robot_tree import SiteRequest
from .text import read_text

__all__ = ["DH_FORMAT", "DHRow", "dh_model", "read_dh"]

DH_FORMAT = "calbench-dh/1"
_CONVENTIONS = ("dh", "modified")
_ROW_KEYS = ("name", "type", "a", "alpha", "d", "theta", "lower", "upper")
_TOP_KEYS = ("format", "name", "convention", "length_unit", "angle_unit", "base", "tip", "joint")


class DHRow:
    """One row of a DH table, SI.

    Parameters
    ----------
    name : str
        Joint name.
    kind : str
        ``"R"`` or ``"P"``.
    a, d : float
        Lengths [m].
    alpha, theta : float
        Angles [rad].
    lower, upper : float, optional
        Limits of the joint variable [rad] or [m].
    """

    def __init__(
        self,
        name: str,
        kind: str,
        a: float,
        alpha: float,
        d: float,
        theta: float,
        lower: float = -math.inf,
        upper: float = math.inf,
    ) -> None:
        self.name, self.kind = name, kind
        self.a, self.alpha, self.d, self.theta = a, alpha, d, theta
        self.lower, self.upper = lower, upper


def _tx(x: float) -> np.ndarray:
    return transform(np.eye(3), np.array([x, 0.0, 0.0]))


def _tz(z: float) -> np.ndarray:
    return transform(np.eye(3), np.array([0.0, 0.0, z]))


def _rx(angle: float) -> np.ndarray:
    return transform(rot_x(angle), np.zeros(3))


def _rz(angle: float) -> np.ndarray:
    return transform(rot_z(angle), np.zeros(3))


def dh_model(
    name: str,
    convention: str,
    rows: Sequence[DHRow],
    *,
    base: str = "base",
    tip: str = "tip",
    sites: Sequence[SiteRequest] = (),
    length_unit: str = "m",
    angle_unit: str = "rad",
) -> RobotModel:
    """The shape/pair model of a DH table (module doc).

    Parameters
    ----------
    name : str
        Robot name.
    convention : str
        ``"dh"`` or ``"modified"``.
    rows : sequence of DHRow
        One per joint, base to tip.
    base, tip : str, optional
        Names of frame 0 and of the tip frame (frame n; for ``modified`` it is
        the last link, named ``tip``).
    sites : sequence of SiteRequest
        Sites on the tip (``link=None`` or the tip's name) or on ``link<i>``,
        coordinates in DH frame ``i`` [m] (``link<n>`` is the tip).
    length_unit, angle_unit : str, optional
        Units of the model file that will be written.

    Returns
    -------
    RobotModel
    """
    if convention not in _CONVENTIONS:
        raise ValueError(f"convention: expected one of {', '.join(_CONVENTIONS)}")
    z = np.array([0.0, 0.0, 1.0])
    joints, after, frames = [], np.eye(4), []
    n = len(rows)
    for i, r in enumerate(rows):
        child = tip if (convention == "modified" and i == n - 1) else f"link{i + 1}"
        if convention == "dh":
            origin, after_i = after, _rz(r.theta) @ _tz(r.d) @ _tx(r.a) @ _rx(r.alpha)
        else:
            origin, after_i = after @ _rx(r.alpha) @ _tx(r.a) @ _rz(r.theta) @ _tz(r.d), np.eye(4)
        joints.append(FileJoint(r.name, r.kind, child, origin, z, r.lower, r.upper))
        frames.append(after_i)  # joint i's moved frame -> DH frame i
        after = after_i
    placed = []
    for s in sites:
        link = s.link or tip
        xyz = np.array(s.xyz, dtype=float)
        names = [f"link{i}" for i in range(1, n + 1)]
        if link == tip or link == f"link{n}":
            placed.append((s.name, n + 1, xyz))
        elif link in names:  # DH frame i
            i = names.index(link)
            placed.append((s.name, i + 1, frames[i][:3, :3] @ xyz + frames[i][:3, 3]))
        else:
            raise ValueError(
                f"--site {s.name}@{link}: no such frame (expected link1 .. link{n} or {tip})"
            )
    return model_from_file_joints(
        name, base, tip, joints, after, placed, length_unit=length_unit, angle_unit=angle_unit
    )


class _Table:
    """Validation of a DH table's values, with file and line in messages."""

    def __init__(self, path: str, text: str) -> None:
        self.path, self.text = path, text
        self.lines = text.split("\n")

    def line_of(self, pattern: str, start: int = 0) -> int | None:
        rx = re.compile(pattern)
        for no in range(start, len(self.lines)):
            if rx.match(self.lines[no]):
                return no + 1
        return None

    def fail(self, msg: str, line: int | None = None) -> CalibInputError:
        return CalibInputError(msg, path=self.path, line=line)


def _number(t: _Table, value: Any, factor: float, where: str, line: int | None) -> float:
    if isinstance(value, str):
        try:
            value = Decimal(value.strip())
        except ArithmeticError:
            pass
    if isinstance(value, int | Decimal) and not isinstance(value, bool):
        try:
            return to_si(value, factor)
        except (ValueError, OverflowError):
            pass
    raise t.fail(f"{where}: expected a finite number, got {value!r}", line)


def _rows(t: _Table, raw: list[tuple[dict, int | None, str]], lf: float, af: float) -> list[DHRow]:
    rows, names = [], set()
    for i, (r, line, where) in enumerate(raw):
        for key in r:
            if key not in _ROW_KEYS:
                raise t.fail(f"{where}: unknown key {key!r}; expected {', '.join(_ROW_KEYS)}", line)
        kind = r.get("type")
        if kind not in ("R", "P"):
            raise t.fail(f"{where}, type: expected 'R' or 'P', got {kind!r}", line)
        name = r.get("name") or f"joint{i + 1}"
        if not isinstance(name, str) or name in names or "," in name or name != name.strip():
            raise t.fail(f"{where}, name: expected a new name without commas, got {name!r}", line)
        names.add(name)
        vals = {}
        for key in ("a", "alpha", "d", "theta"):
            if key not in r or r[key] in ("", None):
                raise t.fail(
                    f"{where}: missing {key!r}; every joint needs a, alpha, d, theta", line
                )
            vals[key] = _number(
                t, r[key], af if key in ("alpha", "theta") else lf, f"{where}, {key}", line
            )
        lim = {}
        for key in ("lower", "upper"):
            if r.get(key) not in (None, ""):
                lim[key] = _number(t, r[key], af if kind == "R" else lf, f"{where}, {key}", line)
        rows.append(DHRow(name, kind, vals["a"], vals["alpha"], vals["d"], vals["theta"], **lim))
    if not rows:
        raise t.fail("expected at least one joint row")
    return rows


def _read_toml(t: _Table) -> tuple[dict, list]:
    try:
        doc = tomllib.loads(t.text, parse_float=Decimal)
    except tomllib.TOMLDecodeError as exc:
        raise t.fail(f"TOML syntax error: {exc}") from None
    if doc.get("format") != DH_FORMAT:
        raise t.fail(f"expected format = {DH_FORMAT!r} on top", t.line_of(r"\s*format\s*="))
    for key in doc:
        if key not in _TOP_KEYS:
            raise t.fail(
                f"unknown key {key!r}; expected {', '.join(_TOP_KEYS)}", t.line_of(rf"\s*{key}\b")
            )
    tables = doc.get("joint")
    if not isinstance(tables, list) or not all(isinstance(r, dict) for r in tables):
        raise t.fail("expected [[joint]] tables, one per joint")
    raw: list[tuple[dict, int | None, str]] = []
    line = 0
    for i, r in enumerate(tables):
        line = t.line_of(r"\s*\[\[\s*joint\s*\]\]", line) or line
        raw.append((r, line, f"[[joint]] table {i + 1}"))
    return doc, raw


def _read_csv(t: _Table) -> tuple[dict, list]:
    meta: dict[str, str] = {}
    body = []
    for no, line in enumerate(t.lines, 1):
        m = re.match(r"\s*#\s*([A-Za-z_]+)\s*[=:]\s*(.*?)\s*$", line)
        if m:
            meta[m.group(1)] = m.group(2).strip("\"'")
        elif line.strip() and not line.lstrip().startswith("#"):
            body.append((no, line))
    if not body:
        raise t.fail(
            "expected a header line type,a,alpha,d,theta (and optionally name, lower, upper)"
        )
    reader = csv.reader(io.StringIO("\n".join(line for _, line in body)))
    rows = list(reader)
    header = [h.strip() for h in rows[0]]
    for h in header:
        if h not in _ROW_KEYS:
            raise t.fail(
                f"header: unknown column {h!r}; expected {', '.join(_ROW_KEYS)}", body[0][0]
            )
    raw: list[tuple[dict, int | None, str]] = []
    for (no, _), cells in zip(body[1:], rows[1:], strict=True):
        if len(cells) != len(header):
            raise t.fail(f"expected {len(header)} cells, got {len(cells)}", no)
        r = {h: c.strip() for h, c in zip(header, cells, strict=True)}
        raw.append((r, no, f"row {len(raw) + 1}"))
    return meta, raw


def read_dh(
    path: str | os.PathLike,
    *,
    sites: Sequence[SiteRequest] = (),
    length_unit: str | None = None,
    angle_unit: str | None = None,
) -> RobotModel:
    """Import a DH or modified-DH table (``.toml`` or ``.csv``).

    The file names its ``convention`` (``dh`` or ``modified``), ``length_unit``
    and ``angle_unit``; a CSV does so in ``# key = value`` comment lines.

    Parameters
    ----------
    path : str or path-like
        The table.
    sites : sequence of SiteRequest
        Sites on the tip or on ``link<i>``.
    length_unit, angle_unit : str, optional
        Units of the model file to write; default the table's.

    Returns
    -------
    RobotModel
        ``k = 1``, ``theta0 = 0``; readings are the DH joint variables.

    Raises
    ------
    CalibInputError
        For a malformed table, naming the file, line and key.
    """
    path = str(path)
    t = _Table(path, read_text(path))
    doc, raw = _read_toml(t) if Path(path).suffix.lower() == ".toml" else _read_csv(t)
    conv = doc.get("convention")
    if conv not in _CONVENTIONS:
        line = t.line_of(r"\s*#?\s*convention\b")
        raise t.fail(f"convention: expected 'dh' or 'modified', got {conv!r}", line)
    units = {}
    for key, table in (("length_unit", LENGTH_UNITS), ("angle_unit", ANGLE_UNITS)):
        value = doc.get(key)
        if value not in table:
            line = t.line_of(rf"\s*#?\s*{key}\b")
            raise t.fail(f"{key}: expected one of {', '.join(table)}, got {value!r}", line)
        units[key] = str(value)
    rows = _rows(t, raw, LENGTH_UNITS[units["length_unit"]], ANGLE_UNITS[units["angle_unit"]])
    names = {}
    for key, default in (("name", Path(path).stem), ("base", "base"), ("tip", "tip")):
        value = doc.get(key, default)
        if not isinstance(value, str) or not value.strip():
            raise t.fail(
                f"{key}: expected a non-empty string, got {value!r}", t.line_of(rf"\s*#?\s*{key}\b")
            )
        names[key] = value
    try:
        return dh_model(
            names["name"],
            str(conv),
            rows,
            base=names["base"],
            tip=names["tip"],
            sites=sites,
            length_unit=length_unit or units["length_unit"],
            angle_unit=angle_unit or units["angle_unit"],
        )
    except ValueError as exc:
        raise t.fail(str(exc)) from None
