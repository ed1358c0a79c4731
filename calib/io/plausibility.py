"""Plausibility bounds on the numbers of model and measurement files.

A finite number can still be absurd: ``a = 1e300`` in a model or ``x = 1e300``
in the data passes every finiteness check and overflows later, deep inside
the solver or in the JSON writer. The readers check every value against the
bounds below, once, where the file is read, and name the file, line and key
of the first value outside them. The bounds are generous for any robot
manipulator and its instruments (SI; the files' units are converted first):

============================  ==============================================
quantity                      accepted
============================  ==============================================
lengths (a, b, c, site xyz,   ``|value| <= 100 m``
prismatic theta0, x, y, z)
angles (alpha, beta, gamma,   ``|value| <= 4 pi rad`` (720 deg)
revolute theta0, phi)
transducer slope k            ``1e-12 <= |k| <= 1e12`` joint unit (rad or m)
                              per reading unit
readings V                    ``|V| <= 2**53`` (whole counts stay exact)
joint value k V + theta0      ``|value| <= 100`` turns (R) or 100 m (P)
(+ poly terms)
point weight                  ``0`` (point ignored) or ``1e-6 .. 1e6``
============================  ==============================================

Weights are relative factors: beyond six orders of magnitude either way the
normal equations lose every digit of the lighter rows, and the residual
statistics (sigma, standard errors) scale with the weights; use a declared
noise (``--sigma-position``) for absolute scales.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from calib.kinematics.model import SHAPE_NAMES, RobotModel

__all__ = [
    "MAX_ANGLE",
    "MAX_JOINT_TURNS",
    "MAX_LENGTH",
    "MAX_READING",
    "SLOPE_RANGE",
    "WEIGHT_RANGE",
    "Implausible",
    "check_weight",
    "measurement_problem",
    "model_problem",
]

#: Largest accepted length [m].
MAX_LENGTH = 100.0
#: Largest accepted angle [rad] (720 degrees).
MAX_ANGLE = 4.0 * math.pi
#: Accepted magnitudes of a transducer slope k [rad or m per reading unit].
SLOPE_RANGE = (1e-12, 1e12)
#: Largest accepted reading magnitude (integers up to it are exact in a float).
MAX_READING = float(2**53)
#: Largest accepted joint value: 100 turns (revolute) or 100 m (prismatic).
MAX_JOINT_TURNS = 100.0
#: Accepted nonzero weights (0 is accepted too: the point is ignored).
WEIGHT_RANGE = (1e-6, 1e6)


@dataclass(frozen=True)
class Implausible:
    """The first value outside the bounds.

    Attributes
    ----------
    where : tuple
        Model: ``("shape", slot)``, ``("transducer", joint)`` (1-based) or
        ``("sites", name)``; measurements: ``(point index,)`` (0-based).
    key : str
        The key or column (``"a"``, ``"k"``, ``"xyz[1]"``, ``"x"``, ``"V2"``).
    message : str
        What is wrong and what was expected, in the file's units.
    """

    where: tuple
    key: str
    message: str


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _length(value: float, factor: float, unit: str) -> str | None:
    if abs(value) <= MAX_LENGTH:
        return None
    return (
        f"implausible length {_fmt(value / factor)} {unit}; expected at most "
        f"{_fmt(MAX_LENGTH / factor)} {unit}{'' if unit == 'm' else ' (100 m)'} in magnitude"
    )


def _angle(value: float, factor: float, unit: str) -> str | None:
    if abs(value) <= MAX_ANGLE:
        return None
    return (
        f"implausible angle {_fmt(value / factor)} {unit}; expected at most "
        f"{_fmt(MAX_ANGLE / factor)} {unit} (two turns) in magnitude"
    )


def model_problem(model: RobotModel) -> Implausible | None:
    """The first implausible value of a model (bounds in the module doc), or None.

    Parameters
    ----------
    model : RobotModel
        SI values, with the file's ``length_unit`` and ``angle_unit``.

    Returns
    -------
    Implausible or None
    """
    lf, af = model.length_factor, model.angle_factor
    lu, au = model.length_unit, model.angle_unit
    for i, row in enumerate(model.shape):
        for c, key in enumerate(SHAPE_NAMES):
            msg = _length(row[c], lf, lu) if c < 3 else _angle(row[c], af, au)
            if msg:
                return Implausible(("shape", i + 1), key, msg)
    for j, joint in enumerate(model.joints):
        sec = ("transducer", j + 1)
        f, u = (af, au) if joint == "R" else (lf, lu)
        msg = _angle(model.theta0[j], af, au) if joint == "R" else _length(model.theta0[j], lf, lu)
        if msg:
            return Implausible(sec, "theta0", msg)
        lo, hi = SLOPE_RANGE
        if not lo <= abs(model.k[j]) <= hi:
            msg = (
                f"implausible slope {_fmt(model.k[j] / f)} {u} per reading unit; expected "
                f"{_fmt(lo / f)} to {_fmt(hi / f)} in magnitude (1e-12 to 1e12 "
                f"{'rad' if joint == 'R' else 'm'} per reading unit)"
            )
            return Implausible(sec, "k", msg)
    for s in model.sites:
        for c in range(3):
            if msg := _length(s.xyz[c], lf, lu):
                return Implausible(("sites", s.name), f"xyz[{c}]", msg)
    return None


def check_weight(value: float) -> str | None:
    """Why a weight is not accepted (``0`` or ``1e-6 .. 1e6``), or None when it is.

    Parameters
    ----------
    value : float
        The weight (dimensionless factor).

    Returns
    -------
    str or None
        ``"expected a weight 0 or 1e-06 .. 1e+06, got ..."``.
    """
    lo, hi = WEIGHT_RANGE
    if math.isfinite(value) and (value == 0.0 or lo <= value <= hi):
        return None
    return f"expected a weight 0 or {lo:g} .. {hi:g}, got {value:g}"


def measurement_problem(
    readings: np.ndarray,
    position: np.ndarray,
    attitude: np.ndarray,
    weight: np.ndarray,
    model: RobotModel,
) -> Implausible | None:
    """The first implausible value of a measurement set (module doc), or None.

    Parameters
    ----------
    readings : array, shape (N, n)
        Transducer readings (reading units).
    position : array, shape (N, 3)
        Measured positions [m]; NaN where not measured.
    attitude : array, shape (N, 3)
        Measured ZYX Euler angles [rad]; NaN where not measured.
    weight : array, shape (N,)
        Point weights.
    model : RobotModel
        Units, joint kinds and the transducer model.

    Returns
    -------
    Implausible or None
        ``where = (i,)`` the 0-based point index.
    """
    lf, af = model.length_factor, model.angle_factor
    lu, au = model.length_unit, model.angle_unit
    bad_v = np.abs(readings) > MAX_READING
    with np.errstate(all="ignore"):
        theta = model.joint_values(np.where(bad_v, 0.0, readings))
    turn = np.array([2 * math.pi if j == "R" else 1.0 for j in model.joints])
    bad_q = ~(np.abs(theta) <= MAX_JOINT_TURNS * turn)
    law = "k V + theta0" + (" + poly terms" if model.poly.shape[1] else "")
    lo, hi = WEIGHT_RANGE
    with np.errstate(invalid="ignore"):
        bad = (
            bad_v.any()
            or bad_q.any()
            or (np.isfinite(position) & ~(np.abs(position) <= MAX_LENGTH)).any()
            or (np.isfinite(attitude) & ~(np.abs(attitude) <= MAX_ANGLE)).any()
            or not np.all(
                np.isfinite(weight) & ((weight == 0.0) | ((lo <= weight) & (weight <= hi)))
            )
        )
    if not bad:  # the usual case, vectorized; the loop finds the first value and says why
        return None
    for i in range(len(readings)):
        for j in range(readings.shape[1]):
            if bad_v[i, j]:
                msg = f"implausible reading {readings[i, j]:g}; expected at most 2**53 in magnitude"
                return Implausible((i,), f"V{j + 1}", msg)
            if bad_q[i, j]:
                what = "100 turns" if model.joints[j] == "R" else "100 m"
                unit = au if model.joints[j] == "R" else lu
                f = af if model.joints[j] == "R" else lf
                msg = (
                    f"reading {readings[i, j]:g} gives joint {j + 1} the value "
                    f"{_fmt(theta[i, j] / f)} {unit} ({law}); expected at most {what}"
                )
                return Implausible((i,), f"V{j + 1}", msg)
        for c, name in enumerate(("x", "y", "z")):
            if np.isfinite(position[i, c]) and (why := _length(position[i, c], lf, lu)):
                return Implausible((i,), name, why)
        for c, name in enumerate(("phi1", "phi2", "phi3")):
            if np.isfinite(attitude[i, c]) and (why := _angle(attitude[i, c], af, au)):
                return Implausible((i,), name, why)
        if why := check_weight(float(weight[i])):
            return Implausible((i,), "weight", why)
    return None
