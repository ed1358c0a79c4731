"""References to the raw data of a session, by content (the store keeps no raw bytes).

FRF files and time records are megabytes per session and the change tests do
not read them, so the history store keeps only what identifies them: name,
SHA-256, size and where they were (table ``raw_files``,
:mod:`calib.history.schema`). :meth:`RawFile.matches` checks a file against
its reference later.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

from calib.errors import CalibInputError

__all__ = ["RawFile"]


@dataclass(frozen=True)
class RawFile:
    """A file of raw data a session was computed from, referenced by its content.

    The store keeps the reference, not the bytes: FRF files and time records are
    megabytes per session and the change tests do not read them.

    Attributes
    ----------
    name : str
        Its name within the session (e.g. ``posture-05.npz``), unique per session.
    sha256 : str
        Hex SHA-256 of its content.
    bytes : int
        Its size [bytes].
    path : str
        Where it was when the session was recorded.
    """

    name: str
    sha256: str
    bytes: int
    path: str

    @classmethod
    def of(cls, path: str | os.PathLike[str], name: str | None = None) -> RawFile:
        """The reference of a file as it is now.

        Parameters
        ----------
        path : str or path-like
            The file.
        name : str, optional
            Default: the file's name.

        Returns
        -------
        RawFile
            With the SHA-256 and size of its content and its absolute path.

        Raises
        ------
        CalibInputError
            When ``path`` is not a readable file.
        """
        p = os.path.abspath(os.fspath(path))
        if not os.path.isfile(p):
            raise CalibInputError("raw file: not a file", path=p)
        h = hashlib.sha256()
        with open(p, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        return cls(name or os.path.basename(p), h.hexdigest(), os.path.getsize(p), p)

    def matches(self, path: str | os.PathLike[str] | None = None) -> bool:
        """Whether a file (default: :attr:`path`) has the referenced content.

        Parameters
        ----------
        path : str or path-like, optional

        Returns
        -------
        bool
            False as well when the file is missing.
        """
        p = self.path if path is None else path
        if not os.path.isfile(p):
            return False
        got = RawFile.of(p)
        return (got.sha256, got.bytes) == (self.sha256, self.bytes)
