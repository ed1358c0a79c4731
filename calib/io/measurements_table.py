"""Measurements as trackers, motion-capture systems and controllers export them.

One row per posture, instead of one row per calibration point:

- ``q_<joint name>``: the joint reading ``V`` of every joint, one column each
  (any order; what the controller reports: for an imported robot, whose
  transducers are nominal ``k = 1``, ``theta0 = 0``, the joint positions in
  the model's angle unit for revolute joints and length unit for prismatic
  ones);
- ``<site>.x, <site>.y, <site>.z``: the position of each marker measured in
  that posture, any number of sites per row (empty cells: not seen);
- a 6-D pose of a site's frame: the position columns plus either
  ``<site>.roll, <site>.pitch, <site>.yaw`` (the URDF/ROS convention
  ``R = Rz(yaw) Ry(pitch) Rx(roll)``, i.e. calib's ZYX Euler angles
  ``phi1 = yaw, phi2 = pitch, phi3 = roll``, in the model's angle unit) or a
  unit quaternion ``<site>.qw, <site>.qx, <site>.qy, <site>.qz``;
- optionally ``posture`` (a label; default the row number, 1 first);
- optionally the declared load of the posture, ``gx gy gz``, ``fx fy fz``,
  ``fpx fpy fpz`` (:mod:`calib.io.load_columns`, docs/compliance.md).

When the model has a single site, its prefix may be left out (``x, y, z,
qw, qx, qy, qz``). Positions are in the model's length unit. The result is
the same :class:`~calib.static.measurements.MeasurementSet` the per-site CSV
gives: one calibration point per measured site and posture, in row order
and, within a row, in the model's site order. Bad input raises
:class:`~calib.errors.CalibInputError` naming the file, the line and the
column.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from functools import partial

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel
from calib.kinematics.transforms import (
    euler_zyx_from_matrix,
    matrix_from_euler_zyx,
)
from calib.static.measurements import MeasurementSet
from calib.units import format_value

from .atomic import atomic_write_text
from .load_columns import LOAD_COLUMNS, load_cells, read_load_columns
from .measurements_csv import _csv_rows, _number
from .measurements_write import _csv_cell
from .text import read_text

__all__ = [
    "QUATERNION_TOLERANCE",
    "is_table_header",
    "joint_names",
    "measurement_table_to_csv",
    "read_measurement_table",
    "table_from_rows",
    "write_measurement_table",
]

_Path = str | os.PathLike
_POS = ("x", "y", "z")
_RPY = ("roll", "pitch", "yaw")
_QUAT = ("qw", "qx", "qy", "qz")
#: a quaternion whose norm is further than this from 1 is rejected (it is then normalized)
QUATERNION_TOLERANCE = 1e-3


def joint_names(model: RobotModel) -> tuple[str, ...]:
    """The joint names the ``q_<joint>`` columns use.

    Parameters
    ----------
    model : RobotModel
        The robot.

    Returns
    -------
    tuple of str, length n
        The model's joint names when it has them (an imported robot keeps its
        URDF/MJCF names), else ``joint1 .. jointn`` (the MJCF writer's names).
    """
    if model.chain is not None:
        return model.chain.joints
    return tuple(f"joint{j}" for j in range(1, model.n_joints + 1))


def is_table_header(header: list[str]) -> bool:
    """Whether a CSV header is the one-row-per-posture table (not the per-site CSV).

    Parameters
    ----------
    header : list of str
        Stripped header cells.

    Returns
    -------
    bool
        True when there is no ``site`` column and some column starts with ``q_``.
    """
    return "site" not in header and any(c.startswith("q_") for c in header)


def _layout(header: list[str], model: RobotModel, err: Callable) -> tuple[dict, dict]:
    """``(joint column index by joint, {site: {quantity: column index}})`` of a header."""
    cols: dict[str, int] = {}
    for i, name in enumerate(header):
        if name in cols:
            raise err(f"column {name!r} appears twice (columns {cols[name] + 1} and {i + 1})")
        cols[name] = i
    jn = joint_names(model)
    qcols = [c for c in header if c.startswith("q_")]
    unknown_q = [c for c in qcols if c[2:] not in jn]
    missing_q = [f"q_{j}" for j in jn if f"q_{j}" not in cols]
    if unknown_q or missing_q:
        what = []
        if missing_q:
            what.append(f"missing {', '.join(missing_q)}")
        if unknown_q:
            what.append(f"unknown {', '.join(unknown_q)}")
        raise err(
            f"joint columns: {'; '.join(what)}; the model's joints are "
            f"{', '.join(jn)}, one column q_<joint> each"
        )
    site_names = [s.name for s in model.sites]
    single = site_names[0] if len(site_names) == 1 else None
    quantities = (*_POS, *_RPY, *_QUAT)
    sites: dict[str, dict[str, int]] = {}
    loads = {c for names in LOAD_COLUMNS.values() for c in names}
    for c in header:
        if c == "posture" or c.startswith("q_") or c in loads:
            continue
        site, dot, qty = c.rpartition(".")
        if not dot and single is not None and c in quantities:
            site, qty = single, c
        if site not in site_names or qty not in quantities:
            raise err(
                f"unknown column {c!r}; expected posture, q_<joint> and <site>.<x|y|z> "
                f"(a pose adds .roll .pitch .yaw or .qw .qx .qy .qz) with sites "
                f"{', '.join(site_names) or 'none'}"
            )
        group = sites.setdefault(site, {})
        if qty in group:
            raise err(f"site {site!r}: two columns give {qty}")
        group[qty] = cols[c]
    if not sites:
        raise err("no measured site: expected columns <site>.x, <site>.y, <site>.z")
    for site, group in sites.items():
        for names in (_POS, _RPY, _QUAT):
            have = [q for q in names if q in group]
            if 0 < len(have) < len(names):
                lack = [f"{site}.{q}" for q in names if q not in group]
                raise err(
                    f"site {site!r}: columns {', '.join(lack)} missing ({', '.join(have)} given)"
                )
        if _RPY[0] in group and _QUAT[0] in group:
            raise err(f"site {site!r}: give roll-pitch-yaw or a quaternion, not both")
    return {j: cols[f"q_{j}"] for j in jn}, sites


def _cells(cells: list[str], idx: tuple[int, ...]) -> list[str] | None:
    texts = [cells[i] for i in idx]
    return texts if any(texts) else None


def _attitude(cells, group, site, model, err) -> np.ndarray:
    """ZYX Euler angles [rad] of the site's frame from rpy or a quaternion, NaN if absent."""
    if _RPY[0] in group:
        t = _cells(cells, tuple(group[q] for q in _RPY))
        if t is None:
            return np.full(3, np.nan)
        rpy = [
            _number(x, f"{site}.{q}", model.angle_factor, err) for x, q in zip(t, _RPY, strict=True)
        ]
        return np.array([rpy[2], rpy[1], rpy[0]])
    if _QUAT[0] in group:
        t = _cells(cells, tuple(group[q] for q in _QUAT))
        if t is None:
            return np.full(3, np.nan)
        q = np.array([_number(x, f"{site}.{c}", 1.0, err) for x, c in zip(t, _QUAT, strict=True)])
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            raise err(
                f"site {site!r}: quaternion (qw, qx, qy, qz) has norm {norm:.6g}; "
                f"expected a unit quaternion (within {QUATERNION_TOLERANCE:g})"
            )
        return euler_zyx_from_matrix(_quat_matrix(q / norm))
    return np.full(3, np.nan)


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion ``(w, x, y, z)`` (Hamilton convention)."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def table_from_rows(
    rows: list[tuple[int, list[str]]], model: RobotModel, src: str
) -> MeasurementSet:
    """The measurement set of already split CSV rows (header first).

    Parameters
    ----------
    rows : list of (int, list of str)
        Physical line number and stripped cells of every non-comment line.
    model : RobotModel
        Gives the joint names, the site names and the units.
    src : str
        File name for messages.

    Returns
    -------
    MeasurementSet
        As :func:`read_measurement_table`.
    """
    hline, header = rows[0]
    qcol, sites = _layout(header, model, partial(CalibInputError, path=src, line=hline))
    if len(rows) == 1:
        raise CalibInputError("no data rows after the header", path=src, line=hline)
    order = [s.name for s in model.sites if s.name in sites]
    post, site, V, pos, att, lines = [], [], [], [], [], []
    seen: dict[str, int] = {}
    for r, (no, cells) in enumerate(rows[1:], 1):
        err = partial(CalibInputError, path=src, line=no)
        if len(cells) != len(header):
            raise err(
                f"expected {len(header)} cells as in the header (line {hline}), got {len(cells)}"
            )
        label = cells[header.index("posture")] if "posture" in header else str(r)
        if not label:
            raise err("column 'posture': expected a posture label, got an empty cell")
        if label in seen:
            raise err(f"posture {label!r} already appears at line {seen[label]}")
        seen[label] = no
        v = np.array([_number(cells[i], f"q_{j}", 1.0, err) for j, i in qcol.items()])
        n_points = 0
        for name in order:
            group = sites[name]
            t = _cells(cells, tuple(group[q] for q in _POS))
            if t is not None and not all(t):
                raise err(
                    f"site {name!r}: position partly empty; fill {name}.x, {name}.y, {name}.z "
                    "or leave all three empty (not seen)"
                )
            p = (
                np.full(3, np.nan)
                if t is None
                else np.array(
                    [
                        _number(x, f"{name}.{q}", model.length_factor, err)
                        for x, q in zip(t, _POS, strict=True)
                    ]
                )
            )
            a = _attitude(cells, group, name, model, err)
            if np.isnan(p).all() and np.isnan(a).all():
                continue
            post.append(label)
            site.append(name)
            V.append(v)
            pos.append(p)
            att.append(a)
            lines.append(no)
            n_points += 1
        if n_points == 0:
            raise err("no site measured in this posture (every marker cell is empty)")
    cols = {c: i for i, c in enumerate(header)}
    row_of = {no: r for r, (no, _cells) in enumerate(rows[1:])}
    point_row = [row_of[no] for no in lines]
    loads = {  # the declared load of each row, on each of its points (docs/compliance.md)
        field: values[point_row]
        for field, values in read_load_columns(rows[1:], cols, hline, model, src, _number).items()
    }
    return MeasurementSet(
        tuple(post),
        tuple(site),
        np.array(V),
        np.array(pos),
        np.array(att),
        np.ones(len(post)),
        src,
        np.array(lines),
        **loads,
    )


