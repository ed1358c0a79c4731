"""Unit constants: SI value of one file or display unit.

``calib`` computes in metres and radians everywhere; these factors convert at
the edges only (reading and writing files, printing reports). A value ``x`` in
a file unit ``u`` is ``x * LENGTH_UNITS[u]`` metres (or ``ANGLE_UNITS[u]``
radians).
"""

from __future__ import annotations

import math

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
