"""The model's optional static tables: body masses and joint compliance terms.

A :class:`BodyMass` is the mass and centre of mass of what moves with one
slot's frame (link ``i`` for slot ``i <= n``, the end effector and its tool
for slot ``n + 1``); a :class:`ComplianceTerm` says that a shape or ``theta0``
parameter ``q`` deflects by ``C_q * tau_q`` under the generalized force
``tau_q`` it carries (docs/compliance.md). Both are plain records; the
computation is :mod:`calib.kinematics.compliance`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BodyMass", "ComplianceTerm"]


@dataclass(frozen=True, eq=False)
class BodyMass:
    """Mass and centre of mass of the body fixed in one slot's frame.

    Attributes
    ----------
    slot : int
        Slot ``1 .. n + 1`` whose frame carries the body.
    mass : float
        [kg], >= 0.
    com : array, shape (3,)
        Centre of mass in the slot's frame [m].
    """

    slot: int
    mass: float
    com: np.ndarray

    def __post_init__(self) -> None:
        com = np.array(self.com, dtype=float)
        if com.shape != (3,) or not np.all(np.isfinite(com)):
            raise ValueError(f"mass of slot {self.slot}: com must be three finite numbers")
        if not (np.isfinite(self.mass) and self.mass >= 0):
            raise ValueError(f"mass of slot {self.slot}: expected a finite mass >= 0 kg")
        object.__setattr__(self, "com", com)
        object.__setattr__(self, "mass", float(self.mass))


@dataclass(frozen=True)
class ComplianceTerm:
    """A compliance term ``C_q`` of the model: ``q`` deflects by ``C_q tau_q``.

    Attributes
    ----------
    parameter : str
        The deflected parameter, a shape or ``theta0`` name (``"alpha2"``).
    value : float
        ``C_q`` [rad/(N m)] for an angle, [m/N] for a length parameter.
    """

    parameter: str
    value: float = 0.0

    def __post_init__(self) -> None:
        if not np.isfinite(self.value):
            raise ValueError(f"compliance {self.parameter!r}: expected a finite value")
        object.__setattr__(self, "value", float(self.value))
