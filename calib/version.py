"""The one ``code_version()``: what every written file records as the code that wrote it."""

from __future__ import annotations

import tomllib
from functools import cache
from pathlib import Path

__all__ = ["code_version"]

_PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


@cache
def code_version() -> str:
    """The calbench version: ``version`` of ``pyproject.toml`` (the release, not a commit).

    A release number, so that files generated from the same seed and inputs
    are byte-identical across commits of one release (the shipped example
    ``bench/examples/a4`` records it and is regenerated when it changes).

    Returns
    -------
    str
        From the source tree's ``pyproject.toml`` when the code runs from one
        (an editable install, whose recorded metadata may be older), else
        the installed distribution's version, else ``"unknown"``.
    """
    try:
        project = tomllib.loads(_PYPROJECT.read_text(encoding="utf-8")).get("project", {})
        if project.get("name") == "calbench" and isinstance(project.get("version"), str):
            return project["version"]
    except (OSError, tomllib.TOMLDecodeError):
        pass
    from importlib import metadata  # only outside a source tree (its import costs start-up)

    try:
        return metadata.version("calbench")
    except metadata.PackageNotFoundError:
        return "unknown"
