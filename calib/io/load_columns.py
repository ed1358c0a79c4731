"""The optional load columns of the measurement CSV (docs/compliance.md).

Three groups of three columns, each group all present or all absent, every
cell filled, the same on every row of a posture:

- ``gx, gy, gz``: gravitational acceleration in the world frame [m/s^2];
- ``fx, fy, fz``: external force on the end effector, world frame [N];
- ``fpx, fpy, fpz``: where it acts, in the end-effector frame (slot ``n + 1``),
  in the model's length unit (default its origin).

They fill :attr:`MeasurementSet.gravity`, ``force`` and ``force_point``, the
static load of each posture that a model's compliance terms respond to. The
per-point CSV (:mod:`calib.io.measurements_csv`) and the one-row-per-posture
table (:mod:`calib.io.measurements_table`) both carry them.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel
from calib.static.measurements import MeasurementSet

__all__ = ["LOAD_COLUMNS", "load_cells", "read_load_columns"]

#: field of MeasurementSet -> its three columns
LOAD_COLUMNS = {
    "gravity": ("gx", "gy", "gz"),
    "force": ("fx", "fy", "fz"),
    "force_point": ("fpx", "fpy", "fpz"),
}
#: largest plausible value of each group [SI]: 100 g, 1 MN, 100 m
_BOUND = {"gravity": 981.0, "force": 1e6, "force_point": 100.0}


def _factor(field: str, model: RobotModel) -> float:
    return model.length_factor if field == "force_point" else 1.0


def read_load_columns(
    rows: list[tuple[int, list[str]]],
    cols: dict[str, int],
    header_line: int,
    model: RobotModel,
    src: str,
    number: Callable,
) -> dict[str, np.ndarray]:
    """The declared load of every data row, checked cell by cell and posture by posture.

    Parameters
    ----------
    rows : list of (int, list of str)
        The data rows (after the header) with their line numbers.
    cols : dict
        Column index by name.
    header_line : int
        Line of the header (for a group given in part).
    model : RobotModel
        Gives the length unit.
    src : str
        File name for messages.
    number : callable
        ``number(text, column, factor, err) -> float`` (the reader's exact conversion).

    Returns
    -------
    dict of str to array, shape (N, 3)
        The MeasurementSet fields present (``gravity``, ``force``, ``force_point``) in SI.

    Raises
    ------
    CalibInputError
        For a group given in part, an empty or non-numeric cell, an absurd
        value, or a posture whose rows disagree, naming the file and line.
    """
    out: dict[str, np.ndarray] = {}
    for field, names in LOAD_COLUMNS.items():
        present = [c for c in names if c in cols]
        if not present:
            continue
        if len(present) < 3:
            raise CalibInputError(
                f"columns {', '.join(names)} go together; found only {', '.join(present)}",
                path=src,
                line=header_line,
            )
        f = _factor(field, model)
        values = np.empty((len(rows), 3))
        first: dict[str, tuple[int, np.ndarray]] = {}
        for i, (no, cells) in enumerate(rows):
            err = partial(CalibInputError, path=src, line=no)
            values[i] = [number(cells[cols[c]], c, f, err) for c in names]
            if np.any(np.abs(values[i]) > _BOUND[field]):
                raise err(
                    f"columns {', '.join(names)}: beyond {_BOUND[field]:g} (SI): not plausible"
                )
            # a table (one row per posture) may label its rows by number only
            posture = cells[cols["posture"]] if "posture" in cols else str(i + 1)
            line0, v0 = first.setdefault(posture, (no, values[i]))
            if not np.array_equal(values[i], v0):
                raise err(
                    f"posture {posture!r}: {', '.join(names)} differ from line {line0}; "
                    "all rows of a posture carry the same load"
                )
        out[field] = values
    return out


def load_cells(data: MeasurementSet, model: RobotModel, fmt: Callable) -> tuple[list, list]:
    """Header names and per-row cells of the load columns ``data`` declares.

    Parameters
    ----------
    data : MeasurementSet
        The points.
    model : RobotModel
        Gives the length unit.
    fmt : callable
        ``fmt(value, factor) -> str``, the writer's number format.

    Returns
    -------
    header : list of str
    cells : list of list of str, one per point
    """
    header: list[str] = []
    cells: list[list[str]] = [[] for _ in range(len(data))]
    for field, names in LOAD_COLUMNS.items():
        value = getattr(data, field)
        if value is None:
            continue
        header += list(names)
        f = _factor(field, model)
        for i, row in enumerate(value):
            cells[i] += [fmt(v, f) for v in row]
    return header, cells