def read_measurement_table(path: _Path, model: RobotModel) -> MeasurementSet:
    """Read a one-row-per-posture measurement table (module docstring).

    Parameters
    ----------
    path : str or path-like
        CSV with ``q_<joint>`` columns, ``<site>.x .y .z`` per marker and
        optionally a pose (``.roll .pitch .yaw`` or ``.qw .qx .qy .qz``) and
        ``posture``; lines starting with ``#`` are comments.
    model : RobotModel
        Gives the joint and site names and the units.

    Returns
    -------
    MeasurementSet
        N calibration points: readings (N, n), positions (N, 3) [m], ZYX
        Euler attitudes (N, 3) [rad] (NaN where not measured), unit weights,
        ``lines`` the row each point came from.

    Raises
    ------
    CalibInputError
        For a bad header, cell or quaternion, naming file, line and column.
    """
    src = str(path)
    rows = _csv_rows(read_text(path), src)
    if not rows:
        raise CalibInputError(
            "the file is empty; expected a header with q_<joint> columns", path=src
        )
    return table_from_rows(rows, model, src)


def measurement_table_to_csv(data: MeasurementSet, model: RobotModel, attitude: str = "rpy") -> str:
    """The measurements as a one-row-per-posture table in the model's units.

    Parameters
    ----------
    data : MeasurementSet
        N points, SI values; points of one posture become one row.
    model : RobotModel
        Gives the joint and site names and the units.
    attitude : {"rpy", "quaternion"}
        How measured attitudes are written.

    Returns
    -------
    str
        Header ``posture, q_<joint>..., <site>.x, .y, .z`` (plus the attitude
        columns of sites with a measured attitude and the load columns the
        data declare, :mod:`calib.io.load_columns`), one row per posture in
        order of appearance; numbers read back bit-identically.
    """
    if attitude not in ("rpy", "quaternion"):
        raise ValueError(f"attitude: 'rpy' or 'quaternion', got {attitude!r}")
    labels, index, readings = data.postures()
    present = set(data.site)
    with_att = {data.site[i] for i in np.flatnonzero(data.has_attitude)}
    names = [s.name for s in model.sites if s.name in present]
    att_cols = _RPY if attitude == "rpy" else _QUAT
    header = ["posture", *(f"q_{j}" for j in joint_names(model))]
    for s in names:
        header += [f"{s}.{q}" for q in _POS]
        header += [f"{s}.{q}" for q in att_cols] if s in with_att else []
    lf, af = model.length_factor, model.angle_factor
    load_header, load_rows = load_cells(data, model, format_value)
    out = [",".join(_csv_cell(h) for h in [*header, *load_header])]
    first = np.unique(index, return_index=True)[1]
    for q, label in enumerate(labels):
        cells = [_csv_cell(label), *(format_value(v) for v in readings[q])]
        points = {data.site[i]: i for i in np.flatnonzero(index == q)}
        for s in names:
            i = points.get(s)
            has_p = i is not None and data.has_position[i]
            cells += [format_value(v, lf) for v in data.position[i]] if has_p else ["", "", ""]
            if s in with_att:
                if i is None or not data.has_attitude[i]:
                    cells += [""] * len(att_cols)
                elif attitude == "rpy":
                    yaw, pitch, roll = data.attitude[i]
                    cells += [format_value(v, af) for v in (roll, pitch, yaw)]
                else:
                    cells += [
                        format_value(v)
                        for v in _matrix_quat(matrix_from_euler_zyx(data.attitude[i]))
                    ]
        out.append(",".join(cells + load_rows[first[q]]))
    return "\n".join(out) + "\n"


