"""The robot model file: ``calbench-model/1`` TOML, read and written in the model's units.

Optional tables (docs/compliance.md): ``[[mass]]`` (``slot``, ``mass`` [kg],
``com`` [length unit, slot frame]) and ``[compliance]`` (one key per deflected
parameter, ``C`` in angle unit per N m or length unit per N).

Numbers are converted exactly (:mod:`calib.units`), so ``read_model(write_model(m))``
is bit-identical. Bad input raises :class:`CalibInputError` with file and line.
Writes are atomic (:mod:`calib.io.atomic`).
"""

from __future__ import annotations

import json
import os
import re
import tomllib
from dataclasses import replace
from decimal import Decimal
from pathlib import Path
from typing import Any

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.model import (
    ANGLE_UNITS,
    LENGTH_UNITS,
    MAX_JOINTS,
    SHAPE_NAMES,
    ChainNames,
    RobotModel,
    Site,
)
from calib.units import format_value, to_si

from .atomic import atomic_write_text
from .model_tables import read_compliance, read_masses, static_table_lines
from .plausibility import model_problem
from .text import read_text

__all__ = ["MODEL_FORMAT", "model_to_toml", "read_model", "write_model"]

MODEL_FORMAT = "calbench-model/1"
_TOP_REQUIRED = ("joints", "length_unit", "angle_unit", "shape", "transducer")
_TOP_KEYS = ("format", "name", *_TOP_REQUIRED, "sites", "chain", "mass", "compliance")
_CHAIN_KEYS = ("base", "tip", "joints", "links", "axes", "lower", "upper")
_TRANSDUCER_KEYS = ("theta0", "k", "poly")
_SITE_KEYS = ("link", "xyz", "estimate")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_Path = str | os.PathLike


class _Lines:
    """Cheap line lookup in raw TOML text for messages: table headers and ``key =`` lines.

    Sections are ``()`` (top level), ``("shape", i)``, ``("transducer", i)``
    (1-based), ``("sites", name)`` or the header's key path.
    """

    _KEY = re.compile(r"""\s*("[^"]*"|'[^']*'|[A-Za-z0-9_-]+)\s*[=.]""")

    def __init__(self, text: str) -> None:
        self.headers: dict[tuple, int] = {}
        self.keys: dict[tuple, int] = {}
        counts = {"shape": 0, "transducer": 0, "mass": 0}
        section: tuple = ()
        for no, line in enumerate(text.split("\n"), 1):
            if line.lstrip().startswith("["):
                try:
                    keys = _header_keys(tomllib.loads(line))
                except tomllib.TOMLDecodeError:
                    continue
                if line.lstrip().startswith("[[") and keys and keys[0] in counts:
                    counts[keys[0]] += 1
                    keys = (keys[0], counts[keys[0]])
                section = keys
                self.headers.setdefault(section, no)
            elif m := self._KEY.match(line):
                self.keys.setdefault((section, m.group(1).strip("'\"")), no)

    def line(self, section: tuple, key: str | None = None) -> int | None:
        if key is not None and (section, key) in self.keys:
            return self.keys[(section, key)]
        if key is not None and not section:  # a top-level key written as a table
            heads = [no for sec, no in self.headers.items() if sec and sec[0] == key]
            if heads:
                return min(heads)
        return self.headers.get(section)


def _header_keys(doc: dict) -> tuple:
    keys: list[str] = []
    node: Any = doc
    while isinstance(node, dict) and len(node) == 1:
        key, node = next(iter(node.items()))
        keys.append(key)
        node = node[-1] if isinstance(node, list) and node else node
    return tuple(keys)


def _describe(value: Any) -> str:
    if isinstance(value, bool):
        return f"boolean {str(value).lower()}"
    if isinstance(value, str):
        return f"string {value!r}"
    if isinstance(value, int | Decimal):
        return f"number {value}".lower()
    return f"an array of {len(value)} values" if isinstance(value, list) else "a table"


def _toml_error(exc: tomllib.TOMLDecodeError, path: str) -> CalibInputError:
    msg = str(exc)
    m = re.search(r" \(at line (\d+), column (\d+)\)$", msg)
    if m is None:
        return CalibInputError(f"TOML syntax error: {msg}", path=path)
    text = f"TOML syntax error: {msg[: m.start()]} at column {m.group(2)}"
    return CalibInputError(text, path=path, line=int(m.group(1)))


def _label(section: tuple) -> str:
    if not section:
        return ""
    if section[0] == "sites":
        return f"[sites.{_toml_key(section[1])}]"
    if section in (("chain",), ("compliance",)):
        return f"[{section[0]}]"
    return f"[[{section[0]}]] table {section[1]}"


