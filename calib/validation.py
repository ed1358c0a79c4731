"""Public argument validators: numbers, integers and sample arrays.

Every validator returns the value converted to a plain Python (or numpy)
type and raises :class:`calib.errors.CalibInputError` (a ``ValueError``)
whose message starts with the argument's name, says what was expected and
shows what was given, e.g. ``"fs: expected a value > 0, got 0.0"``. Booleans
are never accepted as numbers. The messages are part of the interface:
tests and users match on them.
"""

from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np

from calib.errors import CalibInputError

__all__ = ["integer", "integer_in", "number", "positive", "real_samples"]


def number(
    value: object,
    name: str,
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
) -> float:
    """A finite real number, optionally bounded.

    Parameters
    ----------
    value : object
        The argument; a real number (not a bool).
    name : str
        Argument name, the start of the error message.
    gt, ge, lt : float, optional
        Bounds ``value > gt``, ``value >= ge``, ``value < lt``; None: no bound.

    Returns
    -------
    float
        ``float(value)`` (in the unit of the argument).

    Raises
    ------
    CalibInputError
        ``"<name>: expected a finite number, got <value>"`` for a non-number,
        a bool, NaN or inf; ``"<name>: expected a value > 0 and < 1, got
        <value>"`` (the bounds given) when out of bounds.
    """
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
        raise CalibInputError(f"{name}: expected a finite number, got {value!r}")
    v = float(value)
    bad = (
        (gt is not None and v <= gt) or (ge is not None and v < ge) or (lt is not None and v >= lt)
    )
    if bad:
        bounds = [f"{op} {b:g}" for op, b in ((">", gt), (">=", ge), ("<", lt)) if b is not None]
        raise CalibInputError(f"{name}: expected a value {' and '.join(bounds)}, got {value!r}")
    return v


def positive(value: object, name: str) -> float:
    """A finite real number > 0 (a sampling frequency [Hz], a duration [s], ...).

    Parameters
    ----------
    value : object
        The argument.
    name : str
        Argument name, the start of the error message.

    Returns
    -------
    float
        ``float(value)``.

    Raises
    ------
    CalibInputError
        ``"<name>: expected a finite number, got ..."`` or ``"<name>: expected
        a value > 0, got ..."``.
    """
    return number(value, name, gt=0.0)


def integer(value: object, name: str, minimum: int) -> int:
    """An integer (Python or numpy, not a bool) of at least ``minimum``.

    Parameters
    ----------
    value : object
        The argument; a float such as ``64.0`` is refused.
    name : str
        Argument name, the start of the error message.
    minimum : int
        Smallest accepted value.

    Returns
    -------
    int
        ``int(value)``.

    Raises
    ------
    CalibInputError
        ``"<name>: expected an integer >= <minimum>, got <value>"``.
    """
    if isinstance(value, bool) or not isinstance(value, Integral):
        raise CalibInputError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise CalibInputError(f"{name}: expected an integer >= {minimum}, got {value}")
    return int(value)


def integer_in(value: object, name: str, low: int, high: int) -> int:
    """An integer (Python or numpy, not a bool) in ``low .. high`` inclusive.

    Parameters
    ----------
    value : object
        The argument.
    name : str
        Argument name, the start of the error message.
    low, high : int
        Inclusive bounds (e.g. the range of a fixed-width file field).

    Returns
    -------
    int
        ``int(value)``.

    Raises
    ------
    CalibInputError
        ``"<name>: expected an integer in <low> .. <high>, got <value>"``.
    """
    if isinstance(value, bool) or not isinstance(value, Integral) or not low <= int(value) <= high:
        raise CalibInputError(f"{name}: expected an integer in {low} .. {high}, got {value!r}")
    return int(value)


def real_samples(x: object, name: str) -> np.ndarray:
    """An array of finite real numbers (time samples, a window, ...), as float.

    Parameters
    ----------
    x : array_like, any shape
        The argument, in its own unit (e.g. force samples [N]).
    name : str
        Argument name, the start of the error message.

    Returns
    -------
    array of float, shape of ``x``
        ``np.asarray(x).astype(float)`` (a copy).

    Raises
    ------
    CalibInputError
        ``"<name>: expected real samples, got complex"``, ``"<name>: expected
        an array of numbers"`` or ``"<name>: expected finite samples, found
        <k> NaN or inf"``.
    """
    arr = np.asarray(x)
    if np.iscomplexobj(arr):
        raise CalibInputError(f"{name}: expected real samples, got complex")
    try:
        arr = arr.astype(float)
    except (TypeError, ValueError):
        raise CalibInputError(f"{name}: expected an array of numbers") from None
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr)))
        raise CalibInputError(f"{name}: expected finite samples, found {bad} NaN or inf")
    return arr
