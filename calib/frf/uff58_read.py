"""UFF dataset 58: read the datasets 58 of an ASCII universal file.

Every dataset 58 is read (other datasets are skipped; binary 58b is
refused), in any of the 8 data cases of :mod:`calib.frf.uff58`, from the
fixed columns of the standard (``D`` exponents allowed), falling back to
blank-separated numbers.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from calib.errors import CalibInputError

from .uff58_format import (
    EXACT_ABSCISSA,
    FUNCTION_TYPES,
    UFF58FRF,
    PathLike,
    UFF58Axis,
    UFF58Record,
    e_format,
)

__all__ = ["read_uff58", "read_uff58_records"]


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
        number = lines[i + 1][:6].strip()
        if number.upper() == "58B" or (number == "58" and lines[i + 1][6:7] in ("b", "B")):
            # before looking for the closing delimiter, which binary data need not contain
            raise r.fail(i + 2, "binary dataset 58b is not supported; export ASCII")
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
    m = EXACT_ABSCISSA.match(id5)
    if not m:
        return x0, dx
    try:
        e0, edx = float(m.group(1)), float(m.group(2))
    except ValueError:
        return x0, dx
    if e_format(e0, 13, 5) == e_format(x0, 13, 5) and e_format(edx, 13, 5) == e_format(dx, 13, 5):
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
    ftype, fid, version, load_case, r_ent, r_node, r_dir, q_ent, q_node, q_dir = rec6
    return UFF58Record(
        ids,
        ftype,
        fid,
        version,
        load_case,
        r_ent,
        r_node,
        r_dir,
        q_ent,
        q_node,
        q_dir,
        otype,
        even,
        zval,
        axes[0],
        axes[1],
        axes[2],
        axes[3],
        xs,
        data,
    )


def read_uff58_records(path: PathLike) -> tuple[UFF58Record, ...]:
    """Every dataset 58 of an ASCII universal file, with all header fields.

    Parameters
    ----------
    path : str or path-like
        The UFF file (ASCII).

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


def read_uff58(path: PathLike) -> UFF58FRF:
    """FRFs (one reference, several responses) from the datasets 58 of a file.

    The datasets must share the abscissa, the reference node and direction,
    the function type and the ordinate data types (as :func:`write_uff58`
    writes them); for other files use :func:`read_uff58_records`.

    Parameters
    ----------
    path : str or path-like
        The UFF file (ASCII).

    Returns
    -------
    UFF58FRF

    Raises
    ------
    CalibInputError (a ValueError)
        If there is no dataset 58, the datasets do not fit together, or the
        file is malformed.
    """
    every = read_uff58_records(path)
    p = str(path)
    coh = tuple(rec for rec in every if rec.function_type == FUNCTION_TYPES["coherence"])
    records = tuple(rec for rec in every if rec.function_type != FUNCTION_TYPES["coherence"])
    if not records:
        raise CalibInputError("no dataset 58 of an FRF in the file", path=p)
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
    coherence = None
    if coh:
        keys = [(rec.response_node, rec.response_direction) for rec in records]
        by_key = {(c.response_node, c.response_direction): c for c in coh}
        if len(coh) != len(records) or set(by_key) != set(keys):
            raise CalibInputError(
                "coherence datasets: expected one per FRF dataset, same nodes and directions",
                path=p,
            )
        if any(not np.array_equal(c.x, first.x) for c in coh):
            raise CalibInputError("coherence datasets: abscissa differs from the FRFs'", path=p)
        coh = tuple(by_key[k] for k in keys)
        coherence = np.array([np.real(c.data) for c in coh])
    tag = first.id_lines[3].strip()
    estimator = tag.split(None, 1)[1] if tag.startswith("estimator ") else None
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
        coherence=coherence,
        coherence_records=coh,
        estimator=estimator,
    )
