"""The history store: opening, recording and reading sessions, one transaction per write.

Predictive maintenance (thesis section 3.3.3 and chapter 4) calibrates the
same robot again and again and asks whether a parameter has moved more than
its uncertainty allows. :class:`HistoryStore` keeps every session of every
robot in one embedded database file (SQLite, no server; schema in
:mod:`calib.history.schema`): the static estimates with their standard errors
and covariance (the ``calbench-result/1`` record of
:mod:`calib.static.results`), the vibrational parameter spectra, the
instrument settings, the date the data were taken and the code version. It
lists a robot's history and flags changes with a stated false-alarm rate
(:meth:`HistoryStore.flag_changes`, statistics in :mod:`calib.history.changes`).

Store safety
------------
The file is in WAL journal mode with ``synchronous=FULL`` and a busy timeout;
every write is one ``BEGIN IMMEDIATE`` transaction, so concurrent writers (threads
or processes, each with its own :func:`open_store`) queue for the write lock,
readers never block, and a process killed in the middle of a write leaves the
store as it was before that write (SQLite discards the uncommitted frames).
A lock held by another connection for longer than ``timeout_s`` (60 s by
default), and a damaged file, end in one-line errors naming the store
(:class:`~calib.history.errors.StoreLockedError`,
:class:`~calib.history.errors.StoreDamagedError`).

Size
----
What a session adds is what the change tests need: the static estimates, stds
and covariance, the exact ``calbench-result/1`` record (deflated), and the
parameter spectra at the precision of the measurement
(:mod:`calib.history.encoding`). Raw data (FRF files) are referenced by
SHA-256 (:class:`~calib.history.raw.RawFile`), not copied.
"""

from __future__ import annotations

import contextlib
import json
import os
import sqlite3
import time
import urllib.parse
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel

from .encoding import deflate_text, encode_spectrum, grid_key
from .errors import StoreDamagedError, store_errors, translated
from .raw import RawFile
from .reading import ROBOT_COLUMNS, SPECTRUM_JOIN, HistoryReader, row_robot
from .records import (
    ParameterSpectrum,
    RobotInfo,
    as_utc,
    json_text,
    robot_info,
    spectra_list,
    static_parts,
)
from .robot_diff import robot_diffs
from .schema import APPLICATION_ID, array_from_blob, blob, migrate, utc_text

__all__ = ["HistoryStore", "open_store"]


