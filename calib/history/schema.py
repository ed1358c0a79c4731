"""The on-disk schema of the history store: tables, encodings, version and migrations.

Schema (version 3, ``PRAGMA user_version``)
-------------------------------------------
``PRAGMA application_id`` is ``0x43614C42`` ("CaLB"). Times are ISO-8601 UTC
text ``YYYY-MM-DDTHH:MM:SS.ffffffZ`` (fixed width, so text order is time
order). Arrays are BLOBs of little-endian numbers with their length in a
column (matrices row-major); nothing is pickled. The encodings of version 3
(spectra at the precision of the measurement, deflated records) are
:mod:`calib.history.encoding`.

``robots``
    ``id`` INTEGER PRIMARY KEY; ``name`` TEXT UNIQUE; ``joints`` TEXT (``R``/``P``
    per joint); ``length_unit``, ``angle_unit`` TEXT (model file units);
    ``parameter_names``, ``parameter_units`` TEXT (JSON lists in model order).
``sessions``
    ``id`` INTEGER PRIMARY KEY; ``robot_id`` -> robots; ``taken_at`` TEXT (when the
    data were taken; UNIQUE with ``robot_id``); ``recorded_at`` TEXT (when stored);
    ``code_version``, ``label`` TEXT; ``settings`` TEXT (JSON object: instrument
    settings); ``static``: the ``calbench-result/1`` record, exactly, as
    zlib-deflated UTF-8 JSON (a BLOB; TEXT before version 3), or NULL.
``estimates``
    ``session_id`` -> sessions; ``name`` TEXT; ``number`` INTEGER (thesis number);
    ``unit`` TEXT; ``value`` REAL (estimate, or the fixed value); ``std`` REAL (NULL
    when none: fixed or not identifiable). PRIMARY KEY (session_id, name).
``covariance``
    ``session_id`` PRIMARY KEY -> sessions; ``names`` TEXT (JSON list of the ``n``
    estimated parameters); ``n`` INTEGER; ``matrix`` BLOB (``n * n`` float64,
    in the parameters' units; NaN where the record has no correlation).
``grids`` (version 3)
    ``id`` INTEGER PRIMARY KEY; ``sha256`` TEXT UNIQUE (of ``freq_hz``); ``n_freq``
    INTEGER; ``freq_hz`` BLOB (float64): each distinct grid of lines once.
``spectra`` (version 2; re-encoded in version 3)
    ``session_id`` -> sessions; ``name`` TEXT; ``unit`` TEXT; ``grid_id`` -> grids;
    ``encoding`` TEXT (``q10`` or ``f8``); ``data`` BLOB (deflated values and
    standard errors). PRIMARY KEY (session_id, name). Version 2 had ``n_freq``
    and float64 ``freq_hz``, ``real``, ``imag``, ``std`` BLOBs per row.
``raw_files`` (version 3)
    ``session_id`` -> sessions; ``name`` TEXT (e.g. ``posture-05.npz``); ``sha256``
    TEXT and ``bytes`` INTEGER of the file's content; ``path`` TEXT (where it was
    when the session was recorded). PRIMARY KEY (session_id, name). Bulky raw
    data (FRF files) stay outside the store; it references them by content.

Migrations
----------
:data:`MIGRATIONS` is the list of SQL scripts; script ``i`` takes a store from
version ``i`` to ``i + 1``. :func:`migrate` (called by
:func:`calib.history.store.open_store`) applies the missing ones in order, each
in its own ``BEGIN IMMEDIATE`` transaction that also sets ``user_version``, so a
failed or concurrent migration leaves a consistent version. A store newer than
this code is refused. The migration to version 3 re-encodes every stored
spectrum and record (SQL functions of :mod:`calib.history.encoding`) and then
compacts the file (``VACUUM``) when no other connection is using it; otherwise
the freed pages are reused by later sessions.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterator
from datetime import UTC, datetime

import numpy as np

from calib.errors import CalibInputError

from .encoding import register_functions

__all__ = [
    "APPLICATION_ID",
    "MIGRATIONS",
    "SCHEMA_VERSION",
    "array_from_blob",
    "blob",
    "migrate",
    "parse_time",
    "statements",
    "utc_text",
]

#: ``PRAGMA application_id`` of every calbench history store ("CaLB").
APPLICATION_ID = 0x43614C42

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

_V3 = """\
CREATE TABLE grids (
    id INTEGER PRIMARY KEY,
    sha256 TEXT NOT NULL UNIQUE,
    n_freq INTEGER NOT NULL,
    freq_hz BLOB NOT NULL
);
INSERT OR IGNORE INTO grids (sha256, n_freq, freq_hz)
    SELECT calbench_sha256(freq_hz), n_freq, freq_hz FROM spectra ORDER BY rowid;
CREATE TABLE spectra_v3 (
    session_id INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    unit TEXT NOT NULL DEFAULT '',
    grid_id INTEGER NOT NULL REFERENCES grids(id),
    encoding TEXT NOT NULL,
    data BLOB NOT NULL,
    PRIMARY KEY (session_id, name)
);
INSERT INTO spectra_v3 (rowid, session_id, name, unit, grid_id, encoding, data)
    SELECT p.rowid, p.session_id, p.name, p.unit, g.id,
        calbench_encoding(p.n_freq, p.real, p.imag, p.std),
        calbench_pack(p.n_freq, p.real, p.imag, p.std)
    FROM spectra p JOIN grids g ON g.sha256 = calbench_sha256(p.freq_hz);
