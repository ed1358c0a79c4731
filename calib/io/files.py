"""Model (TOML), measurement (CSV) and result (JSON) files.

Files hold values in the model's own units; models and measurement sets hold SI
values: ``float(text) * factor`` with the factors of :mod:`calib.kinematics.model`. The
writers print the shortest ``repr`` that converts back to the same float. About
one value in ten of a calibrated model in inches is no float times 0.0254; such
a value is written with 20 significant digits, and numbers of more than 17
digits are converted exactly (rounded once), so ``read(write(x))`` is
bit-identical for every finite value. Bad input raises :class:`CalibInputError`
with file and line. Writes are atomic (temporary file in the same directory,
then :func:`os.replace`).
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import re
import secrets
import tomllib
from collections.abc import Callable
from decimal import Decimal, InvalidOperation, localcontext
from fractions import Fraction
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.model import (
    ANGLE_UNITS,
    LENGTH_UNITS,
    MAX_JOINTS,
    SHAPE_NAMES,
    RobotModel,
    Site,
)
from calib.static.measurements import MeasurementSet

__all__ = [
    "MODEL_FORMAT",
    "measurements_to_csv",
    "model_to_toml",
    "read_measurements",
    "read_model",
    "write_json",
    "write_measurements",
    "write_model",
]

MODEL_FORMAT = "calbench-model/1"
_TOP_REQUIRED = ("joints", "length_unit", "angle_unit", "shape", "transducer")
_TOP_KEYS = ("format", "name", *_TOP_REQUIRED, "sites")
_TRANSDUCER_KEYS = ("theta0", "k", "poly")
_SITE_KEYS = ("link", "xyz", "estimate")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_Path = str | os.PathLike


# -- exact numbers -------------------------------------------------------------------


def _to_si(value: int | Decimal, factor: float) -> float:
    """A file number in SI: ``float(value) * factor``, as code would compute it.

    Numbers of more than 17 significant digits (written by :func:`_format` for
    values no float in file units reaches) are converted exactly instead:
    ``value * factor`` rounded once. Raises ``ValueError`` if not finite,
    ``OverflowError`` if out of range.
    """
    d = Decimal(value)
    if not d.is_finite():
        raise ValueError("not finite")
    if len(d.as_tuple().digits) <= 17:
        x = float(d) * factor
    elif d.is_zero() or d.adjusted() < -400:
        x = -0.0 if d.is_signed() else 0.0
    elif d.adjusted() > 400:
        raise OverflowError("out of range")
    else:
        (num, den), (fn, fd) = d.as_integer_ratio(), float(factor).as_integer_ratio()
        x = (num * fn) / (den * fd)  # int / int is correctly rounded
    if not math.isfinite(x):
        raise OverflowError("out of range")
    return x


def _format(x: float, factor: float = 1.0) -> str:
    """Shortest text of ``x / factor`` that :func:`_to_si` maps back to exactly ``x``."""
    x, best, factor = float(x), None, float(factor)
    if factor == 1.0:
        return repr(x)
    cands = [x / factor] if math.isfinite(x / factor) else []
    for _ in range(2 if cands else 0):
        cands = [math.nextafter(cands[0], -math.inf), *cands, math.nextafter(cands[-1], math.inf)]
    for c in cands:
        t = repr(c)
        if c * factor == x and math.isfinite(c) and (best is None or len(t) < len(best)):
            best = t
    if best is not None:
        return best
    q = Fraction(x) / Fraction(factor)
    with localcontext() as ctx:
        ctx.prec = 20
        d = Decimal(q.numerator) / Decimal(q.denominator)
    # 20 significant digits (> 17, so read exactly) pin ``x`` down with a wide margin
    return f"{d:.{19 - d.adjusted()}f}" if -5 <= d.adjusted() < 15 else f"{d:.19e}"


def file_value(x_si: float, factor: float) -> float:
    """``x_si`` in file units as the number a model file would show (``1.5``, not ``1.4999...``)."""
    return float(_format(x_si, factor))


# -- files ---------------------------------------------------------------------------


def _read_text(path: _Path) -> str:
    try:
        return Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise CalibInputError(f"expected UTF-8 text: {exc.reason}", path=str(path)) from None
    except OSError as exc:
        raise CalibInputError(f"cannot read the file: {exc.strerror}", path=str(path)) from exc


@contextlib.contextmanager
def atomic_output(path: _Path):
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    For writers that need a file name (``numpy.savez``, ``savefig``): nothing
    partial is ever left at ``path``, and the temporary file is removed on
    failure. An existing target keeps its permissions.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(8)}.tmp{path.suffix}")
    try:
        yield tmp
        with contextlib.suppress(OSError):
            os.chmod(tmp, path.stat().st_mode & 0o7777)
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def atomic_write_text(
    path: _Path, text: str, *, encoding: str = "utf-8", newline: str = ""
) -> None:
    """Write ``text`` to ``path`` via a temporary file, ``fsync`` and :func:`os.replace`."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(8)}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # umask applies
    try:
        with contextlib.suppress(OSError):
            os.chmod(tmp, path.stat().st_mode & 0o7777)  # keep the mode of an existing target
        with os.fdopen(fd, "w", encoding=encoding, newline=newline) as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


