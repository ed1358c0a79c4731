"""Unit constants (SI value of one file or display unit) and exact conversions.

``calib`` computes in metres and radians everywhere; these factors convert at
the edges only (reading and writing files, printing reports). A value ``x`` in
a file unit ``u`` is ``x * LENGTH_UNITS[u]`` metres (or ``ANGLE_UNITS[u]``
radians).

Files hold values in the model's own units; models and measurement sets hold SI
values: ``float(text) * factor``. The writers print the shortest ``repr`` that
converts back to the same float (:func:`format_value`). About one value in ten
of a calibrated model in inches is no float times 0.0254; such a value is
written with 20 significant digits, and numbers of more than 17 digits are
converted exactly (rounded once, :func:`to_si`), so ``read(write(x))`` is
bit-identical for every finite value.
"""

from __future__ import annotations

import math
from decimal import Decimal, localcontext
from fractions import Fraction

__all__ = ["ANGLE_UNITS", "DEG", "INCH", "LBF", "LENGTH_UNITS", "MM", "G"]

#: one inch [m]
INCH = 0.0254
#: one millimetre [m]
MM = 1e-3
#: one degree [rad]
DEG = math.pi / 180.0
#: one pound-force [N]
LBF = 4.4482216152605
#: standard gravity [m/s^2]
G = 9.80665

#: metres per file length unit
LENGTH_UNITS: dict[str, float] = {"m": 1.0, "mm": MM, "in": INCH}
#: radians per file angle unit
ANGLE_UNITS: dict[str, float] = {"rad": 1.0, "deg": DEG}


def to_si(value: int | Decimal, factor: float) -> float:
    """A file number in SI: ``float(value) * factor``, as code would compute it.

    Numbers of more than 17 significant digits (written by :func:`format_value` for
    values no float in file units reaches) are converted exactly instead:
    ``value * factor`` rounded once.

    Parameters
    ----------
    value : int or Decimal
        The number as written in the file.
    factor : float
        SI value of one file unit (:data:`calib.units.LENGTH_UNITS` ...).

    Returns
    -------
    float
        The SI value.

    Raises
    ------
    ValueError
        If ``value`` is not finite.
    OverflowError
        If the SI value is out of the float range.
    """
    d = Decimal(value)
    if not d.is_finite():
        raise ValueError("not finite")
    if len(d.as_tuple().digits) <= 17:
        x = float(d) * factor
    elif d.is_zero() or d.adjusted() < -400:
        x = -0.0 if d.is_signed() else 0.0
    elif d.adjusted() > 400:
        raise OverflowError("out of range")
    else:
        (num, den), (fn, fd) = d.as_integer_ratio(), float(factor).as_integer_ratio()
        x = (num * fn) / (den * fd)  # int / int is correctly rounded
    if not math.isfinite(x):
        raise OverflowError("out of range")
    return x


def format_value(x: float, factor: float = 1.0) -> str:
    """Shortest text of ``x / factor`` that :func:`to_si` maps back to exactly ``x``.

    Parameters
    ----------
    x : float
        SI value.
    factor : float, optional
        SI value of one file unit (default 1: ``repr(x)``).

    Returns
    -------
    str
        The decimal text to write in the file.
    """
    x, best, factor = float(x), None, float(factor)
    if factor == 1.0:
        return repr(x)
    cands = [x / factor] if math.isfinite(x / factor) else []
    for _ in range(2 if cands else 0):
        cands = [math.nextafter(cands[0], -math.inf), *cands, math.nextafter(cands[-1], math.inf)]
    for c in cands:
        t = repr(c)
        if c * factor == x and math.isfinite(c) and (best is None or len(t) < len(best)):
            best = t
    if best is not None:
        return best
    q = Fraction(x) / Fraction(factor)
    with localcontext() as ctx:
        ctx.prec = 20
        d = Decimal(q.numerator) / Decimal(q.denominator)
    # 20 significant digits (> 17, so read exactly) pin ``x`` down with a wide margin
    return f"{d:.{19 - d.adjusted()}f}" if -5 <= d.adjusted() < 15 else f"{d:.19e}"


def file_value(x_si: float, factor: float) -> float:
    """``x_si`` in file units as the number a model file would show (``1.5``, not ``1.4999...``).

    Parameters
    ----------
    x_si : float
        SI value.
    factor : float
        SI value of one file unit.

    Returns
    -------
    float
        ``float(format_value(x_si, factor))``.
    """
    return float(format_value(x_si, factor))