def _matrix_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix."""
    K = (
        np.array(
            [
                [
                    R[0, 0] - R[1, 1] - R[2, 2],
                    R[1, 0] + R[0, 1],
                    R[2, 0] + R[0, 2],
                    R[2, 1] - R[1, 2],
                ],
                [
                    R[1, 0] + R[0, 1],
                    R[1, 1] - R[0, 0] - R[2, 2],
                    R[2, 1] + R[1, 2],
                    R[0, 2] - R[2, 0],
                ],
                [
                    R[2, 0] + R[0, 2],
                    R[2, 1] + R[1, 2],
                    R[2, 2] - R[0, 0] - R[1, 1],
                    R[1, 0] - R[0, 1],
                ],
                [
                    R[2, 1] - R[1, 2],
                    R[0, 2] - R[2, 0],
                    R[1, 0] - R[0, 1],
                    R[0, 0] + R[1, 1] + R[2, 2],
                ],
            ]
        )
        / 3.0
    )
    _, v = np.linalg.eigh(K)
    x, y, z, qw = v[:, -1]
    q = np.array([qw, x, y, z])
    return q if qw >= 0 else -q


def write_measurement_table(
    data: MeasurementSet, model: RobotModel, path: _Path, attitude: str = "rpy"
) -> None:
    """Write :func:`measurement_table_to_csv` of ``data`` to ``path`` atomically.

    Parameters
    ----------
    data : MeasurementSet
        N points, SI values.
    model : RobotModel
        Gives the names and the units.
    path : str or path-like
        The CSV file (replaced whole, or left as it was on failure).
    attitude : {"rpy", "quaternion"}
        As for :func:`measurement_table_to_csv`.
    """
    atomic_write_text(path, measurement_table_to_csv(data, model, attitude))
