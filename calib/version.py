"""The one ``code_version()``: what every written file records as the code that wrote it."""

from __future__ import annotations

from functools import cache
from importlib import metadata

__all__ = ["code_version"]


@cache
def code_version() -> str:
    """The installed calbench version.

    Returns
    -------
    str
        The version of the installed ``calbench`` distribution (``pyproject.toml``
        ``version``), or ``"unknown"`` when the code runs from a tree that is
        not installed.
    """
    try:
        return metadata.version("calbench")
    except metadata.PackageNotFoundError:
        return "unknown"
