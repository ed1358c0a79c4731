"""The measurement file: CSV of postures, sites, readings, positions and attitudes.

Values are in the model file's units in the file and SI in the
:class:`MeasurementSet`, converted exactly (:mod:`calib.units`). Bad input
raises :class:`CalibInputError` with file and line. Writes are atomic
(:mod:`calib.io.atomic`).
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Callable
from dataclasses import replace
from decimal import Decimal, InvalidOperation
from functools import partial
from itertools import repeat

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel
from calib.static.measurements import MeasurementSet
from calib.units import to_si

from .load_columns import LOAD_COLUMNS, read_load_columns
from .plausibility import measurement_problem
from .text import read_text

__all__ = ["read_measurements"]

_Path = str | os.PathLike
_POS, _ATT = ("x", "y", "z"), ("phi1", "phi2", "phi3")
_LOADS = tuple(c for names in LOAD_COLUMNS.values() for c in names)


def _v_names(n: int) -> list[str]:
    return [f"V{j}" for j in range(1, n + 1)]


def _expected_columns(n: int) -> str:
    cols = ", ".join(["posture", "site", *_v_names(n), *_POS])
    return (
        f"expected columns {cols} (optional: phi1, phi2, phi3, weight; "
        "gx, gy, gz; fx, fy, fz; fpx, fpy, fpz)"
    )


#: characters ``str.strip`` removes from an ASCII cell (besides the line break); each
#: looked for by ``str.__contains__`` (a fast search, several times the pattern's speed)
_ASCII_SPACE = (" ", "\t", "\r", "\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x1f")


def _simple_lines(text: str) -> list[str] | None:
    """The lines of a file without quotes, comments, blank lines or spaces, or None.

    ASCII without anything ``str.strip`` removes, ``"``, ``#`` or NUL, one
    ``\n`` per line and no overlong line: each line's cells are the line
    split at the commas, as :func:`_csv_rows` would give them.
    """
    if not text.isascii() or '"' in text or "#" in text or "\0" in text:
        return None
    if any(map(text.__contains__, _ASCII_SPACE)):
        return None
    lines = text.split("\n")
    if lines[-1] == "":
        lines.pop()
    if "" in lines or max(map(len, lines), default=0) >= csv.field_size_limit():
        return None
    return lines


def _simple_rows(text: str) -> list[tuple[int, list[str]]] | None:
    """:func:`_csv_rows` of a file without quotes, comments, blank lines or spaces, or None.

    The lines of :func:`_simple_lines`, each split at the commas, at C speed.
    """
    lines = _simple_lines(text)
    if lines is None:
        return None
    return list(zip(range(1, len(lines) + 1), [line.split(",") for line in lines], strict=True))


def _csv_rows(text: str, path: str) -> list[tuple[int, list[str]]]:
    """Non-blank, non-comment physical lines as ``(line number, stripped cells)``."""
    simple = _simple_rows(text)
    if simple is not None:
        return simple
    rows = []
    strip, limit = str.strip, csv.field_size_limit()
    for no, line in enumerate(re.split(r"\r\n|\r|\n", text), 1):
        stripped = line.strip()
        if stripped and stripped[0] != "#":
            if '"' in line or "\0" in line or len(line) >= limit:
                try:
                    cells = next(csv.reader([line], strict=True))
                except csv.Error as exc:
                    raise CalibInputError(f"CSV syntax error: {exc}", path=path, line=no) from None
            else:  # without quotes the csv module splits at the commas, no more
                cells = line.split(",")
            rows.append((no, list(map(strip, cells))))
    return rows


def _columns(header: list[str], n: int, err: Callable) -> dict[str, int]:
    """Column index of each name, after checking the header against an ``n``-joint model."""
    expected = _expected_columns(n)
    cols: dict[str, int] = {}
    for i, name in enumerate(header):
        if name in cols:
            raise err(f"column {name!r} appears twice (columns {cols[name] + 1} and {i + 1})")
        cols[name] = i
    found = [c for c in header if re.fullmatch(r"[Vv]\d+", c)]
    if sorted(found) != sorted(_v_names(n)):
        want = ", ".join(_v_names(n))
        found_s = ", ".join(found) or "none"
        raise err(f"the model has {n} joints, so columns {want} are expected; found {found_s}")
    if found != _v_names(n):  # a swapped header over unswapped cells would pass unnoticed
        want, found_s = ", ".join(_v_names(n)), ", ".join(found)
        raise err(f"reading columns must appear in joint order {want}; found {found_s}")
    known = {"posture", "site", *found, *_POS, *_ATT, "weight", *_LOADS}
    unknown = [c for c in header if c not in known]
    missing = [c for c in ("posture", "site", *_POS) if c not in cols]
    for what, names in (("unknown", unknown), ("missing", missing)):
        if names:
            raise err(f"{what} column(s) {', '.join(map(repr, names))}; {expected}")
    if 0 < len(phi := [c for c in _ATT if c in cols]) < 3:
        raise err(f"columns phi1, phi2, phi3 go together; found only {', '.join(phi)}")
    return cols


def _number(text: str, column: str, factor: float, err: Callable) -> float:
    try:
        return to_si(Decimal(text), factor)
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


def read_measurements(
    path: _Path, model: RobotModel, *, check_plausible: bool = True
) -> MeasurementSet:
    """Read a measurement CSV file for ``model``.

    Parameters
    ----------
    path : str or path-like
        CSV with columns ``posture, site, V1..Vn, x, y, z`` and optionally
        ``phi1, phi2, phi3``, ``weight`` and the load columns ``gx gy gz``,
        ``fx fy fz``, ``fpx fpy fpz`` (:mod:`calib.io.load_columns`); x, y, z
        in ``model.length_unit``, phi in ``model.angle_unit``, V in reading
        units. A file with ``q_<joint>`` columns and no ``site`` column is
        the one-row-per-posture table of :mod:`calib.io.measurements_table`.
    model : RobotModel
        Gives the joint count, the units and the valid site names.
    check_plausible : bool, optional
        Refuse finite but absurd values (:mod:`calib.io.plausibility`: lengths
        beyond 100 m, joint values beyond 100 turns, weights beyond 1e6 ...);
        default True. False only for synthetic round trips of arbitrary floats.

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
    text = read_text(path)
    fast = _columnar_set(text, model, src)
    if fast is not None:  # the usual file, read column by column (the same set)
        return _plausible(fast, model, src) if check_plausible else fast
    rows = _csv_rows(text, src)
    if not rows:
        raise CalibInputError(f"the file is empty; {_expected_columns(n)}", path=src)
    hline, header = rows[0]
    if "site" not in header and any(c.startswith("q_") for c in header):
        from .measurements_table import table_from_rows  # one row per posture

        table = table_from_rows(rows, model, src)
        if check_plausible and (
            bad := measurement_problem(
                table.readings, table.position, table.attitude, table.weight, model
            )
        ):
            i = bad.where[0]
            key = f"{table.site[i]}.{bad.key}" if bad.key in ("x", "y", "z") else bad.key
            raise CalibInputError(f"column {key!r}: {bad.message}", path=src, line=table.lines[i])
        return table
    cols = _columns(header, n, partial(CalibInputError, path=src, line=hline))
    if len(rows) == 1:
        raise CalibInputError("no data rows after the header", path=src, line=hline)
    data = _read_points(rows, header, cols, model, src, check_plausible)
    if any(c in cols for c in _LOADS):  # the declared static load (docs/compliance.md)
        return replace(data, **read_load_columns(rows[1:], cols, hline, model, src, _number))
    return data


