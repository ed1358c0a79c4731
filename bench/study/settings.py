"""Task settings of a study: their types, defaults, meaning and checks.

:data:`STATIC_SETTINGS` are the settings of a static calibration task,
:data:`WEAR_SETTINGS` those of a wear task; :data:`KINDS` maps a study's
``kind`` to its table. :class:`Setting` coerces and checks one value read
from the study file (:mod:`bench.study.spec`), raising
:class:`calib.errors.CalibInputError` naming the key.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from calib.errors import CalibInputError

__all__ = ["KINDS", "STATIC_SETTINGS", "WEAR_SETTINGS", "Setting"]


@dataclass(frozen=True)
class Setting:
    """One task setting: its type, default and check.

    Attributes
    ----------
    name : str
    kind : {"int", "float", "str", "ints"}
        ``"ints"`` is a list of whole numbers.
    default : object
    help : str
        What it means, with its unit.
    check : callable, optional
        Returns an error text for a bad value, or None.
    """

    name: str
    kind: str
    default: Any
    help: str
    check: Callable[[Any], str | None] | None = None

    def coerce(self, value: Any, where: str) -> Any:
        """The value in this setting's type, checked; raises CalibInputError."""
        v = value
        if self.kind == "int":
            if isinstance(v, bool) or not isinstance(v, int):
                raise CalibInputError(f"{where}: expected a whole number, got {v!r}")
        elif self.kind == "float":
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise CalibInputError(f"{where}: expected a finite number, got {v!r}")
            v = float(v)
        elif self.kind == "str":
            if not isinstance(v, str):
                raise CalibInputError(f"{where}: expected a string, got {v!r}")
        elif self.kind == "ints":
            if (
                not isinstance(v, list)
                or not v
                or not all(isinstance(x, int) and not isinstance(x, bool) for x in v)
            ):
                raise CalibInputError(f"{where}: expected a list of whole numbers, got {v!r}")
            v = tuple(v)
        if self.check is not None and (msg := self.check(v)) is not None:
            raise CalibInputError(f"{where}: {msg}, got {value!r}")
        return v


def _choice(*options: str) -> Callable[[Any], str | None]:
    return lambda v: None if v in options else f"expected one of {', '.join(options)}"


def _at_least(lo: float) -> Callable[[Any], str | None]:
    return lambda v: None if v >= lo else f"expected a value >= {lo:g}"


def _positive(v: Any) -> str | None:
    return None if v > 0 else "expected a value > 0"


def _fraction(v: Any) -> str | None:
    return None if 0 <= v < 0.5 else "expected a fraction in [0, 0.5)"


def _loss(v: Any) -> str | None:
    return None if 0 <= v < 1 else "expected a relative loss in [0, 1)"


def _params(v: Any) -> str | None:
    return None if v.strip() else "expected 'auto' or a selection such as 'case:5' or '1-3,43-46'"


#: settings of a static calibration task (:func:`bench.study.static_task.run_static_task`)
STATIC_SETTINGS: dict[str, Setting] = {
    s.name: s
    for s in (
        Setting("robot", "str", "a4", "robot: 'a4' or a name declared in [robots.NAME]"),
        Setting(
            "lab",
            "str",
            "mujoco",
            "'mujoco': the MuJoCo static lab (servos, backlash, warm-up, compliance under "
            "gravity, CMA); 'kinematic': exact kinematics and Gaussian CMA noise only",
            _choice("mujoco", "kinematic"),
        ),
        Setting(
            "plan",
            "str",
            "thesis",
            "posture plan: 'thesis' (the robot's reference plan, evenly thinned to "
            "n_postures), 'uniform' (uniform in joint space), 'optimal' (DETMAX on the "
            "nominal model from uniform candidates)",
            _choice("thesis", "uniform", "optimal"),
        ),
        Setting("n_postures", "int", 36, "calibration postures", _at_least(1)),
        Setting("noise_um", "float", 25.4, "CMA noise per axis [um] (0.001 in = 25.4)", _positive),
        Setting(
            "markers", "int", 0, "sites measured per posture (0: all the robot's)", _at_least(0)
        ),
        Setting(
            "params",
            "str",
            "auto",
            "parameters estimated: 'auto' (base set) or a selection",
            _params,
        ),
        Setting("outliers", "float", 0.0, "fraction of points with a gross error", _fraction),
        Setting("outlier_size", "float", 30.0, "gross error, in multiples of noise_um", _positive),
        Setting("loss", "str", "linear", "loss of the fit", _choice("linear", "huber", "cauchy")),
        Setting(
            "holdout", "int", 30, "held-out postures (uniform, noise-free truth)", _at_least(1)
        ),
        Setting("candidates", "int", 400, "candidate postures of the optimal plan", _at_least(2)),
    )
}

#: settings of a wear task (:func:`bench.study.wear_task.run_wear_task`)
WEAR_SETTINGS: dict[str, Setting] = {
    s.name: s
    for s in (
        Setting(
            "stiffness_loss", "float", 0.15, "radial bearing stiffness lost per worn month", _loss
        ),
        Setting("damping_loss", "float", 0.2, "radial bearing damping lost per worn month", _loss),
        Setting(
            "months",
            "int",
            6,
            "monthly sessions (2 to 12)",
            lambda v: None if 2 <= v <= 12 else "expected 2 to 12 months",
        ),
        Setting("onset", "int", 3, "first worn month, 0-based", _at_least(1)),
        Setting("baseline", "int", 2, "leading healthy months forming the baseline", _at_least(1)),
        Setting("postures", "ints", (5, 17), "static-plan postures of each monthly session"),
        Setting("period_s", "float", 2.0, "multisine period [s]", _positive),
        Setting("n_periods", "int", 2, "periods per realization (>= 2)", _at_least(2)),
        Setting("n_realizations", "int", 2, "realizations per shaker test (>= 2)", _at_least(2)),
    )
}

KINDS = {"static": STATIC_SETTINGS, "wear": WEAR_SETTINGS}
