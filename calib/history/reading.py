"""The read side of the history store: robots, sessions, estimates, spectra, flags.

:class:`HistoryReader` is the base of :class:`calib.history.store.HistoryStore`:
every query that only reads, on the store's one connection, including
:meth:`HistoryReader.flag_changes` (which reads a robot's arrays and hands
them to :mod:`calib.history.changes`).
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from calib.errors import CalibInputError
from calib.kinematics.model import RobotModel

from .changes import ChangeFlag, baseline_count, spectrum_flags, static_flags
from .encoding import decode_spectrum, inflate_text
from .errors import translated
from .raw import RawFile
from .records import Estimate, ParameterSpectrum, RobotInfo, SessionInfo, robot_name
from .schema import array_from_blob, parse_time

__all__ = ["HistoryReader", "Robot"]

#: A robot given by name, by model or by its stored identity (looked up by name).
Robot = str | RobotModel | RobotInfo
ROBOT_COLUMNS = "name, joints, length_unit, angle_unit, parameter_names, parameter_units"
#: A spectrum row joined with its grid (``p`` spectra, ``g`` grids), read by ``_row_spectrum``
SPECTRUM_COLUMNS = "p.name, p.unit, g.n_freq, g.freq_hz, p.encoding, p.data"
SPECTRUM_JOIN = "spectra p JOIN grids g ON g.id = p.grid_id"


def row_robot(r: Sequence[Any]) -> RobotInfo:
    """The identity stored in a ``robots`` row.

    Parameters
    ----------
    r : sequence
        The row's :data:`ROBOT_COLUMNS`, in that order (without ``id``).

    Returns
    -------
    RobotInfo
        With the JSON lists of names and units decoded.
    """
    return RobotInfo(r[0], r[1], r[2], r[3], tuple(json.loads(r[4])), tuple(json.loads(r[5])))


def _row_spectrum(r: Sequence[Any]) -> ParameterSpectrum:
    name, unit, n = r[0], r[1], int(r[2])
    what = f"spectrum {name}"
    value, std = decode_spectrum(r[4], r[5], n, what)
    return ParameterSpectrum(name, array_from_blob(r[3], n, what), value, std, unit)


def _datetime64(text: str) -> np.datetime64:
    return np.datetime64(parse_time(text).replace(tzinfo=None), "us")


class HistoryReader:
    """The read-only queries of a history store (the base of ``HistoryStore``).

    Every public query turns a lock held past ``timeout_s`` and a damaged file
    into one-line errors (:mod:`calib.history.errors`).

    Parameters
    ----------
    conn : sqlite3.Connection
        Open, in autocommit mode, at the current schema version.
    path : str
        The store's file (named in error messages).
    timeout_s : float
        The connection's busy timeout [s] (stated in error messages).

    Attributes
    ----------
    path : str
        The store's file.
    timeout_s : float
        How long [s] a query waits for another connection's lock.
    """

    def __init__(self, conn: sqlite3.Connection, path: str = "", timeout_s: float = 60.0):
        self._conn = conn
        self.path = path
        self.timeout_s = timeout_s

    @property
    @translated
    def version(self) -> int:
        """Schema version (``PRAGMA user_version``)."""
        return int(self._conn.execute("PRAGMA user_version").fetchone()[0])

    @translated
    def integrity_check(self, quick: bool = False) -> str:
        """``PRAGMA integrity_check`` (or ``quick_check``: pages and records, no index contents).

        Parameters
        ----------
        quick : bool
            ``PRAGMA quick_check`` instead: O(size of the file), not more.

        Returns
        -------
        str
            ``"ok"`` or the problems found, one per line.
        """
        pragma = "quick_check" if quick else "integrity_check"
        rows = self._conn.execute(f"PRAGMA {pragma}").fetchall()
        return "\n".join(str(r[0]) for r in rows)

    # robots
    @translated
    def robots(self) -> list[RobotInfo]:
        """Every robot in the store.

        Returns
        -------
        list of RobotInfo
            By name.
        """
        rows = self._conn.execute(f"SELECT {ROBOT_COLUMNS} FROM robots ORDER BY name").fetchall()
        return [row_robot(r) for r in rows]

    @translated
    def robot(self, robot: Robot) -> RobotInfo:
        """The stored identity of a robot.

        Parameters
        ----------
        robot : str, RobotModel or RobotInfo
            The robot, by name or by what carries its name.

        Returns
        -------
        RobotInfo
            As stored (it may differ from a given model: only the name is looked up).

        Raises
        ------
        CalibInputError
            When no robot of that name is stored (the message lists those that are).
        """
        return self._robot(robot)[1]

    def _robot(self, robot: Robot) -> tuple[int, RobotInfo]:
        name = robot_name(robot)
        row = self._conn.execute(
            f"SELECT id, {ROBOT_COLUMNS} FROM robots WHERE name = ?", (name,)
        ).fetchone()
        if row is None:
            known = ", ".join(repr(r.name) for r in self.robots()) or "none"
            raise CalibInputError(f"robot {name!r} is not in the store (stored robots: {known})")
        return int(row[0]), row_robot(row[1:])

    # reading
    @translated
    def sessions(self, robot: Robot) -> list[SessionInfo]:
        """A robot's sessions.

        Parameters
        ----------
        robot : str, RobotModel or RobotInfo
            The robot (looked up by name).

        Returns
        -------
        list of SessionInfo
            In the order the data were taken.
        """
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
                parse_time(r[1]),
                parse_time(r[2]),
                r[3],
                r[4],
                json.loads(r[5]),
                bool(r[6]),
                tuple(names.get(r[0], ())),
            )
            for r in rows
        ]

    @translated
    def result_record(self, session_id: int) -> dict[str, Any] | None:
        """The stored ``calbench-result/1`` record of a session.

        Parameters
        ----------
        session_id : int
            As returned by :meth:`record_session`.

        Returns
        -------
        dict or None
            The record as recorded; None when the session has none.
        """
        row = self._conn.execute(
            "SELECT static FROM sessions WHERE id = ?", (int(session_id),)
        ).fetchone()
        if row is None:
            raise CalibInputError(f"session {session_id} is not in the store")
        text = inflate_text(row[0])
        return None if text is None else json.loads(text)

    @translated
    def estimates(self, session_id: int) -> tuple[Estimate, ...]:
        """The static estimates of a session.

        Parameters
        ----------
        session_id : int
            As returned by :meth:`record_session`.

        Returns
        -------
        tuple of Estimate
            In model order; empty when the session has no static record.
        """
        rows = self._conn.execute(
            "SELECT name, number, unit, value, std FROM estimates WHERE session_id = ? "
            "ORDER BY rowid",
            (int(session_id),),
        ).fetchall()
        return tuple(Estimate(*r) for r in rows)

    @translated
    def covariance(self, session_id: int) -> tuple[tuple[str, ...], np.ndarray] | None:
        """The covariance of a session's estimated parameters.

        Parameters
        ----------
        session_id : int
            As returned by :meth:`record_session`.

        Returns
        -------
        (names, matrix) or None
            ``names`` of the ``n`` estimated parameters and the covariance, shape
            (n, n) [products of their units]; None when none is stored.
        """
        row = self._conn.execute(
            "SELECT names, n, matrix FROM covariance WHERE session_id = ?", (int(session_id),)
        ).fetchone()
        if row is None:
            return None
        n = int(row[1])
        return tuple(json.loads(row[0])), array_from_blob(row[2], n * n, "covariance").reshape(n, n)

    @translated
    def spectra(self, session_id: int) -> dict[str, ParameterSpectrum]:
        """The parameter spectra of a session.

        Parameters
        ----------
        session_id : int
            As returned by :meth:`record_session`.

        Returns
        -------
        dict of str to ParameterSpectrum
            By name, in the order recorded.
        """
        rows = self._conn.execute(
            f"SELECT {SPECTRUM_COLUMNS} FROM {SPECTRUM_JOIN} WHERE p.session_id = ? "
            "ORDER BY p.rowid",
            (int(session_id),),
        ).fetchall()
        return {r[0]: _row_spectrum(r) for r in rows}

    @translated
    def raw_files(self, session_id: int) -> tuple[RawFile, ...]:
        """The raw data files a session references by content (none are stored).

        Parameters
        ----------
        session_id : int
            As returned by :meth:`record_session`.

        Returns
        -------
        tuple of RawFile
            In the order recorded; check one with :meth:`RawFile.matches`.
        """
        rows = self._conn.execute(
            "SELECT name, sha256, bytes, path FROM raw_files WHERE session_id = ? ORDER BY rowid",
            (int(session_id),),
        ).fetchall()
        return tuple(RawFile(r[0], r[1], int(r[2]), r[3]) for r in rows)

    @translated
    def parameter_history(
        self, robot: Robot, name: str
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A static parameter over the sessions that have a static record.

        Parameters
        ----------
        robot : str, RobotModel or RobotInfo
            The robot (looked up by name).
        name : str
            One of its parameters.

        Returns
        -------
        taken_at : datetime64[us] array, shape (n_sessions,)
            UTC.
        value : array, shape (n_sessions,)
            Estimates [the parameter's unit].
        std : array, shape (n_sessions,)
            Standard errors [the parameter's unit]; NaN where none.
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

    @translated
    def spectra_history(
        self, robot: Robot, name: str
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A parameter spectrum over the sessions that have it.

        Parameters
        ----------
        robot : str, RobotModel or RobotInfo
            The robot (looked up by name).
        name : str
            The parameter whose spectrum is wanted.

        Returns
        -------
        taken_at : datetime64[us] array, shape (n_sessions,)
            UTC.
        freq_hz : array, shape (n_freq,)
            The lines [Hz] (of the first session; all match to 1e-9).
        spectra : complex array, shape (n_sessions, n_freq)
            The estimates [the spectrum's unit].
        std : array, shape (n_sessions, n_freq)
            Their complex standard deviations [the spectrum's unit].
        """
        rid, info = self._robot(robot)
        rows = self._conn.execute(
            f"SELECT {SPECTRUM_COLUMNS}, s.taken_at FROM {SPECTRUM_JOIN} "
            "JOIN sessions s ON s.id = p.session_id "
            "WHERE s.robot_id = ? AND p.name = ? ORDER BY s.taken_at",
            (rid, name),
        ).fetchall()
        if not rows:
            raise CalibInputError(f"robot {info.name!r} has no spectrum {name!r}")
        specs = [_row_spectrum(r) for r in rows]
        t = np.array([_datetime64(r[6]) for r in rows], dtype="datetime64[us]")
        return (
            t,
            specs[0].freq_hz.copy(),
            np.array([s.value for s in specs]),
            np.array([s.std for s in specs]),
        )

    # change detection
    @translated
    def flag_changes(
        self,
        robot: Robot,
        *,
        baseline: str | int = "first",
        alpha: float = 0.01,
    ) -> list[ChangeFlag]:
        """Flag parameters whose change from a baseline exceeds their uncertainty.

        Static parameters: for each session after the baseline and each parameter
        with a std > 0 there and in the baseline, ``z = (value - m) / sqrt(std^2 + v)``
        (:func:`~calib.history.changes.change_z`: ``m`` the weighted mean of the
        baseline sessions, ``v`` the larger of its variance from the stds and from
        the scatter between baseline sessions; the session's own std is used as
        stated). A parameter is flagged when ``|z|`` exceeds the two-sided
        Bonferroni threshold over the ``n`` parameters tested in that session,
        ``Phi^-1(1 - alpha / (2 n))`` (:func:`~calib.history.changes.static_threshold`).

        Spectra: per parameter and frequency line the complex difference from the
        baseline, ``z = |delta| / sqrt(std^2 + v)``, Bonferroni over all parameter
        lines tested in the session (:func:`~calib.history.changes.spectrum_threshold`);
        one flag per parameter at the line of largest ``z``. The baseline scatter
        enters as one Birge ratio per parameter spectrum, pooled over its lines: a
        per-line ratio has only ``2 (k - 1)`` degrees of freedom and would make the
        per-line sigma, and so the reported line, noisy. The complex difference
        rather than ``|spectrum|``: it sees a change of phase (a shifted resonance)
        as well as of magnitude, and with circular complex normal errors its null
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
            The robot (looked up by name).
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
        k = baseline_count(baseline)
        if not 0 < alpha < 1:
            raise CalibInputError(f"alpha: expected a rate in (0, 1), got {alpha!r}")
        rid, info = self._robot(robot)
        sess = {s.id: s for s in self.sessions(info.name)}
        taken_at = {sid: s.taken_at for sid, s in sess.items()}
        ids, values, std = self._static_table(rid, info, sess)
        flags = static_flags(ids, taken_at, info, values, std, baseline=k, alpha=alpha)
        flags += spectrum_flags(self._spectrum_tables(rid, sess), taken_at, baseline=k, alpha=alpha)
        order = {sid: i for i, sid in enumerate(sess)}
        flags.sort(key=lambda f: (order[f.session_id], f.kind != "static"))
        return flags

    def _static_table(
        self, rid: int, info: RobotInfo, sess: Mapping[int, SessionInfo]
    ) -> tuple[list[int], np.ndarray, np.ndarray]:
        """Sessions with a static record (time order); estimates and stds, NaN where none."""
        ids = [s.id for s in sess.values() if s.has_static]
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
        return ids, x, s

    def _spectrum_tables(
        self, rid: int, sess: Mapping[int, SessionInfo]
    ) -> dict[str, tuple[list[int], list[ParameterSpectrum]]]:
        """Per spectrum name (sorted): the sessions that have it and the spectra, time order."""
        out = {}
        for name in sorted({n for s in sess.values() for n in s.spectra}):
            ids = [s.id for s in sess.values() if name in s.spectra]
            rows = self._conn.execute(
                f"SELECT {SPECTRUM_COLUMNS} FROM {SPECTRUM_JOIN} "
                "JOIN sessions s ON s.id = p.session_id "
                "WHERE s.robot_id = ? AND p.name = ? ORDER BY s.taken_at",
                (rid, name),
            ).fetchall()
            out[name] = (ids, [_row_spectrum(r) for r in rows])
        return out