def _read_points(rows, header, cols, model: RobotModel, src: str, check_plausible: bool):
    """The calibration points of the per-point CSV (no load columns)."""
    n, hline = model.n_joints, rows[0][0]
    fast = _fast_set(rows, header, cols, model, src)
    if fast is not None:
        return _plausible(fast, model, src) if check_plausible else fast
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
    posture, site, V_, pos_, att_, w_ = zip(*points, strict=True)
    V, pos, att, w = np.array(V_), np.array(pos_), np.array(att_), np.array(w_)
    # finite but absurd values (x = 1e300, a weight of 1e300): refused here, with the line
    if check_plausible and (bad := measurement_problem(V, pos, att, w, model)):
        raise CalibInputError(
            f"column {bad.key!r}: {bad.message}", path=src, line=lines[bad.where[0]]
        )
    return MeasurementSet(posture, site, V, pos, att, w, src, np.array(lines))


#: a number that ``Decimal`` and ``float`` read alike; 17 characters hold at most
#: 17 significant digits, where :func:`calib.units.to_si` is ``float(text) * factor``
_PLAIN = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?", re.ASCII)
_PLAIN_LEN = 17


#: the characters of :data:`_PLAIN` numbers; among strings of these alone, ``float``
#: accepts exactly the :data:`_PLAIN` ones (no underscores, spaces or letters but e)
_PLAIN_CHARS = re.compile(r"[0-9eE+.,-]*", re.ASCII)