DROP TABLE spectra;
ALTER TABLE spectra_v3 RENAME TO spectra;
CREATE INDEX spectra_by_name ON spectra(name);
UPDATE sessions SET static = calbench_deflate(static) WHERE static IS NOT NULL;
CREATE TABLE raw_files (
    session_id INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    name TEXT NOT NULL,
    sha256 TEXT NOT NULL,
    bytes INTEGER NOT NULL,
    path TEXT NOT NULL,
    PRIMARY KEY (session_id, name)
);
"""

#: SQL scripts; ``MIGRATIONS[i]`` takes a store from version ``i`` to ``i + 1``
#: (version 3 calls the ``calbench_*`` functions of :mod:`calib.history.encoding`).
MIGRATIONS: tuple[str, ...] = (_V1, _V2, _V3)
#: The version :func:`calib.history.store.open_store` brings every store to.
SCHEMA_VERSION = len(MIGRATIONS)

_TIME_FORMAT = "%Y-%m-%dT%H:%M:%S.%fZ"


# -- encodings -------------------------------------------------------------------------


def utc_text(dt: datetime) -> str:
    """The stored text of a time: ISO-8601 UTC, fixed width (text order is time order).

    Parameters
    ----------
    dt : datetime
        A time-zone aware time.

    Returns
    -------
    str
        ``YYYY-MM-DDTHH:MM:SS.ffffffZ``.
    """
    return dt.astimezone(UTC).strftime(_TIME_FORMAT)


def parse_time(text: str) -> datetime:
    """The time of a stored text (the inverse of :func:`utc_text`).

    Parameters
    ----------
    text : str
        ``YYYY-MM-DDTHH:MM:SS.ffffffZ``.

    Returns
    -------
    datetime
        In UTC, time-zone aware.
    """
    return datetime.strptime(text, _TIME_FORMAT).replace(tzinfo=UTC)


def blob(a: np.ndarray) -> bytes:
    """The stored bytes of an array: little-endian float64, row-major.

    Parameters
    ----------
    a : array_like, any shape
        Real values.

    Returns
    -------
    bytes
        ``8 * a.size`` bytes.
    """
    return np.ascontiguousarray(a, dtype="<f8").tobytes()


def array_from_blob(data: bytes, n: int, what: str) -> np.ndarray:
    """The array of a stored BLOB (the inverse of :func:`blob`), checked for its length.

    Parameters
    ----------
    data : bytes
        Little-endian float64 values.
    n : int
        The number of values the row's length column states.
    what : str
        What the BLOB is, for the error message.

    Returns
    -------
    array, shape (n,)
        float64, writable (a copy).

    Raises
    ------
    CalibInputError
        When the BLOB does not hold ``n`` values.
    """
    a = np.frombuffer(data, dtype="<f8").astype(float)
    if a.size != n:
        raise CalibInputError(f"store: {what} holds {a.size} values, expected {n}")
    return a


# -- migrations ------------------------------------------------------------------------


def statements(script: str) -> Iterator[str]:
    """The complete SQL statements of a script, in order (for one transaction).

    :meth:`sqlite3.Connection.executescript` would commit first; executing the
    statements one by one keeps a migration inside its ``BEGIN IMMEDIATE``.

    Parameters
    ----------
    script : str
        SQL statements, each ending with ``;``.

    Yields
    ------
    str
        One statement, with the lines before it since the previous one.

    Raises
    ------
    ValueError
        When the script ends in an incomplete statement.
    """
    buf = ""
    for line in script.splitlines(keepends=True):
        buf += line
        if sqlite3.complete_statement(buf):
            yield buf
            buf = ""
    if buf.strip():
        raise ValueError(f"incomplete SQL statement: {buf!r}")


def migrate(conn: sqlite3.Connection, path: str) -> None:
    """Bring an open store to :data:`SCHEMA_VERSION`, one transaction per migration.

    Parameters
    ----------
    conn : sqlite3.Connection
        In autocommit mode (``isolation_level=None``), WAL and busy timeout set.
    path : str
        The store's file, for error messages.

    Raises
    ------
    CalibInputError
        A store newer than this code, or a non-empty file of version 0 (not a
        calbench store); the store is left as it was.
    """
    if int(conn.execute("PRAGMA user_version").fetchone()[0]) == SCHEMA_VERSION:
        return  # current: no write lock needed (a writer may be holding it)
    register_functions(conn)
    reencoded = False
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
                break
            if version == 0:
                n = conn.execute("SELECT count(*) FROM sqlite_schema").fetchone()[0]
                if n:
                    raise CalibInputError("not a calbench history store", path=path)
                conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            for stmt in statements(MIGRATIONS[version]):
                conn.execute(stmt)
            conn.execute(f"PRAGMA user_version = {version + 1}")
            conn.execute("COMMIT")
            reencoded = reencoded or (version == 2 and _has_rows(conn))
        except BaseException:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            raise
    if reencoded:
        _compact(conn)


def _has_rows(conn: sqlite3.Connection) -> bool:
    return conn.execute("SELECT EXISTS (SELECT 1 FROM sessions)").fetchone()[0] == 1


def _compact(conn: sqlite3.Connection) -> None:
    """VACUUM after the re-encoding, unless another connection is using the store.

    VACUUM is atomic (a killed process leaves the migrated store as it was);
    with another connection in the way it is skipped (no wait): the freed pages
    are then reused by later sessions.
    """
    busy = conn.execute("PRAGMA busy_timeout").fetchone()[0]
    conn.execute("PRAGMA busy_timeout = 0")
    try:
        conn.execute("VACUUM")
        conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    except sqlite3.OperationalError:
        pass  # in use: compaction is an optimization, the data are migrated
    finally:
        conn.execute(f"PRAGMA busy_timeout = {int(busy)}")
