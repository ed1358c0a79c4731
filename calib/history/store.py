"""History of calibration sessions per robot, in SQLite, with change detection.

Predictive maintenance (thesis section 3.3.3 and chapter 4) calibrates the
same robot again and again and asks whether a parameter has moved more than
its uncertainty allows. This module keeps every session of every robot in one
embedded database file (SQLite, no server): the static estimates with their
standard errors and covariance (the ``calbench-result/1`` record of
:mod:`calib.static.results`), the vibrational parameter spectra, the instrument
settings, the date the data were taken and the code version. It lists a
robot's history, plots parameter trends with error bars, and flags changes
with a stated false-alarm rate (:meth:`HistoryStore.flag_changes`).

Store safety
------------
The file is in WAL journal mode with ``synchronous=FULL`` and a busy timeout;
every write is one ``BEGIN IMMEDIATE`` transaction, so concurrent writers (threads
or processes, each with its own :func:`open_store`) queue for the write lock,
readers never block, and a process killed in the middle of a write leaves the
store as it was before that write (SQLite discards the uncommitted frames).

Schema (version 2, ``PRAGMA user_version``)
-------------------------------------------
``PRAGMA application_id`` is ``0x43614C42`` ("CaLB"). Times are ISO-8601 UTC
text ``YYYY-MM-DDTHH:MM:SS.ffffffZ`` (fixed width, so text order is time
order). Arrays are BLOBs of little-endian float64 with their length in a
column (matrices row-major); nothing is pickled.

``robots``
    ``id`` INTEGER PRIMARY KEY; ``name`` TEXT UNIQUE; ``joints`` TEXT (``R``/``P``
    per joint); ``length_unit``, ``angle_unit`` TEXT (model file units);
    ``parameter_names``, ``parameter_units`` TEXT (JSON lists in model order).
``sessions``
    ``id`` INTEGER PRIMARY KEY; ``robot_id`` -> robots; ``taken_at`` TEXT (when the
    data were taken; UNIQUE with ``robot_id``); ``recorded_at`` TEXT (when stored);
    ``code_version``, ``label`` TEXT; ``settings`` TEXT (JSON object: instrument
    settings); ``static`` TEXT (the ``calbench-result/1`` record as JSON, or NULL).
``estimates``
    ``session_id`` -> sessions; ``name`` TEXT; ``number`` INTEGER (thesis number);
    ``unit`` TEXT; ``value`` REAL (estimate, or the fixed value); ``std`` REAL (NULL
    when none: fixed or not identifiable). PRIMARY KEY (session_id, name).
``covariance``
    ``session_id`` PRIMARY KEY -> sessions; ``names`` TEXT (JSON list of the ``n``
    estimated parameters); ``n`` INTEGER; ``matrix`` BLOB (``n * n`` float64,
    in the parameters' units; NaN where the record has no correlation).
``spectra`` (added in version 2)
    ``session_id`` -> sessions; ``name`` TEXT; ``unit`` TEXT; ``n_freq`` INTEGER;
    ``freq_hz``, ``real``, ``imag``, ``std`` BLOB (``n_freq`` float64 each).
    PRIMARY KEY (session_id, name).

Migrations
----------
:data:`MIGRATIONS` is the list of SQL scripts; script ``i`` takes a store from
version ``i`` to ``i + 1``. :func:`open_store` applies the missing ones in order,
each in its own ``BEGIN IMMEDIATE`` transaction that also sets
``user_version``, so a failed or concurrent migration leaves a consistent
version. A store newer than this code is refused.

Commands: ``python -m calib.history.store record|list|plot|flag ...`` (``--help``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sqlite3
import sys
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from scipy.special import ndtri

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel

__all__ = [
    "MIGRATIONS",
    "SCHEMA_VERSION",
    "ChangeFlag",
    "Estimate",
    "HistoryStore",
    "ParameterSpectrum",
    "RobotInfo",
    "SessionInfo",
    "change_z",
    "main",
    "open_store",
    "plot_trends",
    "spectrum_threshold",
    "static_threshold",
]

APPLICATION_ID = 0x43614C42
RESULT_FORMAT = "calbench-result/1"

_V1 = """\
CREATE TABLE robots (
    id INTEGER PRIMARY KEY,
    name TEXT NOT NULL UNIQUE,
    joints TEXT NOT NULL,
    length_unit TEXT NOT NULL,
    angle_unit TEXT NOT NULL,
    parameter_names TEXT NOT NULL,
    parameter_units TEXT NOT NULL
);
CREATE TABLE sessions (
    id INTEGER PRIMARY KEY,
    robot_id INTEGER NOT NULL REFERENCES robots(id),
    taken_at TEXT NOT NULL,
    recorded_at TEXT NOT NULL,
    code_version TEXT NOT NULL,
    label TEXT,
    settings TEXT NOT NULL DEFAULT '{}',
    static TEXT,
    UNIQUE (robot_id, taken_at)
);
CREATE TABLE estimates (
    session_id INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    number INTEGER,
    unit TEXT NOT NULL,
    value REAL NOT NULL,
    std REAL,
    PRIMARY KEY (session_id, name)
);
CREATE INDEX estimates_by_name ON estimates(name);
CREATE TABLE covariance (
    session_id INTEGER PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
    names TEXT NOT NULL,
    n INTEGER NOT NULL,
    matrix BLOB NOT NULL
);
"""

_V2 = """\
CREATE TABLE spectra (
    session_id INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    unit TEXT NOT NULL DEFAULT '',
    n_freq INTEGER NOT NULL,
    freq_hz BLOB NOT NULL,
    real BLOB NOT NULL,
    imag BLOB NOT NULL,
    std BLOB NOT NULL,
    PRIMARY KEY (session_id, name)
);
CREATE INDEX spectra_by_name ON spectra(name);
"""

#: SQL scripts; ``MIGRATIONS[i]`` takes a store from version ``i`` to ``i + 1``.
MIGRATIONS: tuple[str, ...] = (_V1, _V2)
#: The version :func:`open_store` brings every store to.
SCHEMA_VERSION = len(MIGRATIONS)


# -- records ---------------------------------------------------------------------------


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
        """The identity of a :class:`~calib.kinematics.model.RobotModel`."""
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
    number : int or None
        Thesis number.
    unit : str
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
        Session id (what :meth:`HistoryStore.record_session` returned).
    robot : str
    taken_at, recorded_at : datetime
        When the data were taken and when they were stored (UTC).
    code_version : str
    label : str or None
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


@dataclass(frozen=True)
class ChangeFlag:
    """A parameter whose change exceeds what its uncertainty allows.

    Attributes
    ----------
    session_id : int
    taken_at : datetime
    parameter : str
    kind : str
        ``"static"`` or ``"spectrum"``.
    z : float
        Test statistic: ``delta / std`` (static), ``|delta| / std`` (spectrum).
    threshold : float
        Bonferroni threshold that ``|z|`` exceeded.
    freq_hz : float or None
        Line of the largest ``z`` [Hz] (spectra), None for static parameters.
    delta : float or complex
        Change from the baseline mean [unit].
    std : float
        Standard deviation of ``delta`` under no change [unit].
    unit : str
    """

    session_id: int
    taken_at: datetime
    parameter: str
    kind: str
    z: float
    threshold: float
    freq_hz: float | None
    delta: float | complex
    std: float
    unit: str = ""

    def __post_init__(self) -> None:
        if self.kind not in ("static", "spectrum"):
            raise ValueError(f"kind: expected 'static' or 'spectrum', got {self.kind!r}")

    def describe(self) -> str:
        """One line: when, what, by how much, how significant."""
        at = "" if self.freq_hz is None else f" at {self.freq_hz:g} Hz"
        d = f"{self.delta:+.4g}" if self.kind == "static" else f"|{abs(self.delta):.4g}|"
        return (
            f"{_utc_text(self.taken_at)} session {self.session_id}: {self.kind} {self.parameter}"
            f"{at} changed by {d} {self.unit} (std {self.std:.3g}, z {self.z:.2f}, "
            f"threshold {self.threshold:.2f})".replace("  ", " ")
        )


# -- helpers ---------------------------------------------------------------------------


def _utc(taken_at: datetime | str, what: str = "taken_at") -> datetime:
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


def _utc_text(dt: datetime) -> str:
    return dt.astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def _parse_time(text: str) -> datetime:
    return datetime.strptime(text, "%Y-%m-%dT%H:%M:%S.%fZ").replace(tzinfo=UTC)


def _blob(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype="<f8").tobytes()


def _array(blob: bytes, n: int, what: str) -> np.ndarray:
    a = np.frombuffer(blob, dtype="<f8").astype(float)
    if a.size != n:
        raise CalibInputError(f"store: {what} holds {a.size} values, expected {n}")
    return a


def _installed_version() -> str:
    try:
        return metadata.version("calbench")
    except metadata.PackageNotFoundError:
        return "unknown"


def _json_text(obj: Any, what: str) -> str:
    try:
        return json.dumps(obj, allow_nan=False)
    except (TypeError, ValueError) as e:
        raise CalibInputError(f"{what}: not storable as JSON ({e})") from None


def _statements(script: str) -> Iterable[str]:
    buf = ""
    for line in script.splitlines(keepends=True):
        buf += line
        if sqlite3.complete_statement(buf):
            yield buf
            buf = ""
    if buf.strip():
        raise ValueError(f"incomplete SQL statement: {buf!r}")


def _name_diff(given: Sequence[str], stored: Sequence[str]) -> str:
    missing = [n for n in stored if n not in given]
    extra = [n for n in given if n not in stored]
    parts = []
    if missing:
        parts.append("missing " + ", ".join(missing[:8]) + (" ..." if len(missing) > 8 else ""))
    if extra:
        parts.append("extra " + ", ".join(extra[:8]) + (" ..." if len(extra) > 8 else ""))
    return "; ".join(parts) or "same names in a different order"


def _unit_diff(names, given, stored) -> str:
    bad = [f"{n} {g!r} vs {s!r}" for n, g, s in zip(names, given, stored, strict=True) if g != s]
    return ", ".join(bad[:6]) + (" ..." if len(bad) > 6 else "")


def _robot_diffs(given: RobotInfo, stored: RobotInfo, *, given_is: str, stored_is: str) -> list:
    out = []
    if given.joints != stored.joints:
        out.append(f"joints {given.joints!r} {given_is}, {stored.joints!r} {stored_is}")
    for what in ("length_unit", "angle_unit"):
        g, s = getattr(given, what), getattr(stored, what)
        if g != s:
            out.append(f"{what.replace('_', ' ')} {g!r} {given_is}, {s!r} {stored_is}")
    if given.parameter_names != stored.parameter_names:
        diff = _name_diff(given.parameter_names, stored.parameter_names)
        out.append(f"parameter names differ ({diff})")
    elif given.parameter_units != stored.parameter_units:
        diff = _unit_diff(given.parameter_names, given.parameter_units, stored.parameter_units)
        out.append(f"parameter units differ ({given_is} vs {stored_is}: {diff})")
    return out


def _robot_info(robot: RobotModel | RobotInfo) -> RobotInfo:
    if isinstance(robot, RobotInfo):
        return robot
    if isinstance(robot, RobotModel):
        return RobotInfo.from_model(robot)
    raise CalibInputError("robot: expected a RobotModel or a RobotInfo")


def _robot_name(robot: str | RobotModel | RobotInfo) -> str:
    if isinstance(robot, str):
        return robot
    if isinstance(robot, RobotModel | RobotInfo):
        return robot.name
    raise CalibInputError("robot: expected a robot name, a RobotModel or a RobotInfo")


def _static_parts(record: Mapping[str, Any], robot: RobotInfo):
    """Validate a calbench-result/1 record against ``robot``: (json, rows, covariance)."""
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
    rows = []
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
    diffs = _robot_diffs(rec_robot, robot, given_is="in the record", stored_is="for the robot")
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
    return _json_text(dict(record), "result_record"), rows, cov


# -- change statistics -----------------------------------------------------------------


def change_z(
    values: np.ndarray, std: np.ndarray, *, baseline: int = 1, pool_scatter: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Change of each session after the baseline against the baseline, in std units.

    The baseline is the weighted mean ``m = sum(w x) / sum(w)``, ``w = 1 / std^2``,
    of the first ``k = baseline`` sessions, with variance ``v = v_int max(1, R^2)``:
    ``v_int = 1 / sum(w)`` from the stated stds and, for ``k > 1``, the Birge ratio
    ``R^2 = sum(w |x - m|^2) / (k - 1)`` of their scatter (expected 1 when the
    stds are right), so ``v`` is the larger of the variance from the stds and
    the one from the scatter, and a baseline that scatters more than its stds
    claim is trusted less. Then ``delta = x - m``, ``sigma = sqrt(std^2 + v)`` and
    ``z = delta / sigma`` for real values, ``|delta| / sigma`` for complex ones.

    Parameters
    ----------
    values : array, shape (n_sessions, ...)
        Real (static estimates) or complex (spectrum lines) values in time order;
        NaN where a session has no value.
    std : array, shape (n_sessions, ...)
        Their standard deviations (complex: ``sqrt(E|x - E x|^2)``); an entry that
        is NaN or not > 0 is not used (not in the baseline, not tested).
    baseline : int
        Number ``k >= 1`` of leading sessions forming the baseline.
    pool_scatter : bool
        One Birge ratio pooled over all entries (the lines of one spectrum:
        many degrees of freedom) instead of one per entry (``k - 1`` each).

    Returns
    -------
    z, delta, sigma : arrays, shape (n_sessions - k, ...)
        For the sessions after the baseline; ``z`` is NaN where not tested.
    """
    k = int(baseline)
    x = np.asarray(values)
    s = np.asarray(std, dtype=float)
    if x.shape != s.shape or x.ndim < 1:
        raise CalibInputError(f"change_z: values {x.shape} and std {s.shape} must match")
    if not 1 <= k <= len(x):
        raise CalibInputError(f"baseline: expected 1 to {len(x)} sessions, got {baseline!r}")
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = np.isfinite(x) & np.isfinite(s) & (s > 0)
        w = np.where(ok[:k], 1.0 / np.where(ok[:k], s[:k], 1.0) ** 2, 0.0)
        xb = np.where(ok[:k], x[:k], 0.0)
        W = w.sum(axis=0)
        m = (w * xb).sum(axis=0) / W
        dof = np.maximum(ok[:k].sum(axis=0) - 1, 0)
        chi2 = np.where(dof > 0, (w * np.abs(xb - m) ** 2).sum(axis=0), 0.0)
        if pool_scatter:
            R2 = chi2.sum() / dof.sum() if dof.sum() > 0 else 1.0
        else:
            R2 = np.where(dof > 0, chi2 / np.maximum(dof, 1), 1.0)
        v = np.maximum(R2, 1.0) / W
        delta = x[k:] - m
        sigma = np.sqrt(s[k:] ** 2 + v)
        z = (np.abs(delta) if np.iscomplexobj(x) else delta) / sigma
    z = np.where(ok[k:] & (W > 0), z, np.nan)
    return z, delta, sigma