class _ModelReader:
    """Validation of a parsed model document; numbers arrive as ``int`` or ``Decimal``."""

    def __init__(self, path: str, text: str) -> None:
        self.path = path
        self.lines = _Lines(text)

    def fail(self, msg: str, sec: tuple = (), key: str | None = None, prefix: bool = True):
        """A CalibInputError at the line of ``key`` in ``sec`` (or of the table header)."""
        head = ", ".join(filter(None, [_label(sec), key if prefix else None]))
        line = self.lines.line(sec, key.split("[")[0] if key else None)
        return CalibInputError(f"{head}: {msg}" if head else msg, path=self.path, line=line)

    def keys(self, t: dict, sec: tuple, allowed: tuple, required: tuple) -> None:
        for key in t:
            if key not in allowed:
                msg = f"unknown key {key!r}; expected keys: {', '.join(allowed)}"
                raise self.fail(msg, sec, key, prefix=False)
        for key in required:
            if key not in t:
                raise self.fail(f"missing key {key!r}; required: {', '.join(required)}", sec)

    def number(self, value: Any, factor: float, sec: tuple, key: str) -> float:
        """``value`` in SI: ``value * factor`` rounded once."""
        if isinstance(value, int | Decimal) and not isinstance(value, bool):
            try:
                return to_si(value, factor)
            except (ValueError, OverflowError):
                pass
        raise self.fail(f"expected a finite number, got {_describe(value)}", sec, key)

    def string(self, doc: dict, key: str, choices: dict | None = None) -> str:
        value = doc[key]
        if not isinstance(value, str):
            raise self.fail(f"expected a string, got {_describe(value)}", (), key)
        if choices is not None and value not in choices:
            expected = ", ".join(map(repr, choices))
            raise self.fail(f"expected one of {expected}, got {value!r}", (), key)
        return value

    def tables(self, doc: dict, kind: str, count: int, joints: str) -> list[dict]:
        value = doc[kind]
        if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
            raise self.fail(f"expected [[{kind}]] tables, got {_describe(value)}", (), kind)
        if len(value) != count:
            msg = (
                f"joints = {joints!r} has {len(joints)} joints, so {count} [[{kind}]] tables "
                f"are expected, found {len(value)}"
            )
            raise self.fail(msg, (), "joints", prefix=False)
        return value

    def model(self, doc: dict, default_name: str) -> RobotModel:
        if "format" not in doc:
            raise self.fail(f"missing key 'format'; expected format = {MODEL_FORMAT!r} on top")
        if doc["format"] != MODEL_FORMAT:
            got = _describe(doc["format"])
            raise self.fail(f"expected {MODEL_FORMAT!r}, got {got}", (), "format")
        self.keys(doc, (), _TOP_KEYS, _TOP_REQUIRED)
        name = self.string(doc, "name") if "name" in doc else default_name
        joints = self.string(doc, "joints")
        if not (1 <= len(joints) <= MAX_JOINTS and set(joints) <= {"R", "P"}):
            msg = f"expected 1 to {MAX_JOINTS} letters R or P (one per joint), got {joints!r}"
            raise self.fail(msg, (), "joints")
        lu = self.string(doc, "length_unit", LENGTH_UNITS)
        au = self.string(doc, "angle_unit", ANGLE_UNITS)
        lf, af = LENGTH_UNITS[lu], ANGLE_UNITS[au]
        shape = np.zeros((len(joints) + 1, 6))
        for i, t in enumerate(self.tables(doc, "shape", len(joints) + 1, joints)):
            self.keys(t, ("shape", i + 1), SHAPE_NAMES, SHAPE_NAMES)
            for c, key in enumerate(SHAPE_NAMES):
                shape[i, c] = self.number(t[key], lf if c < 3 else af, ("shape", i + 1), key)
        theta0, k, poly = self.transducers(doc, joints, lf, af)
        sites = self.sites(doc.get("sites", {}), len(joints), lf)
        chain = self.chain(doc["chain"], joints, lf, af) if "chain" in doc else None
        masses = read_masses(self, doc["mass"], len(joints), lf) if "mass" in doc else ()
        try:
            model = RobotModel(name, joints, shape, theta0, k, poly, sites, lu, au, chain, masses)
        except ValueError as exc:
            raise CalibInputError(str(exc), path=self.path) from exc
        if "compliance" in doc:
            model = replace(model, compliance=read_compliance(self, doc["compliance"], model))
        if bad := model_problem(model):  # finite but absurd: refused here, not deep in a solve
            raise self.fail(bad.message, bad.where, bad.key)
        return model

    def transducers(self, doc: dict, joints: str, lf: float, af: float) -> tuple:
        """theta0 (n,), k (n,) and poly (n, d), SI."""
        theta0, k, poly = [], [], []
        first: tuple[int, int] | None = None  # (table, number of poly terms or -1)
        for j, t in enumerate(self.tables(doc, "transducer", len(joints), joints)):
            sec, f = ("transducer", j + 1), (af if joints[j] == "R" else lf)
            self.keys(t, sec, _TRANSDUCER_KEYS, ("theta0", "k"))
            theta0.append(self.number(t["theta0"], f, sec, "theta0"))
            k.append(self.number(t["k"], f, sec, "k"))
            if k[-1] == 0.0:
                msg = f"expected a nonzero slope (k V + theta0 must be invertible), got {t['k']}"
                raise self.fail(msg, sec, "k")
            p = t.get("poly")
            if p is not None and not isinstance(p, list):
                raise self.fail(f"expected an array of numbers, got {_describe(p)}", sec, "poly")
            count = -1 if p is None else len(p)
            first = first or (j + 1, count)
            if count != first[1]:
                say = [("no" if c < 0 else str(c)) + " poly term(s)" for c in (count, first[1])]
                msg = (
                    f"has {say[0]} but [[transducer]] table {first[0]} has {say[1]}; "
                    "all transducers need the same number of poly terms"
                )
                raise self.fail(msg, sec, "poly" if p is not None else None, prefix=False)
            poly.append([self.number(v, f, sec, f"poly[{i}]") for i, v in enumerate(p or [])])
        return np.array(theta0), np.array(k), np.array(poly, dtype=float)

    def chain(self, t: Any, joints: str, lf: float, af: float) -> ChainNames:
        """The optional ``[chain]`` table: names, axes and limits of an imported robot."""
        sec, n = ("chain",), len(joints)
        if not isinstance(t, dict):
            raise self.fail(f"expected a [chain] table, got {_describe(t)}", (), "chain")
        self.keys(t, sec, _CHAIN_KEYS, _CHAIN_KEYS)
        for key in ("base", "tip"):
            if not isinstance(t[key], str):
                raise self.fail(f"expected a string, got {_describe(t[key])}", sec, key)

        def array(key: str, kind: str) -> list:
            v = t[key]
            if not isinstance(v, list) or len(v) != n:
                msg = f"expected {n} {kind} (one per joint), got {_describe(v)}"
                raise self.fail(msg, sec, key)
            return v

        names = {key: array(key, "strings") for key in ("joints", "links")}
        for key, values in names.items():
            if not all(isinstance(v, str) for v in values):
                raise self.fail("expected an array of strings", sec, key)
        axes = []
        for i, a in enumerate(array("axes", "[x, y, z] unit vectors")):
            if not isinstance(a, list) or len(a) != 3:
                raise self.fail(f"expected [x, y, z], got {_describe(a)}", sec, f"axes[{i}]")
            axes.append([self.number(v, 1.0, sec, f"axes[{i}]") for v in a])
        limits = {}
        for key in ("lower", "upper"):
            vals = []
            for j, v in enumerate(array(key, "numbers")):
                f = af if joints[j] == "R" else lf
                if isinstance(v, Decimal) and v.is_infinite():
                    vals.append(float(v))
                else:
                    vals.append(self.number(v, f, sec, f"{key}[{j}]"))
            limits[key] = vals
        try:
            return ChainNames(
                t["base"],
                t["tip"],
                tuple(names["joints"]),
                tuple(names["links"]),
                np.array(axes),
                np.array(limits["lower"]),
                np.array(limits["upper"]),
            )
        except ValueError as exc:
            raise self.fail(str(exc), sec) from exc

    def sites(self, doc: Any, n: int, lf: float) -> tuple[Site, ...]:
        if not isinstance(doc, dict) or not all(isinstance(t, dict) for t in doc.values()):
            raise self.fail("expected [sites.NAME] tables", (), "sites")
        out = []
        for name, t in doc.items():
            sec = ("sites", name)
            if not name or name != name.strip():
                raise self.fail("expected a site name without surrounding spaces", sec)
            self.keys(t, sec, _SITE_KEYS, ("link", "xyz"))
            link, xyz, est = t["link"], t["xyz"], t.get("estimate", False)
            if not isinstance(link, int) or isinstance(link, bool) or not 1 <= link <= n + 1:
                raise self.fail(
                    f"expected a shape slot 1..{n + 1}, got {_describe(link)}", sec, "link"
                )
            if not isinstance(xyz, list) or len(xyz) != 3:
                msg = f"expected three numbers [x, y, z], got {_describe(xyz)}"
                raise self.fail(msg, sec, "xyz")
            if not isinstance(est, bool):
                raise self.fail(f"expected true or false, got {_describe(est)}", sec, "estimate")
            xyz_si = [self.number(v, lf, sec, f"xyz[{i}]") for i, v in enumerate(xyz)]
            out.append(Site(name, link, np.array(xyz_si), est))
        return tuple(out)