def _plain_column(texts: list[str], factor: float) -> np.ndarray | None:
    """``to_si`` of every cell of a column when all are plain finite numbers, else None."""
    if not texts or max(map(len, texts)) > _PLAIN_LEN:
        return None
    # one scan of the column for its characters (cells hold no comma), then float
    # refuses what is not a plain number
    if not _PLAIN_CHARS.fullmatch(",".join(texts)):
        return None
    try:
        x = np.fromiter(map(float, texts), dtype=float, count=len(texts)) * factor
    except ValueError:
        return None
    return x if np.all(np.isfinite(x)) else None


def _plausible(data: MeasurementSet, model: RobotModel, src: str) -> MeasurementSet:
    """``data`` when its values are plausible; else the error, naming the line."""
    V, pos, att, w = data.readings, data.position, data.attitude, data.weight
    if bad := measurement_problem(V, pos, att, w, model):
        raise CalibInputError(
            f"column {bad.key!r}: {bad.message}", path=src, line=data.lines[bad.where[0]]
        )
    return data


def _columnar_set(text: str, model: RobotModel, src: str) -> MeasurementSet | None:
    """:func:`_fast_set` of a plain per-point file, split column by column, or None.

    The file of :func:`_simple_lines` with a per-point header of known columns
    and no load columns, every line with the header's number of cells: the
    cells are the file's split at every comma and line break, column ``c``
    every ``ncol``-th of them (no list per line). Anything else (None) goes
    the general way, which gives the same set or names what is wrong.
    """
    lines = _simple_lines(text)
    if lines is None or len(lines) < 2:
        return None
    header = lines[0].split(",")
    if "site" not in header and any(c.startswith("q_") for c in header):
        return None  # the table of one row per posture
    cols = _columns(header, model.n_joints, partial(CalibInputError, path=src, line=1))
    if any(c in cols for c in _LOADS):
        return None
    ncol = len(header)
    body = lines[1:]
    lines_no = np.arange(2, len(lines) + 1)
    if header[:2] == ["posture", "site"]:  # the usual layout: numbers parsed in C
        # (every line with the header's number of cells, found on the way)
        numeric = _numeric_set(text[len(lines[0]) + 1 :], header, cols, model, src, lines_no, body)
        if numeric is not None:
            return numeric
    commas = list(map(str.count, body, repeat(",")))
    if commas.count(ncol - 1) != len(commas):
        return None
    flat = ",".join(body).split(",")
    columns = [flat[c::ncol] for c in range(ncol)]
    return _set_from_columns(columns, cols, model, src, lines_no)


#: the bytes of plain numbers, commas and line breaks (:data:`_PLAIN_CHARS`)
_PLAIN_BYTES = b"0123456789eE+.-,\n"


def _plain_cells(body: str, n_lines: int, k: int) -> tuple[tuple[str, ...], tuple[str, ...]] | None:
    """The posture and site labels of ``label,label`` and ``k`` plain numbers per line, or None.

    ``body`` is ASCII, ``n_lines`` lines (a final line break or none, no blank
    line). Accepted exactly when the pattern ``(?:L\n)*L\n?`` with
    ``L = [^,\n]*,[^,\n]*(,[0-9eE+.-]{1,17}){k}`` matches: ``k + 1`` commas on
    every line, the cells' lengths from the positions of the commas and line breaks, their
    characters by deleting the allowed bytes (whatever is left, besides the
    labels' own characters, is not a plain number's), the labels sliced at
    those positions (one string each).
    """
    raw = body.encode("ascii")
    b = np.frombuffer(raw, dtype=np.uint8)
    commas = np.flatnonzero(b == ord(","))
    ends = np.flatnonzero(b == ord("\n"))
    if not raw.endswith(b"\n"):
        ends = np.append(ends, len(raw))
    if len(commas) != n_lines * (k + 1) or len(ends) != n_lines:
        return None
    C = commas.reshape(n_lines, k + 1)
    starts = np.empty(n_lines, dtype=np.intp)
    starts[:1], starts[1:] = 0, ends[:-1] + 1
    # each row of k + 1 commas within its own line: then every line holds k + 1
    if not (np.all(C[:, 0] >= starts) and np.all(C[:, -1] < ends)):
        return None
    cell_end = np.empty((n_lines, k), dtype=np.intp)
    cell_end[:, :-1], cell_end[:, -1] = C[:, 2:], ends
    size = cell_end - C[:, 1:] - 1  # characters of each number's cell
    if size.size and not (size.min() >= 1 and size.max() <= _PLAIN_LEN):
        return None
    first, second = C[:, 0].tolist(), C[:, 1].tolist()
    posture = tuple(map(body.__getitem__, map(slice, starts.tolist(), first)))
    site = tuple(map(body.__getitem__, map(slice, map((1).__add__, first), second)))
    others = len(raw.translate(None, _PLAIN_BYTES))
    in_labels = sum(
        len(x.encode("ascii").translate(None, _PLAIN_BYTES))
        for x in ("".join(posture), "".join(site))
    )
    return (posture, site) if others == in_labels else None


