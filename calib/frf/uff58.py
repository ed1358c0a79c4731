"""Universal File Format dataset 58 (function at nodal DOF): write and read FRFs as ASCII.

Dataset 58 of the I-DEAS universal file format (SDRC; the same in Siemens
Simcenter Testlab, ME'scope, pyuff and most modal software) holds one
function per dataset. A dataset is a line ``    -1`` (I6), the dataset
number ``    58`` (I6), records 1-11 (one line each), the data lines, and
``    -1`` again:

===========  ==============================  =================================================
record       format                          content
===========  ==============================  =================================================
1-5          80A1                            ID lines (free text, never blank: ``NONE``);
                                             1 = description, 3 = date and time
6            2(I5,I10),2(1X,10A1,I10,I4)     function type (4 = FRF), function id, version,
                                             load case (0 = single point excitation),
                                             response entity, node, direction, reference
                                             entity, node, direction
7            3I10,3E13.5                     ordinate data type (2/4 real single/double,
                                             5/6 complex single/double), number of values,
                                             abscissa spacing (1 = even, 0 = uneven),
                                             abscissa minimum, increment, z-axis value
8-11         I10,3I5,2(1X,20A1)              data characteristics of the abscissa, ordinate
                                             numerator, ordinate denominator, z axis:
                                             specific data type, length, force and temperature
                                             unit exponents, axis label, units label
12           see below                       data values
===========  ==============================  =================================================

Directions: 0 scalar, 1/2/3 = +X/+Y/+Z translation, 4/5/6 = +X/+Y/+Z
rotation, negative for the negative directions. Data values, by case: real
single 6E13.5; complex single 6E13.5 (pairs re, im); real double even
4E20.12; real double uneven 2(E13.5,E20.12) (x, y); complex double even
4E20.12 (re, im, re, im); complex double uneven E13.5,2E20.12 (x, re, im).

Written here: one dataset per output, complex (or real) double precision,
even abscissa spacing (case 4E20.12). Each value has 13 significant digits,
so a real or imaginary part read back differs from the written one by at most
half a unit in the 13th digit, 5e-13 relative to that part (the format the
standard fixes for double precision; 17 digits would not fit in 20
columns). Record 7 holds the abscissa minimum and increment in E13.5, 6
significant digits; ID line 5 therefore carries them exactly as
``calbench abscissa <min> <increment>`` (17 digits, ``repr`` precision), and
the reader uses these when they round to the record-7 values. Other readers
see a standard file. Writes are atomic (temporary file in the same
directory, then :func:`os.replace`): a failure leaves the target as it was.

The reader takes every dataset 58 of an ASCII universal file (other
datasets are skipped; binary 58b is refused), in any of the 8 data cases,
reading the fixed columns of the standard (``D`` exponents allowed) and
falling back to blank-separated numbers.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime
from numbers import Integral
from pathlib import Path

import numpy as np

from calib.errors import CalibInputError
from calib.io.files import atomic_write_text

__all__ = [
    "DATA_TYPES",
    "FUNCTION_TYPES",
    "UFF58FRF",
    "UFF58Axis",
    "UFF58Record",
    "read_uff58",
    "read_uff58_records",
    "write_uff58",
]

FUNCTION_TYPES = {
    "general": 0,
    "time response": 1,
    "auto spectrum": 2,
    "cross spectrum": 3,
    "FRF": 4,
    "transmissibility": 5,
    "coherence": 6,
    "auto correlation": 7,
    "cross correlation": 8,
    "PSD": 9,
    "ESD": 10,
    "probability density function": 11,
    "spectrum": 12,
    "cumulative frequency distribution": 13,
    "peaks valley": 14,
    "stress/cycles": 15,
    "strain/cycles": 16,
    "orbit": 17,
    "mode indicator function": 18,
    "force pattern": 19,
    "partial power": 20,
    "partial coherence": 21,
    "eigenvalue": 22,
    "eigenvector": 23,
    "shock response spectrum": 24,
    "finite impulse response filter": 25,
    "multiple coherence": 26,
    "order function": 27,
}
"""Record 6 field 1: function type codes of dataset 58."""

DATA_TYPES = {
    "unknown": 0,
    "general": 1,
    "stress": 2,
    "strain": 3,
    "temperature": 5,
    "heat flux": 6,
    "displacement": 8,
    "reaction force": 9,
    "velocity": 11,
    "acceleration": 12,
    "force": 13,
    "pressure": 15,
    "mass": 16,
    "time": 17,
    "frequency": 18,
    "rpm": 19,
    "order": 20,
}
"""Records 8-11 field 1: specific data types (13 is "excitation force")."""

_DATA_NAMES = {v: k for k, v in DATA_TYPES.items()}
_FUNCTION_NAMES = {v: k for k, v in FUNCTION_TYPES.items()}
_DEFAULT_UNITS = {
    "displacement": "m",
    "velocity": "m/s",
    "acceleration": "m/s^2",
    "force": "N",
    "reaction force": "N",
    "frequency": "Hz",
    "time": "s",
    "pressure": "Pa",
    "mass": "kg",
}
_LENGTH_EXP = {"displacement": 1, "velocity": 1, "acceleration": 1}
_FORCE_EXP = {"force": 1, "reaction force": 1}
_DIRECTIONS = {"X": 1, "Y": 2, "Z": 3, "RX": 4, "RY": 5, "RZ": 6}
_MONTHS = ("JAN", "FEB", "MAR", "APR", "MAY", "JUN", "JUL", "AUG", "SEP", "OCT", "NOV", "DEC")
_DIRECTION_NAMES = {v: k for k, v in _DIRECTIONS.items()}
_EXACT = re.compile(r"^calbench abscissa (\S+) (\S+)\s*$")
_DELIMITER = "    -1"
_Path = str | os.PathLike


# ---------------------------------------------------------------- records


@dataclass(frozen=True)
class UFF58Axis:
    """Data characteristics of one axis (records 8-11).

    Attributes
    ----------
    data_type : int
        Specific data type (:data:`DATA_TYPES`; 0 unknown).
    length_exp, force_exp, temperature_exp : int
        Unit exponents (relevant for general data types).
    label, units : str
        Axis label and units label, at most 20 characters each (``NONE``
        if unused).
    """

    data_type: int = 0
    length_exp: int = 0
    force_exp: int = 0
    temperature_exp: int = 0
    label: str = "NONE"
    units: str = "NONE"

    def __post_init__(self) -> None:
        for name in ("data_type", "length_exp", "force_exp", "temperature_exp"):
            value = getattr(self, name)
            width = 10 if name == "data_type" else 5
            _check_int(value, name, -(10 ** (width - 1)) + 1, 10**width - 1)
        for name in ("label", "units"):
            _check_text(getattr(self, name), name, 20)

    @property
    def name(self) -> str:
        """Name of the data type (``"acceleration"``), or ``"type <n>"``."""
        return _DATA_NAMES.get(self.data_type, f"type {self.data_type}")


@dataclass(frozen=True, eq=False)
class UFF58Record:
    """One dataset 58, as read.

    Attributes
    ----------
    id_lines : tuple of 5 str
        Records 1-5.
    function_type, function_id, version, load_case : int
        Record 6 fields 1-4.
    response_entity : str
        Record 6 field 5.
    response_node, response_direction : int
        Record 6 fields 6-7.
    reference_entity : str
        Record 6 field 8.
    reference_node, reference_direction : int
        Record 6 fields 9-10.
    ordinate_type : int
        Record 7 field 1 (2, 4, 5 or 6).
    even : bool
        Record 7 field 3 == 1.
    z_value : float
        Record 7 field 6.
    abscissa_axis, numerator_axis, denominator_axis, z_axis : UFF58Axis
        Records 8-11.
    x : array, shape (n,)
        Abscissa values (``min + k increment`` when even) [Hz or s].
    data : array, shape (n,)
        Ordinate values, complex for types 5 and 6, else real.
    """

    id_lines: tuple[str, ...]
    function_type: int
    function_id: int
    version: int
    load_case: int
    response_entity: str
    response_node: int
    response_direction: int
    reference_entity: str
    reference_node: int
    reference_direction: int
    ordinate_type: int
    even: bool
    z_value: float
    abscissa_axis: UFF58Axis
    numerator_axis: UFF58Axis
    denominator_axis: UFF58Axis
    z_axis: UFF58Axis
    x: np.ndarray
    data: np.ndarray

    def __post_init__(self) -> None:
        if len(self.id_lines) != 5:
            raise CalibInputError(f"id_lines: expected 5 lines, got {len(self.id_lines)}")
        if self.ordinate_type not in (2, 4, 5, 6):
            raise CalibInputError(
                f"ordinate_type: expected 2, 4, 5 or 6, got {self.ordinate_type!r}"
            )
        x = np.asarray(self.x, dtype=float)
        data = np.asarray(self.data, dtype=complex if self.ordinate_type in (5, 6) else float)
        if x.ndim != 1 or data.shape != x.shape:
            raise CalibInputError(
                f"x, data: expected two 1-D arrays of one length, got {x.shape} and {data.shape}"
            )
        object.__setattr__(self, "id_lines", tuple(self.id_lines))
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "data", data)

    @property
    def function_name(self) -> str:
        """Name of the function type (``"FRF"``), or ``"type <n>"``."""
        return _FUNCTION_NAMES.get(self.function_type, f"type {self.function_type}")

    @property
    def ordinate(self) -> str:
        """``"<numerator>/<denominator>"`` data type names, or the numerator alone."""
        if self.denominator_axis.data_type == 0:
            return self.numerator_axis.name
        return f"{self.numerator_axis.name}/{self.denominator_axis.name}"


@dataclass(frozen=True, eq=False)
class UFF58FRF:
    """FRFs from one reference to several responses, read from datasets 58.

    Attributes
    ----------
    freq_hz : array, shape (n_freq,)
        Abscissa shared by all datasets [Hz] (or [s] for time functions).
    H : array, shape (n_outputs, n_freq)
        One row per dataset, in file order (complex, or real for real data).
    node_ids : array of int, shape (n_outputs,)
        Response nodes.
    directions : array of int, shape (n_outputs,)
        Response directions (-6 .. 6).
    ref_node, ref_direction : int
        Reference node and direction, shared by all datasets.
    function_type : int
        Function type code (4 = FRF).
    ordinate : str
        ``"<numerator>/<denominator>"`` data types, e.g.
        ``"acceleration/force"``.
    units : tuple of 2 str
        Units labels of the ordinate numerator and denominator.
    records : tuple of UFF58Record
        The datasets with all their header fields.
    """

    freq_hz: np.ndarray
    H: np.ndarray
    node_ids: np.ndarray
    directions: np.ndarray
    ref_node: int
    ref_direction: int
    function_type: int
    ordinate: str
    units: tuple[str, str]
    records: tuple[UFF58Record, ...]

    def __post_init__(self) -> None:
        freq = np.asarray(self.freq_hz, dtype=float)
        H = np.asarray(self.H)
        n = len(self.records)
        if freq.ndim != 1 or H.shape != (n, freq.size):
            raise CalibInputError(
                f"H: expected shape ({n}, {freq.size}) (records, abscissa), got {H.shape}"
            )
        for name in ("node_ids", "directions"):
            arr = np.asarray(getattr(self, name), dtype=int)
            if arr.shape != (n,):
                raise CalibInputError(f"{name}: expected {n} values, one per record")
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "freq_hz", freq)
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "records", tuple(self.records))


# ---------------------------------------------------------------- validation


def _check_int(value, name: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral) or not low <= value <= high:
        raise CalibInputError(f"{name}: expected an integer in {low} .. {high}, got {value!r}")
    return int(value)


def _check_text(text, name: str, width: int) -> str:
    if not isinstance(text, str):
        raise CalibInputError(f"{name}: expected a string, got {type(text).__name__}")
    if len(text) > width or not all(" " <= c <= "~" for c in text):
        raise CalibInputError(
            f"{name}: expected at most {width} printable ASCII characters, got {text!r}"
        )
    return text


def _direction(value, name: str) -> int:
    if isinstance(value, str):
        key = value.strip().upper()
        sign = -1 if key.startswith("-") or key.endswith("-") else 1
        key = key.strip("+-")
        if key == "SCALAR":
            return 0
        if key in _DIRECTIONS:
            return sign * _DIRECTIONS[key]
        raise CalibInputError(
            f"{name}: expected -6 .. 6 or one of +X, -X, Y, Z, RX, RY, RZ, scalar; got {value!r}"
        )
    if isinstance(value, np.integer):
        value = int(value)
    return _check_int(value, name, -6, 6)


def _node(value, name: str) -> int:
    if isinstance(value, np.integer):
        value = int(value)
    return _check_int(value, name, 0, 10**10 - 1)


def _code(value, table: dict, name: str) -> int:
    if isinstance(value, str):
        if value not in table:
            raise CalibInputError(
                f"{name}: expected a code or one of {', '.join(sorted(table))}; got {value!r}"
            )
        return table[value]
    return _check_int(value, name, 0, 10**4 - 1)


def _ordinate(ordinate: str) -> tuple[str, str | None]:
    if not isinstance(ordinate, str):
        raise CalibInputError("ordinate: expected a string such as 'acceleration/force'")
    parts = [p.strip() for p in ordinate.split("/")]
    names = [("force" if p == "excitation force" else p) for p in parts]
    if len(names) > 2 or any(p not in DATA_TYPES for p in names):
        raise CalibInputError(
            f"ordinate: expected '<numerator>/<denominator>' or '<numerator>' with data types "
            f"from {', '.join(DATA_TYPES)}; got {ordinate!r}"
        )
    return names[0], (names[1] if len(names) == 2 else None)


def _even_grid(freq_hz) -> tuple[np.ndarray, float, float]:
    f = np.asarray(freq_hz)
    if np.iscomplexobj(f) or f.ndim != 1 or f.size < 2:
        raise CalibInputError("freq_hz: expected a 1-D array of at least 2 real abscissa values")
    f = f.astype(float)
    if not np.all(np.isfinite(f)):
        raise CalibInputError("freq_hz: expected finite values")
    inc = (f[-1] - f[0]) / (f.size - 1)
    if not inc > 0:
        raise CalibInputError("freq_hz: expected increasing values")
    dev = np.max(np.abs(f - (f[0] + inc * np.arange(f.size))))
    if dev > 1e-9 * max(abs(f[0]), abs(f[-1])) + 1e-12 * inc:
        raise CalibInputError(
            f"freq_hz: expected evenly spaced values (UFF 58 even abscissa); the spacing varies "
            f"by up to {dev:.3g} around {inc:.6g}"
        )
    return f, float(f[0]), float(inc)


# ---------------------------------------------------------------- writing


def _e(x: float, width: int, digits: int) -> str:
    return f"{x:{width}.{digits}E}"


def _axis_line(axis: UFF58Axis) -> str:
    return (
        f"{axis.data_type:10d}{axis.length_exp:5d}{axis.force_exp:5d}{axis.temperature_exp:5d}"
        f" {axis.label:<20s} {axis.units:<20s}"
    )


def _data_axis(name: str | None, units: str | None, label: str | None = None) -> UFF58Axis:
    if name is None:
        return UFF58Axis()
    return UFF58Axis(
        data_type=DATA_TYPES[name],
        length_exp=_LENGTH_EXP.get(name, 0),
        force_exp=_FORCE_EXP.get(name, 0),
        label=(label or name.capitalize())[:20],
        units=units if units is not None else _DEFAULT_UNITS.get(name, "NONE"),
    )


def _dataset(
    id_lines: Sequence[str],
    record6: str,
    ordinate_type: int,
    values: np.ndarray,
    x0: float,
    dx: float,
    axes: Sequence[UFF58Axis],
) -> list[str]:
    lines = [_DELIMITER, "    58", *id_lines, record6]
    lines.append(
        f"{ordinate_type:10d}{values.size:10d}{1:10d}{_e(x0, 13, 5)}{_e(dx, 13, 5)}{_e(0.0, 13, 5)}"
    )
    lines += [_axis_line(a) for a in axes]
    flat = np.column_stack([values.real, values.imag]).ravel() if ordinate_type == 6 else values
    cells = [_e(v, 20, 12) for v in flat.tolist()]
    lines += ["".join(cells[i : i + 4]) for i in range(0, len(cells), 4)]
    lines.append(_DELIMITER)
    return lines


def _atomic_write(path: _Path, text: str) -> None:
    """ASCII with ``\n`` line ends, atomically (:func:`calib.io.files.atomic_write_text`)."""
    atomic_write_text(path, text, encoding="ascii", newline="\n")


def write_uff58(
    path: _Path,
    freq_hz: np.ndarray,
    H: np.ndarray,
    *,
    node_ids: Sequence[int],
    directions: Sequence[int | str],
    ref_node: int,
    ref_direction: int | str,
    function_type: int | str = "FRF",
    abscissa: str = "frequency",
    ordinate: str = "acceleration/force",
    units: tuple[str | None, str | None] = (None, None),
    description: str | None = None,
    comment: str = "NONE",
    created: datetime | None = None,
) -> None:
    """Write FRFs (one reference, several responses) as ASCII UFF datasets 58.

    One dataset per output, in the layout of the module docstring: even
    abscissa, complex double precision (ordinate type 6; real double, type
    4, when ``H`` is real), values in 4E20.12 (13 significant digits,
    relative error at most 5e-13 per real or imaginary part on reading
    back), the exact abscissa minimum and increment in ID line 5. Load case
    0 (single point excitation), entity names ``NONE``, function ids 1 .. n.

    Parameters
    ----------
    path : str or path-like
        Output file, replaced atomically.
    freq_hz : array, shape (n_freq,)
        Evenly spaced, increasing abscissa values, at least 2 (frequencies
        [Hz], or times [s] with ``abscissa="time"``).
    H : array, shape (n_outputs, n_freq) or (n_freq,)
        Functions, finite (complex or real), in ``units``.
    node_ids : sequence of int, length n_outputs
        Response node of each output (0 .. 9999999999).
    directions : sequence of int or str, length n_outputs
        Response direction of each output: -6 .. 6 or ``"+X"``, ``"-Y"``,
        ``"RZ"``, ... (``"scalar"`` = 0).
    ref_node : int
        Reference (excitation) node.
    ref_direction : int or str
        Reference direction.
    function_type : int or str
        Code or name from :data:`FUNCTION_TYPES` (default ``"FRF"``, 4).
    abscissa : {"frequency", "time"}
        Abscissa data type (18 or 17; units label Hz or s).
    ordinate : str
        ``"<numerator>/<denominator>"`` or ``"<numerator>"`` with names from
        :data:`DATA_TYPES`, e.g. ``"acceleration/force"`` (12/13),
        ``"velocity/force"``, ``"displacement/force"``.
    units : tuple of 2 str or None
        Units labels of the numerator and denominator (at most 20 ASCII
        characters); None: SI (``m/s^2``, ``N``, ...).
    description : str, optional
        ID line 1 (80 ASCII characters at most); default, per output,
        ``"<function> <node>:<direction>/<ref_node>:<ref_direction>"``
        (``"FRF 3:+X/1:+Z"``).
    comment : str
        ID line 2.
    created : datetime, optional
        Time stamp of ID line 3 (``DD-MMM-YY HH:MM:SS``); default now.

    Raises
    ------
    CalibInputError (a ValueError)
        On a bad argument, before anything is written; OSError if the file
        cannot be written (the target is then left unchanged).
    """
    f, x0, dx = _even_grid(freq_hz)
    values = np.asarray(H)
    values = values[None, :] if values.ndim == 1 else values
    if values.ndim != 2 or values.shape[1] != f.size or values.shape[0] == 0:
        raise CalibInputError(
            f"H: expected shape (n_outputs, {f.size}) to match freq_hz, got {np.shape(H)}"
        )
    if not np.issubdtype(values.dtype, np.number) or values.dtype.kind == "m":
        raise CalibInputError("H: expected an array of numbers")
    is_complex = np.iscomplexobj(values)
    values = values.astype(complex if is_complex else float)
    if not np.all(np.isfinite(values)):
        raise CalibInputError("H: expected finite values (UFF has no NaN)")
    n_out = values.shape[0]
    nodes = list(node_ids) if not isinstance(node_ids, (str, bytes)) else None
    if nodes is None or len(nodes) != n_out:
        raise CalibInputError(f"node_ids: expected {n_out} node numbers, one per output")
    nodes = [_node(v, f"node_ids[{i}]") for i, v in enumerate(nodes)]
    dirs = list(directions) if not isinstance(directions, (str, bytes)) else None
    if dirs is None or len(dirs) != n_out:
        raise CalibInputError(f"directions: expected {n_out} directions, one per output")
    dirs = [_direction(v, f"directions[{i}]") for i, v in enumerate(dirs)]
    rnode = _node(ref_node, "ref_node")
    rdir = _direction(ref_direction, "ref_direction")
    ftype = _code(function_type, FUNCTION_TYPES, "function_type")
    if abscissa not in ("frequency", "time"):
        raise CalibInputError(f"abscissa: expected 'frequency' or 'time', got {abscissa!r}")
    num, den = _ordinate(ordinate)
    if not isinstance(units, (tuple, list)) or len(units) != 2:
        raise CalibInputError("units: expected a pair (numerator units, denominator units)")
    for i, u in enumerate(units):
        if u is not None:
            _check_text(u, f"units[{i}]", 20)
    if description is not None:
        _check_text(description, "description", 80)
    _check_text(comment, "comment", 80)
    when = datetime.now() if created is None else created
    if not isinstance(when, datetime):
        raise CalibInputError(f"created: expected a datetime, got {type(when).__name__}")
    # DD-MMM-YY HH:MM:SS with English month names whatever the locale
    stamp = f"{when.day:02d}-{_MONTHS[when.month - 1]}-{when:%y %H:%M:%S}"
    axes = (
        _data_axis(abscissa, None),
        _data_axis(num, units[0]),
        _data_axis(den, units[1]),
        UFF58Axis(),
    )
    fname = _FUNCTION_NAMES.get(ftype, f"type {ftype}")
    exact = f"calbench abscissa {x0!r} {dx!r}"
    lines: list[str] = []
    for i in range(n_out):
        label = description or f"{fname} {nodes[i]}:{_dir_text(dirs[i])}/{rnode}:{_dir_text(rdir)}"
        ids = (label.strip() or "NONE", comment.strip() or "NONE", stamp, "NONE", exact)
        record6 = (
            f"{ftype:5d}{i + 1:10d}{1:5d}{0:10d}"
            f" {'NONE':<10s}{nodes[i]:10d}{dirs[i]:4d}"
            f" {'NONE':<10s}{rnode:10d}{rdir:4d}"
        )
        lines += _dataset(ids, record6, 6 if is_complex else 4, values[i], x0, dx, axes)
    _atomic_write(path, "\n".join(lines) + "\n")


def _dir_text(d: int) -> str:
    if d == 0:
        return "S"
    return ("+" if d > 0 else "-") + _DIRECTION_NAMES[abs(d)]


# ---------------------------------------------------------------- reading


class _Reader:
    """Fixed-column fields of one file, with errors that name the file and line."""

    def __init__(self, path: str):
        self.path = path

    def fail(self, line: int, msg: str) -> CalibInputError:
        return CalibInputError(msg, path=self.path, line=line)

    def number(self, text: str, line: int, what: str, kind=float):
        t = text.strip().replace("D", "E").replace("d", "e")
        try:
            return int(t) if kind is int else float(t)
        except ValueError:
            raise self.fail(line, f"{what}: expected a number, got {text.strip()!r}") from None

    def fields(self, text: str, line: int, widths: Sequence[int], kinds: str, what: str):
        """Split by the standard's columns; for numeric-only records fall back to blanks."""
        out, pos = [], 0
        try:
            for w, k in zip(widths, kinds, strict=True):
                cell = text[pos : pos + w]
                pos += w
                if k == "s":
                    out.append(cell.strip())
                elif k == "x":
                    continue
                else:
                    out.append(self.number(cell, line, what, int if k == "i" else float))
            return out
        except CalibInputError:
            if "s" in kinds:
                raise
        tokens = text.split()
        nums = [k for k in kinds if k != "x"]
        if len(tokens) < len(nums):
            raise self.fail(line, f"{what}: expected {len(nums)} fields, got {len(tokens)}")
        return [
            self.number(t, line, what, int if k == "i" else float)
            for t, k in zip(tokens, nums, strict=False)
        ]