_atomic_write = atomic_write_text


# -- model file: reading -------------------------------------------------------------


class _Lines:
    """Cheap line lookup in raw TOML text for messages: table headers and ``key =`` lines.

    Sections are ``()`` (top level), ``("shape", i)``, ``("transducer", i)``
    (1-based), ``("sites", name)`` or the header's key path.
    """

    _KEY = re.compile(r"""\s*("[^"]*"|'[^']*'|[A-Za-z0-9_-]+)\s*[=.]""")

    def __init__(self, text: str) -> None:
        self.headers: dict[tuple, int] = {}
        self.keys: dict[tuple, int] = {}
        counts = {"shape": 0, "transducer": 0}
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
                return _to_si(value, factor)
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
        try:
            return RobotModel(name, joints, shape, theta0, k, poly, sites, lu, au)
        except ValueError as exc:
            raise CalibInputError(str(exc), path=self.path) from exc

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
    text = _read_text(path)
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
            out.append(f"{key} = {_format(row[c], lf if c < 3 else af)}")
    for j, joint in enumerate(model.joints):
        f = af if joint == "R" else lf
        out += ["", "[[transducer]]", f"theta0 = {_format(model.theta0[j], f)}"]
        out.append(f"k = {_format(model.k[j], f)}")
        if model.poly.shape[1]:
            out.append(f"poly = [{', '.join(_format(v, f) for v in model.poly[j])}]")
    for s in model.sites:
        out += ["", f"[sites.{_toml_key(s.name)}]", f"link = {s.link}"]
        out.append(f"xyz = [{', '.join(_format(v, lf) for v in s.xyz)}]")
        out.append(f"estimate = {'true' if s.estimate else 'false'}")
    return "\n".join(out) + "\n"


def write_model(model: RobotModel, path: _Path) -> None:
    """Write :func:`model_to_toml` of ``model`` to ``path`` atomically."""
    _atomic_write(path, model_to_toml(model))


# -- measurement file ----------------------------------------------------------------

_POS, _ATT = ("x", "y", "z"), ("phi1", "phi2", "phi3")


def _v_names(n: int) -> list[str]:
    return [f"V{j}" for j in range(1, n + 1)]


def _expected_columns(n: int) -> str:
    cols = ", ".join(["posture", "site", *_v_names(n), *_POS])
    return f"expected columns {cols} (optional: phi1, phi2, phi3, weight)"


def _csv_rows(text: str, path: str) -> list[tuple[int, list[str]]]:
    """Non-blank, non-comment physical lines as ``(line number, stripped cells)``."""
    rows = []
    for no, line in enumerate(re.split(r"\r\n|\r|\n", text), 1):
        if line.strip() and not line.lstrip().startswith("#"):
            try:
                cells = next(csv.reader([line], strict=True))
            except csv.Error as exc:
                raise CalibInputError(f"CSV syntax error: {exc}", path=path, line=no) from None
            rows.append((no, [c.strip() for c in cells]))
    return rows


def _columns(header: list[str], n: int, err: Callable) -> dict[str, int]:
    """Column index of each name, after checking the header against an ``n``-joint model."""
    expected, cols = _expected_columns(n), {}
    for i, name in enumerate(header):
        if name in cols:
            raise err(f"column {name!r} appears twice (columns {cols[name] + 1} and {i + 1})")
        cols[name] = i
    found = [c for c in header if re.fullmatch(r"[Vv]\d+", c)]
    if sorted(found) != sorted(_v_names(n)):
        want = ", ".join(_v_names(n))
        found_s = ", ".join(found) or "none"
        raise err(f"the model has {n} joints, so columns {want} are expected; found {found_s}")
    unknown = [c for c in header if c not in {"posture", "site", *found, *_POS, *_ATT, "weight"}]
    missing = [c for c in ("posture", "site", *_POS) if c not in cols]
    for what, names in (("unknown", unknown), ("missing", missing)):
        if names:
            raise err(f"{what} column(s) {', '.join(map(repr, names))}; {expected}")
    if 0 < len(phi := [c for c in _ATT if c in cols]) < 3:
        raise err(f"columns phi1, phi2, phi3 go together; found only {', '.join(phi)}")
    return cols