def static_threshold(n_tests: int, alpha: float) -> float:
    """Two-sided Bonferroni threshold on ``|z|`` for ``n_tests`` normal z at family rate alpha.

    ``P(max |z| > c) <= n_tests * 2 (1 - Phi(c)) = alpha`` for ``z ~ N(0, 1)``.
    """
    return float(-ndtri(alpha / (2.0 * n_tests)))


def spectrum_threshold(n_tests: int, alpha: float) -> float:
    """Bonferroni threshold on ``|delta| / sigma`` for circular complex normal differences.

    With ``sigma^2 = E|delta|^2``, ``|delta|^2 / sigma^2`` is exponential (half a
    chi-square with 2 degrees of freedom), ``P(|delta| / sigma > c) = exp(-c^2)``,
    so ``c = sqrt(ln(n_tests / alpha))``.
    """
    return math.sqrt(math.log(n_tests / alpha))


def _baseline_count(baseline: str | int) -> int:
    if baseline == "first":
        return 1
    if isinstance(baseline, int | np.integer) and not isinstance(baseline, bool) and baseline > 0:
        return int(baseline)
    raise CalibInputError(f"baseline: expected 'first' or a count >= 1, got {baseline!r}")


# -- the store -------------------------------------------------------------------------


class HistoryStore:
    """A history store opened by :func:`open_store` (one SQLite connection).

    Use one store object per thread or process; close it (or use ``with``).
    """

    def __init__(self, conn: sqlite3.Connection, path: str):
        self._conn = conn
        self.path = path
        #: Test hook: called inside the write transaction just before COMMIT.
        self._before_commit: Callable[[], None] | None = None

    # housekeeping
    def __enter__(self) -> HistoryStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Close the connection."""
        self._conn.close()

    @property
    def version(self) -> int:
        """Schema version (``PRAGMA user_version``)."""
        return int(self._conn.execute("PRAGMA user_version").fetchone()[0])

    def integrity_check(self) -> str:
        """``PRAGMA integrity_check``: ``"ok"`` or the problems found."""
        rows = self._conn.execute("PRAGMA integrity_check").fetchall()
        return "\n".join(str(r[0]) for r in rows)

    @contextlib.contextmanager
    def _write(self):
        c = self._conn
        c.execute("BEGIN IMMEDIATE")
        try:
            yield c
            if self._before_commit is not None:
                self._before_commit()
            c.execute("COMMIT")
        except BaseException:
            if c.in_transaction:
                c.execute("ROLLBACK")
            raise

    # robots
    def robots(self) -> list[RobotInfo]:
        """Every robot in the store, by name."""
        rows = self._conn.execute(
            "SELECT name, joints, length_unit, angle_unit, parameter_names, parameter_units "
            "FROM robots ORDER BY name"
        ).fetchall()
        return [_row_robot(r) for r in rows]

    def robot(self, robot: str | RobotModel | RobotInfo) -> RobotInfo:
        """The stored identity of a robot (raises CalibInputError when unknown)."""
        return self._robot(robot)[1]

    def _robot(self, robot) -> tuple[int, RobotInfo]:
        name = _robot_name(robot)
        row = self._conn.execute(
            "SELECT id, name, joints, length_unit, angle_unit, parameter_names, parameter_units "
            "FROM robots WHERE name = ?",
            (name,),
        ).fetchone()
        if row is None:
            known = ", ".join(repr(r.name) for r in self.robots()) or "none"
            raise CalibInputError(f"robot {name!r} is not in the store (stored robots: {known})")
        return int(row[0]), _row_robot(row[1:])

    def _register(self, c: sqlite3.Connection, info: RobotInfo) -> int:
        row = c.execute(
            "SELECT id, name, joints, length_unit, angle_unit, parameter_names, parameter_units "
            "FROM robots WHERE name = ?",
            (info.name,),
        ).fetchone()
        if row is None:
            cur = c.execute(
                "INSERT INTO robots (name, joints, length_unit, angle_unit, parameter_names, "
                "parameter_units) VALUES (?, ?, ?, ?, ?, ?)",
                (
                    info.name,
                    info.joints,
                    info.length_unit,
                    info.angle_unit,
                    json.dumps(list(info.parameter_names)),
                    json.dumps(list(info.parameter_units)),
                ),
            )
            return int(cur.lastrowid)
        diffs = _robot_diffs(info, _row_robot(row[1:]), given_is="given", stored_is="stored")
        if diffs:
            raise CalibInputError(
                f"robot {info.name!r} differs from the stored robot of that name: "
                + "; ".join(diffs)
                + " (another robot needs another name)"
            )
        return int(row[0])

    # writing
    def record_session(
        self,
        robot: RobotModel | RobotInfo,
        *,
        taken_at: datetime | str,
        result_record: Mapping[str, Any] | None = None,
        spectra: Iterable[ParameterSpectrum] | Mapping[str, ParameterSpectrum] | None = None,
        settings: Mapping[str, Any] | None = None,
        label: str | None = None,
        code_version: str | None = None,
    ) -> int:
        """Store one calibration session in a single transaction.

        The first session of a robot registers it; later ones must match its
        joints, units and parameter names, and the record must match the robot.

        Parameters
        ----------
        robot : RobotModel or RobotInfo
            The robot calibrated.
        taken_at : datetime or str
            When the data were taken; time-zone aware (ISO-8601 with ``Z`` or an
            offset); unique per robot.
        result_record : dict, optional
            The ``calbench-result/1`` record (:func:`calib.static.results.result_record`).
        spectra : iterable or mapping of ParameterSpectrum, optional
            Vibrational parameter spectra; a name seen before must keep its
            frequency lines (to 1e-9 of the highest line) and unit.
        settings : mapping, optional
            Instrument settings, JSON-serializable.
        label : str, optional
        code_version : str, optional
            Default: the record's ``code_version``, else the installed calbench.

        Returns
        -------
        int
            The new session id.

        Raises
        ------
        CalibInputError
            Bad input, a robot or record that does not match the stored robot
            (the message names what differs), or a duplicate ``taken_at``.
        """
        info = _robot_info(robot)
        t = _utc(taken_at)
        specs = _spectra_list(spectra)
        if result_record is None and not specs:
            raise CalibInputError("record_session: a session needs a result_record or spectra")
        settings_text = _json_text(dict(settings or {}), "settings")
        if label is not None and not isinstance(label, str):
            raise CalibInputError("label: expected a string")
        if code_version is None:
            code_version = str((result_record or {}).get("code_version") or _installed_version())
        with self._write() as c:
            robot_id = self._register(c, info)  # the robot first, then its record
            static = None if result_record is None else _static_parts(result_record, info)
            if c.execute(
                "SELECT 1 FROM sessions WHERE robot_id = ? AND taken_at = ?",
                (robot_id, _utc_text(t)),
            ).fetchone():
                raise CalibInputError(
                    f"taken_at: robot {info.name!r} already has a session taken at {_utc_text(t)}"
                )
            for sp in specs:
                self._check_spectrum(c, robot_id, sp)
            cur = c.execute(
                "INSERT INTO sessions (robot_id, taken_at, recorded_at, code_version, label, "
                "settings, static) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (
                    robot_id,
                    _utc_text(t),
                    _utc_text(datetime.now(UTC)),
                    code_version,
                    label,
                    settings_text,
                    None if static is None else static[0],
                ),
            )
            sid = int(cur.lastrowid)
            if static is not None:
                _text, rows, cov = static
                c.executemany(
                    "INSERT INTO estimates (session_id, name, number, unit, value, std) "
                    "VALUES (?, ?, ?, ?, ?, ?)",
                    [(sid, *r) for r in rows],
                )
                if cov is not None:
                    c.execute(
                        "INSERT INTO covariance (session_id, names, n, matrix) VALUES (?, ?, ?, ?)",
                        (sid, json.dumps(cov[0]), len(cov[0]), _blob(cov[1])),
                    )
            c.executemany(
                "INSERT INTO spectra (session_id, name, unit, n_freq, freq_hz, real, imag, std) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                [
                    (
                        sid,
                        sp.name,
                        sp.unit,
                        len(sp.freq_hz),
                        _blob(sp.freq_hz),
                        _blob(sp.value.real),
                        _blob(sp.value.imag),
                        _blob(sp.std),
                    )
                    for sp in specs
                ],
            )
        return sid

    def _check_spectrum(self, c, robot_id: int, sp: ParameterSpectrum) -> None:
        row = c.execute(
            "SELECT p.unit, p.n_freq, p.freq_hz FROM spectra p JOIN sessions s "
            "ON s.id = p.session_id WHERE s.robot_id = ? AND p.name = ? ORDER BY s.taken_at "
            "LIMIT 1",
            (robot_id, sp.name),
        ).fetchone()
        if row is None:
            return
        if row[0] != sp.unit:
            raise CalibInputError(
                f"spectrum {sp.name!r}: unit {sp.unit!r} given, {row[0]!r} stored"
            )
        f0 = _array(row[2], row[1], f"freq_hz of {sp.name}")
        if len(f0) != len(sp.freq_hz) or not np.allclose(
            f0, sp.freq_hz, rtol=0.0, atol=1e-9 * max(f0[-1], 1.0)
        ):
            raise CalibInputError(
                f"spectrum {sp.name!r}: {len(sp.freq_hz)} lines {sp.freq_hz[0]:g}.."
                f"{sp.freq_hz[-1]:g} Hz given, the stored sessions have {len(f0)} lines "
                f"{f0[0]:g}..{f0[-1]:g} Hz; resample to the stored lines"
            )

    # reading
    def sessions(self, robot: str | RobotModel | RobotInfo) -> list[SessionInfo]:
        """A robot's sessions in the order they were taken."""
        rid, info = self._robot(robot)
        rows = self._conn.execute(
            "SELECT id, taken_at, recorded_at, code_version, label, settings, "
            "static IS NOT NULL FROM sessions WHERE robot_id = ? ORDER BY taken_at",
            (rid,),
        ).fetchall()
        names: dict[int, list[str]] = {}
        for sid, name in self._conn.execute(
            "SELECT p.session_id, p.name FROM spectra p JOIN sessions s ON s.id = p.session_id "
            "WHERE s.robot_id = ? ORDER BY p.rowid",
            (rid,),
        ):
            names.setdefault(sid, []).append(name)
        return [
            SessionInfo(
                int(r[0]),
                info.name,
                _parse_time(r[1]),
                _parse_time(r[2]),
                r[3],
                r[4],
                json.loads(r[5]),
                bool(r[6]),
                tuple(names.get(r[0], ())),
            )
            for r in rows
        ]

    def result_record(self, session_id: int) -> dict[str, Any] | None:
        """The stored ``calbench-result/1`` record of a session (None when it has none)."""
        row = self._conn.execute(
            "SELECT static FROM sessions WHERE id = ?", (int(session_id),)
        ).fetchone()
        if row is None:
            raise CalibInputError(f"session {session_id} is not in the store")
        return None if row[0] is None else json.loads(row[0])

    def estimates(self, session_id: int) -> tuple[Estimate, ...]:
        """The static estimates of a session, in model order (empty when none)."""
        rows = self._conn.execute(
            "SELECT name, number, unit, value, std FROM estimates WHERE session_id = ? "
            "ORDER BY rowid",
            (int(session_id),),
        ).fetchall()
        return tuple(Estimate(*r) for r in rows)

    def covariance(self, session_id: int) -> tuple[tuple[str, ...], np.ndarray] | None:
        """Names and covariance matrix, shape (n, n) [units of the parameters], or None."""
        row = self._conn.execute(
            "SELECT names, n, matrix FROM covariance WHERE session_id = ?", (int(session_id),)
        ).fetchone()
        if row is None:
            return None
        n = int(row[1])
        return tuple(json.loads(row[0])), _array(row[2], n * n, "covariance").reshape(n, n)

    def spectra(self, session_id: int) -> dict[str, ParameterSpectrum]:
        """The parameter spectra of a session, by name."""
        rows = self._conn.execute(
            "SELECT name, unit, n_freq, freq_hz, real, imag, std FROM spectra "
            "WHERE session_id = ? ORDER BY rowid",
            (int(session_id),),
        ).fetchall()
        return {r[0]: _row_spectrum(r) for r in rows}

    def parameter_history(
        self, robot: str | RobotModel | RobotInfo, name: str
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A static parameter over the sessions that have a static record.

        Returns
        -------
        taken_at : datetime64[us] array, shape (n_sessions,)
            UTC.
        value, std : arrays, shape (n_sessions,)
            Estimates and standard errors [the parameter's unit]; std NaN where none.
        """
        rid, info = self._robot(robot)
        if name not in info.parameter_names:
            raise CalibInputError(
                f"parameter {name!r} is not a parameter of robot {info.name!r} "
                f"({', '.join(info.parameter_names[:10])} ...)"
            )
        rows = self._conn.execute(
            "SELECT s.taken_at, e.value, e.std FROM estimates e JOIN sessions s "
            "ON s.id = e.session_id WHERE s.robot_id = ? AND e.name = ? ORDER BY s.taken_at",
            (rid, name),
        ).fetchall()
        t = np.array([_datetime64(r[0]) for r in rows], dtype="datetime64[us]")
        value = np.array([r[1] for r in rows], dtype=float)
        std = np.array([np.nan if r[2] is None else r[2] for r in rows], dtype=float)
        return t, value, std

    def spectra_history(
        self, robot: str | RobotModel | RobotInfo, name: str
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A parameter spectrum over the sessions that have it.

        Returns
        -------
        taken_at : datetime64[us] array, shape (n_sessions,)
        freq_hz : array, shape (n_freq,)
            The lines [Hz] (of the first session; all match to 1e-9).
        spectra : complex array, shape (n_sessions, n_freq)
        std : array, shape (n_sessions, n_freq)
        """
        rid, info = self._robot(robot)
        rows = self._conn.execute(
            "SELECT p.name, p.unit, p.n_freq, p.freq_hz, p.real, p.imag, p.std, s.taken_at "
            "FROM spectra p JOIN sessions s ON s.id = p.session_id "
            "WHERE s.robot_id = ? AND p.name = ? ORDER BY s.taken_at",
            (rid, name),
        ).fetchall()
        if not rows:
            raise CalibInputError(f"robot {info.name!r} has no spectrum {name!r}")
        specs = [_row_spectrum(r) for r in rows]
        t = np.array([_datetime64(r[7]) for r in rows], dtype="datetime64[us]")
        return (
            t,
            specs[0].freq_hz.copy(),
            np.array([s.value for s in specs]),
            np.array([s.std for s in specs]),
        )

    # change detection
    def flag_changes(
        self,
        robot: str | RobotModel | RobotInfo,
        *,
        baseline: str | int = "first",
        alpha: float = 0.01,
    ) -> list[ChangeFlag]:
        """Flag parameters whose change from a baseline exceeds their uncertainty.

        Static parameters: for each session after the baseline and each parameter
        with a std > 0 there and in the baseline, ``z = (value - m) / sqrt(std^2 + v)``
        (:func:`change_z`: ``m`` the weighted mean of the baseline sessions, ``v`` the
        larger of its variance from the stds and from the scatter between baseline
        sessions; the session's own std is used as stated). A parameter is flagged
        when ``|z|`` exceeds the two-sided Bonferroni threshold over the ``n``
        parameters tested in that session, ``Phi^-1(1 - alpha / (2 n))``
        (:func:`static_threshold`).

        Spectra: per parameter and frequency line the complex difference from the
        baseline, ``z = |delta| / sqrt(std^2 + v)``, Bonferroni over all parameter
        lines tested in the session (:func:`spectrum_threshold`); one flag per
        parameter at the line of largest ``z``. The baseline scatter enters as one
        Birge ratio per parameter spectrum, pooled over its lines: a per-line
        ratio has only ``2 (k - 1)`` degrees of freedom and would make the
        per-line sigma, and so the reported line, noisy. The complex difference rather than
        ``|spectrum|``: it sees a change of phase (a shifted resonance) as well as
        of magnitude, and with circular complex normal errors its null
        distribution is exact, whereas ``|spectrum|`` is Rice-distributed, biased
        where the signal-to-noise ratio is low (antiresonances), and a normal test
        on it would not keep the stated rate there.

        False alarms: with independent, correctly stated errors a healthy session
        raises at least one flag (static and spectrum families each) with
        probability at most ``alpha``; with ``alpha = 0.01`` at most 1 %. The
        scatter term only makes the test more conservative. Power, baseline
        ``"first"`` with equal stds: a step of ``d`` stds gives ``z ~ d / sqrt(2)``;
        with 38 parameters at ``alpha = 0.01`` the threshold is 3.649, so ``d = 6``
        is caught in about 72 % of sessions; a baseline of ``k`` sessions gives
        ``z ~ d / sqrt(1 + 1 / k)`` (98 % for ``k = 10``).

        Parameters
        ----------
        robot : str, RobotModel or RobotInfo
        baseline : "first" or int
            The first session, or the number of leading sessions forming the
            baseline (counted among the sessions that have the quantity tested:
            a static record, or that parameter's spectrum). They are not tested.
        alpha : float
            Family-wise false-alarm rate per session, in (0, 1).

        Returns
        -------
        list of ChangeFlag
            In time order, static flags first within a session.
        """
        k = _baseline_count(baseline)
        if not 0 < alpha < 1:
            raise CalibInputError(f"alpha: expected a rate in (0, 1), got {alpha!r}")
        rid, info = self._robot(robot)
        sess = {s.id: s for s in self.sessions(info.name)}
        flags = self._static_flags(rid, info, sess, k, alpha)
        flags += self._spectrum_flags(rid, sess, k, alpha)
        order = {sid: i for i, sid in enumerate(sess)}
        flags.sort(key=lambda f: (order[f.session_id], f.kind != "static"))
        return flags

    def _static_flags(self, rid, info, sess, k, alpha) -> list[ChangeFlag]:
        ids = [s.id for s in sess.values() if s.has_static]
        if len(ids) <= k:
            return []
        row_of = {sid: i for i, sid in enumerate(ids)}
        col_of = {n: j for j, n in enumerate(info.parameter_names)}
        x = np.full((len(ids), len(col_of)), np.nan)
        s = np.full_like(x, np.nan)
        for sid, name, value, std in self._conn.execute(
            "SELECT e.session_id, e.name, e.value, e.std FROM estimates e JOIN sessions s "
            "ON s.id = e.session_id WHERE s.robot_id = ?",
            (rid,),
        ):
            x[row_of[sid], col_of[name]] = value
            s[row_of[sid], col_of[name]] = np.nan if std is None else std
        z, delta, sigma = change_z(x, s, baseline=k)
        flags = []
        for i, sid in enumerate(ids[k:]):
            n = int(np.isfinite(z[i]).sum())
            if n == 0:
                continue
            c = static_threshold(n, alpha)
            for j in np.flatnonzero(np.abs(np.nan_to_num(z[i])) > c):
                flags.append(
                    ChangeFlag(
                        sid,
                        sess[sid].taken_at,
                        info.parameter_names[j],
                        "static",
                        float(z[i, j]),
                        c,
                        None,
                        float(delta[i, j]),
                        float(sigma[i, j]),
                        info.parameter_units[j],
                    )
                )
        return flags

    def _spectrum_flags(self, rid, sess, k, alpha) -> list[ChangeFlag]:
        names = sorted({n for s in sess.values() for n in s.spectra})
        tested: dict[int, list] = {}
        for name in names:
            ids = [s.id for s in sess.values() if name in s.spectra]
            if len(ids) <= k:
                continue
            rows = self._conn.execute(
                "SELECT p.name, p.unit, p.n_freq, p.freq_hz, p.real, p.imag, p.std "
                "FROM spectra p JOIN sessions s ON s.id = p.session_id "
                "WHERE s.robot_id = ? AND p.name = ? ORDER BY s.taken_at",
                (rid, name),
            ).fetchall()
            specs = [_row_spectrum(r) for r in rows]
            z, delta, sigma = change_z(
                np.array([p.value for p in specs]),
                np.array([p.std for p in specs]),
                baseline=k,
                pool_scatter=True,
            )
            for i, sid in enumerate(ids[k:]):
                tested.setdefault(sid, []).append((name, specs[0], z[i], delta[i], sigma[i]))
        flags = []
        for sid, items in tested.items():
            n = sum(int(np.isfinite(it[2]).sum()) for it in items)
            if n == 0:
                continue
            c = spectrum_threshold(n, alpha)
            for name, sp0, z, delta, sigma in items:
                zz = np.nan_to_num(z, nan=-1.0)
                j = int(np.argmax(zz))
                if zz[j] > c:
                    flags.append(
                        ChangeFlag(
                            sid,
                            sess[sid].taken_at,
                            name,
                            "spectrum",
                            float(zz[j]),
                            c,
                            float(sp0.freq_hz[j]),
                            complex(delta[j]),
                            float(sigma[j]),
                            sp0.unit,
                        )
                    )
        return flags


def _row_robot(r) -> RobotInfo:
    return RobotInfo(r[0], r[1], r[2], r[3], tuple(json.loads(r[4])), tuple(json.loads(r[5])))


def _row_spectrum(r) -> ParameterSpectrum:
    name, unit, n = r[0], r[1], int(r[2])
    what = f"spectrum {name}"
    real, imag = _array(r[4], n, what), _array(r[5], n, what)
    return ParameterSpectrum(
        name, _array(r[3], n, what), real + 1j * imag, _array(r[6], n, what), unit
    )


def _datetime64(text: str) -> np.datetime64:
    return np.datetime64(_parse_time(text).replace(tzinfo=None), "us")


def _spectra_list(spectra) -> list[ParameterSpectrum]:
    if spectra is None:
        return []
    items = list(spectra.items()) if isinstance(spectra, Mapping) else [(None, s) for s in spectra]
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


# -- opening and migrating -------------------------------------------------------------


def _migrate(conn: sqlite3.Connection, path: str) -> None:
    if int(conn.execute("PRAGMA user_version").fetchone()[0]) == SCHEMA_VERSION:
        return  # current: no write lock needed (a writer may be holding it)
    while True:
        conn.execute("BEGIN IMMEDIATE")
        try:
            version = int(conn.execute("PRAGMA user_version").fetchone()[0])
            if version > SCHEMA_VERSION:
                raise CalibInputError(
                    f"store version {version} is newer than this calbench reads "
                    f"({SCHEMA_VERSION}); update calbench",
                    path=path,
                )
            if version == SCHEMA_VERSION:
                conn.execute("COMMIT")
                return
            if version == 0:
                n = conn.execute("SELECT count(*) FROM sqlite_schema").fetchone()[0]
                if n:
                    raise CalibInputError("not a calbench history store", path=path)
                conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            for stmt in _statements(MIGRATIONS[version]):
                conn.execute(stmt)
            conn.execute(f"PRAGMA user_version = {version + 1}")
            conn.execute("COMMIT")
        except BaseException:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            raise


def open_store(path: str | os.PathLike, *, timeout_s: float = 60.0) -> HistoryStore:
    """Open the history store at ``path``, creating or migrating it.

    Parameters
    ----------
    path : str or path-like
        SQLite file; its folder must exist.
    timeout_s : float
        How long [s] a write waits for another writer's lock before failing.

    Returns
    -------
    HistoryStore
        At :data:`SCHEMA_VERSION`, in WAL mode.

    Raises
    ------
    CalibInputError
        Missing folder, a file that is not a calbench store, or a newer schema.
    """
    path = os.fspath(path)
    if not Path(path).parent.is_dir():
        raise CalibInputError("folder does not exist", path=str(Path(path).parent))
    conn = sqlite3.connect(path, timeout=timeout_s, isolation_level=None)
    try:
        conn.execute(f"PRAGMA busy_timeout = {int(timeout_s * 1000)}")
        app = int(conn.execute("PRAGMA application_id").fetchone()[0])
        version = int(conn.execute("PRAGMA user_version").fetchone()[0])
        n_objects = conn.execute("SELECT count(*) FROM sqlite_schema").fetchone()[0]
        if app not in (0, APPLICATION_ID) or (app == version == 0 and n_objects):
            raise CalibInputError("not a calbench history store", path=path)  # left untouched
        if conn.execute("PRAGMA journal_mode = WAL").fetchone()[0].lower() != "wal":
            raise CalibInputError("store: WAL journal mode is not available here", path=path)
        conn.execute("PRAGMA synchronous = FULL")
        conn.execute("PRAGMA foreign_keys = ON")
        _migrate(conn, path)
    except sqlite3.OperationalError:
        conn.close()
        raise
    except sqlite3.DatabaseError as e:
        conn.close()
        raise CalibInputError(f"not a usable SQLite store ({e})", path=path) from None
    except BaseException:
        conn.close()
        raise
    return HistoryStore(conn, path)


# -- plots -----------------------------------------------------------------------------


def plot_trends(
    store: HistoryStore,
    robot: str | RobotModel | RobotInfo,
    names: Sequence[str],
    path: str | os.PathLike,
    *,
    flags: Sequence[ChangeFlag] = (),
) -> Path:
    """Plot parameter estimates over time with error bars of +/- 2 std.

    Parameters
    ----------
    store : HistoryStore
    robot : str, RobotModel or RobotInfo
    names : sequence of str
        Static parameters, one panel each.
    path : str or path-like
        Image file (format from the suffix, e.g. ``.png``), written atomically.
    flags : sequence of ChangeFlag, optional
        Static flags to mark (red rings).

    Returns
    -------
    Path
        ``path``.
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure

    names = list(names)
    if not names:
        raise CalibInputError("names: expected at least one parameter")
    info = store.robot(robot)
    path = Path(path)
    fig = Figure(figsize=(7.0, 2.2 * len(names) + 0.6), layout="constrained")
    axes = fig.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    for ax, name in zip(axes, names, strict=True):
        t, v, s = store.parameter_history(info.name, name)
        has = np.isfinite(s)
        ax.errorbar(t[has], v[has], yerr=2 * s[has], fmt="o", capsize=3, label="estimate +/- 2 std")
        if np.any(~has):
            ax.plot(t[~has], v[~has], "x", color="gray", label="no std (fixed)")
        at = {
            np.datetime64(f.taken_at.replace(tzinfo=None), "us")
            for f in flags
            if f.kind == "static" and f.parameter == name
        }
        hit = np.isin(t, list(at))
        if np.any(hit):
            ax.plot(t[hit], v[hit], "o", ms=12, mfc="none", mec="red", label="flagged")
        unit = info.parameter_units[info.parameter_names.index(name)]
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="small", loc="best")
    axes[0].set_title(f"{info.name}: parameter history")
    axes[-1].set_xlabel("taken at (UTC)")
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=110)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


# -- commands --------------------------------------------------------------------------


def _load_spectra(path: str) -> list[ParameterSpectrum]:
    with np.load(path, allow_pickle=False) as z:
        f = z["freq_hz"]
        return [
            ParameterSpectrum(k[6:], f, z[k], z["std:" + k[6:]])
            for k in z.files
            if k.startswith("value:")
        ]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m calib.history.store``: record, list, plot, flag. Exit 0, 1 (flags), 2 (bad input)."""
    ap = argparse.ArgumentParser(
        prog="python -m calib.history.store", description=__doc__.split("\n")[0]
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record", help="store a session")
    r.add_argument("store")
    r.add_argument("model", help="calbench-model/1 TOML of the robot")
    r.add_argument("--taken-at", required=True, help="ISO-8601 with Z or an offset")
    r.add_argument("--result", help="RESULT.json (calbench-result/1)")
    r.add_argument("--spectra", help="npz: freq_hz, value:NAME (complex), std:NAME")
    r.add_argument("--settings", help="JSON file of instrument settings")
    r.add_argument("--label")
    for name, hlp in (("list", "list a robot's sessions"), ("flag", "flag changes")):
        p = sub.add_parser(name, help=hlp)
        p.add_argument("store")
        p.add_argument("robot")
    sub.choices["flag"].add_argument("--baseline", default="first", help="'first' or a count")
    sub.choices["flag"].add_argument("--alpha", type=float, default=0.01)
    p = sub.add_parser("plot", help="plot parameter trends (+/- 2 std)")
    p.add_argument("store")
    p.add_argument("robot")
    p.add_argument("names", nargs="+")
    p.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    try:
        if not Path(a.store).exists() and a.cmd != "record":
            raise CalibInputError("no such store", path=a.store)
        with open_store(a.store) as store:
            if a.cmd == "record":
                from calib.io.files import read_model

                rec = json.loads(Path(a.result).read_text("utf-8")) if a.result else None
                sid = store.record_session(
                    read_model(a.model),
                    taken_at=a.taken_at,
                    result_record=rec,
                    spectra=_load_spectra(a.spectra) if a.spectra else None,
                    settings=json.loads(Path(a.settings).read_text("utf-8"))
                    if a.settings
                    else None,
                    label=a.label,
                )
                print(f"session {sid}")
            elif a.cmd == "list":
                for s in store.sessions(a.robot):
                    kinds = ("static " if s.has_static else "") + " ".join(s.spectra)
                    print(f"{s.id}\t{_utc_text(s.taken_at)}\t{s.label or ''}\t{kinds.strip()}")
            elif a.cmd == "plot":
                plot_trends(store, a.robot, a.names, a.out)
            else:
                base = a.baseline if a.baseline == "first" else int(a.baseline)
                flags = store.flag_changes(a.robot, baseline=base, alpha=a.alpha)
                for f in flags:
                    print(f.describe())
                return 1 if flags else 0
    except (CalibInputError, OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
