"""Exceptions for bad user input (files, command-line options, parameter choices)."""

from __future__ import annotations

__all__ = ["CalibInputError"]


class CalibInputError(ValueError):
    """Bad user input.

    ``str()`` is one line: ``'<file>:<line>: <what is wrong and what was
    expected>'``, or ``'<file>: ...'`` when no line applies, or just the
    message (which then starts with the parameter or option concerned).

    Parameters
    ----------
    message : str
        What is wrong and what was expected, without the location.
    path : str, optional
        File the input came from.
    line : int, optional
        1-based physical line in ``path``.

    Attributes
    ----------
    message, path, line
        As given.
    """

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None):
        self.message = " ".join(str(message).splitlines())
        self.path = None if path is None else str(path)
        self.line = line
        super().__init__(str(self))

    def __str__(self) -> str:
        where = [str(x) for x in (self.path, self.line) if x is not None]
        return ": ".join([":".join(where), self.message] if where else [self.message])

    def __reduce__(self):
        return (type(self), (self.message,), {"path": self.path, "line": self.line})