def _number(text: str, column: str, factor: float, err: Callable) -> float:
    try:
        return _to_si(Decimal(text), factor)
    except (InvalidOperation, ValueError, OverflowError):
        got = repr(text) if text else "an empty cell"
        raise err(f"column {column!r}: expected a finite number, got {got}") from None


def _triple(cells: list[str], cols: dict, names: tuple, factor: float, err: Callable):
    """Array (3,) in SI, or NaN if all three cells are empty (or the columns absent)."""
    texts = [cells[cols[c]] if c in cols else "" for c in names]
    given = [c for c, t in zip(names, texts, strict=True) if t]
    if 0 < len(given) < 3:
        what, empty = ("position" if names == _POS else "attitude"), set(names) - set(given)
        msg = (
            f"{what} is partly empty: {', '.join(sorted(empty))} empty but {', '.join(given)} "
            f"given; fill all of {', '.join(names)} or leave all three empty (not measured)"
        )
        raise err(msg)
    if not given:
        return np.full(3, np.nan)
    return np.array([_number(t, c, factor, err) for c, t in zip(names, texts, strict=True)])


def _point(cells: list[str], cols: dict, model: RobotModel, err: Callable) -> tuple:
    """``(posture, site, V (n,), position (3,) [m], attitude (3,) [rad], weight)`` of a row."""
    posture, site = cells[cols["posture"]], cells[cols["site"]]
    names = [s.name for s in model.sites]
    if not posture:
        raise err("column 'posture': expected a posture label, got an empty cell")
    if site not in names:
        raise err(f"site {site!r} is not in the model (sites: {', '.join(names) or 'none'})")
    V = np.array([_number(cells[cols[c]], c, 1.0, err) for c in _v_names(model.n_joints)])
    pos = _triple(cells, cols, _POS, model.length_factor, err)
    att = _triple(cells, cols, _ATT, model.angle_factor, err)
    if np.isnan(pos).all() and np.isnan(att).all():
        raise err("neither a position (x, y, z) nor an attitude (phi1, phi2, phi3) is given")
    w_text = cells[cols["weight"]] if "weight" in cols else ""
    w = _number(w_text, "weight", 1.0, err) if w_text else 1.0
    if w < 0:
        raise err(f"column 'weight': expected a weight >= 0, got {w_text!r}")
    return posture, site, V, pos, att, w


def read_measurements(path: _Path, model: RobotModel) -> MeasurementSet:
    """Read a measurement CSV file for ``model``.

    Parameters
    ----------
    path : str or path-like
        CSV with columns ``posture, site, V1..Vn, x, y, z`` and optionally
        ``phi1, phi2, phi3`` and ``weight``; x, y, z in ``model.length_unit``,
        phi in ``model.angle_unit``, V in reading units.
    model : RobotModel
        Gives the joint count, the units and the valid site names.

    Returns
    -------
    MeasurementSet
        N points in file order: readings (N, n), position (N, 3) [m] and
        attitude (N, 3) [rad] with NaN rows where not measured, weight (N,),
        ``source = str(path)``, ``lines`` the physical line of each point.

    Raises
    ------
    CalibInputError
        For any bad header, cell or inconsistency, with file and line.
    """
    src, n = str(path), model.n_joints
    rows = _csv_rows(_read_text(path), src)
    if not rows:
        raise CalibInputError(f"the file is empty; {_expected_columns(n)}", path=src)
    hline, header = rows[0]
    cols = _columns(header, n, partial(CalibInputError, path=src, line=hline))
    if len(rows) == 1:
        raise CalibInputError("no data rows after the header", path=src, line=hline)
    points, lines = [], []
    seen: dict[tuple[str, str], int] = {}
    first: dict[str, tuple[int, np.ndarray, list[str]]] = {}  # posture -> line, V, V texts
    for no, cells in rows[1:]:
        err = partial(CalibInputError, path=src, line=no)
        if len(cells) != len(header):
            raise err(
                f"expected {len(header)} cells as in the header (line {hline}), got {len(cells)}"
            )
        p = _point(cells, cols, model, err)
        if p[:2] in seen:
            raise err(f"posture {p[0]!r}, site {p[1]!r} already appears at line {seen[p[:2]]}")
        seen[p[:2]] = no
        texts = [cells[cols[c]] for c in _v_names(n)]
        line0, V0, texts0 = first.setdefault(p[0], (no, p[2], texts))
        if not np.array_equal(p[2], V0):
            j = int(np.flatnonzero(p[2] != V0)[0])
            msg = (
                f"posture {p[0]!r}: readings differ from line {line0} (V{j + 1} = {texts[j]} here, "
                f"{texts0[j]} there); all rows of a posture must carry identical readings"
            )
            raise err(msg)
        points.append(p)
        lines.append(no)
    posture, site, V, pos, att, w = zip(*points, strict=True)
    return MeasurementSet(
        posture, site, np.array(V), np.array(pos), np.array(att), np.array(w), src, np.array(lines)
    )