class HistoryStore(HistoryReader):
    """A history store opened by :func:`open_store` (one SQLite connection).

    Use one store object per thread or process; close it (or use ``with``).

    Parameters
    ----------
    conn : sqlite3.Connection
        Open, in autocommit mode, at the current schema version.
    path : str
        The store's file.
    timeout_s : float
        The connection's busy timeout [s].

    Attributes
    ----------
    path : str
        The store's file.
    timeout_s : float
        How long [s] a write waits for another writer's lock.
    """

    def __init__(self, conn: sqlite3.Connection, path: str, timeout_s: float = 60.0):
        super().__init__(conn, path, timeout_s)
        #: Test hook: called inside the write transaction just before COMMIT.
        self._before_commit: Callable[[], None] | None = None

    # housekeeping
    def __enter__(self) -> HistoryStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the connection."""
        self._conn.close()

    @contextlib.contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One ``BEGIN IMMEDIATE`` transaction: committed on success, rolled back otherwise."""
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

    def _register(self, c: sqlite3.Connection, info: RobotInfo) -> int:
        row = c.execute(
            f"SELECT id, {ROBOT_COLUMNS} FROM robots WHERE name = ?", (info.name,)
        ).fetchone()
        if row is None:
            cur = c.execute(
                f"INSERT INTO robots ({ROBOT_COLUMNS}) VALUES (?, ?, ?, ?, ?, ?)",
                (
                    info.name,
                    info.joints,
                    info.length_unit,
                    info.angle_unit,
                    json.dumps(list(info.parameter_names)),
                    json.dumps(list(info.parameter_units)),
                ),
            )
            return int(cur.lastrowid or 0)
        diffs = robot_diffs(info, row_robot(row[1:]), given_is="given", stored_is="stored")
        if diffs:
            raise CalibInputError(
                f"robot {info.name!r} differs from the stored robot of that name: "
                + "; ".join(diffs)
                + " (another robot needs another name)"
            )
        return int(row[0])

    # writing
    @translated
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
        raw_files: Sequence[RawFile] = (),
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
            Free text shown by :meth:`sessions`.
        code_version : str, optional
            Default: the record's ``code_version``, else the installed calbench.
        raw_files : sequence of RawFile, optional
            Raw data files the session was computed from (:meth:`RawFile.of`),
            referenced by content; their names unique.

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
        info, t, specs, settings_text, raws = _checked_inputs(
            robot, taken_at, result_record, spectra, settings, label, raw_files
        )
        if code_version is None:
            code_version = str((result_record or {}).get("code_version") or "")
            if not code_version:
                from calib.version import code_version as installed

                code_version = installed()
        with self._write() as c:
            robot_id = self._register(c, info)  # the robot first, then its record
            static = None if result_record is None else static_parts(result_record, info)
            if c.execute(
                "SELECT 1 FROM sessions WHERE robot_id = ? AND taken_at = ?",
                (robot_id, utc_text(t)),
            ).fetchone():
                raise CalibInputError(
                    f"taken_at: robot {info.name!r} already has a session taken at {utc_text(t)}"
                )
            for sp in specs:
                self._check_spectrum(c, robot_id, sp)
            cur = c.execute(
                "INSERT INTO sessions (robot_id, taken_at, recorded_at, code_version, label, "
                "settings, static) VALUES (?, ?, ?, ?, ?, ?, ?)",
                (
                    robot_id,
                    utc_text(t),
                    utc_text(datetime.now(UTC)),
                    code_version,
                    label,
                    settings_text,
                    None if static is None else deflate_text(static.text),
                ),
            )
            sid = int(cur.lastrowid or 0)
            if static is not None:
                c.executemany(
                    "INSERT INTO estimates (session_id, name, number, unit, value, std) "
                    "VALUES (?, ?, ?, ?, ?, ?)",
                    [(sid, *r) for r in static.rows],
                )
                if static.covariance is not None:
                    names, cov = static.covariance
                    c.execute(
                        "INSERT INTO covariance (session_id, names, n, matrix) VALUES (?, ?, ?, ?)",
                        (sid, json.dumps(names), len(names), blob(cov)),
                    )
            for sp in specs:
                encoding, data = encode_spectrum(sp.value, sp.std)
                c.execute(
                    "INSERT INTO spectra (session_id, name, unit, grid_id, encoding, data) "
                    "VALUES (?, ?, ?, ?, ?, ?)",
                    (sid, sp.name, sp.unit, _grid_id(c, sp.freq_hz), encoding, data),
                )
            c.executemany(
                "INSERT INTO raw_files (session_id, name, sha256, bytes, path) "
                "VALUES (?, ?, ?, ?, ?)",
                [(sid, r.name, r.sha256, int(r.bytes), r.path) for r in raws],
            )
        return sid

    def _check_spectrum(self, c: sqlite3.Connection, robot_id: int, sp: ParameterSpectrum) -> None:
        row = c.execute(
            f"SELECT p.unit, g.n_freq, g.freq_hz FROM {SPECTRUM_JOIN} JOIN sessions s "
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
        f0 = array_from_blob(row[2], row[1], f"freq_hz of {sp.name}")
        if len(f0) != len(sp.freq_hz) or not np.allclose(
            f0, sp.freq_hz, rtol=0.0, atol=1e-9 * max(f0[-1], 1.0)
        ):
            raise CalibInputError(
                f"spectrum {sp.name!r}: {len(sp.freq_hz)} lines {sp.freq_hz[0]:g}.."
                f"{sp.freq_hz[-1]:g} Hz given, the stored sessions have {len(f0)} lines "
                f"{f0[0]:g}..{f0[-1]:g} Hz; resample to the stored lines"
            )


def _checked_inputs(
    robot: RobotModel | RobotInfo,
    taken_at: datetime | str,
    result_record: Mapping[str, Any] | None,
    spectra: Iterable[ParameterSpectrum] | Mapping[str, ParameterSpectrum] | None,
    settings: Mapping[str, Any] | None,
    label: str | None,
    raw_files: Sequence[RawFile],
) -> tuple[RobotInfo, datetime, list[ParameterSpectrum], str, list[RawFile]]:
    """The input checks of :meth:`HistoryStore.record_session` that need no store."""
    info = robot_info(robot)
    t = as_utc(taken_at)
    specs = spectra_list(spectra)
    if result_record is None and not specs:
        raise CalibInputError("record_session: a session needs a result_record or spectra")
    settings_text = json_text(dict(settings or {}), "settings")
    if label is not None and not isinstance(label, str):
        raise CalibInputError("label: expected a string")
    raws = list(raw_files)
    if not all(isinstance(r, RawFile) for r in raws):
        raise CalibInputError("raw_files: expected RawFile references (RawFile.of(path))")
    if len({r.name for r in raws}) != len(raws):
        raise CalibInputError("raw_files: each name may appear once per session")
    return info, t, specs, settings_text, raws


def check_session(
    robot: RobotModel | RobotInfo,
    *,
    taken_at: datetime | str,
    result_record: Mapping[str, Any] | None = None,
    spectra: Iterable[ParameterSpectrum] | Mapping[str, ParameterSpectrum] | None = None,
    settings: Mapping[str, Any] | None = None,
    label: str | None = None,
    raw_files: Sequence[RawFile] = (),
) -> None:
    """Check a session as :meth:`HistoryStore.record_session` would, without a store.

    Everything that can be checked against the given robot alone: call it
    before creating a store, so that bad input leaves no store behind. What
    needs the stored sessions (a robot of the same name, a duplicate time, the
    lines of earlier spectra) is checked by ``record_session``.

    Parameters
    ----------
    robot, taken_at, result_record, spectra, settings, label, raw_files
        As in :meth:`HistoryStore.record_session`.

    Raises
    ------
    CalibInputError
        Bad input, or a record that does not belong to ``robot``.
    """
    info, *_ = _checked_inputs(robot, taken_at, result_record, spectra, settings, label, raw_files)
    if result_record is not None:
        static_parts(result_record, info)


def _grid_id(c: sqlite3.Connection, freq_hz: np.ndarray) -> int:
    """The id of a grid of lines in ``grids``, inserted when new (one row per content)."""
    key, data = grid_key(freq_hz)
    c.execute(
        "INSERT OR IGNORE INTO grids (sha256, n_freq, freq_hz) VALUES (?, ?, ?)",
        (key, len(freq_hz), data),
    )
    return int(c.execute("SELECT id FROM grids WHERE sha256 = ?", (key,)).fetchone()[0])


def _journal_mode_wal(conn: sqlite3.Connection, timeout_s: float) -> str:
    """``PRAGMA journal_mode = WAL``, retried while another opener holds the lock.

    Two connections switching a new file to WAL at once: SQLite refuses one of them
    at once (SQLITE_BUSY without calling the busy handler, which could deadlock), so
    the retry is here, up to ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return str(conn.execute("PRAGMA journal_mode = WAL").fetchone()[0])
        except sqlite3.OperationalError as e:
            if "locked" not in str(e) or time.monotonic() > deadline:
                raise
            time.sleep(0.01)


def open_store(
    path: str | os.PathLike[str], *, timeout_s: float = 60.0, create: bool = True
) -> HistoryStore:
    """Open the history store at ``path``, creating or migrating it.

    Parameters
    ----------
    path : str or path-like
        SQLite file; its folder must exist.
    timeout_s : float
        How long [s] a query waits for another connection's lock (the busy
        timeout) before :class:`~calib.history.errors.StoreLockedError`; >= 0.
    create : bool
        Create the store when the file is missing or empty. With False a missing
        file, an empty one, or an SQLite file without a calbench schema is
        refused and left exactly as it was (nothing is written to it).

    Returns
    -------
    HistoryStore
        At :data:`~calib.history.schema.SCHEMA_VERSION`, in WAL mode.

    Raises
    ------
    CalibInputError
        Missing folder, a directory, a file that is not a calbench store (or, with
        ``create=False``, no store yet), or a newer schema;
        :class:`~calib.history.errors.StoreLockedError` when the lock is held for
        longer than ``timeout_s``; :class:`~calib.history.errors.StoreDamagedError`
        for a damaged file.
    """
    path = os.fspath(path)
    if not (isinstance(timeout_s, int | float) and 0 <= timeout_s < float("inf")):
        raise CalibInputError(f"timeout_s: expected seconds >= 0, got {timeout_s!r}")
    if os.path.isdir(path):
        raise CalibInputError("is a directory, expected a history store file", path=path)
    if not Path(path).parent.is_dir():
        raise CalibInputError("folder does not exist", path=str(Path(path).parent))
    if not create and not os.path.isfile(path):
        raise CalibInputError("no such store", path=path)
    with store_errors(path, timeout_s):
        return _open(path, timeout_s, create)


def _open(path: str, timeout_s: float, create: bool) -> HistoryStore:
    if create:
        conn = sqlite3.connect(path, timeout=timeout_s, isolation_level=None)
    else:  # mode=rw: never creates the file
        uri = "file:" + urllib.parse.quote(os.path.abspath(path)) + "?mode=rw"
        conn = sqlite3.connect(uri, timeout=timeout_s, isolation_level=None, uri=True)
    try:
        conn.execute(f"PRAGMA busy_timeout = {int(timeout_s * 1000)}")
        # one read transaction: the three reads see the same state of a store that another
        # process may be creating right now (else: id and version before its first
        # migration commits, its tables after, and a fresh store looks foreign)
        conn.execute("BEGIN")
        app = int(conn.execute("PRAGMA application_id").fetchone()[0])
        version = int(conn.execute("PRAGMA user_version").fetchone()[0])
        n_objects = conn.execute("SELECT count(*) FROM sqlite_schema").fetchone()[0]
        conn.execute("COMMIT")
        if app not in (0, APPLICATION_ID) or (app == version == 0 and n_objects):
            raise CalibInputError("not a calbench history store", path=path)  # left untouched
        if not create and version == 0:
            raise CalibInputError(
                "empty file, not a calbench history store yet (nothing recorded); "
                "'calbench history record' creates one",
                path=path,
            )
        if _journal_mode_wal(conn, timeout_s).lower() != "wal":
            raise CalibInputError("store: WAL journal mode is not available here", path=path)
        conn.execute("PRAGMA synchronous = FULL")
        conn.execute("PRAGMA foreign_keys = ON")
        migrate(conn, path)
    except sqlite3.OperationalError:
        conn.close()
        raise
    except sqlite3.DatabaseError as e:
        conn.close()
        if isinstance(e, StoreDamagedError):
            raise
        raise CalibInputError(f"not a usable SQLite store ({e})", path=path) from None
    except BaseException:
        conn.close()
        raise
    return HistoryStore(conn, path, timeout_s)
