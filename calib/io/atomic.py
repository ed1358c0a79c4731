"""The one atomic writer: every file calbench writes goes through it.

A file is written to a temporary file in the same directory, flushed and
``fsync``-ed, then renamed over the target with :func:`os.replace`, so a reader
sees either the old file or the whole new one, never a partial file, and a
failed write leaves nothing behind. New files get the permissions of a normal
file (``0o666`` minus the umask); an existing target keeps its mode.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator, Sequence
from pathlib import Path

__all__ = ["atomic_output", "atomic_write_bytes", "atomic_write_group", "atomic_write_text"]

_Path = str | os.PathLike


def _temporary(path: Path, suffix: str = "") -> Path:
    return path.with_name(f".{path.name}.{secrets.token_hex(8)}.tmp{suffix}")


@contextlib.contextmanager
def atomic_output(path: _Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    For writers that need a file name (``numpy.savez``, ``Figure.savefig``):
    nothing partial is ever left at ``path``, and the temporary file is removed
    on failure. An existing target keeps its permissions.

    Parameters
    ----------
    path : str or path-like
        The file to write.

    Yields
    ------
    Path
        Temporary file in the folder of ``path`` (same suffix, so writers that
        choose a format by suffix choose the right one). The caller writes it.
    """
    path = Path(path)
    tmp = _temporary(path, path.suffix)
    try:
        yield tmp
        with contextlib.suppress(OSError):
            os.chmod(tmp, path.stat().st_mode & 0o7777)
        os.replace(tmp, path)
    finally:
        with contextlib.suppress(OSError):
            os.unlink(tmp)


def atomic_write_bytes(path: _Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file, ``fsync`` and :func:`os.replace`.

    Parameters
    ----------
    path : str or path-like
        The file to write; a new file gets mode ``0o666`` minus the umask, an
        existing one keeps its mode.
    data : bytes
        The whole content.
    """
    path = Path(path)
    tmp = _temporary(path)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # umask applies
    try:
        with contextlib.suppress(OSError):
            os.chmod(tmp, path.stat().st_mode & 0o7777)  # keep the mode of an existing target
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_text(
    path: _Path, text: str, *, encoding: str = "utf-8", newline: str | None = ""
) -> None:
    """Write ``text`` to ``path`` via a temporary file, ``fsync`` and :func:`os.replace`.

    Parameters
    ----------
    path : str or path-like
        The file to write; a new file gets mode ``0o666`` minus the umask, an
        existing one keeps its mode.
    text : str
        The whole content.
    encoding : str, optional
        Text encoding (default UTF-8).
    newline : str, optional
        What each ``\\n`` of ``text`` becomes, as for :func:`open`: ``""`` or
        ``"\\n"`` (default) none, ``None`` :data:`os.linesep`, else the string given.
    """
    if newline not in ("", "\n"):
        text = text.replace("\n", os.linesep if newline is None else newline)
    atomic_write_bytes(path, text.encode(encoding))


def atomic_write_group(files: Sequence[tuple[_Path, bytes]]) -> None:
    """Write several files together: every temporary file first, then the renames.

    If any temporary file cannot be written (disk full, permissions), the
    temporary files already written are removed and no target has been
    touched. Only then is each renamed over its target (one
    :func:`os.replace` each), so a command's outputs appear together or not
    at all, unless the process is killed between two renames.

    Parameters
    ----------
    files : sequence of (path, bytes)
        Target and whole content of each file; the folders must exist. New
        files get mode ``0o666`` minus the umask, existing ones keep theirs.

    Raises
    ------
    OSError
        With ``filename`` the target (not the temporary file) that failed.
    """
    temps: list[tuple[Path, Path]] = []
    try:
        for target, data in files:
            path = Path(target)
            tmp = _temporary(path)
            try:
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
            except OSError as e:
                raise OSError(e.errno, e.strerror, str(path)) from None
            temps.append((tmp, path))
            try:
                with contextlib.suppress(OSError):
                    os.chmod(tmp, path.stat().st_mode & 0o7777)
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
                    fh.flush()
                    os.fsync(fh.fileno())
            except OSError as e:
                raise OSError(e.errno, e.strerror, str(path)) from None
        for tmp, path in temps:
            os.replace(tmp, path)
    finally:
        for tmp, _ in temps:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