def read_model(path: _Path) -> RobotModel:
    """Read a ``calbench-model/1`` TOML file.

    Parameters
    ----------
    path : str or path-like
        The TOML file (UTF-8).

    Returns
    -------
    RobotModel
        Values in SI units (m, rad; ``k`` and ``poly`` per reading unit), sites
        in file order, ``length_unit`` and ``angle_unit`` from the file.

    Raises
    ------
    CalibInputError
        For any syntax, type, range or consistency error, with file and line.
    """
    text = read_text(path)
    try:
        doc = tomllib.loads(text, parse_float=Decimal)
    except tomllib.TOMLDecodeError as exc:
        raise _toml_error(exc, str(path)) from exc
    return _ModelReader(str(path), text).model(doc, Path(path).stem)


# -- model file: writing -------------------------------------------------------------


def _toml_string(s: str) -> str:
    """A TOML basic string (JSON escapes are valid TOML escapes; TOML also bans DEL)."""
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml_key(s: str) -> str:
    return s if _BARE_KEY.fullmatch(s) else _toml_string(s)


def model_to_toml(model: RobotModel) -> str:
    """The model as ``calbench-model/1`` TOML text in the model's own units.

    Every number is the shortest decimal that :func:`read_model` converts back
    to exactly the model's float, so reading the text back is bit-identical.

    Parameters
    ----------
    model : RobotModel
        SI values; written in ``model.length_unit`` and ``model.angle_unit``.

    Returns
    -------
    str
        The file text, ending in a newline.
    """
    lf, af = model.length_factor, model.angle_factor
    out = [
        "# written by calbench",
        f"format = {_toml_string(MODEL_FORMAT)}",
        f"name = {_toml_string(model.name)}",
        f"joints = {_toml_string(model.joints)}",
        f"length_unit = {_toml_string(model.length_unit)}",
        f"angle_unit = {_toml_string(model.angle_unit)}",
    ]
    for row in model.shape:
        out += ["", "[[shape]]"]
        for c, key in enumerate(SHAPE_NAMES):
            out.append(f"{key} = {format_value(row[c], lf if c < 3 else af)}")
    for j, joint in enumerate(model.joints):
        f = af if joint == "R" else lf
        out += ["", "[[transducer]]", f"theta0 = {format_value(model.theta0[j], f)}"]
        out.append(f"k = {format_value(model.k[j], f)}")
        if model.poly.shape[1]:
            out.append(f"poly = [{', '.join(format_value(v, f) for v in model.poly[j])}]")
    for s in model.sites:
        out += ["", f"[sites.{_toml_key(s.name)}]", f"link = {s.link}"]
        out.append(f"xyz = [{', '.join(format_value(v, lf) for v in s.xyz)}]")
        out.append(f"estimate = {'true' if s.estimate else 'false'}")
    if model.chain is not None:
        out += ["", *_chain_lines(model)]
    out += static_table_lines(model)
    return "\n".join(out) + "\n"