def _blocks(text: str, r: _Reader):
    """Yield (first line number, dataset number text, lines) of every dataset."""
    lines = text.splitlines()
    i, n = 0, len(lines)
    while i < n:
        if lines[i].strip() == "":
            i += 1
            continue
        if lines[i].strip() != "-1":
            raise r.fail(i + 1, f"expected the dataset delimiter '    -1', got {lines[i][:20]!r}")
        if i + 1 >= n:
            raise r.fail(i + 1, "dataset delimiter at the end of the file")
        j = i + 2
        while j < n and lines[j].strip() != "-1":
            j += 1
        if j >= n:
            raise r.fail(i + 1, "dataset not closed by '    -1'")
        yield i + 2, lines[i + 1], lines[i + 2 : j]
        i = j + 1


def _axis(r: _Reader, text: str, line: int, what: str) -> UFF58Axis:
    dt, le, fe, te, label, units = r.fields(
        text, line, (10, 5, 5, 5, 1, 20, 1, 20), "iiiixsxs", what
    )
    try:
        return UFF58Axis(dt, le, fe, te, label or "NONE", units or "NONE")
    except CalibInputError as exc:
        raise r.fail(line, f"{what}: {exc.message}") from None


def _values(r: _Reader, lines: list[str], first: int, ordinate_type: int, even: bool, n: int):
    per = (2 if ordinate_type in (5, 6) else 1) + (0 if even else 1)
    double = ordinate_type in (4, 6)
    if not double:
        widths = [13] * 6
    elif even:
        widths = [20] * 4
    elif ordinate_type == 4:
        widths = [13, 20, 13, 20]
    else:
        widths = [13, 20, 20]
    vals: list[float] = []
    for k, text in enumerate(lines):
        cells, pos = [], 0
        for w in widths:
            cell = text[pos : pos + w]
            pos += w
            if cell.strip():
                cells.append(cell)
        try:
            vals += [float(c.replace("D", "E").replace("d", "e")) for c in cells]
        except ValueError:
            vals += [r.number(t, first + k, "data value") for t in text.split()]
    if len(vals) != per * n:
        raise r.fail(first, f"data: expected {per * n} numbers for {n} values, got {len(vals)}")
    arr = np.array(vals, dtype=float).reshape(n, per)
    x = None if even else arr[:, 0]
    y = arr[:, -2] + 1j * arr[:, -1] if ordinate_type in (5, 6) else arr[:, -1]
    return x, y