def _csv_cell(s: str) -> str:
    if not s or s[0] == "#" or any(c in s for c in ',"\r\n'):
        return '"' + s.replace('"', '""') + '"'
    return s


def measurements_to_csv(
    data: MeasurementSet, model: RobotModel, float_format: str | None = None
) -> str:
    """The measurements as CSV text in the model's units.

    Parameters
    ----------
    data : MeasurementSet
    model : RobotModel
        Gives the units and the joint count.
    float_format : str, optional
        ``%``-format for every number (e.g. ``"%.6f"``) for human-sized files;
        by default numbers read back bit-identically.

    Returns
    -------
    str
        Header ``posture,site,V1..Vn,x,y,z`` plus ``phi1..3`` if any attitude
        is present and ``weight`` if any weight differs from 1; one row per
        point in the order of ``data``, empty cells for absent values.
    """
    n = model.n_joints
    if data.readings.shape[1] != n:
        raise ValueError(f"data has {data.readings.shape[1]} readings per point, model {n} joints")
    if float_format is None:
        fmt = _format
    else:
        try:
            float_format % 1.0
        except (TypeError, ValueError):
            raise ValueError(f"float_format: expected e.g. '%.6f', got {float_format!r}") from None

        def fmt(x: float, factor: float = 1.0) -> str:
            return float_format % (x / factor)

    with_att, with_w = bool(data.has_attitude.any()), bool(np.any(data.weight != 1.0))
    header = ["posture", "site", *_v_names(n), *_POS, *(_ATT if with_att else ())]
    lines = [",".join([*header, *(["weight"] if with_w else [])])]
    has_pos, has_att = data.has_position, data.has_attitude
    lf, af = model.length_factor, model.angle_factor
    for i in range(len(data)):
        cells = [_csv_cell(data.posture[i]), _csv_cell(data.site[i])]
        cells += [fmt(v) for v in data.readings[i]]
        cells += [fmt(v, lf) if has_pos[i] else "" for v in data.position[i]]
        if with_att:
            cells += [fmt(v, af) if has_att[i] else "" for v in data.attitude[i]]
        if with_w:
            cells.append(fmt(data.weight[i]))
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def write_measurements(
    data: MeasurementSet, model: RobotModel, path: _Path, float_format: str | None = None
) -> None:
    """Write :func:`measurements_to_csv` of ``data`` to ``path`` atomically."""
    _atomic_write(path, measurements_to_csv(data, model, float_format))


# -- JSON ----------------------------------------------------------------------------


def _plain(obj: Any, where: str) -> Any:
    """``obj`` with numpy values turned into Python ones; ValueError on NaN or inf."""
    if isinstance(obj, np.ndarray | np.generic):
        obj = obj.tolist()
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"write_json: {obj} at {where}; JSON has no NaN/inf (use None)")
    if isinstance(obj, dict):
        return {_plain(k, where): _plain(v, f"{where}[{k!r}]") for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(obj)]
    return obj


def write_json(obj: Any, path: _Path) -> None:
    """Write ``obj`` as JSON (indent 2) to ``path`` atomically.

    numpy scalars and arrays become numbers and lists. NaN and inf are not
    valid JSON: the caller must turn them into ``None``; a ``ValueError``
    naming the place (e.g. ``$['rms'][2]``) is raised otherwise.
    """
    text = json.dumps(_plain(obj, "$"), indent=2, allow_nan=False)
    _atomic_write(path, text + "\n")
