"""UFF dataset 58: write FRFs (one reference, several responses) as ASCII.

One dataset per output, complex (or real) double precision, even abscissa,
the exact abscissa in ID line 5; the layout is described in
:mod:`calib.frf.uff58`. Writes are atomic.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime

import numpy as np

from calib.errors import CalibInputError
from calib.validation import integer_in

from .uff58_format import (
    DATA_TYPES,
    DELIMITER,
    DIRECTION_NAMES,
    DIRECTIONS,
    FUNCTION_NAMES,
    FUNCTION_TYPES,
    PathLike,
    UFF58Axis,
    check_text,
    e_format,
)
from .uff_geometry import UFFGeometry

__all__ = ["write_uff58"]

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
_MONTHS = ("JAN", "FEB", "MAR", "APR", "MAY", "JUN", "JUL", "AUG", "SEP", "OCT", "NOV", "DEC")


def _direction(value, name: str) -> int:
    if isinstance(value, str):
        key = value.strip().upper()
        sign = -1 if key.startswith("-") or key.endswith("-") else 1
        key = key.strip("+-")
        if key == "SCALAR":
            return 0
        if key in DIRECTIONS:
            return sign * DIRECTIONS[key]
        raise CalibInputError(
            f"{name}: expected -6 .. 6 or one of +X, -X, Y, Z, RX, RY, RZ, scalar; got {value!r}"
        )
    if isinstance(value, np.integer):
        value = int(value)
    return integer_in(value, name, -6, 6)


def _node(value, name: str) -> int:
    if isinstance(value, np.integer):
        value = int(value)
    return integer_in(value, name, 0, 10**10 - 1)


def _code(value, table: dict, name: str) -> int:
    if isinstance(value, str):
        if value not in table:
            raise CalibInputError(
                f"{name}: expected a code or one of {', '.join(sorted(table))}; got {value!r}"
            )
        return table[value]
    return integer_in(value, name, 0, 10**4 - 1)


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
    lines = [DELIMITER, "    58", *id_lines, record6]
    lines.append(
        f"{ordinate_type:10d}{values.size:10d}{1:10d}"
        f"{e_format(x0, 13, 5)}{e_format(dx, 13, 5)}{e_format(0.0, 13, 5)}"
    )
    lines += [_axis_line(a) for a in axes]
    flat = np.column_stack([values.real, values.imag]).ravel() if ordinate_type == 6 else values
    cells = [e_format(v, 20, 12) for v in flat.tolist()]
    lines += ["".join(cells[i : i + 4]) for i in range(0, len(cells), 4)]
    lines.append(DELIMITER)
    return lines


def _atomic_write(path: PathLike, text: str) -> None:
    """ASCII with ``\n`` line ends, atomically (:func:`calib.io.atomic_write_text`)."""
    from calib.io import atomic_write_text  # the one atomic writer; not needed for reading

    atomic_write_text(path, text, encoding="ascii", newline="\n")


def write_uff58(
    path: PathLike,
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
    coherence: np.ndarray | None = None,
    geometry: UFFGeometry | None = None,
    estimator: str | None = None,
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
    coherence : array, shape (n_outputs, n_freq), optional
        Ordinary coherence of each FRF, in [0, 1]: written after the FRFs as
        datasets 58 of their own (function type 6, coherence; real double;
        ordinate data type unknown), same nodes and reference.
    geometry : UFFGeometry, optional
        Nodes and displacement frames: datasets 2420 and 2411 written first
        (every response node and the reference node must be in it), so that
        a direction ``+X`` means the node's own x axis.
    estimator : str, optional
        FRF estimator (``"H1"``, ``"H2"``, ``"Hv"``, ``"robust"``, ...),
        recorded in ID line 4 of every dataset as ``estimator <name>``.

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
    dir_codes = [_direction(v, f"directions[{i}]") for i, v in enumerate(dirs)]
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
            check_text(u, f"units[{i}]", 20)
    if description is not None:
        check_text(description, "description", 80)
    check_text(comment, "comment", 80)
    coh = None
    if coherence is not None:
        coh = np.asarray(coherence)
        if np.iscomplexobj(coh) or coh.shape != values.shape:
            raise CalibInputError(
                f"coherence: expected real values of shape {values.shape} like H, got {coh.shape}"
            )
        coh = coh.astype(float)
        if not np.all(np.isfinite(coh)) or np.any(coh < 0) or np.any(coh > 1 + 1e-12):
            raise CalibInputError("coherence: expected finite values in [0, 1]")
    if geometry is not None:
        if not isinstance(geometry, UFFGeometry):
            raise CalibInputError(f"geometry: expected a UFFGeometry, got {type(geometry)}")
        for node in {*nodes, rnode}:
            geometry.cs_label(node)  # raises naming the missing node
    id4 = "NONE"
    if estimator is not None:
        id4 = check_text(f"estimator {estimator}", "estimator", 80)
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
    fname = FUNCTION_NAMES.get(ftype, f"type {ftype}")
    exact = f"calbench abscissa {x0!r} {dx!r}"
    lines: list[str] = [] if geometry is None else geometry.uff_lines()
    for i in range(n_out):
        label = (
            description or f"{fname} {nodes[i]}:{_dir_text(dir_codes[i])}/{rnode}:{_dir_text(rdir)}"
        )
        ids = (label.strip() or "NONE", comment.strip() or "NONE", stamp, id4, exact)
        record6 = (
            f"{ftype:5d}{i + 1:10d}{1:5d}{0:10d}"
            f" {'NONE':<10s}{nodes[i]:10d}{dir_codes[i]:4d}"
            f" {'NONE':<10s}{rnode:10d}{rdir:4d}"
        )
        lines += _dataset(ids, record6, 6 if is_complex else 4, values[i], x0, dx, axes)
    if coh is not None:
        coh_axes = (axes[0], _data_axis("unknown", "NONE", "Coherence"), UFF58Axis(), UFF58Axis())
        ctype = FUNCTION_TYPES["coherence"]
        for i in range(n_out):
            label = f"Coherence {nodes[i]}:{_dir_text(dir_codes[i])}/{rnode}:{_dir_text(rdir)}"
            ids = (label, comment.strip() or "NONE", stamp, id4, exact)
            record6 = (
                f"{ctype:5d}{n_out + i + 1:10d}{1:5d}{0:10d}"
                f" {'NONE':<10s}{nodes[i]:10d}{dir_codes[i]:4d}"
                f" {'NONE':<10s}{rnode:10d}{rdir:4d}"
            )
            lines += _dataset(ids, record6, 4, coh[i], x0, dx, coh_axes)
    _atomic_write(path, "\n".join(lines) + "\n")


def _dir_text(d: int) -> str:
    if d == 0:
        return "S"
    return ("+" if d > 0 else "-") + DIRECTION_NAMES[abs(d)]
