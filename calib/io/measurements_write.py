"""Writing measurements to the per-point CSV file that :func:`calib.io.read_measurements` reads.

One row per measured point (posture, site, joint readings ``V1..Vn``, position,
attitude, weight and the declared loads), in the units of the model's
``[units]``; :mod:`calib.io.measurements_csv` holds the reader and the column
names both share.
"""

from __future__ import annotations

import os

import numpy as np

from calib.kinematics.model import RobotModel
from calib.static.measurements import MeasurementSet
from calib.units import format_value

from .atomic import atomic_write_text
from .load_columns import load_cells
from .measurements_csv import _ATT, _POS, _v_names

__all__ = ["measurements_to_csv", "write_measurements"]

_Path = str | os.PathLike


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
        N points, SI values.
    model : RobotModel
        Gives the units and the joint count.
    float_format : str, optional
        ``%``-format for every number (e.g. ``"%.6f"``) for human-sized files;
        by default numbers read back bit-identically.

    Returns
    -------
    str
        Header ``posture,site,V1..Vn,x,y,z`` plus ``phi1..3`` if any attitude
        is present, ``weight`` if any weight differs from 1 and the load
        columns the data declare (:mod:`calib.io.load_columns`); one row per
        point in the order of ``data``, empty cells for absent values.
    """
    n = model.n_joints
    if data.readings.shape[1] != n:
        raise ValueError(f"data has {data.readings.shape[1]} readings per point, model {n} joints")
    if float_format is None:
        fmt = format_value
    else:
        try:
            float_format % 1.0
        except (TypeError, ValueError):
            raise ValueError(f"float_format: expected e.g. '%.6f', got {float_format!r}") from None

        def fmt(x: float, factor: float = 1.0) -> str:
            return float_format % (x / factor)

    with_att, with_w = bool(data.has_attitude.any()), bool(np.any(data.weight != 1.0))
    header = ["posture", "site", *_v_names(n), *_POS, *(_ATT if with_att else ())]
    load_header, load_rows = load_cells(data, model, fmt)
    lines = [",".join([*header, *(["weight"] if with_w else []), *load_header])]
    has_pos, has_att = data.has_position, data.has_attitude
    attitude, weight = np.asarray(data.attitude), np.asarray(data.weight)  # set by __post_init__
    lf, af = model.length_factor, model.angle_factor
    for i in range(len(data)):
        cells = [_csv_cell(data.posture[i]), _csv_cell(data.site[i])]
        cells += [fmt(v) for v in data.readings[i]]
        cells += [fmt(v, lf) if has_pos[i] else "" for v in data.position[i]]
        if with_att:
            cells += [fmt(v, af) if has_att[i] else "" for v in attitude[i]]
        if with_w:
            cells.append(fmt(weight[i]))
        lines.append(",".join(cells + load_rows[i]))
    return "\n".join(lines) + "\n"


def write_measurements(
    data: MeasurementSet, model: RobotModel, path: _Path, float_format: str | None = None
) -> None:
    """Write :func:`measurements_to_csv` of ``data`` to ``path`` atomically.

    Parameters
    ----------
    data : MeasurementSet
        N points, SI values.
    model : RobotModel
        Gives the units and the joint count.
    path : str or path-like
        The CSV file (replaced whole, or left as it was on failure).
    float_format : str, optional
        As for :func:`measurements_to_csv`.
    """
    atomic_write_text(path, measurements_to_csv(data, model, float_format))
