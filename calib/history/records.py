"""What the history store holds, and the checks on what it is given.

The records a caller hands to or gets from :class:`calib.history.store.HistoryStore`
(:class:`RobotInfo`, :class:`ParameterSpectrum`, :class:`Estimate`,
:class:`SessionInfo`) and the validation of a session's parts before they are
written: times, JSON, the robot's identity against the stored one, and the
``calbench-result/1`` record against the robot.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel

from .robot_diff import robot_diffs

__all__ = [
    "RESULT_FORMAT",
    "Estimate",
    "ParameterSpectrum",
    "RobotInfo",
    "SessionInfo",
    "StaticParts",
]

#: The format of the static result records the store accepts.
RESULT_FORMAT = "calbench-result/1"


@dataclass(frozen=True)
class RobotInfo:
    """What identifies a robot in the store.

    Attributes
    ----------
    name : str
        Unique name in the store (the model's ``name``).
    joints : str
        ``R`` or ``P`` per joint.
    length_unit, angle_unit : str
        Units of the model file, in which estimates are stored.
    parameter_names : tuple of str
        All model parameters, in model order.
    parameter_units : tuple of str
        Unit of each parameter (``RobotModel.unit_labels``).
    """

    name: str
    joints: str
    length_unit: str
    angle_unit: str
    parameter_names: tuple[str, ...]
    parameter_units: tuple[str, ...]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise CalibInputError("robot name: expected a non-empty string")
        if not self.joints or set(self.joints) - {"R", "P"}:
            raise CalibInputError(f"robot joints: expected letters R and P, got {self.joints!r}")
        object.__setattr__(self, "parameter_names", tuple(self.parameter_names))
        object.__setattr__(self, "parameter_units", tuple(self.parameter_units))
        if len(set(self.parameter_names)) != len(self.parameter_names):
            raise CalibInputError(f"robot {self.name!r}: parameter names are not unique")
        if len(self.parameter_units) != len(self.parameter_names):
            raise CalibInputError(f"robot {self.name!r}: expected one unit per parameter")

    @classmethod
    def from_model(cls, model: RobotModel) -> RobotInfo:
        """The identity of a :class:`~calib.kinematics.model.RobotModel`.

        Parameters
        ----------
        model : RobotModel
            The robot.

        Returns
        -------
        RobotInfo
            Its name, joints, file units, parameter names and their unit labels.
        """
        return cls(
            model.name,
            model.joints,
            model.length_unit,
            model.angle_unit,
            model.parameter_names,
            model.unit_labels(),
        )


@dataclass(frozen=True, eq=False)
class ParameterSpectrum:
    """A vibrational parameter estimated per frequency line (thesis section 3.3.3).

    Attributes
    ----------
    name : str
        Parameter name.
    freq_hz : array, shape (n_freq,)
        Frequency lines [Hz], strictly increasing, >= 0.
    value : complex array, shape (n_freq,)
        Estimate per line [unit].
    std : array, shape (n_freq,)
        Standard deviation of the complex estimate, ``sqrt(E|H - E H|^2)`` [unit],
        > 0: ``sqrt(2)`` times the std of its real or imaginary part (for an FRF
        ``sqrt(2) |H| eps_r`` with ``eps_r`` of ``FRFEstimate.random_error``).
    unit : str
        Unit of ``value`` and ``std``.
    """

    name: str
    freq_hz: np.ndarray
    value: np.ndarray
    std: np.ndarray
    unit: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise CalibInputError("spectrum name: expected a non-empty string")
        f = np.array(self.freq_hz, dtype=float)
        v = np.array(self.value, dtype=complex)
        s = np.array(self.std, dtype=float)
        what = f"spectrum {self.name!r}"
        if f.ndim != 1 or len(f) == 0:
            raise CalibInputError(f"{what}: freq_hz must be a non-empty 1-D array")
        if v.shape != f.shape or s.shape != f.shape:
            raise CalibInputError(
                f"{what}: value {v.shape} and std {s.shape} must have the shape of "
                f"freq_hz {f.shape}"
            )
        if not np.all(np.isfinite(f)) or f[0] < 0 or np.any(np.diff(f) <= 0):
            raise CalibInputError(f"{what}: freq_hz must be finite, >= 0, strictly increasing")
        if not np.all(np.isfinite(v)):
            raise CalibInputError(f"{what}: values must be finite")
        if not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise CalibInputError(f"{what}: std must be finite and > 0 on every line")
        for name, arr in (("freq_hz", f), ("value", v), ("std", s)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)


@dataclass(frozen=True)
class Estimate:
    """One stored static estimate (a row of ``estimates``).

    Attributes
    ----------
    name : str
        Parameter name.
    number : int or None
        Thesis number.
    unit : str
        Unit of ``value`` and ``std``.
    value : float
        Estimate, or the fixed value of a parameter not estimated [unit].
    std : float or None
        Standard error [unit]; None when the parameter has none.
    """

    name: str
    number: int | None
    unit: str
    value: float
    std: float | None


@dataclass(frozen=True)
class SessionInfo:
    """One session in a robot's history.

    Attributes
    ----------
    id : int
        Session id (what :meth:`~calib.history.store.HistoryStore.record_session`
        returned).
    robot : str
        Robot name.
    taken_at, recorded_at : datetime
        When the data were taken and when they were stored (UTC).
    code_version : str
        Version of the code that produced the session.
    label : str or None
        Free text given when recording.
    settings : dict
        Instrument settings (a copy).
    has_static : bool
        Whether a ``calbench-result/1`` record is stored.
    spectra : tuple of str
        Names of the stored parameter spectra.
    """

    id: int
    robot: str
    taken_at: datetime
    recorded_at: datetime
    code_version: str
    label: str | None
    settings: dict[str, Any]
    has_static: bool
    spectra: tuple[str, ...]


#: One row of ``estimates`` without its session: name, number, unit, value, std.
EstimateRow = tuple[str, int | None, str, float, float | None]


@dataclass(frozen=True)
class StaticParts:
    """A validated ``calbench-result/1`` record, in the form the store writes it.

    Attributes
    ----------
    text : str
        The record as JSON (column ``sessions.static``).
    rows : list of (name, number, unit, value, std)
        One row of ``estimates`` per parameter, in record order.
    covariance : (list of str, array of shape (n, n)) or None
        Names of the ``n`` correlated parameters and their covariance [their
        units]; None when the record has no correlation.
    """

    text: str
    rows: list[EstimateRow]
    covariance: tuple[list[str], np.ndarray] | None


# -- checks on the input ---------------------------------------------------------------


def as_utc(taken_at: datetime | str, what: str = "taken_at") -> datetime:
    """A time-zone aware time (or ISO-8601 text) in UTC; naive times are refused.

    Parameters
    ----------
    taken_at : datetime or str
        Time-zone aware, or ISO-8601 text with ``Z`` or an offset.
    what : str
        The argument's name, for the error message.

    Returns
    -------
    datetime
        The same instant in UTC.

    Raises
    ------
    CalibInputError
        Not a time, not ISO-8601, or without a time zone.
    """
    if isinstance(taken_at, str):
        try:
            dt = datetime.fromisoformat(taken_at.strip())
        except ValueError:
            raise CalibInputError(
                f"{what}: {taken_at!r} is not an ISO-8601 date and time"
            ) from None
    elif isinstance(taken_at, datetime):
        dt = taken_at
    else:
        raise CalibInputError(f"{what}: expected a datetime or an ISO-8601 string")
    if dt.tzinfo is None or dt.utcoffset() is None:
        raise CalibInputError(f"{what}: {taken_at!s} has no time zone; give UTC ('Z') or an offset")
    return dt.astimezone(UTC)


def json_text(obj: Any, what: str) -> str:
    """Strict JSON of ``obj`` (no NaN or infinity).

    Parameters
    ----------
    obj : object
        JSON-serializable data.
    what : str
        The argument's name, for the error message.

    Returns
    -------
    str
        The JSON text.

    Raises
    ------
    CalibInputError
        When ``obj`` is not storable as strict JSON.
    """
    try:
        return json.dumps(obj, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise CalibInputError(f"{what}: not storable as JSON ({e})") from None


def robot_info(robot: RobotModel | RobotInfo) -> RobotInfo:
    """The identity of a model, or the identity itself.

    Parameters
    ----------
    robot : RobotModel or RobotInfo
        The robot.

    Returns
    -------
    RobotInfo
        ``robot`` itself, or :meth:`RobotInfo.from_model` of it.
    """
    if isinstance(robot, RobotInfo):
        return robot
    if isinstance(robot, RobotModel):
        return RobotInfo.from_model(robot)
    raise CalibInputError("robot: expected a RobotModel or a RobotInfo")


def robot_name(robot: str | RobotModel | RobotInfo) -> str:
    """The name of a robot given by name, model or identity.

    Parameters
    ----------
    robot : str, RobotModel or RobotInfo
        The robot.

    Returns
    -------
    str
        Its name.
    """
    if isinstance(robot, str):
        return robot
    if isinstance(robot, RobotModel | RobotInfo):
        return robot.name
    raise CalibInputError("robot: expected a robot name, a RobotModel or a RobotInfo")


def static_parts(record: Mapping[str, Any], robot: RobotInfo) -> StaticParts:
    """Validate a ``calbench-result/1`` record against ``robot``.

    Parameters
    ----------
    record : mapping
        The record (:func:`calib.static.results.result_record`).
    robot : RobotInfo
        The robot it must belong to (units, parameter names and units).

    Returns
    -------
    StaticParts
        The JSON text, the estimate rows and the covariance to store.

    Raises
    ------
    CalibInputError
        A malformed record, or one that does not belong to ``robot`` (the
        message names what differs).
    """
    if not isinstance(record, Mapping):
        raise CalibInputError("result_record: expected a calbench-result/1 mapping")
    if record.get("format") != RESULT_FORMAT:
        raise CalibInputError(
            f"result_record: format {record.get('format')!r}, expected {RESULT_FORMAT!r}"
        )
    params = record.get("parameters")
    units = record.get("units")
    if not isinstance(params, list) or not isinstance(units, Mapping):
        raise CalibInputError("result_record: 'parameters' (list) and 'units' are required")
    rows: list[EstimateRow] = []
    for i, p in enumerate(params):
        try:
            name, unit, value = str(p["name"]), str(p["unit"]), float(p["estimate"])
            std = None if p.get("std") is None else float(p["std"])
            number = None if p.get("number") is None else int(p["number"])
        except (KeyError, TypeError, ValueError):
            raise CalibInputError(
                f"result_record: parameters[{i}] needs name, unit, numeric estimate and std"
            ) from None
        if not math.isfinite(value) or (std is not None and not (math.isfinite(std) and std >= 0)):
            raise CalibInputError(f"result_record: {name}: estimate and std must be finite")
        rows.append((name, number, unit, value, std))
    rec_robot = RobotInfo(
        robot.name,
        robot.joints,
        str(units.get("length")),
        str(units.get("angle")),
        tuple(r[0] for r in rows),
        tuple(r[2] for r in rows),
    )
    diffs = robot_diffs(rec_robot, robot, given_is="in the record", stored_is="for the robot")
    if diffs:
        raise CalibInputError(
            f"result_record does not belong to robot {robot.name!r}: " + "; ".join(diffs)
        )
    cov = None
    corr = record.get("correlation")
    if isinstance(corr, Mapping) and corr.get("names"):
        names = [str(n) for n in corr["names"]]
        std_of = {r[0]: (np.nan if r[4] is None else r[4]) for r in rows}
        if any(n not in std_of for n in names):
            raise CalibInputError("result_record: correlation names are not all parameters")
        try:
            C = np.array(
                [[np.nan if v is None else float(v) for v in row] for row in corr["matrix"]]
            )
        except (KeyError, TypeError, ValueError):
            raise CalibInputError("result_record: correlation matrix is not numeric") from None
        if C.shape != (len(names), len(names)):
            raise CalibInputError(
                f"result_record: correlation matrix {C.shape}, expected {len(names)} square"
            )
        s = np.array([std_of[n] for n in names])
        cov = (names, C * np.outer(s, s))
    return StaticParts(json_text(dict(record), "result_record"), rows, cov)


def spectra_list(
    spectra: Iterable[ParameterSpectrum] | Mapping[str, ParameterSpectrum] | None,
) -> list[ParameterSpectrum]:
    """The spectra of one session as a list.

    Parameters
    ----------
    spectra : iterable or mapping of ParameterSpectrum, or None
        A mapping's keys must be the spectra's names.

    Returns
    -------
    list of ParameterSpectrum
        In the given order; empty for None.

    Raises
    ------
    CalibInputError
        A value that is not a ParameterSpectrum, a key that is not its name, or a
        name given twice.
    """
    if spectra is None:
        return []
    items: list[tuple[str | None, Any]] = (
        list(spectra.items()) if isinstance(spectra, Mapping) else [(None, s) for s in spectra]
    )
    out = []
    for key, sp in items:
        if not isinstance(sp, ParameterSpectrum):
            raise CalibInputError("spectra: expected ParameterSpectrum values")
        if key is not None and key != sp.name:
            raise CalibInputError(f"spectra: key {key!r} holds spectrum {sp.name!r}")
        out.append(sp)
    names = [sp.name for sp in out]
    if len(set(names)) != len(names):
        raise CalibInputError("spectra: each parameter may appear once per session")
    return out
