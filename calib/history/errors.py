"""The history store's own errors: a locked store, a damaged store, and their translation.

SQLite reports a lock held past the busy timeout as ``sqlite3.OperationalError:
database is locked`` and a damaged page as ``sqlite3.DatabaseError: database disk
image is malformed``, at whatever query meets them. :func:`store_errors` turns
them into one-line :class:`~calib.errors.CalibInputError` messages naming the
store (the command line prints them and exits with 2); the classes also remain
the SQLite exceptions they translate, so ``except sqlite3.OperationalError``
still catches a lock.
"""

from __future__ import annotations

import contextlib
import functools
import sqlite3
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

from calib.errors import CalibInputError

__all__ = ["StoreDamagedError", "StoreLockedError", "store_errors", "translated"]

F = TypeVar("F", bound=Callable[..., Any])


class StoreLockedError(CalibInputError, sqlite3.OperationalError):
    """Another connection held the store's lock for longer than the wait allowed.

    Parameters
    ----------
    message : str
        What happened, without the location.
    path : str, optional
        The store's file.
    line : int, optional
        Unused (the :class:`~calib.errors.CalibInputError` signature).
    """


class StoreDamagedError(CalibInputError, sqlite3.DatabaseError):
    """The store's file is damaged (a malformed page) or cannot be used as a database.

    Parameters
    ----------
    message : str
        What happened, without the location.
    path : str, optional
        The store's file.
    line : int, optional
        Unused (the :class:`~calib.errors.CalibInputError` signature).
    """


@contextlib.contextmanager
def store_errors(path: str, timeout_s: float) -> Iterator[None]:
    """Translate the SQLite errors of a block into one-line store errors.

    Parameters
    ----------
    path : str
        The store's file (named in the message).
    timeout_s : float
        The wait for a lock [s] that was allowed (stated in the message).

    Yields
    ------
    None

    Raises
    ------
    StoreLockedError
        For ``database is locked`` / ``busy``.
    StoreDamagedError
        For a malformed file or any other ``sqlite3.OperationalError`` (I/O,
        permissions) or plain ``sqlite3.DatabaseError``. Integrity and
        programming errors (bugs, not input) pass unchanged.
    """
    try:
        yield
    except (StoreLockedError, StoreDamagedError):
        raise
    except sqlite3.OperationalError as e:
        text = str(e)
        if "locked" in text or "busy" in text:
            raise StoreLockedError(
                f"store is locked by another connection; gave up after waiting {timeout_s:g} s "
                "(calbench history --wait SECONDS, open_store(timeout_s=...))",
                path=path,
            ) from None
        raise StoreDamagedError(f"store cannot be used ({text})", path=path) from None
    except sqlite3.DatabaseError as e:
        if type(e) is not sqlite3.DatabaseError:  # IntegrityError, ProgrammingError: bugs
            raise
        raise StoreDamagedError(
            f"store is damaged ({e}); restore it from a backup "
            "(sqlite3 STORE '.recover' may save what is intact)",
            path=path,
        ) from None


def translated(method: F) -> F:
    """Decorate a method of an object with ``path`` and ``timeout_s``: :func:`store_errors`.

    Parameters
    ----------
    method : callable
        A method of :class:`~calib.history.reading.HistoryReader` or its subclass.

    Returns
    -------
    callable
        The method, its SQLite errors translated.
    """

    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with store_errors(self.path, self.timeout_s):
            return method(self, *args, **kwargs)

    return wrapper  # type: ignore[return-value]