def _numeric_set(
    body: str, header, cols, model: RobotModel, src: str, lines, body_lines: list[str]
) -> MeasurementSet | None:
    """:func:`_set_from_columns` of ``posture,site,<numbers>`` lines, the numbers read by numpy.

    Every cell after the labels one to :data:`_PLAIN_LEN` characters of
    :data:`_PLAIN_CHARS` (:func:`_plain_cells`); numpy's
    ``loadtxt`` then reads them with Python's own ``float`` algorithm
    (``PyOS_string_to_double``, the same number) without a string object per
    cell. None for anything else (an empty attitude column, a word among the
    numbers): the column-by-column path decides. ``body_lines`` are the lines of
    ``body`` (the file's lines after the header).
    """
    k = len(header) - 2
    labels = _plain_cells(body, len(body_lines), k)
    if labels is None:
        return None
    try:
        values = np.loadtxt(
            io.StringIO(body),
            delimiter=",",
            usecols=range(2, 2 + k),
            dtype=float,
            comments=None,
            quotechar=None,
            ndmin=2,
        )
    except ValueError:
        return None
    if values.shape != (len(lines), k) or not np.all(np.isfinite(values)):
        return None
    posture, site = labels
    names = {s.name for s in model.sites}
    if not len(posture) == len(site) == len(lines) or not all(posture) or not set(site) <= names:
        return None

    def block(names_, factor: float) -> np.ndarray:
        # C order, as the column-by-column path stacks them (the layout reaches the BLAS)
        return np.ascontiguousarray(values[:, [cols[c] - 2 for c in names_]]) * factor

    V = block(_v_names(model.n_joints), 1.0)
    pos = block(_POS, model.length_factor)
    att = block(_ATT, model.angle_factor) if _ATT[0] in cols else np.full((len(lines), 3), np.nan)
    w = np.ones(len(lines))
    if "weight" in cols:
        w = np.ascontiguousarray(values[:, cols["weight"] - 2]) * 1.0
        if np.any(w < 0):
            return None
    try:
        return MeasurementSet(posture, site, V, pos, att, w, src, lines)
    except ValueError:
        return None


def _fast_set(rows, header, cols, model: RobotModel, src: str) -> MeasurementSet | None:
    """The usual file at C speed: the values :func:`read_measurements`' loop gives, or None.

    Every row complete, every number plain (:data:`_PLAIN`), a position on every
    row, attitudes on all rows or on none, known sites, no repeated point and one
    reading per posture; anything else (None) goes through the loop, which
    names the line and what is wrong.
    """
    data = rows[1:]
    ncol = len(header)
    if any(len(cells) != ncol for _no, cells in data):
        return None
    columns = list(zip(*(cells for _no, cells in data), strict=True))
    lines = np.array([no for no, _cells in data])
    return _set_from_columns(columns, cols, model, src, lines)


def _set_from_columns(columns, cols, model: RobotModel, src: str, lines) -> MeasurementSet | None:
    """:func:`_fast_set` of the cells column by column (``lines``: the line of each row)."""
    posture, site = columns[cols["posture"]], columns[cols["site"]]
    n_rows = len(posture)
    names = {s.name for s in model.sites}
    if not all(posture) or not set(site) <= names:
        return None

    def block(names_: tuple[str, ...] | list[str], factor: float) -> np.ndarray | None:
        parts = [_plain_column(list(columns[cols[c]]), factor) for c in names_]
        return None if any(p is None for p in parts) else np.stack(parts, axis=1)  # type: ignore[arg-type]

    V = block(_v_names(model.n_joints), 1.0)
    pos = block(_POS, model.length_factor)
    if V is None or pos is None:
        return None
    att = np.full((n_rows, 3), np.nan)
    if any(c in cols for c in _ATT):
        if all(not t for c in _ATT for t in columns[cols[c]]):
            pass  # attitude columns left empty: not measured
        elif (att_ := block(_ATT, model.angle_factor)) is not None:
            att = att_
        else:
            return None
    w = np.ones(n_rows)
    if "weight" in cols:
        w_ = _plain_column(list(columns[cols["weight"]]), 1.0)
        if w_ is None or np.any(w_ < 0):
            return None
        w = w_
    # a repeated point or a posture with two readings: MeasurementSet refuses it, and
    # the loop names the line (the set checks each at C speed, once)
    try:
        return MeasurementSet(tuple(posture), tuple(site), V, pos, att, w, src, lines)
    except ValueError:
        return None