def _exact_abscissa(id5: str, x0: float, dx: float) -> tuple[float, float]:
    """The exact minimum and increment of ID line 5 if they agree with record 7."""
    m = _EXACT.match(id5)
    if not m:
        return x0, dx
    try:
        e0, edx = float(m.group(1)), float(m.group(2))
    except ValueError:
        return x0, dx
    if _e(e0, 13, 5) == _e(x0, 13, 5) and _e(edx, 13, 5) == _e(dx, 13, 5):
        return e0, edx
    return x0, dx


def _record(r: _Reader, start: int, lines: list[str]) -> UFF58Record:
    """Parse records 1-12; ``start`` is the 1-based line number of record 1."""
    if len(lines) < 11:
        raise r.fail(start, f"dataset 58: expected records 1-11, got {len(lines)} lines")
    ids = tuple(line.rstrip() for line in lines[:5])
    rec6 = r.fields(
        lines[5], start + 5, (5, 10, 5, 10, 1, 10, 10, 4, 1, 10, 10, 4), "iiiixsiixsii", "record 6"
    )
    otype, n, spacing, x0, dx, zval = r.fields(
        lines[6], start + 6, (10, 10, 10, 13, 13, 13), "iiifff", "record 7"
    )
    if otype not in (2, 4, 5, 6):
        raise r.fail(start + 6, f"record 7: ordinate data type must be 2, 4, 5 or 6, got {otype}")
    if spacing not in (0, 1) or n < 0:
        raise r.fail(start + 6, f"record 7: bad number of values {n} or spacing {spacing}")
    axes = [_axis(r, lines[7 + k], start + 7 + k, f"record {8 + k}") for k in range(4)]
    even = spacing == 1
    xs, data = _values(r, lines[11:], start + 11, otype, even, n)
    if even:
        x0, dx = _exact_abscissa(ids[4], x0, dx)
        xs = x0 + dx * np.arange(n)
    return UFF58Record(ids, *rec6, otype, even, zval, *axes, xs, data)