def _chain_lines(model: RobotModel) -> list[str]:
    c = model.chain
    assert c is not None
    lf, af = model.length_factor, model.angle_factor

    def strings(values) -> str:
        return "[" + ", ".join(_toml_string(v) for v in values) + "]"

    def limit(x: float, joint: str) -> str:
        if np.isinf(x):
            return "inf" if x > 0 else "-inf"
        return format_value(x, af if joint == "R" else lf)

    axes = ", ".join("[" + ", ".join(format_value(v) for v in a) + "]" for a in c.axes)
    return [
        "[chain]                  # names, axes and limits of the imported robot file",
        f"base = {_toml_string(c.base)}",
        f"tip = {_toml_string(c.tip)}",
        f"joints = {strings(c.joints)}",
        f"links = {strings(c.links)}",
        f"axes = [{axes}]",
        f"lower = [{', '.join(limit(x, j) for x, j in zip(c.lower, model.joints, strict=True))}]",
        f"upper = [{', '.join(limit(x, j) for x, j in zip(c.upper, model.joints, strict=True))}]",
    ]


def write_model(model: RobotModel, path: _Path) -> None:
    """Write :func:`model_to_toml` of ``model`` to ``path`` atomically.

    Parameters
    ----------
    model : RobotModel
        The model to write.
    path : str or path-like
        The TOML file (replaced whole, or left as it was on failure).
    """
    atomic_write_text(path, model_to_toml(model))
