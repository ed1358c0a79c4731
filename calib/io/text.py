"""Reading a text file for the parsers, with a :class:`CalibInputError` naming it."""

from __future__ import annotations

import os
from pathlib import Path

from calib.errors import CalibInputError

__all__ = ["read_text"]


def read_text(path: str | os.PathLike) -> str:
    """The UTF-8 text of ``path`` (a byte-order mark is dropped).

    Parameters
    ----------
    path : str or path-like
        The file to read.

    Returns
    -------
    str
        Its content.

    Raises
    ------
    CalibInputError
        If the file cannot be read or is not UTF-8, naming the file.
    """
    try:
        return Path(path).read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise CalibInputError(f"expected UTF-8 text: {exc.reason}", path=str(path)) from None
    except OSError as exc:
        raise CalibInputError(f"cannot read the file: {exc.strerror}", path=str(path)) from exc