def read_uff58_records(path: _Path) -> tuple[UFF58Record, ...]:
    """Every dataset 58 of an ASCII universal file, with all header fields.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    tuple of UFF58Record
        In file order; other datasets are skipped.

    Raises
    ------
    CalibInputError (a ValueError)
        Naming the file and line, on a malformed dataset 58 or a binary
        (58b) one, or if the file cannot be read.
    """
    p = str(path)
    try:
        text = Path(path).read_text(encoding="latin-1")
    except OSError as exc:
        raise CalibInputError(f"cannot read the file: {exc.strerror}", path=p) from exc
    r = _Reader(p)
    out = []
    for start, head, lines in _blocks(text, r):
        number = head[:6].strip()
        if head[6:7].lower() == "b" or number.lower().endswith("b"):
            if number.rstrip("bB") == "58":
                raise r.fail(start, "binary dataset 58b is not supported; export ASCII")
            continue
        if number == "58":
            out.append(_record(r, start + 1, lines))
    return tuple(out)


def read_uff58(path: _Path) -> UFF58FRF:
    """FRFs (one reference, several responses) from the datasets 58 of a file.

    The datasets must share the abscissa, the reference node and direction,
    the function type and the ordinate data types (as :func:`write_uff58`
    writes them); for other files use :func:`read_uff58_records`.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    UFF58FRF

    Raises
    ------
    CalibInputError (a ValueError)
        If there is no dataset 58, the datasets do not fit together, or the
        file is malformed.
    """
    records = read_uff58_records(path)
    p = str(path)
    if not records:
        raise CalibInputError("no dataset 58 in the file", path=p)
    first = records[0]
    for k, rec in enumerate(records[1:], start=2):
        same = (
            rec.x.shape == first.x.shape
            and np.array_equal(rec.x, first.x)
            and (rec.reference_node, rec.reference_direction)
            == (first.reference_node, first.reference_direction)
            and rec.function_type == first.function_type
            and rec.ordinate == first.ordinate
            and np.iscomplexobj(rec.data) == np.iscomplexobj(first.data)
        )
        if not same:
            raise CalibInputError(
                f"dataset 58 number {k} differs from the first in abscissa, reference, function "
                "type or ordinate; read it with read_uff58_records",
                path=p,
            )
    return UFF58FRF(
        freq_hz=first.x,
        H=np.array([rec.data for rec in records]),
        node_ids=np.array([rec.response_node for rec in records], dtype=int),
        directions=np.array([rec.response_direction for rec in records], dtype=int),
        ref_node=first.reference_node,
        ref_direction=first.reference_direction,
        function_type=first.function_type,
        ordinate=first.ordinate,
        units=(first.numerator_axis.units, first.denominator_axis.units),
        records=records,
    )
